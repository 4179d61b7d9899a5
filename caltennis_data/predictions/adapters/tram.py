"""TRAM (``results/<seq>/hps/hps_track_{k}.npy`` + ``results/<seq>/camera.npy``) to our format.

``scripts/estimate_humans.py`` saves each track with ``np.save`` of a dict of **torch tensors**
(a pickle behind an ``.npy`` header; read here with the restricted unpickler of
:mod:`caltennis_data.predictions.safe_load`): ``pred_rotmat`` (T, 24, 3, 3) SMPL rotations in the
**camera** frame, ``pred_shape`` (T, 10), ``pred_trans`` (T, 1, 3) camera-frame translation,
``pred_cam`` (T, 3), ``pred_pose`` (T, 144) 6-D rotations and ``frame`` (T,) 0-based video frame
indices. ``scripts/estimate_camera.py`` saves ``camera.npy`` (a dict of numpy values):
``img_focal`` (the focal length TRAM used: ``max(w, h)`` for a static camera,
``lib/camera/slam_utils.py::est_calib``) and ``img_center`` (cx, cy), read as the prediction's
``model_K``; ``pred_cam_R/T`` and ``world_cam_R/T`` (SLAM camera motion) are not used. Joints: from
the user's SMPL model (``body_model``), or a ``pred_joints`` / ``joints_cam`` (T, 24, 3) entry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import PredictionError
from caltennis_data.predictions.adapters._common import (
    build_predictions,
    focal_camera_or_rule,
    joints_or_params,
    load_npy_object,
    rotmat_params,
)
from caltennis_data.predictions.format import Predictions
from caltennis_data.units import Pathlike

__all__ = ["from_tram", "NATIVE_GLOB", "CAMERA_FILE"]

NATIVE_GLOB = "hps_track_*.npy"
CAMERA_FILE = "camera.npy"


def _track_number(path: Path) -> int:
    tail = path.stem.rsplit("_", 1)[-1]
    return int(tail) if tail.isdigit() else 0


def from_tram(
    folder: Pathlike,
    session_id: str,
    camera_id: str,
    *,
    body_model: Pathlike | None = None,
    model_version: str = "",
    data: list[dict] | None = None,
    camera: dict | None = None,
    image_size: tuple[int, int] | None = None,
) -> Predictions:
    """Convert one video's TRAM output folder (holding ``hps/`` and ``camera.npy``, or the ``hps`` files).

    ``data`` / ``camera`` replace the loaded track dicts and ``camera.npy`` dict.
    """
    folder = Path(folder)
    src = str(folder)
    hps = folder / "hps" if (folder / "hps").is_dir() else folder
    if data is None:
        files = sorted(hps.glob(NATIVE_GLOB), key=_track_number)
        if not files:
            raise PredictionError(f"{folder}: no {NATIVE_GLOB} files (TRAM's hps/ output)")
        data = [load_npy_object(f) for f in files]
    if camera is None:
        cam_file = next((p / CAMERA_FILE for p in (folder, hps.parent) if (p / CAMERA_FILE).is_file()), None)
        camera = load_npy_object(cam_file) if cam_file is not None else None
    if camera is not None and (not isinstance(camera, dict) or "img_focal" not in camera or "img_center" not in camera):
        raise PredictionError(f"{src}: {CAMERA_FILE} lacks 'img_focal' / 'img_center' (TRAM's camera.npy keys)")
    model_camera = focal_camera_or_rule(camera, "TRAM", CAMERA_FILE, image_size=image_size)
    tracks = []
    for k, r in enumerate(data):
        if not isinstance(r, dict):
            raise PredictionError(f"{src}: track {k} is a {type(r).__name__}, expected TRAM's dict")
        missing = [key for key in ("pred_rotmat", "pred_shape", "pred_trans", "frame") if key not in r]
        if missing:
            raise PredictionError(f"{src}: track {k} lacks {missing}")
        params = rotmat_params(r["pred_rotmat"], r["pred_shape"], r["pred_trans"], body_joints=23)
        native = r.get("joints_cam", r.get("pred_joints"))
        joints = joints_or_params(native, params, src, "TRAM", body_model, "smpl", 24)
        tracks.append(
            {
                "track_id": k,
                "frame_index": np.asarray(r["frame"]).reshape(-1),
                "joints_cam": joints[:, :24],
                **params,
            }
        )
    return build_predictions(
        model="TRAM",
        model_version=model_version,
        session_id=session_id,
        camera_id=camera_id,
        joint_set="smpl24",
        tracks=tracks,
        source=src,
        camera=model_camera,
    )
