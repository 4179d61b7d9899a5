"""GVHMR (``tools/demo/demo.py`` -> ``hmr4d_results.pt``) to our format.

One track per file: ``smpl_params_incam`` {``global_orient`` (L, 3), ``body_pose`` (L, 63),
``betas`` (L, 10), ``transl`` (L, 3)} are SMPL-X parameters in the **camera** frame (used);
``smpl_params_global`` is gravity-aligned with arbitrary heading (not used); ``K_fullimg`` the
intrinsics GVHMR assumed. Frame ``i`` of the arrays is video frame ``i``. Joints: SMPL-X 22 body
joints from the user's SMPL-X model (``body_model``), or a ``joints_cam`` (L, 22|55, 3) entry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import PredictionError
from caltennis_data.predictions.adapters._common import build_predictions, load_torch, need_joints_message, params_to_joints
from caltennis_data.predictions.format import Predictions
from caltennis_data.units import Pathlike

__all__ = ["from_gvhmr", "from_incam_params", "NATIVE_FILE"]

NATIVE_FILE = "hmr4d_results.pt"


def from_incam_params(d: dict, src: str, model: str, session_id: str, camera_id: str, *,
                      body_model: Pathlike | None, model_version: str) -> Predictions:
    """Shared by GVHMR and GENMO: a dict with ``smpl_params_incam`` (SMPL-X, camera frame)."""
    if "smpl_params_incam" not in d:
        raise PredictionError(f"{src}: no 'smpl_params_incam' (keys: {sorted(d)}); use the camera-frame output")
    p = d["smpl_params_incam"]
    missing = [k for k in ("global_orient", "body_pose", "betas", "transl") if k not in p]
    if missing:
        raise PredictionError(f"{src}: smpl_params_incam lacks {missing}")
    go = np.asarray(p["global_orient"], float).reshape(-1, 3)
    n = go.shape[0]
    bp = np.asarray(p["body_pose"], float).reshape(n, -1)
    betas = np.asarray(p["betas"], float).reshape(n, -1)
    tr = np.asarray(p["transl"], float).reshape(n, 3)
    joints = d.get("joints_cam")
    if joints is None:
        if body_model is None:
            raise PredictionError(need_joints_message(src, model))
        joints = params_to_joints(body_model, "smplx", global_orient=go, body_pose=bp[:, :63], betas=betas,
                                  transl=tr, n_joints=22)
    joints = np.asarray(joints, float)
    joint_set = "smplx55" if joints.shape[1] == 55 else "smplx22"
    frames = np.asarray(d.get("frame_ids", np.arange(n)))
    track = {"frame_index": frames, "joints_cam": joints[:, :55 if joint_set == "smplx55" else 22],
             "global_orient": go, "body_pose": bp, "betas": betas, "transl": tr}
    return build_predictions(model=model, model_version=model_version, session_id=session_id, camera_id=camera_id,
                             joint_set=joint_set, tracks=[track], source=src)


def from_gvhmr(path: Pathlike, session_id: str, camera_id: str, *, body_model: Pathlike | None = None,
               model_version: str = "", data: dict | None = None) -> Predictions:
    """Convert one video's ``hmr4d_results.pt`` (or its loaded ``data``) to :class:`Predictions`."""
    d = load_torch(Path(path)) if data is None else data
    return from_incam_params(d, str(path), "GVHMR", session_id, camera_id, body_model=body_model,
                             model_version=model_version)
