"""``caltennis pack``: add one recording to a dataset root, atomically and idempotently.

What a pack does, for a recording folder (``docs/formats.md``):

1. Gates: the protocol checker's errors (:func:`caltennis_data.protocol.check_recording`, quick
   mode) and the privacy gate (every packed video needs a passing face-anonymization
   verification). Each can be overridden explicitly (``allow_protocol_errors``,
   ``allow_unverified_faces``); an override warns loudly and is recorded in ``pack.json`` and in
   the ``sessions`` table (``protocol_override``, ``unverified_faces``).
2. Builds the whole session folder under ``ROOT/.staging/``: copies (never moves or modifies)
   one video per camera (the anonymized one when present), writes its per-frame PTS as
   Parquet, the calibration JSON per camera, ``sync.json``, ``session.json``, the precomputed
   clips and the three metadata tables.
3. Swaps it in with renames, holding the root's lock file (``.<root name>.lock`` beside the
   root; a second writer waits): the old copy of the session (if any) is renamed aside into ``.staging/``, the
   new one renamed in, the old one deleted last; then ``meta/info.json`` and the card are
   regenerated from every session, still under the lock, so they never miss a concurrent pack.
   A crash at any point leaves the root recoverable: the next pack (or :func:`rebuild_card`)
   first puts an aside copy back when its session is missing, and deletes it when the new one
   is in place. Stale ``.staging`` folders are ignored by every reader and removed next time.

A root is a folder with a valid ``meta/info.json``, or an empty (or absent) folder; pack refuses
any other folder, so it never overwrites a ``README.md`` or ``meta/`` that is not its own.
"""

from __future__ import annotations

import datetime as _dt
import logging
import os
import shutil
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from caltennis_data import _version
from caltennis_data._lock import exclusive_lock, lock_path_for
from caltennis_data.bounds import check_clip_seconds
from caltennis_data.clock import SessionClock
from caltennis_data.dataset import layout
from caltennis_data.dataset.card import render_card, write_card
from caltennis_data.dataset.clip_plan import ClipPlan, ClipSettings, nominal_fps
from caltennis_data.dataset.features import rows_to_table
from caltennis_data.dataset.proxies import carry_over_proxies
from caltennis_data.dataset.reader import check_pts
from caltennis_data.errors import DatasetError, FormatError, PrivacyError, ProtocolError, UsageError
from caltennis_data.geometry import Camera, load_camera
from caltennis_data.recording import SESSION_NOTES, SYNC_FILE, Recording, discover_videos, open_recording
from caltennis_data.units import Pathlike

__all__ = ["PackResult", "pack_recording", "compute_clips", "rebuild_card", "check_root", "recover_root"]

log = logging.getLogger(__name__)

PACK_RECORD_TYPE = "caltennis.pack_record"
#: Marks a session copy renamed aside during the swap (``~`` is not allowed in ids).
_ASIDE = "~old~"
#: Entries a root may hold before its first ``meta/info.json`` (a first pack that was interrupted).
_PRE_INFO_ENTRIES = {layout.STAGING_DIR, layout.SESSIONS_DIR}


@dataclass(frozen=True)
class PackResult:
    """What :func:`pack_recording` did.

    Attributes:
        session_id: The packed session.
        session_dir: Its folder in the root.
        cameras: Camera ids packed.
        num_clips: Precomputed clips written.
        replaced: Whether an earlier pack of the same session was replaced.
        overrides: Overrides used (``"unverified_faces"``, ``"protocol_errors"``).
        warnings: Human-readable warnings raised while packing.
    """

    session_id: str
    session_dir: Path
    cameras: tuple[str, ...]
    num_clips: int
    replaced: bool
    overrides: tuple[str, ...] = ()
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "caltennis.pack_result",
            "session_id": self.session_id,
            "session_dir": str(self.session_dir),
            "cameras": list(self.cameras),
            "num_clips": self.num_clips,
            "replaced": self.replaced,
            "overrides": list(self.overrides),
            "warnings": list(self.warnings),
        }


# -- inputs ------------------------------------------------------------------------------------
def _read_required(path: Path, read: Callable[[Path], Any], what: str, missing: str) -> Any:
    """``read(path)`` of a file pack needs; a missing or invalid one is a :class:`DatasetError` naming ``what``."""
    if not path.is_file():
        raise DatasetError(f"{what}: {missing}")
    try:
        return read(path)
    except FormatError as exc:
        raise DatasetError(f"{what}: {exc}") from exc


