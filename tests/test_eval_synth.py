"""Evaluation of the synth helper's synthetic predictions, against the synthetic truth.

The truth sidecar's cameras and clock offsets stand in for calibration and sync (tests only).
For every distance metric we compare the cross-view consistency value with the true error of
the same predictions, and check the lower bound the paper relies on: half the cross-view
disagreement does not exceed the mean true error (triangle inequality, frame by frame).
"""

from __future__ import annotations

from caltennis_data.evaluation import evaluate_session
from caltennis_data.evaluation.align import prepare_view
from caltennis_data.predictions import load_prediction_dir
from caltennis_data.synth import load_truth
from caltennis_data.testing.evaluation import consistency_vs_truth


def _inputs(recording, truth_dir, pred_dir):
    truth = load_truth(truth_dir)
    preds = {cam: p for (sid, cam), p in load_prediction_dir(pred_dir).items()}
    cams = {c: truth.camera(c) for c in truth.camera_ids}
    offsets = {c: truth.offset_s(c) for c in truth.camera_ids}
    drift = {c: cams[c].clock.drift_ppm for c in cams}
    pts = {c: truth.frames(c)["pts_s"] for c in truth.camera_ids}
    return truth, preds, cams, offsets, drift, pts


def _compare(result, truth, preds, cams, offsets, drift, pts):
    views = {c: prepare_view(p, cams[c], offsets[c], drift_ppm=drift[c], video_pts_s=pts[c]) for c, p in preds.items()}
    return consistency_vs_truth(result, views, truth.joints_at, fps=60.0)


def test_perfect_synthetic_predictions(small_recording, small_predictions):
    rec, truth_dir = small_recording
    truth, preds, cams, offsets, drift, pts = _inputs(rec, truth_dir, small_predictions("perfect"))
    r = evaluate_session(preds, cams, offsets, pts, drift_ppm=drift)
    assert r.n_rows > 100
    cmp = _compare(r, truth, preds, cams, offsets, drift, pts)
    for k in ("translation_m", "pose_m", "mpjpe_m", "foot_height_m"):
        # the views are the truth; what is left is the linear-interpolation floor of 60 Hz samples
        # taken at different instants by each camera (0 exactly where the clocks are in phase)
        assert cmp[k]["consistency"] < 0.005, (k, cmp[k])
        assert cmp[k]["frames_bound_holds"] == 1.0, k
    ex = r.summary()["models"]["synthetic"]["excluded"]
    assert ex["unmatched_person"] <= 0.02 * ex["matched"]


def test_realistic_synthetic_predictions_lower_bound(small_recording, small_predictions):
    rec, truth_dir = small_recording
    truth, preds, cams, offsets, drift, pts = _inputs(rec, truth_dir, small_predictions("realistic"))
    r = evaluate_session(preds, cams, offsets, pts, drift_ppm=drift)
    assert r.n_rows > 100
    cmp = _compare(r, truth, preds, cams, offsets, drift, pts)
    for k in ("translation_m", "pose_m", "mpjpe_m", "foot_vel_mps", "foot_height_m"):
        # frame by frame (triangle inequality) and therefore on the means
        assert cmp[k]["frames_bound_holds"] == 1.0, (k, cmp[k])
        assert cmp[k]["bound_holds"], k
        assert cmp[k]["consistency"] > 0.001, k  # the realistic profile really disagrees
    # depth dominates: translation disagreement well above pose disagreement
    assert cmp["translation_m"]["consistency"] > 2 * cmp["pose_m"]["consistency"]
    s = r.summary()["models"]["synthetic"]
    assert s["excluded"]["missing_predictions"] + s["excluded"]["unmatched_person"] > 0  # missing frames, breaks
    assert len(r.exclusions) == len(cams) * (len(cams) - 1) // 2  # every camera pair scored
