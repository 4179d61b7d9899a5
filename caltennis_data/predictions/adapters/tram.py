"""TRAM (``hps/hps_track_{k}.npy`` + ``camera.npy``) to our format.

Each ``hps_track_{k}.npy`` holds (``np.load(..., allow_pickle=True).item()``) ``pred_rotmat``
(T, 24, 3, 3) SMPL rotations in the **camera** frame, ``pred_shape`` (T, 10), ``pred_trans``
(T, 1, 3) camera-frame translation and ``frame`` (T,) video frame indices. ``camera.npy`` holds the
SLAM camera-to-world (``world_cam_R/T``) and focal length: not used, we lift the camera-frame
output with the court calibration. Joints: from the user's SMPL model (``body_model``), or a
``pred_joints`` / ``joints_cam`` (T, 24, 3) entry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import PredictionError
from caltennis_data.predictions.adapters._common import (
    build_predictions,
    need_joints_message,
    params_to_joints,
    rotmats_to_axis_angle,
)
from caltennis_data.predictions.format import Predictions
from caltennis_data.units import Pathlike

__all__ = ["from_tram", "NATIVE_GLOB"]

NATIVE_GLOB = "hps_track_*.npy"


def from_tram(folder: Pathlike, session_id: str, camera_id: str, *, body_model: Pathlike | None = None,
              model_version: str = "", data: list[dict] | None = None) -> Predictions:
    """Convert the ``hps_track_*.npy`` files of one video (folder containing them, or ``hps/``)."""
    folder = Path(folder)
    src = str(folder)
    if data is None:
        hps = folder / "hps" if (folder / "hps").is_dir() else folder
        files = sorted(hps.glob(NATIVE_GLOB), key=lambda p: int(p.stem.rsplit("_", 1)[-1]) if p.stem.rsplit("_", 1)[-1].isdigit() else 0)
        if not files:
            raise PredictionError(f"{folder}: no {NATIVE_GLOB} files (TRAM's hps/ output)")
        data = [np.load(f, allow_pickle=True).item() for f in files]
    tracks = []
    for k, r in enumerate(data):
        missing = [key for key in ("pred_rotmat", "pred_shape", "pred_trans", "frame") if key not in r]
        if missing:
            raise PredictionError(f"{src}: track {k} lacks {missing}")
        rot = np.asarray(r["pred_rotmat"], float)
        n = rot.shape[0]
        aa = rotmats_to_axis_angle(rot)
        betas = np.asarray(r["pred_shape"], float).reshape(n, -1)
        tr = np.asarray(r["pred_trans"], float).reshape(n, 3)
        joints = r.get("joints_cam", r.get("pred_joints"))
        if joints is None:
            if body_model is None:
                raise PredictionError(need_joints_message(src, "TRAM"))
            joints = params_to_joints(body_model, "smpl", global_orient=aa[:, :3], body_pose=aa[:, 3:72],
                                      betas=betas, transl=tr, n_joints=24)
        tracks.append({"track_id": k, "frame_index": np.asarray(r["frame"]).reshape(-1),
                       "joints_cam": np.asarray(joints, float)[:, :24], "global_orient": aa[:, :3],
                       "body_pose": aa[:, 3:72], "betas": betas, "transl": tr})
    return build_predictions(model="TRAM", model_version=model_version, session_id=session_id, camera_id=camera_id,
                             joint_set="smpl24", tracks=tracks, source=src)
