"""The empty court: a per-pixel temporal median over frames spread across the recording.

The camera is on a fixed tripod, so the court lines stay put while players move. The median
of a handful of frames far apart in time is the court without the players (a player who stands
still in more than half of the frames stays, which the line matching tolerates).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import CalibrationError, MediaError
from caltennis_data.units import Pathlike

__all__ = ["median_background", "read_spread_frames", "sample_times", "spread_frame_indices"]


def median_background(frames: "list[np.ndarray] | np.ndarray") -> np.ndarray:
    """Per-pixel median of frames (N, H, W, 3) uint8; returns (H, W, 3) uint8.

    Raises:
        ValueError: When frames are empty or differ in shape.
    """
    if len(frames) == 0:
        raise ValueError("median_background needs at least one frame, got 0")
    shapes = {np.shape(f) for f in frames}
    if len(shapes) != 1:
        raise ValueError(f"frames must all have the same shape, got {sorted(shapes)}")
    stack = np.asarray(frames)
    if len(stack) == 1:
        return stack[0].copy()
    if len(stack) == 2:
        return ((stack[0].astype(np.uint16) + stack[1]) // 2).astype(np.uint8)
    if len(stack) % 2:
        return _odd_median(stack)
    # np.partition is ~3x faster than np.median for uint8 stacks.
    k = len(stack) // 2
    part = np.partition(stack, k, axis=0)
    lo = np.max(part[:k], axis=0).astype(np.uint16)
    return ((lo + part[k]) // 2).astype(np.uint8)


def _odd_median(stack: np.ndarray) -> np.ndarray:
    """Per-pixel median of an odd number of frames by forgetful selection (exact).

    Keep a window of n // 2 + 2 frames; repeatedly move each pixel's smallest and largest value
    to the window's ends with compare-exchanges (np.minimum / np.maximum), drop both ends and take
    the next frame in; the last one left is the median (neither dropped value can be it: each
    has n // 2 values of the whole stack on its other side). For 9 1080p frames this is ~5x
    faster than np.partition along the first axis, which walks the stack with a large stride.
    """
    n = len(stack)
    window = [stack[i] for i in range(n // 2 + 2)] if n >= 3 else [stack[0]]
    nxt = len(window)
    while len(window) > 1:
        for i in range(len(window) - 1):  # the largest to the end
            a, b = window[i], window[i + 1]
            window[i], window[i + 1] = np.minimum(a, b), np.maximum(a, b)
        for i in range(len(window) - 2, 0, -1):  # the smallest (of the rest) to the front
            a, b = window[i - 1], window[i]
            window[i - 1], window[i] = np.minimum(a, b), np.maximum(a, b)
        window = window[1:-1]
        if nxt < n:
            window.append(stack[nxt])
            nxt += 1
    return np.ascontiguousarray(window[0])


def sample_times(duration_s: float, n: int, margin: float = 0.05) -> np.ndarray:
    """``n`` times spread evenly over ``[margin, 1 - margin] * duration_s`` (seconds)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if duration_s <= 0:
        raise ValueError(f"duration_s must be positive, got {duration_s}")
    if n == 1:
        return np.array([duration_s / 2])
    return np.linspace(margin * duration_s, (1 - margin) * duration_s, n)


def spread_frame_indices(pts_s: np.ndarray, n: int) -> list[int]:
    """Indices (sorted, unique) of the frames nearest ``n`` times spread evenly over the video.

    Args:
        pts_s: (N,) presentation time of every frame, seconds, increasing.
        n: How many frames are wanted (at most N are returned; fewer when times share a frame).
    """
    pts = np.asarray(pts_s, float)
    if len(pts) == 0:
        return []
    span = float(pts[-1] - pts[0])
    times = sample_times(span, min(n, len(pts))) + pts[0] if span > 0 else pts[:1]
    return sorted({int(np.argmin(np.abs(pts - t))) for t in times})


def read_spread_frames(video_path: Pathlike, n: int = 9) -> tuple[list[np.ndarray], list[float]]:
    """Decode ``n`` RGB frames (H, W, 3) uint8 spread over the video, and their PTS (seconds).

    Frames are chosen by their presentation timestamps (evenly spaced times, nearest frame), read
    with :class:`caltennis_data.media.VideoReader`.

    Raises:
        CalibrationError: When the video cannot be read (the message names the file).
    """
    from caltennis_data.media import VideoReader

    path = Path(video_path)
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    try:
        with VideoReader(path, threads=0) as reader:
            pts = np.asarray(reader.pts_s, float)
            if len(pts) == 0:
                raise CalibrationError(f"{path}: the video has no frames")
            idx = spread_frame_indices(pts, n)
            frames = [np.asarray(f) for f in reader.get_frames(idx)]
    except MediaError as exc:
        raise CalibrationError(f"{path}: cannot read frames for calibration: {exc}") from exc
    return frames, [float(pts[i]) for i in idx]
