"""Which track in view a is which track in view b: robust assignment on court-plane trajectories.

Each model numbers people per video on its own, switches ids, and breaks tracks. We therefore
match per **time window** (default 1 s) rather than per track. Monocular models disagree by 1-3 m
in depth (paper, Section 5), far more than two players are apart in doubles, so the cost must not
punish depth error: a model's depth error moves its pelvis *along the camera's viewing ray*, while
the ray itself (the 2D position) is accurate. The cost of a (track_a, track_b) pair in a frame is
therefore the closest-approach distance of the two viewing rays through the two pelvis estimates
(a 2-view triangulation residual), plus ``plane_weight`` times their court-plane (X, Y) distance
to break ties between near-parallel rays. Per window, the median cost over the frames where both
are present enters the Hungarian algorithm (``scipy.optimize.linear_sum_assignment``); pairs whose
median ray distance exceeds ``max_ray_dist_m`` or whose plane distance exceeds ``max_dist_m`` stay
unmatched. Then, frame by frame, a matched pair outside those gates, or not each other's cheapest
candidate, is dropped (an id switch inside
a window). An id switch or a new track id costs at most the window it happens in. Everything
matched and everything left over is reported (:class:`Association`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from caltennis_data.evaluation.align import ViewTracks

__all__ = ["AssociationParams", "Association", "associate", "ray_distance"]


@dataclass(frozen=True)
class AssociationParams:
    """Parameters of :func:`associate`.

    Attributes:
        window_s: Length of a matching window (s).
        max_ray_dist_m: Gate on the closest-approach distance of the two pelvis viewing rays (m).
        max_dist_m: Gate on the court-plane pelvis distance (m): generous, it only stops rays
            that cross far from both estimates.
        plane_weight: Weight of the plane distance in the cost.
        min_overlap: Fraction of a window two tracks must share to be compared.
    """

    window_s: float = 1.0
    max_ray_dist_m: float = 1.0
    max_dist_m: float = 10.0
    plane_weight: float = 0.05
    min_overlap: float = 0.25

    def __post_init__(self) -> None:
        if not (
            self.window_s > 0
            and self.max_dist_m > 0
            and self.max_ray_dist_m > 0
            and self.plane_weight >= 0
            and 0 < self.min_overlap <= 1
        ):
            raise ValueError(f"invalid association parameters {self}")


@dataclass
class Association:
    """Matches of one camera pair on a time grid.

    Attributes:
        pair: (camera a, camera b).
        runs: List of (track_a, track_b, frame indices (n,) int) per matched pair.
        counts: Frame and person-frame counts: ``grid_frames``, ``no_overlap`` (a video does not
            cover the time), ``missing_predictions`` (both cover it, one has nobody),
            ``unmatched_person`` (person-frames present but without a partner), ``matched``
            (person-frames scored).
        matched_tracks: Summary rows ``{"track_a", "track_b", "n_frames", "median_dist_m"}``.
    """

    pair: tuple[str, str]
    runs: list[tuple[int, int, np.ndarray]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    matched_tracks: list[dict] = field(default_factory=list)


def ray_distance(ca: np.ndarray, pa: np.ndarray, cb: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Closest-approach distance of the rays from centres ``ca``/``cb`` (3,) through points (N, 3).

    Where the closest point would lie behind a camera, the distance from the other ray to that
    camera's point is used instead (a ray, not a line). Parallel rays: their separation.
    """
    ua = pa - ca
    ub = pb - cb
    ua = ua / np.linalg.norm(ua, axis=-1, keepdims=True)
    ub = ub / np.linalg.norm(ub, axis=-1, keepdims=True)
    w0 = ca - cb
    b = np.sum(ua * ub, axis=-1)
    d = ua @ w0
    e = ub @ w0
    denom = 1.0 - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(denom > 1e-9, (b * e - d) / denom, 0.0)
        t = np.where(denom > 1e-9, (e - b * d) / denom, e)
    s, t = np.maximum(s, 0.0), np.maximum(t, 0.0)
    return np.linalg.norm(w0 + s[:, None] * ua - t[:, None] * ub, axis=-1)


