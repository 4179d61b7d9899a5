"""One court frame per session (calibration/session_frame.py), against known cameras.

The court is symmetric under a half turn about Z: each camera's solve is right as it is or as its
twin. The scenes here are filmed by known cameras with camera ids outside the protocol
(cam1...cam6), two people walking on court seen by all of them at the same times, each camera
starting at its own moment (unknown to the tools). The truth (the cameras, the starts) is only
read by the tests.
"""

import json

import numpy as np
import pytest

from caltennis_data.calibration.background import median_background, read_spread_frames
from caltennis_data.calibration.match import ROT_Z_180
from caltennis_data.calibration.pipeline import CalibrationResult
from caltennis_data.calibration.session_frame import (
    FrameTie,
    settle_cameras,
    settle_session_frame,
    twin_result,
)
from caltennis_data.errors import FormatError
from caltennis_data.geometry.court import COURT
from caltennis_data.geometry.intrinsics import intrinsics_prior
from caltennis_data.geometry.rotations import rotation_angle_between
from caltennis_data.media import write_video
from caltennis_data.testing.calibration import camera_for, draw_people, render_court

PROTOCOL_IDS = ["W_01", "W_02", "E_03", "E_04", "N_05", "S_06"]
COLOURS = [(200, 40, 40), (250, 200, 30)]
#: When each camera started filming (session seconds): unknown to the tools.
STARTS = [0.0, 0.23, -0.31, 0.42, 0.12, -0.18]


def people_at(t: float) -> np.ndarray:
    """Two people moving: one at the net on the near half, one behind the far baseline."""
    return np.array(
        [
            [1.5 + 2.5 * np.sin(2 * np.pi * t / 1.7), -3.5 + 1.0 * np.sin(2 * np.pi * t / 2.3)],
            [-3.0 + 2.0 * np.sin(2 * np.pi * t / 1.3 + 1.0), 10.5 + 1.5 * np.cos(2 * np.pi * t / 1.9)],
        ]
    )


def true_cameras(width, height, n=6, seed=0):
    """The protocol's 6-camera layout, perturbed, under ids cam1...camN."""
    out = {}
    for k, pid in enumerate(PROTOCOL_IDS[:n]):
        cam = camera_for(pid, width, height, perturb_m=0.4, perturb_deg=1.0, seed=seed + k)
        out[f"cam{k + 1}"] = cam.__class__(**{**cam.__dict__, "camera_id": f"cam{k + 1}"})
    return out


def write_sync(folder, cams):
    """The sync.json `caltennis sync` would write: each camera's true start (session = PTS + offset)."""
    cameras = {
        c: {
            "offset_s": STARTS[k] - STARTS[0],
            "drift_ppm": 0.0,
            "confidence": 1.0,
            "method": "audio",
            "synchronized": True,
        }
        for k, c in enumerate(cams)
    }
    doc = {"type": "caltennis.sync", "schema_version": 1, "reference": next(iter(cams)), "cameras": cameras}
    (folder / "sync.json").write_text(json.dumps(doc))


def write_session(folder, cams, *, seconds=3.0, fps=10.0, people=True, placements=None, sync=True):
    """Videos cam<k>.mov (no capture dates), a session.json and (``sync``) a sync.json; returns the video paths."""
    folder.mkdir(parents=True, exist_ok=True)
    videos = {}
    for k, (cid, cam) in enumerate(cams.items()):
        court = render_court(cam, seed=k, noise=0.0)
        rng = np.random.default_rng(k)
        n = int(round(seconds * fps))
        frames = []
        for i in range(n):
            img = draw_people(court, cam, people_at(STARTS[k] + i / fps), COLOURS) if people else court
            frames.append(np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8))
        videos[cid] = folder / f"{cid}.mov"
        write_video(
            videos[cid],
            frames,
            [i / fps for i in range(n)],
            crf=12,
            video_metadata={"com.apple.quicktime.camera.focal_length.35mm_equivalent": "24.00mm"},
        )
    write_notes(folder, cams, placements, sync=sync)
    return videos


def write_notes(folder, cams, placements=None, *, sync=True):
    """The recording folder's session.json (with ``placements`` declared) and (``sync``) its sync.json."""
    folder.mkdir(parents=True, exist_ok=True)
    notes = {"type": "caltennis.session_notes", "cameras": list(cams)}
    if placements is not None:
        notes["camera_placements"] = placements
    (folder / "session.json").write_text(json.dumps(notes))
    if sync:
        write_sync(folder, cams)


