"""Shared pieces of the native-output adapters: reading files, body-model joints, building records.

Body models are never shipped. Parameters become joints only through the optional ``smplx``
package with the user's own model files (``pip install 'caltennis-data[smpl]'``, then
``body_model="/path/to/models"``, the folder holding ``smpl/`` and/or ``smplx/``). Without them an
adapter uses joints present in the native output, and otherwise says exactly that.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from caltennis_data._optional import require_package
from caltennis_data.errors import PredictionError
from caltennis_data.geometry import matrix_to_axis_angle
from caltennis_data.predictions.format import Predictions, validate

__all__ = ["load_pickle", "load_torch", "params_to_joints", "build_predictions", "need_joints_message"]


def load_pickle(path: Path) -> Any:
    """A (joblib) pickle written by a model's demo script. Only open files you produced yourself:
    unpickling runs code."""
    try:
        import joblib  # WHAM writes with joblib.dump (possibly compressed)

        return joblib.load(path)
    except ImportError:
        with open(path, "rb") as fh:
            return pickle.load(fh)


def load_torch(path: Path) -> Any:
    """A ``torch.save`` file (GVHMR/GENMO results), tensors converted to numpy."""
    import torch

    obj = torch.load(path, map_location="cpu", weights_only=False)
    return _to_numpy(obj)


def _to_numpy(obj: Any) -> Any:
    if hasattr(obj, "detach"):
        return obj.detach().cpu().numpy()
    if isinstance(obj, dict):
        return {k: _to_numpy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_to_numpy(v) for v in obj)
    return obj


def need_joints_message(source: str, model: str) -> str:
    return (f"{source}: {model} output has SMPL parameters but no 3D joints; joints are computed with the "
            "'smplx' package and YOUR body-model files: pip install 'caltennis-data[smpl]' and pass "
            "body_model=/path/to/models (CLI: --body-model). Body models are never shipped.")


def params_to_joints(body_model: str | Path, model_type: str, *, global_orient: np.ndarray, body_pose: np.ndarray,
                     betas: np.ndarray, transl: np.ndarray, n_joints: int) -> np.ndarray:
    """Joints (N, n_joints, 3) of SMPL/SMPL-X parameters with the user's body model (via ``smplx``).

    Args:
        body_model: Folder with the user's model files (``smplx.create`` layout).
        model_type: ``"smpl"`` or ``"smplx"``.
        global_orient: (N, 3) axis-angle; body_pose (N, 69 SMPL | 63 SMPL-X); betas (N, B);
            transl (N, 3).
        n_joints: Joints to keep (24 SMPL, 22 or 55 SMPL-X).
    """
    smplx = require_package("smplx", "smpl", purpose="turning SMPL/SMPL-X parameters into joints")
    import torch

    n = len(global_orient)
    m = smplx.create(str(body_model), model_type=model_type, gender="neutral", num_betas=int(betas.shape[1]),
                     batch_size=n, use_pca=False)
    kw = dict(global_orient=torch.as_tensor(global_orient, dtype=torch.float32),
              body_pose=torch.as_tensor(body_pose, dtype=torch.float32),
              betas=torch.as_tensor(betas, dtype=torch.float32),
              transl=torch.as_tensor(transl, dtype=torch.float32))
    with torch.no_grad():
        out = m(**kw)
    return out.joints[:, :n_joints].cpu().numpy().astype(np.float64)


def rotmats_to_axis_angle(rotmat: np.ndarray) -> np.ndarray:
    """(N, K, 3, 3) -> (N, K * 3) axis-angle."""
    r = np.asarray(rotmat, float)
    return matrix_to_axis_angle(r).reshape(r.shape[0], -1)


def build_predictions(*, model: str, model_version: str, session_id: str, camera_id: str, joint_set: str,
                      tracks: list[dict[str, np.ndarray]], source: str) -> Predictions:
    """Stack per-track dicts (``frame_index``, ``joints_cam``, optional params) into one validated record."""
    if not tracks:
        raise PredictionError(f"{source}: no tracks in the {model} output")
    keys = ("transl", "global_orient", "body_pose", "betas", "vertices", "joint_conf")
    cols: dict[str, list] = {k: [] for k in ("frame_index", "track_id", "joints_cam") + keys}
    for tid, tr in enumerate(tracks):
        n = len(tr["frame_index"])
        cols["frame_index"].append(np.asarray(tr["frame_index"], np.int64))
        cols["track_id"].append(np.full(n, tr.get("track_id", tid), np.int64))
        cols["joints_cam"].append(np.asarray(tr["joints_cam"], float))
        for k in keys:
            cols[k].append(tr.get(k))
    arrays: dict[str, Any] = {k: np.concatenate(cols[k]) for k in ("frame_index", "track_id", "joints_cam")}
    for k in keys:
        if all(v is not None for v in cols[k]):
            arrays[k] = np.concatenate([np.asarray(v, float) for v in cols[k]])
    order = np.lexsort((arrays["track_id"], arrays["frame_index"]))
    arrays = {k: v[order] for k, v in arrays.items()}
    pred = Predictions(model=model, model_version=model_version, session_id=session_id, camera_id=camera_id,
                       joint_set=joint_set, info={"source": source, "adapter": model}, **arrays)
    return validate(pred)
