"""Rotation helpers: axis-angle, look-at camera rotations, and small perturbations."""

from __future__ import annotations

import numpy as np

__all__ = ["axis_angle_to_matrix", "matrix_to_axis_angle", "look_at", "rotation_angle_between"]


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for one or many rotation vectors.

    Args:
        rotvec: (..., 3) axis times angle in radians.

    Returns:
        (..., 3, 3) rotation matrices.

    Example:
        >>> np.round(axis_angle_to_matrix(np.array([0, 0, np.pi / 2])), 6)
        array([[ 0., -1.,  0.],
               [ 1.,  0.,  0.],
               [ 0.,  0.,  1.]])
    """
    r = np.asarray(rotvec, dtype=float)
    if r.shape[-1] != 3:
        raise ValueError(f"rotvec must have shape (..., 3), got {r.shape}")
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    safe = np.where(theta > 1e-12, theta, 1.0)
    k = r / safe
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    zero = np.zeros_like(kx)
    kmat = np.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], axis=-1).reshape(r.shape[:-1] + (3, 3))
    th = theta[..., None]
    eye = np.broadcast_to(np.eye(3), kmat.shape)
    out = eye + np.sin(th) * kmat + (1 - np.cos(th)) * (kmat @ kmat)
    return np.where(theta[..., None] > 1e-12, out, eye + _skew(r))


def _skew(v: np.ndarray) -> np.ndarray:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    return np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(v.shape[:-1] + (3, 3))


def matrix_to_axis_angle(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`axis_angle_to_matrix` for (..., 3, 3) rotations; returns (..., 3)."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=float)
    flat = R.reshape(-1, 3, 3)
    out = Rotation.from_matrix(flat).as_rotvec()
    return out.reshape(R.shape[:-2] + (3,))


def look_at(position: np.ndarray, target: np.ndarray, roll: float = 0.0, up: np.ndarray | None = None) -> np.ndarray:
    """World-to-camera rotation of a camera at ``position`` looking at ``target``.

    The camera frame is OpenCV's: x right, y down, z forward (optical axis). ``up`` (default +Z,
    the court's up) fixes the horizon; ``roll`` (radians) turns the camera about its optical axis,
    positive clockwise as seen from behind the camera.

    Returns:
        R_w2c, (3, 3), so that ``x_cam = R_w2c @ (x_world - position)``.
    """
    position, target = np.asarray(position, float), np.asarray(target, float)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    z = target - position
    if np.linalg.norm(z) < 1e-9:
        raise ValueError(f"target equals position {position.tolist()}")
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("the viewing direction is parallel to 'up'; give another up vector")
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])  # rows: camera axes in world coordinates
    if roll:
        c, s = np.cos(roll), np.sin(roll)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        R = Rz @ R
    return R


def rotation_angle_between(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Geodesic angle in radians between two rotation matrices."""
    c = (np.trace(np.asarray(Ra) @ np.asarray(Rb).T) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))
