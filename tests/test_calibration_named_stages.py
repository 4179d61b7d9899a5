"""The named stages of line fitting (calibration.lines) and of the hypothesis search
(calibration.match), and the verification's second look in the image, each against a known truth:
drawn masks with known lines, and synthetic court pictures rendered by a known camera."""

from dataclasses import replace

import numpy as np
import pytest

from caltennis_data.calibration.lines import (
    _DenseTest,
    _fit_lines,
    _hough_candidates,
    _longest_run,
    detect_lines,
    line_response,
    smoothed_whiteness,
)
from caltennis_data.calibration.match import (
    _admissible,
    _best_distinct,
    _court_families,
    _labelling_cameras,
    _model_line_sets,
)
from caltennis_data.calibration.verify import RIDGE_LOOK_BELOW, verify_labelling
from caltennis_data.errors import CalibrationError
from caltennis_data.geometry.court import COURT
from caltennis_data.geometry.intrinsics import intrinsics_prior
from caltennis_data.testing.calibration import camera_for, render_court
from caltennis_data.testing.court_decoys import broadcast_camera

W, H = 960, 540


def _band_mask(shape, p0, p1, half_width):
    """(H, W) bool: the pixels within ``half_width`` of the segment p0-p1."""
    ys, xs = np.mgrid[: shape[0], : shape[1]]
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    t = np.clip(((xs - p0[0]) * d[0] + (ys - p0[1]) * d[1]) / (d @ d), 0, 1)
    return np.hypot(xs - (p0[0] + t * d[0]), ys - (p0[1] + t * d[1])) <= half_width


def _points(mask):
    ys, xs = np.nonzero(mask)
    return np.stack([xs, ys], 1).astype(float)


def test_longest_run_bridges_small_gaps_and_drops_islands():
    """Positions along a line: a run 0-300 px with a 10 px gap (bridged), a 6 px island far off
    (dropped: shorter than 4 bins), and a second run 600-700 px with fewer pixels (not kept)."""
    s = np.concatenate([np.arange(0, 150.0), np.arange(160, 300.0), np.arange(450, 456.0), np.arange(600, 700.0)])
    order, keep = _longest_run(s[::-1].copy(), W, float(np.hypot(W, H)))
    kept = s[::-1][order][keep]
    assert kept.min() == 0 and kept.max() == 299 and len(kept) == 290
    assert _longest_run(np.array([0.0, 1.0, 2.0]), W, 1000.0) is None  # one bin: no island


def test_hough_candidates_and_line_fits_recover_drawn_lines():
    """Two drawn lines, one 9 px wide (within 3 fitting bands), one 3 px: one candidate and one fitted line
    each, the fits on the drawn centre lines to 0.3 px, the wide one not split into parallel copies;
    a collinear piece of a post 300 px beyond the thin line's end is not part of its line."""
    shape = (H, W)
    wide = ((60.0, 480.0), (900.0, 400.0))
    thin = ((100.0, 60.0), (500.0, 300.0))
    post = ((500 + 300 * 400 / np.hypot(400, 240), 300 + 300 * 240 / np.hypot(400, 240)), (880.0, 528.0))
    mask = _band_mask(shape, *wide, 4.5) | _band_mask(shape, *thin, 1.5) | _band_mask(shape, *post, 1.5)
    pts = _points(mask)
    cands = _hough_candidates(mask, pts, W, H)
    assert len(cands) >= 2 and cands[0][0] >= cands[-1][0]  # most supported first
    lines = _fit_lines(mask, pts, np.ones(len(pts)), W, H, 10)
    wide_on = [ln for ln in lines if np.abs(ln.distance(np.array(wide))).max() < 0.3]
    assert len(wide_on) == 1 and wide_on[0].length > 0.85 * 844.0
    # nothing parallel alongside the wide line inside its paint
    d = np.subtract(wide[1], wide[0]) / np.linalg.norm(np.subtract(wide[1], wide[0]))
    main = wide_on[0]
    s0, s1 = sorted((main.p0 @ d, main.p1 @ d))

    def overlaps(ln):
        a, b = sorted((ln.p0 @ d, ln.p1 @ d))
        return min(b, s1) - max(a, s0) > 10

    alongside = [
        ln
        for ln in lines
        if ln is not main
        and abs(ln.direction @ d) > 0.999
        and np.abs(ln.distance(np.array(wide))).max() < 6
        and overlaps(ln)
    ]
    assert not alongside, alongside
    # the thin line and the post: two pieces on one straight line, each with its own extent
    on = sorted(
        (ln for ln in lines if np.abs(ln.distance(np.array(thin))).max() < 0.3), key=lambda ln: ln.p0[0] + ln.p1[0]
    )
    assert len(on) == 2, on
    xs = [sorted((ln.p0[0], ln.p1[0])) for ln in on]
    assert xs[0][0] == pytest.approx(100, abs=3) and xs[0][1] == pytest.approx(500, abs=3)
    assert xs[1][0] == pytest.approx(post[0][0], abs=3) and xs[1][1] == pytest.approx(880, abs=3)


