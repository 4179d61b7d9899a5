"""Statistics and failure analysis end to end: synthetic session -> pack -> evaluate -> analyze.

The failure drivers are planted in the predictions, so the analysis must find the planted one
(depth) for the planted model and nothing for the control model.
"""

import json

import pytest

from caltennis_data.evaluation import evaluate
from caltennis_data.evaluation.report import write_report
from caltennis_data.stats import analyze_evaluations, dataset_stats, save_dataset_stats
from caltennis_data.stats.scene_features import SCENE_FEATURES
from caltennis_data.testing.sessions import small_session
from caltennis_data.testing.stats import packed_truth_session, planted_depth_predictions

DEPTH_FEATURES = {"depth", "cam_distance", "scale"}


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    base = tmp_path_factory.mktemp("stats-e2e")
    rec, truth = small_session("two_cam", root=base, seconds=20.0, size=(320, 180), seed=11)
    root = packed_truth_session(rec, truth, base / "dataset")
    planted = planted_depth_predictions(
        truth,
        base / "pred-planted",
        model="planted",
        depth_sigma_at_10m=0.15,
        power=2.0,
        seed=1,
        random_magnitude=False,
    )
    control = planted_depth_predictions(
        truth, base / "pred-control", model="control", depth_sigma_at_10m=0.5, power=0.0, seed=2
    )
    res = evaluate(root, [planted, control])
    write_report(res, base / "eval", plots=False)
    analysis = analyze_evaluations([base / "eval"], out_dir=base / "analysis")
    return base, root, planted, analysis


@pytest.mark.slow
def test_analysis_recovers_the_planted_depth_driver(analysed):
    _, _, _, a = analysed
    assert a.models == ["planted", "control"]
    for metric in ("translation", "mpjpe"):
        fa = a.analyses[metric]
        assert fa.strongest_feature("planted") in DEPTH_FEATURES, (metric, fa.spearman["planted"])
        assert abs(fa.spearman["planted"]["depth"]) > 0.3
        assert fa.auc["planted"] > 0.7
        # The control model's noise does not depend on distance: no depth feature explains it.
        assert max(abs(fa.spearman["control"][f]) for f in DEPTH_FEATURES) < 0.15
        assert fa.auc["control"] < 0.6


@pytest.mark.slow
def test_analysis_outputs_and_shared_frames(analysed):
    base, _, _, a = analysed
    out = json.loads((base / "analysis" / "analysis.json").read_text())
    assert out["n_frames"] == a.n_frames > 500
    assert set(out["frames_per_model"]) == {"planted", "control"}
    for name in ("analysis.md", "spearman_mpjpe.png", "jaccard_mpjpe.png", "consensus_failures.png"):
        assert (base / "analysis" / name).stat().st_size > 0
    # All ten scene features were computed (video ones from the packed videos), none skipped.
    assert a.analyses["mpjpe"].features == list(SCENE_FEATURES) and not a.skipped_features
    fa = a.analyses["mpjpe"]
    assert sum(fa.consensus.values()) == pytest.approx(1.0)
    # Each model flags exactly 30 % of the shared frames, so k_f's mean is 2 x 0.3.
    assert sum(k * v for k, v in fa.consensus.items()) == pytest.approx(0.6, abs=0.01)


@pytest.mark.slow
def test_dataset_stats_on_the_packed_session(analysed):
    base, root, planted, _ = analysed
    s = dataset_stats(root, predictions=planted, k=50)
    c = s.counts
    assert c["sessions"] == 1 and c["videos"] == 2 and c["cameras_per_session"] == {"2": 1}
    assert c["players"] == 1  # the two_cam preset has one player
    assert c["frames"] == 2 * 20 * 60
    assert c["avg_sequence_s"] == pytest.approx(20.0, abs=0.05)
    # Depth range from the lifted pelvis positions against the truth's camera centres.
    assert 3.0 < s.depth["p5_m"] < s.depth["median_m"] < s.depth["p95_m"] < 30.0
    assert s.people_per_video and set(s.people_per_video.values()) == {1}
    assert 0.0 < s.articulation["score"] < 1.0 and 0.0 < s.pose_space["coverage"] <= 1.0
    paths = save_dataset_stats(s, base / "stats")
    assert {p.name for p in paths} >= {"stats.json", "stats.md", "depth_histogram.png", "pose_pca.png"}
    assert "this dataset" in (base / "stats" / "stats.md").read_text()


@pytest.mark.slow
def test_analyze_bad_inputs(tmp_path, analysed):
    from caltennis_data.errors import FormatError, UsageError

    with pytest.raises(UsageError, match="no per_frame.parquet"):
        analyze_evaluations([tmp_path])
    base, *_ = analysed
    with pytest.raises(UsageError, match="more than one evaluation folder"):
        analyze_evaluations([base / "eval", base / "eval"])
    (tmp_path / "per_frame.parquet").write_bytes(b"not parquet")
    with pytest.raises(FormatError, match="cannot be read as Parquet"):  # a damaged input: a data finding (exit 1)
        analyze_evaluations([tmp_path])


@pytest.mark.slow
def test_stats_and_analyze_commands(analysed, tmp_path, capsys):
    from caltennis_data.cli.main import main

    base, root, planted, _ = analysed
    assert main(["stats", str(root), "--poses", str(planted), "--k", "50", "--out", str(tmp_path / "s"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["type"] == "caltennis.dataset_stats" and out["counts"]["videos"] == 2
    assert main(["analyze", str(base / "eval"), "--out", str(tmp_path / "a")]) == 0
    assert "planted" in capsys.readouterr().out and (tmp_path / "a" / "analysis.json").is_file()
    # A folder that is not an evaluation output: a usage error (exit 2) naming it.
    assert main(["analyze", str(tmp_path)]) == 2
    assert "no per_frame.parquet" in capsys.readouterr().err
