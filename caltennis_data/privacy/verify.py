"""Verify an anonymized video against its original and its mask log; record the verdict.

Checks (codes as in ``caltennis check``; errors fail the verification, warnings need a look):

==========================  ========  ==========================================================
``FACES_UNMASKED``          error     a face CenterFace finds in the *original* at the most
                                      sensitive setting (whole frame upsampled ``scale`` = 3x,
                                      threshold 0.2) that is not covered (>= 80 % of its box)
                                      by the logged masks of that frame; on every
                                      ``frame_step``-th frame (default 60, the protocol's),
                                      starting half a step in (between the anonymizer's
                                      full passes, :func:`~caltennis_data.privacy.proof.search_offset`)
``SETTINGS_BELOW_PROTOCOL`` error     threshold, scale, frame step, cover fraction or model
                                      weaker than ``protocol.yaml`` ``privacy.verification``
                                      (a weakened verification never passes)
``MASK_NOT_OBSCURED``       error     a logged mask whose interior sharpness (Laplacian
                                      variance, see :mod:`caltennis_data.privacy.fill`) is above
                                      ``max(factor * original, floor)`` of its fill mode; on
                                      **every** frame, every logged mask
``FRAMES_MISMATCH``         error     frame count, resolution or any PTS differs from the original
``AUDIO_MISMATCH``          error     audio present in one file only, or durations differ
``OUTPUT_FACE_OUTSIDE_MASK`` warning  a detection on the *output* outside the masks (thumbnail
                                      of the output written for human review)
``PSNR_LOW``                warning   PSNR outside the masks below 40 dB on some frame (Y, U and
                                      V samples of the 4:2:0 decode, every frame)
==========================  ========  ==========================================================

Cost and memory: decoding is cheap (planar 4:2:0, no RGB conversion except on sampled
frames, both videos streamed frame by frame); the sensitive pass on the original (18.7 MP per
1080p frame at 3x) is what costs, so it runs on sampled frames, and on overlapping tiles of at
most ``TILE_MAX_PX`` upsampled pixels (one 18.7 MP forward pass held ~4 GB of activations; the
tiles keep a worker under 2 GB, ``benchmarks/results/privacy.md``). Tiles overlap by
``TILE_OVERLAP_PX``, so a face up to that size lies whole inside one tile; larger faces are
found by a coarse pass over the whole frame at ``COARSE_SCALE``. The output pass
(``OUTPUT_FACE_OUTSIDE_MASK``) runs on the same sampled frames but only on crops around
the masks, at the same scale: outside the masks the output equals the original up to the
re-encode (PSNR checked on every frame), so any face there is already a
``FACES_UNMASKED`` error of the original pass; near the masks is where a fill could create or
leave something face-like.

"Zero detections on the output" cannot be the test: CenterFace fires on its own blurred
blobs, so detections *inside* masks are counted, not flagged.

The record ``<anonymized stem>.verify.json`` (type ``caltennis.deface_verification``, schema 2,
see :mod:`caltennis_data.privacy.proof`) binds the camera id, the sha256 of the original, of the
anonymized video and of the mask log, the detector settings, the tool and protocol versions,
and holds ``passed``, counts and findings; :func:`caltennis_data.privacy.gate.require_verified`
checks it. Thumbnails (crops of the *anonymized* output, never of the original) go to
``<anonymized stem>.verify/``.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from caltennis_data._atomic import write_text_atomic
from caltennis_data._version import __version__
from caltennis_data._workers import worker_pool
from caltennis_data.errors import UsageError
from caltennis_data.privacy.fill import (
    MASK_ERODE_PX,
    MIN_ORIGINAL_SHARPNESS,
    RESIDUAL_FLOOR,
    SHARPNESS_FACTOR,
    is_obscured,
    mask_sharpness,
)
from caltennis_data.privacy.masks import mask_log_path, rasterize_masks, read_mask_log
from caltennis_data.privacy.proof import (
    RECORD_SCHEMA_VERSION,
    VERIFY_RECORD_TYPE,
    search_offset,
    settings_problems,
    verification_minimum,
)
from caltennis_data.recording import ANONYMIZED_DIR

__all__ = [
    "Finding",
    "VerifyResult",
    "verify_anonymization",
    "verify_recording",
    "verify_record_path",
    "sha256_file",
    "VERIFY_RECORD_TYPE",
    "COVER_FRACTION",
    "PSNR_MIN_DB",
    "tile_grid",
    "TILE_MAX_PX",
    "TILE_OVERLAP_PX",
    "COARSE_SCALE",
]

#: A detection counts as masked when at least this fraction of its box lies inside masks.
COVER_FRACTION = 0.8
#: Fidelity target outside the masks.
PSNR_MIN_DB = 40.0
#: Largest upsampled tile of the sensitive pass, pixels (bounds the detector's activations).
TILE_MAX_PX = 3_000_000
#: Overlap of neighbouring tiles, frame pixels: a face up to this size lies whole in one tile.
TILE_OVERLAP_PX = 96
#: Scale of the whole-frame pass that finds faces larger than the tile overlap.
COARSE_SCALE = 0.5


def sha256_file(path, chunk: int = 1 << 22) -> str:
    """sha256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def verify_record_path(anonymized) -> Path:
    """``<anonymized stem>.verify.json`` next to the video."""
    p = Path(anonymized)
    return p.with_name(p.stem + ".verify.json")