def test_dense_test_keeps_a_wide_painted_band_and_drops_a_mesh():
    """A grey surface with a 10 px white band (a near line, 40 % of a 25 px window) and a patch of
    dark-corded bright mesh:
    the density test marks both dense; only the band's centre strip is kept, none of the mesh."""
    rng = np.random.default_rng(0)
    img = np.full((H, W, 3), 90, np.uint8) + rng.integers(0, 4, (H, W, 1)).astype(np.uint8)
    band = _band_mask((H, W), (40, 120), (920, 200), 5.0)
    img[band] = 235
    ys, xs = np.mgrid[:H, :W]
    patch = (xs > 300) & (xs < 700) & (ys > 300) & (ys < 500)
    cells = ((xs % 9) > 1) & ((ys % 9) > 1)  # bright cells, dark 2 px cords
    img[patch & cells] = 200
    img[patch & ~cells] = 40
    w0 = smoothed_whiteness(img)
    resp = line_response(img)
    k = 25
    mask0 = resp > 20
    dt = _DenseTest(img, w0, resp, mask0, k, 0.3)
    assert dt.dense[band].mean() > 0.5 and dt.dense[patch].mean() > 0.8
    assert not (dt.kept & patch).any()
    assert dt.kept[band].sum() > 0.05 * band.sum()
    assert not (dt.kept & ~_band_mask((H, W), (40, 120), (920, 200), 3.0)).any()  # the centre strip only
    mask2, _ = dt.through_net("auto", None, np.full((H, W), 20.0, np.float32), 6.0, 4.0)
    assert mask2 is None or not (mask2 & band).any()  # the closing adds nothing to the band


@pytest.fixture(scope="module")
def side_view():
    cam = camera_for("S_06", W, H, seed=1, perturb_m=0.5, perturb_deg=1)
    img = render_court(cam, surface="hard", seed=2)
    return cam, img, detect_lines(img)


def _true_model_line(cam, ln, names_x, names_y):
    """The model line (name) a detected image line lies on, by the known camera, or None."""
    best = (None, 1.5)
    for name in names_x + names_y:
        court_line = next(c for c in COURT.lines if c.name == name)
        pts = court_line.sample(0.2)
        vis = cam.sees(pts)  # the detection also finds lines seen through the net
        if vis.sum() < 2:
            continue
        uv = cam.project(pts[vis])
        a, b = uv[0], uv[-1]  # the projected model segment (a straight line: no distortion)
        t = np.clip([(p - a) @ (b - a) / ((b - a) @ (b - a)) for p in (ln.p0, ln.p1)], -0.05, 1.05)
        # both ends of the detected line on the projected model segment
        d = max(np.linalg.norm(p - (a + ti * (b - a))) for p, ti in zip((ln.p0, ln.p1), t))
        if d < best[1]:
            best = (name, d)
    return best[0]


