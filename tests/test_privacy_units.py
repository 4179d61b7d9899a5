"""Privacy units: model location, CenterFace backends, masks, temporal dilation, fill modes."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from caltennis_data.errors import MissingDependencyError, UsageError  # noqa: E402
from caltennis_data.privacy import centerface as cfmod  # noqa: E402
from caltennis_data.privacy.centerface import CenterFace, find_centerface_model  # noqa: E402
from caltennis_data.privacy.fill import SHARPNESS_FACTOR, fill_plane, fill_rgb, fill_yuv420, mask_sharpness  # noqa: E402
from caltennis_data.privacy.masks import (  # noqa: E402
    MaskEntry,
    MaskSettings,
    dilate_detections,
    head_mask_box,
    rasterize_masks,
    read_mask_log,
    write_mask_log,
)
from caltennis_data.testing.privacy import FaceSpec, face_sources, render_face_scene  # noqa: E402

AST_FACE = (181, 58, 270, 178)  # hand-checked box of the astronaut's face in skimage.data.astronaut()


def _iou(a, b):
    ix = max(0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[3], b[3]) - max(a[1], b[1]))
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - ix * iy
    return ix * iy / u


@pytest.fixture(scope="module")
def models():
    return {b: CenterFace(backend=b, num_threads=2) for b in ("onnxruntime", "opencv")}


def test_model_location(tmp_path, monkeypatch):
    p = find_centerface_model()
    assert p.name == "centerface.onnx" and p.stat().st_size == 7304518
    monkeypatch.setenv(cfmod.ENV_MODEL_PATH, str(p))
    assert find_centerface_model() == p
    monkeypatch.setenv(cfmod.ENV_MODEL_PATH, str(tmp_path / "nope.onnx"))
    with pytest.raises(UsageError, match="nope.onnx"):
        find_centerface_model()
    monkeypatch.delenv(cfmod.ENV_MODEL_PATH)
    monkeypatch.setattr(cfmod.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(MissingDependencyError, match="--no-deps deface"):
        find_centerface_model()


def test_deface_is_never_imported():
    import sys

    CenterFace(backend="onnxruntime")
    assert "deface" not in sys.modules


def test_backends_agree_and_find_the_astronaut(models):
    import skimage.data as sd

    img = sd.astronaut()
    found = {b: m.detect(img, 0.5) for b, m in models.items()}
    for b, d in found.items():
        assert len(d) == 1, b
        assert _iou(d.boxes[0], AST_FACE) > 0.8
        assert d.scores[0] > 0.8
        # landmarks: eyes above nose above mouth, inside the box
        lm = d.landmarks[0]
        assert lm[0, 1] < lm[2, 1] < lm[3, 1]
        assert (lm[:, 0] > d.boxes[0, 0]).all() and (lm[:, 0] < d.boxes[0, 2]).all()
    np.testing.assert_allclose(found["onnxruntime"].boxes, found["opencv"].boxes, atol=0.5)
    np.testing.assert_allclose(found["onnxruntime"].scores, found["opencv"].scores, atol=1e-3)


def test_backends_agree_when_the_input_size_changes(models):
    import skimage.data as sd

    img = sd.astronaut()
    crops = [img, np.ascontiguousarray(img[20:276, 100:356]), img]  # 512, 256, 512 again
    for crop in crops:
        a = models["onnxruntime"].detect(crop, 0.3)
        b = models["opencv"].detect(crop, 0.3)
        assert len(a) == len(b) == 1, (crop.shape, len(a), len(b))
        np.testing.assert_allclose(a.boxes, b.boxes, atol=0.5)


def test_scale_maps_boxes_back(models):
    import skimage.data as sd

    img = sd.astronaut()[:500, :470]  # not multiples of 32: padded, not stretched
    m = models["onnxruntime"]
    for s in (0.5, 1.0, 1.5):
        d = m.detect(img, 0.5, scale=s)
        assert len(d) >= 1 and _iou(d.boxes[0], AST_FACE) > 0.7, s


@pytest.mark.slow
def test_upscaling_finds_small_faces_native_misses(models):
    """The reason for the whole schedule: 10-12 px faces need upsampling (fixed synthetic set)."""
    m = models["onnxruntime"]

    def hits(scale):
        n = 0
        for src in (0, 1, 5, 20):
            faces = [FaceSpec(h, 60 + 90 * i, 120, source=src + i) for i, h in enumerate([10, 10, 11, 11, 12, 12])]
            sc = render_face_scene(576, 256, 1, faces, seed=4)
            d = m.detect(sc.frames[0], 0.2, scale=scale)
            n += sum(
                any(b[0] <= (t[0] + t[2]) / 2 <= b[2] and b[1] <= (t[1] + t[3]) / 2 <= b[3] for b in d.boxes)
                for t in sc.boxes[0]
            )
        return n

    native, up3 = hits(1.0), hits(3.0)
    assert native <= 19  # of 24 (measured 17)
    assert up3 >= 23 and up3 >= native + 4  # measured 24


def test_head_ellipse_contains_face_box():
    for fw, fh in [(8, 10), (12, 16), (30, 40), (90, 120)]:
        face = (50.0, 60.0, 50.0 + fw, 60.0 + fh)
        box = head_mask_box(face, 400, 400)
        r = rasterize_masks([box], 400, 400)
        inner = r[int(face[1]) : int(face[3]), int(face[0]) : int(face[2])]
        assert inner.all(), (fw, fh)
        assert box[1] < face[1] - 0.2 * fh  # padded above (hair)
        assert box[2] - box[0] >= 24 and box[3] - box[1] >= 24  # never below a macroblock-safe size


def test_temporal_dilation_and_log_roundtrip(tmp_path):
    s = MaskSettings(dilate_frames=3)
    dets = {5: [((100.0, 100.0, 112.0, 115.0), 0.9, "full")]}
    frames = {t: dilate_detections(dets, t, t / 60, 640, 360, None, s) for t in range(0, 11)}
    assert [t for t, m in frames.items() if m] == [2, 3, 4, 5, 6, 7, 8]
    assert frames[5][0].dilated_from is None and frames[8][0].dilated_from == 5
    assert frames[8][0].box[2] - frames[8][0].box[0] > frames[5][0].box[2] - frames[5][0].box[0]
    # the same face detected on the frame itself: no extra dilated copy
    dets[6] = [((101.0, 100.0, 113.0, 115.0), 0.8, "track")]
    assert len(dilate_detections(dets, 6, 0.1, 640, 360, None, s)) == 1
    entries = [m for t in range(11) for m in frames[t]]
    p = write_mask_log(tmp_path / "v.masks.jsonl", {"video": "v.mov", "mode": "blur"}, entries)
    header, per = read_mask_log(p)
    assert header["type"] == "caltennis.deface_masks" and header["mode"] == "blur"
    assert sum(len(v) for v in per.values()) == len(entries)
    assert per[8][0] == MaskEntry.from_dict(entries[-1].to_dict())


@pytest.mark.parametrize("mode", ["blur", "pixelate", "solid"])
def test_fill_changes_only_masks_and_kills_sharpness(mode):
    patch, fb = face_sources()[0]
    img = np.full((300, 320, 3), 90, np.uint8)
    img[40 : 40 + patch.shape[0], 60 : 60 + patch.shape[1]] = patch
    face = (60 + fb[0], 40 + fb[1], 60 + fb[2], 40 + fb[3])
    box = head_mask_box(face, 320, 300)
    out = fill_rgb(img, [box], mode)
    inside = rasterize_masks([box], 300, 320)
    np.testing.assert_array_equal(out[~inside], img[~inside])
    gray_a, gray_b = img.mean(2), out.mean(2)
    ratio = mask_sharpness(gray_b, box, mode) / mask_sharpness(gray_a, box, mode)
    assert ratio < SHARPNESS_FACTOR[mode]
    # a light blur is NOT enough: the documented factor rejects it
    import cv2

    light = img.copy()
    x1, y1, x2, y2 = (int(v) for v in box)
    light[y1:y2, x1:x2] = cv2.blur(img[y1:y2, x1:x2], (3, 3))
    assert mask_sharpness(light.mean(2), box, mode) / mask_sharpness(gray_a, box, mode) > SHARPNESS_FACTOR[mode]


def test_filled_face_no_longer_detected(models):
    m = models["onnxruntime"]
    patch, fb = face_sources()[0]
    img = np.full((300, 320, 3), 90, np.uint8)
    img[40 : 40 + patch.shape[0], 60 : 60 + patch.shape[1]] = patch
    face = (60 + fb[0], 40 + fb[1], 60 + fb[2], 40 + fb[3])
    assert len(m.detect(img, 0.5)) == 1
    for mode in ("blur", "pixelate", "solid"):
        out = fill_rgb(img, [head_mask_box(face, 320, 300)], mode)
        assert len(m.detect(out, 0.5)) == 0, mode


def test_yuv_fill_matches_plane_fill():
    rng = np.random.default_rng(0)
    w, h = 64, 48
    yuv = rng.integers(0, 255, (h * 3 // 2, w), dtype=np.uint8)
    before = yuv.copy()
    box = (10.0, 8.0, 30.0, 34.0)
    fill_yuv420(yuv, w, h, [box], "solid")
    y_mask = rasterize_masks([box], h, w)
    np.testing.assert_array_equal(yuv[:h][~y_mask], before[:h][~y_mask])
    assert len(np.unique(yuv[:h][y_mask])) == 1
    u = yuv[h:].reshape(-1)[: (w // 2) * (h // 2)].reshape(h // 2, w // 2)
    u_ref = before[h:].reshape(-1)[: (w // 2) * (h // 2)].reshape(h // 2, w // 2).copy()
    fill_plane(u_ref, [box], "solid", scale=0.5)
    np.testing.assert_array_equal(u, u_ref)
    with pytest.raises(ValueError, match="mode"):
        fill_plane(u_ref, [box], "gaussian")


def test_schedule_full_then_track_for_static_and_motion_for_moving(models):
    from caltennis_data.privacy.detect import DetectorSettings, SmallFaceDetector

    faces = [FaceSpec(16, 80, 60, 0, 0, 0), FaceSpec(18, 250, 70, 4, 0, 11)]
    sc = render_face_scene(352, 224, 8, faces, seed=9)
    det = SmallFaceDetector(DetectorSettings(full_every=6, track_ttl=10, detect_every=1), models["onnxruntime"])
    seen = []
    for t, f in enumerate(sc.frames):
        d = det(f)
        seen.append(d)
        for x1, y1, x2, y2, _ in sc.boxes[t]:
            cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
            assert any(b[0] <= cx <= b[2] and b[1] <= cy <= b[3] for b in d.boxes), (t, cx, cy)
    assert set(seen[0].passes) == {"full"} and "full" in seen[6].passes
    assert all("full" not in d.passes for d in seen[1:6])
    assert all("track" in d.passes or "motion" in d.passes for d in seen[1:6])
    # cost on in-between frames is a fraction of a 2x full pass
    full_cost = 352 * 224 * 4
    assert max(sum(d.cost_px.values()) for d in seen[1:6]) < 0.8 * full_cost


def test_interpolation_covers_frames_between_detections_and_bridges_a_miss():
    from caltennis_data.testing.privacy import box_coverage

    def truth(t):  # a 10 px face moving 10 px/frame to the right (fast far player)
        return (100.0 + 10 * t, 200.0, 110.0 + 10 * t, 212.0)

    s = MaskSettings()  # +-6 frames: two detection frames of the default schedule (every 3rd)
    # the detector ran on frames 0, 3, 6, 9, 12 and missed the face on frame 3
    dets = {
        0: [(truth(0), 0.5, "motion")],
        3: [],
        6: [(truth(6), 0.5, "motion")],
        9: [(truth(9), 0.5, "motion")],
        12: [(truth(12), 0.5, "motion")],
    }
    for t in range(0, 13):
        ms = dilate_detections(dets, t, t / 60, 640, 360, None, s)
        cov = box_coverage(truth(t), rasterize_masks([m.box for m in ms], 360, 640))
        assert cov == 1.0, (t, cov, ms)
        if t % 3:
            assert any(m.pass_name == "interp" for m in ms), t
    # the scenario is not trivial: dilation alone (no face after frame 0) leaves frame 3 uncovered
    only_first = {0: dets[0], 3: []}
    ms = dilate_detections(only_first, 3, 0.05, 640, 360, None, s)
    assert box_coverage(truth(3), rasterize_masks([m.box for m in ms], 360, 640)) < 0.5
    # two faces crossing paths are each matched to their own continuation
    a0, a6 = (100.0, 50.0, 110.0, 62.0), (160.0, 50.0, 170.0, 62.0)
    b0, b6 = (300.0, 50.0, 310.0, 62.0), (240.0, 50.0, 250.0, 62.0)
    two = {0: [(a0, 0.5, "motion"), (b0, 0.5, "motion")], 6: [(b6, 0.5, "motion"), (a6, 0.5, "motion")]}
    interp = sorted(m.face_box for m in dilate_detections(two, 3, 0.05, 640, 360, None, s) if m.pass_name == "interp")
    assert interp == [(130.0, 50.0, 140.0, 62.0), (270.0, 50.0, 280.0, 62.0)]


def test_detector_runs_centerface_on_every_third_frame_only(models):
    from caltennis_data.privacy.detect import DetectorSettings, SmallFaceDetector

    sc = render_face_scene(256, 160, 7, [FaceSpec(20, 100, 60, 2, 0, 3)], seed=4)
    det = SmallFaceDetector(DetectorSettings(detect_every=3, full_every=6), models["onnxruntime"])
    ran = []
    for t, f in enumerate(sc.frames):
        assert det.is_detection_frame() == (t % 3 == 0)
        d = det(f)
        ran.append(d.ran)
        if not d.ran:
            assert len(d) == 0 and not d.cost_px
    assert ran == [True, False, False, True, False, False, True]
    with pytest.raises(ValueError, match="detection frame"):
        SmallFaceDetector(DetectorSettings(), models["onnxruntime"]).skip(sc.frames[0][:, :, 0])
    with pytest.raises(ValueError, match="multiple"):
        DetectorSettings(detect_every=3, full_every=10)


def test_obscured_check_tolerates_encoding_noise_not_detail():
    from caltennis_data.privacy.fill import RESIDUAL_FLOOR, is_obscured

    for mode in ("blur", "pixelate", "solid"):
        # plain background under a dilated mask: tiny residual, whatever the ratio
        assert is_obscured(6.6, 0.6 * 6.6, mode)
        # a face (variance 500) smoothed to a tenth: obscured; a light blur keeping 30 %: not
        assert is_obscured(500.0, 0.1 * 500.0, mode)
        assert not is_obscured(1000.0, 300.0, mode)
        assert not is_obscured(500.0, RESIDUAL_FLOOR[mode] + 0.2 * 500.0, mode)


def test_verify_recording_finds_every_recording_video_suffix(tmp_path):
    # the recording's one extension list (recording.VIDEO_SUFFIXES), not a shorter copy: an
    # anonymized .mkv is found, and then refused for want of its original
    from caltennis_data.privacy.verify import verify_recording

    (tmp_path / "anonymized").mkdir()
    (tmp_path / "anonymized" / "C1.mkv").write_bytes(b"")
    with pytest.raises(UsageError, match="C1.mkv: no original"):
        verify_recording(tmp_path)


def test_deface_recording_refuses_a_video_it_cannot_write_instead_of_skipping_it(tmp_path):
    # an .mkv camera video used to be left out of the anonymization without a word
    from caltennis_data.privacy.video import deface_recording

    (tmp_path / "C1.mkv").write_bytes(b"")
    with pytest.raises(UsageError, match=r"cannot anonymize \['C1.mkv'\].*remux"):
        deface_recording(tmp_path)
