"""Calibration priors and gates against known cameras: the principal point, the protocol's tripod
height and placement (findings in the result, not refusals)."""

import numpy as np
import pytest

from caltennis_data.calibration import calibrate_image
from caltennis_data.calibration.background import median_background
from caltennis_data.calibration.lines import detect_lines
from caltennis_data.calibration.pipeline import placement_findings
from caltennis_data.calibration.settings import CalibrationSettings, RefineSettings
from caltennis_data.calibration.solve import refine_camera
from caltennis_data.errors import CalibrationError
from caltennis_data.geometry.intrinsics import intrinsics_prior
from caltennis_data.geometry.rotations import rotation_angle_between
from caltennis_data.protocol import load_protocol
from caltennis_data.testing.calibration import camera_for, render_court, render_frames

W, H = 960, 540


def _with_pp(cam, dx: float, dy: float):
    K = cam.K.copy()
    K[0, 2] += dx
    K[1, 2] += dy
    return cam.with_intrinsics(K, ())


@pytest.fixture(scope="module")
def shifted_s06():
    """S_06 whose principal point is 8 px (0.8 % of the width) right of the centre, 2 px down."""
    cam = _with_pp(camera_for("S_06", W, H, perturb_m=0.5, perturb_deg=1, seed=4), 8.0, 2.0)
    bg = median_background(render_frames(cam, 4, players=2, surface="hard", seed=4))
    return cam, bg, detect_lines(bg)


@pytest.mark.slow
def test_horizontal_principal_point_is_estimated(shifted_s06):
    cam, bg, ev = shifted_s06
    prior = intrinsics_prior(W, H, 24.0)
    fixed = calibrate_image(
        bg, camera_id="S_06", prior=prior, evidence=ev, settings=CalibrationSettings(principal_point="centre")
    )
    free = calibrate_image(bg, camera_id="S_06", prior=prior, evidence=ev)  # default: "x"
    assert not fixed.camera.quality.principal_point_estimated and fixed.camera.K[0, 2] == prior.K[0, 2]
    assert free.camera.quality.principal_point_estimated
    # The estimate moves most of the way to the true offset, and the rotation error shrinks with it.
    assert abs(free.camera.K[0, 2] - cam.K[0, 2]) < 3.0, free.camera.K[0, 2] - prior.K[0, 2]
    rot_fixed = np.degrees(rotation_angle_between(fixed.camera.R_w2c, cam.R_w2c))
    rot_free = np.degrees(rotation_angle_between(free.camera.R_w2c, cam.R_w2c))
    assert rot_free < 0.6 * rot_fixed and rot_free < 0.2, (rot_fixed, rot_free)


def test_refinement_does_not_pin_the_principal_point_to_its_start(shifted_s06):
    # Started from the true pose with the principal point at the centre (0.8 % off), a refinement
    # with a free principal point moves it towards the truth.
    cam, _, ev = shifted_s06
    K0 = intrinsics_prior(W, H, 24.0).K
    start = cam.with_intrinsics(np.array([[cam.focal_px, 0, K0[0, 2]], [0, cam.focal_px, K0[1, 2]], [0, 0, 1.0]]), ())
    r = refine_camera(
        ev, start, K0, RefineSettings(fit_principal_point=True, principal_point_axes="x", min_tape_pixels=0)
    )
    assert r.principal_point_estimated
    assert abs(r.camera.K[0, 2] - cam.K[0, 2]) < 0.5 * abs(K0[0, 2] - cam.K[0, 2])
    assert r.camera.K[1, 2] == K0[1, 2]  # the vertical coordinate stays at the prior


@pytest.mark.slow
def test_height_prior_pulls_the_height():
    cam = camera_for("W_02", W, H, perturb_m=0.3, perturb_deg=1, seed=6)
    ev = detect_lines(render_court(cam, seed=6))
    K0 = intrinsics_prior(W, H, 24.0).K
    free = refine_camera(ev, cam, K0)
    pulled = refine_camera(
        ev, cam, K0, RefineSettings(height_prior=(cam.centre[2] + 0.5, 0.01), height_prior_weight=1e3)
    )
    assert abs(free.camera.centre[2] - cam.centre[2]) < 0.1
    assert pulled.camera.centre[2] > free.camera.centre[2] + 0.3  # a strong prior wins over the lines


def test_camera_off_the_protocol_tripod_height_or_place_is_a_finding():
    spec = load_protocol()["camera"]
    h0 = float(spec["tripod_height_m"])
    pl = load_protocol().placement("S_06")
    ok = camera_for("S_06", W, H)
    assert placement_findings("camera S_06", ok, pl) == []  # at the protocol placement: nothing to say
    high = ok.with_pose(ok.R_w2c, -ok.R_w2c @ (ok.centre + np.array([0, 0, 1.0])))
    (msg,) = placement_findings("camera S_06", high, pl)
    assert f"{h0 + 1.0:.2f} m above the court" in msg and "tripod" in msg
    far = ok.with_pose(ok.R_w2c, -ok.R_w2c @ (ok.centre + np.array([5.0, 0, 0])))
    (msg,) = placement_findings("camera S_06", far, pl)
    assert "5.0 m from its protocol placement" in msg