@dataclass(frozen=True)
class Finding:
    """One problem found: ``code``, ``severity`` (error/warning), where, and a message."""

    code: str
    severity: str
    message: str
    frame: int | None = None
    pts: float | None = None
    box: tuple[float, ...] | None = None
    value: float | None = None
    thumbnail: str | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        if d["box"] is not None:
            d["box"] = [round(float(v), 2) for v in d["box"]]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Finding":
        kw = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        if kw.get("box") is not None:
            kw["box"] = tuple(kw["box"])
        return cls(**kw)

    def __str__(self) -> str:
        where = f" frame {self.frame} (pts {self.pts:.3f} s)" if self.frame is not None and self.pts is not None else ""
        box = f" box {[round(float(v)) for v in self.box]}" if self.box is not None else ""
        thumb = f" [thumbnail {self.thumbnail}]" if self.thumbnail else ""
        return f"{self.severity.upper()} {self.code}{where}{box}: {self.message}{thumb}"


@dataclass(frozen=True)
class VerifyResult:
    """The verdict of :func:`verify_anonymization` (also written as the JSON record)."""

    passed: bool
    original: str
    anonymized: str
    mask_log: str
    original_sha256: str
    anonymized_sha256: str
    mask_log_sha256: str
    settings: dict
    counts: dict
    findings: list[Finding] = field(default_factory=list)
    record_path: str | None = None
    created_utc: str = ""
    tool_version: str = __version__
    camera_id: str = ""
    protocol_version: str = ""
    protocol_minimum: dict = field(default_factory=dict)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "error"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "warning"]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["findings"] = [f.to_dict() for f in self.findings]
        return {"type": VERIFY_RECORD_TYPE, "schema_version": RECORD_SCHEMA_VERSION, **d}

    @classmethod
    def from_dict(cls, d: dict) -> "VerifyResult":
        kw = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        kw["findings"] = [Finding.from_dict(f) for f in d.get("findings", [])]
        return cls(**kw)


def _coverage(box, mask: np.ndarray) -> float:
    h, w = mask.shape
    x1, y1 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
    x2, y2 = min(w, int(np.ceil(box[2]))), min(h, int(np.ceil(box[3])))
    if x2 <= x1 or y2 <= y1:
        return 1.0
    return float(mask[y1:y2, x1:x2].mean())


def _sq_err(a: np.ndarray, b: np.ndarray, keep: np.ndarray) -> tuple[float, int]:
    """Sum of squared differences over ``keep`` and the number of samples (uint8 planes)."""
    import cv2

    d = cv2.absdiff(a, b)
    d[~keep] = 0
    n = int(np.count_nonzero(keep))
    return float(np.dot(d.ravel().astype(np.float32), d.ravel().astype(np.float32))), n


