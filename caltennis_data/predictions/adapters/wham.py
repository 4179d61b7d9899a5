"""WHAM (``demo.py --save_pkl`` -> ``wham_output.pkl``) to our format.

The file is ``joblib.dump`` of a ``defaultdict(dict)`` ``{track_id: {...}}`` (WHAM ``demo.py``),
read here with the restricted unpickler of :mod:`caltennis_data.predictions.safe_load`. Per track:
``pose`` (T, 72) float32 SMPL axis-angle in the **camera** frame (root orientation + 23 body
joints), ``trans`` (T, 3) camera-frame translation, ``pose_world`` / ``trans_world``
(gravity-aligned, arbitrary heading: not used; the court calibration lifts the camera-frame
output), ``betas`` (T, 10), ``verts`` (T, 6890, 3) camera-frame vertices and ``frame_ids`` (T,)
0-based video frame indices. SMPL 24 joints come from the parameters with the user's SMPL model
(``body_model``), or from a ``joints`` / ``joints_cam`` (T, 24, 3) key when the export added one.

The file holds no intrinsics: WHAM's demo assumes ``f = sqrt(w^2 + h^2)`` with the principal
point at the image centre (``lib/utils/imutils.py::compute_cam_intrinsics``), recorded as
``model_intrinsics="diagonal"``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import PredictionError
from caltennis_data.predictions.adapters._common import (
    build_predictions,
    joints_or_params,
    load_pickle,
    rule_camera,
)
from caltennis_data.predictions.format import Predictions
from caltennis_data.units import Pathlike

__all__ = ["from_wham", "NATIVE_FILE"]

NATIVE_FILE = "wham_output.pkl"


def from_wham(
    path: Pathlike,
    session_id: str,
    camera_id: str,
    *,
    body_model: Pathlike | None = None,
    model_version: str = "",
    data: dict | None = None,
) -> Predictions:
    """Convert one video's ``wham_output.pkl`` (or its loaded ``data``) to :class:`Predictions`."""
    src = str(path)
    d = load_pickle(Path(path)) if data is None else data
    if not isinstance(d, dict) or not d:
        raise PredictionError(
            f"{src}: expected a dict {{track_id: results}} as WHAM's demo writes, got {type(d).__name__}"
        )
    tracks = []
    for tid, r in sorted(d.items(), key=lambda kv: str(kv[0])):
        if not isinstance(r, dict):
            raise PredictionError(f"{src}: track {tid} is a {type(r).__name__}, expected a dict of arrays")
        missing = [k for k in ("pose", "trans", "frame_ids") if k not in r]
        if missing:
            raise PredictionError(
                f"{src}: track {tid} lacks {missing} (WHAM keys: pose, trans, betas, verts, frame_ids)"
            )
        frames = np.asarray(r["frame_ids"]).reshape(-1)
        n = len(frames)
        pose = np.asarray(r["pose"], float).reshape(n, -1)
        betas = np.asarray(r.get("betas", np.zeros(10)), float)
        betas = np.broadcast_to(betas, (n, betas.shape[-1])).copy()
        trans = np.asarray(r["trans"], float).reshape(n, 3)
        params = {"global_orient": pose[:, :3], "body_pose": pose[:, 3:72], "betas": betas, "transl": trans}
        joints = joints_or_params(r.get("joints_cam", r.get("joints")), params, src, "WHAM", body_model, "smpl", 24)
        verts = r.get("verts")
        tracks.append(
            {
                "track_id": int(tid) if str(tid).lstrip("-").isdigit() else len(tracks),
                "frame_index": frames,
                "joints_cam": joints[:, :24],
                **params,
                "vertices": None if verts is None else np.asarray(verts, float),
            }
        )
    return build_predictions(
        model="WHAM",
        model_version=model_version,
        session_id=session_id,
        camera_id=camera_id,
        joint_set="smpl24",
        tracks=tracks,
        source=src,
        camera=rule_camera("WHAM", NATIVE_FILE),
    )
