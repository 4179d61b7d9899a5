"""The pinhole camera: intrinsics, OpenCV distortion, court-frame extrinsics, calibration JSON.

Conventions:

* Extrinsics are **world-to-camera**: ``x_cam = R_w2c @ x_world + t_w2c``. The world is the
  court frame of :mod:`caltennis_data.geometry.court`; the camera frame is OpenCV's (x right,
  y down, z forward). Metres throughout.
* Distortion is OpenCV's ``(k1, k2, p1, p2[, k3])``; an empty list means none.
* Pixel coordinates have their origin at the *centre* of the top-left pixel, as in OpenCV.

Calibration JSON (one file per camera, ``calib/<camera>.json``), the schema the calibration tool
writes, the dataset packs and the synthetic truth uses::

    {"type": "caltennis.camera", "schema_version": 1, "camera_id": "W_01",
     "K": [[fx,0,cx],[0,fy,cy],[0,0,1]], "dist": [k1,k2,p1,p2,k3],
     "R_w2c": [[...],[...],[...]], "t_w2c": [tx,ty,tz], "width": 1920, "height": 1080,
     ... optional quality fields (rmse_px, method, ...), read into ``Camera.quality``,
     ... the synthetic truth's clock fields (offset_s, drift_ppm), read into ``Camera.clock``}

Any other top-level key is kept in ``Camera.extra`` and written back (a warning names it on load).

Files without ``type`` (as written by earlier CalTennis tooling, with only ``K``, ``R_w2c``,
``t_w2c``) are read too; missing ``dist`` means no distortion.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from caltennis_data._atomic import write_text_atomic
from caltennis_data._json import read_json_object
from caltennis_data.clock import SessionClock
from caltennis_data.errors import FormatError
from caltennis_data.geometry.quality import QUALITY_FIELDS, CalibrationQuality
from caltennis_data.units import Pathlike

__all__ = ["Camera", "CalibrationQuality", "CAMERA_JSON_TYPE", "load_camera", "save_camera", "stack_cameras"]

CAMERA_JSON_TYPE = "caltennis.camera"
_CORE_KEYS = {"type", "schema_version", "camera_id", "K", "dist", "R_w2c", "t_w2c", "width", "height"}
#: The synthetic truth's clock fields (``Camera.clock``).
CLOCK_KEYS = ("offset_s", "drift_ppm")
#: The optional quality fields of docs/formats.md (calibration) and the synthetic truth's clock fields.
QUALITY_KEYS = frozenset(QUALITY_FIELDS) | frozenset(CLOCK_KEYS)


def _as_matrix(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True, eq=False)
class Camera:
    """A calibrated camera.

    Attributes:
        K: (3, 3) intrinsic matrix, pixels.
        R_w2c: (3, 3) rotation, court frame to camera frame.
        t_w2c: (3,) translation, metres.
        width: Image width in pixels.
        height: Image height in pixels.
        dist: OpenCV distortion coefficients (0, 4, 5 values).
        camera_id: The camera's id within its session (e.g. ``"W_01"``), or ``""``.
        quality: How good the calibration is (:class:`~caltennis_data.geometry.quality.CalibrationQuality`).
        clock: The camera's clock, where the file records one (the synthetic truth does), else ``None``.
        extra: Any other fields of the calibration JSON, kept so they are written back.

    Example:
        >>> cam = Camera.from_look_at([0, -20, 1.65], [0, 0, 0], focal_px=1222.0)
        >>> np.round(cam.project(np.array([[0.0, 0.0, 0.0]])), 3)
        array([[959.5, 539.5]])
        >>> np.round(cam.centre, 3)
        array([  0.  , -20.  ,   1.65])
    """

    K: np.ndarray
    R_w2c: np.ndarray
    t_w2c: np.ndarray
    width: int
    height: int
    dist: tuple[float, ...] = ()
    camera_id: str = ""
    quality: CalibrationQuality = field(default_factory=CalibrationQuality)
    clock: SessionClock | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        K = _as_matrix(self.K, (3, 3), "K")
        R = _as_matrix(self.R_w2c, (3, 3), "R_w2c")
        t = _as_matrix(np.ravel(self.t_w2c) if np.size(self.t_w2c) == 3 else self.t_w2c, (3,), "t_w2c")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"focal lengths in K must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
        if not np.allclose(K[2], [0, 0, 1]):
            raise ValueError(f"the last row of K must be [0, 0, 1], got {K[2].tolist()}")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError(f"R_w2c must be a proper rotation (orthonormal, det +1), got det={np.linalg.det(R):.6f}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        dist = tuple(float(d) for d in np.ravel(self.dist))
        if len(dist) not in (0, 4, 5, 8):
            raise ValueError(f"dist must have 0, 4, 5 or 8 OpenCV coefficients, got {len(dist)}")
        if not all(np.isfinite(dist)):
            raise ValueError(f"dist must be finite, got {list(dist)}")
        for name, value in (("K", K), ("R_w2c", R), ("t_w2c", t)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        known = sorted(set(self.extra) & (_CORE_KEYS | QUALITY_KEYS))
        if known:
            raise ValueError(f"extra holds only unknown keys; {known} have their own fields (quality, clock)")

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_look_at(
        cls,
        position: Sequence[float],
        target: Sequence[float],
        focal_px: float,
        width: int = 1920,
        height: int = 1080,
        roll: float = 0.0,
        principal_point: Sequence[float] | None = None,
        camera_id: str = "",
    ) -> "Camera":
        """A distortion-free camera at ``position`` (court frame) looking at ``target``."""
        from caltennis_data.geometry.rotations import look_at

        R = look_at(np.asarray(position, float), np.asarray(target, float), roll=roll)
        cx, cy = principal_point if principal_point is not None else ((width - 1) / 2, (height - 1) / 2)
        K = np.array([[focal_px, 0, cx], [0, focal_px, cy], [0, 0, 1.0]])
        return cls(
            K=K, R_w2c=R, t_w2c=-R @ np.asarray(position, float), width=width, height=height, camera_id=camera_id
        )

    def with_pose(self, R_w2c: np.ndarray, t_w2c: np.ndarray) -> "Camera":
        """A copy with other extrinsics."""
        return replace(self, R_w2c=R_w2c, t_w2c=t_w2c)

    def with_intrinsics(self, K: np.ndarray, dist: Sequence[float] = ()) -> "Camera":
        """A copy with other intrinsics."""
        return replace(self, K=K, dist=tuple(dist))

    def with_quality(self, **fields: Any) -> "Camera":
        """A copy whose ``quality`` fields are updated with ``fields`` (names of ``CalibrationQuality``)."""
        return replace(self, quality=replace(self.quality, **fields))

    def with_extra(self, **fields: Any) -> "Camera":
        """A copy whose fields are updated with ``fields``: quality fields go to ``quality``,
        ``offset_s``/``drift_ppm`` to ``clock``, any other key to ``extra``."""
        quality, clock, extra = _split_fields(fields)
        if clock and self.clock is not None:
            clock = {"offset_s": self.clock.offset_s, "drift_ppm": self.clock.drift_ppm, **clock}
        return replace(
            self,
            quality=replace(self.quality, **quality),
            clock=_clock_of(clock) if clock else self.clock,
            extra={**self.extra, **extra},
        )

    # -- geometry -------------------------------------------------------------------------------
    @property
    def focal_px(self) -> float:
        """Mean focal length in pixels."""
        return float((self.K[0, 0] + self.K[1, 1]) / 2)

    @property
    def R_c2w(self) -> np.ndarray:
        """(3, 3) camera-to-world rotation."""
        return self.R_w2c.T

    @property
    def centre(self) -> np.ndarray:
        """(3,) camera centre in the court frame, metres."""
        return -self.R_w2c.T @ self.t_w2c

    @property
    def optical_axis(self) -> np.ndarray:
        """(3,) unit viewing direction in the court frame."""
        return self.R_w2c[2].copy()

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.width, self.height

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """Court-frame points (..., 3) to camera-frame points (..., 3)."""
        p = np.asarray(points, dtype=float)
        return p @ self.R_w2c.T + self.t_w2c

    def camera_to_world(self, points: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) to court-frame points (..., 3)."""
        p = np.asarray(points, dtype=float)
        return (p - self.t_w2c) @ self.R_w2c

    def project(self, points: np.ndarray, return_depth: bool = False):
        """Project court-frame points to pixels, applying distortion.

        Args:
            points: (..., 3) court-frame points, metres.
            return_depth: Also return the camera-frame depth (z) of each point.

        Returns:
            (..., 2) pixel coordinates (and (...,) depths). Points behind the camera get NaN pixels.
        """
        pc = self.world_to_camera(points)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = pc[..., 0] / z
            yn = pc[..., 1] / z
        xd, yd = self._distort(xn, yn)
        u = self.K[0, 0] * xd + self.K[0, 1] * yd + self.K[0, 2]
        v = self.K[1, 1] * yd + self.K[1, 2]
        uv = np.stack([u, v], axis=-1)
        uv[z <= 0] = np.nan
        return (uv, z) if return_depth else uv

    def _distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.dist:
            return x, y
        d = list(self.dist) + [0.0] * (8 - len(self.dist))
        k1, k2, p1, p2, k3, k4, k5, k6 = d
        r2 = x * x + y * y
        radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return xd, yd

    def unproject(self, pixels: np.ndarray) -> np.ndarray:
        """Unit viewing rays in the court frame through ``pixels`` (..., 2); returns (..., 3).

        Rays start at :attr:`centre`. Distortion is removed with OpenCV's iterative undistortion.
        """
        uv = np.asarray(pixels, dtype=float)
        flat = uv.reshape(-1, 2)
        if self.dist:
            import cv2

            xy = cv2.undistortPoints(flat.reshape(-1, 1, 2), self.K, np.asarray(self.dist)).reshape(-1, 2)
        else:
            Kinv = np.linalg.inv(self.K)
            h = np.concatenate([flat, np.ones((len(flat), 1))], axis=1) @ Kinv.T
            xy = h[:, :2] / h[:, 2:3]
        rays_c = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        rays_w = rays_c @ self.R_w2c  # R_c2w @ r for each row
        rays_w /= np.linalg.norm(rays_w, axis=1, keepdims=True)
        return rays_w.reshape(uv.shape[:-1] + (3,))

    def backproject_to_plane(self, pixels: np.ndarray, z: float = 0.0) -> np.ndarray:
        """Court-frame points where rays through ``pixels`` (..., 2) meet the plane Z = ``z``.

        Rays that point away from the plane (above the horizon) give NaN.
        """
        rays = self.unproject(pixels)
        c = self.centre
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (z - c[2]) / rays[..., 2]
        s = np.where(s > 0, s, np.nan)
        return c + rays * s[..., None]

    def ground_footprint(self, max_range: float = 60.0, samples_per_edge: int = 32) -> np.ndarray:
        """The part of the ground plane (Z = 0) the image sees, as a polygon (N, 2) in X, Y.

        The image border is sampled, each sample's ray is cut with the ground; rays at or above
        the horizon are clipped at ``max_range`` metres from the camera along the ground.
        """
        w, h = self.width - 1, self.height - 1
        t = np.linspace(0, 1, samples_per_edge, endpoint=False)
        border = np.concatenate(
            [
                np.stack([t * w, np.zeros_like(t)], 1),
                np.stack([np.full_like(t, w), t * h], 1),
                np.stack([w - t * w, np.full_like(t, h)], 1),
                np.stack([np.zeros_like(t), h - t * h], 1),
            ]
        )
        rays = self.unproject(border)
        c = self.centre
        out = []
        for r in rays:
            horiz = np.hypot(r[0], r[1])
            if r[2] < -1e-9:
                s = -c[2] / r[2]
                if s * horiz <= max_range:
                    out.append(c[:2] + r[:2] * s)
                    continue
            if horiz > 1e-9:
                out.append(c[:2] + r[:2] / horiz * max_range)
        return np.asarray(out)

    def sees(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean mask (...,): in front of the camera and inside the image (with ``margin`` px)."""
        uv, z = self.project(points, return_depth=True)
        with np.errstate(invalid="ignore"):
            inside = (
                (uv[..., 0] >= -0.5 + margin)
                & (uv[..., 0] <= self.width - 0.5 - margin)
                & (uv[..., 1] >= -0.5 + margin)
                & (uv[..., 1] <= self.height - 0.5 - margin)
            )
        return inside & (z > 0)

    # -- serialization --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The calibration JSON object (see the module docstring)."""
        d: dict[str, Any] = {
            "type": CAMERA_JSON_TYPE,
            "schema_version": 1,
            "camera_id": self.camera_id,
            "K": self.K.tolist(),
            "dist": list(self.dist),
            "R_w2c": self.R_w2c.tolist(),
            "t_w2c": self.t_w2c.tolist(),
            "width": self.width,
            "height": self.height,
        }
        if self.clock is not None:
            d.update(offset_s=self.clock.offset_s, drift_ppm=self.clock.drift_ppm)
        d.update(self.quality.to_json())
        d.update(self.extra)
        return d

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], *, source: str = "<dict>", width: int | None = None, height: int | None = None
    ) -> "Camera":
        """Read a calibration JSON object; ``source`` names it in errors.

        ``width``/``height`` fill in files from older tooling that lack them.
        """
        kind = d.get("type", CAMERA_JSON_TYPE)
        if kind != CAMERA_JSON_TYPE:
            raise FormatError(f"{source}: 'type' is {kind!r}, expected {CAMERA_JSON_TYPE!r}")
        version = d.get("schema_version", 1)
        if version != 1:
            raise FormatError(
                f"{source}: camera schema_version {version} is newer than this caltennis-data "
                "understands (1); upgrade with: pip install -U caltennis-data"
            )
        missing = [k for k in ("K", "R_w2c", "t_w2c") if k not in d]
        w, h = d.get("width", width), d.get("height", height)
        if w is None or h is None:
            missing += [k for k in ("width", "height") if d.get(k) is None]
        if missing:
            raise FormatError(f"{source}: calibration is missing {missing}; it needs K, R_w2c, t_w2c, width, height")
        quality = CalibrationQuality.from_json(d, source=source)
        try:
            clock = _clock_of(d)
            return cls(
                K=d["K"],
                R_w2c=d["R_w2c"],
                t_w2c=d["t_w2c"],
                width=int(w),
                height=int(h),
                dist=tuple(d.get("dist") or ()),
                camera_id=str(d.get("camera_id", "")),
                quality=quality,
                clock=clock,
                extra={k: v for k, v in d.items() if k not in _CORE_KEYS and k not in QUALITY_KEYS},
            )
        except (ValueError, TypeError) as exc:
            raise FormatError(f"{source}: invalid calibration: {exc}") from exc


