"""Verify an anonymized video against its original and its mask log; record the verdict.

Checks (rows of the code table of ``caltennis check``, :mod:`caltennis_data.protocol.codes`, privacy group;
errors fail the verification, warnings need a look; reported as its
:class:`~caltennis_data.protocol.findings.Finding`, located by :class:`UnblurredFace`):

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

The record ``<anonymized stem>.verify.json`` (type ``caltennis.deface_verification``, schema 3,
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
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from caltennis_data._atomic import write_text_atomic
from caltennis_data._threads import configure_decoder
from caltennis_data._version import __version__
from caltennis_data._workers import worker_pool
from caltennis_data.errors import FormatError, UsageError
from caltennis_data.privacy.fill import (
    MASK_ERODE_PX,
    MIN_ORIGINAL_SHARPNESS,
    RESIDUAL_FLOOR,
    SHARPNESS_FACTOR,
    is_obscured,
    mask_sharpness,
)
from caltennis_data.privacy.masks import MaskEntry, mask_log_path, rasterize_masks, read_mask_log
from caltennis_data.privacy.proof import (
    READABLE_SCHEMA_VERSIONS,
    RECORD_SCHEMA_VERSION,
    VERIFY_RECORD_TYPE,
    VerificationMinimum,
    search_offset,
    settings_problems,
    verification_minimum,
)
from caltennis_data.protocol.findings import Finding, make_finding
from caltennis_data.recording import ANONYMIZED_DIR, is_video_file

__all__ = [
    "UnblurredFace",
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
class UnblurredFace:
    """A face the verification found possibly visible in the output, where to look at it.

    The evidence behind one ``FACES_UNMASKED``, ``MASK_NOT_OBSCURED`` or
    ``OUTPUT_FACE_OUTSIDE_MASK`` finding (``code``): a face of the original outside the masks, a
    mask left sharp, or a detection on the output outside the masks.

    Attributes:
        code: The finding code it backs.
        frame: Frame index (decode order = presentation order).
        pts: The frame's PTS, seconds (None when the frame has none).
        box: ``(x1, y1, x2, y2)`` pixels: the detected face, or the mask.
        value: The detector's score, or for ``MASK_NOT_OBSCURED`` the sharpness ratio output/original.
        thumbnail: A crop of the *anonymized* output around the box (None past ``max_thumbnails``).
    """

    code: str
    frame: int
    pts: float | None
    box: tuple[float, ...]
    value: float
    thumbnail: str | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["box"] = [round(float(v), 2) for v in self.box]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "UnblurredFace":
        kw = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        return cls(**{**kw, "box": tuple(kw["box"])})

    def where(self) -> str:
        """``frame 31 (pts 0.517 s) box [x1, y1, x2, y2]`` (the start of its finding's message)."""
        pts = f" (pts {self.pts:.3f} s)" if self.pts is not None else ""
        return f"frame {self.frame}{pts} box {[round(float(v)) for v in self.box]}"


@dataclass(frozen=True)
class VerifyResult:
    """The verdict of :func:`verify_anonymization` (also written as the JSON record).

    ``findings`` are the checker's :class:`~caltennis_data.protocol.findings.Finding` (codes of
    the code table, ``caltennis check``'s privacy group); ``unblurred_faces`` locate the face
    findings (frame, box, thumbnail).
    """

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
    unblurred_faces: list[UnblurredFace] = field(default_factory=list)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.is_error]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity == "warning"]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["findings"] = [f.to_dict() for f in self.findings]
        d["unblurred_faces"] = [u.to_dict() for u in self.unblurred_faces]
        return {"type": VERIFY_RECORD_TYPE, "schema_version": RECORD_SCHEMA_VERSION, **d}

    @classmethod
    def from_dict(cls, d: dict) -> "VerifyResult":
        """Read a record of schema 3, or of schema 2 (its findings converted; see docs/privacy.md).

        Raises:
            FormatError: For another type or schema version (re-run the verification).
        """
        if d.get("type") != VERIFY_RECORD_TYPE or d.get("schema_version") not in READABLE_SCHEMA_VERSIONS:
            raise FormatError(
                f"not a verification record of schema {READABLE_SCHEMA_VERSIONS} (type {d.get('type')!r}, "
                f"schema_version {d.get('schema_version')!r}); re-run `caltennis deface --verify`"
            )
        kw = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        try:
            if d["schema_version"] == 2:
                kw["findings"], kw["unblurred_faces"] = _from_schema_2(d.get("findings", []), d.get("camera_id"))
            else:
                kw["findings"] = [Finding.from_dict(f) for f in d.get("findings", [])]
                kw["unblurred_faces"] = [UnblurredFace.from_dict(u) for u in d.get("unblurred_faces", [])]
            return cls(**kw)
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise FormatError(
                f"malformed verification record ({type(exc).__name__}: {exc}); re-run `caltennis deface --verify`"
            ) from exc


