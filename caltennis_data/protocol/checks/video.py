"""Video stream: codec, resolution, frame rate from the per-frame PTS (average, nominal, variable
frame rate, dropped frames), rotation, duration, and (full mode) decoding to the end."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from caltennis_data._threads import configure_decoder
from caltennis_data.errors import CaltennisError
from caltennis_data.media.timebase import find_dropped_frames, nominal_frame_rate
from caltennis_data.protocol.checks import register
from caltennis_data.protocol.context import CheckContext, DecodeStats, VideoEntry
from caltennis_data.protocol.findings import Finding, make_finding

__all__ = ["PtsAnalysis", "analyze_pts", "decode_pass", "declared_rate"]


@dataclass(frozen=True)
class PtsAnalysis:
    """Frame timing measured from per-frame PTS.

    Attributes:
        frames: Number of frames.
        duration_s: Last PTS - first PTS + one nominal interval.
        average_fps: (frames - 1) / (last PTS - first PTS).
        nominal_fps: 1 / median interval, snapped to a common rate (the rate the camera was set to).
        dropped_frames: Frame slots without a frame (intervals >= ``drop_factor`` nominal intervals).
        drop_ranges: (start_s, end_s) of each gap.
        irregular_intervals: Intervals off the nominal one by more than ``vfr_tolerance`` intervals
            that are not whole-frame gaps (a sign of a varying rate).
        longest_gap_run: Most consecutive gap intervals (a sustained lower rate: Auto FPS).
        vfr: Irregular intervals exist, or gaps run for ``vfr_min_run`` intervals or more.
        vfr_ranges: (start_s, end_s) of the irregular stretches.
        non_increasing: Number of intervals <= 0.
    """

    frames: int
    duration_s: float
    average_fps: float | None
    nominal_fps: float | None
    dropped_frames: int
    drop_ranges: tuple[tuple[float, float], ...]
    irregular_intervals: int
    longest_gap_run: int
    vfr: bool
    vfr_ranges: tuple[tuple[float, float], ...]
    non_increasing: int


def analyze_pts(pts_s, *, vfr_tolerance: float = 0.5, drop_factor: float = 1.5, vfr_min_run: int = 5) -> PtsAnalysis:
    """Measure frame timing from presentation timestamps (seconds, presentation order).

    A gap of ``k`` nominal intervals (``k >= drop_factor``, within ``vfr_tolerance`` of a whole
    number) is ``round(k) - 1`` dropped frames; ``vfr_min_run`` or more gaps in a row mean the rate
    itself changed (iPhone Auto FPS going 60 -> 30), which is variable frame rate, as is any interval
    that is neither about one nominal interval nor a whole number of them.

    Example:
        >>> pts = np.arange(120) / 60.0
        >>> a = analyze_pts(np.delete(pts, [50]))
        >>> a.nominal_fps, a.dropped_frames, a.vfr
        (60.0, 1, False)
    """
    pts = np.asarray(pts_s, dtype=np.float64).ravel()
    n = int(pts.size)
    if n < 2:
        return PtsAnalysis(n, 0.0, None, None, 0, (), 0, 0, False, (), 0)
    d = np.diff(pts)
    non_inc = int(np.sum(d <= 0))
    nominal = nominal_frame_rate(pts)
    span = float(pts[-1] - pts[0])
    avg = (n - 1) / span if span > 0 else None
    if not nominal:
        return PtsAnalysis(n, span, avg, None, 0, (), 0, 0, False, (), non_inc)
    period = 1.0 / nominal
    gaps = find_dropped_frames(pts, nominal)
    k = d / period
    whole = np.abs(k - np.round(k)) <= vfr_tolerance
    is_gap = (k >= drop_factor) & whole
    irregular = (d > 0) & (np.abs(k - 1.0) > vfr_tolerance) & ~is_gap
    run = longest = 0
    for g in is_gap:
        run = run + 1 if g else 0
        longest = max(longest, run)
    vfr = bool(irregular.any()) or longest >= vfr_min_run
    vfr_idx = np.flatnonzero(irregular | (is_gap if longest >= vfr_min_run else np.zeros_like(is_gap)))
    return PtsAnalysis(
        frames=n,
        duration_s=span + period,
        average_fps=avg,
        nominal_fps=float(nominal),
        dropped_frames=int(sum(g["missing"] for g in gaps)),
        drop_ranges=tuple((float(pts[g["after_index"]]), float(pts[g["after_index"] + 1])) for g in gaps),
        irregular_intervals=int(irregular.sum()),
        longest_gap_run=int(longest),
        vfr=vfr,
        vfr_ranges=_ranges(pts, vfr_idx),
        non_increasing=non_inc,
    )


def _ranges(pts: np.ndarray, idx: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Merge interval indices into (start_s, end_s) stretches (interval i spans pts[i]..pts[i+1])."""
    out: list[list[float]] = []
    last = -2
    for i in idx:
        if i == last + 1 and out:
            out[-1][1] = float(pts[i + 1])
        else:
            out.append([float(pts[i]), float(pts[i + 1])])
        last = i
    return tuple((a, b) for a, b in out)