def _nanmedian_last(x: np.ndarray) -> np.ndarray:
    """Median over the last axis ignoring NaN (NaN where all are NaN); far faster than
    ``np.nanmedian`` on the many small arrays of the window loop."""
    xs = np.sort(x, axis=-1)  # NaN sorts last
    cnt = np.isfinite(x).sum(axis=-1)
    lo = np.clip((cnt - 1) // 2, 0, None)[..., None]
    hi = np.clip(cnt // 2, 0, x.shape[-1] - 1)[..., None]
    med = 0.5 * (np.take_along_axis(xs, lo, -1) + np.take_along_axis(xs, hi, -1))[..., 0]
    return np.where(cnt > 0, med, np.nan)


def _window_pelvis(pelvis_tracks: dict, max_gap_s: float, tw: np.ndarray) -> dict[int, np.ndarray]:
    """Pelvis (n, 3) of the tracks whose span overlaps the window times ``tw``."""
    out = {}
    for tid, tr in pelvis_tracks.items():
        t0, t1 = tr.span_s
        if not (t1 >= tw[0] - 1e-9 and t0 <= tw[-1] + 1e-9):
            continue
        j, ok = tr.at(tw, max_gap_s=max_gap_s)
        if ok.any():
            p = j[:, 0, :]
            p[~ok] = np.nan
            out[tid] = p
    return out


def associate(
    view_a: ViewTracks, view_b: ViewTracks, times: np.ndarray, params: AssociationParams = AssociationParams()
) -> Association:
    """Match persons of two views on the grid ``times`` (see module docstring).

    Works window by window on the tracks present in each window only, so memory stays bounded
    by the window length whatever the session length and the number of (broken) tracks.

    Returns:
        An :class:`Association` whose runs hold, per matched (track_a, track_b), the grid frame
        indices where both are present and within the gates.
    """
    times = np.asarray(times, float)
    T = times.size
    cover = (
        (times >= view_a.span_s[0] - 1e-9)
        & (times <= view_a.span_s[1] + 1e-9)
        & (times >= view_b.span_s[0] - 1e-9)
        & (times <= view_b.span_s[1] + 1e-9)
    )
    n_a = np.zeros(T, np.int64)
    n_b = np.zeros(T, np.int64)
    m = np.zeros(T, np.int64)
    frames: dict[tuple[int, int], list[np.ndarray]] = {}
    plane_d: dict[tuple[int, int], list[np.ndarray]] = {}
    ray_d: dict[tuple[int, int], list[np.ndarray]] = {}
    ca, cb = view_a.camera.centre, view_b.camera.centre
    dt = np.median(np.diff(times)) if T > 1 else 1.0
    w = max(1, int(round(params.window_s / dt)))
    pel_a = {tid: tr.select_joints([0]) for tid, tr in view_a.tracks.items()}  # once, not per window
    pel_b = {tid: tr.select_joints([0]) for tid, tr in view_b.tracks.items()}
    for s in range(0, T, w):
        e = min(T, s + w)
        tw = times[s:e]
        pa, pb = _window_pelvis(pel_a, view_a.max_gap_s, tw), _window_pelvis(pel_b, view_b.max_gap_s, tw)
        for pw, n in ((pa, n_a), (pb, n_b)):
            for p in pw.values():
                n[s:e] += np.isfinite(p[:, 0])
        if not pa or not pb or not cover[s:e].any():
            continue
        for key, frame_ok, plane_k, ray_k in _match_window(pa, pb, ca, cb, cover[s:e], params):
            frames.setdefault(key, []).append(s + np.flatnonzero(frame_ok))
            plane_d.setdefault(key, []).append(plane_k)
            ray_d.setdefault(key, []).append(ray_k)
            m[s:e] += frame_ok
    assoc = Association(pair=(view_a.camera_id, view_b.camera_id))
    for key in sorted(frames):
        idx = np.concatenate(frames[key])
        assoc.runs.append((key[0], key[1], idx))
        assoc.matched_tracks.append(
            {
                "track_a": key[0],
                "track_b": key[1],
                "n_frames": int(idx.size),
                "median_dist_m": float(np.median(np.concatenate(plane_d[key]))),
                "median_ray_dist_m": float(np.median(np.concatenate(ray_d[key]))),
            }
        )
    both_have = cover & (n_a > 0) & (n_b > 0)
    assoc.counts = {
        "grid_frames": int(T),
        "no_overlap": int(np.sum(~cover)),
        "missing_predictions": int(np.sum(cover & ((n_a == 0) | (n_b == 0)))),
        "unmatched_person": int(np.sum(np.where(both_have, np.maximum(n_a, n_b) - m, 0))),
        "matched": int(m.sum()),
    }
    return assoc


def _match_window(
    pa: dict[int, np.ndarray],
    pb: dict[int, np.ndarray],
    ca: np.ndarray,
    cb: np.ndarray,
    cover: np.ndarray,
    params: AssociationParams,
) -> list[tuple[tuple[int, int], np.ndarray, np.ndarray, np.ndarray]]:
    """The tracks matched in one window, from the pelvis positions ``pa``/``pb`` (track -> (n, 3))
    of two cameras at centres ``ca``/``cb``: ``[((track_a, track_b), frames kept (n,) bool,
    plane distances, ray distances of those frames)]``."""
    from scipy.optimize import linear_sum_assignment

    ids_a, ids_b = sorted(pa), sorted(pb)
    plane = np.stack(
        [np.stack([np.linalg.norm(pa[ta][:, :2] - pb[tb][:, :2], axis=1) for tb in ids_b]) for ta in ids_a]
    )  # (na, nb, n)
    ray = np.stack([np.stack([ray_distance(ca, pa[ta], cb, pb[tb]) for tb in ids_b]) for ta in ids_a])
    dist = ray + params.plane_weight * plane
    with warnings.catch_warnings():  # all-NaN slices (pairs never together) are expected
        warnings.simplefilter("ignore", RuntimeWarning)
        gate = (ray <= params.max_ray_dist_m) & (plane <= params.max_dist_m)  # False where NaN
        # per frame, keep a window's match only where the two are each other's best candidate
        # (an id switch inside the window would otherwise pair the wrong persons until it ends)
        inf = np.where(np.isfinite(dist), dist, np.inf)
        gate &= (inf <= inf.min(axis=1, keepdims=True)) & (inf <= inf.min(axis=0, keepdims=True))
        enough = np.isfinite(dist).sum(axis=2) >= max(1, int(np.ceil(params.min_overlap * cover.size)))
        cost = _nanmedian_last(dist)
        ok = enough & (_nanmedian_last(ray) <= params.max_ray_dist_m) & (_nanmedian_last(plane) <= params.max_dist_m)
    if not ok.any():
        return []
    out = []
    rows, cols = linear_sum_assignment(np.where(ok, cost, 1e6))
    for i, k in zip(rows, cols):
        if not ok[i, k]:
            continue
        frame_ok = gate[i, k] & cover
        if frame_ok.any():
            out.append(((ids_a[i], ids_b[k]), frame_ok, plane[i, k][frame_ok], ray[i, k][frame_ok]))
    return out