def _read_session_notes(recording: Path) -> tuple[Recording, dict[str, Any]]:
    """The recording (the one parser of ``session.json``) and the notes pack writes: session id,
    cameras (those of the notes, else every video) and split, checked as dataset ids."""
    notes_path = recording / SESSION_NOTES
    rec = _read_required(
        notes_path,
        lambda _: open_recording(recording),
        f"recording {recording} session notes",
        f"{notes_path} not found; fill in session.json (schema in docs/formats.md)",
    )
    assert rec.notes is not None
    sid = rec.session_id
    layout.check_id(sid, f"{notes_path} session_id")
    cams = rec.camera_ids
    if not cams:
        raise DatasetError(f"recording {recording}: session.json lists no cameras and no <camera>.mov is present")
    for c in cams:
        layout.check_id(c, f"{notes_path} camera")
    split = rec.notes.split or "train"
    if split not in layout.SPLITS:
        raise DatasetError(f"{notes_path}: split {split!r} must be one of {layout.SPLITS}")
    return rec, {**rec.notes.data, "session_id": sid, "cameras": list(cams), "split": split}


def _find_video(folder: Path, camera: str) -> Path | None:
    return discover_videos(folder).get(camera, [None])[0] if folder.is_dir() else None


def _read_sync(path: Path | None, cameras: Sequence[str], session_id: str) -> dict[str, dict[str, Any]]:
    """Per-camera sync entries, parsed by :func:`caltennis_data.sync.result.load_sync` (the one
    ``sync.json`` parser, with its bounds); a single-camera session needs no sync file."""
    if path is None or not path.is_file():
        if len(cameras) == 1:
            return {
                cameras[0]: {
                    "clock": SessionClock(0.0),
                    "confidence": float("nan"),
                    "method": "",
                    "synchronized": False,
                }
            }
        raise DatasetError(
            f"session {session_id}: sync file {path} not found; run `caltennis sync RECORDING` "
            "or pass --sync FILE (docs/formats.md, sync.json)"
        )
    from caltennis_data.sync.result import load_sync  # here: the sync package is heavy to import

    try:
        result = load_sync(path)
    except FormatError as exc:
        raise DatasetError(f"session {session_id}: {exc}") from exc
    out = {}
    for cam in cameras:
        e = result.cameras.get(cam)
        if e is None:
            raise DatasetError(
                f"{path}: camera {cam} of session {session_id} has no offset_s; "
                f"re-run `caltennis sync` (file has {sorted(result.cameras)})"
            )
        if not e.synchronized:
            # `caltennis sync` marks a camera it could not place in time (offset null) instead of
            # guessing. It is packed with a NaN offset: no synchronized clip or evaluation uses it.
            log.warning(
                "session %s camera %s is NOT synchronized (%s): its video is packed, but it appears in no "
                "synchronized clip and the evaluation excludes it; re-run `caltennis sync` to fix",
                session_id,
                cam,
                e.reason or "no reason given",
            )
        out[cam] = {
            "clock": e.clock,
            "confidence": e.confidence if e.synchronized else 0.0,
            "method": e.method,
            "synchronized": e.synchronized,
        }
    return out


# -- gates -------------------------------------------------------------------------------------
def _protocol_gate(recording: Path) -> tuple[str, list[str]]:
    """Run the protocol checker (quick mode): (``passed``/``failed``, error messages).

    Adapter over :func:`caltennis_data.checking.check_recording`; the privacy part of the
    gate is :func:`_privacy_gate` (so ``--allow-unverified-faces`` alone overrides it).
    """
    from caltennis_data.checking import check_recording  # here: the checker's checks are heavy to import

    report = check_recording(recording, quick=True)
    if report.valid:
        return "passed", []
    errors = [f for f in report.findings if f.is_error]
    return "failed", [f"{f.code}{' ' + f.camera if f.camera else ''}: {f.message}" for f in errors] or [
        "the protocol checker reported the recording invalid"
    ]