def _psnr_yuv(a: np.ndarray, b: np.ndarray, width: int, height: int, boxes, luma_masks: np.ndarray) -> float:
    """PSNR over the Y, U and V samples of two 4:2:0 frames outside the masks (chroma masks at
    half scale, exactly the pixels :func:`caltennis_data.privacy.fill.fill_yuv420` may change).
    ``luma_masks`` is ``rasterize_masks(boxes, height, width)``, which the caller already has."""
    keep_y = ~luma_masks
    se, n = _sq_err(a[:height], b[:height], keep_y)
    cw, ch = width // 2, height // 2
    keep_c = ~rasterize_masks(boxes, ch, cw, scale=0.5) if boxes else np.ones((ch, cw), bool)
    fa, fb = a[height:].reshape(-1), b[height:].reshape(-1)
    for k in range(2):
        pa = fa[k * cw * ch : (k + 1) * cw * ch].reshape(ch, cw)
        pb = fb[k * cw * ch : (k + 1) * cw * ch].reshape(ch, cw)
        e, m = _sq_err(np.ascontiguousarray(pa), np.ascontiguousarray(pb), keep_c)
        se, n = se + e, n + m
    if n == 0 or se == 0:
        return float("inf")
    return 10.0 * np.log10(255.0**2 * n / se)


