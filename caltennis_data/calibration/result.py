"""The result of calibrating one camera: the camera, its quality figures and where they came from.

Both the automatic court calibration (:mod:`~.pipeline`) and the manual one (:mod:`~.manual`)
return a :class:`CalibrationResult`; :meth:`CalibrationResult.save` writes the camera JSON.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from caltennis_data.geometry.camera import Camera, save_camera
from caltennis_data.geometry.intrinsics import IntrinsicsPrior
from caltennis_data.units import Pathlike

__all__ = ["CalibrationResult", "CALIBRATION_RESULT_TYPE"]

CALIBRATION_RESULT_TYPE = "caltennis.calibration_result"


@dataclass(frozen=True)
class CalibrationResult:
    """One calibrated camera and how good the calibration is.

    Attributes:
        camera_id: The camera's id.
        camera: The calibrated camera; its ``quality`` holds the quality fields written to JSON.
        rmse_px: Keypoint reprojection RMSE, pixels of this video.
        line_rmse_px: RMS distance of the line pixels to the projected court lines, pixels.
        n_points: Keypoints used.
        n_lines: Court lines with evidence.
        focal_prior_ratio: Refined focal length / prior.
        confidence: In [0, 1] (see :func:`~caltennis_data.calibration.verify.labelling_confidence`).
        method: ``"court_lines"`` or ``"manual"``.
        intrinsics: The intrinsics prior used (and its source).
        frames_used: PTS (seconds) of the frames the background was made from.
        end_for_end_flipped: The 180-degree twin was chosen (see docs/calibration.md).
        placement_distance_m: Horizontal distance from the protocol's placement (None if unknown).
        keypoints: Observed keypoints, name -> (x, y) pixel, named in the returned camera's court
            frame (after the 180-degree convention).
        runtime_s: Wall time of the calibration.
        warnings: Findings that did not stop the calibration (e.g. a camera away from its protocol
            placement or height, a given focal length the court disagrees with).
        line_support: Model line -> share of its visible length with line evidence (the lines in view).
        unexplained_frac: Share of the long detected lines inside the projected court that lie
            along no model line (see :data:`~caltennis_data.calibration.verify.MAX_UNEXPLAINED`).
    """

    camera_id: str
    camera: Camera
    rmse_px: float
    line_rmse_px: float
    n_points: int
    n_lines: int
    focal_prior_ratio: float
    confidence: float
    method: str
    intrinsics: IntrinsicsPrior
    frames_used: tuple[float, ...] = ()
    end_for_end_flipped: bool = False
    placement_distance_m: float | None = None
    keypoints: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    runtime_s: float = 0.0
    warnings: tuple[str, ...] = ()
    line_support: Mapping[str, float] = field(default_factory=dict)
    unexplained_frac: float = 0.0

    @property
    def position(self) -> np.ndarray:
        """(3,) camera centre in the court frame, metres."""
        return self.camera.centre

    @property
    def height_m(self) -> float:
        """Camera height above the court, metres."""
        return float(self.camera.centre[2])

    @property
    def heading_deg(self) -> float:
        """Horizontal viewing direction, degrees from +X towards +Y."""
        a = self.camera.optical_axis
        return float(np.degrees(np.arctan2(a[1], a[0])))

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": CALIBRATION_RESULT_TYPE,
            "camera_id": self.camera_id,
            "ok": True,
            "rmse_px": self.rmse_px,
            "line_rmse_px": self.line_rmse_px,
            "n_points": self.n_points,
            "n_lines": self.n_lines,
            "focal_prior_ratio": self.focal_prior_ratio,
            "confidence": self.confidence,
            "method": self.method,
            "intrinsics": self.intrinsics.to_dict(),
            "frames_used": list(self.frames_used),
            "position_m": self.position.tolist(),
            "height_m": self.height_m,
            "heading_deg": self.heading_deg,
            "focal_px": self.camera.focal_px,
            "dist": list(self.camera.dist),
            "end_for_end_flipped": self.end_for_end_flipped,
            "placement_distance_m": self.placement_distance_m,
            "keypoints": {k: list(v) for k, v in self.keypoints.items()},
            "runtime_s": self.runtime_s,
            "warnings": list(self.warnings),
            "line_support": dict(self.line_support),
        }

    def save(self, path: Pathlike) -> Path:
        """Write the calibration JSON (``caltennis_data.geometry.camera`` schema) atomically."""
        return save_camera(self.camera, path)
