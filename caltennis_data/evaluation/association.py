"""Which track in view a is which track in view b: robust assignment on court-plane trajectories.

Each model numbers people per video on its own, switches ids, and breaks tracks. We therefore
match per **time window** (default 1 s) rather than per track: in each window, the cost of a
(track_a, track_b) pair is the median court-plane (X, Y) pelvis distance over the window's frames
where both are present; the Hungarian algorithm (``scipy.optimize.linear_sum_assignment``) picks
the cheapest one-to-one matching, and pairs above ``max_dist_m`` stay unmatched. Then, frame by
frame, a matched pair farther apart than ``max_dist_m`` is dropped (an id switch inside a window).
An id switch or a new track id costs at most the window it happens in.

The gate is generous on purpose (3 m): monocular models disagree by 1-3 m in depth (paper,
Section 5), while two tennis players are rarely closer than that. Everything matched and
everything left over is reported (:class:`Association`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from caltennis_data.evaluation.align import ViewTracks

__all__ = ["AssociationParams", "Association", "associate"]


@dataclass(frozen=True)
class AssociationParams:
    """Parameters of :func:`associate`.

    Attributes:
        window_s: Length of a matching window (s).
        max_dist_m: Gate on the court-plane pelvis distance (m).
        min_overlap: Fraction of a window two tracks must share to be compared.
    """

    window_s: float = 1.0
    max_dist_m: float = 3.0
    min_overlap: float = 0.25

    def __post_init__(self) -> None:
        if not (self.window_s > 0 and self.max_dist_m > 0 and 0 < self.min_overlap <= 1):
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


def _pelvis_xy(view: ViewTracks, times: np.ndarray) -> dict[int, np.ndarray]:
    out = {}
    for tid, tr in view.tracks.items():
        j, ok = tr.select_joints([0]).at(times, max_gap_s=view.max_gap_s)
        xy = j[:, 0, :2]
        xy[~ok] = np.nan
        out[tid] = xy
    return out


def associate(view_a: ViewTracks, view_b: ViewTracks, times: np.ndarray,
              params: AssociationParams = AssociationParams()) -> Association:
    """Match persons of two views on the grid ``times`` (see module docstring).

    Returns:
        An :class:`Association` whose runs hold, per matched (track_a, track_b), the grid frame
        indices where both are present and within the gate.
    """
    from scipy.optimize import linear_sum_assignment

    times = np.asarray(times, float)
    T = times.size
    pa, pb = _pelvis_xy(view_a, times), _pelvis_xy(view_b, times)
    ids_a, ids_b = sorted(pa), sorted(pb)
    cover = ((times >= view_a.span_s[0] - 1e-9) & (times <= view_a.span_s[1] + 1e-9)
             & (times >= view_b.span_s[0] - 1e-9) & (times <= view_b.span_s[1] + 1e-9))
    present_a = np.stack([np.isfinite(pa[t][:, 0]) for t in ids_a]) if ids_a else np.zeros((0, T), bool)
    present_b = np.stack([np.isfinite(pb[t][:, 0]) for t in ids_b]) if ids_b else np.zeros((0, T), bool)
    n_a, n_b = present_a.sum(axis=0), present_b.sum(axis=0)
    matched = np.zeros((len(ids_a), T), dtype=bool)
    partner = np.full((len(ids_a), T), -1, dtype=np.int64)
    if ids_a and ids_b and T:
        dt = np.median(np.diff(times)) if T > 1 else 1.0
        w = max(1, int(round(params.window_s / dt)))
        dist = np.full((len(ids_a), len(ids_b), T), np.nan)
        for i, ta in enumerate(ids_a):
            for k, tb in enumerate(ids_b):
                dist[i, k] = np.linalg.norm(pa[ta] - pb[tb], axis=1)
        for s in range(0, T, w):
            e = min(T, s + w)
            if not cover[s:e].any():
                continue
            block = dist[:, :, s:e]
            both = np.isfinite(block)
            enough = both.sum(axis=2) >= max(1, int(np.ceil(params.min_overlap * (e - s))))
            with warnings.catch_warnings():  # all-NaN slices (pairs never together) are expected
                warnings.simplefilter("ignore", RuntimeWarning)
                cost = np.nanmedian(block, axis=2)
            ok = enough & (cost <= params.max_dist_m)
            if not ok.any():
                continue
            big = 1e6
            rows, cols = linear_sum_assignment(np.where(ok, cost, big))
            for i, k in zip(rows, cols):
                if not ok[i, k]:
                    continue
                frame_ok = np.isfinite(block[i, k]) & (block[i, k] <= params.max_dist_m) & cover[s:e]
                matched[i, s:e] |= frame_ok
                partner[i, s:e] = np.where(frame_ok, k, partner[i, s:e])
    assoc = Association(pair=(view_a.camera_id, view_b.camera_id))
    for i, ta in enumerate(ids_a):
        for k, tb in enumerate(ids_b):
            idx = np.flatnonzero(partner[i] == k)
            if idx.size:
                d = np.linalg.norm(pa[ta][idx] - pb[tb][idx], axis=1)
                assoc.runs.append((ta, tb, idx))
                assoc.matched_tracks.append({"track_a": ta, "track_b": tb, "n_frames": int(idx.size),
                                             "median_dist_m": float(np.median(d))})
    m = matched.sum(axis=0)
    both_have = cover & (n_a > 0) & (n_b > 0)
    assoc.counts = {
        "grid_frames": int(T),
        "no_overlap": int(np.sum(~cover)),
        "missing_predictions": int(np.sum(cover & ((n_a == 0) | (n_b == 0)))),
        "unmatched_person": int(np.sum(np.where(both_have, np.maximum(n_a, n_b) - m, 0))),
        "matched": int(m.sum()),
    }
    return assoc
