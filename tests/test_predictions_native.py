"""Every adapter on files in its model's native layout, written by the synthetic models.

The layouts are checked against the facts of each model's demo code (keys, shapes, dtypes,
intrinsics) by reading our own synthetic files with the models' own loaders (trusted files),
then the whole path -- adapter, model camera, re-expression, lifting, evaluation -- is run.
"""

from __future__ import annotations

from collections import defaultdict

import joblib
import numpy as np
import pytest
import torch

from caltennis_data.evaluation import evaluate_session
from caltennis_data.predictions.adapters import convert_folder
from caltennis_data.predictions.lift import lift_predictions
from caltennis_data.synth import PREDICTION_PROFILES, load_truth, synthesize_predictions
from caltennis_data.synth.native import NATIVE_FORMATS, native_camera, native_view
from caltennis_data.synth.predictions import predictions_for_camera

FORMATS = sorted(NATIVE_FORMATS)


@pytest.fixture(scope="module")
def native_dirs(small_recording, tmp_path_factory):
    rec, truth_dir = small_recording
    root = tmp_path_factory.mktemp("native")
    out = {}
    for profile in ("perfect", "realistic"):
        for fmt in FORMATS:
            d = root / f"{profile}-{fmt}"
            synthesize_predictions(rec, truth_dir, d, profile=profile, seed=4, as_format=fmt)
            out[profile, fmt] = d
    return out


def _inputs(truth):
    cams = {c: truth.camera(c) for c in truth.camera_ids}
    return cams, {c: cams[c].clock.offset_s for c in cams}, {c: truth.frames(c)["pts_s"] for c in cams}


def test_files_follow_the_models_layouts(small_recording, native_dirs):
    truth = load_truth(small_recording[1])
    cid = truth.camera_ids[0]
    w, h = truth.camera(cid).image_size
    n_frames = len(truth.frames(cid)["frame_index"])
    cam_dir = lambda fmt: native_dirs["realistic", fmt] / truth.session_id / cid  # noqa: E731
    wham = joblib.load(cam_dir("wham") / "wham_output.pkl")
    assert isinstance(wham, defaultdict)
    for r in wham.values():
        t = len(r["frame_ids"])
        assert r["pose"].shape == (t, 72) and r["pose"].dtype == np.float32 and r["trans"].shape == (t, 3)
        assert r["betas"].shape == (t, 10) and r["frame_ids"].dtype == np.int64
        assert {"pose_world", "trans_world"} <= set(r)
    for fmt, name, group, focal in (
        ("gvhmr", "hmr4d_results.pt", "smpl_params", np.hypot(w, h)),
        ("genmo", "smpl_params.pt", "body_params", max(w, h)),
    ):
        d = torch.load(cam_dir(fmt) / name, weights_only=False)
        p = d[f"{group}_incam"]
        assert p["body_pose"].shape == (n_frames, 63) and p["transl"].shape == (n_frames, 3)
        assert f"{group}_global" in d and d["K_fullimg"].shape == (n_frames, 3, 3)
        assert d["K_fullimg"].dtype == torch.float32
        np.testing.assert_allclose(
            d["K_fullimg"][0].numpy(), [[focal, 0, w / 2], [0, focal, h / 2], [0, 0, 1]], rtol=1e-7
        )
    tr = np.load(cam_dir("tram") / "hps" / "hps_track_0.npy", allow_pickle=True).item()
    t = len(tr["frame"])
    assert tr["pred_rotmat"].shape == (t, 24, 3, 3) and tr["pred_trans"].shape == (t, 1, 3)
    assert tr["pred_pose"].shape == (t, 144) and isinstance(tr["pred_shape"], torch.Tensor)
    cam = np.load(cam_dir("tram") / "camera.npy", allow_pickle=True).item()
    assert cam["img_focal"] == max(w, h) and list(cam["img_center"]) == [w / 2, h / 2]
    php = joblib.load(cam_dir("prompthmr") / "results.pkl")
    assert php["camera"]["img_focal"] == max(w, h)
    for person in php["people"].values():
        t = len(person["frames"])
        assert person["smplx_cam"]["rotmat"].shape == (t, 55, 3, 3) and person["smplx_cam"]["trans"].shape == (t, 3)