def _from_schema_2(old: list, camera: str | None) -> tuple[list[Finding], list[UnblurredFace]]:
    """Schema 2 findings (``code, severity, message, frame, pts, box, value, thumbnail``) as
    protocol findings and, where they have a box, unblurred faces."""
    findings, faces = [], []
    for f in old:
        pts = f.get("pts")
        findings.append(
            make_finding(
                f["code"], f["message"], camera=camera or None, start_s=pts, end_s=pts, measured=f.get("value")
            )
        )
        if f.get("box") is not None and f.get("frame") is not None:
            faces.append(UnblurredFace(f["code"], f["frame"], pts, tuple(f["box"]), f.get("value"), f.get("thumbnail")))
    return findings, faces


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
        configure_decoder(s)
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


@dataclass(frozen=True)
class _VerifyPlan:
    """One verification, resolved and validated: the files, the sensitive pass, the masks and their fill."""

    original: Path
    anonymized: Path
    mask_log: Path
    camera_id: str
    threshold: float
    scale: float
    frame_step: int
    minimum: VerificationMinimum
    header: dict
    masks: dict[int, list[MaskEntry]]
    max_thumbnails: int

    @property
    def mode(self) -> str:
        return self.header.get("mode", "blur")

    @property
    def sharpness_factor(self) -> float:
        return SHARPNESS_FACTOR.get(self.mode, 0.1)

    @property
    def residual_floor(self) -> float:
        return RESIDUAL_FLOOR.get(self.mode, 20.0)

    @property
    def thumbnails(self) -> Path:
        return self.anonymized.with_name(self.anonymized.stem + ".verify")

    def finding(self, code: str, message: str, **kw) -> Finding:
        """A finding of this verification (for its camera)."""
        return make_finding(code, message, camera=self.camera_id, **kw)


def _plan(original, anonymized, mask_log, *, threshold, scale, frame_step, camera_id, max_thumbnails) -> _VerifyPlan:
    """The settings of :func:`verify_anonymization` resolved against the protocol's and checked."""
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
    log_path = Path(mask_log) if mask_log else mask_log_path(anon)
    header, masks = read_mask_log(log_path)
    return _VerifyPlan(
        orig,
        anon,
        log_path,
        orig.stem if camera_id is None else str(camera_id),
        threshold,
        scale,
        frame_step,
        minimum,
        header,
        masks,
        max_thumbnails,
    )


def _file_findings(plan: _VerifyPlan, pa, pb, da: float | None, db: float | None) -> list[Finding]:
    """``FRAMES_MISMATCH`` / ``AUDIO_MISMATCH``: probes ``pa`` (original), ``pb`` (anonymized)
    and audio durations ``da``, ``db`` (None: no audio stream) compared."""
    out: list[Finding] = []

    def differ(message: str, measured, expected, code: str = "FRAMES_MISMATCH", **where) -> None:
        out.append(plan.finding(code, message, measured=measured, expected=expected, **where))

    if (pa.width, pa.height) != (pb.width, pb.height):
        differ(
            f"resolution {pb.width}x{pb.height} differs from the original {pa.width}x{pa.height}",
            [pb.width, pb.height],
            [pa.width, pa.height],
        )
    if pa.frame_count != pb.frame_count:
        differ(f"{pb.frame_count} frames, original has {pa.frame_count}", pb.frame_count, pa.frame_count)
    elif not np.array_equal(pa.pts_s, pb.pts_s):
        i = int(np.argmax(pa.pts_s != pb.pts_s))
        t = float(pa.pts_s[i])
        differ(
            f"PTS differ from frame {i}: {pb.pts_s[i]!r} s vs original {pa.pts_s[i]!r} s",
            float(pb.pts_s[i]),
            t,
            start_s=t,
            end_s=t,
        )
    if pa.rotation != pb.rotation:
        differ(f"rotation {pb.rotation} differs from the original {pa.rotation}", pb.rotation, pa.rotation)
    if (da is None) != (db is None) or (da is not None and abs(da - db) > 1e-3):
        differ(f"audio duration {db} s vs original {da} s (None = no audio stream)", db, da, code="AUDIO_MISMATCH")
    return out