def _fmt_ranges(ranges, limit: int = 3) -> str:
    s = ", ".join(f"{a:.3f}-{b:.3f} s" for a, b in ranges[:limit])
    return s + (f" (+{len(ranges) - limit} more)" if len(ranges) > limit else "")


@register("video")
def check_stream(ctx: CheckContext) -> Iterator[Finding]:
    """Codec, frame size, rotation, duration, frame rate and frame timing of each probed video."""
    v = ctx.rules.video
    want_w, want_h, want_fps, fps_tol = v.width, v.height, v.fps, v.fps_tolerance
    codecs = [c.lower() for c in v.codecs]
    want_rot, min_dur = v.rotation_deg, v.min_duration_s
    for e in ctx.ok_videos():
        p, cam, f = e.probe, e.camera, e.rel
        codec = str(p.codec or "").lower()
        w, h = p.width, p.height
        rot = int(p.rotation or 0)
        duration = p.duration_s
        pts = p.pts_s
        ctx.note(cam, codec=codec, width=w, height=h, rotation=rot, duration_s=duration, frame_count=p.frame_count)
        if codec not in codecs:
            yield make_finding(
                "VIDEO_CODEC_UNSUPPORTED",
                f"codec {codec or 'unknown'!r}, expected one of {codecs}",
                camera=cam,
                file=f,
                measured=codec,
                expected=codecs,
            )
        if (w, h) != (want_w, want_h):
            yield make_finding(
                "VIDEO_RESOLUTION",
                f"frame size {w}x{h}, expected {want_w}x{want_h}",
                camera=cam,
                file=f,
                measured=[w, h],
                expected=[want_w, want_h],
            )
        if rot % 360 != want_rot % 360:
            yield make_finding(
                "VIDEO_ROTATION_NONZERO",
                f"rotation metadata {rot} deg, expected {want_rot} deg (landscape)",
                camera=cam,
                file=f,
                measured=rot,
                expected=want_rot,
            )
        if duration is not None and float(duration) < min_dur:
            yield make_finding(
                "VIDEO_DURATION_SHORT",
                f"duration {float(duration):.2f} s, expected >= {min_dur:g} s",
                camera=cam,
                file=f,
                measured=float(duration),
                expected=min_dur,
            )
        if pts is None:
            yield ctx.skipped("frame timing", "the probe returned no per-frame timestamps", camera=cam, file=f)
            continue
        yield from _timing_findings(
            ctx,
            e,
            analyze_pts(
                pts, vfr_tolerance=v.vfr_frame_tolerance, drop_factor=v.dropped_frame_factor, vfr_min_run=v.vfr_min_run
            ),
            want_fps,
            fps_tol,
        )


def declared_rate(path) -> float | None:
    """The frame rate the container declares (FFmpeg's ``r_frame_rate``, "tbr"), or None.

    Only reported for the record: an iPhone file with a 1/600 time base often declares 600.
    """
    from caltennis_data.media.probe import open_container

    try:
        container = open_container(path)
    except CaltennisError:
        return None
    try:
        rate = container.streams.video[0].base_rate if container.streams.video else None
        return float(rate) if rate else None
    finally:
        container.close()