@pytest.mark.parametrize("fmt", FORMATS)
def test_adapter_reads_back_what_the_file_holds(small_recording, native_dirs, fmt):
    truth = load_truth(small_recording[1])
    got = convert_folder(native_dirs["realistic", fmt], fmt)
    assert {k[1] for k in got} == set(truth.camera_ids)
    for (_sid, cid), p in got.items():
        cam = truth.camera(cid)
        want = native_view(
            predictions_for_camera(
                truth,
                cid,
                PREDICTION_PROFILES["realistic"],
                NATIVE_FORMATS[fmt][0],
                4,
                native_camera(fmt, *cam.image_size),
            ),
            fmt,
            n_frames=len(truth.frames(cid)["frame_index"]),
        )
        assert (p.model, p.joint_set, p.model_intrinsics) == (want.model, want.joint_set, want.model_intrinsics)
        np.testing.assert_array_equal(p.frame_index, want.frame_index)
        np.testing.assert_array_equal(p.track_id, want.track_id)
        np.testing.assert_array_equal(p.joints_cam, want.joints_cam)
        if fmt == "wham":
            assert p.model_K is None and p.model_intrinsics == "diagonal"
        else:
            np.testing.assert_array_equal(p.model_K, want.model_K)
            assert p.model_image_size == cam.image_size


@pytest.mark.parametrize("fmt", FORMATS)
def test_perfect_model_under_its_own_camera_lifts_to_the_truth(small_recording, native_dirs, fmt):
    truth = load_truth(small_recording[1])
    for (_sid, cid), p in convert_folder(native_dirs["perfect", fmt], fmt).items():
        cam, fr = truth.camera(cid), truth.frames(cid)
        world = truth.joints_at(fr["session_time_s"])[:, :, : p.n_joints]
        re, lit = lift_predictions(p, cam)["joints"], lift_predictions(p, cam, "literal")["joints"]
        for tid in p.track_ids:
            rows = p.track_id == tid
            player = 0 if fmt in ("gvhmr", "genmo") else int(tid)
            true = world[player][p.frame_index[rows]]
            assert np.abs(re[rows] - true).max() < 2e-5  # float32 storage
            # the literal lift keeps the model's depth: off by the focal ratio, metres at these distances
            assert np.median(np.linalg.norm(lit[rows] - true, axis=-1)) > 0.3


@pytest.mark.parametrize("fmt", FORMATS)
def test_native_files_score_like_the_same_predictions_in_our_format(small_recording, native_dirs, fmt):
    truth = load_truth(small_recording[1])
    cams, offs, pts = _inputs(truth)
    native = {k[1]: v for k, v in convert_folder(native_dirs["realistic", fmt], fmt).items()}
    ours = {
        c: native_view(
            predictions_for_camera(
                truth,
                c,
                PREDICTION_PROFILES["realistic"],
                NATIVE_FORMATS[fmt][0],
                4,
                native_camera(fmt, *cams[c].image_size),
            ),
            fmt,
            n_frames=len(pts[c]),
        )
        for c in cams
    }
    a = evaluate_session(native, cams, offs, pts).summary()
    b = evaluate_session(ours, cams, offs, pts).summary()
    model = NATIVE_FORMATS[fmt][0]
    assert (a["params"]["joint_set"], a["params"]["lift"]) == ("body22", "reexpress")
    t = a["models"][model]["translation_mm"]
    assert t["n_frames"] > 50 and t["median"] > 10
    _same(a, b)


def _same(a, b):
    assert type(a) is type(b)
    if isinstance(a, dict):
        assert set(a) == set(b)
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9) or (np.isnan(a) and np.isnan(b))
    else:
        assert a == b
    return True
