"""Sub-pixel line centres and net top against known cameras, the edge refinement, and a known principal point."""

import numpy as np
import pytest

from caltennis_data.calibration import CalibrationSettings, calibrate_image
from caltennis_data.calibration.background import median_background
from caltennis_data.calibration.lines import detect_lines, whiteness
from caltennis_data.calibration.subpixel import locate_bands, measure_court_lines, measure_net_top, net_top_segments
from caltennis_data.cli.calibrate import parse_principal_points
from caltennis_data.errors import UsageError
from caltennis_data.geometry.court import COURT
from caltennis_data.geometry.intrinsics import intrinsics_prior
from caltennis_data.geometry.rotations import rotation_angle_between
from caltennis_data.testing.calibration import camera_for, render_court, render_frames


def _signed_offsets(cam, world_a, world_b, pixels):
    """Signed distances (px) of pixels to the projected 3D segment a-b (one segment)."""
    a, b = cam.project(np.array([world_a, world_b]))
    n = np.array([-(b - a)[1], (b - a)[0]])
    return (pixels - a) @ (n / np.linalg.norm(n))


def _band_image(width, height, x_centre, band_w, left, right, paint, blur_sigma):
    """A vertical painted band centred at sub-pixel ``x_centre`` on a two-tone background (exact
    area coverage per pixel, the package's pixel-centre convention), then blurred."""
    import cv2

    lo, hi = np.arange(width) - 0.5, np.arange(width) + 0.5

    def cover(a, b):  # fraction of each pixel inside [a, b]
        return np.clip(np.minimum(hi, b) - np.maximum(lo, a), 0.0, 1.0)

    band = cover(x_centre - band_w / 2, x_centre + band_w / 2)
    left_part = cover(-np.inf, x_centre - band_w / 2)
    row = (band * paint + left_part * left + (1 - band - left_part) * right).astype(np.float32)
    return cv2.GaussianBlur(np.repeat(row[None], height, 0), (0, 0), blur_sigma)


def _locate_over_phases(band_w, left, right):
    """Errors (px) of the located centre and of the brightness-weighted centroid, over sub-pixel phases."""
    errs, centroid_errs = [], []
    cols = np.arange(200, dtype=float)
    for x0 in np.arange(100.0, 101.0, 0.1):
        img = _band_image(200, 40, x0, band_w, left, right, 230, 0.8)
        uv = np.array([[x0 + 1.2, 20.0]])  # the prediction 1.2 px off
        centre, width, _, keep = locate_bands(img, uv, np.array([[1.0, 0.0]]), np.array([band_w / 2]), 3.0, 3.0)
        assert keep[0] and abs(width[0] - band_w) < max(1.5, 0.5 * band_w)
        errs.append(uv[0, 0] + centre[0] - x0)
        prof, sel = img[20] - min(left, right), np.abs(cols - x0) <= band_w / 2 + 2
        centroid_errs.append((prof[sel] * cols[sel]).sum() / prof[sel].sum() - x0)
    return np.array(errs), np.array(centroid_errs)


@pytest.mark.parametrize("band_w,left,right", [(6.0, 60, 150), (4.0, 150, 60), (1.5, 90, 90), (2.5, 120, 120)])
def test_locate_bands_is_unbiased(band_w, left, right):
    # Analytic truth: the drawn centre. Wide bands on a two-tone background (where the brightness-
    # weighted centroid leans to the darker side) and thin bands on an even one.
    errs, centroid_errs = _locate_over_phases(band_w, left, right)
    assert np.abs(errs).max() < 0.08
    if left != right:
        assert np.abs(centroid_errs).mean() > 0.3
        assert np.abs(errs).mean() < 0.1 * np.abs(centroid_errs).mean()


def test_locate_bands_thin_band_on_two_tones_is_the_known_limit():
    # A 2.5 px band between two surfaces 90 grey levels apart: the darker side's step merges with
    # the nearer edge under the blur, so the midpoint leans ~0.15 px towards it (docs/calibration.md);
    # still well under the weighted centroid's lean.
    errs, centroid_errs = _locate_over_phases(2.5, 60, 150)
    assert 0.05 < np.abs(errs).mean() < 0.25
    assert np.abs(errs).mean() < 0.5 * np.abs(centroid_errs).mean()


def _synth_background(cam, surface, seed):
    """The synthetic sessions' ray-cast background (exact anti-aliased edges), uint8 RGB."""
    from caltennis_data.synth.background import render_background

    return np.clip(np.round(render_background(cam, surface, seed=seed).composite()), 0, 255).astype(np.uint8)


@pytest.mark.slow
def test_court_line_centres_match_the_true_projection():
    cam = camera_for("W_02", 1280, 720, perturb_m=0.5, perturb_deg=1, seed=3)
    img = _synth_background(cam, "clay", 1)
    lc = measure_court_lines(img, cam)
    assert len(lc) > 500
    seen = set()
    for i in np.unique(lc.line):
        ln = COURT.lines[i]
        off = _signed_offsets(cam, ln.start, ln.end, lc.pixels[lc.line == i])
        if (lc.line == i).sum() >= 20:
            seen.add(ln.name)
            assert abs(np.median(off)) < 0.1, (ln.name, np.median(off))
    assert {"left_doubles_sideline", "left_singles_sideline", "near_baseline"} <= seen