#: code -> (its count, thumbnail name prefix, message) of a detection outside the masks
_OUTSIDE_MASKS = {
    "FACES_UNMASKED": (
        "faces_unmasked",
        "unmasked",
        "face (score {score:.2f}) in the original is only {cov:.0%} inside the logged masks",
    ),
    "OUTPUT_FACE_OUTSIDE_MASK": (
        "output_detections_outside_masks",
        "output",
        "detection (score {score:.2f}) on the output outside the masks: review the thumbnail",
    ),
}


class _FrameScan:
    """The per-frame checks of one verification (masks, PSNR, the sensitive passes) and what they found."""

    def __init__(self, plan: _VerifyPlan, model, offset: int):
        self.plan, self.model, self.offset = plan, model, offset
        self.counts = {
            "frames": 0,
            "frames_checked_for_faces": 0,
            "faces_in_original": 0,
            "faces_unmasked": 0,
            "masks": sum(len(v) for v in plan.masks.values()),
            "masks_checked": 0,
            "masks_not_obscured": 0,
            "output_detections_inside_masks": 0,
            "output_detections_outside_masks": 0,
            "thumbnails": 0,
        }
        self.findings: list[Finding] = []
        self.faces: list[UnblurredFace] = []
        self.psnrs: list[float] = []
        self.ratios: list[float] = []
        self.seconds_detection = 0.0

    def run(self, frame_count: int | None, progress: bool) -> None:
        """Decode both videos in lockstep and check every frame pair (tqdm bar with ``progress``)."""
        plan = self.plan
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=frame_count or None, unit="frame", desc=f"verify {plan.anonymized.name}", leave=False)
        t_start = time.perf_counter()
        for i, (a, b) in enumerate(zip(_frames(plan.original), _frames(plan.anonymized))):
            self.frame(i, a, b)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        self._summarize(time.perf_counter() - t_start)

    def frame(self, i: int, a: tuple, b: tuple) -> None:
        """Check frame ``i``: ``a``, ``b`` are ``(pts, av.VideoFrame, yuv420p)`` of original and output."""
        (ta, fa, yuv_a), (tb, fb, yuv_b) = a, b
        self.counts["frames"] += 1
        if yuv_a.shape != yuv_b.shape:
            return  # FRAMES_MISMATCH already reported (resolution)
        ms = self.plan.masks.get(i, [])
        boxes = [m.box for m in ms]
        h, w = fa.height, fa.width
        raster = rasterize_masks(boxes, h, w) if boxes else np.zeros((h, w), bool)
        self.psnrs.append(_psnr_yuv(yuv_a, yuv_b, w, h, boxes, raster))
        rgb_b = _lazy_rgb(fb)
        self._check_masks(i, ta, yuv_a[:h], yuv_b[:h], ms, raster, rgb_b)
        if i % self.plan.frame_step == self.offset:
            t0 = time.perf_counter()
            self.counts["frames_checked_for_faces"] += 1
            self._search_original(i, ta, fa.to_ndarray(format="rgb24"), raster, rgb_b)
            if boxes:
                self._search_output(i, tb, boxes, raster, rgb_b)
            self.seconds_detection += time.perf_counter() - t0

    def _check_masks(self, i, pts, ya, yb, ms, raster, rgb_b) -> None:
        """``MASK_NOT_OBSCURED``: every logged mask of the frame, sharpness of output vs original."""
        plan, c = self.plan, self.counts
        for m in ms:
            sa = mask_sharpness(ya, m.box, plan.mode, raster)
            if sa is None or sa < MIN_ORIGINAL_SHARPNESS:
                continue
            sb = mask_sharpness(yb, m.box, plan.mode, raster) or 0.0
            c["masks_checked"] += 1
            ratio = sb / sa
            self.ratios.append(ratio)
            if not is_obscured(sa, sb, plan.mode):
                c["masks_not_obscured"] += 1
                self._report(
                    UnblurredFace("MASK_NOT_OBSCURED", i, pts, m.box, ratio),
                    f"sharpness inside the mask is {sb:.1f} = {ratio:.3f} of the original {sa:.1f} (mode "
                    f"{plan.mode!r} must reach <= {plan.sharpness_factor} of it or <= {plan.residual_floor})",
                    rgb_b,
                    f"mask_f{i:06d}_{c['masks_not_obscured']}.png",
                    measured=round(ratio, 5),
                    expected=plan.sharpness_factor,
                )

    def _search_original(self, i, pts, rgb_a, raster, rgb_b) -> None:
        """``FACES_UNMASKED``: the sensitive pass on the original, each face's cover by the masks."""
        for bx, sc in zip(*_sensitive(self.model, rgb_a, self.plan.threshold, self.plan.scale)):
            self.counts["faces_in_original"] += 1
            cov = _coverage(bx, raster)
            if cov < COVER_FRACTION:
                self._outside_masks("FACES_UNMASKED", i, pts, bx, sc, cov, rgb_b)

    def _search_output(self, i, pts, boxes, raster, rgb_b) -> None:
        """``OUTPUT_FACE_OUTSIDE_MASK``: the sensitive pass on the output around the masks."""
        for bx, sc in zip(*_sensitive_near_masks(self.model, rgb_b(), boxes, self.plan.threshold, self.plan.scale)):
            cov = _coverage(bx, raster)
            if cov >= COVER_FRACTION:
                self.counts["output_detections_inside_masks"] += 1
            else:
                self._outside_masks("OUTPUT_FACE_OUTSIDE_MASK", i, pts, bx, sc, cov, rgb_b)

    def _outside_masks(self, code: str, i: int, pts, box, score, cov: float, rgb_b) -> None:
        """A detection less than :data:`COVER_FRACTION` inside the masks, counted and reported."""
        counter, prefix, text = _OUTSIDE_MASKS[code]
        self.counts[counter] += 1
        self._report(
            UnblurredFace(code, i, pts, tuple(box), float(score)),
            text.format(score=score, cov=cov),
            rgb_b,
            f"{prefix}_f{i:06d}_{self.counts[counter]}.png",
            measured=round(cov, 4),
            expected=COVER_FRACTION,
        )

    def _report(self, face: UnblurredFace, message: str, rgb_b, thumb_name: str, **values) -> None:
        """Record ``face`` (with a thumbnail of the output, while the budget lasts) and its finding."""
        thumb = None
        if self.counts["thumbnails"] < self.plan.max_thumbnails:
            self.counts["thumbnails"] += 1
            thumb = _thumbnail(rgb_b(), face.box, self.plan.thumbnails, thumb_name)
        face = replace(face, thumbnail=thumb)
        self.faces.append(face)
        tail = f" [thumbnail {thumb}]" if thumb else ""
        self.findings.append(
            self.plan.finding(face.code, f"{face.where()}: {message}{tail}", start_s=face.pts, end_s=face.pts, **values)
        )

    def _summarize(self, seconds: float) -> None:
        """Timings, PSNR and sharpness figures into the counts; ``PSNR_LOW``."""
        c, psnrs, ratios = self.counts, self.psnrs, self.ratios
        c["seconds"] = round(seconds, 2)
        c["seconds_detection"] = round(self.seconds_detection, 2)
        finite = [p for p in psnrs if np.isfinite(p)]
        c["psnr_outside_masks_min_db"] = round(float(min(finite)), 3) if finite else None
        c["psnr_outside_masks_mean_db"] = round(float(np.mean(finite)), 3) if finite else None
        c["sharpness_ratio_max"] = round(float(max(ratios)), 5) if ratios else None
        c["sharpness_ratio_median"] = round(float(np.median(ratios)), 5) if ratios else None
        if finite and min(finite) < PSNR_MIN_DB:
            i = int(np.argmin([p if np.isfinite(p) else 1e9 for p in psnrs]))
            self.findings.append(
                self.plan.finding(
                    "PSNR_LOW",
                    f"frame {i}: PSNR outside the masks {min(finite):.1f} dB < {PSNR_MIN_DB} dB",
                    measured=round(float(min(finite)), 3),
                    expected=PSNR_MIN_DB,
                )
            )


