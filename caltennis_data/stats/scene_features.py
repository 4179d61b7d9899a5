"""The ten per-frame scene features of the failure analysis (paper, Table "Scene Descriptor
Features Extracted per Frame").

Pose features come from court-frame joints of the person and the camera's calibration; video
features from the camera's frames around the analysis frame. Every feature is documented with
its unit:

==============  ================================================================  ==========
feature         definition here                                                   unit
==============  ================================================================  ==========
motion          mean Farneback optical-flow magnitude inside the person's box,    px/frame
                frame t-1 -> t (at the analysis resolution, rescaled to full res)
acceleration    |motion(t) - motion(t-1)|                                         px/frame
depth           camera-frame z of the person's pelvis (the evaluation's pelvis,   m
                the hip mean by default)
cam_distance    distance from the camera centre to that pelvis                    m
scale           box height of the projected joints / focal length                 1
height          body height: head joint z minus the lowest ankle/toe z            m
joint_spread    RMS distance of the projected joints from their centroid          px
foreshortening  variance over limbs of (projected length / length * depth / f)    1
blur            variance of the Laplacian of the grey frame (sharpness)           grey^2
motion_blur     mean |frame(t) - frame(t-1)| inside the person's box              grey level
==============  ================================================================  ==========
"""

from __future__ import annotations

from typing import Callable, Sequence

import cv2
import numpy as np

from caltennis_data.evaluation.scene import pose_scene_features
from caltennis_data.geometry.camera import Camera

__all__ = ["SCENE_FEATURES", "pose_scene_features", "video_scene_features", "person_boxes"]

SCENE_FEATURES = (
    "motion",
    "acceleration",
    "depth",
    "cam_distance",
    "scale",
    "height",
    "joint_spread",
    "foreshortening",
    "blur",
    "motion_blur",
)


def person_boxes(joints_world: np.ndarray, camera: Camera, pad: float = 0.15) -> np.ndarray:
    """(N, 4) pixel boxes x1, y1, x2, y2 around the projected joints, padded by ``pad`` x size."""
    uv = camera.project(joints_world)
    lo, hi = np.nanmin(uv, axis=1), np.nanmax(uv, axis=1)
    size = (hi - lo) * pad
    return np.concatenate([lo - size, hi + size], axis=1)


def _crop(img: np.ndarray, box: np.ndarray, s: float) -> np.ndarray:
    h, w = img.shape[:2]
    x1, y1, x2, y2 = (np.asarray(box) * s).round().astype(int)
    x1, y1 = max(0, x1), max(0, y1)
    x2, y2 = min(w, max(x1 + 2, x2)), min(h, max(y1 + 2, y2))
    return img[y1:y2, x1:x2]


def video_scene_features(
    get_frames: Callable[[Sequence[int]], np.ndarray],
    frame_indices: np.ndarray,
    boxes: np.ndarray | None,
    full_width: int,
    analysis_width: int = 480,
) -> dict[str, np.ndarray]:
    """The video features at ``frame_indices`` (N,) of one camera.

    Args:
        get_frames: Callable returning (n, H, W, 3) uint8 RGB frames for a list of indices, e.g.
            ``VideoReader(path, size=(480, 270)).get_frames``.
        frame_indices: (N,) analysis frames; frames t-2..t are read for each.
        boxes: (N, 4) person boxes in full-resolution pixels, or None for whole frames.
        full_width: Width of the video in pixels (to rescale boxes and flow to full resolution).
        analysis_width: Width of the frames ``get_frames`` returns.
    """
    idx = np.asarray(frame_indices, dtype=np.int64)
    need = sorted({int(i) + d for i in idx for d in (-2, -1, 0) if int(i) + d >= 0})
    frames = dict(zip(need, get_frames(need))) if need else {}
    grey = {k: cv2.cvtColor(v, cv2.COLOR_RGB2GRAY) for k, v in frames.items()}
    s = analysis_width / float(full_width)
    out = {k: np.full(len(idx), np.nan) for k in ("motion", "acceleration", "blur", "motion_blur")}

    def flow_mag(a: int, b: int, box) -> float:
        if a not in grey or b not in grey:
            return float("nan")
        ga, gb = (grey[a], grey[b]) if box is None else (_crop(grey[a], box, s), _crop(grey[b], box, s))
        if min(ga.shape) < 8:
            return float("nan")
        flow = cv2.calcOpticalFlowFarneback(ga, gb, None, 0.5, 3, 9, 3, 5, 1.1, 0)
        return float(np.linalg.norm(flow, axis=-1).mean() / s)

    for n, t in enumerate(idx):
        t = int(t)
        box = None if boxes is None else boxes[n]
        if t not in grey or not np.all(np.isfinite(box if box is not None else 0.0)):
            continue
        out["blur"][n] = float(cv2.Laplacian(grey[t], cv2.CV_64F).var())
        m1 = flow_mag(t - 1, t, box)
        out["motion"][n] = m1
        out["acceleration"][n] = abs(m1 - flow_mag(t - 2, t - 1, box))
        if t - 1 in grey:
            a = grey[t].astype(np.int16) if box is None else _crop(grey[t], box, s).astype(np.int16)
            b = grey[t - 1].astype(np.int16) if box is None else _crop(grey[t - 1], box, s).astype(np.int16)
            out["motion_blur"][n] = float(np.abs(a - b).mean())
    return out
