"""``sync_recording``: from a recording folder to its ``sync.json``.

Sources:

* ``audio`` (default; independent of any pose model): ball-hit sounds, travel-time corrected with
  the calibrated camera positions (:mod:`caltennis_data.sync.audio_offset`).
* ``poses``: cross-view agreement of one model's lifted poses (the paper's method,
  :mod:`caltennis_data.sync.pose_offset`). Syncing on the model being evaluated biases its score.
* ``consensus``: the same with the tracks of several models pooled (pairs across models count), so
  that no single model's timing errors decide the offsets.

A camera that cannot be synchronized (no audio track, silent audio, no calibration for the pose
source, no shared time window, predictions with large gaps) is written with
``synchronized: false`` and a ``reason``; nothing is guessed.
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from caltennis_data.errors import CaltennisError, MediaError, SyncError, UsageError
from caltennis_data.geometry import Camera, load_camera
from caltennis_data.predictions.interpolate import PoseTrack
from caltennis_data.recording import CALIB_DIR, SYNC_FILE, VIDEO_SUFFIXES, open_recording
from caltennis_data.sync.audio_offset import HitSolution, coarse_audio_offset, detect_hits, hit_arrivals, solve_hits
from caltennis_data.sync.estimate import PairEstimate
from caltennis_data.sync.pose_offset import STABLE_JOINTS, pose_pair_offset
from caltennis_data.sync.result import CameraSync, SyncResult, save_sync
from caltennis_data.sync.solve import DriftFit, fit_drift, solve_offsets, windowed_pose_offsets
from caltennis_data.units import Pathlike

__all__ = [
    "SOURCES",
    "sync_recording",
    "find_videos",
    "pose_tracks_from_predictions",
    "sync_from_audio",
    "sync_from_tracks",
]

log = logging.getLogger(__name__)

SOURCES = ("audio", "poses", "consensus")
#: Drift is fitted when the recording is at least this long (s); shorter ones cannot show 50 ppm.
DRIFT_MIN_DURATION_S = 240.0
#: Audio: fewest hits a camera must share with the reference.
MIN_HITS = 4
#: Audio: at least this fraction of the hits detected in both cameras must match.
MIN_HIT_FRACTION = 0.4
#: Audio: per-hit residual RMS above which a camera is not trusted (s), with estimated hit
#: positions (TDOA) and with assumed ones / no correction (their residuals include the unknown
#: travel-time differences, up to ~70 ms across a court).
MAX_HIT_RMS_S = 0.015
MAX_HIT_RMS_APPROX_S = 0.060


def find_videos(recording_dir: Pathlike) -> dict[str, Path]:
    """Camera id -> video path: ``session.json`` cameras if present, else every video in the folder."""
    rec = open_recording(recording_dir, notes="lenient")
    if rec.cameras_without_video and rec.notes is not None and rec.notes.cameras:
        log.warning("%s: session.json lists cameras without a video: %s", rec.folder, list(rec.cameras_without_video))
    if not rec.found:
        raise UsageError(f"{rec.folder}: no video files ({', '.join(VIDEO_SUFFIXES)}) in the recording folder")
    return rec.listed_videos


def _load_calibration(root: Path, cams: Sequence[str]) -> dict[str, Camera]:
    out = {}
    for c in cams:
        p = root / CALIB_DIR / f"{c}.json"
        if p.is_file():
            try:
                out[c] = load_camera(p)
            except CaltennisError as exc:
                log.warning("%s: calibration not usable (%s)", p, exc)
    return out


def _read_audio(path: Path):
    from caltennis_data.media import read_audio

    return read_audio(path)


def _video_pts(path: Path) -> np.ndarray:
    from caltennis_data.media.probe import probe_video

    return np.asarray(probe_video(path).pts_s, float)


def creation_priors(videos: dict[str, Path]) -> dict[str, float]:
    """Camera -> prior offset (s) from the videos' creation dates, relative to the first camera.

    iPhones stamp the capture date to the second (``com.apple.quicktime.creationdate``, else the
    ``mvhd`` creation time: :func:`caltennis_data.media.probe.capture_time`), so the true pair
    offset lies within +-1 s of the difference of these priors (``docs/references.md``, iPhone
    video metadata). Cameras without a date get none; when fewer than two have one, the result is
    empty (search around 0).
    """
    from caltennis_data.media.probe import capture_time, probe_video

    stamps = {}
    for c, v in videos.items():
        try:
            found = capture_time(probe_video(v))
        except CaltennisError:
            continue
        if found is not None:
            stamps[c] = found[0]
    if len(stamps) < 2 or len(stamps) < len(videos):
        return {}
    first = next(iter(stamps.values()))
    return {c: float(t - first) for c, t in stamps.items()}


def _pair_range(search_s: tuple[float, float], priors: dict[str, float] | None, a: str, b: str) -> tuple[float, float]:
    shift = (priors or {}).get(b, 0.0) - (priors or {}).get(a, 0.0)
    return (search_s[0] + shift, search_s[1] + shift)


def _all_pairs(estimate, data: dict, cameras: Sequence[str], search_s, priors_s, **kwargs) -> list[PairEstimate]:
    """``estimate(data[a], data[b], a=a, b=b, search_s=...)`` for every pair of ``cameras``, in order;
    each pair's search is centred on the difference of its priors."""
    return [
        estimate(data[a], data[b], a=a, b=b, search_s=_pair_range(search_s, priors_s, a, b), **kwargs)
        for i, a in enumerate(cameras)
        for b in cameras[i + 1 :]
    ]