def _privacy_gate(video: Path, camera: str, original: Path, allow: bool):
    """The privacy gate of :mod:`caltennis_data.privacy` for one video: (passed, record, reason).

    The record beside ``video`` must prove it an anonymized, verified copy of ``original`` (the
    recording's ``<camera>.mov``) for ``camera``, with its mask log. With ``allow`` the gate
    lets the video through (its warning is silenced: pack warns once itself, naming the camera) and
    the returned record says ``override``;
    without it a failing video raises :class:`PrivacyError`.
    """
    from caltennis_data.privacy.gate import UnverifiedVideoWarning, require_verified
    from caltennis_data.privacy.masks import mask_log_path

    with warnings.catch_warnings():  # pack warns about the override itself, once, naming the camera
        warnings.simplefilter("ignore", UnverifiedVideoWarning)
        record = require_verified(
            video, camera_id=camera, original=original, mask_log=mask_log_path(video), allow_unverified=allow
        )
    return bool(record.passed), record, record.reason or "verified"


# -- media -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VideoFacts:
    """What pack records of a video: its PTS and stream facts (through :mod:`caltennis_data.media`)."""

    pts: np.ndarray
    codec: str
    width: int
    height: int
    fps: float


def _probe(path: Path, what: str) -> VideoFacts:
    from caltennis_data.media.probe import probe_video

    info = probe_video(path)
    pts = np.asarray(info.pts_s, dtype=np.float64)
    if pts.ndim != 1 or len(pts) == 0:
        raise DatasetError(f"{what}: {path} has no decodable video frames")
    check_pts(pts, what=what, source=path, fix="re-mux the video so PTS are strictly increasing")
    fps = float((len(pts) - 1) / (pts[-1] - pts[0])) if len(pts) > 1 else float(info.fps or 0.0)
    return VideoFacts(pts=pts, codec=str(info.codec or ""), width=int(info.width), height=int(info.height), fps=fps)


# -- clips -------------------------------------------------------------------------------------
def compute_clips(
    session_id: str,
    split: str,
    times: Mapping[str, np.ndarray],
    video_paths: Mapping[str, str],
    *,
    clip_seconds: float,
    stride_seconds: float | None = None,
    min_cameras: int = 1,
    fps: float | None = None,
) -> list[dict[str, Any]]:
    """The ``clips`` table of a session: the clips of its :class:`~caltennis_data.dataset.clip_plan.ClipPlan`.

    The same clips, and the same frames, as ``MultiViewClipDataset(root, clip_seconds=clip_seconds,
    target_fps=fps, stride_s=stride_seconds, min_views=min_cameras)`` (rule: ``docs/dataset.md``).

    Args:
        times: camera id -> (N,) session-clock time of each frame (NaN when unsynchronized).
        video_paths: camera id -> relative video path.
        clip_seconds: Clip length, s (> 0): ``round(clip_seconds * fps)`` query times.
        stride_seconds: Step between clip starts, s (default: back to back, ``T / fps``).
        min_cameras: Keep clips covered by at least this many cameras.
        fps: Rate of the query times (default: :func:`~caltennis_data.dataset.clip_plan.nominal_fps`).

    Raises:
        ValueError: Non-positive ``clip_seconds``/``stride_seconds``.
        DatasetError: The session would get more clips than
            :data:`~caltennis_data.dataset.clip_plan.MAX_CLIPS`.
    """
    fps = nominal_fps(times.values()) if fps is None else fps
    settings = ClipSettings.from_seconds(clip_seconds, fps, stride_s=stride_seconds, min_views=min_cameras)
    return ClipPlan.build(session_id, times, settings).table_rows(split, video_paths)


# -- the pack ----------------------------------------------------------------------------------
def _write_parquet(table: str, rows: list[dict[str, Any]], path: Path) -> None:
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(rows_to_table(table, rows), path)


# -- the plan: everything read and gated before anything is written ----------------------------
@dataclass(frozen=True)
class CameraSource:
    """One camera's inputs, gated: the video to pack, its verification record and its calibration."""

    video: Path
    verify: Path | None
    camera: Camera
    calib_file: Path
    verified: bool
    gated: Any  # the privacy gate's record (:func:`caltennis_data.privacy.gate.require_verified`)


@dataclass(frozen=True)
class PackPlan:
    """What :func:`pack_recording` will write for one recording (read and gated, nothing written yet)."""

    recording: Path
    notes: Mapping[str, Any]
    session_id: str
    split: str
    cameras: tuple[str, ...]
    sources: Mapping[str, CameraSource]
    sync: Mapping[str, Mapping[str, Any]]
    sync_path: Path
    notes_path: Path
    protocol_status: str
    protocol_errors: tuple[str, ...]
    overrides: tuple[str, ...]
    warnings: tuple[str, ...]


