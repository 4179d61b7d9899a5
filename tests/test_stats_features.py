"""Scene features against analytic values."""

import numpy as np
import pytest

from caltennis_data.geometry import Camera
from caltennis_data.stats.reference_poses import forward_kinematics
from caltennis_data.stats.scene_features import person_boxes, pose_scene_features, video_scene_features


def _standing(n=1, at=(0.0, 0.0)):
    R = np.broadcast_to(np.eye(3), (n, 24, 3, 3)).copy()
    root = np.tile([at[0], at[1], 0.95], (n, 1))
    j = forward_kinematics(R, root_position=root)
    j[..., 2] -= j[..., [7, 8, 10, 11], 2].min(axis=1, keepdims=True)  # feet on the ground
    return j


def test_pose_features_of_a_standing_person_match_geometry():
    j = _standing(1, at=(0.0, 0.0))
    # Camera 20 m in front along -Y at pelvis height, looking along +Y: depth of every joint is 20 + its Y.
    cam = Camera.from_look_at([0, -20, j[0, 0, 2]], [0, 0, j[0, 0, 2]], 1222.0)
    f = pose_scene_features(j, cam)
    hips = (j[0, 1] + j[0, 2]) / 2  # SMPL-24 left and right hip: the evaluation's default pelvis
    assert f["depth"][0] == pytest.approx(20 + hips[1], abs=1e-9)
    assert f["cam_distance"][0] == pytest.approx(np.linalg.norm(hips - cam.centre), abs=1e-9)
    assert f["height"][0] == pytest.approx(j[0, 15, 2] - j[0, [7, 8, 10, 11], 2].min(), abs=1e-12)
    # Scale: image height of the joints / f ~ (vertical extent) / depth for a distant person.
    extent = j[0, :, 2].max() - j[0, :, 2].min()
    assert f["scale"][0] == pytest.approx(extent / 20, rel=0.02)
    # Twice as far: half the scale and half the spread.
    far = Camera.from_look_at([0, -40, j[0, 0, 2]], [0, 0, j[0, 0, 2]], 1222.0)
    g = pose_scene_features(j, far)
    assert g["scale"][0] == pytest.approx(f["scale"][0] * 20 / 40 * (20 / 20), rel=0.03)
    assert g["joint_spread"][0] == pytest.approx(f["joint_spread"][0] / 2, rel=0.03)
    # Limbs parallel to the image plane: each ratio ~1, so their variance ~0.
    assert f["foreshortening"][0] < 1e-3


def test_video_features_on_constructed_frames():
    h, w = 90, 160
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (h, w + 40, 3), dtype=np.uint8)
    base = np.repeat(np.repeat(base[::4, ::4], 4, 0), 4, 1)[:h, : w + 40]
    frames = np.stack([base[:, 2 * t : 2 * t + w] for t in range(6)])  # texture moving 2 px/frame
    feats = video_scene_features(lambda ix: frames[ix], np.array([3, 4]), None, full_width=w, analysis_width=w)
    assert feats["motion"] == pytest.approx([2.0, 2.0], abs=0.5)
    assert feats["acceleration"] == pytest.approx([0.0, 0.0], abs=0.3)
    still = np.stack([frames[0]] * 6)
    s = video_scene_features(lambda ix: still[ix], np.array([3]), None, full_width=w, analysis_width=w)
    assert s["motion_blur"][0] == 0.0 and s["motion"][0] == pytest.approx(0.0, abs=0.01)
    assert (
        s["blur"][0]
        > 100
        * video_scene_features(
            lambda ix: np.full_like(still, 128)[ix], np.array([3]), None, full_width=w, analysis_width=w
        )["blur"][0]
        + 1.0
    )
    # The first frames have no predecessor: features that need one are NaN, never invented.
    first = video_scene_features(lambda ix: frames[ix], np.array([0]), None, full_width=w, analysis_width=w)
    assert np.isnan(first["motion"][0]) and np.isfinite(first["blur"][0])


def test_person_boxes_contain_the_projected_joints():
    j = _standing(3, at=(1.0, -6.0))
    cam = Camera.from_look_at([-13.5, -6, 1.65], [0, -6, 0], 1222.0)
    boxes = person_boxes(j, cam)
    uv = cam.project(j)
    assert np.all(uv[..., 0] >= boxes[:, None, 0]) and np.all(uv[..., 1] <= boxes[:, None, 3])
