"""The payloads of the page's data files (:mod:`caltennis_data.viewer.export` writes them).

Each function turns library records into plain JSON-able dicts; nothing here touches the page.
Units as everywhere: metres, seconds, the court frame; pose joints travel as int16 millimetres
(the court fits in +-32.7 m).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from caltennis_data.errors import FormatError, PredictionError, UsageError
from caltennis_data.evaluation.metrics import pelvis_joints, pelvis_position
from caltennis_data.geometry import COURT, Camera
from caltennis_data.predictions.format import Predictions
from caltennis_data.predictions.lift import lift_predictions
from caltennis_data.viewer.export import pack_array
from caltennis_data.viewer.session import ViewerSession, ViewSource

__all__ = [
    "VIEW_COLOURS",
    "pts_payload",
    "session_payload",
    "court_payload",
    "check_frames",
    "lifted_joints",
    "pose_chunks",
    "pelvis_tracks",
    "TIMELINE_METRICS",
    "peak_envelope",
    "timeline_payloads",
    "consensus_tracks",
    "nview_consensus_tracks",
]

#: One colour per view, in camera order (also used on the court diagram).
VIEW_COLOURS = ("#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#bfef45")

#: Per-frame columns of ``per_frame.parquet`` offered on the timeline: column -> (label, unit, factor).
TIMELINE_METRICS: dict[str, tuple[str, str, float]] = {
    "translation_m": ("Translation", "mm", 1000.0),
    "pose_m": ("Pose", "mm", 1000.0),
    "mpjpe_m": ("MPJPE", "mm", 1000.0),
    "pa_mpjpe_m": ("PA-MPJPE", "mm", 1000.0),
    "pve_m": ("PVE", "mm", 1000.0),
    "foot_vel_mps": ("Foot-Vel", "m/s", 1.0),
    "foot_height_m": ("Foot-Height", "mm", 1000.0),
    "stability_m": ("Stability", "mm", 1000.0),
    "stability_xcom_m": ("Stability (XcoM)", "mm", 1000.0),
    "contact_disagreement": ("Contact disagreement", "", 1.0),
    "consensus_dev_a_m": ("Consensus deviation (view a)", "mm", 1000.0),
    "consensus_dev_b_m": ("Consensus deviation (view b)", "mm", 1000.0),
}

_MM_MAX = 32767


def _camera_payload(cam: Camera | None) -> dict[str, Any] | None:
    if cam is None:
        return None
    axis = cam.optical_axis
    return {
        "K": cam.K.tolist(),
        "dist": list(cam.dist),
        "R_w2c": cam.R_w2c.tolist(),
        "t_w2c": cam.t_w2c.tolist(),
        "centre": cam.centre.tolist(),
        "heading": [float(axis[0]), float(axis[1])],
        "footprint": np.round(cam.ground_footprint(max_range=40.0, samples_per_edge=8), 3).tolist(),
        "rmse_px": cam.quality.rmse_px,
        "method": cam.quality.method,
    }


#: Time bases tried for sending PTS as integer ticks (iPhones and our synthetic videos: 1/600 s).
_TICK_RATES = (600, 1000, 6000, 30000, 60000, 90000)


def pts_payload(pts_s: np.ndarray) -> dict[str, Any]:
    """The PTS as the page receives them, exactly: ``{"ticks": i32, "rate": r}`` when every PTS is
    ``ticks / rate`` to the last bit (the page computes ``ticks / rate`` in float64 too), else ``{"f64": ...}``.

    >>> pts_payload(np.arange(3) / 600)["rate"]
    600
    """
    pts = np.asarray(pts_s, np.float64)
    for rate in _TICK_RATES:
        ticks = np.round(pts * rate)
        if np.abs(ticks).max(initial=0) < 2**31 - 1 and np.array_equal(ticks / rate, pts):
            return {"ticks": pack_array(ticks, "i32"), "rate": rate}
    return {"f64": pack_array(pts, "f64")}


def _view_payload(v: ViewSource, index: int, video_url: str) -> dict[str, Any]:
    t = v.session_times()
    return {
        "id": v.camera_id,
        "colour": VIEW_COLOURS[index % len(VIEW_COLOURS)],
        "video": video_url,
        "width": v.width,
        "height": v.height,
        "n_frames": int(len(v.pts_s)),
        "pts": pts_payload(v.pts_s),
        "offset_s": v.offset_s if v.synchronized else None,
        "drift_ppm": v.drift_ppm,
        "synchronized": v.synchronized,
        "tolerance_s": v.tolerance_s,
        "span": [float(t[0]), float(t[-1])] if v.synchronized else None,
        "camera": _camera_payload(v.camera),
    }


def court_payload() -> dict[str, Any]:
    """Court lines as 3D polylines (sampled every 0.25 m, so distortion bends them), net and keypoints."""
    lines = [{"name": ln.name, "points": np.round(ln.sample(0.25), 4).tolist()} for ln in COURT.lines]
    lines.append({"name": "net", "points": np.round(COURT.net_polyline(41), 4).tolist()})
    return {
        "lines": lines,
        "keypoints": {n: COURT.keypoint(n).tolist() for n in COURT.keypoint_names},
        "half_length_m": float(COURT.y_baseline),
        "half_width_m": float(COURT.x_doubles),
    }


def session_payload(
    session: ViewerSession,
    video_urls: Mapping[str, str],
    *,
    models: list[dict[str, Any]],
    evaluation: dict[str, Any] | None,
    version: str,
    notes: list[str],
) -> dict[str, Any]:
    """The ``session.js`` payload: everything the page needs before any chunk."""
    views = [_view_payload(v, i, video_urls[v.camera_id]) for i, v in enumerate(session.views)]
    spans = [v["span"] for v in views if v["span"]]
    rates = [1.0 / float(np.median(np.diff(v.pts_s))) for v in session.views if len(v.pts_s) > 1]
    return {
        "type": "caltennis.viewer_session",
        "schema_version": 1,
        "generator": f"caltennis-data {version}",
        "session_id": session.session_id,
        "source": str(session.source),
        "kind": session.kind,
        "notes": list(notes),
        "views": views,
        "span": [min(s[0] for s in spans), max(s[1] for s in spans)] if spans else [0.0, 0.0],
        "step_s": 1.0 / float(np.median(rates)) if rates else 1.0 / 60.0,
        "court": court_payload(),
        "models": models,
        "evaluation": evaluation,
    }


def lifted_joints(pred: Predictions, camera: Camera) -> np.ndarray:
    """(N, J, 3) court-frame joints of a prediction record (``lift_predictions``), metres."""
    return lift_predictions(pred, camera)["joints"]


def _lifted_mm(pred: Predictions, joints: np.ndarray) -> np.ndarray:
    mm = np.round(joints * 1000.0)
    bad = ~np.isfinite(mm) | (np.abs(mm) > _MM_MAX)
    if bad.any():
        raise PredictionError(
            f"{pred.source}: lifted joints of camera {pred.camera_id} reach "
            f"{np.nanmax(np.abs(joints)):.1f} m from the court centre; beyond what the viewer "
            "draws (+-32 m): is the calibration or the prediction's unit wrong?"
        )
    return mm.astype(np.int16)


def check_frames(pred: Predictions, view: ViewSource) -> None:
    """Raise :class:`PredictionError` unless every ``frame_index`` is a frame of the view's video."""
    frames = np.asarray(pred.frame_index, np.int64)
    if frames.max(initial=-1) >= len(view.pts_s):
        raise PredictionError(
            f"{pred.source}: frame_index {int(frames.max())} beyond the {len(view.pts_s)} frames "
            f"of camera {view.camera_id}'s video; are these predictions of another video?"
        )


