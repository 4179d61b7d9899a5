"""Automatic camera calibration from the tennis court (and a manual fallback).

Stages, one module each: :mod:`~.background` (median of frames spread over the video),
:mod:`~.lines` (white-line pixels and straight lines), :mod:`~.match` (which image line is which
court line: hypothesis search, mirror and 180-degree ambiguities), :mod:`~.solve` (PnP / joint
refinement of pose and focal length against all line evidence), :mod:`~.pipeline` (per camera and
per recording, quality gates, outputs), :mod:`~.manual` (clicked keypoints), :mod:`~.report`
(overlay and court diagram PNGs). See docs/calibration.md.
"""

from caltennis_data.calibration.manual import calibrate_manual, load_manual_points
from caltennis_data.calibration.pipeline import (
    CalibrationResult,
    calibrate_camera,
    calibrate_image,
    calibrate_recording,
)

__all__ = ["CalibrationResult", "calibrate_camera", "calibrate_image", "calibrate_recording", "calibrate_manual",
           "load_manual_points"]