def _frames(path: Path):
    """Yield (pts seconds, av.VideoFrame, yuv420p array (H*3/2, W)) in presentation order."""
    import av

    with av.open(str(path)) as c:
        s = c.streams.video[0]
        s.thread_type = "AUTO"
        for f in c.decode(s):
            yuv = f.to_ndarray() if f.format.name in ("yuv420p", "yuvj420p") else None
            if yuv is None or yuv.shape != (f.height * 3 // 2, f.width):
                yuv = f.reformat(format="yuv420p").to_ndarray()
            yield float(f.pts * s.time_base) if f.pts is not None else None, f, yuv


def _audio_duration(path: Path) -> float | None:
    import av

    with av.open(str(path)) as c:
        if not c.streams.audio:
            return None
        a = c.streams.audio[0]
        end = 0.0
        start = None
        for p in c.demux(a):
            if p.pts is None:
                continue
            t0 = float(p.pts * a.time_base)
            start = t0 if start is None else min(start, t0)
            end = max(end, t0 + float((p.duration or 0) * a.time_base))
        return None if start is None else end - start


def _thumbnail(rgb: np.ndarray, box, folder: Path, name: str) -> str:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    h, w = rgb.shape[:2]
    x1, y1, x2, y2 = box
    s = max(x2 - x1, y2 - y1)
    xa, ya = max(0, int(x1 - s)), max(0, int(y1 - s))
    xb, yb = min(w, int(x2 + s)), min(h, int(y2 + s))
    crop = np.ascontiguousarray(rgb[ya:yb, xa:xb, ::-1])
    crop = cv2.resize(
        crop,
        None,
        fx=max(1.0, 128 / max(1, crop.shape[0])),
        fy=max(1.0, 128 / max(1, crop.shape[0])),
        interpolation=cv2.INTER_NEAREST,
    )
    cv2.rectangle(crop, (0, 0), (crop.shape[1] - 1, crop.shape[0] - 1), (0, 0, 255), 1)
    p = folder / name
    cv2.imwrite(str(p), crop)
    return str(p)


def verify_anonymization(
    original,
    anonymized,
    mask_log=None,
    *,
    threshold: float | None = None,
    scale: float | None = None,
    frame_step: int | None = None,
    camera_id: str | None = None,
    max_thumbnails: int = 50,
    write_record: bool = True,
    model_path=None,
    backend: str = "auto",
    num_threads: int | None = 1,  # batch (issue 18): one inference thread, as deface_video
    progress: bool = False,
) -> VerifyResult:
    """Check that an anonymized video hides every face of its original (see module docstring).

    Args:
        original: The original video.
        anonymized: The output of :func:`caltennis_data.privacy.video.deface_video`.
        mask_log: Its mask log (default ``<anonymized stem>.masks.jsonl``).
        threshold: CenterFace threshold of the sensitive detection pass (default: the protocol's
            ``privacy.verification.max_threshold``, 0.2).
        scale: Upsampling of the whole frame for the sensitive pass (default: the protocol's
            ``min_scale``, 3x: finds 10 px faces).
        frame_step: Run the face detection on every ``frame_step``-th frame (default: the
            protocol's ``max_frame_step``, 60: once a second at 60 fps; PTS, masks' sharpness
            and PSNR are checked on every frame). Settings weaker than the protocol's give a ``SETTINGS_BELOW_PROTOCOL`` error.
        camera_id: The camera verified (default: the original's file stem, ``<camera>.mov``).
        max_thumbnails: Stop writing thumbnails after this many.
        write_record: Write ``<anonymized stem>.verify.json``.
        model_path, backend, num_threads: CenterFace options (``num_threads`` default 1, as
            ``deface_video``: onnxruntime's own pool, one thread per core, cost 1.6x the CPU
            time on 2 cores, its threads spinning, ``benchmarks/results/batch.md``; None: that pool).
        progress: tqdm bar on stderr.

    Returns:
        A :class:`VerifyResult`; ``passed`` is False when any error was found.
    """
    from caltennis_data.media.probe import probe_video
    from caltennis_data.privacy.centerface import CenterFace

    orig, anon = Path(original), Path(anonymized)
    for p, what in ((orig, "original"), (anon, "anonymized")):
        if not p.is_file():
            raise UsageError(f"{what} video {p} does not exist")
    minimum = verification_minimum()
    threshold = minimum.max_threshold if threshold is None else float(threshold)
    scale = minimum.min_scale if scale is None else float(scale)
    frame_step = minimum.max_frame_step if frame_step is None else frame_step
    if isinstance(frame_step, bool) or not isinstance(frame_step, int) or frame_step < 1:
        raise UsageError(f"frame_step must be an integer >= 1, got {frame_step!r}")
    if not (math.isfinite(threshold) and 0 < threshold < 1):
        raise UsageError(f"threshold must be in (0, 1), got {threshold}")
    if not (math.isfinite(scale) and 0.25 <= scale <= 8):
        raise UsageError(f"scale must be in [0.25, 8], got {scale}")
    camera_id = orig.stem if camera_id is None else str(camera_id)
    log_path = Path(mask_log) if mask_log else mask_log_path(anon)
    header, masks = read_mask_log(log_path)
    mode = header.get("mode", "blur")
    factor = SHARPNESS_FACTOR.get(mode, 0.1)
    floor = RESIDUAL_FLOOR.get(mode, 20.0)
    thumbs = anon.with_name(anon.stem + ".verify")
    findings: list[Finding] = []
    counts = {
        "frames": 0,
        "frames_checked_for_faces": 0,
        "faces_in_original": 0,
        "faces_unmasked": 0,
        "masks": sum(len(v) for v in masks.values()),
        "masks_checked": 0,
        "masks_not_obscured": 0,
        "output_detections_inside_masks": 0,
        "output_detections_outside_masks": 0,
        "thumbnails": 0,
    }
    pa, pb = probe_video(orig), probe_video(anon)
    if (pa.width, pa.height) != (pb.width, pb.height):
        findings.append(
            Finding(
                "FRAMES_MISMATCH",
                "error",
                f"resolution {pb.width}x{pb.height} differs from the original {pa.width}x{pa.height}",
            )
        )
    if pa.frame_count != pb.frame_count:
        findings.append(Finding("FRAMES_MISMATCH", "error", f"{pb.frame_count} frames, original has {pa.frame_count}"))
    elif not np.array_equal(pa.pts_s, pb.pts_s):
        i = int(np.argmax(pa.pts_s != pb.pts_s))
        findings.append(
            Finding(
                "FRAMES_MISMATCH",
                "error",
                f"PTS differ from frame {i}: {pb.pts_s[i]!r} s vs original {pa.pts_s[i]!r} s",
                frame=i,
                pts=float(pa.pts_s[i]),
            )
        )
    if pa.rotation != pb.rotation:
        findings.append(
            Finding("FRAMES_MISMATCH", "error", f"rotation {pb.rotation} differs from the original {pa.rotation}")
        )
    da, db = _audio_duration(orig), _audio_duration(anon)
    if (da is None) != (db is None) or (da is not None and abs(da - db) > 1e-3):
        findings.append(
            Finding("AUDIO_MISMATCH", "error", f"audio duration {db} s vs original {da} s (None = no audio stream)")
        )
    # every input is at most one tile of TILE_MAX_PX upsampled pixels, which bounds what the arena
    # holds (0.95 GB peak measured); without the arena the tiles cost 23 % more CPU
    # (benchmarks/results/deface_memory.md)
    model = CenterFace(model_path, backend=backend, num_threads=num_threads, arena_max_input_px=None)
    offset = search_offset(frame_step, pa.frame_count or 0)
    psnrs: list[float] = []
    ratios: list[float] = []
    bar = None
    t_start = time.perf_counter()
    t_detect = 0.0
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=pa.frame_count or None, unit="frame", desc=f"verify {anon.name}", leave=False)

    def thumb(rgb, box, name):
        if counts["thumbnails"] >= max_thumbnails:
            return None
        counts["thumbnails"] += 1
        return _thumbnail(rgb, box, thumbs, name)

    for i, ((ta, fa, yuv_a), (tb, fb, yuv_b)) in enumerate(zip(_frames(orig), _frames(anon))):
        counts["frames"] += 1
        ms = masks.get(i, [])
        boxes = [m.box for m in ms]
        if yuv_a.shape != yuv_b.shape:
            continue  # FRAMES_MISMATCH already reported (resolution)
        h, w = fa.height, fa.width
        ya, yb = yuv_a[:h], yuv_b[:h]
        raster = rasterize_masks(boxes, h, w) if boxes else np.zeros((h, w), bool)
        psnrs.append(_psnr_yuv(yuv_a, yuv_b, w, h, boxes, raster))
        for m in ms:
            sa = mask_sharpness(ya, m.box, mode, raster)
            if sa is None or sa < MIN_ORIGINAL_SHARPNESS:
                continue
            sb = mask_sharpness(yb, m.box, mode, raster) or 0.0
            counts["masks_checked"] += 1
            ratio = sb / sa
            ratios.append(ratio)
            if not is_obscured(sa, sb, mode):
                counts["masks_not_obscured"] += 1
                findings.append(
                    Finding(
                        "MASK_NOT_OBSCURED",
                        "error",
                        f"sharpness inside the mask is {sb:.1f} = {ratio:.3f} of the original "
                        f"{sa:.1f} (mode {mode!r} must reach <= {factor} of it or <= {floor})",
                        i,
                        ta,
                        m.box,
                        ratio,
                        thumb(
                            fb.to_ndarray(format="rgb24"), m.box, f"mask_f{i:06d}_{counts['masks_not_obscured']}.png"
                        ),
                    )
                )
        if i % frame_step == offset:
            t0 = time.perf_counter()
            counts["frames_checked_for_faces"] += 1
            rgb_a = fa.to_ndarray(format="rgb24")
            rgb_b = None
            for bx, sc in zip(*_sensitive(model, rgb_a, threshold, scale)):
                counts["faces_in_original"] += 1
                cov = _coverage(bx, raster)
                if cov < COVER_FRACTION:
                    counts["faces_unmasked"] += 1
                    rgb_b = fb.to_ndarray(format="rgb24") if rgb_b is None else rgb_b
                    findings.append(
                        Finding(
                            "FACES_UNMASKED",
                            "error",
                            f"face (score {sc:.2f}) in the original is only {cov:.0%} inside the logged masks",
                            i,
                            ta,
                            tuple(bx),
                            float(sc),
                            thumb(rgb_b, bx, f"unmasked_f{i:06d}_{counts['faces_unmasked']}.png"),
                        )
                    )
            if boxes:
                rgb_b = fb.to_ndarray(format="rgb24") if rgb_b is None else rgb_b
                for bx, sc in zip(*_sensitive_near_masks(model, rgb_b, boxes, threshold, scale)):
                    if _coverage(bx, raster) >= COVER_FRACTION:
                        counts["output_detections_inside_masks"] += 1
                    else:
                        counts["output_detections_outside_masks"] += 1
                        findings.append(
                            Finding(
                                "OUTPUT_FACE_OUTSIDE_MASK",
                                "warning",
                                f"detection (score {sc:.2f}) on the output outside the masks: review the thumbnail",
                                i,
                                tb,
                                tuple(bx),
                                float(sc),
                                thumb(rgb_b, bx, f"output_f{i:06d}_{counts['output_detections_outside_masks']}.png"),
                            )
                        )
            t_detect += time.perf_counter() - t0
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    counts["seconds"] = round(time.perf_counter() - t_start, 2)
    counts["seconds_detection"] = round(t_detect, 2)
    finite = [p for p in psnrs if np.isfinite(p)]
    counts["psnr_outside_masks_min_db"] = round(float(min(finite)), 3) if finite else None
    counts["psnr_outside_masks_mean_db"] = round(float(np.mean(finite)), 3) if finite else None
    counts["sharpness_ratio_max"] = round(float(max(ratios)), 5) if ratios else None
    counts["sharpness_ratio_median"] = round(float(np.median(ratios)), 5) if ratios else None
    if finite and min(finite) < PSNR_MIN_DB:
        i = int(np.argmin([p if np.isfinite(p) else 1e9 for p in psnrs]))
        findings.append(
            Finding(
                "PSNR_LOW",
                "warning",
                f"PSNR outside the masks {min(finite):.1f} dB < {PSNR_MIN_DB} dB",
                frame=i,
                value=min(finite),
            )
        )
    settings = {
        "threshold": threshold,
        "scale": scale,
        "frame_step": frame_step,
        "frame_offset": offset,
        "cover_fraction": COVER_FRACTION,
        "tile_max_px": TILE_MAX_PX,
        "tile_overlap_px": TILE_OVERLAP_PX,
        "coarse_scale": COARSE_SCALE,
        "mode": mode,
        "sharpness_factor": factor,
        "residual_floor": floor,
        "mask_erode_px": MASK_ERODE_PX,
        "output_pass": "crops around masks",
        "model_sha256": model.model_sha256,
        "deface_settings": header.get("settings", {}),
    }
    weak = settings_problems(settings, minimum)
    if weak:
        findings.append(
            Finding(
                "SETTINGS_BELOW_PROTOCOL",
                "error",
                "verification settings weaker than protocol.yaml privacy.verification: "
                + "; ".join(weak)
                + " (such a verification cannot pass; use the defaults)",
            )
        )
    result = VerifyResult(
        passed=not any(f.severity == "error" for f in findings),
        original=str(orig),
        anonymized=str(anon),
        mask_log=str(log_path),
        original_sha256=sha256_file(orig),
        anonymized_sha256=sha256_file(anon),
        mask_log_sha256=sha256_file(log_path),
        settings=settings,
        counts=counts,
        findings=findings,
        record_path=str(verify_record_path(anon)) if write_record else None,
        created_utc=datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        camera_id=camera_id,
        protocol_version=minimum.protocol_version,
        protocol_minimum=minimum.to_dict(),
    )
    if write_record:
        write_text_atomic(
            verify_record_path(anon),
            json.dumps(result.to_dict(), indent=1, allow_nan=False, default=_json_default) + "\n",
        )
    return result


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def tile_grid(
    width: int, height: int, scale: float, *, max_px: int | None = None, overlap: int | None = None
) -> list[tuple[int, int, int, int]]:
    """Equal-sized tiles ``(x, y, w, h)`` covering a ``width`` x ``height`` image whose upsampled
    size (``w * h * scale**2``) is at most ``max_px``, neighbours overlapping by >= ``overlap``
    pixels (defaults :data:`TILE_MAX_PX`, :data:`TILE_OVERLAP_PX`); the grid with the fewest
    total pixels. One tile when the whole image fits.

    >>> tile_grid(320, 180, 3.0)
    [(0, 0, 320, 180)]
    >>> g = tile_grid(1920, 1080, 3.0); len(g), g[0][2:], g[-1][:2]
    (8, (552, 588), (1368, 492))
    """
    max_px = TILE_MAX_PX if max_px is None else max_px
    overlap = TILE_OVERLAP_PX if overlap is None else overlap
    if width * height * scale * scale <= max_px:
        return [(0, 0, width, height)]
    best = None
    for nx in range(1, 33):
        tw = min(width, math.ceil((width + (nx - 1) * overlap) / nx))
        for ny in range(1, 33):
            th = min(height, math.ceil((height + (ny - 1) * overlap) / ny))
            if tw * th * scale * scale <= max_px:
                if best is None or nx * ny * tw * th < best[0]:
                    best = (nx * ny * tw * th, nx, ny, tw, th)
                break  # more rows only add pixels
    if best is None:
        raise UsageError(f"cannot tile a {width}x{height} frame at scale {scale} into tiles of <= {max_px} px")
    _, nx, ny, tw, th = best

    def starts(n, size, full):
        return [0] if n == 1 else [round(k * (full - size) / (n - 1)) for k in range(n)]

    return [(x, y, tw, th) for y in starts(ny, th, height) for x in starts(nx, tw, width)]


