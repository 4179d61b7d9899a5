"""How good a calibration is: the optional quality fields of the calibration JSON, as a record.

The calibration JSON (:mod:`caltennis_data.geometry.camera`, ``docs/formats.md``) keeps these
fields at its top level beside ``K`` and ``R_w2c`` (schema version 1, unchanged); a
:class:`~caltennis_data.geometry.Camera` carries them as ``camera.quality``. Every field is
optional (``None`` = not recorded). :func:`CalibrationQuality.from_json` is the one parser: it
reads the fields of a JSON object and bounds each (:data:`QUALITY_BOUNDS`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from caltennis_data.errors import FormatError

__all__ = ["CalibrationQuality", "QUALITY_BOUNDS", "QUALITY_FIELDS", "SessionFrameRecord", "SESSION_FRAME_KEY"]

#: field -> (type, lowest, highest) of a quality field; strings are bounded in length.
QUALITY_BOUNDS: dict[str, tuple[type, float, float]] = {
    "rmse_px": (float, 0.0, 1e4),  # keypoint reprojection RMSE, px
    "method": (str, 1, 64),  # "court_lines", "manual", "synthetic_truth", ...
    "intrinsics_source": (str, 1, 64),  # where the intrinsics prior came from
    "frames_used": (int, 0, 1e6),  # frames the background was made from
    "n_points": (int, 0, 1e6),  # keypoints used
    "n_lines": (int, 0, 1e6),  # court lines with evidence
    "focal_prior_ratio": (float, 1e-3, 1e3),  # refined focal length / prior
    "confidence": (float, 0.0, 1.0),
    "principal_point_estimated": (bool, 0, 1),  # the calibration estimated the principal point
    "distortion_model": (str, 1, 16),  # "none", "k1", "k1k2" or "division -0.24": the radial distortion kept
}

#: The calibration JSON key of :class:`SessionFrameRecord` (``CalibrationQuality.session_frame``).
SESSION_FRAME_KEY = "session_frame"
#: Longest camera id or evidence name a session-frame record may hold.
_MAX_NAME = 64


def _problem(name: str, value: Any) -> str | None:
    """Why ``value`` is not a valid ``name`` field, or ``None``."""
    kind, lo, hi = QUALITY_BOUNDS[name]
    if kind is bool:
        return None if isinstance(value, (bool, np.bool_)) else f"{name}={value!r} is not true/false"
    if kind is str:
        ok = isinstance(value, str) and lo <= len(value) <= hi
        return None if ok else f"{name}={value!r} is not a text of {lo:g}-{hi:g} characters"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        return f"{name}={value!r} is not a number"
    if kind is int and value != int(value):
        return f"{name}={value!r} is not a whole number"
    if not (math.isfinite(value) and lo <= value <= hi):
        return f"{name}={value!r} is outside [{lo:g}, {hi:g}]"
    return None


@dataclass(frozen=True)
class SessionFrameRecord:
    """How one camera was tied to its session's court frame (``calibration.session_frame``).

    Attributes:
        tied: Tied to the court or to the session's main group of cameras; False: its
            end-for-end choice may be the mirror of the others'.
        tied_by: The evidence (``"protocol"``, ``"manual"``, ``"declared"``, ``"feet"``,
            ``"reference"``), or None.
        tied_to: The camera it is tied through, or None (tied to the court itself).
        turned: Its per-camera solve was replaced by the 180-degree twin.
    """

    tied: bool
    tied_by: str | None = None
    tied_to: str | None = None
    turned: bool = False

    def __post_init__(self) -> None:
        for name in ("tied", "turned"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"{SESSION_FRAME_KEY}.{name}={getattr(self, name)!r} is not true/false")
            object.__setattr__(self, name, bool(getattr(self, name)))
        for name in ("tied_by", "tied_to"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, str) and 1 <= len(value) <= _MAX_NAME):
                raise ValueError(f"{SESSION_FRAME_KEY}.{name}={value!r} is not a text of 1-{_MAX_NAME} characters")

    def to_json(self) -> dict[str, Any]:
        return {"tied": self.tied, "tied_by": self.tied_by, "tied_to": self.tied_to, "turned": self.turned}

    @classmethod
    def from_json(cls, d: Any) -> "SessionFrameRecord":
        """Raises ValueError (naming the field) on anything but the four fields of :meth:`to_json`."""
        if not isinstance(d, Mapping) or "tied" not in d or set(d) - {"tied", "tied_by", "tied_to", "turned"}:
            raise ValueError(f"{SESSION_FRAME_KEY}={d!r} is not an object of tied, tied_by, tied_to, turned")
        return cls(**d)


@dataclass(frozen=True)
class CalibrationQuality:
    """The quality fields of one camera's calibration (``None`` = not recorded).

    Attributes:
        rmse_px: Keypoint reprojection RMSE, pixels of the calibrated video.
        method: How it was calibrated (``"court_lines"``, ``"manual"``, ``"synthetic_truth"``, ...).
        intrinsics_source: Where the intrinsics prior came from (``"metadata"``, ``"given"``, ...).
        frames_used: Frames the background image was made from.
        n_points: Keypoints used.
        n_lines: Court lines with evidence.
        focal_prior_ratio: Refined focal length / prior.
        confidence: In [0, 1].
        principal_point_estimated: The calibration estimated the principal point.
        distortion_model: The radial distortion the calibration kept after its held-out test
            (``"none"``, ``"k1"``, ``"k1k2"``; ``"division -0.24"``, say, when the picture was
            calibrated straightened for a wide lens, see :mod:`caltennis_data.calibration.wide_lens`),
            or None when it was not tried.
        session_frame: How the camera was tied to its session's court frame (written by
            ``caltennis calibrate`` on a recording), or None.

    Raises:
        ValueError: A field of the wrong type or past :data:`QUALITY_BOUNDS`.

    Example:
        >>> CalibrationQuality(rmse_px=0.5, method="manual").to_json()
        {'rmse_px': 0.5, 'method': 'manual'}
    """

    rmse_px: float | None = None
    method: str | None = None
    intrinsics_source: str | None = None
    frames_used: int | None = None
    n_points: int | None = None
    n_lines: int | None = None
    focal_prior_ratio: float | None = None
    confidence: float | None = None
    principal_point_estimated: bool | None = None
    distortion_model: str | None = None
    session_frame: SessionFrameRecord | None = None

    def __post_init__(self) -> None:
        if self.session_frame is not None and not isinstance(self.session_frame, SessionFrameRecord):
            object.__setattr__(self, "session_frame", SessionFrameRecord.from_json(self.session_frame))
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or f.name == SESSION_FRAME_KEY:
                continue
            problem = _problem(f.name, value)
            if problem is not None:
                raise ValueError(problem)
            object.__setattr__(self, f.name, QUALITY_BOUNDS[f.name][0](value))  # plain Python types

    def to_json(self) -> dict[str, Any]:
        """The recorded fields, in field order, as written at the top of the calibration JSON."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}
        if self.session_frame is not None:
            out[SESSION_FRAME_KEY] = self.session_frame.to_json()
        return out

    @classmethod
    def from_json(cls, d: Mapping[str, Any], *, source: str = "<dict>") -> "CalibrationQuality":
        """The quality fields of a calibration JSON object (other keys ignored).

        Raises:
            FormatError: A field of the wrong type or out of bounds, naming ``source`` and the field.
        """
        try:
            return cls(**{k: d[k] for k in QUALITY_FIELDS if d.get(k) is not None})
        except ValueError as exc:
            raise FormatError(f"{source}: calibration quality field {exc}; re-run `caltennis calibrate`") from exc


#: The calibration JSON keys of the quality record: its fields, in the order they are written.
QUALITY_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(CalibrationQuality))
