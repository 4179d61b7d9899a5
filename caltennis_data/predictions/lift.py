"""Camera frame -> court frame, for joints, vertices and SMPL parameters.

With the calibration ``x_cam = R_w2c x_court + t_w2c`` of :class:`~caltennis_data.geometry.Camera`,
a camera-frame point maps to the court with ``x_court = R_c2w (x_cam - t_w2c)``.

SMPL/SMPL-X parameters rotate about the body model's rest pelvis ``J0(beta)`` (not the origin),
so a rigid transform ``x' = R x + t`` of the posed body changes the parameters to

    global_orient' = R global_orient,   transl' = R (transl + J0) + t - J0,

never the naive ``transl' = R transl + t`` (which is wrong by ``(R - I) J0``, ~0.7 m for a
camera-to-court rotation; ``../shared/reference/pose_metrics.md`` §5).
"""

from __future__ import annotations


import numpy as np

from caltennis_data.geometry import Camera, axis_angle_to_matrix, matrix_to_axis_angle
from caltennis_data.predictions.format import Predictions

__all__ = ["lift_points", "transform_smpl_params", "lift_predictions"]


def lift_points(points_cam: np.ndarray, camera: Camera) -> np.ndarray:
    """Camera-frame points (..., 3) to the court frame (..., 3), metres."""
    return camera.camera_to_world(points_cam)


def transform_smpl_params(global_orient: np.ndarray, transl: np.ndarray, R: np.ndarray, t: np.ndarray,
                          pelvis_rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply the rigid transform ``x' = R x + t`` to SMPL ``global_orient`` and ``transl``.

    Args:
        global_orient: (N, 3) axis-angle.
        transl: (N, 3) metres.
        R: (3, 3) rotation; t: (3,) translation.
        pelvis_rest: (3,) or (N, 3) the rest-pose pelvis joint ``J0(beta)`` of the body model
            (from the model's joint regressor applied to the shaped template; the posed pelvis
            equals ``transl + J0``).

    Returns:
        (global_orient', transl'), each (N, 3).
    """
    go = np.asarray(global_orient, float).reshape(-1, 3)
    tr = np.asarray(transl, float).reshape(-1, 3)
    R = np.asarray(R, float)
    t = np.asarray(t, float).reshape(3)
    j0 = np.broadcast_to(np.asarray(pelvis_rest, float), tr.shape)
    go_new = matrix_to_axis_angle(R @ axis_angle_to_matrix(go))
    tr_new = (tr + j0) @ R.T + t - j0
    return go_new, tr_new


def lift_predictions(pred: Predictions, camera: Camera) -> dict[str, np.ndarray]:
    """Court-frame arrays of a prediction record: ``joints`` (N, J, 3) and ``vertices`` (or None).

    SMPL parameters are not lifted here (the metrics compare joints); use
    :func:`transform_smpl_params` with the body model's ``J0`` for that.
    """
    return {
        "joints": lift_points(pred.joints_cam, camera),
        "vertices": None if pred.vertices is None else lift_points(pred.vertices, camera),
    }


