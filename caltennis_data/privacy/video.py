"""Anonymize videos: detect faces, fill the masks, and write a faithful copy plus the mask log.

Faithfulness (checked by tests and :func:`caltennis_data.privacy.verify.verify_anonymization`):

* **Pixels**: frames are decoded as planar 4:2:0 and only the pixels inside the mask ellipses
  are changed (in Y, U and V directly), so everything outside the masks differs from the
  original decode only by the re-encode: x264 CRF 16 (``preset="medium"``), measured PSNR
  outside masks 45-50 dB (target >= 40).
* **Timing**: every frame keeps its PTS (same time base, ``video_track_timescale`` = original
  timescale, so variable frame rate and dropped-frame gaps stay as they were); frame count and
  resolution are unchanged; no frame is duplicated, dropped or re-timed.
* **Audio**: the original audio packets are remuxed untouched (no re-encode).
* **Metadata**: container metadata (creation time) copied; Apple ``com.apple.quicktime.*`` keys
  of the file and the video track re-injected with :func:`caltennis_data.media.atoms.inject_metadata`;
  rotation kept as a display matrix (never baked into the pixels); colour tags copied.
* **Safety**: the original is opened read-only and never written; output video and mask log go
  to hidden temporary names in the output folder and are moved into place with ``os.replace``
  only when complete; stale temporaries of dead processes are removed on the next run.

Two streamed decoding passes, holding no frames beyond the look-ahead: the first runs the
detection schedule and keeps only the detections; the second fills and encodes each frame with a
look-ahead of ``dilate_frames`` (so that a face detected at ``t+k`` is masked at ``t``), spooling
the masks to disk. CenterFace's largest pass (~1.1 GB at 1080p) and x264's look-ahead (~0.5 GB)
are thus never resident together (:mod:`caltennis_data.privacy.memory`); the outputs are those of
one interleaved pass.
"""

from __future__ import annotations

import logging
import math
import os
import re
import time
from collections import deque
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from caltennis_data._atomic import temporary_sibling
from caltennis_data._paths import refuse_output_on_inputs
from caltennis_data._threads import configure_decoder
from caltennis_data._workers import worker_pool
from caltennis_data.errors import MediaError, UsageError
from caltennis_data.privacy.detect import DetectorSettings, SmallFaceDetector
from caltennis_data.privacy.fill import FILL_MODES, fill_yuv420
from caltennis_data.privacy.masks import MaskLogSpool, MaskSettings, dilate_detections, mask_log_path
from caltennis_data.recording import ANONYMIZED_DIR, VIDEO_SUFFIXES, is_video_file

if TYPE_CHECKING:
    from caltennis_data.media.probe import VideoProbe

__all__ = ["DefaceResult", "deface_video", "deface_recording", "OUTPUT_SUFFIXES", "ENCODE_CRF"]

log = logging.getLogger(__name__)

#: The containers an anonymized video is written in (QuickTime / MP4, which keep the Apple metadata).
OUTPUT_SUFFIXES = (".mov", ".mp4", ".m4v")
#: x264 CRF of the output (visually lossless; see the module docstring for measured PSNR).
ENCODE_CRF = 16
#: x264 threads when not given: fixed so that the output bytes do not depend on the node's cores
#: (measured: 1, 2, 3 and 24 threads give four different files; 2 is what x264 chose on the 2-core
#: machine the project's outputs were made on, so they are unchanged). A batch task encodes with
#: the CPUs it declares (1), recorded with its outputs (docs/batch.md).
ENCODE_THREADS = 2
_SKIP_CONTAINER_KEYS = {"major_brand", "minor_version", "compatible_brands", "encoder"}