def pose_chunks(pred: Predictions, joints: np.ndarray, chunk_frames: int) -> Iterator[tuple[int, dict[str, Any]]]:
    """``(chunk index, payload)`` for one model and view: its lifted ``joints`` (N, J, 3) of the rows
    in each chunk of ``chunk_frames`` frames, as int16 millimetres."""
    mm = _lifted_mm(pred, joints)
    frames = np.asarray(pred.frame_index, np.int64)
    order = np.lexsort((np.asarray(pred.track_id), frames))
    frames, tracks, mm = frames[order], np.asarray(pred.track_id, np.int64)[order], mm[order]
    chunk_of = frames // chunk_frames
    for c in np.unique(chunk_of):
        sel = chunk_of == c
        yield (
            int(c),
            {
                "frames": pack_array(frames[sel], "i32"),
                "tracks": pack_array(tracks[sel], "i32"),
                "joints_mm": pack_array(mm[sel], "i16"),
                "n_joints": int(mm.shape[1]),
            },
        )


def _track(t: np.ndarray, x: np.ndarray, y: np.ndarray) -> dict[str, str]:
    return {"t": pack_array(t, "f32"), "x": pack_array(x, "f32"), "y": pack_array(y, "f32")}


def pelvis_tracks(pred: Predictions, joints: np.ndarray, view: ViewSource, rate_hz: float = 5.0) -> dict[str, Any]:
    """Per track: session time and lifted pelvis X, Y (float32) at about ``rate_hz``.

    The pelvis is the evaluation's: the mean of the left and right hip (``docs/evaluation.md``).
    """
    pelvis = pelvis_position(joints, pelvis_joints("hips", pred.joint_set))
    frames = np.asarray(pred.frame_index, np.int64)
    times = view.session_times()[frames]
    out = {}
    for tid in np.unique(pred.track_id):
        sel = np.flatnonzero(np.asarray(pred.track_id) == tid)
        sel = sel[np.argsort(times[sel])]
        keep = _decimate(times[sel], rate_hz)
        s = sel[keep]
        out[str(int(tid))] = _track(times[s], pelvis[s, 0], pelvis[s, 1])
    return out