def _loud(sink: list[str], msg: str, stacklevel: int) -> None:
    """A warning that must be seen: kept for the pack record and warned once (at the caller of
    :func:`pack_recording`, ``stacklevel`` frames up; the CLI prints each warning once, on stderr)."""
    sink.append(msg)
    warnings.warn(msg, stacklevel=stacklevel)


def _camera_source(
    rec: Recording, cam: str, what: str, calib_dir: Path, anon_dir: Path, allow_unverified: bool, warn: list[str]
) -> CameraSource:
    """Find, gate and read one camera's inputs (the anonymized video when there is one)."""
    original = rec.videos.get(cam)
    video = _find_video(anon_dir, cam) or original
    if video is None:
        raise DatasetError(
            f"{what}: no video {rec.folder / (cam + '.mov')} (or {anon_dir / (cam + '.mov')}); "
            "every camera listed in session.json needs its file (moved or renamed?)"
        )
    try:
        ok, gated, why = _privacy_gate(video, cam, original or rec.folder / f"{cam}.mov", allow_unverified)
    except PrivacyError as exc:
        raise PrivacyError(
            f"{what}: {exc} Anonymize and verify with `caltennis deface`, or pass "
            "--allow-unverified-faces (the dataset then may not be published)"
        ) from None
    if not ok:
        _loud(
            warn,
            f"PACKING {what} WITHOUT A PASSING FACE VERIFICATION (--allow-unverified-faces): {why}. "
            "Faces may be visible; `caltennis push` will refuse this video.",
            5,
        )
    verify = video.with_name(video.stem + ".verify.json")
    calib_file = calib_dir / f"{cam}.json"
    camera = _read_required(
        calib_file,
        load_camera,
        what,
        f"calibration {calib_file} not found; run `caltennis calibrate` or pass --calib DIR",
    )
    if camera.camera_id != cam:
        raise DatasetError(
            f"{what}: calibration {calib_file} says camera_id {camera.camera_id!r}; a camera's "
            f"calibration is <camera>.json with camera_id {cam!r} (a file copied from another "
            "camera?); re-run `caltennis calibrate`"
        )
    return CameraSource(
        video=video,
        verify=verify if ok and verify.is_file() else None,
        camera=camera,
        calib_file=calib_file,
        verified=ok,
        gated=gated,
    )


def plan_pack(
    recording: Path,
    *,
    calib_dir: Pathlike | None = None,
    sync_file: Pathlike | None = None,
    anonymized_dir: Pathlike | None = None,
    allow_unverified_faces: bool = False,
    allow_protocol_errors: bool = False,
    split: str | None = None,
) -> PackPlan:
    """Read the recording and pass its gates (protocol, privacy, calibration, sync); write nothing.

    Arguments as :func:`pack_recording`; raises what it raises for its inputs.
    """
    rec, notes = _read_session_notes(recording)
    sid, cameras = notes["session_id"], tuple(notes["cameras"])
    split = split or notes["split"]
    if split not in layout.SPLITS:
        raise DatasetError(f"split {split!r} must be one of {layout.SPLITS}")
    warn: list[str] = []
    overrides: set[str] = set()
    status, errors = _protocol_gate(recording)
    if status == "failed":
        if not allow_protocol_errors:
            raise ProtocolError(
                f"recording {recording} fails the protocol checks: "
                + "; ".join(errors[:5])
                + " (fix them, see `caltennis check`, or pass --allow-protocol-errors)"
            )
        overrides.add("protocol_errors")
        _loud(warn, f"PACKING {sid} DESPITE PROTOCOL ERRORS (--allow-protocol-errors): " + "; ".join(errors[:5]), 4)
    calib = Path(calib_dir) if calib_dir is not None else rec.calib_dir
    sync_path = Path(sync_file) if sync_file is not None else rec.sync_file
    anon_dir = Path(anonymized_dir) if anonymized_dir is not None else rec.anonymized_dir
    sync = _read_sync(sync_path, cameras, sid)
    sources = {
        cam: _camera_source(rec, cam, f"session {sid} camera {cam}", calib, anon_dir, allow_unverified_faces, warn)
        for cam in cameras
    }
    if not all(src.verified for src in sources.values()):
        overrides.add("unverified_faces")
    return PackPlan(
        recording=recording,
        notes=notes,
        session_id=sid,
        split=split,
        cameras=cameras,
        sources=sources,
        sync=sync,
        sync_path=sync_path,
        notes_path=rec.notes_path,
        protocol_status=status,
        protocol_errors=tuple(errors),
        overrides=tuple(sorted(overrides)),
        warnings=tuple(warn),
    )


