"""The decode backend interface: which backends exist and what one must do.

A backend decodes frames of one file by index, where frame ``i`` is the frame whose PTS is
``index.pts[i]`` (the container's packet index in presentation order). It must return exactly
those frames, whatever the GOP structure or frame rate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from enum import Enum
from pathlib import Path

import cv2
import numpy as np

from caltennis_data.media.probe import PacketIndex

__all__ = ["DecoderBackend", "FrameBackend", "resize_frames"]


class DecoderBackend(str, Enum):
    """Which decoder a :class:`VideoReader` uses.

    ``AUTO`` is PyAV: exact on every file we test, and the faster one in
    ``benchmarks/bench_decode.py``. ``DECORD`` refuses files on which it is known to return wrong
    frames (anything but H.264, or a frame table that disagrees with the container's PTS).
    """

    AUTO = "auto"
    PYAV = "pyav"
    DECORD = "decord"


class FrameBackend(ABC):
    """A decoder for one file, used by one process.

    Args:
        path: The video.
        index: Its packet index (frame ``i`` is the frame with PTS ``index.pts[i]``).
        threads: Decoder threads (0 = automatic).
    """

    name: str = ""

    def __init__(self, path: Path, index: PacketIndex, threads: int) -> None:
        self.path = path
        self.index = index
        self.threads = threads

    @abstractmethod
    def decode(self, indices: np.ndarray) -> list[np.ndarray]:
        """Decode the frames ``indices`` (sorted, unique, in range) as (H, W, 3) uint8 RGB."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the decoder."""


def resize_frames(frames: np.ndarray | list[np.ndarray], size: tuple[int, int] | None) -> list[np.ndarray]:
    """Resize RGB frames to ``size`` = (width, height) with OpenCV (area when shrinking)."""
    if size is None:
        return list(frames)
    w, h = size
    out = []
    for f in frames:
        if f.shape[1] == w and f.shape[0] == h:
            out.append(f)
            continue
        interp = cv2.INTER_AREA if (w < f.shape[1] and h < f.shape[0]) else cv2.INTER_LINEAR
        out.append(cv2.resize(f, (w, h), interpolation=interp))
    return out
