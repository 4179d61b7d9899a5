"""Pose-based offset of a camera pair: minimise the cross-view disagreement of lifted poses.

This is the paper's method (Temporal synchronization, Sec. 4): each view's pose track is lifted to
the court frame and linearly interpolated (:class:`~caltennis_data.predictions.interpolate.PoseTrack`),
and the pair offset ``d = offset_b - offset_a`` is the one minimising

    J(d) = median over confident frames t of camera a and stable joints j of
           || A_j(t) - B_j(t - d) ||            (metres, court frame)

(by default on the joints relative to each view's centroid plus the centred centroid motion, see
``mode`` of :func:`pose_pair_offset`: monocular depth errors move a whole body along the camera
ray, which the configuration term does not see)
searched coarse to fine: a grid at the frame step over the whole range (default [-1, 1] s), a
1 ms grid around the coarse minimum, then the vertex of the parabola through the best 1 ms point
and its neighbours. Stable joints (pelvis, hips, shoulders) move slowly compared with the racket
arm and are the best-estimated joints of every model; the median ignores frames where a model fails.

People: each view may hold several tracks (players, track breaks). Tracks of ``a`` and ``b`` are
associated when their stable joints come within ``assoc_max_m`` of each other at the best coarse
offset, and the objective pools all associated pairs.

The result depends on the model whose poses are used: a model's own poses let it absorb timing
error into a better score (see ``docs/sync.md``, "bias"); evaluation syncs with a model-independent
source by default.
"""

from __future__ import annotations

import logging
from typing import Sequence

import numpy as np

from caltennis_data.errors import SyncError
from caltennis_data.predictions.interpolate import PoseTrack
from caltennis_data.sync.estimate import PairEstimate, curve_quality, parabolic_vertex

__all__ = ["STABLE_JOINTS", "SYNC_MAX_GAP_S", "pose_pair_offset", "pose_objective", "brute_force_offset"]

log = logging.getLogger(__name__)

#: Joint indices used by the objective: pelvis, left/right hip, left/right shoulder (the same
#: indices in smpl24, smplx22 and smplx55, see :mod:`caltennis_data.predictions.joints`).
STABLE_JOINTS: tuple[int, ...] = (0, 1, 2, 16, 17)
#: Largest spacing between two pose samples that sync interpolates across (s): bridges a few
#: dropped frames at 60 or 30 fps, never a stretch where the model lost the person.
SYNC_MAX_GAP_S = 0.1


#: Query-grid step as a fraction of the frame interval (1 / golden ratio: equidistributed phases).
_PHASE_STEP = 0.6180339887498949


