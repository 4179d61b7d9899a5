"""Evaluation of the synth helper's synthetic predictions, against the synthetic truth.

The truth sidecar's cameras and clock offsets stand in for calibration and sync (tests only).
For every distance metric we compare the cross-view consistency value with the true error of
the same predictions, and check the lower bound the paper relies on: half the cross-view
disagreement does not exceed the mean true error (triangle inequality, frame by frame).
"""

from __future__ import annotations

import numpy as np
import pytest

from caltennis_data.evaluation import evaluate_session
from caltennis_data.evaluation import metrics as M
from caltennis_data.evaluation.align import prepare_view
from caltennis_data.predictions import load_prediction_dir
from caltennis_data.synth import load_truth


def _inputs(recording, truth_dir, pred_dir):
    truth = load_truth(truth_dir)
    preds = {cam: p for (sid, cam), p in load_prediction_dir(pred_dir).items()}
    cams = {c: truth.camera(c) for c in truth.camera_ids}
    offsets = {c: truth.offset_s(c) for c in truth.camera_ids}
    drift = {c: float(cams[c].extra.get("drift_ppm", 0.0) or 0.0) for c in cams}
    pts = {c: truth.frames(c)["pts_s"] for c in truth.camera_ids}
    return truth, preds, cams, offsets, drift, pts


def _true_vs_consistency(result, truth, preds, cams, offsets, drift, pts):
    """Per metric: (consistency values, true errors of view a, of view b) on the scored frames."""
    fns = {"translation_m": M.translation_error, "pose_m": M.pose_error, "mpjpe_m": M.mpjpe,
           "foot_height_m": M.foot_height_disagreement}
    views = {c: prepare_view(p, cams[c], offsets[c], drift_ppm=drift[c], video_pts_s=pts[c]) for c, p in preds.items()}
    acc = {k: ([], [], []) for k in fns}
    for ch in result.chunks:
        ca, cb = str(ch["camera_a"][0]), str(ch["camera_b"][0])
        t = ch["time_s"]
        ja = views[ca].tracks[int(ch["track_a"][0])].at(t, max_gap_s=views[ca].max_gap_s)[0]
        jb = views[cb].tracks[int(ch["track_b"][0])].at(t, max_gap_s=views[cb].max_gap_s)[0]
        tj = truth.joints_at(t)  # (P, N, 24, 3)
        # the true person of each frame: the player nearest to view a's pelvis (ids may switch)
        d = np.linalg.norm(tj[:, :, 0, :2] - ja[None, :, 0, :2], axis=-1)
        who = np.argmin(np.where(np.isfinite(d), d, np.inf), axis=0)
        tr = tj[who, np.arange(len(t))]
        for k, f in fns.items():
            c, ea, eb = ch[k], f(ja, tr), f(jb, tr)
            ok = np.isfinite(c) & np.isfinite(ea) & np.isfinite(eb)
            acc[k][0].append(c[ok])
            acc[k][1].append(ea[ok])
            acc[k][2].append(eb[ok])
    return {k: tuple(np.concatenate(v) for v in vals) for k, vals in acc.items()}


def test_perfect_synthetic_predictions(small_recording, small_predictions):
    rec, truth_dir = small_recording
    truth, preds, cams, offsets, drift, pts = _inputs(rec, truth_dir, small_predictions("perfect"))
    r = evaluate_session(preds, cams, offsets, pts, drift_ppm=drift)
    assert r.n_rows > 100
    cmp = _true_vs_consistency(r, truth, preds, cams, offsets, drift, pts)
    for k, (c, ea, eb) in cmp.items():
        # the views are the truth; what is left is the linear-interpolation floor of 60 Hz samples
        # taken at different instants by each camera (0 exactly where the clocks are in phase)
        assert np.median(c) < 0.005, (k, np.median(c))
        assert np.all(c / 2 <= (ea + eb) / 2 + 1e-9), k
    ex = r.summary()["models"]["synthetic"]["excluded"]
    assert ex["unmatched_person"] <= 0.02 * ex["matched"]


def test_realistic_synthetic_predictions_lower_bound(small_recording, small_predictions):
    rec, truth_dir = small_recording
    truth, preds, cams, offsets, drift, pts = _inputs(rec, truth_dir, small_predictions("realistic"))
    r = evaluate_session(preds, cams, offsets, pts, drift_ppm=drift)
    assert r.n_rows > 100
    cmp = _true_vs_consistency(r, truth, preds, cams, offsets, drift, pts)
    for k, (c, ea, eb) in cmp.items():
        # frame by frame (triangle inequality) and therefore on the means
        assert np.all(c / 2 <= (ea + eb) / 2 + 1e-9), k
        assert c.mean() / 2 <= (ea.mean() + eb.mean()) / 2, k
        assert c.mean() > 0.001, k  # the realistic profile really disagrees
    # depth dominates: translation disagreement well above pose disagreement
    assert cmp["translation_m"][0].mean() > 2 * cmp["pose_m"][0].mean()
    s = r.summary()["models"]["synthetic"]
    assert s["excluded"]["missing_predictions"] + s["excluded"]["unmatched_person"] > 0  # missing frames, breaks
    assert len(r.exclusions) == len(cams) * (len(cams) - 1) // 2  # every camera pair scored
