"""Score a model's per-view predictions with the multi-view consistency metrics.

:func:`evaluate_session` does the work from explicit inputs (predictions per camera, calibration,
clock offsets, per-frame PTS): lift each view to the court frame, put it on session time,
associate persons across views per camera pair, then compute every metric of
:mod:`caltennis_data.evaluation.suite` frame by frame, streamed in chunks. :func:`evaluate` reads
those inputs from a packed dataset root (:class:`caltennis_data.dataset.DatasetRoot`) for one or
several models. Frames that cannot be scored are counted by reason, never silently dropped
(:attr:`EvaluationResult.exclusions`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from itertools import combinations
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from caltennis_data.bounds import check_fps
from caltennis_data.errors import DatasetError, PredictionError, UsageError
from caltennis_data.evaluation.align import ViewTracks, prepare_view, session_grid
from caltennis_data.evaluation.association import AssociationParams, associate
from caltennis_data.evaluation.consensus import ConsensusParams, session_consensus
from caltennis_data.evaluation.crossview import cross_view_picks
from caltennis_data.evaluation.metrics import MetricParams, estimate_floor
from caltennis_data.evaluation.report import write_report
from caltennis_data.evaluation.result import JOINT_NAMES_KEY, EvaluationResult
from caltennis_data.evaluation.suite import stream_pair_metrics
from caltennis_data.geometry import Camera
from caltennis_data.predictions.directory import load_prediction_dir
from caltennis_data.predictions.format import Predictions, validate
from caltennis_data.predictions.joints import get_joint_set
from caltennis_data.units import Pathlike

__all__ = [
    "EvaluationResult",
    "evaluate_session",
    "evaluate",
    "offsets_override_from_sync",
    "report_videos",
    "EvaluationShard",
    "plan_shards",
    "evaluate_shard",
    "merge_shards",
]


def _check_inputs(
    predictions_by_camera: Mapping[str, Predictions],
    cameras: Mapping[str, Camera],
    offsets_s: Mapping[str, Any],
    session_id: str | None,
) -> tuple[str, str, str]:
    if not predictions_by_camera:
        raise UsageError("no predictions given for this session")
    models = {(p.model, p.model_version) for p in predictions_by_camera.values()}
    if len(models) > 1:
        raise PredictionError(
            f"one model per evaluation call; got {sorted(models)} (files: "
            f"{[p.source for p in predictions_by_camera.values()]})"
        )
    sessions = sorted({p.session_id for p in predictions_by_camera.values()})
    if session_id is None and len(sessions) > 1:
        raise PredictionError(
            "predictions of one session expected, got session_ids "
            + ", ".join(f"{p.session_id!r} ({p.source})" for p in predictions_by_camera.values())
        )
    sid = session_id or sessions[0]
    for cam, p in predictions_by_camera.items():
        if p.session_id != sid:
            raise PredictionError(f"{p.source}: session_id {p.session_id!r} but evaluating session {sid!r}")
        if p.camera_id != cam:
            raise PredictionError(f"{p.source}: camera_id {p.camera_id!r} filed under camera {cam!r}")
        if cam not in cameras:
            raise PredictionError(
                f"{p.source}: camera {cam!r} does not exist in session {sid!r} "
                f"(cameras: {sorted(cameras)}); check the file name / camera_id"
            )
        if cam not in offsets_s:
            raise PredictionError(
                f"{p.source}: no clock offset for camera {cam!r} in session {sid!r}; "
                "run `caltennis sync` or give its offset"
            )
    model, version = next(iter(models))
    return sid, model, version


def evaluate_session(
    predictions_by_camera: Mapping[str, Predictions],
    cameras: Mapping[str, Camera],
    offsets_s: Mapping[str, float],
    pts_by_camera: Mapping[str, np.ndarray] | None = None,
    *,
    fps: float | None = None,
    session_id: str | None = None,
    drift_ppm: Mapping[str, float] | None = None,
    params: MetricParams = MetricParams(),
    consensus: ConsensusParams = ConsensusParams(),
    association: AssociationParams = AssociationParams(),
    pairs: Sequence[tuple[str, str]] | None = None,
    chunk_frames: int = 20000,
    workers: int = 2,
    lift: str = "reexpress",
    joints: str = "body22",
    nview_consensus: bool = True,
) -> EvaluationResult:
    """Score one model on one session from explicit inputs.

    Args:
        predictions_by_camera: camera id -> :class:`Predictions` (one model, one session).
        cameras: camera id -> calibration (court frame).
        offsets_s: camera id -> clock offset (``session_time = pts + offset_s``).
        pts_by_camera: camera id -> (F,) per-frame PTS of the video (fills missing ``pts_s`` and
            gives the video's time span); optional when every prediction has ``pts_s``.
        fps: Grid rate (Hz); default the median true frame rate of the videos (from PTS).
        session_id: Defaults to the predictions' session id.
        drift_ppm: Optional clock drift per camera.
        params, consensus, association: Documented parameters (defaults in each class).
        pairs: Camera pairs to score; default every pair of cameras with predictions.
        chunk_frames, workers: Streaming chunk size and threads.
        lift: ``"reexpress"`` (each prediction re-expressed from the model's assumed intrinsics to
            the calibrated camera's first; default) or ``"literal"`` (the paper's lift as is).
        joints: ``"body22"`` (default): every model scored on the 22 body joints SMPL and SMPL-X
            share, so tables compare like with like; ``"native"``: the files' own joint set
            (reduced to body22 only when the views mix sets).
        nview_consensus: Also fuse, per frame, every view linked to a person by the pairwise
            matches into one N-view consensus (:func:`~caltennis_data.evaluation.consensus.session_consensus`)
            and score each view's deviation from it (``consensus.parquet``).

    Returns:
        An :class:`EvaluationResult` for this model and session.

    Raises:
        PredictionError: Predictions for a camera the session does not have, mixed models, etc.
    """
    sid, model, version = _check_inputs(predictions_by_camera, cameras, offsets_s, session_id)
    drift_ppm = drift_ppm or {}
    views, js, unsynced = _prepare_views(
        predictions_by_camera, cameras, offsets_s, pts_by_camera or {}, drift_ppm, sid=sid, joints=joints, lift=lift
    )
    rates = [v.fps for v in views.values() if np.isfinite(v.fps)]
    grid_fps = check_fps(fps, "fps") if fps is not None else (float(np.median(rates)) if rates else float("nan"))
    if not grid_fps > 0:
        raise PredictionError(f"session {sid}: cannot determine the frame rate (too few frames); pass fps=")
    times = session_grid(list(views.values()), grid_fps)
    result = EvaluationResult(
        params={
            "metrics": params.to_dict(),
            "consensus": vars(consensus),
            "association": vars(association),
            "joint_set": js.name,
            "lift": lift,
        }
    )
    cams = sorted(views)
    todo = list(pairs) if pairs is not None else list(combinations(cams, 2))
    partnered = {c for p in todo for c in p}
    result.notes.append(
        {
            "model": model,
            "model_version": version,
            "session_id": sid,
            "fps": grid_fps,
            "n_masked_nonfinite": int(sum(v.n_masked_nonfinite for v in views.values())),
            "single_view": [c for c in cams if c not in partnered],
            "unsynchronized": unsynced,
            "identity_jumps_split": {c: v.info.get("identity_jumps_split", 0) for c, v in views.items()},
            "cameras": cams,
            "joint_set": js.name,
            "lift": lift,
            "model_intrinsics": {c: v.info.get("model_intrinsics") for c, v in views.items()},
        }
    )
    scoring = _Scoring(model, sid, js, grid_fps, params, consensus, chunk_frames, workers)
    links = _score_pairs(result, views, todo, times, association, scoring)
    if nview_consensus:
        for block in session_consensus(views, times, links, consensus, chunk_frames=chunk_frames):
            result.add_consensus(block, model=model, session_id=sid, joint_names=js.names)
    result.cross_view.extend(cross_view_picks(result.chunks, views, offsets_s, drift_ppm, parents=js.parents))
    return result


def _prepare_views(
    predictions_by_camera: Mapping[str, Predictions],
    cameras: Mapping[str, Camera],
    offsets_s: Mapping[str, float],
    pts_by_camera: Mapping[str, np.ndarray],
    drift_ppm: Mapping[str, float],
    *,
    sid: str,
    joints: str,
    lift: str,
):
    """The synchronized cameras' predictions, validated, reduced to one joint set and lifted into
    the court frame: ``(camera id -> ViewTracks, the joint set, the unsynchronized cameras)``."""
    unsynced = sorted(c for c in predictions_by_camera if not np.isfinite(float(offsets_s[c])))
    predictions_by_camera = {c: p for c, p in predictions_by_camera.items() if c not in unsynced}
    if not predictions_by_camera:
        raise PredictionError(
            f"session {sid}: no camera with predictions is synchronized ({unsynced}); run `caltennis sync` first"
        )
    preds = {c: (p if p.info.get("validated") else validate(p)) for c, p in predictions_by_camera.items()}
    if joints not in ("body22", "native"):
        raise UsageError(f"joints must be 'body22' or 'native', got {joints!r}")
    joint_sets = {p.joint_set for p in preds.values()}
    if joints == "body22" or len(joint_sets) > 1:  # the 22 body joints every set shares
        preds = {
            c: p.to_body22() if len(joint_sets) == 1 else replace(p.to_body22(), vertices=None)
            for c, p in preds.items()
        }
    js = get_joint_set(next(iter(preds.values())).joint_set)
    views: dict[str, ViewTracks] = {
        c: prepare_view(
            p,
            cameras[c],
            float(offsets_s[c]),
            drift_ppm=float(drift_ppm.get(c, 0.0)),
            video_pts_s=pts_by_camera.get(c),
            lift=lift,
        )
        for c, p in sorted(preds.items())
    }
    return views, js, unsynced


@dataclass(frozen=True)
class _Scoring:
    """What every scored segment of one (model, session) shares."""

    model: str
    sid: str
    js: Any  # the joint set
    fps: float
    params: MetricParams
    consensus: ConsensusParams
    chunk_frames: int
    workers: int


def _score_pairs(
    result: EvaluationResult,
    views: Mapping[str, ViewTracks],
    todo: Sequence[tuple[str, str]],
    times: np.ndarray,
    association: AssociationParams,
    sc: _Scoring,
) -> list[tuple[str, int, str, int, np.ndarray]]:
    """Associate and score each camera pair of ``todo`` into ``result``; returns the matched
    track runs ``(camera a, track a, camera b, track b, grid indices)`` for the N-view consensus."""
    links: list[tuple[str, int, str, int, np.ndarray]] = []
    for ca, cb in todo:
        if ca not in views or cb not in views:
            raise UsageError(f"pair ({ca}, {cb}) asked for, but predictions exist only for {sorted(views)}")
        va, vb = views[ca], views[cb]
        assoc = associate(va, vb, times, association)
        where = {"model": sc.model, "session_id": sc.sid, "camera_a": ca, "camera_b": cb}
        result.exclusions.append({**where, **assoc.counts})
        for m in assoc.matched_tracks:
            result.matches.append({**where, **m})
        for ta, tb, idx in assoc.runs:
            links.append((ca, ta, cb, tb, idx))
            # split the matched frames into contiguous grid segments (velocities need neighbours)
            breaks = np.flatnonzero(np.diff(idx) > 1) + 1
            for seg in np.split(idx, breaks):
                _score_segment(result, seg, times, va, vb, ta, tb, sc)
    return links


def _score_segment(
    result: EvaluationResult,
    seg: np.ndarray,
    times: np.ndarray,
    va: ViewTracks,
    vb: ViewTracks,
    ta: int,
    tb: int,
    sc: _Scoring,
) -> None:
    js, params = sc.js, sc.params
    t_seg = times[seg]
    tra, trb = va.tracks[ta], vb.tracks[tb]
    vta = va.vertex_tracks.get(ta) if va.vertex_tracks else None
    vtb = vb.vertex_tracks.get(tb) if vb.vertex_tracks else None

    def get_chunk(lo: int, hi: int) -> dict[str, Any]:
        t = t_seg[lo:hi]
        ja, _ = tra.at(t, max_gap_s=va.max_gap_s)
        jb, _ = trb.at(t, max_gap_s=vb.max_gap_s)
        kw: dict[str, Any] = {"ja": ja, "jb": jb, "betas_a": va.betas_at(ta, t), "betas_b": vb.betas_at(tb, t)}
        if floors:
            kw["floor_a"], kw["floor_b"] = floors["a"][lo:hi], floors["b"][lo:hi]
        if vta is not None and vtb is not None:
            kw["verts_a"] = vta.at(t, max_gap_s=va.max_gap_s)[0]
            kw["verts_b"] = vtb.at(t, max_gap_s=vb.max_gap_s)[0]
        return kw

    floors: dict[str, np.ndarray] = {}
    if params.contact_floor == "view":  # each view's floor over the whole segment, before chunking
        feet = list(js.feet)
        for tag, tr, v in (("a", tra, va), ("b", trb, vb)):
            fz = tr.select_joints(feet).at(t_seg, max_gap_s=v.max_gap_s)[0][..., 2]
            floors[tag] = estimate_floor(fz, sc.fps, params.floor_window_s)

    pair = f"{va.camera_id}-{vb.camera_id}"
    person = f"{va.camera_id}:{ta}|{vb.camera_id}:{tb}"
    for start, stop, cols in stream_pair_metrics(
        get_chunk,
        len(seg),
        chunk_frames=sc.chunk_frames,
        workers=sc.workers,
        fps=sc.fps,
        joint_set=js,
        cam_a=va.camera,
        cam_b=vb.camera,
        params=params,
        consensus=sc.consensus,
    ):
        n = stop - start
        chunk = {
            "model": np.repeat(np.array([sc.model]), n),
            "session_id": np.repeat(np.array([sc.sid]), n),
            "camera_a": np.repeat(np.array([va.camera_id]), n),
            "camera_b": np.repeat(np.array([vb.camera_id]), n),
            "pair": np.repeat(np.array([pair]), n),
            "person": np.repeat(np.array([person]), n),
            "time_s": t_seg[start:stop],
            "frame": seg[start:stop].astype(np.int64),
            "track_a": np.full(n, ta, np.int64),
            "track_b": np.full(n, tb, np.int64),
        }
        chunk.update(cols)
        chunk[JOINT_NAMES_KEY] = js.names  # names of the per-joint columns (per_joint.parquet)
        result.chunks.append(chunk)


# -- dataset-level ----------------------------------------------------------------------------------
def _as_prediction_sets(predictions: Any) -> list[dict[tuple[str, str], Predictions]]:
    if isinstance(predictions, Mapping):
        values = list(predictions.values())
        if values and all(isinstance(v, (str, Path)) for v in values):  # {model name: folder}
            return [
                {k: replace(p, model=str(name)) for k, p in load_prediction_dir(folder).items()}
                for name, folder in predictions.items()
            ]
        return [dict(predictions)]
    if isinstance(predictions, (str, Path)):
        return [load_prediction_dir(predictions)]
    if isinstance(predictions, Iterable):
        out = []
        for p in predictions:
            out.extend(_as_prediction_sets(p))
        return out
    raise UsageError(
        f"predictions must be a folder, a {{(session, camera): Predictions}} mapping, or a list of "
        f"those; got {type(predictions).__name__}"
    )


def offsets_override_from_sync(path: Pathlike) -> dict[str, tuple[float, float]]:
    """camera id -> (offset_s, drift_ppm) from a ``sync.json`` (unsynchronized cameras get NaN)."""
    from caltennis_data.sync.result import load_sync

    res = load_sync(path)
    return {c: ((cs.offset_s if cs.synchronized else float("nan")), cs.drift_ppm) for c, cs in res.cameras.items()}


def evaluate(
    dataset_or_root: Any,
    predictions: Any,
    *,
    sessions: Sequence[str] | None = None,
    offsets_override: Mapping[str, tuple[float, float]] | None = None,
    out_dir: Pathlike | None = None,
    sync: str = "dataset",
    progress: bool = False,
    **kw: Any,
) -> EvaluationResult:
    """Score one or more models on a packed dataset root.

    Args:
        dataset_or_root: A :class:`caltennis_data.dataset.DatasetRoot` or its path.
        predictions: A prediction folder (``docs/evaluation.md``), a list of folders (several
            models), ``{model_name: folder}`` (the name replaces the files' model name in the
            table), a mapping ``{(session_id, camera_id): Predictions}``, or a list of those.
        sessions: Only these sessions (default: every session that has predictions).
        offsets_override: camera id -> (offset_s, drift_ppm) replacing the dataset's offsets
            (e.g. from a sync.json of :func:`offsets_override_from_sync`).
        sync: ``"dataset"`` (the dataset's offsets, or ``offsets_override``) or ``"poses"``: every
            session synchronized from each model's own predictions
            (:mod:`caltennis_data.evaluation.pose_sync`; the offsets used are in the notes).
        out_dir: When given, the report is written there
            (:func:`caltennis_data.evaluation.report.write_report`).
        progress: Show a progress bar on stderr (one step per model and session).
        **kw: Passed to :func:`evaluate_session` (``params``, ``consensus``, ``association``,
            ``fps``, ``chunk_frames``, ``workers``).

    The work is one :func:`evaluate_shard` per (model, session) of :func:`plan_shards`, merged in
    plan order by :func:`merge_shards` (``caltennis batch-evaluate`` runs the same shards as
    parallel tasks and merges them the same way: the same bytes).

    Raises:
        PredictionError: Predictions for sessions or cameras the dataset does not have.
    """
    root = _as_root(dataset_or_root)
    shards = plan_shards(root, predictions, sessions=sessions, sync=sync, fps=kw.get("fps"))
    from tqdm import tqdm

    with tqdm(shards, desc="evaluate", unit="session", file=sys.stderr, disable=not progress) as bar:
        result = merge_shards(
            root, [evaluate_shard(root, sh, offsets_override=offsets_override, sync=sync, **kw) for sh in bar]
        )
    if out_dir is not None:
        write_report(result, out_dir, videos=report_videos(root, result))
    return result


def _as_root(dataset_or_root: Any):
    from caltennis_data.dataset.reader import DatasetRoot  # imports the dataset package (heavy: datasets)

    return dataset_or_root if isinstance(dataset_or_root, DatasetRoot) else DatasetRoot(dataset_or_root)


@dataclass(frozen=True)
class EvaluationShard:
    """One unit of an evaluation: one model on one session.

    Attributes:
        index: Position in the merge order (models in the order given, sessions sorted).
        model: The model's name.
        session_id: The session.
        predictions: camera id -> :class:`Predictions` of this model in this session.
    """

    index: int
    model: str
    session_id: str
    predictions: Mapping[str, Predictions]


def plan_shards(
    dataset_or_root: Any,
    predictions: Any,
    *,
    sessions: Sequence[str] | None = None,
    sync: str = "dataset",
    fps: float | None = None,
) -> list[EvaluationShard]:
    """Check an evaluation's inputs and split it into one shard per (model, session), in merge order.

    Args: as :func:`evaluate` (``fps`` only checked here).

    Raises:
        UsageError: Unknown sessions, the same folder twice, a bad ``sync`` or ``fps``.
        PredictionError: Predictions for sessions the dataset does not have, or none to score.
    """
    if sync not in ("dataset", "poses"):
        raise UsageError(f"sync must be 'dataset' or 'poses', got {sync!r}")
    root = _as_root(dataset_or_root)
    if fps is not None:
        check_fps(fps, "fps")
    if sessions is not None:
        missing = sorted(set(sessions) - set(root.session_ids))
        if missing:
            raise UsageError(f"sessions {missing} are not in {root.root} (it has {list(root.session_ids)})")
    prediction_sets = _as_prediction_sets(predictions)
    seen: dict[tuple[str, str, str], str] = {}
    for pset in prediction_sets:
        for (sid, cam), p in pset.items():
            if (p.model, sid, cam) in seen:
                raise UsageError(
                    f"model {p.model!r} has two prediction files for session {sid} camera {cam} "
                    f"({seen[p.model, sid, cam]} and {p.source}): the same folder given twice? "
                    "Each would be counted twice"
                )
            seen[p.model, sid, cam] = p.source
    if sessions is not None:
        covered = {sid for pset in prediction_sets for sid, _ in pset}
        if not set(sessions) & covered:
            raise PredictionError(
                f"no predictions for sessions {sorted(sessions)} (predictions cover "
                f"{sorted(covered)}); nothing to score"
            )
    shards: list[EvaluationShard] = []
    for pset in prediction_sets:
        by_session: dict[str, dict[str, Predictions]] = {}
        for (sid, cam), p in pset.items():
            by_session.setdefault(sid, {})[cam] = p
        unknown = sorted(set(by_session) - set(root.session_ids))
        if unknown:
            files = [p.source for s in unknown for p in by_session[s].values()]
            raise PredictionError(
                f"predictions for session(s) {unknown} that {root.root} does not have "
                f"(has {list(root.session_ids)}); files: {files[:3]}"
            )
        for sid in sorted(by_session):
            if sessions is not None and sid not in sessions:
                continue
            preds = by_session[sid]
            model = next(iter(preds.values())).model
            shards.append(EvaluationShard(len(shards), model, sid, preds))
    return shards


def evaluate_shard(
    dataset_or_root: Any,
    shard: EvaluationShard,
    *,
    offsets_override: Mapping[str, tuple[float, float]] | None = None,
    sync: str = "dataset",
    **kw: Any,
) -> EvaluationResult:
    """Score one shard of :func:`plan_shards` (arguments as :func:`evaluate`)."""
    s = _as_root(dataset_or_root).session(shard.session_id)
    sid, cams, preds = shard.session_id, s.cameras, dict(shard.predictions)
    offsets = {c: s.offset_s(c) for c in cams}
    drift = {c: s.drift_ppm(c) for c in cams}
    if offsets_override is not None:
        for c in cams:
            off, dr = offsets_override.get(c, (float("nan"), 0.0))
            offsets[c], drift[c] = float(off), float(dr)
    pts = {c: s.pts_s(c) for c in preds if c in cams}
    sync_note = None
    if sync == "poses":  # imports the sync package: only when asked for
        from caltennis_data.evaluation.pose_sync import session_offsets_from_poses

        offsets, drift, sync_note = session_offsets_from_poses(
            preds, cams, pts, offsets, sid, lift=kw.get("lift", "reexpress")
        )
    session_result = evaluate_session(preds, cams, offsets, pts, drift_ppm=drift, session_id=sid, **kw)
    if sync_note is not None:
        session_result.notes[-1]["sync"] = sync_note
    return session_result


def merge_shards(dataset_or_root: Any, results: Sequence[EvaluationResult]) -> EvaluationResult:
    """The evaluation of the whole plan from its shards' results, given in plan order."""
    result = EvaluationResult(params={"dataset_root": str(_as_root(dataset_or_root).root)})
    for r in results:
        result = result.merged(r)
    return result


def report_videos(dataset_or_root: Any, result: EvaluationResult) -> dict[tuple[str, str], Path]:
    """(session id, camera id) -> video path of the sessions in ``result.cross_view`` whose videos
    the dataset root has (for :func:`write_report`'s cross-view figures); missing videos are left out."""
    from caltennis_data.dataset.reader import DatasetRoot

    root = dataset_or_root if isinstance(dataset_or_root, DatasetRoot) else DatasetRoot(dataset_or_root)
    videos: dict[tuple[str, str], Path] = {}
    for sid in sorted({p["session_id"] for p in result.cross_view}):
        s = root.session(sid)
        for c in s.camera_ids:
            try:
                videos[(sid, c)] = s.video_path(c)
            except DatasetError:  # a dataset without (some) videos: no cross-view figure for them
                continue
    return videos