def result_for(cid, cam):
    """A calibration result of a known camera: its visible keypoints named as the camera sees them."""
    names = [n for n in COURT.keypoint_names if cam.sees(COURT.keypoint(n)[None], margin=2)[0]]
    kp = {n: tuple(cam.project(COURT.keypoint(n)[None])[0]) for n in names}
    return CalibrationResult(
        camera_id=cid,
        camera=cam,
        rmse_px=0.3,
        line_rmse_px=0.3,
        n_points=len(kp),
        n_lines=6,
        focal_prior_ratio=1.0,
        confidence=0.9,
        method="court_lines",
        intrinsics=intrinsics_prior(cam.width, cam.height, 24.0),
        keypoints=kp,
        line_support={"far_baseline": 0.9, "left_doubles_sideline": 0.8},
    )


def same_pose(a, b, tol_m=0.05, tol_deg=0.2):
    return (
        np.linalg.norm(a.centre - b.centre) < tol_m and np.degrees(rotation_angle_between(a.R_w2c, b.R_w2c)) < tol_deg
    )


def frame_of(results, truth):
    """Per camera: "truth" (in the true frame), "twin" (in its mirror) or "other"."""
    out = {}
    for cid, cam in truth.items():
        got = results[cid].camera
        twin = cam.with_pose(cam.R_w2c @ ROT_Z_180, cam.t_w2c)
        out[cid] = "truth" if same_pose(got, cam) else ("twin" if same_pose(got, twin) else "other")
    return out


def keypoints_named_right(res):
    """Each keypoint name is the model point the result's camera projects onto its pixel."""
    for name, px in res.keypoints.items():
        proj = res.camera.project(COURT.keypoint(name)[None])[0]
        if np.hypot(*(proj - np.asarray(px))) > 0.5:
            return False
    return True


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """6 known cameras (cam1..cam6) at 960x540, each solve given as itself or as its twin."""
    root = tmp_path_factory.mktemp("session-frame")
    truth = true_cameras(960, 540)
    videos = write_session(root / "rec", truth)
    backgrounds = {c: median_background(read_spread_frames(v, 9)[0]) for c, v in videos.items()}
    # What per-camera solves without protocol ids give: some cameras in the mirrored convention.
    turn = {"cam1": True, "cam2": False, "cam3": True, "cam4": False, "cam5": True, "cam6": False}
    solved = {c: (twin_result(result_for(c, cam)) if turn[c] else result_for(c, cam)) for c, cam in truth.items()}
    return root, truth, videos, backgrounds, solved


def test_twin_result_turns_pose_and_names():
    cam = camera_for("W_02", 640, 360)
    res = result_for("cam2", cam)
    tw = twin_result(res)
    assert np.allclose(tw.camera.centre, ROT_Z_180 @ cam.centre)
    assert tw.end_for_end_flipped and keypoints_named_right(tw) and keypoints_named_right(res)
    assert set(tw.line_support) == {"near_baseline", "right_doubles_sideline"}
    back = twin_result(tw)
    assert same_pose(back.camera, cam, 1e-9, 1e-9) and dict(back.keypoints) == dict(res.keypoints)


@pytest.mark.slow
def test_feet_settle_one_frame(scene):
    root, truth, videos, backgrounds, solved = scene
    assert set(frame_of(solved, truth).values()) == {"truth", "twin"}  # the split to repair
    out, frame = settle_session_frame(root / "rec", solved, videos=videos, backgrounds=backgrounds)
    where = frame_of(out, truth)
    assert len(set(where.values())) == 1 and "other" not in where.values(), where
    assert frame.untied == () and frame.conflicts == ()
    assert all(frame.tied_by[c] in ("feet", "reference") for c in truth)
    assert all(keypoints_named_right(r) for r in out.values())
    assert all(r.camera.quality.session_frame.tied for r in out.values())
    assert not any(r.warnings for r in out.values())


