"""The empty court: a per-pixel temporal median over frames spread across the recording.

The camera is on a fixed tripod, so the court lines stay put while players move. The median
of a handful of frames far apart in time is the court without the players (a player who stands
still in more than half of the frames stays, which the line matching tolerates).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import CalibrationError, DecodeError, ProbeError
from caltennis_data.units import Pathlike

__all__ = ["median_background", "read_spread_frames", "sample_times"]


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
    # np.partition is ~3x faster than np.median for uint8 stacks.
    k = len(stack) // 2
    part = np.partition(stack, k, axis=0)
    if len(stack) % 2:
        return part[k]
    lo = np.max(part[:k], axis=0).astype(np.uint16)
    return ((lo + part[k]) // 2).astype(np.uint8)


def sample_times(duration_s: float, n: int, margin: float = 0.05) -> np.ndarray:
    """``n`` times spread evenly over ``[margin, 1 - margin] * duration_s`` (seconds)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if duration_s <= 0:
        raise ValueError(f"duration_s must be positive, got {duration_s}")
    if n == 1:
        return np.array([duration_s / 2])
    return np.linspace(margin * duration_s, (1 - margin) * duration_s, n)


def read_spread_frames(video_path: Pathlike, n: int = 9) -> tuple[list[np.ndarray], list[float]]:
    """Decode ``n`` RGB frames (H, W, 3) uint8 spread over the video, and their PTS (seconds).

    Uses :mod:`caltennis_data.media` when it is available, else PyAV directly.

    Raises:
        CalibrationError: When the video cannot be read.
    """
    path = Path(video_path)
    try:
        from caltennis_data.media import VideoReader, probe_video  # noqa: F401
    except ImportError:
        return _read_spread_frames_pyav(path, n)
    try:
        info = probe_video(path)
        pts = np.asarray(info.pts_s if hasattr(info, "pts_s") else info.pts, float)
        times = sample_times(float(pts[-1] - pts[0]) or 1e-3, min(n, len(pts))) + pts[0]
        idx = sorted({int(np.argmin(np.abs(pts - t))) for t in times})
        with VideoReader(path) as reader:
            frames = [np.asarray(f) for f in reader.get_frames(idx)]
        return frames, [float(pts[i]) for i in idx]
    except (ProbeError, DecodeError) as exc:
        raise CalibrationError(f"{path}: cannot read frames for calibration: {exc}") from exc
    except (AttributeError, TypeError):
        # The media API differs from what this module expects: fall back to PyAV.
        return _read_spread_frames_pyav(path, n)


def _read_spread_frames_pyav(path: Path, n: int) -> tuple[list[np.ndarray], list[float]]:
    """Seek-and-decode with PyAV: the first frame at or after each sample time."""
    import av

    if not path.is_file():
        raise CalibrationError(f"{path}: video not found")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:
        raise CalibrationError(f"{path}: cannot open video ({exc})") from exc
    frames: list[np.ndarray] = []
    pts_out: list[float] = []
    try:
        if not container.streams.video:
            raise CalibrationError(f"{path}: no video stream")
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        tb = float(stream.time_base)
        start = float(stream.start_time * tb) if stream.start_time is not None else 0.0
        if stream.duration is not None:
            duration = float(stream.duration * tb)
        elif container.duration is not None:
            duration = container.duration / 1e6
        else:
            duration = 0.0
        if duration <= 0:
            raise CalibrationError(f"{path}: video has no duration; is it empty or truncated?")
        for t in sample_times(duration, n) + start:
            container.seek(int(t / tb), stream=stream, backward=True, any_frame=False)
            got = None
            for frame in container.decode(stream):
                if frame.pts is None:
                    continue
                got = frame
                if frame.pts * tb >= t - 1e-6:
                    break
            if got is None:
                continue
            ft = float(got.pts * tb)
            if pts_out and abs(ft - pts_out[-1]) < 1e-6:
                continue
            frames.append(got.to_ndarray(format="rgb24"))
            pts_out.append(ft)
    except av.error.FFmpegError as exc:
        raise CalibrationError(f"{path}: decoding failed while reading calibration frames ({exc})") from exc
    finally:
        container.close()
    if not frames:
        raise CalibrationError(f"{path}: no frame could be decoded")
    return frames, pts_out
