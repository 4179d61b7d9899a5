"""The page's data files: small JSON documents wrapped as scripts, so they load from ``file://``.

A browser refuses ``fetch`` of local files, but it runs ``<script src>`` from the same folder;
every data file is therefore ``CTV.put("<key>", <JSON>);`` and the page loads a file by adding
a script element, lazily (per-frame data in chunks, a timeline metric when it is chosen).

Numbers arrays travel as base64 of little-endian typed arrays (``"f64:..."``, ``"f32:..."``,
``"i16:..."``, ``"i32:..."``): exact for the PTS, four to ten times smaller than JSON text, and
decoded without a parser. Layout of the files (all under ``DIR/data/``):

==========================  =========================================================================
``session.js``              session, views (PTS as exact ticks or float64, offsets, tolerance,
                            calibration, footprint), court,
                            models (which pose chunks exist), evaluation metrics (which files exist)
``tracks.js``               per model, view and track: the lifted pelvis on the court (5 Hz), and
                            the evaluation's consensus pelvis; for the court diagram
``poses/m<k>/<cam>/<c>.js`` model ``k``'s lifted joints (court frame, int16 mm) of frames
                            ``[c * chunk, (c + 1) * chunk)`` of that camera's video
``timeline/<metric>.js``    per model the per-grid-frame mean over pairs and persons, and the worst rows
==========================  =========================================================================
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np

from caltennis_data._atomic import write_text_atomic
from caltennis_data._json import jsonable

__all__ = ["pack_array", "write_data_script", "DATA_DIR"]

DATA_DIR = "data"

_KINDS = {"f64": "<f8", "f32": "<f4", "i16": "<i2", "i32": "<i4"}


def pack_array(values: np.ndarray, kind: str) -> str:
    """``"<kind>:<base64>"`` of ``values`` as a little-endian typed array (``kind`` in f64/f32/i16/i32).

    >>> pack_array(np.array([1.0, 2.0]), "f32")
    'f32:AACAPwAAAEA='
    """
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {sorted(_KINDS)}, got {kind!r}")
    data = np.ascontiguousarray(np.asarray(values).astype(_KINDS[kind], copy=False)).tobytes()
    return f"{kind}:{base64.b64encode(data).decode('ascii')}"


def write_data_script(path: Path, key: str, payload: Any) -> Path:
    """Write ``CTV.put(key, payload);`` to ``path`` atomically (strict JSON: NaN becomes null)."""
    text = json.dumps(jsonable(payload), separators=(",", ":"), allow_nan=False)
    return write_text_atomic(path, f"CTV.put({json.dumps(key)},{text});\n")
