"""Shared pieces of the native-output adapters: reading files, body-model joints, building records.

Body models are never shipped. Parameters become joints only through the optional ``smplx``
package with the user's own model files (``pip install 'caltennis-data[smpl]'``, then
``body_model="/path/to/models"``, the folder holding ``smpl/`` and/or ``smplx/``). Without them an
adapter uses joints present in the native output, and otherwise says exactly that.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from caltennis_data._optional import require_package
from caltennis_data.errors import PredictionError
from caltennis_data.geometry import matrix_to_axis_angle
from caltennis_data.predictions.format import Predictions, validate
from caltennis_data.predictions.model_camera import MODEL_RULES, native_K_to_ours
from caltennis_data.predictions.safe_load import load_npy_object, load_pickle, load_torch

__all__ = [
    "load_pickle",
    "load_torch",
    "load_npy_object",
    "params_to_joints",
    "build_predictions",
    "need_joints_message",
    "explicit_camera",
    "camera_from_focal",
    "rule_camera",
    "focal_camera_or_rule",
    "rotmat_params",
    "joints_or_params",
]


def explicit_camera(K_native: np.ndarray, source: str, *, image_size: tuple[int, int] | None = None) -> dict[str, Any]:
    """Prediction fields for intrinsics read from a native file (``K`` in the model's pixel convention).

    The image size the model saw is ``image_size`` when given, else twice the principal point (every
    model puts it at the image centre); a principal point far from any centre needs ``image_size``.
    """
    K = np.asarray(K_native, dtype=np.float64)
    if K.ndim == 3:  # per frame (GVHMR/GENMO K_fullimg): one camera per video expected
        if len(K) == 0:
            raise PredictionError(f"{source}: empty intrinsics array")
        if np.max(np.abs(K - K[:1])) > 1e-6 * max(1.0, float(np.abs(K[0]).max())):
            raise PredictionError(
                f"{source}: the intrinsics change between frames; one camera per video is "
                "supported (a zooming video cannot be lifted with one calibration)"
            )
        K = K[0]
    K = native_K_to_ours(K.reshape(3, 3))
    size = image_size if image_size is not None else (int(round(2 * (K[0, 2] + 0.5))), int(round(2 * (K[1, 2] + 0.5))))
    return {"model_intrinsics": "explicit", "model_K": K, "model_image_size": tuple(size), "intrinsics_source": source}


def camera_from_focal(
    focal: Any, center: Any, source: str, *, image_size: tuple[int, int] | None = None
) -> dict[str, Any]:
    """Prediction fields for TRAM/PromptHMR's ``img_focal`` (scalar) and ``img_center`` (cx, cy)."""
    try:
        f = float(np.asarray(focal, dtype=np.float64).reshape(-1)[0])
        cx, cy = (float(v) for v in np.asarray(center, dtype=np.float64).reshape(2))
    except (TypeError, ValueError, IndexError):
        raise PredictionError(
            f"{source}: img_focal must be a number and img_center two numbers, got {focal!r}, {center!r}"
        ) from None
    return explicit_camera(np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]]), source, image_size=image_size)


def rule_camera(model: str, source: str) -> dict[str, Any]:
    """Prediction fields for a file without intrinsics: the model's documented rule (MODEL_RULES)."""
    return {
        "model_intrinsics": MODEL_RULES[model],
        "intrinsics_source": f"{source}: no intrinsics in the file; {model}'s demo rule '{MODEL_RULES[model]}'",
    }


def focal_camera_or_rule(
    camera: dict[str, Any] | None, model: str, source: str, *, keys: str = "", image_size: tuple[int, int] | None = None
) -> dict[str, Any]:
    """Prediction fields for a native camera dict with ``img_focal`` and ``img_center`` (TRAM's
    ``camera.npy``, PromptHMR's ``results["camera"]``; ``keys`` names where they sit in ``source``),
    or, when there is none (``camera`` None), the model's documented rule."""
    if camera is None:
        return rule_camera(model, source)
    where = f"{source}:{keys}img_focal,img_center"
    return camera_from_focal(camera["img_focal"], camera["img_center"], where, image_size=image_size)


