"""Unit and path aliases used in signatures. Values are SI: metres, seconds, radians."""

from __future__ import annotations

import os
from typing import Union

__all__ = ["Seconds", "Metres", "Radians", "Pixels", "Pathlike"]

Seconds = float
Metres = float
Radians = float
Pixels = float
Pathlike = Union[str, "os.PathLike[str]"]