# ---------------------------------------------------------------------------------------- audio
#: Audio: the doubt each travel-time method leaves on a synchronized camera.
_AUDIO_METHOD_WARNINGS = {
    "audio-uncorrected": (
        "no calibration for every camera: no sound travel-time correction "
        "(error up to the difference of hit-to-camera distances / 343 m/s)",
    ),
    "audio-approx": (
        "fewer than 4 calibrated cameras: hit positions assumed at the court centre "
        "(travel-time correction approximate, error of a few ms)",
    ),
}


@dataclass(frozen=True)
class _HitFit:
    """The hit-level solve of an audio sync: what every camera's entry is judged on.

    Attributes:
        reference: the reference camera.
        cameras: the cameras the hits were matched in (reference first, then every camera with a
            finite coarse offset).
        coarse: camera -> coarse offset to the reference (s), from the pair graph.
        coarse_conf: camera -> confidence of its coarse pair with the reference.
        hits_ref: (H,) hit times heard by the reference.
        arrivals: camera -> (H,) arrival PTS of those hits.
        solution: the travel-time corrected solve.
        drift_fit: camera -> drift fit of its per-hit offsets (long recordings only).
        max_rms: per-hit residual RMS above which a camera is not trusted (s).
    """

    reference: str
    cameras: list[str]
    coarse: dict[str, float]
    coarse_conf: dict[str, float]
    hits_ref: np.ndarray
    arrivals: dict[str, np.ndarray]
    solution: HitSolution
    drift_fit: dict[str, DriftFit]
    max_rms: float


def sync_from_audio(
    audios: dict[str, tuple | None],
    *,
    cameras: Sequence[str],
    mic_positions: dict[str, np.ndarray] | None = None,
    reference: str | None = None,
    search_s: tuple[float, float] = (-1.0, 1.0),
    reasons: dict[str, str] | None = None,
    fit_drift_min_s: float = DRIFT_MIN_DURATION_S,
    priors_s: dict[str, float] | None = None,
) -> tuple[SyncResult, list[PairEstimate]]:
    """Audio sync of decoded tracks (the core of ``source="audio"``; no files needed).

    Args:
        audios: camera -> ``(samples, rate, start_s)`` or None (no audio).
        cameras: all cameras, in order (the first usable one is the default reference).
        mic_positions: camera -> court-frame position (calibrated camera centres) for the
            travel-time correction; cameras missing here make the whole solve uncorrected.
        reference: the reference camera (default: first camera with usable audio).
        reasons: camera -> why its audio is missing (for the unsynchronized entries).
        priors_s: camera -> prior offset (e.g. :func:`creation_priors`); pair searches are centred
            on the prior difference.
    """
    reasons = dict(reasons or {})
    usable = [c for c in cameras if audios.get(c) is not None]
    pairs = _all_pairs(coarse_audio_offset, audios, usable, search_s, priors_s)
    _note_silent_cameras(pairs, reasons)
    usable = [c for c in usable if c not in reasons]
    good_pairs = [p for p in pairs if p.a in usable and p.b in usable]
    if reference is None or reference not in usable:
        reference = usable[0] if usable else (cameras[0] if cameras else "")
    if len(usable) < 2:
        return _audio_reference_only(cameras, reference, reasons), pairs
    fit = _fit_hits(audios, usable, good_pairs, reference, reasons, mic_positions, fit_drift_min_s)
    cams_out: dict[str, CameraSync] = {}
    pair_dicts: list[dict[str, Any]] = []
    for c in cameras:
        cams_out[c], pair = _audio_camera_sync(fit, c, audios, reasons)
        if pair is not None:
            pair_dicts.append(pair)
    notes = {
        "hits": int(fit.hits_ref.size),
        "hit_positions": fit.solution.positions.round(3).tolist(),
        "speed_of_sound_m_s": 343.0,
    }
    return SyncResult(reference, cams_out, tuple(pair_dicts), "audio", notes), pairs