# -- the writer: a session folder in the staging area ------------------------------------------
def _write_camera(
    stage: Path, plan: PackPlan, cam: str, say: Callable[[str], None]
) -> tuple[dict[str, Any], np.ndarray]:
    """Copy one camera's video, PTS, calibration and verification into ``stage``: its ``videos`` row
    and the session-clock time of each frame."""
    sid, src = plan.session_id, plan.sources[cam]
    sdir_rel = layout.session_dir(sid)
    what = f"session {sid} camera {cam}"
    say(f"{what}: probing {src.video}")
    probe = _probe(src.video, what)
    camera = src.camera
    if (camera.width, camera.height) != (probe.width, probe.height):
        raise DatasetError(
            f"{what}: calibration {src.calib_file} is for {camera.width}x{camera.height} "
            f"but the video is {probe.width}x{probe.height}; re-calibrate"
        )
    rel_video = layout.video_path(sid, cam, src.video.suffix)
    say(f"{what}: copying {src.video.name}")
    dst = stage / Path(rel_video).relative_to(sdir_rel)
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src.video, dst)
    if src.verified:  # hash the bytes actually packed, not the source
        from caltennis_data.privacy.gate import require_same_bytes

        require_same_bytes(dst, src.gated)
    pts = probe.pts
    _write_parquet(
        "pts",
        [{"frame_index": i, "pts_s": float(p)} for i, p in enumerate(pts)],
        stage / Path(layout.pts_path(sid, cam)).relative_to(sdir_rel),
    )
    rel_calib = layout.calib_path(sid, cam)
    layout.write_json_atomic(stage / Path(rel_calib).relative_to(sdir_rel), camera.to_dict())  # strict JSON: no NaN
    rel_verify = ""
    if src.verify is not None:
        rel_verify = layout.verify_path(sid, cam)
        vdst = stage / Path(rel_verify).relative_to(sdir_rel)
        vdst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src.verify, vdst)
    s = plan.sync[cam]
    rmse = camera.quality.rmse_px
    row = {
        "session_id": sid,
        "camera_id": cam,
        "split": plan.split,
        "video_path": rel_video,
        "pts_path": layout.pts_path(sid, cam),
        "calib_path": rel_calib,
        "verify_path": rel_verify,
        "codec": probe.codec,
        "width": probe.width,
        "height": probe.height,
        "fps": probe.fps,
        "num_frames": len(pts),
        "start_pts_s": float(pts[0]),
        "end_pts_s": float(pts[-1]),
        "offset_s": s["clock"].offset_s,
        "drift_ppm": s["clock"].drift_ppm,
        "sync_confidence": s["confidence"],
        "sync_method": s["method"],
        "synchronized": s["synchronized"],
        "calibrated": True,
        "K": camera.K.tolist(),
        "dist": list(camera.dist),
        "R_w2c": camera.R_w2c.tolist(),
        "t_w2c": camera.t_w2c.tolist(),
        "reprojection_rmse_px": float(rmse) if rmse is not None else float("nan"),
        "deface_status": "verified" if src.verified else "unverified_override",
    }
    return row, s["clock"].session_time(pts)


def _session_row(plan: PackPlan, times: Mapping[str, np.ndarray], num_clips: int, clip_seconds: float) -> dict:
    notes = plan.notes
    placed = [t for t in times.values() if np.isfinite(t[0])]  # unsynchronized cameras have no session time
    start = min(float(t[0]) for t in placed) if placed else float("nan")
    end = max(float(t[-1]) for t in placed) if placed else float("nan")
    return {
        "session_id": plan.session_id,
        "split": plan.split,
        "date": str(notes.get("date", "")),
        "location": str(notes.get("location", "")),
        "surface": str(notes.get("surface", "")),
        "layout": str(notes.get("layout", "")),
        "camera_ids": list(plan.cameras),
        "num_cameras": len(plan.cameras),
        "player_ids": [str(p.get("id", "")) if isinstance(p, dict) else str(p) for p in notes.get("players", [])],
        "activity": str(notes.get("activity", "")),
        "start_time_s": start,
        "end_time_s": end,
        "duration_s": end - start,
        "num_clips": num_clips,
        "clip_seconds": float(clip_seconds),
        "unverified_faces": "unverified_faces" in plan.overrides,
        "protocol_override": "protocol_errors" in plan.overrides,
        "format_version": layout.FORMAT_VERSION,
    }


