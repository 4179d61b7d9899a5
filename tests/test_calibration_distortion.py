"""Optional radial distortion: k1 distortion recovered from a warped synthetic court, no false positive."""

import numpy as np
import pytest

from caltennis_data.calibration import CalibrationSettings, calibrate_image
from caltennis_data.calibration.distortion import _plausible, fit_radial_distortion
from caltennis_data.geometry.court import COURT
from caltennis_data.geometry.intrinsics import intrinsics_prior
from caltennis_data.testing.calibration import camera_for, render_court


def _distort_image(image: np.ndarray, cam, dist) -> np.ndarray:
    """``image`` (seen by the pinhole ``cam``) as a lens with OpenCV ``dist`` would see it.

    Each output (distorted) pixel reads the undistorted image where OpenCV's own iterative
    undistortion puts it: an implementation of the lens independent of ``Camera.project``.
    """
    import cv2

    H, W = image.shape[:2]
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    pts = np.stack([xx.ravel(), yy.ravel()], 1).reshape(-1, 1, 2)
    src = cv2.undistortPoints(pts, cam.K, np.asarray(dist, float), P=cam.K).reshape(H, W, 2).astype(np.float32)
    return cv2.remap(image, src[..., 0], src[..., 1], cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def _start_camera(truth):
    """The pinhole camera a distortion-free solve would hand over: the truth's pose, slightly off, no distortion."""
    K = truth.K.copy()
    K[0, 0] *= 1.01
    K[1, 1] *= 1.01
    return truth.with_intrinsics(K, ()).with_pose(truth.R_w2c, truth.t_w2c + np.array([0.03, -0.05, 0.02]))


@pytest.fixture(scope="module")
def scene():
    cam = camera_for("S_06", 960, 540, f35_mm=20.0)
    return cam, render_court(cam, seed=1)


@pytest.mark.parametrize("k1", [-0.12, 0.08])
def test_k1_distortion_is_recovered_and_lowers_held_out_residuals(scene, k1):
    cam, image = scene
    truth = cam.with_intrinsics(cam.K, (k1, 0.0, 0.0, 0.0, 0.0))
    fit = fit_radial_distortion(_start_camera(cam), _distort_image(image, cam, truth.dist))
    assert fit.model == "k1", fit.reason
    assert abs(fit.k1 - k1) < 0.01
    assert fit.held_out_px["k1"] < 0.3 * fit.held_out_px["none"]
    assert fit.held_out_px["k1"] < 0.3  # px: the lines' sub-pixel centres fit to a fraction of a pixel
    # The court keypoints land where the true lens puts them.
    X = COURT.keypoints(list(COURT.keypoint_names))
    uv_true = truth.project(X)
    seen = truth.sees(X)
    err = np.linalg.norm(fit.camera.project(X)[seen] - uv_true[seen], axis=1)
    err_pinhole = np.linalg.norm(fit.cameras["none"].project(X)[seen] - uv_true[seen], axis=1)
    # (The worst is the near corner at the image's edge, 12.8 / 7.9 px off with the pinhole.)
    assert np.median(err) < 0.15 and err.max() < 0.8 and err.max() < 0.1 * err_pinhole.max()


@pytest.mark.slow
def test_k1_after_the_pinhole_calibration_fixes_the_camera():
    # The hook's path: calibrate_image (pinhole) on a k1-distorted picture, then the stage.
    cam = camera_for("S_06", 960, 540, f35_mm=20.0, perturb_m=0.3, perturb_deg=1, seed=4)
    truth = cam.with_intrinsics(cam.K, (-0.12, 0.0, 0.0, 0.0, 0.0))
    image = _distort_image(render_court(cam, seed=3), cam, truth.dist)
    prior = intrinsics_prior(960, 540, 20.0)
    pinhole = calibrate_image(image, camera_id="S_06", prior=prior).camera
    fit = fit_radial_distortion(pinhole, image)
    assert fit.model == "k1" and abs(fit.k1 + 0.12) < 0.01, fit.reason
    # The same through the setting: the calibration's camera is the stage's, and says which model it kept.
    hooked = calibrate_image(
        image, camera_id="S_06", prior=prior, settings=CalibrationSettings(radial_distortion=True)
    ).camera
    assert hooked.quality.distortion_model == "k1" and pinhole.quality.distortion_model is None
    np.testing.assert_allclose(hooked.dist, fit.camera.dist, atol=1e-9)
    np.testing.assert_allclose(hooked.centre, fit.camera.centre, atol=1e-9)
    X = COURT.keypoints(list(COURT.keypoint_names))
    seen = truth.sees(X)
    err_before = np.linalg.norm(pinhole.project(X)[seen] - truth.project(X)[seen], axis=1)
    err_after = np.linalg.norm(fit.camera.project(X)[seen] - truth.project(X)[seen], axis=1)
    # Measured: pinhole 12.3 px worst keypoint, centre 36 cm off; with k1 0.46 px and 3 mm.
    assert err_before.max() > 5.0 and err_after.max() < 1.0
    assert np.linalg.norm(fit.camera.centre - cam.centre) < 0.05 < np.linalg.norm(pinhole.centre - cam.centre)


def test_undistorted_image_keeps_the_pinhole(scene):
    cam, image = scene
    start = _start_camera(cam)
    fit = fit_radial_distortion(start, image)
    assert fit.model == "none", fit.reason
    assert fit.camera is start  # "none" hands the input camera back untouched
    assert abs(fit.coefficients["k1"][0]) < 0.02  # the k1 fit itself finds no lens to speak of
    # The pinhole refit the comparison used does find the true camera from the perturbed start.
    X = COURT.keypoints(list(COURT.keypoint_names))
    seen = cam.sees(X)
    assert np.linalg.norm(fit.cameras["none"].project(X)[seen] - cam.project(X)[seen], axis=1).max() < 0.5


def test_too_few_lines_is_no_distortion_not_a_failure():
    # A side camera sees four court lines: with one held out, the pose is not determined.
    cam = camera_for("W_01", 960, 540, f35_mm=20.0)
    image = _distort_image(render_court(cam, seed=2), cam, (-0.12, 0.0, 0.0, 0.0, 0.0))
    fit = fit_radial_distortion(cam, image)
    assert fit.model == "none" and fit.camera is cam
    assert fit.n_lines < 5 and "need 5" in fit.reason


def test_long_lens_is_not_fitted():
    # An 80 mm-equivalent view: the image corner at normalized radius 0.27 (< 0.35), refused before measuring.
    cam = camera_for("S_06", 960, 540, f35_mm=80.0)
    fit = fit_radial_distortion(cam, np.zeros((540, 960, 3), np.uint8))
    assert fit.model == "none" and fit.camera is cam and "long lens" in fit.reason


def test_implausible_coefficients_are_refused():
    assert _plausible(-0.1, 0.0, 1.0, None) == ""
    assert "above" in _plausible(-0.9, 0.0, 1.0, None)
    assert "folds" in _plausible(-0.5, 0.0, 1.0, None)  # r (1 - 0.5 r^2) turns back at r = 0.82
    assert "sign" in _plausible(0.05, -0.1, 1.0, -0.08)
    assert "outweighs" in _plausible(-0.05, 0.2, 1.0, -0.05)