def _note_silent_cameras(pairs: list[PairEstimate], reasons: dict[str, str]) -> None:
    """Record in ``reasons`` every camera a coarse pair found silent."""
    for p in pairs:
        for w in p.warnings:
            if "silent" in w:
                cam = w.split(":")[0].replace("camera ", "")
                reasons.setdefault(cam, "the audio track is silent")


def _audio_reference_only(cameras: Sequence[str], reference: str, reasons: dict[str, str]) -> SyncResult:
    """Fewer than two cameras with usable audio: the reference alone is synchronized."""
    cams_out = {
        c: CameraSync(
            0.0 if c == reference else float("nan"),
            confidence=0.0 if c != reference else 1.0,
            method="audio",
            synchronized=c == reference,
            reason=reasons.get(c, "no other camera with usable audio"),
        )
        for c in cameras
    }
    return SyncResult(reference, cams_out, (), "audio")


def _fit_hits(
    audios: dict[str, tuple | None],
    usable: list[str],
    good_pairs: list[PairEstimate],
    reference: str,
    reasons: dict[str, str],
    mic_positions: dict[str, np.ndarray] | None,
    fit_drift_min_s: float,
) -> _HitFit:
    """Coarse offsets from the pair graph, then the hits matched and solved (with drift when long).

    Cameras the graph cannot reach get their reason in ``reasons``."""
    graph = solve_offsets(usable, good_pairs, reference, huber_s=0.03, flag_s=0.2, min_confidence=0.01)
    coarse = {c: graph.offsets_s.get(c, float("nan")) for c in usable if c != reference}
    for c in graph.unconnected:
        reasons.setdefault(
            c,
            "no audio correlation peak with any other camera (no common ball hits, or "
            "the camera shares no time window with the others)",
        )
    cand = [reference] + [c for c in usable if c != reference and np.isfinite(coarse.get(c, np.nan))]
    hits_ref, arrivals = hit_arrivals({c: audios[c] for c in cand}, {c: coarse[c] for c in cand[1:]}, reference)
    positions = None
    if mic_positions is not None and all(c in mic_positions for c in cand):
        positions = {c: mic_positions[c] for c in cand}
    duration = max(len(audios[c][0]) / audios[c][1] for c in cand)
    sol = solve_hits(arrivals, reference, mic_positions=positions, min_hits=MIN_HITS)
    drift_fit = {}
    if duration >= fit_drift_min_s:
        for c in cand[1:]:
            r = sol.residuals_s[c]
            if np.isfinite(sol.offsets_s[c]):
                drift_fit[c] = fit_drift(arrivals[c], sol.offsets_s[c] - r)
        if any(f.significant for f in drift_fit.values()):
            sol = solve_hits(arrivals, reference, mic_positions=positions, min_hits=MIN_HITS, fit_drift=True)
    coarse_conf = {}
    for p in good_pairs:
        if reference in (p.a, p.b):
            coarse_conf[p.b if p.a == reference else p.a] = p.confidence
    max_rms = MAX_HIT_RMS_S if sol.method == "audio-tdoa" else MAX_HIT_RMS_APPROX_S
    return _HitFit(reference, cand, coarse, coarse_conf, hits_ref, arrivals, sol, drift_fit, max_rms)