def _timing_findings(ctx: CheckContext, e: VideoEntry, a: PtsAnalysis, want_fps: float, fps_tol: float):
    cam, f = e.camera, e.rel
    declared = declared_rate(e.path)
    ctx.note(
        cam,
        fps=a.average_fps,
        nominal_fps=a.nominal_fps,
        declared_fps=declared,
        dropped_frames=a.dropped_frames,
        vfr=a.vfr,
    )
    if a.non_increasing:
        yield make_finding(
            "VIDEO_PTS_NOT_INCREASING",
            f"{a.non_increasing} frame intervals are <= 0",
            camera=cam,
            file=f,
            measured=a.non_increasing,
            expected=0,
        )
    if a.nominal_fps is None or a.average_fps is None:
        yield ctx.skipped("frame rate", f"only {a.frames} frame(s) with usable timestamps", camera=cam, file=f)
        return
    if abs(a.nominal_fps - want_fps) > fps_tol or (
        not a.vfr and not a.dropped_frames and abs(a.average_fps - want_fps) > fps_tol
    ):
        yield make_finding(
            "VIDEO_FPS_MISMATCH",
            f"frame rate {a.nominal_fps:.2f} fps (average {a.average_fps:.2f}), expected {want_fps:g} +- {fps_tol:g}",
            camera=cam,
            file=f,
            measured=round(a.average_fps, 4),
            expected=want_fps,
        )
    if declared is not None and abs(float(declared) - a.nominal_fps) > fps_tol:
        yield make_finding(
            "VIDEO_NOMINAL_FPS",
            f"container declares {float(declared):g} fps, frames come at {a.nominal_fps:.2f} fps",
            camera=cam,
            file=f,
            measured=float(declared),
            expected=a.nominal_fps,
        )
    if a.vfr:
        yield make_finding(
            "VIDEO_VFR",
            f"variable frame rate: {a.irregular_intervals} irregular intervals, longest run of "
            f"long intervals {a.longest_gap_run} (at {_fmt_ranges(a.vfr_ranges)}); expected constant "
            f"1/{a.nominal_fps:g} s",
            camera=cam,
            file=f,
            start_s=a.vfr_ranges[0][0] if a.vfr_ranges else None,
            end_s=a.vfr_ranges[-1][1] if a.vfr_ranges else None,
            measured=a.irregular_intervals + a.longest_gap_run,
            expected=0,
        )
    elif a.dropped_frames:
        yield make_finding(
            "VIDEO_FRAME_DROP",
            f"{a.dropped_frames} dropped frame(s) in {len(a.drop_ranges)} gap(s) "
            f"at {_fmt_ranges(a.drop_ranges)}; expected none",
            camera=cam,
            file=f,
            start_s=a.drop_ranges[0][0],
            end_s=a.drop_ranges[-1][1],
            measured=a.dropped_frames,
            expected=0,
        )


def decode_pass(path, *, samples: int = 8, clip_level: int = 250, thumb_width: int = 320) -> DecodeStats:
    """Decode a video to its end, sampling luma statistics and one thumbnail on the way.

    One sequential PyAV pass over every packet (what "decodable to the end" means; the
    random-access :class:`caltennis_data.media.VideoReader` would seek per request), holding one
    frame at a time.

    Returns:
        :class:`DecodeStats`; ``error`` holds the decoder's message when decoding stopped early.
    """
    import av
    import cv2

    stats = DecodeStats()
    pts: list[float] = []
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            configure_decoder(stream)
            n_expected = stream.frames or 0
            every = max(1, n_expected // samples) if n_expected else 30
            for i, frame in enumerate(container.decode(stream)):
                if frame.pts is not None:
                    pts.append(float(frame.pts * stream.time_base))
                if i % every == every // 2:
                    gray = frame.to_ndarray(format="gray")
                    stats.luma_mean.append(float(gray.mean()))
                    stats.clipped_fraction.append(float(np.mean(gray >= clip_level)))
                    stats.sample_pts_s.append(pts[-1] if pts else float("nan"))
                    if stats.thumbnail is None:
                        rgb = frame.to_ndarray(format="rgb24")
                        th = max(2, int(round(rgb.shape[0] * thumb_width / rgb.shape[1])))
                        stats.thumbnail = cv2.resize(rgb, (thumb_width, th), interpolation=cv2.INTER_AREA)
    except (av.error.FFmpegError, CaltennisError, OSError) as exc:  # damaged data: a finding, not a crash
        stats.error = f"{type(exc).__name__}: {exc}"
    stats.frames = len(pts)
    stats.pts_s = np.sort(np.asarray(pts))
    return stats


@register("video", slow=True)
def check_decode(ctx: CheckContext) -> Iterator[Finding]:
    """Each video decodes to its end with as many frames as the container announces."""
    for e in ctx.ok_videos():
        expected = e.probe.frame_count
        e.decode = stats = decode_pass(e.path, clip_level=ctx.rules.exposure.clip_level)
        ctx.note(e.camera, decoded_frames=stats.frames)
        last = float(stats.pts_s[-1]) if stats.frames else 0.0
        end = e.probe.duration_s
        if stats.error is not None:
            yield make_finding(
                "VIDEO_DECODE_FAILED",
                f"decoding stopped after {stats.frames} frames (at {last:.3f} s): {stats.error}",
                camera=e.camera,
                file=e.rel,
                start_s=last,
                end_s=end,
                measured=stats.frames,
                expected=expected,
            )
        elif expected and stats.frames < int(expected):
            yield make_finding(
                "VIDEO_TRUNCATED",
                f"decoded {stats.frames} frames, the container announces {int(expected)}",
                camera=e.camera,
                file=e.rel,
                start_s=last,
                end_s=end,
                measured=stats.frames,
                expected=int(expected),
            )