def _decimate(times: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices keeping at most one sample per ``1 / rate_hz`` bin (the first of each bin)."""
    if len(times) == 0:
        return np.zeros(0, np.int64)
    bins = np.floor((times - times[0]) * rate_hz).astype(np.int64)
    return np.flatnonzero(np.r_[True, np.diff(bins) != 0])


def _read_per_frame(eval_dir: Path, session_id: str, columns: list[str]) -> dict[str, np.ndarray] | None:
    """The ``per_frame.parquet`` columns (those present of ``columns``) of one session, as arrays;
    None when the evaluation scored no frame at all."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    path = eval_dir / "per_frame.parquet"
    if not path.is_file():
        raise UsageError(f"{eval_dir}: no per_frame.parquet; is this an output folder of `caltennis evaluate --out`?")
    names = pq.read_schema(path).names
    if "session_id" not in names or "time_s" not in names or "model" not in names:
        raise UsageError(f"{path} lacks model/session_id/time_s columns; re-run `caltennis evaluate`")
    table = pq.read_table(
        path, columns=[c for c in dict.fromkeys(["model", "session_id", "time_s", *columns]) if c in names]
    )
    if table.num_rows == 0:
        return None  # an evaluation that scored no frame at all (e.g. no view pair overlapped)
    table = table.filter(pc.equal(table["session_id"], session_id))
    if table.num_rows == 0:
        raise UsageError(f"{path} has no rows of session {session_id!r}; was it evaluated on this session?")
    out = {}
    for c in table.column_names:
        col = table[c].to_numpy(zero_copy_only=False)
        out[c] = col.astype(str) if col.dtype == object else np.asarray(col, np.float64)
    return out


def peak_envelope(times: np.ndarray, values: np.ndarray, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` samples: the largest value of each run of ``ceil(N / max_points)``
    consecutive samples, at its own time (so the peaks stay, and a click lands on a real frame).

    >>> peak_envelope(np.arange(6.0), np.array([1, 5, 2, 2, 9, 0.0]), 3)
    (array([1., 2., 4.]), array([5., 2., 9.]))
    """
    n = len(values)
    if n <= max_points:
        return times, values
    k = -(-n // max_points)
    padded = np.full(k * -(-n // k), -np.inf)
    padded[:n] = values
    pick = np.argmax(padded.reshape(-1, k), axis=1) + np.arange(0, len(padded), k)
    return times[pick], values[pick]


def timeline_payloads(
    eval_dir: Path, session_id: str, n_worst: int = 20, min_gap_s: float = 0.25, max_points: int = 4000
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The evaluation summary for ``session.js`` and ``{metric: timeline payload}``.

    The timeline of a model is, per grid frame (``time_s``), the mean over its camera pairs and
    persons; beyond ``max_points`` frames its :func:`peak_envelope` (a 10-minute session at 60 Hz
    keeps the worst frame of every 9). The worst list holds the ``n_worst`` largest single rows,
    each at least ``min_gap_s`` from a larger one listed (so one bad second is one entry, not twenty).
    """
    cols = _read_per_frame(eval_dir, session_id, ["pair", "person", *TIMELINE_METRICS])
    if cols is None:
        return {
            "models": [],
            "metrics": [],
            "source": str(eval_dir),
            "default": None,
            "note": f"{eval_dir}: the evaluation scored no frame (per_frame.parquet is empty)",
        }, {}
    models = list(dict.fromkeys(cols["model"]))
    metrics = [m for m in TIMELINE_METRICS if m in cols]
    groups = {}
    for model in models:
        rows = np.flatnonzero(cols["model"] == model)
        times, inverse = np.unique(cols["time_s"][rows], return_inverse=True)
        groups[model] = (rows, times, inverse)
    payloads: dict[str, Any] = {}
    available = []
    for metric in metrics:
        label, unit, factor = TIMELINE_METRICS[metric]
        per_model, worst = {}, []
        for model, (rows, times, inverse) in groups.items():
            values = cols[metric][rows]
            ok = np.isfinite(values)
            if not ok.any():
                continue
            count = np.bincount(inverse[ok], minlength=len(times))
            total = np.bincount(inverse[ok], weights=values[ok], minlength=len(times))
            has = count > 0
            t_plot, v_plot = peak_envelope(times[has], total[has] / count[has] * factor, max_points)
            per_model[model] = {"t": pack_array(t_plot, "f64"), "v": pack_array(v_plot, "f32")}
            finite = rows[ok]
            top = finite[np.argsort(-cols[metric][finite], kind="stable")[: 50 * n_worst]]
            worst += [
                {
                    "model": model,
                    "time_s": float(cols["time_s"][r]),
                    "pair": str(cols["pair"][r]),
                    "person": str(cols["person"][r]),
                    "value": float(cols[metric][r] * factor),
                }
                for r in top
            ]
        if not per_model:
            continue
        worst = _separated(sorted(worst, key=lambda r: -r["value"]), n_worst, min_gap_s)
        payloads[metric] = {"metric": metric, "label": label, "unit": unit, "models": per_model, "worst": worst}
        available.append({"metric": metric, "label": label, "unit": unit})
    default = "translation_m" if "translation_m" in payloads else (available[0]["metric"] if available else None)
    summary = {"models": models, "metrics": available, "source": str(eval_dir), "default": default}
    return summary, payloads


def _separated(rows: list[dict[str, Any]], n: int, min_gap_s: float) -> list[dict[str, Any]]:
    """The first ``n`` of ``rows`` (largest first) each at least ``min_gap_s`` from every one kept before it."""
    kept: list[dict[str, Any]] = []
    for r in rows:
        if all(abs(r["time_s"] - k["time_s"]) >= min_gap_s for k in kept):
            kept.append(r)
            if len(kept) == n:
                break
    return kept


def consensus_tracks(eval_dir: Path, session_id: str, rate_hz: float = 5.0) -> dict[str, Any]:
    """Per model and matched person (one camera pair): the evaluation's consensus pelvis on the court.

    ``per_frame.parquet`` holds, for every scored row, the pelvis of the pair's MLE consensus
    (``court_x_m``, ``court_y_m``); these are drawn on the court diagram.
    """
    cols = _read_per_frame(eval_dir, session_id, ["person", "court_x_m", "court_y_m"])
    if cols is None or not {"person", "court_x_m", "court_y_m"} <= set(cols):
        return {}
    out: dict[str, Any] = {}
    ok = np.isfinite(cols["court_x_m"]) & np.isfinite(cols["court_y_m"])
    for model in dict.fromkeys(cols["model"]):
        rows = np.flatnonzero(ok & (cols["model"] == model))
        persons, inverse = np.unique(cols["person"][rows], return_inverse=True)
        for k, person in enumerate(persons):
            sel = rows[inverse == k]
            sel = sel[np.argsort(cols["time_s"][sel], kind="stable")]
            s = sel[_decimate(cols["time_s"][sel], rate_hz)]
            out.setdefault(str(model), {})[str(person)] = _track(
                cols["time_s"][s], cols["court_x_m"][s], cols["court_y_m"][s]
            )
    return out


def nview_consensus_tracks(eval_dir: Path, session_id: str, rate_hz: float = 5.0) -> dict[str, Any]:
    """Per model and person: the evaluation's session-wide N-view consensus pelvis on the court.

    ``consensus.parquet`` (written by ``caltennis evaluate``) holds, per grid frame, the MLE
    consensus of every view linked to one person; the pelvis drawn is the mean of its
    ``left_hip`` and ``right_hip`` joints, the evaluation's pelvis (``docs/evaluation.md``).
    Returns ``{}`` when the folder has no such file (an evaluation made before it existed).
    """
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    path = Path(eval_dir) / "consensus.parquet"
    if not path.is_file():
        return {}
    table = pq.read_table(path, columns=["model", "session_id", "person", "time_s", "joint_names", "joints"])
    table = table.filter(pc.equal(table["session_id"], session_id))
    out: dict[str, Any] = {}
    if table.num_rows == 0:
        return out
    models = table["model"].to_numpy(zero_copy_only=False).astype(str)
    persons = table["person"].to_numpy(zero_copy_only=False).astype(str)
    names = table["joint_names"].to_numpy(zero_copy_only=False).astype(str)
    times = np.asarray(table["time_s"].to_numpy(), np.float64)
    flat = table["joints"].combine_chunks()
    lengths = np.diff(np.asarray(flat.offsets))
    values = np.asarray(flat.values.to_numpy(), np.float64)
    starts = np.asarray(flat.offsets)[:-1]
    xy = np.full((len(times), 2), np.nan)
    for jn in np.unique(names):
        order = jn.split(",")
        if "left_hip" not in order or "right_hip" not in order:
            raise FormatError(
                f"{path}: the consensus joints ({jn}) have no left_hip/right_hip; re-run `caltennis evaluate`"
            )
        rows = np.flatnonzero(names == jn)
        if np.any(lengths[rows] != 3 * len(order)):
            raise FormatError(
                f"{path}: consensus rows whose joint values do not match their {len(order)} joint "
                "names; re-run `caltennis evaluate`"
            )
        hip = [starts[rows, None] + 3 * order.index(h) + np.arange(2) for h in ("left_hip", "right_hip")]
        xy[rows] = 0.5 * (values[hip[0]] + values[hip[1]])
    ok = np.isfinite(xy).all(axis=1)
    for model in dict.fromkeys(models):
        rows = np.flatnonzero(ok & (models == model))
        uniq, inverse = np.unique(persons[rows], return_inverse=True)
        for k, person in enumerate(uniq):
            sel = rows[inverse == k]
            sel = sel[np.argsort(times[sel], kind="stable")]
            keep = sel[_decimate(times[sel], rate_hz)]
            out.setdefault(str(model), {})[str(person)] = _track(times[keep], xy[keep, 0], xy[keep, 1])
    return out
