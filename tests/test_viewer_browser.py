"""The session viewer in a real browser (headless Chromium through Playwright), on a synthetic
session whose truth is known: frame-coded videos with VFR, dropped frames and clock drift;
calibration and sync written from the truth (caltennis_data.testing.viewer).

What is asserted, each against an expectation that does not come from the page:
* sync: after seeks, play/pause and frame steps, the frame every view shows (its frame code, read
  from the pixels) is the frame ``MultiViewClipDataset`` returns for that session time;
* court lines: every drawn overlay pixel lies within 2 px of the true camera's projection of the
  court lines (and the lines are drawn along their whole visible length);
* the page's projection with lens distortion equals ``Camera.project``;
* the timeline: clicking a plotted point, or a listed worst frame, seeks there (the worst frame is
  the largest value of ``per_frame.parquet``, read here with pyarrow);
* calibration clicks: clicking the true keypoint pixels and saving gives a points file that
  ``caltennis calibrate --manual`` turns into the true camera;
* the page works from ``file://`` too; screenshots of the main states are saved as artefacts
  (``$CALTENNIS_TEST_ARTIFACTS/viewer`` or pytest's temporary folder).
"""

from __future__ import annotations

import base64
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from caltennis_data.geometry import COURT
from caltennis_data.media.framecode import read_frame_code

#: ~50-90 s on the 2-core machine (most of it generating the synthetic session), so marked slow; CI runs it.
pytestmark = pytest.mark.slow

CHROMIUM = os.environ.get("CALTENNIS_CHROMIUM", "/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

if not Path(CHROMIUM).is_file():
    pytest.skip(
        f"no Chromium at {CHROMIUM} (apt-get install chromium, or set CALTENNIS_CHROMIUM); "
        "the browser tests need a real browser",
        allow_module_level=True,
    )
playwright_api = pytest.importorskip(
    "playwright.sync_api", reason="Playwright is not installed: pip install 'caltennis-data[viewer]'"
)


@pytest.fixture(scope="module")
def fx(synth_cache, tmp_path_factory):
    from caltennis_data.testing.viewer import viewer_session

    return viewer_session(tmp_path_factory.mktemp("viewer-session"), cache=synth_cache)


@pytest.fixture(scope="module")
def built(fx, tmp_path_factory):
    from caltennis_data.viewer import build_viewer

    out = tmp_path_factory.mktemp("viewer-page") / "viewer"
    return build_viewer(fx.dataset, out, predictions=list(fx.predictions.values()), eval_dir=fx.eval_dir)


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory):
    root = os.environ.get("CALTENNIS_TEST_ARTIFACTS")
    out = (Path(root) if root else tmp_path_factory.getbasetemp()) / "viewer"
    out.mkdir(parents=True, exist_ok=True)
    return out


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield b
        b.close()


def _open(browser, url):
    page = browser.new_page(viewport={"width": 1500, "height": 1150}, accept_downloads=True)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("window.viewer && window.viewerReadyMs", timeout=30000)
    page.errors = errors
    return page


@pytest.fixture(scope="module")
def page(browser, built):
    from caltennis_data.viewer import serve_viewer

    server = serve_viewer(built.out_dir, port=0)
    pg = _open(browser, server.url)
    yield pg
    assert pg.errors == [], pg.errors  # no script error in any test
    pg.close()
    server.close()


@pytest.fixture(scope="module")
def loader(fx):
    from caltennis_data.dataset.torch_dataset import MultiViewClipDataset

    return MultiViewClipDataset(fx.dataset, num_frames=1, target_fps=60.0)


def _loader_frames(loader, session_id, q):
    info = loader.clip_info_at(session_id, float(q))
    return {c: int(info.frame_indices[v, 0]) for v, c in enumerate(info.camera_ids)}