def test_court_line_centres_follow_the_prediction_within_the_search_only():
    # A camera 6 px off (at 1080p): the located centres are still the true line's, not the prediction's.
    cam = camera_for("S_06", 1920, 1080, seed=0)
    img = render_court(cam, surface="hard", seed=2)
    off_cam = cam.with_intrinsics(cam.K + np.array([[0, 0, 0], [0, 0, 2.0], [0, 0, 0]]))
    lc = measure_court_lines(img, off_cam)
    ln = COURT.line("near_baseline")
    sel = lc.line == COURT.lines.index(ln)
    assert sel.sum() > 50
    assert abs(np.median(_signed_offsets(cam, ln.start, ln.end, lc.pixels[sel]))) < 0.15


@pytest.mark.slow
def test_net_top_edge_matches_the_true_projection():
    # At the dataset's 1080p the 6 cm tape is ~6 px tall; at 720p its lower edge, 4 px below,
    # already pulls the located top edge by ~0.14 px (measured), so this is checked at 1080p.
    cam = camera_for("S_06", 1920, 1080, seed=0)
    img = _synth_background(cam, "grass", 4)
    nt = measure_net_top(img, cam)
    assert len(nt) > 200
    seg = net_top_segments()
    for half in (0, 1):
        sel = (nt.world[:, 0] > 0) == bool(half)
        off = _signed_offsets(cam, seg[half, 0], seg[half, 1], nt.pixels[sel])
        assert abs(np.mean(off)) < 0.05 and abs(np.median(off)) < 0.05


def test_net_top_out_of_view_gives_nothing():
    cam = camera_for("S_06", 640, 360, seed=0)
    R = cam.R_w2c @ np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])  # looking away from the court
    away = cam.with_pose(R, -R @ cam.centre)
    assert len(measure_net_top(np.zeros((360, 640, 3), np.uint8), away)) == 0


@pytest.mark.slow
def test_edge_refinement_beats_the_line_pixel_fit():
    # The same view, calibrated with and without the final edge refinement, against its truth.
    cam = camera_for("E_04", 1920, 1080, perturb_m=0.4, perturb_deg=1, seed=5)
    bg = median_background(render_frames(cam, 3, players=1, seed=9, surface="hard"))
    prior = intrinsics_prior(1920, 1080, 24.0)
    ev = detect_lines(bg)
    errs = {}
    for edges in (False, True):
        res = calibrate_image(
            bg, camera_id="E_04", prior=prior, evidence=ev, settings=CalibrationSettings(edge_refinement=edges)
        )
        errs[edges] = (np.linalg.norm(res.camera.centre - cam.centre), abs(res.camera.focal_px / cam.focal_px - 1))
    assert errs[True][0] < 0.03 and errs[True][1] < 0.003
    assert errs[True][0] < errs[False][0]


@pytest.mark.slow
def test_known_principal_point_removes_the_pitch_error():
    # The court cannot tell a vertical principal-point offset from a tilt: with the centre
    # assumed, the pitch is off by about atan(dy / f); with the true principal point given, it is not.
    W, H, dy = 1920, 1080, 14.0
    cam = camera_for("W_01", W, H, perturb_m=0.3, perturb_deg=1, seed=2)
    cam = cam.with_intrinsics(cam.K + np.array([[0, 0, 0], [0, 0, dy], [0, 0, 0]]))
    bg = median_background(render_frames(cam, 3, players=1, seed=3, surface="clay"))
    ev = detect_lines(bg)
    prior = intrinsics_prior(W, H, 24.0)
    unknown = calibrate_image(bg, camera_id="W_01", prior=prior, evidence=ev)
    known = calibrate_image(bg, camera_id="W_01", prior=prior.with_principal_point(tuple(cam.K[:2, 2])), evidence=ev)
    pitch = np.degrees(np.arctan(dy / cam.focal_px))
    rot_unknown = np.degrees(rotation_angle_between(unknown.camera.R_w2c, cam.R_w2c))
    rot_known = np.degrees(rotation_angle_between(known.camera.R_w2c, cam.R_w2c))
    assert rot_unknown > 0.6 * pitch
    assert rot_known < 0.15
    assert np.allclose(known.camera.K[:2, 2], cam.K[:2, 2])
    assert known.intrinsics.to_dict()["principal_point"] == list(cam.K[:2, 2])


def test_principal_point_prior_is_validated():
    prior = intrinsics_prior(1920, 1080, 24.0)
    with pytest.raises(ValueError, match="outside"):
        prior.with_principal_point((2000.0, 540.0))
    assert np.allclose(prior.with_principal_point((950.0, 530.0)).K[:2, 2], (950.0, 530.0))
    assert np.allclose(prior.with_principal_point(None).K[:2, 2], (959.5, 539.5))
    # calibrate_recording(principal_points=...) takes any (cx, cy) pair, e.g. a JSON list
    from caltennis_data.calibration.pipeline import _known_principal_point

    assert _known_principal_point([960, 540.5], "W_01", 1920, 1080) == (960.0, 540.5)
    with pytest.raises(UsageError, match="W_01.*cx, cy"):
        _known_principal_point([1.0, 2.0, 3.0], "W_01", 1920, 1080)


def test_principal_point_option_parsing():
    assert parse_principal_points(["W_01=961.5,540.25", "E_03 = 958,541"]) == {
        "W_01": (961.5, 540.25),
        "E_03": (958.0, 541.0),
    }
    for bad in ("W_01", "W_01=961.5", "=1,2", "W_01=a,b"):
        with pytest.raises(UsageError, match="ID=CX,CY"):
            parse_principal_points([bad])
    with pytest.raises(UsageError, match="more than once"):
        parse_principal_points(["W_01=961.5,540.25", "W_01=950,530"])


def test_whiteness_is_what_the_edges_are_read_from():
    # The band locator works on any grey image; on RGB it is given the whiteness (min channel),
    # where white paint stands out on every surface colour.
    img = np.zeros((4, 4, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = 200, 120, 90
    assert np.all(whiteness(img) == 90)