def _pack_record(plan: PackPlan, clip_seconds: float, clip_stride_s: float | None) -> dict[str, Any]:
    rec = plan.recording

    def source(c: str) -> str:
        video = plan.sources[c].video
        return str(video.relative_to(rec)) if video.is_relative_to(rec) else video.name

    return {
        "type": PACK_RECORD_TYPE,
        "session_id": plan.session_id,
        "caltennis_data_version": _version.__version__,
        "format_version": layout.FORMAT_VERSION,
        "packed_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "recording": rec.name,
        "overrides": list(plan.overrides),
        "protocol_check": plan.protocol_status,
        "protocol_errors": list(plan.protocol_errors),
        "clip_seconds": clip_seconds,
        "clip_stride_s": clip_stride_s,
        "cameras": {
            c: {
                "source_video": source(c),
                "privacy": "verified" if plan.sources[c].verified else "unverified_override",
                "privacy_gate": {
                    k: v for k, v in plan.sources[c].gated.to_dict().items() if k not in ("video", "record_path")
                },
            }
            for c in plan.cameras
        },
        "warnings": list(plan.warnings),
    }


def _write_session(
    stage: Path,
    plan: PackPlan,
    *,
    clip_seconds: float,
    clip_stride_s: float | None,
    min_cameras: int,
    say: Callable[[str], None],
) -> int:
    """Write the whole session folder of ``plan`` into ``stage``; the number of clips."""
    sid, sdir_rel = plan.session_id, layout.session_dir(plan.session_id)
    video_rows, times, vpaths = [], {}, {}
    for cam in plan.cameras:
        row, times[cam] = _write_camera(stage, plan, cam, say)
        video_rows.append(row)
        vpaths[cam] = row["video_path"]
    clips = compute_clips(
        sid, plan.split, times, vpaths, clip_seconds=clip_seconds, stride_seconds=clip_stride_s, min_cameras=min_cameras
    )
    session_row = _session_row(plan, times, len(clips), clip_seconds)
    for table, rows in (("sessions", [session_row]), ("videos", video_rows), ("clips", clips)):
        if not rows:
            continue  # no empty Parquet files: `datasets` cannot read them (num_clips says 0)
        _write_parquet(table, rows, stage / Path(layout.meta_path(sid, table, plan.split)).relative_to(sdir_rel))
    shutil.copyfile(plan.notes_path, stage / SESSION_NOTES)
    if plan.sync_path.is_file():
        shutil.copyfile(plan.sync_path, stage / SYNC_FILE)
    layout.write_json_atomic(stage / "pack.json", _pack_record(plan, clip_seconds, clip_stride_s))
    return len(clips)