def _audio_camera_sync(
    fit: _HitFit, c: str, audios: dict[str, tuple | None], reasons: dict[str, str]
) -> tuple[CameraSync, dict[str, Any] | None]:
    """Camera ``c``'s entry of an audio sync, and its pair summary with the reference (None for
    the reference and for cameras whose hits were not matched)."""
    sol, reference = fit.solution, fit.reference
    if c == reference:
        method = sol.method if len(fit.cameras) > 1 else "audio"
        return CameraSync(0.0, 0.0, 1.0, method, True, n_samples=int(fit.hits_ref.size)), None
    if c in reasons or c not in fit.cameras:
        return CameraSync(float("nan"), 0.0, 0.0, "audio", False, reason=reasons.get(c, "no usable audio offset")), None
    res = sol.residuals_s[c]
    n = int(np.isfinite(res).sum())
    rms = float(np.sqrt(np.nanmean(res**2))) if n else float("nan")
    off = sol.offsets_s[c]
    drift = sol.drift_ppm.get(c, 0.0)
    if c in fit.drift_fit and not fit.drift_fit[c].significant:
        drift = 0.0
    pair = {
        "a": reference,
        "b": c,
        "offset_s": off,
        "residual_s": rms,
        "method": sol.method,
        "n_hits": n,
        "coarse_offset_s": fit.coarse[c],
        "drift_ppm": drift,
        "drift_stderr_ppm": fit.drift_fit[c].stderr_ppm if c in fit.drift_fit else None,
        "hit_residuals_ms": [None if not np.isfinite(x) else round(1000 * float(x), 3) for x in res],
        "flagged": bool(not np.isfinite(rms) or rms > fit.max_rms),
    }
    n_ref, n_own = fit.hits_ref.size, int(detect_hits(*audios[c]).size)
    need = max(MIN_HITS, int(np.ceil(MIN_HIT_FRACTION * min(n_ref, n_own))))
    if n < need or not np.isfinite(off):
        heard = int(np.isfinite(fit.arrivals[c]).sum())  # (n counts only hits the solve could use)
        why = (
            f"only {heard} of {min(n_ref, n_own)} ball hits matched with {reference} (need {need}): "
            "no common time window, or a wrong coarse alignment"
        )
    elif rms > fit.max_rms:
        why = (
            f"per-hit residuals too large (RMS {1000 * rms:.1f} ms > {1000 * fit.max_rms:.0f} ms): "
            "the hits do not agree"
        )
    else:
        conf = float(
            np.clip(fit.coarse_conf.get(c, 0.5), 0.3, 1.0) * np.clip(1 - rms / fit.max_rms, 0.05, 1) * min(1.0, n / 10)
        )
        warnings = _AUDIO_METHOD_WARNINGS.get(sol.method, ())
        return CameraSync(off, drift, conf, sol.method, True, n_samples=n, warnings=warnings), pair
    return CameraSync(float("nan"), 0.0, 0.0, sol.method, False, n_samples=n, reason=why), pair


# ---------------------------------------------------------------------------------------- poses
def _find_prediction_file(pred_dir: Path, session_id: str, camera: str) -> Path | None:
    for base in (pred_dir / session_id, pred_dir):
        for suf in (".npz", ".parquet"):
            p = base / f"{camera}{suf}"
            if p.is_file():
                return p
    return None


def pose_tracks_from_predictions(
    path: Pathlike, camera: Camera, *, video: Path | None = None, joints: Sequence[int] = STABLE_JOINTS
) -> list[PoseTrack]:
    """Court-frame PoseTracks (one per ``track_id``, stable joints) from one prediction file.

    Times are the ``pts_s`` column, or the video's per-frame PTS looked up by ``frame_index``.
    """
    from caltennis_data.predictions import load_predictions
    from caltennis_data.predictions.lift import lift_predictions

    pred = load_predictions(path)
    if pred.pts_s is not None:
        pts = np.asarray(pred.pts_s, float)
    else:
        if video is None:
            raise SyncError(f"{path}: no pts_s column and no video to read the frame PTS from")
        vpts = _video_pts(video)
        fi = np.asarray(pred.frame_index)
        if fi.size and fi.max() >= vpts.size:
            raise SyncError(f"{path}: frame_index {int(fi.max())} beyond the video's {vpts.size} frames ({video})")
        pts = vpts[fi]
    # re-expressed from the model's assumed intrinsics to the calibrated camera, then lifted
    world = lift_predictions(pred, camera)["joints"][:, list(joints)]
    conf = None if pred.joint_conf is None else np.asarray(pred.joint_conf, float)[:, list(joints)]
    tracks = []
    tid = np.asarray(pred.track_id)
    for t in np.unique(tid):
        m = tid == t
        tracks.append(PoseTrack(pts[m], world[m], None if conf is None else conf[m]))
    return tracks