@pytest.mark.slow
def test_declared_placement_settles_the_true_frame(scene, tmp_path):
    root, truth, videos, backgrounds, solved = scene
    rec = tmp_path / "rec"
    # Rough placements (metres off) for three cameras, one by a protocol id; feet tie the rest.
    placements = {
        "cam1": {"position_m": [-12.0, 8.0]},
        "cam4": {"protocol_camera": "E_04"},
        "cam5": {"position_m": [-1.0, 21.0]},
    }
    write_notes(rec, truth, placements)
    out, frame = settle_session_frame(rec, solved, videos=videos, backgrounds=backgrounds)
    assert set(frame_of(out, truth).values()) == {"truth"}
    assert frame.tied_by["cam1"] == frame.tied_by["cam4"] == frame.tied_by["cam5"] == "declared"
    assert frame.untied == () and frame.conflicts == ()
    # Declarations alone (no videos: no feet) settle exactly the declared cameras.
    out, frame = settle_session_frame(rec, solved)
    where = frame_of(out, truth)
    assert where["cam1"] == where["cam4"] == where["cam5"] == "truth"
    assert set(frame.untied) == {"cam2", "cam3", "cam6"}
    for c in ("cam2", "cam3", "cam6"):
        assert out[c].camera.quality.session_frame.tied is False
        assert any("cannot be tied" in w for w in out[c].warnings)
    # Without sync.json the feet are not compared (it says so), however many videos there are.
    (rec / "sync.json").unlink()
    out, frame = settle_session_frame(rec, solved, videos=videos, backgrounds=backgrounds)
    assert set(frame.untied) == {"cam2", "cam3", "cam6"}
    assert all("run `caltennis sync RECORDING`" in w for c in frame.untied for w in out[c].warnings)


@pytest.mark.slow
def test_contradicting_declaration_is_loud(scene, tmp_path):
    root, truth, videos, backgrounds, solved = scene
    rec = tmp_path / "rec"
    # cam1 declared right, cam2 declared at its mirror: the feet between them contradict.
    placements = {"cam1": {"protocol_camera": "W_01"}, "cam2": {"position_m": [13.5, 6.0]}}
    write_notes(rec, truth, placements)
    out, frame = settle_session_frame(rec, solved, videos=videos, backgrounds=backgrounds)
    assert frame.conflicts and any("contradicts" in w for w in frame.warnings)
    assert any("contradicts" in w for c in out for w in out[c].warnings)


def test_no_shared_evidence_is_loud(tmp_path):
    truth = true_cameras(480, 270, n=3, seed=3)
    videos = write_session(tmp_path / "rec", truth, seconds=1.0, people=False)
    backgrounds = {c: median_background(read_spread_frames(v, 3)[0]) for c, v in videos.items()}
    solved = {c: result_for(c, cam) for c, cam in truth.items()}
    out, frame = settle_session_frame(tmp_path / "rec", solved, videos=videos, backgrounds=backgrounds)
    assert len(frame.untied) == 2 and frame.tied_by[next(c for c in truth if c not in frame.untied)] == "reference"
    for c in frame.untied:
        assert out[c].camera.quality.session_frame.to_json() == {
            "tied": False,
            "tied_by": None,
            "tied_to": None,
            "turned": False,
        }
        assert any("cannot be tied" in w for w in out[c].warnings)
    # One camera alone is its own session frame: nothing to warn about.
    one, f1 = settle_session_frame(tmp_path / "rec", {"cam1": solved["cam1"]}, videos=videos, backgrounds=backgrounds)
    assert f1.untied == () and not one["cam1"].warnings


def test_settle_cameras_spanning_choice():
    ties = [
        FrameTie("a", None, True, "declared", 20.0, "a declared"),
        FrameTie("a", "b", True, "feet", 3.0, "feet a-b"),
        FrameTie("b", "c", False, "feet", 2.0, "feet b-c"),
        FrameTie("a", "c", False, "feet", 0.5, "weak feet a-c"),  # contradicts the two stronger
    ]
    f = settle_cameras(["a", "b", "c", "d"], ties)
    assert set(f.turned) == {"a"}  # a turned to the court; b, c opposite to a's solve = as solved
    assert f.tied_by == {"a": "declared", "b": "feet", "c": "feet"}  # d: no evidence at all
    assert f.tied_to["c"] == "b" and f.untied == ("d",)
    assert len(f.conflicts) == 1 and "weak feet a-c" in f.conflicts[0]
    assert set(f.camera_warnings) == {"a", "c", "d"}