def pack_recording(
    recording: Pathlike,
    root: Pathlike,
    *,
    calib_dir: Pathlike | None = None,
    sync_file: Pathlike | None = None,
    anonymized_dir: Pathlike | None = None,
    allow_unverified_faces: bool = False,
    allow_protocol_errors: bool = False,
    clip_seconds: float = 2.0,
    clip_stride_s: float | None = None,
    min_cameras: int = 1,
    split: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> PackResult:
    """Add (or replace) one recording in a dataset root.

    Args:
        recording: The recording folder (``session.json``, ``<camera>.mov``, ...).
        root: The dataset root (created if missing).
        calib_dir: Folder of ``<camera>.json`` calibrations (default ``RECORDING/calib``).
        sync_file: The ``sync.json`` to use (default ``RECORDING/sync.json``).
        anonymized_dir: Folder of anonymized videos and ``<camera>.verify.json`` (default
            ``RECORDING/anonymized``). When a camera has an anonymized video, that is what is packed.
        allow_unverified_faces: Pack videos without a passing verification (warns; recorded as
            ``unverified_faces`` in the metadata, and :func:`push_dataset` still refuses them).
        allow_protocol_errors: Pack a recording the protocol checker rejects (warns; recorded).
        clip_seconds: Length of the precomputed ``clips`` windows, s.
        clip_stride_s: Step between clip starts, s (default ``clip_seconds``).
        min_cameras: Precompute only windows covered by at least this many cameras.
        split: Override the split of ``session.json`` (``train`` by default).
        progress: Called with a short message at each step (the CLI prints it).

    Returns:
        A :class:`PackResult`.

    Raises:
        DatasetError: Missing video/calibration/sync for a camera, bad timestamps, bad ids.
        ProtocolError: The checker reports errors and ``allow_protocol_errors`` is False.
        PrivacyError: A video lacks a passing verification and ``allow_unverified_faces`` is False.
    """
    recording = Path(recording)
    root = Path(root)
    say = progress or (lambda msg: log.info(msg))
    if not recording.is_dir():
        raise DatasetError(f"recording {recording} is not a folder")
    clip_seconds = check_clip_seconds(clip_seconds, "clip_seconds")
    if clip_stride_s is not None:
        clip_stride_s = check_clip_seconds(clip_stride_s, "clip_stride_s")
    if int(min_cameras) != min_cameras or min_cameras < 1:
        raise UsageError(f"min_cameras must be an integer >= 1, got {min_cameras!r}")
    check_root(root)
    plan = plan_pack(
        recording,
        calib_dir=calib_dir,
        sync_file=sync_file,
        anonymized_dir=anonymized_dir,
        allow_unverified_faces=allow_unverified_faces,
        allow_protocol_errors=allow_protocol_errors,
        split=split,
    )
    sid = plan.session_id
    root.mkdir(parents=True, exist_ok=True)
    staging_root = root / layout.STAGING_DIR
    staging_root.mkdir(exist_ok=True)
    stage = staging_root / f"{sid}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
    try:
        stage.mkdir(parents=True)  # parents: a concurrent card rebuild may have removed an empty .staging
        num_clips = _write_session(
            stage, plan, clip_seconds=clip_seconds, clip_stride_s=clip_stride_s, min_cameras=min_cameras, say=say
        )
        final = root / layout.session_dir(sid)
        warn = list(plan.warnings)
        with _root_lock(root):
            check_root(root)
            recover_root(root)
            if final.is_dir():  # a re-pack: keep the proxies of the videos packed again unchanged
                kept, dropped = carry_over_proxies(final, stage, sid, plan.split)
                if kept:
                    say(f"session {sid}: kept {len(kept)} training proxies of unchanged videos")
                for msg in dropped:
                    _loud(warn, f"session {sid}: proxy dropped by the re-pack: {msg}", 3)
            replaced = _swap_in(stage, final, staging_root / f"{sid}{_ASIDE}{uuid.uuid4().hex[:8]}")
            _rebuild_card(root)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
    say(f"session {sid}: packed {len(plan.cameras)} cameras, {num_clips} clips into {final}")
    return PackResult(sid, final, plan.cameras, num_clips, replaced, plan.overrides, tuple(warn))


def check_root(root: Pathlike) -> None:
    """Refuse a ``root`` that is neither absent, empty, nor a CalTennis dataset root.

    Raises:
        UsageError: ``root`` is a file, a folder whose ``meta/info.json`` is not a CalTennis dataset
            info of this format version, or a non-empty folder without one holding anything but
            what a pack writes first (``sessions/``, ``.staging/``).
    """
    root = Path(root)
    if not root.exists():
        return
    if not root.is_dir():
        raise UsageError(f"dataset root {root} is a file; give a folder (new, empty or a dataset root)")
    for own in (layout.CARD_PATH, layout.INFO_PATH):
        if (root / own).exists() and not (root / own).is_file():
            raise UsageError(
                f"{root / own} is a folder where a dataset root has its {own} file; {root} is not a "
                "dataset root pack can write to"
            )
    if (root / layout.INFO_PATH).exists():
        try:
            layout.read_info(root)
        except DatasetError as exc:
            raise UsageError(
                f"{root} is not a CalTennis dataset root this version can write to ({exc}); packing "
                "would overwrite its README.md and meta/. Give a new or empty folder"
            ) from None
        return
    foreign = sorted(p.name for p in root.iterdir() if p.name not in _PRE_INFO_ENTRIES)
    if foreign:
        raise UsageError(
            f"{root} is not empty and not a CalTennis dataset root (no {layout.INFO_PATH}; it holds "
            f"{foreign[:5]}{' ...' if len(foreign) > 5 else ''}); packing would overwrite its files. "
            "Give a new or empty folder, or an existing dataset root"
        )


def _root_lock(root: Path):
    """The root's writer lock (beside the root, on its real path, so every name of it shares one)."""
    return exclusive_lock(lock_path_for(root.resolve()), f"dataset root {root}")


def _swap_in(stage: Path, final: Path, aside: Path) -> bool:
    """Put ``stage`` at ``final``: the old copy renamed to ``aside``, the new one renamed in, the old
    one deleted last. Returns whether an old copy was replaced. Call with the root's lock held;
    a crash between the steps is undone by :func:`recover_root`."""
    final.parent.mkdir(parents=True, exist_ok=True)
    replaced = final.exists()
    if replaced:
        os.replace(final, aside)
    os.replace(stage, final)
    if replaced:
        shutil.rmtree(aside, ignore_errors=True)  # what is left is removed by the next recover_root
    return replaced


def recover_root(root: Pathlike) -> list[str]:
    """Finish or undo a session swap that a crash interrupted; returns what was done.

    A copy renamed aside (``.staging/<session>~old~*``) is put back when ``sessions/<session>`` is
    missing (the crash came before the new copy was renamed in) and deleted otherwise. Call with
    the root's lock held.
    """
    root = Path(root)
    staging = root / layout.STAGING_DIR
    done: list[str] = []
    if not staging.is_dir():
        return done
    for aside in sorted(staging.glob(f"*{_ASIDE}*")):
        sid = aside.name.split(_ASIDE)[0]
        final = root / layout.session_dir(sid)
        if final.exists():
            shutil.rmtree(aside)
            done.append(f"removed the replaced copy of session {sid}")
        else:
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(aside, final)
            done.append(f"restored session {sid} (a pack was interrupted while replacing it)")
            log.warning("%s: restored session %s, which an interrupted pack had moved aside", root, sid)
    return done


def rebuild_card(root: Pathlike) -> Path:
    """Regenerate ``meta/info.json`` and ``README.md`` from the sessions in the root.

    Holds the root's lock, first recovers an interrupted session swap (:func:`recover_root`), and
    removes ``.staging`` leftovers of interrupted packs of other processes that are gone.
    """
    root = Path(root)
    check_root(root)
    with _root_lock(root):
        recover_root(root)
        return _rebuild_card(root)


def _rebuild_card(root: Path) -> Path:
    import pyarrow.parquet as pq

    splits: dict[str, set[str]] = {c: set() for c in layout.CONFIGS + layout.OPTIONAL_CONFIGS}
    counts: dict[str, dict[str, float]] = {}
    overrides: set[str] = set()
    n_sessions = 0
    for meta in sorted((root / layout.SESSIONS_DIR).glob("*/meta/*-*.parquet")):
        split, _, config = meta.stem.partition("-")
        if config not in splits or split not in layout.SPLITS:
            continue
        splits[config].add(split)
        c = counts.setdefault(split, {"sessions": 0, "videos": 0, "clips": 0, "hours": 0.0})
        try:
            t = pq.read_table(meta)
        except Exception as exc:  # noqa: BLE001 - name the file whatever pyarrow raised
            raise DatasetError(f"{meta}: unreadable Parquet ({exc}); re-pack that session") from exc
        c[config] = c.get(config, 0) + t.num_rows
        if config == "sessions":
            n_sessions += t.num_rows
            for row in t.to_pylist():
                if row.get("unverified_faces"):
                    overrides.add(f"{row['session_id']}: unverified faces")
                if row.get("protocol_override"):
                    overrides.add(f"{row['session_id']}: protocol errors")
        if config == "videos":
            for row in t.to_pylist():
                c["hours"] += (row["end_pts_s"] - row["start_pts_s"]) / 3600.0
    layout.write_info(
        root,
        sessions=n_sessions,
        splits={k: sorted(v) for k, v in splits.items()},
        caltennis_data_version=_version.__version__,
    )
    text = render_card(
        root,
        {k: sorted(v) for k, v in splits.items()},
        counts=counts,
        overrides=sorted(overrides),
        info={"sessions": n_sessions},
    )
    _cleanup_staging(root)
    return write_card(root, text)


def _cleanup_staging(root: Path) -> None:
    staging = root / layout.STAGING_DIR
    if not staging.is_dir():
        return
    for p in staging.iterdir():
        if _ASIDE in p.name:
            continue  # recover_root's: put back or deleted there, never here
        parts = p.name.split(".")
        pid = int(parts[-2]) if len(parts) >= 3 and parts[-2].isdigit() else None
        if pid is not None and pid != os.getpid() and not _alive(pid):
            shutil.rmtree(p, ignore_errors=True)
    try:
        staging.rmdir()  # only when empty
    except OSError:
        pass


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
