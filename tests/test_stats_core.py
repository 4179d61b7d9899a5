"""Pose-space coverage, articulation and failure statistics against known distributions."""

import numpy as np
import pytest

from caltennis_data.stats.articulation import RANGE_OF_MOTION_DEG, articulation, joint_angles
from caltennis_data.stats.failure import (
    analyze_failures,
    consensus_failure_counts,
    cross_validated_auc,
    failure_labels,
    jaccard_matrix,
    roc_auc,
)
from caltennis_data.stats.pose_space import occupancy_metrics, pose_space_metrics
from caltennis_data.stats.reference_poses import REST_OFFSETS, forward_kinematics, uniform_rom_poses


def test_joint_angles_of_a_hand_built_pose():
    R = np.broadcast_to(np.eye(3), (1, 24, 3, 3)).copy()
    c, s = np.cos(np.radians(90)), np.sin(np.radians(90))
    R[0, 4] = [[1, 0, 0], [0, c, -s], [0, s, c]]  # left knee bent 90 deg
    a = joint_angles(forward_kinematics(R))
    assert a["left_knee_flexion"][0] == pytest.approx(90.0, abs=1e-9)
    assert a["right_knee_flexion"][0] == pytest.approx(0.0, abs=1e-6)
    assert a["left_shoulder_elevation"][0] == pytest.approx(0.0, abs=1e-6)
    # Rest ankle angle follows from the rest offsets: shank straight down, foot forward and down.
    foot = REST_OFFSETS[10]
    assert a["left_ankle"][0] == pytest.approx(np.degrees(np.arccos(-foot[2] / np.linalg.norm(foot))), abs=1e-9)


def test_articulation_of_uniform_ranges_is_the_analytic_080():
    # Angles uniform over their full range of motion: the 10th-90th percentile spread is 0.8 x ROM.
    score, per = articulation(uniform_rom_poses(20000, seed=3))
    assert set(per) == set(RANGE_OF_MOTION_DEG)
    for name, row in per.items():
        assert row["score"] == pytest.approx(0.8, abs=0.02), name
    assert score == pytest.approx(0.8, abs=0.01)
    concentrated, _ = articulation(uniform_rom_poses(20000, seed=4, scale=0.25))
    assert concentrated == pytest.approx(0.2, abs=0.01)


@pytest.mark.slow
def test_coverage_orders_uniform_above_concentrated():
    uniform = uniform_rom_poses(15000, seed=5)
    narrow = uniform_rom_poses(15000, seed=6, scale=0.3)
    single, _ = pose_space_metrics({"uniform": uniform}, k=100, seed=0)
    assert single["uniform"].coverage > 0.97 and single["uniform"].uniformity > 0.9
    single_n, _ = pose_space_metrics({"narrow": narrow}, k=100, seed=0)
    assert single_n["narrow"].coverage < 0.5
    both, space = pose_space_metrics({"uniform": uniform, "narrow": narrow}, k=100, seed=0)
    assert both["uniform"].coverage > both["narrow"].coverage
    assert both["uniform"].uniformity > both["narrow"].uniformity
    assert space.k == 100 and int(both["uniform"].occupancy.sum()) == 15000


def test_occupancy_metrics_analytic_values():
    cov, uni, occ = occupancy_metrics(np.array([0, 1, 2, 3] * 10), k=4)
    assert cov == 1.0 and uni == pytest.approx(1.0)
    cov, uni, _ = occupancy_metrics(np.array([0] * 30 + [1] * 10), k=8)
    p = np.array([0.75, 0.25])
    assert cov == 0.25 and uni == pytest.approx(-(p * np.log(p)).sum() / np.log(8))


def test_failure_labels_take_exactly_the_top_30_percent():
    e = np.arange(100.0)[::-1]
    lab = failure_labels(e)
    assert lab.sum() == 30 and lab[:30].all() and not lab[30:].any()
    with pytest.raises(ValueError, match="non-finite"):
        failure_labels(np.array([1.0, np.nan, 2.0]))


def test_auc_equals_the_pairwise_definition():
    rng = np.random.default_rng(0)
    s, y = rng.normal(size=300), rng.random(300) < 0.3
    pos, neg = s[y], s[~y]
    brute = ((pos[:, None] > neg[None]).sum() + 0.5 * (pos[:, None] == neg[None]).sum()) / (len(pos) * len(neg))
    assert roc_auc(s, y) == pytest.approx(brute, rel=1e-12)


def test_jaccard_and_consensus_counts_by_hand():
    a = np.array([1, 1, 0, 0, 0], bool)
    b = np.array([0, 1, 1, 0, 0], bool)
    j = jaccard_matrix({"a": a, "b": b})
    assert j["a"]["b"] == pytest.approx(1 / 3) and j["a"]["a"] == 1.0
    assert consensus_failure_counts({"a": a, "b": b}) == {0: 0.4, 1: 0.4, 2: 0.2}


def _frames(n, seed):
    rng = np.random.default_rng(seed)
    return rng, {
        "depth": rng.uniform(5, 30, n),
        "blur": rng.normal(size=n),
        "motion": rng.normal(size=n),
        "scale": rng.uniform(0.05, 0.3, n),
    }


def test_analysis_recovers_a_planted_depth_driver_and_finds_none_elsewhere():
    n = 2400
    rng, feats = _frames(n, 1)
    errors = {
        "depth_model": 0.05 * feats["depth"] ** 2 + rng.normal(0, 2, n),  # planted
        "noise_model": rng.normal(size=n),
    }  # nothing planted
    fa = analyze_failures(errors, feats, metric="mpjpe_mm", groups=np.arange(n) // 60)
    assert fa.strongest_feature("depth_model") == "depth"
    assert fa.spearman["depth_model"]["depth"] > 0.6
    assert fa.auc["depth_model"] > 0.9
    assert all(abs(r) < 0.1 for r in fa.spearman["noise_model"].values())
    assert abs(fa.auc["noise_model"] - 0.5) < 0.08
    assert sum(fa.consensus.values()) == pytest.approx(1.0)


def test_cross_validated_auc_does_not_depend_on_numpy_global_state():
    # liblinear shuffles coordinates with numpy's global state unless given its own seed; the
    # weights then moved by ~1e-5 between runs of the same inputs.
    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 6))
    y = (X[:, 0] + 0.8 * rng.normal(size=300)) > 0.5
    runs = []
    for global_seed in (1, 2):
        np.random.seed(global_seed)
        runs.append(cross_validated_auc(X, y, seed=0))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_analysis_bad_inputs_are_named():
    rng, feats = _frames(50, 2)
    with pytest.raises(ValueError, match="same frames"):
        analyze_failures({"a": rng.normal(size=50), "b": rng.normal(size=40)}, feats)
    with pytest.raises(ValueError, match="at least 10"):
        analyze_failures({"a": rng.normal(size=5)}, {k: v[:5] for k, v in feats.items()})
    feats["missing_video"] = np.full(50, np.nan)
    fa = analyze_failures({"only": rng.normal(size=50)}, feats)  # a single model still analyses
    assert fa.skipped_features == {"missing_video": "no finite values"}
    assert fa.jaccard == {"only": {"only": 1.0}}