def _lazy_rgb(frame):
    """A function returning ``frame`` as RGB, converted on the first call only."""
    held: list[np.ndarray] = []

    def rgb() -> np.ndarray:
        if not held:
            held.append(frame.to_ndarray(format="rgb24"))
        return held[0]

    return rgb


def _settings(plan: _VerifyPlan, offset: int, model_sha256: str) -> dict:
    """The record's ``settings``: the sensitive pass, the mask checks, the anonymizer's settings."""
    return {
        "threshold": plan.threshold,
        "scale": plan.scale,
        "frame_step": plan.frame_step,
        "frame_offset": offset,
        "cover_fraction": COVER_FRACTION,
        "tile_max_px": TILE_MAX_PX,
        "tile_overlap_px": TILE_OVERLAP_PX,
        "coarse_scale": COARSE_SCALE,
        "mode": plan.mode,
        "sharpness_factor": plan.sharpness_factor,
        "residual_floor": plan.residual_floor,
        "mask_erode_px": MASK_ERODE_PX,
        "output_pass": "crops around masks",
        "model_sha256": model_sha256,
        "deface_settings": plan.header.get("settings", {}),
    }


def _settings_findings(plan: _VerifyPlan, settings: dict) -> list[Finding]:
    """``SETTINGS_BELOW_PROTOCOL`` when ``settings`` are weaker than the protocol's."""
    weak = settings_problems(settings, plan.minimum)
    if not weak:
        return []
    return [
        plan.finding(
            "SETTINGS_BELOW_PROTOCOL",
            "verification settings weaker than protocol.yaml privacy.verification: "
            + "; ".join(weak)
            + " (such a verification cannot pass; use the defaults)",
            measured={k: settings[k] for k in ("threshold", "scale", "frame_step", "cover_fraction")},
            expected=plan.minimum.to_dict(),
        )
    ]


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

    plan = _plan(
        original,
        anonymized,
        mask_log,
        threshold=threshold,
        scale=scale,
        frame_step=frame_step,
        camera_id=camera_id,
        max_thumbnails=max_thumbnails,
    )
    orig, anon = plan.original, plan.anonymized
    pa, pb = probe_video(orig), probe_video(anon)
    findings = _file_findings(plan, pa, pb, _audio_duration(orig), _audio_duration(anon))
    # every input is at most one tile of TILE_MAX_PX upsampled pixels, which bounds what the arena
    # holds (0.95 GB peak measured); without the arena the tiles cost 23 % more CPU
    # (benchmarks/results/deface_memory.md)
    model = CenterFace(model_path, backend=backend, num_threads=num_threads, arena_max_input_px=None)
    scan = _FrameScan(plan, model, search_offset(plan.frame_step, pa.frame_count or 0))
    scan.run(pa.frame_count, progress)
    settings = _settings(plan, scan.offset, model.model_sha256)
    findings += scan.findings + _settings_findings(plan, settings)
    result = VerifyResult(
        passed=not any(f.is_error for f in findings),
        original=str(orig),
        anonymized=str(anon),
        mask_log=str(plan.mask_log),
        original_sha256=sha256_file(orig),
        anonymized_sha256=sha256_file(anon),
        mask_log_sha256=sha256_file(plan.mask_log),
        settings=settings,
        counts=scan.counts,
        findings=findings,
        record_path=str(verify_record_path(anon)) if write_record else None,
        created_utc=datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        camera_id=plan.camera_id,
        protocol_version=plan.minimum.protocol_version,
        protocol_minimum=plan.minimum.to_dict(),
        unblurred_faces=scan.faces,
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
    videos = sorted(p for p in anon.iterdir() if is_video_file(p))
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
