"""Court and camera geometry against independent references (ITF table, OpenCV)."""

import json

import cv2
import numpy as np
import pytest

from caltennis_data.errors import FormatError
from caltennis_data.geometry import (
    COURT,
    CalibrationQuality,
    Camera,
    CourtModel,
    focal_px_from_35mm,
    intrinsics_prior,
    load_camera,
    save_camera,
)
from caltennis_data.geometry.rotations import axis_angle_to_matrix, look_at, matrix_to_axis_angle


def test_court_keypoints_match_itf_outer_edge_table():
    # ITF Technical Booklet Table 5, outer edges: doubles 10.973, singles 8.233, baselines 23.774 apart,
    # service lines 6.401 from the net. Our keypoints are line centres, w/2 inside.
    court = CourtModel(line_width=0.05, baseline_width=0.10)
    w, wb = 0.05, 0.10
    assert court.keypoint("far_baseline_x_right_doubles") == pytest.approx([10.973 / 2 - w / 2, 23.774 / 2 - wb / 2, 0])
    assert court.keypoint("near_baseline_x_left_singles") == pytest.approx(
        [-(8.233 / 2 - w / 2), -(23.774 / 2 - wb / 2), 0]
    )
    assert court.keypoint("near_t") == pytest.approx([0, -(6.401 - w / 2), 0])
    assert court.keypoint("net_post_right_top") == pytest.approx([10.973 / 2 + 0.914, 0, 1.07])
    assert court.keypoint("net_centre_top")[2] == pytest.approx(0.914)
    # Outer edge of the doubles sideline to the outer edge of the other: 10.973.
    ln = court.line("left_doubles_sideline")
    assert 2 * (abs(ln.start[0]) + ln.width / 2) == pytest.approx(10.973)
    # Diagonal of the doubles court to the outer corners: 26.184 m (Table 5).
    assert np.hypot(10.973, 23.774) == pytest.approx(26.184, abs=2e-3)


def test_court_is_180_degree_symmetric():
    pts = COURT.keypoints()
    rotated = pts * np.array([-1, -1, 1])
    d = np.linalg.norm(rotated[:, None] - pts[None], axis=2).min(axis=1)
    assert d.max() < 1e-12


def test_projection_matches_opencv_with_distortion():
    rng = np.random.default_rng(0)
    cam = Camera.from_look_at([-13.5, -6, 1.65], [0, -6, 0], 1222.0)
    cam = cam.with_intrinsics(cam.K, dist=(-0.05, 0.01, 0.001, -0.0005, 0.002))
    pts = rng.uniform([-6, -12, 0], [6, 0, 2], size=(200, 3))
    ours = cam.project(pts)
    rvec, _ = cv2.Rodrigues(cam.R_w2c)
    ref, _ = cv2.projectPoints(pts, rvec, cam.t_w2c, cam.K, np.array(cam.dist))
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-6)


def test_unproject_and_ground_intersection_invert_projection():
    cam = Camera.from_look_at([3, -19, 1.65], [0, -6, 0], 1300.0).with_intrinsics(
        np.array([[1300.0, 0, 955], [0, 1300.0, 541], [0, 0, 1]]), dist=(-0.03, 0.0, 0.0, 0.0, 0.0)
    )
    pts = np.array([[1.0, -8.0, 0.0], [-4.0, -11.0, 0.0], [5.0, -2.0, 0.0]])
    back = cam.backproject_to_plane(cam.project(pts))
    np.testing.assert_allclose(back, pts, atol=1e-5)


def test_camera_centre_axis_and_footprint():
    cam = Camera.from_look_at([0, -20, 1.65], [0, 0, 0], 1222.0)
    np.testing.assert_allclose(cam.centre, [0, -20, 1.65], atol=1e-12)
    axis = np.array([0, 20, -1.65]) / np.linalg.norm([0, 20, -1.65])
    np.testing.assert_allclose(cam.optical_axis, axis, atol=1e-12)
    fp = cam.ground_footprint(max_range=60)
    # The bottom image edge meets the ground where the ray 23.85 deg below the axis does.
    vfov_half = np.arctan((1080 - 1) / 2 / 1222.0)
    pitch = np.arctan2(1.65, 20)
    near = 1.65 / np.tan(pitch + vfov_half)
    assert fp[:, 1].min() == pytest.approx(-20 + near, abs=0.05)
    assert np.hypot(*(fp - cam.centre[:2]).T).max() <= 60 + 1e-6


def test_camera_json_round_trip_and_legacy_files(tmp_path):
    cam = Camera.from_look_at([13.5, 6, 1.65], [0, 6, 0], 1250.0, camera_id="E_03").with_quality(rmse_px=0.7)
    path = save_camera(cam, tmp_path / "calib" / "E_03.json")
    back = load_camera(path)
    np.testing.assert_array_equal(back.K, cam.K)
    np.testing.assert_array_equal(back.R_w2c, cam.R_w2c)
    np.testing.assert_array_equal(back.t_w2c, cam.t_w2c)
    assert back.quality.rmse_px == 0.7 and back.camera_id == "E_03" and back.extra == {}
    # The files circulating for CalTennis carry only K, R_w2c, t_w2c.
    legacy = tmp_path / "X1.json"
    legacy.write_text(json.dumps({"K": cam.K.tolist(), "R_w2c": cam.R_w2c.tolist(), "t_w2c": cam.t_w2c.tolist()}))
    old = load_camera(legacy, width=1920, height=1080)
    assert old.camera_id == "X1" and old.dist == ()
    with pytest.raises(FormatError, match="width"):
        load_camera(legacy)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(FormatError, match="bad.json"):
        load_camera(bad)