@pytest.mark.slow
def test_a_camera_on_a_3_m_stand_is_calibrated_right_or_refused_by_name():
    # The protocol asks for 1.65 m; the search for a protocol id looks near that height, so a
    # camera at 3.2 m may not be found: then it fails loudly, never with a wrong camera.
    cam = camera_for("S_06", W, H, seed=2)
    c = cam.centre + np.array([0, 0, 1.55])
    cam = cam.with_pose(cam.R_w2c, -cam.R_w2c @ c)
    try:
        res = calibrate_image(render_court(cam, seed=2), camera_id="S_06", prior=intrinsics_prior(W, H, 24.0))
    except CalibrationError as exc:
        assert "camera S_06" in str(exc)
        return
    assert np.linalg.norm(res.camera.centre - cam.centre) < 0.15, res.camera.centre - cam.centre
    assert any("above the court" in w for w in res.warnings), res.warnings


@pytest.mark.slow
def test_a_low_tripod_that_fits_the_court_is_kept_with_a_height_warning():
    # 1.20 m instead of 1.65 m (more than 2x the 0.2 m tolerance off): calibrated, with a finding
    # (the gate used to refuse such a camera; a real club tripod at 1.24 m was refused).
    cam = camera_for("S_06", W, H, seed=3)
    c = cam.centre + np.array([0, 0, 1.20 - cam.centre[2]])
    cam = cam.with_pose(cam.R_w2c, -cam.R_w2c @ c)
    res = calibrate_image(render_court(cam, seed=3), camera_id="S_06", prior=intrinsics_prior(W, H, 24.0))
    assert np.linalg.norm(res.camera.centre - cam.centre) < 0.15, res.camera.centre - cam.centre
    assert abs(res.height_m - 1.20) < 0.1
    assert any(f"{res.height_m:.2f} m above the court" in w for w in res.warnings), res.warnings


def test_keypoint_span_counts_court_lines_each_way():
    from caltennis_data.calibration.pipeline import _keypoint_span

    across, along = _keypoint_span(
        [
            "near_baseline_x_left_doubles",
            "near_baseline_x_left_singles",
            "near_baseline_x_right_doubles",
            "near_baseline_x_right_singles",
        ]
    )
    assert across == {"near_baseline"} and len(along) == 4  # all on one line: not enough
    across, along = _keypoint_span(["near_baseline_x_left_singles", "near_service_x_left_singles", "near_t"])
    assert across == {"near_baseline", "near_service_line"}
    assert along == {"left_singles_sideline", "centre_service_line"}


def _no_line_hypotheses(*args, **kwargs):
    raise CalibrationError("camera S_06: no labeling (the line hypotheses are switched off by this test)")


@pytest.mark.slow
def test_protocol_start_alone_reaches_the_truth(monkeypatch):
    import caltennis_data.calibration.pipeline as pipeline

    cam = camera_for("S_06", W, H, perturb_m=0.3, perturb_deg=1, seed=12)
    img = render_court(cam, seed=12)
    monkeypatch.setattr(pipeline, "search_hypotheses", _no_line_hypotheses)
    res = calibrate_image(img, camera_id="S_06", prior=intrinsics_prior(W, H, 24.0))
    assert np.linalg.norm(res.camera.centre - cam.centre) < 0.1
    with pytest.raises(CalibrationError, match="switched off"):  # without it: the search's own error
        calibrate_image(
            img,
            camera_id="S_06",
            prior=intrinsics_prior(W, H, 24.0),
            settings=CalibrationSettings(protocol_start=False),
        )


@pytest.mark.slow
def test_protocol_start_far_from_the_truth_fails_loudly(monkeypatch):
    # A camera 4 m and 10 degrees away from its placement: the protocol start cannot reach it, and
    # what it reaches must be refused (mentioning the search's reason first), never written.
    import caltennis_data.calibration.pipeline as pipeline
    from caltennis_data.geometry.rotations import axis_angle_to_matrix

    cam = camera_for("S_06", W, H, seed=3)
    c = cam.centre + np.array([4.0, 1.5, 0.0])
    R = axis_angle_to_matrix(np.deg2rad([0.0, 10.0, 0.0])) @ cam.R_w2c
    cam = cam.with_pose(R, -R @ c)
    monkeypatch.setattr(pipeline, "search_hypotheses", _no_line_hypotheses)
    try:
        res = calibrate_image(render_court(cam, seed=3), camera_id="S_06", prior=intrinsics_prior(W, H, 24.0))
    except CalibrationError as exc:
        assert "switched off" in str(exc) and "protocol placement" in str(exc)
    else:
        assert np.linalg.norm(res.camera.centre - cam.centre) < 0.15  # or right


@pytest.mark.slow
def test_principal_point_flag_round_trips_without_warnings(tmp_path, shifted_s06):
    import warnings

    from caltennis_data.geometry.camera import load_camera

    cam, bg, ev = shifted_s06
    res = calibrate_image(bg, camera_id="S_06", prior=intrinsics_prior(W, H, 24.0), evidence=ev)
    res.save(tmp_path / "S_06.json")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        back = load_camera(tmp_path / "S_06.json")
    assert back.quality.principal_point_estimated is True
    np.testing.assert_allclose(back.K, res.camera.K)