def sync_from_tracks(
    tracks: dict[str, list[PoseTrack]],
    *,
    cameras: Sequence[str],
    reference: str | None = None,
    search_s: tuple[float, float] = (-1.0, 1.0),
    method: str = "poses",
    reasons: dict[str, str] | None = None,
    fit_drift_min_s: float = DRIFT_MIN_DURATION_S,
    drift_window_s: float = 60.0,
    priors_s: dict[str, float] | None = None,
    **kwargs,
) -> tuple[SyncResult, list[PairEstimate]]:
    """Pose sync of court-frame tracks (the core of ``source="poses"/"consensus"``; no files needed).

    Args:
        tracks: camera -> list of court-frame PoseTracks (stable joints) on that camera's PTS.
        cameras: all cameras in order.
        reference: reference camera (default: the best-connected one).
        method: recorded in sync.json (``poses`` or ``consensus``).
        reasons: camera -> why it has no tracks.
        priors_s: camera -> prior offset; pair searches are centred on the prior difference.
        kwargs: passed to :func:`pose_pair_offset`.
    """
    reasons = dict(reasons or {})
    usable = [c for c in cameras if tracks.get(c) and c not in reasons]
    pairs = _all_pairs(pose_pair_offset, tracks, usable, search_s, priors_s, **kwargs)
    if reference is not None and reference not in usable:
        reference = None
    if not usable:
        raise SyncError("no camera has usable pose tracks: " + "; ".join(f"{c}: {r}" for c, r in reasons.items()))
    graph = solve_offsets(usable, pairs, reference)
    reference = graph.reference
    offsets, drifts, drift_notes = _pose_drift(
        tracks, usable, reference, dict(graph.offsets_s), fit_drift_min_s, drift_window_s, kwargs
    )
    conf, nsamp = _pose_support(pairs, reference, usable)
    flagged = {c for r in graph.pairs if r.flagged for c in (r.a, r.b)}
    cams_out: dict[str, CameraSync] = {}
    for c in cameras:
        if c == reference:
            cams_out[c] = CameraSync(0.0, 0.0, 1.0, method, True, n_samples=sum(len(t) for t in tracks[c]))
        elif c in offsets:
            warns = tuple(w for p in pairs if c in (p.a, p.b) for w in p.warnings)
            if c in flagged:
                warns += (f"a pair involving {c} disagrees with the solved offsets by > 10 ms",)
            confidence = float(np.clip(conf.get(c, 0.0), 0, 1))
            cams_out[c] = CameraSync(
                offsets[c], drifts[c], confidence, method, True, n_samples=nsamp.get(c, 0), warnings=warns
            )
        else:
            why = _pose_unsynchronized_reason(c, pairs, reasons.get(c), reference)
            cams_out[c] = CameraSync(float("nan"), 0.0, 0.0, method, False, reason=why)
    pair_dicts = [
        {
            "a": r.a,
            "b": r.b,
            "offset_s": r.offset_s,
            "residual_s": r.residual_s,
            "confidence": r.weight,
            "method": method,
            "flagged": r.flagged,
        }
        for r in graph.pairs
    ]
    return SyncResult(reference, cams_out, tuple(pair_dicts), method, {"drift": drift_notes}), pairs