def _shown_frames(page, session):
    """Frame code of the frame each view shows (-1 where the page shows no frame)."""
    out = {}
    for v in session["views"]:
        cam, w, h = v["id"], v["width"], v["height"]
        if page.evaluate("viewer.frames()")[cam] < 0:
            out[cam] = -1
            continue
        cw, ch = int(np.ceil(6 * w / 32)) + 1, int(np.ceil(4 * h / 24)) + 1
        rgba = np.frombuffer(base64.b64decode(page.evaluate(f"viewer.grabCorner('{cam}', {cw}, {ch})")), np.uint8)
        frame = np.zeros((h, w, 3), np.uint8)
        frame[:ch, :cw] = rgba.reshape(ch, cw, 4)[..., :3]
        out[cam] = read_frame_code(frame)
    return out


def test_every_view_shows_the_loaders_frame_after_seeks(page, fx, loader):
    session = page.evaluate("viewer.session()")
    t0, t1 = session["span"]
    starts = sorted(v["span"][0] for v in session["views"])
    # inside, at both ends, between two frames of a drifting camera, and before a late camera starts
    times = [
        t0,
        t0 + 0.0123,
        0.5 * (starts[-1] + starts[-2]) if starts[-1] > starts[-2] + 0.05 else t0 + 0.2,
        1.0 + 1 / 120,
        0.5 * (t0 + t1) + 0.004,
        t1 - 0.003,
        t1,
    ]
    seen_empty = 0
    for q in times:
        got = page.evaluate(f"viewer.seek({q!r})")
        assert got == pytest.approx(q, abs=1e-12)
        want = _loader_frames(loader, fx.session_id, q)
        shown = _shown_frames(page, session)
        assert shown == want, f"t={q}: page shows {shown}, the loader returns {want}"
        for cam, f in want.items():  # a view without a frame says so
            if f < 0:
                seen_empty += 1
                assert page.locator(f'.view[data-camera="{cam}"] .noframe').is_visible()
    assert seen_empty > 0


def test_play_pause_and_frame_steps_land_on_the_loaders_frames(page, fx, loader, artefacts):
    session = page.evaluate("viewer.session()")
    page.evaluate("viewer.seek(0.3)")
    page.click("#play")
    page.wait_for_timeout(600)
    page.screenshot(path=str(artefacts / "playing.png"))
    # pause (unless it already reached the end): every view snaps to the loader's frame for that time
    t = page.evaluate("viewer.state.playing ? viewer.pause() : viewer.settled()")
    assert t > 0.35 and not page.evaluate("viewer.state.playing")  # it played, and stopped
    assert _shown_frames(page, session) == _loader_frames(loader, fx.session_id, t)
    step = session["step_s"]
    page.evaluate("viewer.seek(1.0)")
    assert step == pytest.approx(1 / 60, rel=0.02)
    for button, sign in (("#fwd", 1), ("#fwd", 1), ("#back", -1)):
        before = page.evaluate("viewer.state.t")
        page.click(button)
        after = page.evaluate("viewer.settled()")
        assert after - before == pytest.approx(sign * step, abs=1e-9)
        assert _shown_frames(page, session) == _loader_frames(loader, fx.session_id, after)


def _overlay_pixels(page, cam):
    url = page.evaluate(f"document.querySelector('.view[data-camera=\"{cam}\"] canvas').toDataURL()")
    import cv2

    img = cv2.imdecode(np.frombuffer(base64.b64decode(url.split(",", 1)[1]), np.uint8), cv2.IMREAD_UNCHANGED)
    return img[..., 3]  # alpha: what the overlay drew