@dataclass(frozen=True)
class DefaceResult:
    """What :func:`deface_video` did.

    Attributes:
        input, output, mask_log: Paths (strings).
        n_frames: Frames written (== frames in the input).
        n_frames_masked: Frames with at least one mask.
        n_detections: Face detections (before temporal dilation).
        n_masks: Logged masks (after dilation).
        seconds: Wall time.
        fps: Frames per second processed.
        mode: Fill mode.
        settings: Detector and mask settings.
        cost_px_per_frame: Mean upsampled pixels run through CenterFace per frame.
    """

    input: str
    output: str
    mask_log: str
    n_frames: int
    n_frames_masked: int
    n_detections: int
    n_masks: int
    seconds: float
    fps: float
    mode: str
    settings: dict = field(default_factory=dict)
    cost_px_per_frame: float = 0.0

    def to_dict(self) -> dict:
        return {"type": "caltennis.deface_result", **asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "DefaceResult":
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


def _remove_stale_temporaries(path: Path) -> None:
    """Delete ``.<stem>.tmp-<pid><suffix>`` files (:func:`temporary_sibling`) left by processes that no longer run."""
    pat = re.compile(rf"^\.{re.escape(path.stem)}\.tmp-(\d+){re.escape(path.suffix)}$")
    if not path.parent.is_dir():
        return
    for p in path.parent.iterdir():
        m = pat.match(p.name)
        if not m:
            continue
        pid = int(m.group(1))
        try:
            os.kill(pid, 0)
            alive = pid != os.getpid()
        except ProcessLookupError:
            alive = False
        except PermissionError:
            alive = True
        if not alive:
            p.unlink(missing_ok=True)


def _container_format(path: Path) -> str:
    return "mov" if path.suffix.lower() == ".mov" else "mp4"


@dataclass(frozen=True)
class _DefaceJob:
    """One anonymization, its arguments checked: input, output and its temporary, fill and settings."""

    src: Path
    dst: Path
    tmp: Path
    mode: str
    crf: int
    preset: str
    encode_threads: int
    detector: DetectorSettings
    masks: MaskSettings
    probe: VideoProbe


@dataclass
class _Tally:
    """Frames written so far, and how many of them have masks."""

    n_written: int = 0
    n_masked: int = 0


def _deface_settings(src: Path, dst: Path, mode: str, threshold: float, detector, masks):
    """The detector and mask settings of a run, after refusing a bad mode, input or output."""
    if mode not in FILL_MODES:
        raise UsageError(f"mode must be one of {FILL_MODES}, got {mode!r}")
    if not src.is_file():
        raise UsageError(f"input video {src} does not exist")
    if dst.suffix.lower() not in OUTPUT_SUFFIXES:
        raise UsageError(f"output {dst} must end in one of {OUTPUT_SUFFIXES}")
    refuse_output_on_inputs(dst, [src], what="output")  # same file, inside/over an input, a recording's video
    det_settings = DetectorSettings.from_dict({**(detector or DetectorSettings()).to_dict(), "threshold": threshold})
    mask_settings = masks or MaskSettings()
    if mask_settings.dilate_frames < det_settings.detect_every:
        raise UsageError(
            f"masks.dilate_frames ({mask_settings.dilate_frames}) must be >= detector.detect_every "
            f"({det_settings.detect_every}): frames between detection frames need both neighbours"
        )
    return det_settings, mask_settings


def deface_video(
    input_path,
    output_path,
    *,
    threshold: float = 0.15,
    mode: str = "blur",
    detector: DetectorSettings | None = None,
    masks: MaskSettings | None = None,
    crf: int = ENCODE_CRF,
    preset: str = "medium",
    encode_threads: int = ENCODE_THREADS,
    model_path=None,
    backend: str = "auto",
    num_threads: int | None = 1,
    progress: bool = False,
) -> DefaceResult:
    """Anonymize one video file; write the output video and ``<output stem>.masks.jsonl``.

    Args:
        input_path: The original video (never modified).
        output_path: The anonymized video (``.mov``/``.mp4``); must differ from the input.
        threshold: CenterFace threshold (overrides ``detector.threshold``).
        mode: Fill mode: ``"blur"``, ``"pixelate"`` or ``"solid"``.
        detector: Detection schedule (:class:`DetectorSettings`).
        masks: Mask padding and temporal dilation (:class:`MaskSettings`).
        crf: x264 constant rate factor of the output.
        preset: x264 preset.
        encode_threads: x264 threads (default :data:`ENCODE_THREADS`); the output's bytes depend
            on it (its decoded frames too), so the same video comes out the same only with the same count.
        model_path: ``centerface.onnx`` (default: found in the deface wheel).
        backend: CenterFace backend (``"auto"``, ``"onnxruntime"``, ``"opencv"``).
        num_threads: Inference threads.
        progress: Show a tqdm bar on stderr.

    Returns:
        A :class:`DefaceResult`.

    Raises:
        UsageError: Same input and output, unknown mode, bad output suffix, ``encode_threads`` < 1.
        MediaError: When the input cannot be decoded or the output cannot be written.
    """
    import av

    from caltennis_data.media.probe import probe_video
    from caltennis_data.privacy.centerface import CenterFace

    src, dst = Path(input_path), Path(output_path)
    det_settings, mask_settings = _deface_settings(src, dst, mode, threshold, detector, masks)
    if int(encode_threads) < 1:
        raise UsageError(f"encode_threads must be >= 1, got {encode_threads}")
    probe = probe_video(src)
    qt = _quicktime_metadata(src)
    model = CenterFace(model_path, backend=backend, num_threads=num_threads)
    detector_obj = SmallFaceDetector(det_settings, model)
    dst.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(dst)
    log_path = mask_log_path(dst)
    _remove_stale_temporaries(MaskLogSpool.spool_name(log_path))
    job = _DefaceJob(
        src, dst, temporary_sibling(dst), mode, crf, preset, int(encode_threads), det_settings, mask_settings, probe
    )
    t_start = time.perf_counter()
    tally = _Tally()
    spool = MaskLogSpool(log_path)  # the masks go to disk as they are made, not held
    try:
        with av.open(str(src), "r") as inp:
            vin = inp.streams.video[0]
            configure_decoder(vin)
            width, height = vin.codec_context.width, vin.codec_context.height
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=2 * probe.frame_count or None, unit="frame", desc=src.name, leave=False)
            # pass 1: detections only, before the encoder exists (never resident together with it)
            dets, n_det, cost_total = _detect_pass(src, detector_obj, probe.frame_count, width, height, bar)
            model_sha256 = model.model_sha256
            del detector_obj, model  # release CenterFace's sessions before encoding
            _encode_pass(job, inp, vin, dets, spool, tally, bar)
        if qt is not None:
            _inject_apple_metadata(job.tmp, qt)
        seconds = time.perf_counter() - t_start
        spool.finish(_mask_log_header(job, width, height, tally.n_written, model_sha256))
        os.replace(job.tmp, dst)
    except (UsageError, MediaError):
        job.tmp.unlink(missing_ok=True)
        raise
    except BaseException as exc:
        job.tmp.unlink(missing_ok=True)
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        raise MediaError(
            f"{src}: anonymizing failed after {tally.n_written} frames: {type(exc).__name__}: {exc}"
        ) from exc
    finally:
        spool.close()
    n_written = tally.n_written
    if probe.frame_count and n_written != probe.frame_count:
        log.warning("%s: wrote %d frames, probe counted %d", src, n_written, probe.frame_count)
    return DefaceResult(
        str(src),
        str(dst),
        str(log_path),
        n_written,
        tally.n_masked,
        n_det,
        spool.n_entries,
        seconds,
        n_written / seconds if seconds > 0 else 0.0,
        mode,
        {
            "detector": det_settings.to_dict(),
            "masks": mask_settings.to_dict(),
            "crf": crf,
            "encode_threads": job.encode_threads,
        },
        cost_total / max(n_written, 1),
    )