def need_joints_message(source: str, model: str) -> str:
    return (
        f"{source}: {model} output has SMPL parameters but no 3D joints; joints are computed with the "
        "'smplx' package and YOUR body-model files: pip install 'caltennis-data[smpl]' and pass "
        "body_model=/path/to/models (CLI: --body-model). Body models are never shipped."
    )


def params_to_joints(
    body_model: str | Path,
    model_type: str,
    *,
    global_orient: np.ndarray,
    body_pose: np.ndarray,
    betas: np.ndarray,
    transl: np.ndarray,
    n_joints: int,
) -> np.ndarray:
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
    m = smplx.create(
        str(body_model),
        model_type=model_type,
        gender="neutral",
        num_betas=int(betas.shape[1]),
        batch_size=n,
        use_pca=False,
    )
    kw = dict(
        global_orient=torch.as_tensor(global_orient, dtype=torch.float32),
        body_pose=torch.as_tensor(body_pose, dtype=torch.float32),
        betas=torch.as_tensor(betas, dtype=torch.float32),
        transl=torch.as_tensor(transl, dtype=torch.float32),
    )
    with torch.no_grad():
        out = m(**kw)
    return out.joints[:, :n_joints].cpu().numpy().astype(np.float64)


def joints_or_params(
    joints: Any,
    params: dict[str, np.ndarray],
    source: str,
    model: str,
    body_model: str | Path | None,
    model_type: str,
    n_joints: int,
) -> np.ndarray:
    """The 3D joints of a native output: its own ``joints`` when it has them (not None), else those
    of its ``params`` (``global_orient``, ``body_pose``, ``betas``, ``transl``) with the user's body
    model (:func:`params_to_joints`); without a body model the error says how to get one."""
    if joints is None:
        if body_model is None:
            raise PredictionError(need_joints_message(source, model))
        joints = params_to_joints(body_model, model_type, **params, n_joints=n_joints)
    return np.asarray(joints, float)


def rotmat_params(rotmat: Any, betas: Any, transl: Any, *, body_joints: int) -> dict[str, np.ndarray]:
    """SMPL/SMPL-X parameters (axis-angle ``global_orient`` and ``body_pose`` of the first
    ``body_joints`` body joints, ``betas`` (N, B), ``transl`` (N, 3)) of per-frame rotation matrices
    (N, K, 3, 3), shape parameters and translation (TRAM, PromptHMR)."""
    rot = np.asarray(rotmat, float)
    n = rot.shape[0]
    aa = rotmats_to_axis_angle(rot)
    return {
        "global_orient": aa[:, :3],
        "body_pose": aa[:, 3 : 3 + 3 * body_joints],
        "betas": np.asarray(betas, float).reshape(n, -1),
        "transl": np.asarray(transl, float).reshape(n, 3),
    }


def rotmats_to_axis_angle(rotmat: np.ndarray) -> np.ndarray:
    """(N, K, 3, 3) -> (N, K * 3) axis-angle."""
    r = np.asarray(rotmat, float)
    return matrix_to_axis_angle(r).reshape(r.shape[0], -1)


def build_predictions(
    *,
    model: str,
    model_version: str,
    session_id: str,
    camera_id: str,
    joint_set: str,
    tracks: list[dict[str, np.ndarray]],
    source: str,
    camera: dict[str, Any],
) -> Predictions:
    """Stack per-track dicts (``frame_index``, ``joints_cam``, optional params) into one validated record.

    ``camera`` holds the model-camera fields (:func:`explicit_camera`, :func:`rule_camera`)."""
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
    pred = Predictions(
        model=model,
        model_version=model_version,
        session_id=session_id,
        camera_id=camera_id,
        joint_set=joint_set,
        info={"source": source, "adapter": model},
        **camera,
        **arrays,
    )
    return validate(pred)