def _sensitive(model, rgb: np.ndarray, threshold: float, scale: float):
    d = _sensitive_detections(model, rgb, threshold, scale)
    return d.boxes, d.scores


def _sensitive_detections(model, rgb: np.ndarray, threshold: float, scale: float):
    """The sensitive pass: ``rgb`` upsampled by ``scale``, on tiles of bounded size (plus a
    coarse whole-image pass for faces larger than the tiles' overlap when tiled)."""
    from caltennis_data.privacy.centerface import FaceDetections, nms

    h, w = rgb.shape[:2]
    tiles = tile_grid(w, h, scale)
    found = []
    for x, y, tw, th in tiles:
        crop = rgb if len(tiles) == 1 else np.ascontiguousarray(rgb[y : y + th, x : x + tw])
        found.append(model.detect(crop, threshold, scale=scale).shifted(x, y))
    if len(tiles) > 1:
        found.append(model.detect(rgb, threshold, scale=COARSE_SCALE))
    d = FaceDetections.concat(found)
    if len(tiles) > 1 and len(d):
        d = d.take(nms(d.boxes, d.scores, 0.3))
    return d


def _sensitive_near_masks(model, rgb: np.ndarray, boxes, threshold: float, scale: float):
    """The sensitive pass on crops around the masks only (each mask padded by its own size)."""
    from caltennis_data.privacy.centerface import FaceDetections
    from caltennis_data.privacy.detect import _merge_boxes

    h, w = rgb.shape[:2]
    crops = []
    for x1, y1, x2, y2 in boxes:
        s = max(x2 - x1, y2 - y1, 8.0)
        crops.append([max(0.0, x1 - s), max(0.0, y1 - s), min(float(w), x2 + s), min(float(h), y2 + s)])
    found = []
    for x1, y1, x2, y2 in _merge_boxes(crops):
        xa, ya, xb, yb = int(x1), int(y1), int(np.ceil(x2)), int(np.ceil(y2))
        if xb - xa >= 4 and yb - ya >= 4:
            found.append(
                _sensitive_detections(model, np.ascontiguousarray(rgb[ya:yb, xa:xb]), threshold, scale).shifted(xa, ya)
            )
    d = FaceDetections.concat(found)
    return d.boxes, d.scores


