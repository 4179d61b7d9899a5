"""Court and camera geometry in the court frame (see :mod:`caltennis_data.geometry.court`)."""

from caltennis_data.geometry.camera import Camera, load_camera, save_camera, stack_cameras
from caltennis_data.geometry.court import COURT, ITF, STANDARD_KEYPOINTS, CourtLine, CourtModel
from caltennis_data.geometry.intrinsics import IntrinsicsPrior, focal_px_from_35mm, intrinsics_prior
from caltennis_data.geometry.quality import CalibrationQuality
from caltennis_data.geometry.rotations import axis_angle_to_matrix, look_at, matrix_to_axis_angle

__all__ = [
    "Camera",
    "CalibrationQuality",
    "load_camera",
    "save_camera",
    "stack_cameras",
    "COURT",
    "ITF",
    "STANDARD_KEYPOINTS",
    "CourtLine",
    "CourtModel",
    "IntrinsicsPrior",
    "focal_px_from_35mm",
    "intrinsics_prior",
    "axis_angle_to_matrix",
    "look_at",
    "matrix_to_axis_angle",
]