def test_family_split_labelling_cameras_and_admissible_include_the_true_labelling(side_view):
    """The families are the two ground directions; the row of the true labelling (its four lines
    assigned to their true model lines) gives a camera within 0.6 m of the truth, passes the
    geometric, height and extent tests, and the best distinct hypothesis is the truth (or twin)."""
    cam, _, ev = side_view
    K0 = intrinsics_prior(W, H, 26.0, None).K
    fam_a, fam_b = _court_families(ev.lines, K0, "", W, H)
    ax, ay = _model_line_sets(COURT)
    names_x, names_y = [n for n, _ in ax], [n for n, _ in ay]
    true = {i: _true_model_line(cam, ev.lines[i], names_x, names_y) for i in fam_a + fam_b}
    for fam in (fam_a, fam_b):
        labels = {true[i] for i in fam if true[i] is not None}
        assert labels <= set(names_x) or labels <= set(names_y), labels  # one direction per family
    lab = _labelling_cameras(ev.lines, fam_a, fam_b, K0, COURT, (0.6, 1.6), (0.3, 15.0))
    ok = _admissible(lab, ev.lines, K0, COURT, None, (0.3, 15.0), W)
    rows = []
    for r in range(len(lab.idx)):
        i, j, k, l_ = lab.idx[r]
        a, b, c, d = lab.mod[r]
        if (true.get(i), true.get(j), true.get(k), true.get(l_)) == (ax[a][0], ax[b][0], ay[c][0], ay[d][0]):
            rows.append(r)
    assert rows, "the true labelling is not among the hypotheses"
    good = [r for r in rows if ok[r]]
    assert good, "the true labelling was filtered out"
    assert min(np.linalg.norm(lab.C[r] - cam.centre) for r in good) < 0.6
    hyps = _best_distinct(lab, np.nonzero(ok)[0], ev, K0, COURT, 4, None, "S_06")
    c0 = hyps[0].camera.centre
    assert min(np.linalg.norm(c0 - cam.centre), np.linalg.norm(c0 * [-1, -1, 1] - cam.centre)) < 0.6
    with pytest.raises(CalibrationError, match="at least 4"):
        _court_families(ev.lines[:3], K0, "camera X: ", W, H)


def test_second_look_in_the_image_finds_a_line_the_mask_half_lost():
    """The true camera of a broadcast view; half of the line pixels of the far baseline erased from
    the mask: its mask support drops to about a half (below RIDGE_LOOK_BELOW, above the refusal
    level), the second look in the image gives it back, and a camera a line spacing off still has
    nothing there."""
    cam = broadcast_camera(40.0, W, H)
    img = render_court(cam, surface="hard", seed=3)
    ev = detect_lines(img)
    pts = next(c for c in COURT.lines if c.name == "far_baseline").sample(0.05)
    uv = cam.project(pts)
    left = uv[: len(uv) // 2]
    mask = ev.mask.copy()
    ys, xs = np.nonzero(mask)
    near_left = np.min(np.linalg.norm(np.stack([xs, ys], 1)[:, None] - left[None], axis=2), axis=1) < 6
    mask[ys[near_left], xs[near_left]] = False
    half = replace(ev, mask=mask)
    without = {c.name: c.support for c in verify_labelling(cam, half).lines}
    assert 0.3 < without["far_baseline"] < RIDGE_LOOK_BELOW
    with_image = {c.name: c.support for c in verify_labelling(cam, half, image=img).lines}
    assert with_image["far_baseline"] > 0.9
    off = cam.with_pose(cam.R_w2c, cam.t_w2c - cam.R_w2c @ np.array([0.0, COURT.y_baseline - COURT.y_service, 0.0]))
    off_lines = {c.name: c.support for c in verify_labelling(off, half, image=img).lines}
    assert off_lines["far_service_line"] < 0.2
