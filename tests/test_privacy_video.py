"""deface_video end to end: recall on a fixed synthetic video, fidelity, verification, gate, interruption."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from caltennis_data.errors import PrivacyError  # noqa: E402
from caltennis_data.media.probe import probe_video  # noqa: E402
from caltennis_data.media.writer import read_audio  # noqa: E402
from caltennis_data.privacy import deface_video, require_verified, verify_anonymization  # noqa: E402
from caltennis_data.privacy.detect import DetectorSettings  # noqa: E402
from caltennis_data.privacy.masks import rasterize_masks, read_mask_log  # noqa: E402
from caltennis_data.privacy.verify import sha256_file  # noqa: E402
from caltennis_data.testing.privacy import APPLE_FILE_KEYS, APPLE_VIDEO_KEYS, FaceSpec, box_coverage, write_face_video  # noqa: E402

W, H, N = 384, 224, 18
FACES = [
    FaceSpec(13, 60, 70, 2.0, 0.5, 0),
    FaceSpec(17, 170, 60, -1.5, 0, 7),
    FaceSpec(24, 300, 80, 0, 0, 31),
    FaceSpec(40, 250, 150, -2, 0, 50, body=False),
]


def _frames(path):
    import av

    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(c.streams.video[0])]


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("deface")
    src = d / "W_01.mov"
    scene = write_face_video(src, W, H, N, FACES, seed=2, drop_after=8)
    sha = sha256_file(src)
    out = d / "anon" / "W_01.mov"
    res = deface_video(src, out)
    return {"dir": d, "src": src, "out": out, "scene": scene, "sha": sha, "res": res}


def test_recall_on_fixed_synthetic_video(case):
    _, per = read_mask_log(case["res"].mask_log)
    covered = total = 0
    for t, boxes in enumerate(case["scene"].boxes):
        raster = rasterize_masks([m.box for m in per.get(t, [])], H, W)
        for x1, y1, x2, y2, _ in boxes:
            total += 1
            covered += box_coverage((x1, y1, x2, y2), raster) >= 0.9
    assert total == N * len(FACES)
    assert covered / total >= 0.98


def test_output_is_faithful(case):
    src, out = case["src"], case["out"]
    assert sha256_file(src) == case["sha"]  # original untouched
    a, b = probe_video(src), probe_video(out)
    assert (b.width, b.height, b.frame_count) == (a.width, a.height, N)
    np.testing.assert_array_equal(b.pts_s, a.pts_s)
    assert a.vfr and b.vfr and b.dropped_frames == a.dropped_frames
    assert b.rotation == a.rotation == -90
    assert b.creation_time_utc == a.creation_time_utc == "2026-03-14T16:44:38Z"
    for k, v in {**APPLE_FILE_KEYS, **APPLE_VIDEO_KEYS}.items():
        assert b.tags.get(k) == v, k
    xa, ra, sa = read_audio(src)
    xb, rb, sb = read_audio(out)
    assert (ra, sa) == (rb, sb) and xa.shape == xb.shape
    np.testing.assert_array_equal(xa, xb)  # packets remuxed, not re-encoded
    # PSNR outside the masks vs the original decode
    _, per = read_mask_log(case["res"].mask_log)
    fa, fb = _frames(src), _frames(out)
    for t, (p, q) in enumerate(zip(fa, fb)):
        keep = ~rasterize_masks([m.box for m in per.get(t, [])], H, W)
        mse = np.mean((p[keep].astype(float) - q[keep].astype(float)) ** 2)
        assert 10 * np.log10(255**2 / mse) >= 40.0
        assert not keep.all()


@pytest.mark.slow
def test_verify_passes_and_gate_accepts_then_refuses_changed_file(case, tmp_path):
    r = verify_anonymization(case["src"], case["out"], frame_step=3)
    assert r.passed, [str(f) for f in r.findings]
    assert r.counts["faces_in_original"] >= 4 * 6 - 2 and r.counts["faces_unmasked"] == 0
    rec = json.loads((case["out"].with_name("W_01.verify.json")).read_text())
    assert rec["type"] == "caltennis.deface_verification" and rec["passed"] is True
    assert rec["original_sha256"] == case["sha"] and rec["anonymized_sha256"] == sha256_file(case["out"])
    g = require_verified(case["out"])
    assert g.passed and not g.override
    # a copy whose bytes differ from what was verified is refused
    changed = tmp_path / "W_01.mov"
    shutil.copy(case["out"], changed)
    shutil.copy(case["out"].with_name("W_01.verify.json"), tmp_path / "W_01.verify.json")
    with open(changed, "ab") as fh:
        fh.write(b"\0")
    with pytest.raises(PrivacyError, match="changed after verification"):
        require_verified(changed)
    with pytest.warns(UserWarning, match="PRIVACY GATE OVERRIDDEN"):
        o = require_verified(changed, allow_unverified=True)
    assert o.override and not o.passed and "changed" in o.reason
    assert o.to_dict()["type"] == "caltennis.privacy_gate"


def test_gate_refuses_video_without_record(case):
    with pytest.raises(PrivacyError, match="no verification record"):
        require_verified(case["src"])


@pytest.mark.slow
def test_verify_catches_missed_face_and_unobscured_mask(case, tmp_path):
    from caltennis_data.cli.main import main

    # (a) a deliberately missed face: drop every mask of the 17 px face from the log and output
    miss = tmp_path / "miss.mov"
    deface_video(case["src"], miss, detector=DetectorSettings(threshold=0.2))
    log = miss.with_name("miss.masks.jsonl")
    lines = log.read_text().splitlines()
    target = case["scene"].boxes[0][1]
    kept = [lines[0]] + [
        ln
        for ln in lines[1:]
        if not (
            abs(json.loads(ln)["face_box"][0] - target[0]) < 40 and abs(json.loads(ln)["face_box"][1] - target[1]) < 30
        )
    ]
    assert len(kept) < len(lines)
    log.write_text("\n".join(kept) + "\n")
    r = verify_anonymization(case["src"], miss, frame_step=6)
    assert not r.passed
    unmasked = [u for u in r.unblurred_faces if u.code == "FACES_UNMASKED"]
    assert unmasked and all(abs(u.box[0] - target[0]) < 40 for u in unmasked)
    assert all(u.thumbnail and os.path.exists(u.thumbnail) for u in unmasked[:3])
    # one checker finding per unmasked face, at its PTS, naming its thumbnail
    found = [f for f in r.findings if f.code == "FACES_UNMASKED"]
    assert [(f.start_s, f.camera) for f in found] == [(u.pts, "W_01") for u in unmasked]
    assert all(f.is_error and u.thumbnail in f.message for f, u in zip(found[:3], unmasked))
    # (b) masks logged but pixels not obscured: the original itself presented as "anonymized"
    fake = tmp_path / "fake.mov"
    shutil.copy(case["src"], fake)
    shutil.copy(case["res"].mask_log, tmp_path / "fake.masks.jsonl")
    assert main(["deface", "--verify", "--step", "9", str(case["src"]), str(fake)]) == 1
    rec = json.loads((tmp_path / "fake.verify.json").read_text())
    assert not rec["passed"] and any(f["code"] == "MASK_NOT_OBSCURED" for f in rec["findings"])
    with pytest.raises(PrivacyError, match="verification failed"):
        require_verified(fake)


def test_verify_catches_a_weakly_blurred_mask(case, tmp_path, monkeypatch):
    import cv2

    from caltennis_data.privacy import video

    def weak_fill(yuv, width, height, boxes, mode="blur"):  # a light 3x3 box blur, luma only
        y = yuv[:height]
        r = rasterize_masks(boxes, height, width)
        y[r] = cv2.blur(y, (3, 3))[r]
        return yuv

    monkeypatch.setattr(video, "fill_yuv420", weak_fill)
    weak = tmp_path / "weak.mov"
    deface_video(case["src"], weak)
    r = verify_anonymization(case["src"], weak, frame_step=9)
    assert not r.passed
    codes = {f.code for f in r.errors}
    assert codes == {"MASK_NOT_OBSCURED"}, codes  # every face is inside a logged mask, just not hidden
    assert r.counts["masks_not_obscured"] >= 0.3 * r.counts["masks_checked"]


@pytest.mark.slow
def test_interrupted_runs_leave_no_output_and_original_intact(case, tmp_path):
    src = case["src"]
    out = tmp_path / "killed" / "W_01.mov"
    code = textwrap.dedent(f"""
        import os, signal
        from caltennis_data.privacy import video
        orig = video.dilate_detections  # runs on every frame of the encoding pass (after detection)
        n = [0]
        def masks(*a, **k):
            n[0] += 1
            if n[0] == 9:
                os.kill(os.getpid(), signal.SIGKILL)
            return orig(*a, **k)
        video.dilate_detections = masks
        video.deface_video({str(src)!r}, {str(out)!r})
    """)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert p.returncode == -9
    assert sha256_file(src) == case["sha"]
    assert not out.exists() and not out.with_name("W_01.masks.jsonl").exists()
    stale = list(out.parent.glob(".W_01.tmp-*.mov"))
    assert stale  # the killed process's temporary, hidden and never under the final name
    assert list(out.parent.glob(".W_01.masks.spool.tmp-*.jsonl"))  # and its spooled masks
    # KeyboardInterrupt in-process: cleaned up immediately
    from caltennis_data.privacy import detect

    orig = detect.SmallFaceDetector._feed
    calls = [0]

    def interrupt(self, gray):
        calls[0] += 1
        if calls[0] == 5:
            raise KeyboardInterrupt
        return orig(self, gray)

    out2 = tmp_path / "ctrlc.mov"
    detect.SmallFaceDetector._feed = interrupt
    try:
        with pytest.raises(KeyboardInterrupt):
            deface_video(src, out2)
    finally:
        detect.SmallFaceDetector._feed = orig
    assert not out2.exists() and not list(tmp_path.glob(".ctrlc.tmp-*"))
    # re-running is safe: completes and removes the dead process's temporary
    deface_video(src, out)
    assert out.exists() and not list(out.parent.glob(".W_01.tmp-*.mov"))
    assert not [p.name for p in out.parent.iterdir() if p.name.startswith(".")]  # spools too
    assert sha256_file(src) == case["sha"]


def test_refuses_to_overwrite_the_original(case):
    from caltennis_data.errors import UsageError

    with pytest.raises(UsageError, match="never overwritten"):
        deface_video(case["src"], case["src"])


@pytest.mark.slow
def test_folder_to_folder_cli_keeps_names(case, tmp_path):
    from caltennis_data.cli.main import main

    rec = tmp_path / "REC"
    rec.mkdir()
    write_face_video(
        rec / "W_01.mov", 192, 128, 6, [FaceSpec(20, 90, 50, 1, 0, 3)], seed=5, audio=False, rotation_deg=0
    )
    write_face_video(
        rec / "E_03.mov", 192, 128, 5, [FaceSpec(24, 60, 50, 0, 0, 9)], seed=6, audio=False, rotation_deg=0
    )
    (rec / "session.json").write_text("{}")
    assert main(["deface", "--workers", "2", str(rec), str(rec / "anonymized")]) == 0
    names = sorted(p.name for p in (rec / "anonymized").iterdir())
    assert names == ["E_03.masks.jsonl", "E_03.mov", "W_01.masks.jsonl", "W_01.mov"]
    assert probe_video(rec / "anonymized" / "E_03.mov").frame_count == 5
    assert main(["deface", "--verify", "--step", "2", str(rec), str(rec / "anonymized")]) == 0
    for cam in ("E_03", "W_01"):
        r = json.loads((rec / "anonymized" / f"{cam}.verify.json").read_text())
        assert r["passed"] and r["counts"]["faces_in_original"] >= 1
        assert require_verified(rec / "anonymized" / f"{cam}.mov").passed