def test_court_lines_lie_within_2px_of_the_true_projection(page, fx, artefacts):
    import cv2

    page.evaluate("viewer.seek(1.0)")
    for k in ("pose:m0", "pose:m1", "cross:m0", "cross:m1"):
        page.evaluate(f"viewer.setLayer('{k}', false)")
    page.screenshot(path=str(artefacts / "court_lines.png"))
    session = page.evaluate("viewer.session()")
    for v in session["views"]:
        cam = fx.cameras[v["id"]]
        alpha = _overlay_pixels(page, v["id"])
        assert alpha.shape == (cam.height, cam.width)
        drawn = alpha > 48  # a 1-px antialiased line straddling two pixels covers each by about half
        # the true projection, rasterized finely (0.05 m steps), as a distance map
        truth = np.zeros_like(alpha, np.uint8)
        for line in list(COURT.lines) + [None]:
            pts = COURT.net_polyline(200) if line is None else line.sample(0.05)
            uv = cam.project(pts)
            uv = uv[np.isfinite(uv).all(axis=1)]
            ij = np.round(uv).astype(int)
            ok = (ij[:, 0] >= 0) & (ij[:, 0] < cam.width) & (ij[:, 1] >= 0) & (ij[:, 1] < cam.height)
            truth[ij[ok, 1], ij[ok, 0]] = 1
        dist_to_truth = cv2.distanceTransform((1 - truth).astype(np.uint8), cv2.DIST_L2, 5)
        dist_to_drawn = cv2.distanceTransform((~drawn).astype(np.uint8), cv2.DIST_L2, 5)
        assert drawn.sum() > 200
        assert dist_to_truth[drawn].max() <= 2.0, f"{v['id']}: a drawn line pixel is off the true projection"
        # and conversely, the visible true lines are drawn (not just a subset)
        inner = truth.astype(bool)
        inner[:3], inner[-3:], inner[:, :3], inner[:, -3:] = False, False, False, False
        assert np.quantile(dist_to_drawn[inner], 0.99) <= 2.0, f"{v['id']}: part of the court is not drawn"
    for k in ("pose:m0", "pose:m1", "cross:m0"):
        page.evaluate(f"viewer.setLayer('{k}', true)")
    page.screenshot(path=str(artefacts / "overlays.png"))


def test_page_projection_with_distortion_equals_camera_project(page, fx):
    cam = next(iter(fx.cameras.values()))
    cam = cam.with_intrinsics(cam.K, (0.05, -0.01, 0.001, -0.002, 0.003))
    pts = np.array([[x, y, z] for x in (-5.0, 0.0, 4.1) for y in (-11.0, 0.0, 6.4) for z in (0.0, 1.0)])
    want = cam.project(pts)
    d = {"K": cam.K.tolist(), "dist": list(cam.dist), "R_w2c": cam.R_w2c.tolist(), "t_w2c": cam.t_w2c.tolist()}
    got = np.array(
        page.evaluate("([c, pts]) => pts.map(p => viewer.project(c, p[0], p[1], p[2]))", [d, pts.tolist()]), float
    )
    np.testing.assert_allclose(got, want, atol=1e-9)