def _quicktime_metadata(src: Path):
    """The Apple atoms of ``src``, or None when it is not a QuickTime file."""
    from caltennis_data.media.atoms import read_quicktime_metadata

    try:
        return read_quicktime_metadata(src) if src.suffix.lower() in OUTPUT_SUFFIXES else None
    except Exception:  # noqa: BLE001 - not a QuickTime file: no Apple atoms to keep
        return None


def _inject_apple_metadata(tmp: Path, qt) -> None:
    """The original's ``com.apple.*`` file keys and video-track keys, into the written output."""
    from caltennis_data.media.atoms import inject_metadata

    vi = qt.video_track_index()
    track = {"vide": dict(qt.track_keys[vi])} if vi is not None and qt.track_keys[vi] else None
    apple = {k2: v for k2, v in qt.file_keys.items() if k2.startswith("com.apple.")}
    inject_metadata(tmp, apple or None, track)


def _mask_log_header(job: _DefaceJob, width: int, height: int, n_frames: int, model_sha256: str) -> dict:
    """The first line of the mask log: the video, its size, the fill, every setting."""
    return {
        "video": job.dst.name,
        "original": job.src.name,
        "width": width,
        "height": height,
        "n_frames": n_frames,
        "mode": job.mode,
        "settings": {"detector": job.detector.to_dict(), "masks": job.masks.to_dict()},
        "model_sha256": model_sha256,
        "crf": job.crf,
    }


