"""The choice among refined candidates: a refuted quick winner is a loud failure, whatever survives.

A synthetic broadcast view with a known camera. The quick stage is made to rank a known wrong
labelling first (the court moved by the service-line-to-baseline spacing, which the per-line
check refutes); the final refinements and every gate are the real ones. The true labelling,
refined, passes every gate, and still is not returned: a score that ranked a contradicted
labelling first does not get to choose the next one (on real pictures with a focal prior 35 %
off, taking the survivor returned wrong cameras).
"""

import numpy as np
import pytest

from caltennis_data.calibration import calibrate_image, pipeline
from caltennis_data.calibration.candidates import audit_candidates
from caltennis_data.calibration.match import Hypothesis
from caltennis_data.calibration.settings import CalibrationSettings, RefineSettings
from caltennis_data.calibration.solve import SolveResult, keypoint_lines
from caltennis_data.errors import CalibrationError
from caltennis_data.geometry.court import COURT
from caltennis_data.geometry.intrinsics import intrinsics_prior
from caltennis_data.testing.calibration import render_court
from caltennis_data.testing.court_decoys import broadcast_camera

W, H = 960, 540


def _shifted(cam, dx, dy):
    c = cam.centre + np.array([dx, dy, 0.0])
    return cam.with_pose(cam.R_w2c, -cam.R_w2c @ c)


def _as_fit(cam, score):
    """A refined fit that keeps ``cam``: its keypoints where it projects them, a tight RMSE."""
    names = [k for k in keypoint_lines() if cam.sees(COURT.keypoint(k)[None])[0]]
    uv = cam.project(COURT.keypoints(names))
    inside = [n for n, (u, v) in zip(names, uv) if 0 <= u < W and 0 <= v < H]
    return SolveResult(
        camera=cam,
        rmse_px=0.3,
        line_rmse_px=0.3,
        n_points=len(inside),
        n_lines=9,
        focal_prior_ratio=1.0,
        at_focal_bound=False,
        coverage=0.95,
        explained=0.95,
        score=score,
        keypoints={n: tuple(p) for n, p in zip(names, uv) if n in inside},
        lines_used=tuple(ln.name for ln in COURT.lines),
    )


@pytest.fixture(scope="module")
def view():
    cam = broadcast_camera(40.0, W, H)
    return cam, render_court(cam, surface="hard", seed=3)


def _run(monkeypatch, view, wrong_cams, with_true: bool):
    """calibrate_image whose quick stage ranks ``wrong_cams`` first (each refines to itself, scoring 0.9)
    and then, if ``with_true``, the true camera 0.3 m off (really refined)."""
    cam, img = view
    start = _shifted(cam, 0.3, -0.2)
    starts = list(wrong_cams) + ([start] if with_true else [])
    monkeypatch.setattr(
        pipeline, "search_hypotheses", lambda *a, **k: [Hypothesis(c, 10.0 - i, (), ()) for i, c in enumerate(starts)]
    )
    real = pipeline.refine_camera

    def refine(ev, init, K0, settings=RefineSettings(), **kw):
        for i, w in enumerate(wrong_cams):
            if init is w or np.allclose(init.centre, w.centre, atol=1e-9):
                return _as_fit(w, 0.9 - 0.01 * i)  # a wrong labelling that its refinement keeps
        if settings.max_pixels == 2000:  # the quick stage: keep the start, rank it last
            return _as_fit(init, 0.5)
        return real(ev, init, K0, settings, **kw)

    monkeypatch.setattr(pipeline, "refine_camera", refine)
    settings = CalibrationSettings(through_net=False, focal_bounds=(0.7, 1.4))
    return cam, lambda: calibrate_image(img, camera_id="view", prior=intrinsics_prior(W, H, 40.0), settings=settings)