def test_timeline_click_and_worst_frames_seek(page, fx, artefacts):
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    page.evaluate("viewer.seek(0.1)")
    tab = pq.read_table(fx.eval_dir / "per_frame.parquet")
    tab = tab.filter(pc.is_finite(tab["translation_m"]))
    worst = tab.take([int(np.argmax(tab["translation_m"].to_numpy()))]).to_pylist()[0]
    page.locator("#worst li").first.click()
    assert page.evaluate("viewer.settled()") == pytest.approx(worst["time_s"], abs=1e-9)
    # click on a plotted point: the plot's own mapping gives its pixel, the seek must land on its time
    xs = page.evaluate("viewer.timeline().data[0]")
    target = xs[len(xs) // 3]
    box = page.evaluate(f"""(() => {{ const u = viewer.timeline(), r = u.over.getBoundingClientRect();
        return [r.left + u.valToPos({target!r}, 'x'), r.top + r.height / 2]; }})()""")
    page.mouse.move(box[0], box[1])
    page.mouse.click(box[0], box[1])
    assert page.evaluate("viewer.settled()") == pytest.approx(target, abs=1e-9)
    page.screenshot(path=str(artefacts / "timeline_seek.png"), full_page=True)
    # another metric loads lazily and lists its own worst frames
    pose = tab.filter(pc.is_finite(tab["pose_m"]))
    worst_pose = pose.take([int(np.argmax(pose["pose_m"].to_numpy()))]).to_pylist()[0]
    page.select_option("#metric", "pose_m")
    page.wait_for_function(
        f"document.querySelector('#worst li') && "
        f"Math.abs(document.querySelector('#worst li').dataset.time - {worst_pose['time_s']!r}) < 1e-9"
    )


def test_calibration_clicks_round_trip_through_calibrate_manual(page, fx, tmp_path, artefacts):
    from caltennis_data.cli.main import main
    from caltennis_data.geometry import load_camera
    from caltennis_data.geometry.rotations import rotation_angle_between

    cam_id = "E_03" if "E_03" in fx.cameras else next(iter(fx.cameras))
    cam = fx.cameras[cam_id]
    page.evaluate("viewer.seek(1.0)")
    page.click("#calib-toggle")
    page.select_option("#calib-camera", cam_id)
    view = page.locator(f'.view[data-camera="{cam_id}"] canvas')
    rect = view.bounding_box()
    names = [n for n in COURT.keypoint_names if cam.sees(COURT.keypoint(n)[None], margin=8)[0]]
    assert len(names) >= 6
    for n in names:
        u, v = cam.project(COURT.keypoint(n)[None])[0]
        page.select_option("#calib-keypoint", n)
        page.mouse.click(
            rect["x"] + (u + 0.5) * rect["width"] / cam.width, rect["y"] + (v + 0.5) * rect["height"] / cam.height
        )
    page.screenshot(path=str(artefacts / "calibration_clicks.png"))
    with page.expect_download() as dl:
        page.click("#calib-save")
    points = tmp_path / "manual_points.json"
    dl.value.save_as(points)
    saved = json.loads(points.read_text())
    assert set(saved["cameras"]) == {cam_id} and set(saved["cameras"][cam_id]["points"]) == set(names)
    page.click("#calib-toggle")
    rec = tmp_path / "rec"
    shutil.copytree(fx.recording, rec, ignore=shutil.ignore_patterns("calib"))
    out = tmp_path / "calib"
    assert (
        main(["calibrate", str(rec), "--camera", cam_id, "--manual", str(points), "--out", str(out), "--no-pictures"])
        == 0
    )
    est = load_camera(out / f"{cam_id}.json")
    assert est.quality.method == "manual"
    # clicks are quantized to the page's pixels (here ~0.3 px of the 480x270 video): the manual
    # path's accuracy for sub-pixel clicks at this resolution
    assert np.linalg.norm(est.centre - cam.centre) < 0.25
    assert np.degrees(rotation_angle_between(est.R_w2c, cam.R_w2c)) < 0.3
    assert abs(est.focal_px / cam.focal_px - 1) < 0.02


def test_page_opens_from_the_file_system(browser, built, fx, loader, artefacts):
    pg = _open(browser, built.index.as_uri())
    try:
        session = pg.evaluate("viewer.session()")
        for k in ("court", "pose:m0", "pose:m1", "cross:m0"):
            pg.evaluate(f"viewer.setLayer('{k}', false)")
        q = 0.77
        pg.evaluate(f"viewer.seek({q})")
        want = _loader_frames(loader, fx.session_id, q)
        import cv2

        for v in session["views"]:  # file:// pixels cannot be read by the page; a screenshot can
            if want[v["id"]] < 0:
                assert pg.locator(f'.view[data-camera="{v["id"]}"] .noframe').is_visible()
                continue
            shot = pg.locator(f'.view[data-camera="{v["id"]}"] video').screenshot()
            img = cv2.imdecode(np.frombuffer(shot, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
            assert read_frame_code(np.ascontiguousarray(img)) == want[v["id"]]
        for k in ("court", "pose:m0", "pose:m1", "cross:m0"):
            pg.evaluate(f"viewer.setLayer('{k}', true)")
        pg.screenshot(path=str(artefacts / "file_url.png"), full_page=True)
        assert pg.errors == []
    finally:
        pg.close()
