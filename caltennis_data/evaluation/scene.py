"""Per-view pose descriptors of a scene (for the failure analysis): depth, distance, apparent
scale, body height, joint spread and foreshortening of a person seen by one camera.

They live here, below the statistics layer, because the evaluation writes them into every
``per_frame.parquet`` row; :mod:`caltennis_data.stats.scene_features` documents their units.
"""

from __future__ import annotations

import numpy as np

from caltennis_data.evaluation.metrics import pelvis_joints, pelvis_position
from caltennis_data.geometry.camera import Camera

__all__ = ["pose_scene_features"]

# SMPL-24 limbs used for foreshortening: (proximal, distal).
_LIMBS = ((1, 4), (4, 7), (2, 5), (5, 8), (16, 18), (18, 20), (17, 19), (19, 21), (0, 12))


def pose_scene_features(
    joints_world: np.ndarray, camera: Camera, pelvis: tuple[int, ...] | None = None
) -> dict[str, np.ndarray]:
    """The pose features for (N, J, 3) court-frame joints (SMPL/SMPL-X body order) seen by ``camera``.

    Args:
        joints_world: (N, J, 3) court frame, m.
        camera: The view.
        pelvis: Joint indices whose mean is the person's position (``depth``, ``cam_distance``);
            None = the hips (:func:`~caltennis_data.evaluation.metrics.pelvis_joints`), the
            evaluation's default pelvis.

    Returns:
        ``depth``, ``cam_distance``, ``scale``, ``height``, ``joint_spread``, ``foreshortening``, each (N,);
        definitions and units in :mod:`caltennis_data.stats.scene_features`.
    """
    j = np.asarray(joints_world, dtype=float)
    if j.ndim != 3 or j.shape[1] < 22 or j.shape[2] != 3:
        raise ValueError(f"joints_world must have shape (N, J >= 22, 3) in SMPL/SMPL-X body order, got {j.shape}")
    uv, z = camera.project(j, return_depth=True)
    f = camera.focal_px
    if np.isfinite(uv).all():  # every joint in front of the camera (the usual case): plain reductions
        rows = np.ascontiguousarray(uv[..., 1])  # reducing a contiguous (N, J) is much faster than axis 1 of (N, J, 2)
        lo_v, hi_v = rows.min(axis=1), rows.max(axis=1)
        w = np.full(j.shape[1], 1.0 / j.shape[1])
        centroid = np.matmul(w, uv)[:, None, :]
        spread = np.sqrt(((uv - centroid) ** 2).sum(-1) @ w)
    else:
        lo_v, hi_v = np.nanmin(uv[..., 1], axis=1), np.nanmax(uv[..., 1], axis=1)
        centroid = np.nanmean(uv, axis=1, keepdims=True)
        spread = np.sqrt(np.nanmean(((uv - centroid) ** 2).sum(-1), axis=1))
    ratios = []
    for a, b in _LIMBS:
        length = np.linalg.norm(j[:, b] - j[:, a], axis=-1)
        proj = np.linalg.norm(uv[:, b] - uv[:, a], axis=-1)
        zmid = (z[:, a] + z[:, b]) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios.append(proj * zmid / (f * length))
    feet = j[:, [7, 8, 10, 11], 2].min(axis=1)
    position = pelvis_position(j, pelvis_joints("hips") if pelvis is None else pelvis)
    return {
        "depth": camera.world_to_camera(position)[:, 2],
        "cam_distance": np.linalg.norm(position - camera.centre, axis=-1),
        "scale": (hi_v - lo_v) / f,
        "height": j[:, 15, 2] - feet,
        "joint_spread": spread,
        "foreshortening": np.nanvar(np.stack(ratios, axis=1), axis=1),
    }