def test_a_refuted_quick_winner_is_a_loud_failure_naming_the_labelling_that_survives(monkeypatch, view):
    cam, _ = view
    wrong = _shifted(cam, 0.0, COURT.y_baseline - COURT.y_service)  # service lines on the baselines
    truth, run = _run(monkeypatch, view, [wrong], with_true=True)
    with audit_candidates() as records, pytest.raises(CalibrationError) as exc:
        run()
    msg = str(exc.value)
    assert "refuted" in msg and "does not show" in msg, msg
    assert "1 other labelling(s) pass the gates" in msg and "--manual" in msg, msg
    # The survivor named is the true camera (position to 0.1 m as printed).
    x, y, z = (float(v) for v in msg.split("pass the gates")[1].split("camera at (")[1].split(")")[0].split(", "))
    assert np.linalg.norm(np.array([x, y, z]) - truth.centre) < 0.35, (x, y, z, truth.centre)
    # The audit saw both: the wrong one refuted by a line it predicts and the image lacks, the true one passing.
    by_rank = {r.rank: r for r in records}
    assert by_rank[0].refusal is not None and "does not show" in by_rank[0].refusal, by_rank[0]
    assert by_rank[1].refusal is None and np.linalg.norm(by_rank[1].camera.centre - truth.centre) < 0.3


def test_every_candidate_refuted_is_a_loud_failure_naming_them(monkeypatch, view):
    cam, _ = view
    spacing = COURT.y_baseline - COURT.y_service
    wrong = [_shifted(cam, 0.0, spacing), _shifted(cam, COURT.x_doubles - COURT.x_singles, 0.0)]
    _, run = _run(monkeypatch, view, wrong, with_true=False)
    with pytest.raises(CalibrationError, match="other 1 candidate labelling.*refused too: camera at") as exc:
        run()
    assert "does not show" in str(exc.value)


def test_two_survivors_are_a_loud_failure_naming_both(monkeypatch, view):
    # After the refuted winner, two different cameras survive every gate with the same score: the
    # true one, and one 0.6 m further back along its axis (a different solution, with its lines
    # still within reach at 32 m). Neither may be chosen, and both are named.
    from dataclasses import replace as dc_replace

    cam, _ = view
    wrong = _shifted(cam, 0.0, COURT.y_baseline - COURT.y_service)
    back = cam.R_w2c.T @ np.array([0.0, 0.0, -0.6])
    other_start = _shifted(cam, 0.0, -3.0)  # a start of its own (3 m from the true camera's)
    _, run = _run(monkeypatch, view, [wrong], with_true=True)
    inner = pipeline.refine_camera
    true_fit = []

    def refine(ev, init, K0, settings=RefineSettings(), **kw):
        if init is other_start:
            if settings.max_pixels == 2000:
                return _as_fit(init, 0.49)
            moved = true_fit[-1].camera.with_pose(
                true_fit[-1].camera.R_w2c, -true_fit[-1].camera.R_w2c @ (true_fit[-1].camera.centre + back)
            )
            return dc_replace(true_fit[-1], camera=moved)
        out = inner(ev, init, K0, settings, **kw)
        if settings.max_pixels != 2000 and out.score < 0.9:  # the true camera's full refinement
            true_fit.append(out)
        return out

    monkeypatch.setattr(pipeline, "refine_camera", refine)
    hyps = pipeline.search_hypotheses()
    monkeypatch.setattr(pipeline, "search_hypotheses", lambda *a, **k: hyps + [Hypothesis(other_start, 1.0, (), ())])
    with pytest.raises(CalibrationError, match="refuted.*2 other labelling.*pass the gates.*camera at.* vs camera at"):
        run()


def test_a_refusal_is_shortened_at_its_advice_not_inside_a_parenthesis():
    exc = CalibrationError(
        "camera X1: 36% of long lines unexplained (2 lines; 1 inside the court); calibrate with --manual"
    )
    assert exc.reason("camera X1") == "36% of long lines unexplained (2 lines; 1 inside the court)"
    assert CalibrationError("camera X1: no court lines").reason("camera X1") == "no court lines"