def _pose_drift(
    tracks: dict[str, list[PoseTrack]],
    usable: list[str],
    reference: str,
    offsets: dict[str, float],
    min_duration_s: float,
    window_s: float,
    pair_kwargs: dict[str, Any],
) -> tuple[dict[str, float], dict[str, float], dict[str, dict[str, Any]]]:
    """(offsets, drifts, drift notes): each camera's offset and drift refitted from windowed pair
    offsets with the reference when the tracks span at least ``min_duration_s``."""
    drifts = {c: 0.0 for c in offsets}
    spans = [t.span_s for c in usable for t in tracks[c] if len(t)]
    duration = max(s[1] for s in spans) - min(s[0] for s in spans) if spans else 0.0
    notes: dict[str, dict[str, Any]] = {}
    if duration < min_duration_s:
        return offsets, drifts, notes
    for c in offsets:
        if c == reference:
            continue
        tb, ds, cs = windowed_pose_offsets(
            tracks[reference], tracks[c], offsets[c], window_s=window_s, a=reference, b=c, **pair_kwargs
        )
        f = fit_drift(tb, ds, cs)
        notes[c] = {
            "windows": int(f.n),
            "drift_ppm": f.drift_ppm,
            "stderr_ppm": f.stderr_ppm,
            "significant": f.significant,
        }
        if f.significant:
            offsets[c], drifts[c] = f.offset_s, f.drift_ppm
    return offsets, drifts, notes


def _pose_support(
    pairs: list[PairEstimate], reference: str, usable: list[str]
) -> tuple[dict[str, float], dict[str, int]]:
    """Camera -> (confidence, samples) of its pair with the reference; cameras only reachable
    through others take their best pair's."""
    conf = {c: 0.0 for c in usable}
    nsamp = {c: 0 for c in usable}
    for p in pairs:
        if p.ok and reference in (p.a, p.b):
            o = p.b if p.a == reference else p.a
            conf[o], nsamp[o] = p.confidence, p.n_samples
    for p in pairs:
        if p.ok:
            for o in (p.a, p.b):
                if conf.get(o, 0.0) == 0.0:
                    conf[o], nsamp[o] = p.confidence, p.n_samples
    return conf, nsamp


def _pose_unsynchronized_reason(c: str, pairs: list[PairEstimate], given: str | None, reference: str) -> str:
    """Why camera ``c`` has no pose offset: the ``given`` reason, else what its pairs show."""
    if given is not None:
        return given
    linked = sorted(
        {o for p in pairs if p.ok and p.confidence >= 0.1 and c in (p.a, p.b) for o in (p.a, p.b) if o != c}
    )
    if linked:
        return (
            f"offsets found only to {', '.join(linked)}, a group with no shared person or time window "
            f"with the reference {reference}; its offsets relative to the reference are unknown"
        )
    ws = [w for p in pairs if c in (p.a, p.b) for w in p.warnings]
    return "no pose-based offset to any synchronized camera" + (": " + ws[0] if ws else ": no shared confident frames")


# ---------------------------------------------------------------------------------------- entry
def sync_recording(
    recording_dir: Pathlike,
    source: str = "audio",
    predictions: Sequence[Pathlike] = (),
    out: Pathlike | None = None,
    *,
    reference: str | None = None,
    search_s: tuple[float, float] = (-1.0, 1.0),
    plot: bool = True,
    use_creation_dates: bool = True,
    progress: bool = False,
) -> SyncResult:
    """Synchronize the cameras of one recording and write ``sync.json``.

    Args:
        recording_dir: the recording folder (videos, ``calib/``, ``session.json``).
        source: ``"audio"`` (model independent, default), ``"poses"`` (one prediction folder) or
            ``"consensus"`` (several prediction folders pooled).
        predictions: prediction folders (``PRED_DIR/<session_id>/<camera>.npz`` or
            ``PRED_DIR/<camera>.npz``) for the pose sources.
        out: where to write; default ``RECORDING/sync.json``; a plot of the objective curves goes
            next to it (``<stem>_curves.png``).
        reference: the reference camera (offset 0); default first usable camera (audio) or the
            best-connected one (poses).
        search_s: candidate offset range (s), around the creation-date prior of each pair.
        plot: write the curve plot.
        use_creation_dates: centre each pair's search on the difference of the videos' creation
            dates (whole seconds on iPhones); False = centre on 0.
        progress: Show a progress bar on stderr (one step per camera read, one for the solve).

    Returns:
        The :class:`SyncResult` (also written to ``out``).

    Raises:
        UsageError: unknown source, missing predictions for a pose source, no videos.
        SyncError: when no camera at all can be used.
    """
    if source not in SOURCES:
        raise UsageError(f"source must be one of {SOURCES}, got {source!r}")
    root = Path(recording_dir)
    videos = find_videos(root)
    cams = list(videos)
    calib = _load_calibration(root, cams)
    session_id = open_recording(root, notes="lenient").session_id
    priors = creation_priors(videos) if use_creation_dates else {}
    from tqdm import tqdm

    bar = tqdm(total=len(cams) + 1, desc="sync", unit="step", file=sys.stderr, disable=not progress)
    if source == "audio":
        data, reasons = _read_audios(videos, bar)
        solve = partial(sync_from_audio, mic_positions={c: calib[c].centre for c in calib} if calib else None)
        notes: dict[str, Any] = {"calibrated": sorted(calib)}
    else:
        pred_dirs = _prediction_dirs(source, predictions)
        data, reasons = _read_pose_tracks(root, videos, calib, session_id, pred_dirs, bar)
        solve = partial(sync_from_tracks, method=source)
        notes = {"predictions": [str(p) for p in pred_dirs]}
    bar.set_postfix_str("solving offsets")
    result, pairs = solve(data, cameras=cams, reference=reference, search_s=search_s, reasons=reasons, priors_s=priors)
    notes = {**result.notes, **notes, "creation_priors_s": priors}
    result = SyncResult(result.reference, result.cameras, result.pairs, source, notes)
    bar.update()
    bar.close()
    for c in result.unsynchronized:
        log.warning("camera %s is not synchronized: %s", c, result.cameras[c].reason)
    out_path = Path(out) if out is not None else root / SYNC_FILE
    save_sync(result, out_path)
    if plot:
        _plot_curves(pairs, out_path.with_name(out_path.stem + "_curves.png"), result)
    return result