def test_declared_placements_are_validated(tmp_path):
    from caltennis_data.recording import read_session_notes

    p = tmp_path / "session.json"
    bad = {
        "cameras": ["cam1", "cam2"],
        "camera_placements": {"cam1": {"position_m": [-130, 6]}, "cam3": {"position_m": [1, 2]}, "cam2": {"at": 1}},
    }
    p.write_text(json.dumps(bad))
    with pytest.raises(FormatError) as err:
        read_session_notes(p)
    msg = str(err.value)
    assert str(p) in msg and "camera_placements['cam1'].position_m" in msg and "'cam3' is not in 'cameras'" in msg
    assert "camera_placements['cam2'] must be" in msg
    p.write_text(
        json.dumps({"cameras": ["cam1"], "camera_placements": {"cam1": {"position_m": [-13.5, float("nan")]}}})
    )
    with pytest.raises(FormatError, match="position_m must be"):
        read_session_notes(p)
    # An unknown protocol id is named when the placement is used.
    p.write_text(json.dumps({"cameras": ["cam1"], "camera_placements": {"cam1": {"protocol_camera": "Q_9"}}}))
    res = {"cam1": result_for("cam1", camera_for("W_01", 320, 180))}
    with pytest.raises(FormatError, match=r"camera_placements\['cam1'\].protocol_camera 'Q_9'"):
        settle_session_frame(tmp_path, res)


@pytest.mark.slow
def test_calibrate_recording_puts_cam1_to_cam6_in_one_frame(scene, tmp_path):
    """The measured bug: ids outside the protocol, each camera solved alone, the cameras beyond the
    net in the mirrored convention. Through calibrate_recording, with sync.json as `caltennis sync`
    writes it. (Per-camera solves without protocol ids do not all succeed at 960x540: three of
    the six failed here at the time of writing; the test needs calibrated cameras at both ends,
    else it would prove nothing.)"""
    from caltennis_data.calibration import calibrate_recording
    from caltennis_data.geometry.camera import load_camera

    root, truth, videos, backgrounds, _ = scene
    out = tmp_path / "calib"
    results = calibrate_recording(root / "rec", out_dir=out, pictures=False)
    done = [c for c, r in results.items() if isinstance(r, CalibrationResult)]
    assert len(done) >= 3 and {np.sign(truth[c].centre[1]) for c in done} == {-1.0, 1.0}, results
    where = {}
    for c in done:  # calibrated, not exact: compare with a calibration's accuracy
        cam, got = truth[c], results[c].camera
        twin = cam.with_pose(cam.R_w2c @ ROT_Z_180, cam.t_w2c)
        where[c] = "truth" if same_pose(got, cam, 0.4, 0.6) else ("twin" if same_pose(got, twin, 0.4, 0.6) else "other")
    assert len(set(where.values())) == 1 and "other" not in where.values(), where
    for c in done:
        r = results[c]
        saved = load_camera(out / f"{c}.json")
        assert np.allclose(saved.centre, r.camera.centre) and saved.quality.session_frame.tied is True
        for name, px in r.keypoints.items():  # the names follow the (turned) camera
            assert np.hypot(*(r.camera.project(COURT.keypoint(name)[None])[0] - px)) < 3.0, (c, name)
    # One declared placement puts the whole session in the true frame.
    rec = tmp_path / "rec"
    placements = {"cam6": {"protocol_camera": "S_06"}}
    write_notes(rec, truth, placements)
    settled, frame = settle_session_frame(rec, results, videos=videos, backgrounds=backgrounds)
    assert all(same_pose(settled[c].camera, truth[c], 0.4, 0.6) for c in done) and frame.untied == ()


def test_cameras_recalibrated_alone_must_tie_to_the_court():
    ties = [FrameTie("a", "b", False, "feet", 3.0, "feet a-b"), FrameTie("c", None, False, "protocol", 20.0, "c")]
    f = settle_cameras(["a", "b", "c"], ties, earlier=2)  # two more cameras were calibrated before
    assert set(f.untied) == {"a", "b"} and f.tied_by["c"] == "protocol"
    f = settle_cameras(["a"], [], earlier=1)  # one camera recalibrated alone, no court evidence
    assert f.untied == ("a",)
    assert settle_cameras(["a"], []).untied == ()  # a one-camera session is its own frame