class _Lerp:
    """Lean linear interpolation of one track for the many evaluations of the objective.

    Same rule as :meth:`PoseTrack.at` (no interpolation across gaps > max_gap_s or track breaks,
    nothing outside the track), with the per-interval quantities precomputed once.
    """

    def __init__(self, track: PoseTrack, max_gap_s: float | None, min_conf: float):
        from caltennis_data.predictions.interpolate import default_max_gap_s

        self.t = track.times_s
        self.j = track.joints
        n = len(track)
        gap = default_max_gap_s(self.t) if max_gap_s is None else float(max_gap_s)
        if n >= 2:
            dt = np.diff(self.t)
            self.ok = (dt <= gap + 1e-9) & (track.segments[1:] == track.segments[:-1])
            self.inv_dt = 1.0 / np.where(dt > 0, dt, 1.0)
            self.dj = np.diff(self.j, axis=0)
            if track.conf is not None:
                bad = np.minimum(track.conf[:-1], track.conf[1:]) < min_conf  # (n-1, J)
                self.j0 = np.where(bad[..., None], np.nan, self.j[:-1])
            else:
                self.j0 = self.j[:-1]
        self.n = n

    def at(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joints (M, J, 3) of the valid queries, index of the valid queries)."""
        if self.n < 2:
            return np.zeros((0,) + self.j.shape[1:]), np.zeros(0, dtype=np.int64)
        i = np.searchsorted(self.t, q, side="right") - 1
        inside = (i >= 0) & (i < self.n - 1)
        ic = np.clip(i, 0, self.n - 2)
        v = np.flatnonzero(inside & self.ok[ic])
        iv = ic[v]
        w = ((q[v] - self.t[iv]) * self.inv_dt[iv])[:, None, None]
        return self.j0[iv] + w * self.dj[iv], v


class _Pairs:
    """Pre-extracted query samples of camera a's tracks, paired with b's tracks."""

    def __init__(
        self,
        tracks_a: Sequence[PoseTrack],
        tracks_b: Sequence[PoseTrack],
        pairs: list[tuple[int, int]],
        min_conf: float,
        max_frames: int | None,
        window: tuple[float, float] | None,
        max_gap_s: float | None,
        center: bool = True,
        mode: str = "combined",
    ):
        # Query times: a grid whose step is an irrational fraction of camera a's frame interval,
        # and *both* views are interpolated there. Querying b only, at a's frame times, makes the
        # interpolation noise depend on the sub-frame phase between the cameras (averaging two
        # noisy samples halves their variance mid-way), which puts false minima half a frame away
        # from the truth; on this grid every offset sees the same mix of phases.
        self.items = []
        grids = []
        for i, _ in pairs:
            ta = tracks_a[i]
            if len(ta) < 2:
                grids.append(np.zeros(0))
                continue
            h = ta.median_dt_s() * _PHASE_STEP
            lo, hi = ta.span_s
            if window is not None:
                lo, hi = max(lo, window[0]), min(hi, window[1])
            grids.append(lo + h * np.arange(max(0, int(np.floor((hi - lo) / h)))) if hi > lo else np.zeros(0))
        total = sum(len(g) for g in grids)
        stride = 1 if not max_frames or total <= max_frames else int(np.ceil(total / max_frames))
        lerps_b: dict[int, _Lerp] = {}
        for (i, k), q in zip(pairs, grids):
            q = q[::stride]
            ja, v = _Lerp(tracks_a[i], max_gap_s, min_conf).at(q)
            keep = np.isfinite(ja).any(axis=(1, 2))
            if k not in lerps_b:
                lerps_b[k] = _Lerp(tracks_b[k], max_gap_s, min_conf)
            self.items.append((q[v][keep], ja[keep], lerps_b[k]))
        self.min_conf = min_conf
        self.max_gap_s = max_gap_s
        self.center = center
        self.mode = mode

    def distances(self, d: float) -> np.ndarray:
        """All finite per-(frame, joint) distances (m) at offset d."""
        out = []
        for t, ja, lerp in self.items:
            jb, v = lerp.at(t - d)
            if v.size == 0:
                continue
            diff = ja[v] - jb
            if self.mode == "absolute":
                if self.center:
                    flat = diff.reshape(-1, 3)
                    fin = flat[np.isfinite(flat[:, 0])]
                    diff = diff - (np.median(fin, axis=0) if fin.size else 0.0)
                dist = np.sqrt(np.einsum("njc,njc->nj", diff, diff))
            else:
                # body configuration: each view's joints relative to their own centroid, which no
                # translation (depth) error touches; plus the centroid's motion (centred) as one
                # extra term per frame
                fin = np.isfinite(diff[..., 0])
                cnt = fin.sum(axis=1)
                with np.errstate(invalid="ignore", divide="ignore"):
                    cen = np.where(fin[..., None], diff, 0.0).sum(axis=1) / cnt[:, None]  # (n, 3) centroid
                rel = diff - cen[:, None, :]
                dist_rel = np.sqrt(np.einsum("njc,njc->nj", rel, rel))
                if self.mode == "relative":
                    dist = dist_rel
                else:
                    fc = cen[cnt > 0]
                    ct = cen - (np.median(fc, axis=0) if fc.size else 0.0) if self.center else cen
                    dist = np.concatenate([dist_rel, np.sqrt(np.sum(ct * ct, axis=1))[:, None]], axis=1)
            out.append(dist[np.isfinite(dist)])
        return np.concatenate(out) if out else np.zeros(0)

    def objective(self, d: float, min_samples: int) -> tuple[float, int]:
        dist = self.distances(d)
        if dist.size < min_samples:
            return float("nan"), int(dist.size)
        return float(np.median(dist)), int(dist.size)


def _refine(lags: np.ndarray, values: np.ndarray, j: int, halfwidth: int) -> float:
    """Sub-step minimum near index ``j``: the parabola through the 3 points around it
    (``halfwidth = 1``), or a least-squares parabola through ``2 * halfwidth + 1`` points, which
    averages the noise of a median objective on a 1 ms grid. Falls back to ``lags[j]``."""
    lo, hi = max(0, j - halfwidth), min(len(values), j + halfwidth + 1)
    x, y = lags[lo:hi], values[lo:hi]
    ok = np.isfinite(y)
    if halfwidth <= 1 or ok.sum() < 5:
        if 0 < j < len(values) - 1 and np.isfinite(values[j - 1 : j + 2]).all():
            return parabolic_vertex(lags[j - 1 : j + 2], values[j - 1 : j + 2])
        return float(lags[j])
    xc = x[ok] - lags[j]
    c2, c1, _ = np.polyfit(xc, y[ok], 2)
    if c2 <= 0:
        return float(lags[j])
    v = -c1 / (2 * c2)
    return float(lags[j] + np.clip(v, xc.min(), xc.max()))


def _associate(tracks_a, tracks_b, lags, min_conf, assoc_max_m, max_gap_s, min_samples):
    """Track pairs (i, k) that show the same person.

    ``D[i, k]`` is the smallest (over the coarse lags) median distance between track i of a and
    track k of b. A pair is kept when ``D[i, k] <= assoc_max_m`` and it is within 1.5x of the best
    partner of both tracks (monocular depth errors put the same person metres apart in two views,
    but still closer than the other player).
    """
    D = np.full((len(tracks_a), len(tracks_b)), np.inf)
    for i, ta in enumerate(tracks_a):
        for k, tb in enumerate(tracks_b):
            p = _Pairs([ta], [tb], [(0, 0)], min_conf, 600, None, max_gap_s, center=False, mode="absolute")
            vals = [p.objective(d, max(10, min_samples // 10))[0] for d in lags]
            vals = [v for v in vals if np.isfinite(v)]
            if vals:
                D[i, k] = min(vals)
    pairs = []
    for i in range(D.shape[0]):
        for k in range(D.shape[1]):
            d = D[i, k]
            if d <= assoc_max_m and d <= 1.5 * D[i].min() + 0.1 and d <= 1.5 * D[:, k].min() + 0.1:
                pairs.append((i, k))
    return pairs


def pose_objective(
    tracks_a: Sequence[PoseTrack],
    tracks_b: Sequence[PoseTrack],
    lags_s: np.ndarray,
    *,
    pairs: list[tuple[int, int]] | None = None,
    min_conf: float = 0.5,
    max_gap_s: float | None = SYNC_MAX_GAP_S,
    min_samples: int = 50,
    max_frames: int | None = None,
    center: bool = True,
) -> np.ndarray:
    """The objective J(d) (m) at each candidate offset in ``lags_s``; NaN where too few samples.

    Args:
        tracks_a, tracks_b: court-frame tracks (stable joints only) on each camera's PTS.
        lags_s: (L,) candidate offsets ``d = offset_b - offset_a``.
        pairs: associated (index in a, index in b); None = every combination.
        min_conf: joints below this confidence are ignored.
        max_gap_s: passed to :meth:`PoseTrack.at`.
        min_samples: fewest (frame, joint) distances for a finite value.
        max_frames: subsample camera a's frames to at most this many (None = all).
        center: subtract the median displacement between the views first (see pose_pair_offset).
    """
    if pairs is None:
        pairs = [(i, k) for i in range(len(tracks_a)) for k in range(len(tracks_b))]
    p = _Pairs(tracks_a, tracks_b, pairs, min_conf, max_frames, None, max_gap_s, center)
    return np.array([p.objective(float(d), min_samples)[0] for d in np.asarray(lags_s, float)])


def pose_pair_offset(
    tracks_a: Sequence[PoseTrack],
    tracks_b: Sequence[PoseTrack],
    *,
    a: str = "a",
    b: str = "b",
    search_s: tuple[float, float] = (-1.0, 1.0),
    coarse_step_s: float | None = None,
    fine_step_s: float = 0.001,
    min_conf: float = 0.5,
    max_gap_s: float | None = SYNC_MAX_GAP_S,
    min_samples: int = 50,
    coarse_max_frames: int | None = 2500,
    fine_max_frames: int | None = 6000,
    max_frames: int | None = 30000,
    assoc_max_m: float = 4.0,
    window: tuple[float, float] | None = None,
    center: bool = True,
    mode: str = "combined",
    refine_halfwidth: int = 3,
    warn: bool = True,
) -> PairEstimate:
    """Offset ``offset_b - offset_a`` of a camera pair from its lifted pose tracks.

    Args:
        tracks_a, tracks_b: per-person tracks in the **court frame** with the stable joints
            (see :data:`STABLE_JOINTS`), times = each camera's per-frame PTS (s).
        a, b: camera ids (for messages and the result).
        search_s: (low, high) range of candidate offsets, seconds.
        coarse_step_s: coarse grid step; None = the median frame interval of camera a.
        fine_step_s: fine grid step (default 1 ms); the fine grid spans +-(half a coarse step + 3 ms).
        min_conf: per-joint confidence threshold.
        max_gap_s: largest sample spacing interpolated across (None = PoseTrack default of
            2.5 median frame intervals).
        min_samples: fewest (frame, joint) distances for a candidate to count.
        coarse_max_frames: subsample camera a to this many frames on the coarse grid.
        fine_max_frames: ... and to this many on the 1 ms grid.
        max_frames: ... and to this many (evenly spaced) for the final +-refine_halfwidth points
            (None = every frame; 30000 = every frame of a 4-minute 2-player 60 Hz pair).
        assoc_max_m: tracks of a and b whose objective never drops below this are different people.
        window: only use camera a's frames with PTS in [start, end) (drift windows).
        center: subtract, at each candidate offset, the median displacement between the two views
            before taking distances. Monocular models misjudge depth by a roughly constant amount
            per view; without centering that constant bias pulls the minimum by milliseconds.
        mode: ``"combined"`` (default): per frame, the distances of the joints relative to each
            view's own centroid (body configuration: immune to depth/translation errors, sharp
            during strokes) plus the centred centroid displacement as one more term;
            ``"relative"``: configuration only; ``"absolute"``: joint positions (the paper's
            objective; slowly varying depth errors bias it by tens of ms on short clips).
        warn: log curve warnings (False for the many narrow drift windows; they stay in the result).
        refine_halfwidth: the sub-millisecond step fits a parabola through the 1 ms points within
            this many steps of the best (1 = the classic 3-point vertex).

    Returns:
        A :class:`PairEstimate` with method ``"poses"``; ``offset_s`` NaN and confidence 0, with
        the reason in ``warnings``, when the views share too few confident frames.
    """
    lo, hi = float(search_s[0]), float(search_s[1])
    if not hi > lo:
        raise ValueError(f"search_s must be (low, high) with low < high, got {search_s}")
    nonempty_a = [t for t in tracks_a if len(t) >= 2]
    nonempty_b = [t for t in tracks_b if len(t) >= 2]
    if not nonempty_a or not nonempty_b:
        return _no_offset(a, b, f"no pose track with >= 2 frames in camera {a if not nonempty_a else b}")
    if coarse_step_s is None:
        coarse_step_s = float(np.nanmedian([t.median_dt_s() for t in nonempty_a]))
    if not coarse_step_s > 0:
        raise ValueError(f"coarse_step_s must be positive, got {coarse_step_s}")
    lags = np.arange(lo, hi + 0.5 * coarse_step_s, coarse_step_s)
    lags = lags[lags <= hi + 1e-12]
    span = f"[{lo:+.2f}, {hi:+.2f}] s"

    # always associate: two views may show different people (each camera covers one half)
    assoc_lags = lags[:: max(1, int(round(0.1 / coarse_step_s)))]
    pairs = _associate(nonempty_a, nonempty_b, assoc_lags, min_conf, assoc_max_m, max_gap_s, min_samples)
    if not pairs:
        why = (
            f"no person in camera {a} matches one in camera {b} within {assoc_max_m} m at any "
            f"offset in {span}: the views share no time window or see different people"
        )
        return _no_offset(a, b, why)

    def sampled(frames: int | None) -> _Pairs:
        return _Pairs(nonempty_a, nonempty_b, pairs, min_conf, frames, window, max_gap_s, center, mode)

    # the subsampled grids see fewer of camera a's frames; scale the sample threshold accordingly
    n_full = max(1, sum(len(nonempty_a[i]) for i, _ in pairs))
    curve = _curve(sampled(coarse_max_frames), lags, _scaled_min_samples(min_samples, coarse_max_frames, n_full))
    if not np.isfinite(curve).any():
        why = (
            f"cameras {a} and {b} share fewer than {min_samples} confident frames at every offset in "
            f"{span} (no common time window, or pose tracks with large gaps)"
        )
        return _no_offset(a, b, why, lags, curve)
    quality = curve_quality(lags, curve, exclude_s=max(3 * coarse_step_s, 0.05), what=f"pose {a}-{b}")
    i0 = int(np.nanargmin(curve))
    d0 = float(lags[i0])
    if i0 == 0 or i0 == len(lags) - 1:
        why = (
            f"pose {a}-{b}: the best offset {1000 * d0:+.0f} ms is at the edge of the search range "
            f"[{1000 * lo:+.0f}, {1000 * hi:+.0f}] ms: the true offset is probably outside it (widen the range)"
        )
        return _no_offset(a, b, why, lags, curve)

    # 1 ms grid over +-1.5 coarse steps on (at most) fine_max_frames frames, then every frame on
    # the +-refine_halfwidth points around its best, which the parabola is fitted to
    mid, full = sampled(fine_max_frames), sampled(max_frames)
    n_fine = int(np.ceil((0.5 * coarse_step_s + 0.003) / fine_step_s))  # the coarse best is within half a step
    fine_lags = d0 + fine_step_s * np.arange(-n_fine, n_fine + 1)
    fine = _curve(mid, fine_lags, _scaled_min_samples(min_samples, fine_max_frames, n_full))
    est = None
    if np.isfinite(fine).any():
        est = _refined_minimum(full, fine_lags[int(np.nanargmin(fine))], fine_step_s, refine_halfwidth, min_samples)
    if est is None:
        near = f"cameras {a} and {b}: fewer than {min_samples} confident frames near the coarse offset"
        return _no_offset(a, b, near, lags, curve)
    _, n = full.objective(est, 1)
    warnings = quality.warnings
    for w in warnings:
        log.log(logging.WARNING if warn else logging.DEBUG, w)
    ta = np.concatenate([nonempty_a[i].times_s for i, _ in pairs])
    win = window if window is not None else (float(ta.min()), float(ta.max()))
    return PairEstimate(
        a,
        b,
        float(est),
        quality.confidence,
        "poses",
        n_samples=n,
        lags_s=lags,
        curve=curve,
        fine_lags_s=fine_lags,
        fine_curve=fine,
        warnings=warnings,
        window_s=win,
    )


def _no_offset(a: str, b: str, why: str, lags: np.ndarray | None = None, curve: np.ndarray | None = None):
    """The :class:`PairEstimate` of a pair without an offset: NaN, confidence 0, ``why`` as its warning."""
    curves = {} if lags is None else {"lags_s": lags, "curve": curve}
    return PairEstimate(a, b, float("nan"), 0.0, "poses", warnings=(why,), **curves)


def _curve(pairs: _Pairs, lags: np.ndarray, min_samples: int) -> np.ndarray:
    """The objective at each of ``lags`` (NaN where fewer than ``min_samples`` distances)."""
    return np.array([pairs.objective(float(d), min_samples)[0] for d in lags])


def _scaled_min_samples(min_samples: int, max_frames: int | None, n_frames: int) -> int:
    """``min_samples`` scaled to a grid that sees at most ``max_frames`` of ``n_frames`` frames (at least 10)."""
    return min(min_samples, max(10, min_samples * max_frames // n_frames)) if max_frames else min_samples


def _refined_minimum(
    full: _Pairs, centre: float, step_s: float, refine_halfwidth: int, min_samples: int
) -> float | None:
    """Sub-step minimum on every frame: the +-refine_halfwidth grid points around ``centre`` (re-centred
    once when the best is at its edge), then :func:`_refine`; None when no point has enough samples."""
    hw = max(1, refine_halfwidth)
    ref_lags = centre + step_s * np.arange(-hw, hw + 1)
    ref_vals = _curve(full, ref_lags, min_samples)
    if not np.isfinite(ref_vals).any():
        return None
    k = int(np.nanargmin(ref_vals))
    if k in (0, len(ref_vals) - 1):  # the subsampled grid was off: re-centre once on all frames
        ref_lags = ref_lags[k] + step_s * np.arange(-hw, hw + 1)
        ref_vals = _curve(full, ref_lags, min_samples)
        k = int(np.nanargmin(ref_vals))
    return _refine(ref_lags, ref_vals, k, refine_halfwidth)


def brute_force_offset(
    tracks_a: Sequence[PoseTrack],
    tracks_b: Sequence[PoseTrack],
    *,
    search_s: tuple[float, float] = (-1.0, 1.0),
    step_s: float = 0.001,
    min_conf: float = 0.5,
    max_gap_s: float | None = SYNC_MAX_GAP_S,
    min_samples: int = 50,
    center: bool = True,
) -> tuple[float, np.ndarray, np.ndarray]:
    """Reference implementation: the objective on a full 1 ms grid, every frame; (best, lags, curve).

    Used by tests and ``benchmarks/bench_sync.py`` as the baseline of :func:`pose_pair_offset`.
    """
    lags = np.arange(search_s[0], search_s[1] + 0.5 * step_s, step_s)
    curve = pose_objective(
        tracks_a, tracks_b, lags, min_conf=min_conf, max_gap_s=max_gap_s, min_samples=min_samples, center=center
    )
    if not np.isfinite(curve).any():
        raise SyncError("brute force: no candidate offset has enough shared samples")
    return float(lags[int(np.nanargmin(curve))]), lags, curve