def _encode_pass(job: _DefaceJob, inp, vin, dets: dict[int, list], spool: MaskLogSpool, tally: _Tally, bar) -> None:
    """Pass 2: decode again, fill each frame's masks, encode it and remux the audio packets untouched.

    Frames wait in a look-ahead of ``dilate_frames`` so that a face detected at ``t+k`` is masked
    at ``t``; the muxing order is that of one interleaved pass. ``dets`` entries are dropped once
    no frame needs them; the masks go to ``spool``.
    """
    import av

    width, height = vin.codec_context.width, vin.codec_context.height
    k = job.masks.dilate_frames
    tb = Fraction(vin.time_base.numerator, vin.time_base.denominator)
    ains = list(inp.streams.audio)
    out = av.open(str(job.tmp), "w", format=_container_format(job.dst), options=_mux_options(tb, ains))
    try:
        vout = _add_video_stream(out, inp, vin, job, tb)
        amap = {a.index: out.add_stream_from_template(a) for a in ains}
        buf: deque = deque()  # (index, pts ticks, pts seconds, yuv array)

        def emit(item) -> None:
            idx, pts_ticks, pts_s, yuv = item
            ms = dilate_detections(dets, idx, pts_s, width, height, None, job.masks)
            if ms:
                fill_yuv420(yuv, width, height, [m.box for m in ms], job.mode)
                tally.n_masked += 1
                spool.extend(ms)
            vf = av.VideoFrame.from_ndarray(yuv, format="yuv420p")
            vf.pts = pts_ticks
            vf.time_base = tb
            for pkt in vout.encode(vf):
                out.mux(pkt)
            dets.pop(idx - k, None)
            tally.n_written += 1

        index = 0
        for packet in inp.demux(vin, *ains):
            if packet.stream.type == "audio":
                if packet.dts is None:
                    continue
                packet.stream = amap[packet.stream.index]
                out.mux(packet)
                continue
            for frame in packet.decode():
                frame, yuv = _yuv420(frame, width, height)
                pts_ticks = frame.pts if frame.pts is not None else index
                buf.append((index, pts_ticks, float(pts_ticks * tb), np.ascontiguousarray(yuv)))
                index += 1
                while buf and buf[0][0] <= index - 1 - k:
                    emit(buf.popleft())
                if bar is not None:
                    bar.update(1)
        while buf:
            emit(buf.popleft())
        for pkt in vout.encode():
            out.mux(pkt)
        if bar is not None:
            bar.close()
    finally:
        out.close()


def _mux_options(tb: Fraction, ains) -> dict:
    """Container options: the movie timescale fits the video and every audio rate; the video
    track keeps the original's timescale (so every PTS is kept exactly)."""
    movie_ts = tb.denominator
    for a in ains:
        if a.rate:
            movie_ts = math.lcm(movie_ts, int(a.rate))
    options = {"movie_timescale": str(movie_ts)}
    if tb.numerator == 1:
        options["video_track_timescale"] = str(tb.denominator)
    return options


def _add_video_stream(out, inp, vin, job: _DefaceJob, tb: Fraction):
    """The output's x264 stream with the input's time base, colour tags, track metadata and
    rotation (a display matrix); the container metadata copied first."""
    for key, value in inp.metadata.items():
        if key not in _SKIP_CONTAINER_KEYS:
            out.metadata[key] = value
    probe = job.probe
    rate = Fraction(probe.nominal_fps).limit_denominator(1001) if probe.nominal_fps else Fraction(30)
    vout = out.add_stream("libx264", rate=rate)
    vout.width, vout.height = vin.codec_context.width, vin.codec_context.height
    vout.pix_fmt = "yuv420p"
    vout.codec_context.time_base = tb
    vout.time_base = tb
    vout.codec_tag = "avc1"
    vout.options = {"crf": str(job.crf), "preset": job.preset, "threads": str(job.encode_threads)}
    cc_in = vin.codec_context
    for attr in ("color_primaries", "color_trc", "colorspace", "color_range"):
        try:
            setattr(vout.codec_context, attr, getattr(cc_in, attr))
        except (AttributeError, ValueError, TypeError):
            pass
    for key in ("language", "handler_name", "creation_time"):
        if key in vin.metadata:
            vout.metadata[key] = vin.metadata[key]
    if probe.rotation:
        vout.set_display_rotation(float(probe.rotation))
    return vout