def _flat_calibration(cam: Camera, **fields) -> dict:
    """A calibration JSON object as files of schema version 1 hold it: every field at the top."""
    return {
        "type": "caltennis.camera",
        "schema_version": 1,
        "camera_id": cam.camera_id,
        "K": cam.K.tolist(),
        "dist": [],
        "R_w2c": cam.R_w2c.tolist(),
        "t_w2c": cam.t_w2c.tolist(),
        "width": cam.width,
        "height": cam.height,
        **fields,
    }


def test_calibration_quality_and_clock_fields_are_typed_and_written_back_unchanged(tmp_path):
    cam = Camera.from_look_at([13.5, 6, 1.65], [0, 6, 0], 1250.0, camera_id="E_03")
    quality = dict(
        rmse_px=0.4321,
        method="court_lines",
        intrinsics_source="metadata",
        frames_used=5,
        n_points=14,
        n_lines=9,
        focal_prior_ratio=1.01234,
        confidence=0.9876,
        principal_point_estimated=False,
        session_frame={"tied": True, "tied_by": "feet", "tied_to": "cam2", "turned": True},
    )
    written = _flat_calibration(cam, offset_s=-0.25, drift_ppm=3.5, **quality, vendor_note="kept")
    path = tmp_path / "E_03.json"
    path.write_text(json.dumps(written, indent=2) + "\n")
    with pytest.warns(UserWarning, match=r"\['vendor_note'\]"):  # only the unknown key is named
        back = load_camera(path)
    assert back.quality == CalibrationQuality(**quality)
    assert (back.clock.offset_s, back.clock.drift_ppm) == (-0.25, 3.5)
    assert back.extra == {"vendor_note": "kept"}  # only keys nobody knows stay in extra
    again = save_camera(back, tmp_path / "again" / "E_03.json")
    assert again.read_text() == path.read_text()  # the same bytes: same keys, order and values
    # A camera from a file without any of them has none recorded.
    plain = Camera.from_dict(_flat_calibration(cam))
    assert plain.quality == CalibrationQuality() and plain.clock is None and plain.extra == {}
    # with_extra / save_camera route known names to their fields, the rest to extra.
    routed = cam.with_extra(method="manual", offset_s=1.5, note=3)
    assert routed.quality.method == "manual" and routed.clock.offset_s == 1.5 and routed.extra == {"note": 3}
    with pytest.raises(ValueError, match="own fields"):
        Camera(cam.K, cam.R_w2c, cam.t_w2c, cam.width, cam.height, extra={"rmse_px": 1.0})


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("rmse_px", -1.0, r"rmse_px=-1.0 is outside \[0, 10000\]"),
        ("confidence", 1.5, "confidence=1.5 is outside"),
        ("n_points", 2.5, "n_points=2.5 is not a whole number"),
        ("frames_used", "5", "frames_used='5' is not a number"),
        ("principal_point_estimated", 1, "is not true/false"),
        ("method", "", "method='' is not a text"),
        ("offset_s", 1e9, "offset_s=1e"),
        ("drift_ppm", 3.0, "drift_ppm is given without offset_s"),
        ("session_frame", {"tied": "yes"}, "session_frame.tied='yes' is not true/false"),
        ("session_frame", {"tied": True, "tied_to": "x" * 65}, "session_frame.tied_to='x+' is not a text"),
        ("session_frame", {"turned": True}, "is not an object of tied, tied_by, tied_to, turned"),
        ("session_frame", [True], "is not an object of tied"),
    ],
)
def test_a_bad_quality_or_clock_field_names_the_file_and_field(tmp_path, field, value, match):
    cam = Camera.from_look_at([13.5, 6, 1.65], [0, 6, 0], 1250.0, camera_id="E_03")
    path = tmp_path / "E_03.json"
    path.write_text(json.dumps(_flat_calibration(cam, **{field: value})))
    with pytest.raises(FormatError, match="E_03.json") as caught:
        load_camera(path)
    assert caught.match(match)


def test_camera_validation_messages():
    with pytest.raises(ValueError, match=r"K must have shape \(3, 3\), got \(2, 2\)"):
        Camera(K=np.eye(2), R_w2c=np.eye(3), t_w2c=np.zeros(3), width=10, height=10)
    with pytest.raises(ValueError, match="proper rotation"):
        Camera(K=np.eye(3), R_w2c=-np.eye(3), t_w2c=np.zeros(3), width=10, height=10)


def test_iphone_focal_prior():
    assert focal_px_from_35mm(24, 1920, 1080) == pytest.approx(1222, abs=0.5)
    assert focal_px_from_35mm(26, 1920, 1080) == pytest.approx(1324, abs=0.5)
    p = intrinsics_prior(1920, 1080, focal_length_35mm="27.00mm", model="iPhone 15 Pro")
    assert p.source == "metadata" and p.f35_mm == 27.0 and p.focal_px == pytest.approx(1375, abs=0.5)
    assert intrinsics_prior(1920, 1080, model="iPhone 15 Pro").source == "model_table"
    assert intrinsics_prior(1920, 1080).source == "default"


def test_rotation_helpers_round_trip():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(50, 3))
    R = axis_angle_to_matrix(r)
    np.testing.assert_allclose(R, np.stack([cv2.Rodrigues(v)[0] for v in r]), atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_matrix(matrix_to_axis_angle(R)), R, atol=1e-10)
    Rl = look_at(np.array([0.0, -10, 2]), np.array([0.0, 0, 0]))
    assert np.linalg.det(Rl) == pytest.approx(1.0)
