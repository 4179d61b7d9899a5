"""GVHMR (``tools/demo/demo.py`` -> ``hmr4d_results.pt``) to our format.

``torch.save`` of one track (read with ``torch.load(weights_only=True)``): ``smpl_params_incam``
{``global_orient`` (L, 3), ``body_pose`` (L, 63), ``betas`` (L, 10), ``transl`` (L, 3)} are
SMPL-X parameters in the **camera** frame (used); ``smpl_params_global`` is gravity-aligned with
arbitrary heading (not used); ``K_fullimg`` (L, 3, 3) the intrinsics GVHMR assumed
(``estimate_K``: ``f = sqrt(w^2 + h^2)``, principal point ``(w / 2, h / 2)``), recorded as the
prediction's ``model_K``. Frame ``i`` of the arrays is video frame ``i``. Joints: SMPL-X 22 body
joints from the user's SMPL-X model (``body_model``), or a ``joints_cam`` (L, 22|55, 3) entry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import PredictionError
from caltennis_data.predictions.adapters._common import (
    build_predictions,
    explicit_camera,
    joints_or_params,
    load_torch,
    rule_camera,
)
from caltennis_data.predictions.format import Predictions
from caltennis_data.units import Pathlike

__all__ = ["from_gvhmr", "from_incam_params", "NATIVE_FILE"]

NATIVE_FILE = "hmr4d_results.pt"


def from_incam_params(
    d: dict,
    src: str,
    model: str,
    session_id: str,
    camera_id: str,
    *,
    body_model: Pathlike | None,
    model_version: str,
    params_key: str = "smpl_params_incam",
    image_size: tuple[int, int] | None = None,
) -> Predictions:
    """Shared by GVHMR and GENMO: a dict with camera-frame SMPL-X parameters and ``K_fullimg``."""
    if not isinstance(d, dict) or params_key not in d:
        keys = sorted(d) if isinstance(d, dict) else type(d).__name__
        raise PredictionError(f"{src}: no {params_key!r} (keys: {keys}); use the camera-frame output")
    p = d[params_key]
    missing = [k for k in ("global_orient", "body_pose", "transl") if k not in p]
    if missing:
        raise PredictionError(f"{src}: {params_key} lacks {missing}")
    go = np.asarray(p["global_orient"], float).reshape(-1, 3)
    n = go.shape[0]
    bp = np.asarray(p["body_pose"], float).reshape(n, -1)
    betas = np.asarray(p["betas"], float).reshape(n, -1) if "betas" in p else np.zeros((n, 10))
    tr = np.asarray(p["transl"], float).reshape(n, 3)
    params = {"global_orient": go, "body_pose": bp[:, :63], "betas": betas, "transl": tr}
    joints = joints_or_params(d.get("joints_cam"), params, src, model, body_model, "smplx", 22)
    joint_set = "smplx55" if joints.shape[1] == 55 else "smplx22"
    frames = np.asarray(d.get("frame_ids", np.arange(n))).reshape(-1)
    track = {
        "frame_index": frames,
        "joints_cam": joints[:, : 55 if joint_set == "smplx55" else 22],
        "global_orient": go,
        "body_pose": bp,
        "betas": betas,
        "transl": tr,
    }
    name = Path(src).name
    camera = (
        explicit_camera(d["K_fullimg"], f"{name}:K_fullimg", image_size=image_size)
        if "K_fullimg" in d
        else rule_camera(model, name)
    )
    return build_predictions(
        model=model,
        model_version=model_version,
        session_id=session_id,
        camera_id=camera_id,
        joint_set=joint_set,
        tracks=[track],
        source=src,
        camera=camera,
    )


def from_gvhmr(
    path: Pathlike,
    session_id: str,
    camera_id: str,
    *,
    body_model: Pathlike | None = None,
    model_version: str = "",
    data: dict | None = None,
    image_size: tuple[int, int] | None = None,
) -> Predictions:
    """Convert one video's ``hmr4d_results.pt`` (or its loaded ``data``) to :class:`Predictions`.

    ``image_size`` (width, height) of the video GVHMR ran on, when its principal point is not the
    image centre (by default the size is twice the principal point of ``K_fullimg``).
    """
    d = load_torch(Path(path)) if data is None else data
    return from_incam_params(
        d,
        str(path),
        "GVHMR",
        session_id,
        camera_id,
        body_model=body_model,
        model_version=model_version,
        image_size=image_size,
    )