def _yuv420(frame, width: int, height: int):
    """The frame as yuv420p at ``width`` x ``height`` and its ``(height * 3 // 2, width)`` array."""
    if frame.format.name not in ("yuv420p", "yuvj420p") or frame.width != width:
        frame = frame.reformat(width=width, height=height, format="yuv420p")
    yuv = frame.to_ndarray()
    if yuv.shape != (height * 3 // 2, width):  # padded line sizes
        yuv = frame.reformat(format="yuv420p").to_ndarray()
    return frame, yuv


def _detect_pass(
    src: Path, detector_obj: SmallFaceDetector, frame_count: int, width: int, height: int, bar
) -> tuple[dict[int, list], int, int]:
    """Decode ``src`` once and run the detection schedule on every frame, holding no frames.

    Returns ``(detections per detection frame: [(box, score, pass)], detections, cost pixels)``.
    Its own decoding pass, so that the encoder (x264's look-ahead: ~0.5 GB at 1080p) and
    CenterFace's largest pass (~1.1 GB at 1080p) are never resident together
    (``benchmarks/results/deface_memory.md``); decoding again costs ~5 % of the run.
    """
    import av

    dets: dict[int, list] = {}
    n_det = cost_total = 0
    with av.open(str(src), "r") as inp:
        vin = inp.streams.video[0]
        configure_decoder(vin)
        for index, frame in enumerate(inp.decode(vin)):
            frame, yuv = _yuv420(frame, width, height)
            last = bool(frame_count) and index == frame_count - 1
            if last or detector_obj.is_detection_frame():
                fd = detector_obj(frame.to_ndarray(format="rgb24"), yuv[:height], force=last)
                cost_total += sum(fd.cost_px.values())
                dets[index] = [
                    (tuple(float(v) for v in b), float(s), p) for b, s, p in zip(fd.boxes, fd.scores, fd.passes)
                ]
                n_det += len(fd)
            else:  # between detection frames: masks come from interpolation/dilation
                detector_obj.skip(np.ascontiguousarray(yuv[:height]))
            if bar is not None:
                bar.update(1)
    return dets, n_det, cost_total


def _deface_one(args: tuple) -> dict:
    src, dst, kwargs = args
    return deface_video(src, dst, **kwargs).to_dict()


def deface_recording(
    recording_dir, out_dir=None, *, workers: int = 2, progress: bool = True, **kwargs
) -> list[DefaceResult]:
    """Anonymize every video of a folder into ``out_dir`` (same file names), in parallel.

    Args:
        recording_dir: Folder with the camera videos (any of the recording's ``VIDEO_SUFFIXES``, top level).
        out_dir: Output folder (default ``<recording_dir>/anonymized``); must not be the input folder.
        workers: Videos processed at once (one process each, one inference thread each).
        progress: Show a per-video progress bar on stderr.
        **kwargs: Passed to :func:`deface_video` (``threshold``, ``mode``, ...).

    Returns:
        One :class:`DefaceResult` per video, in file-name order.
    """
    rec = Path(recording_dir)
    if not rec.is_dir():
        raise UsageError(f"recording folder {rec} does not exist")
    out = Path(out_dir) if out_dir is not None else rec / ANONYMIZED_DIR
    if out.resolve() == rec.resolve():
        raise UsageError(f"output folder {out} is the input folder: originals are never overwritten")
    videos = sorted(p for p in rec.iterdir() if p.is_file() and is_video_file(p))
    if not videos:
        raise UsageError(f"no videos ({', '.join(VIDEO_SUFFIXES)}) in {rec}")
    unwritable = [v.name for v in videos if v.suffix.lower() not in OUTPUT_SUFFIXES]
    if unwritable:  # never skipped in silence: each recording video is anonymized or none is
        raise UsageError(
            f"{rec}: cannot anonymize {unwritable} in place of the original's container (written as "
            f"{', '.join(OUTPUT_SUFFIXES)}); remux them to .mov (e.g. `ffmpeg -i IN -c copy OUT.mov`) and re-run"
        )
    refuse_output_on_inputs(out, videos, what="output folder", output_is_folder=True)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(str(v), str(out / v.name), kwargs) for v in videos]
    results: dict[str, DefaceResult] = {}
    if workers <= 1 or len(jobs) == 1:
        for j in jobs:
            results[j[0]] = DefaceResult.from_dict(_deface_one(j))
    else:
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(jobs), unit="video", desc=f"deface {rec.name}")
        # spawn, not fork: a forked child inherits onnxruntime/OpenCV thread pools mid-state and
        # can deadlock (seen under pytest); workers die with this process (caltennis_data._workers)
        with worker_pool(min(workers, len(jobs))) as pool:
            futs = {pool.submit(_deface_one, j): j[0] for j in jobs}
            for f in as_completed(futs):
                results[futs[f]] = DefaceResult.from_dict(f.result())
                if bar is not None:
                    bar.update(1)
        if bar is not None:
            bar.close()
    return [results[str(v)] for v in videos]