def _read_audios(videos: dict[str, Path], bar) -> tuple[dict[str, tuple | None], dict[str, str]]:
    """Camera -> decoded audio (None when unusable), and camera -> why it is unusable."""
    audios: dict[str, tuple | None] = {}
    reasons: dict[str, str] = {}
    for c, video in videos.items():
        bar.set_postfix_str(f"audio {c}")
        try:
            audios[c] = _read_audio(video)
        except MediaError as exc:
            audios[c] = None
            reasons[c] = f"no usable audio track ({exc})"
            log.warning("camera %s: %s", c, reasons[c])
        bar.update()
    return audios, reasons


def _prediction_dirs(source: str, predictions: Sequence[Pathlike]) -> list[Path]:
    """The prediction folders of a pose source: at least one, exactly one for ``poses``."""
    pred_dirs = [Path(p) for p in predictions]
    if not pred_dirs:
        raise UsageError(f"source={source!r} needs --predictions DIR (a prediction folder per model)")
    if source == "poses" and len(pred_dirs) != 1:
        raise UsageError(
            f"source='poses' takes one prediction folder, got {len(pred_dirs)}; "
            "use source='consensus' to pool several models"
        )
    return pred_dirs


def _read_pose_tracks(
    root: Path, videos: dict[str, Path], calib: dict[str, Camera], session_id: str, pred_dirs: list[Path], bar
) -> tuple[dict[str, list[PoseTrack]], dict[str, str]]:
    """Camera -> court-frame tracks pooled over ``pred_dirs``, and camera -> why it has none."""
    tracks: dict[str, list[PoseTrack]] = {c: [] for c in videos}
    reasons: dict[str, str] = {}
    for c, video in videos.items():
        bar.set_postfix_str(f"poses {c}")
        bar.update()
        if c not in calib:
            reasons[c] = f"no calibration {root / CALIB_DIR / (c + '.json')}: poses cannot be lifted to the court"
            continue
        for d in pred_dirs:
            f = _find_prediction_file(d, session_id, c)
            if f is None:
                log.warning("camera %s: no prediction file in %s", c, d)
                continue
            tracks[c].extend(pose_tracks_from_predictions(f, calib[c], video=video))
        if not tracks[c] and c not in reasons:
            reasons[c] = f"no predictions for this camera in {', '.join(map(str, pred_dirs))}"
    return tracks, reasons


def _plot_curves(pairs: list[PairEstimate], path: Path, result: SyncResult) -> None:
    from caltennis_data.sync.plot import plot_curves

    try:
        plot_curves(pairs, path, result=result)
    except Exception as exc:  # noqa: BLE001 - a picture must not lose the sync result
        log.warning("could not draw the sync curves: %s", exc)