def _verify_one(args: tuple) -> dict:
    original, anonymized, kwargs = args
    return verify_anonymization(original, anonymized, **kwargs).to_dict()


def verify_recording(recording_dir, anonymized_dir=None, *, workers: int = 1, **kwargs) -> list[VerifyResult]:
    """Verify every anonymized video of a folder against the same-named original.

    Args:
        recording_dir: Folder with the original camera videos.
        anonymized_dir: Folder with the outputs (default ``<recording_dir>/anonymized``).
        workers: Videos verified at once (one process each; give each ``num_threads=1``).
        **kwargs: Passed to :func:`verify_anonymization` (``frame_step``, ``scale``, ...).

    Returns:
        One :class:`VerifyResult` per anonymized video, in file-name order.

    Raises:
        UsageError: When a folder is missing, has no videos, or an original is missing.
    """
    rec = Path(recording_dir)
    anon = Path(anonymized_dir) if anonymized_dir is not None else rec / ANONYMIZED_DIR
    if not anon.is_dir():
        raise UsageError(f"anonymized folder {anon} does not exist; run `caltennis deface {rec} {anon}` first")
    videos = sorted(
        p for p in anon.iterdir() if p.suffix.lower() in (".mov", ".mp4", ".m4v") and not p.name.startswith(".")
    )
    if not videos:
        raise UsageError(f"no anonymized videos in {anon}")
    jobs = []
    for v in videos:
        original = rec / v.name
        if not original.is_file():
            raise UsageError(f"{v.name}: no original {original} to verify against")
        jobs.append((str(original), str(v), kwargs))
    if workers <= 1 or len(jobs) == 1:
        return [VerifyResult.from_dict(_verify_one(j)) for j in jobs]
    # spawn, not fork: see deface_recording (onnxruntime thread pools in a forked child)
    with worker_pool(min(workers, len(jobs))) as pool:
        return [VerifyResult.from_dict(d) for d in pool.map(_verify_one, jobs)]
