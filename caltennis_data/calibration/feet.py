"""The players' feet on the ground as each camera sees them, at synchronized times.

Evidence for the court's end-for-end choice (:mod:`~caltennis_data.calibration.session_frame`):
two cameras in the same convention see the same people's feet on the same ground points; with one
turned to its twin, that camera's feet land at the mirror points. A foot is the bottom of a
foreground blob (a frame minus the median background the calibration made) projected on the
ground, kept only where the camera places it well; times come from ``sync.json``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from caltennis_data.calibration.match import ROT_Z_180
from caltennis_data.errors import CaltennisError
from caltennis_data.geometry.camera import Camera
from caltennis_data.recording import SYNC_FILE
from caltennis_data.units import Pathlike

__all__ = ["GroundTrack", "foot_pixels", "ground_track", "relation_cost", "sample_times", "sync_offsets"]

log = logging.getLogger(__name__)

#: Feet: frames sampled at this rate over at most this long a window shared by the cameras.
FEET_RATE_HZ, FEET_WINDOW_S = 10.0, 6.0
#: A ground distance is counted at most this (metres): a player one camera sees and the other
#: does not costs this, not the width of the court.
FEET_TRUNCATE_M = 4.0
#: Foreground: a pixel differs from the background by more than this (levels, any channel); a blob
#: covers at least this share of the (downscaled) image and at most ``FG_MAX_AREA``.
FG_LEVEL, FG_MIN_AREA, FG_MAX_AREA = 35, 3e-4, 0.2
#: Feet further than this from the court centre (|x|, |y|, metres) are not players on court.
FEET_MAX_X_M, FEET_MAX_Y_M = 14.0, 22.0
#: A foot counts only where one pixel of the camera moves it at most this far along the ground
#: (``distance^2 / (height * focal)``): far feet, seen at a grazing angle, are metres off.
FEET_M_PER_PX = 0.5


@dataclass(frozen=True)
class GroundTrack:
    """Where one camera sees feet on the ground over time.

    Attributes:
        camera_id: The camera.
        times_s: (N,) session time of each sample (the shared sampling grid), seconds.
        points: Per sample, (k, 2) ground points (X, Y metres) in the court frame of the camera's
            solve; (0, 2) when none, and for a sample the video does not cover.
        camera: The camera's solve.
    """

    camera_id: str
    times_s: np.ndarray
    points: tuple[np.ndarray, ...]
    camera: Camera


def foot_pixels(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    """(k, 2) pixels (x, y, full resolution) of the bottoms of the foreground blobs in ``frame``.

    Foreground: any channel more than :data:`FG_LEVEL` from ``background``, opened and closed,
    on the frame downscaled to at most 640 pixels wide; blobs between :data:`FG_MIN_AREA` and
    :data:`FG_MAX_AREA` of the image, not touching its bottom edge (feet cut off). A blob's foot
    is the middle of its lowest rows.
    """
    import cv2

    H, W = frame.shape[:2]
    s = max(1, int(math.ceil(W / 640)))
    a = frame[::s, ::s].astype(np.int16)
    b = background[::s, ::s].astype(np.int16)
    mask = (np.abs(a - b).max(axis=2) > FG_LEVEL).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = mask.shape
    out = []
    for i in range(1, n):
        x0, y0, bw, bh, area = (int(v) for v in stats[i])
        if not FG_MIN_AREA * h * w <= area <= FG_MAX_AREA * h * w or y0 + bh >= h:
            continue
        bottom = y0 + bh - 1
        rows = labels[max(y0, bottom - 1) : bottom + 1, x0 : x0 + bw] == i
        xs = np.nonzero(rows)[1]
        out.append(((x0 + xs.mean() + 0.5) * s - 0.5, (bottom + 1.0) * s - 0.5))
    return np.asarray(out, float).reshape(-1, 2)


def _reach_m(camera: Camera) -> float:
    """How far (horizontally, metres) the camera measures feet to :data:`FEET_M_PER_PX`."""
    return float(np.sqrt(FEET_M_PER_PX * max(camera.centre[2], 0.1) * camera.focal_px))


def _measurable(camera: Camera, points: np.ndarray) -> np.ndarray:
    """Which ground points (k, 2) ``camera`` sees, near enough to place them well."""
    if len(points) == 0:
        return np.zeros(0, bool)
    near = np.hypot(*(points - camera.centre[:2]).T) <= _reach_m(camera)
    ground = np.concatenate([points, np.zeros((len(points), 1))], axis=1)
    return near & camera.sees(ground, 0.02 * camera.width)


def _ground_points(camera: Camera, pixels: np.ndarray) -> np.ndarray:
    """Foot pixels on the ground (X, Y): those on or around the court that the camera places well."""
    if len(pixels) == 0:
        return np.zeros((0, 2))
    g = camera.backproject_to_plane(pixels, 0.0)[:, :2]
    ok = np.isfinite(g).all(axis=1)
    g = g[ok]
    ok = (np.abs(g[:, 0]) <= FEET_MAX_X_M) & (np.abs(g[:, 1]) <= FEET_MAX_Y_M)
    return g[ok & _measurable(camera, g)]


def ground_track(
    video: Pathlike, camera: Camera, background: np.ndarray, times_s: np.ndarray, offset_s: float
) -> GroundTrack:
    """The feet one camera sees at session times ``times_s`` (its PTS = session time - ``offset_s``).

    Raises:
        MediaError: The video cannot be read.
    """
    from caltennis_data.media import VideoReader

    times = np.asarray(times_s, float)
    with VideoReader(Path(video), threads=0) as reader:
        pts = np.asarray(reader.pts_s, float)
        want = times - offset_s
        idx = np.clip(np.searchsorted(pts, want), 1, len(pts) - 1)
        idx = np.where(np.abs(pts[idx - 1] - want) <= np.abs(pts[idx] - want), idx - 1, idx)
        inside = (want >= pts[0] - 0.05) & (want <= pts[-1] + 0.05)
        points: list[np.ndarray] = [np.zeros((0, 2))] * len(times)
        todo = np.nonzero(inside)[0]
        for start in range(0, len(todo), 8):  # a few frames at a time: 1080p frames are 6 MB each
            chunk = todo[start : start + 8]
            for k, frame in zip(chunk, reader.get_frames(idx[chunk])):
                points[k] = _ground_points(camera, foot_pixels(np.asarray(frame), background))
    return GroundTrack(str(camera.camera_id), times, tuple(points), camera)


def _seen_cost(p: np.ndarray, q: np.ndarray, p_seen: np.ndarray, q_seen: np.ndarray) -> float | None:
    """Mean distance (metres, each at most :data:`FEET_TRUNCATE_M`) of each foot one camera sees
    where the other camera looks to the nearest foot the other sees; None when no foot is in both views."""
    d = np.linalg.norm(p[:, None, :] - q[None, :, :], axis=2) if len(p) and len(q) else np.zeros((len(p), len(q)))
    costs = [
        *(min(FEET_TRUNCATE_M, float(d[i].min())) if len(q) else FEET_TRUNCATE_M for i in np.nonzero(p_seen)[0]),
        *(min(FEET_TRUNCATE_M, float(d[:, j].min())) if len(p) else FEET_TRUNCATE_M for j in np.nonzero(q_seen)[0]),
    ]
    return float(np.mean(costs)) if costs else None


def relation_cost(
    a: GroundTrack, b: GroundTrack, sign: float, shifts: range, min_samples: int
) -> tuple[float, int, int]:
    """(best median cost, its shift in samples, samples compared) of ``b`` (times ``sign``) against ``a``.

    Only feet both cameras measure count (``b``'s camera turned with its points when ``sign`` is
    -1): a camera cannot confirm or deny a player outside its picture, or one too far to place.
    """
    cam_b = b.camera if sign > 0 else b.camera.with_pose(b.camera.R_w2c @ ROT_Z_180, b.camera.t_w2c)
    pa = list(a.points)
    pb = [sign * q for q in b.points]
    a_in_b = [_measurable(cam_b, p) for p in pa]
    b_in_a = [_measurable(a.camera, q) for q in pb]
    best = (math.inf, 0, 0)
    n = len(pa)
    for k in shifts:
        costs = [
            c
            for i in range(max(0, -k), min(n, n - k))
            if (c := _seen_cost(pa[i], pb[i + k], a_in_b[i], b_in_a[i + k])) is not None
        ]
        if len(costs) >= min_samples:
            c = float(np.median(costs))
            if c < best[0]:
                best = (c, k, len(costs))
    return best


def sync_offsets(recording: Path, cams: Sequence[str]) -> dict[str, float] | None:
    """Per camera: session time - PTS from ``sync.json``; None without one synchronizing every camera."""
    from caltennis_data.sync_file import load_sync

    sync_path = recording / SYNC_FILE
    if not sync_path.is_file():
        return None
    try:
        sync = load_sync(sync_path)
    except CaltennisError as exc:
        log.warning("%s: not used for the session frame (%s)", sync_path, exc)
        return None
    if not all(c in sync.synchronized for c in cams):
        return None
    return {c: float(sync.offset(c)) for c in cams}


def sample_times(videos: Mapping[str, Path], offsets: Mapping[str, float]) -> np.ndarray:
    """The shared sampling grid (session seconds): the middle of the span every camera covers."""
    from caltennis_data.media import VideoReader

    lo, hi = -math.inf, math.inf
    for c, off in offsets.items():
        with VideoReader(videos[c], threads=0) as reader:
            pts = reader.pts_s
        lo, hi = max(lo, float(pts[0]) + off), min(hi, float(pts[-1]) + off)
    if not hi > lo:
        return np.zeros(0)
    mid, half = (lo + hi) / 2, min(FEET_WINDOW_S, hi - lo) / 2
    return np.arange(mid - half, mid + half + 1e-9, 1.0 / FEET_RATE_HZ)