def _split_fields(fields: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``fields`` as (quality fields, clock fields, other keys)."""
    quality = {k: v for k, v in fields.items() if k in QUALITY_FIELDS}
    clock = {k: v for k, v in fields.items() if k in CLOCK_KEYS}
    core = sorted(set(fields) & _CORE_KEYS)
    if core:
        raise ValueError(f"{core} are the camera's own fields, not extra ones")
    return quality, clock, {k: v for k, v in fields.items() if k not in quality and k not in clock}


def _clock_of(d: Mapping[str, Any]) -> SessionClock | None:
    """The clock fields of a calibration JSON object (``drift_ppm`` defaults to 0), or ``None``."""
    if d.get("offset_s") is None:
        if d.get("drift_ppm") is not None:
            raise ValueError("drift_ppm is given without offset_s")
        return None
    drift = d.get("drift_ppm")
    return SessionClock(d["offset_s"], 0.0 if drift is None else drift)


def save_camera(camera: Camera, path: Pathlike, **fields: Any) -> Path:
    """Write ``camera`` as calibration JSON atomically (temporary name, then rename).

    ``fields`` update the camera first (:meth:`Camera.with_extra`: quality, clock or other fields).
    """
    data = camera.with_extra(**fields).to_dict() if fields else camera.to_dict()
    return write_text_atomic(path, json.dumps(data, indent=2) + "\n")


def load_camera(path: Pathlike, *, width: int | None = None, height: int | None = None) -> Camera:
    """Read a calibration JSON file. The camera id defaults to the file stem."""
    path = Path(path)
    data = read_json_object(
        path, "calibration file", error=FormatError, hint="; re-run `caltennis calibrate` or fix the file"
    )
    unknown = set(data) - _CORE_KEYS - QUALITY_KEYS
    if unknown and data.get("type") == CAMERA_JSON_TYPE:
        # Not an error: quality fields grow over time. Kept in Camera.extra.
        warnings.warn(f"{path}: keeping unknown calibration keys {sorted(unknown)} in Camera.extra", stacklevel=2)
    cam = Camera.from_dict(data, source=str(path), width=width, height=height)
    if not cam.camera_id:
        cam = replace(cam, camera_id=path.stem)
    return cam


def stack_cameras(cameras: Sequence[Camera]) -> dict[str, np.ndarray]:
    """Batched arrays for ``V`` cameras: ``K`` (V,3,3), ``R_w2c`` (V,3,3), ``t_w2c`` (V,3),
    ``dist`` (V,5) zero-padded, ``image_size`` (V,2) as (width, height)."""
    V = len(cameras)
    dist = np.zeros((V, 5))
    for i, c in enumerate(cameras):
        dist[i, : min(5, len(c.dist))] = c.dist[:5]
    return {
        "K": np.stack([c.K for c in cameras]) if V else np.zeros((0, 3, 3)),
        "R_w2c": np.stack([c.R_w2c for c in cameras]) if V else np.zeros((0, 3, 3)),
        "t_w2c": np.stack([c.t_w2c for c in cameras]) if V else np.zeros((0, 3)),
        "dist": dist,
        "image_size": np.array([[c.width, c.height] for c in cameras], dtype=np.int64).reshape(V, 2),
    }
