"""A synthetic recording against its truth: files, timing, metadata, audio, leaks, determinism.

Expectations are computed independently of the generator where possible: timestamps are probed
from the encoded files, creation times parsed from the metadata, audio onsets detected in the
decoded AAC track and compared with distance / 343 m/s from the true hit position and camera
centre.
"""

from __future__ import annotations

import json
import math
import struct
from datetime import datetime

import numpy as np
import pytest

from caltennis_data.errors import UsageError
from caltennis_data.media import probe_video, read_audio, read_frame_code
from caltennis_data.media.decode import VideoReader
from caltennis_data.protocol import load_protocol
from caltennis_data.synth import load_truth, synthesize_session


def test_recording_folder_holds_only_what_phones_produce(small_recording):
    rec, truth_dir = small_recording
    names = sorted(p.name for p in rec.iterdir())
    layout = load_protocol().layout(4).camera_ids
    assert names == sorted([f"{c}.mov" for c in layout] + ["session.json"])
    notes = json.loads((rec / "session.json").read_text())
    assert notes["type"] == "caltennis.session_notes" and notes["cameras"] == list(layout)
    assert set(notes) <= {
        "type",
        "schema_version",
        "session_id",
        "date",
        "location",
        "surface",
        "layout",
        "cameras",
        "players",
        "activity",
        "consent",
        "notes",
    }
    assert not (rec / "truth.json").exists() and truth_dir.resolve() not in [p.resolve() for p in rec.iterdir()]


def test_no_file_in_the_recording_contains_truth(small_recording):
    rec, truth_dir = small_recording
    truth = load_truth(truth_dir)
    blobs = {p.name: p.read_bytes() for p in rec.iterdir()}
    needles = []
    for cid in truth.camera_ids:
        off = truth.offset_s(cid)
        needles += [
            f"{off:.6f}".encode(),
            f"{off:.4f}".encode(),
            repr(off).encode(),
            struct.pack("<d", off),
            struct.pack(">d", off),
            struct.pack("<f", off),
        ]
        cam = truth.camera(cid)
        needles += [struct.pack("<d", float(cam.K[0, 0])), f"{cam.K[0, 0]:.4f}".encode()]
    j = truth.joints()["joints"]
    needles += [struct.pack("<d", float(j[0, 100, 0, 0])), f"{j[0, 100, 0, 0]:.5f}".encode()]
    needles += [f"{truth.meta['epoch_utc']:.3f}".encode()]
    for name, blob in blobs.items():
        for n in needles:
            assert n not in blob, f"{name} contains the truth value {n!r}"


def test_per_frame_pts_match_truth_and_metadata_times_are_floored(small_recording):
    rec, truth_dir = small_recording
    truth = load_truth(truth_dir)
    fps = truth.meta["fps"]
    for cid in truth.camera_ids:
        pr = probe_video(rec / f"{cid}.mov")
        fr = truth.frames(cid)
        assert (pr.width, pr.height) == tuple(truth.meta["size"])
        assert pr.frame_count == len(fr["pts_s"]) == int(round(truth.meta["seconds"] * fps))
        np.testing.assert_allclose(pr.pts_s, fr["pts_s"], atol=1e-9)
        np.testing.assert_allclose(fr["session_time_s"], fr["pts_s"] + truth.offset_s(cid), atol=1e-12)
        # metadata: whole seconds, the true start floored
        start = truth.meta["epoch_utc"] + truth.offset_s(cid)
        created = datetime.strptime(pr.creation_date, "%Y-%m-%dT%H:%M:%S%z").timestamp()
        assert created == math.floor(start), (cid, created, start)
        utc = datetime.fromisoformat(pr.creation_time_utc.replace("Z", "+00:00")).timestamp()
        assert utc == math.floor(start)
        assert pr.make == "Apple" and pr.model.startswith("iPhone") and pr.focal_length_35mm == 24.0
        assert pr.lens_model and pr.has_audio and pr.audio_sample_rate == 48000
        assert -1.0 <= truth.offset_s(cid) <= 1.0


def test_offsets_differ_and_creation_seconds_lose_the_fraction(small_recording):
    _, truth_dir = small_recording
    truth = load_truth(truth_dir)
    offs = [truth.offset_s(c) for c in truth.camera_ids]
    assert len(set(np.round(offs, 6))) == len(offs)
    assert max(offs) - min(offs) > 0.05


def _onset(x: np.ndarray, rate: int, centre_s: float, start_s: float, win_s: float = 0.03) -> float:
    """First sample (interpolated) where the transient's envelope crosses 25 % of its peak."""
    i0 = int((centre_s - start_s - win_s) * rate)
    i1 = int((centre_s - start_s + win_s) * rate)
    seg = np.abs(x[max(i0, 0) : i1])
    peak = seg.max()
    k = int(np.argmax(seg > 0.25 * peak))
    return start_s + (max(i0, 0) + k) / rate


def test_audio_hit_onsets_arrive_at_the_acoustic_delay(small_recording):
    rec, truth_dir = small_recording
    truth = load_truth(truth_dir)
    hits = truth.hits()
    checked = 0
    for cid in truth.camera_ids:
        cam = truth.camera(cid)
        samples, rate, start = read_audio(rec / f"{cid}.mov")
        x = samples[:, 0].astype(np.float64)
        dur = len(x) / rate
        for h in hits:
            dist = np.linalg.norm(np.asarray(h["position"]) - cam.centre)
            expected = h["time_s"] + dist / 343.0 - truth.offset_s(cid)  # camera clock, no drift here
            if not 0.05 < expected - start < dur - 0.05:
                continue
            found = _onset(x, rate, expected, start)
            assert abs(found - expected) < 0.0015, f"{cid}: onset {found:.5f} s, expected {expected:.5f} s"
            checked += 1
    assert checked >= 4


def test_vfr_drift_and_frame_code(vfr_recording):
    rec, truth_dir = vfr_recording
    truth = load_truth(truth_dir)
    drifts = [truth.meta["cameras"][c]["drift_ppm"] for c in truth.camera_ids]
    assert drifts[0] == 0.0 and 0 < abs(drifts[1]) <= 50
    any_drop = False
    for cid in truth.camera_ids:
        pr = probe_video(rec / f"{cid}.mov")
        fr = truth.frames(cid)
        np.testing.assert_allclose(pr.pts_s, fr["pts_s"], atol=1e-9)
        d = truth.meta["cameras"][cid]["drift_ppm"]
        np.testing.assert_allclose(fr["session_time_s"], fr["pts_s"] * (1 + d * 1e-6) + truth.offset_s(cid), atol=1e-12)
        n_missing = sum(g["missing"] for g in pr.dropped_frames)
        assert n_missing == len(fr["dropped_nominal_index"])
        any_drop |= n_missing > 0
        reader = VideoReader(rec / f"{cid}.mov")
        for i in (0, len(fr["pts_s"]) // 2, len(fr["pts_s"]) - 1):
            assert read_frame_code(reader.get_frame(i)) == i
    assert any_drop


@pytest.mark.slow
def test_same_seed_gives_identical_frames_audio_and_truth(tmp_path, monkeypatch):
    """Same seed -> the encoder receives identical frames, PTS, audio and metadata; the truth is
    identical. (libx264 through PyAV is not bit-reproducible run to run, even single-threaded:
    encoded bytes differ by a few levels, so decoded frames are compared loosely.)"""
    import caltennis_data.synth.session as session_mod

    real = session_mod.write_video
    seen: dict[str, list] = {}

    def spy(path, frames, pts_s, **kw):
        import hashlib

        hashes = []

        def tap():
            for f in frames:
                hashes.append(hashlib.sha1(np.ascontiguousarray(f).tobytes()).hexdigest())
                yield f

        out = real(path, tap(), pts_s, **kw)
        seen[str(path)] = [
            hashes,
            np.asarray(pts_s).tolist(),
            kw["audio"].tobytes(),
            kw["file_metadata"],
            kw["video_metadata"],
            kw["creation_time"],
        ]
        return out

    monkeypatch.setattr(session_mod, "write_video", spy)
    kw = dict(cameras=2, seconds=0.5, players=1, size=(320, 180), seed=4, progress=False)
    a = synthesize_session(tmp_path / "a", **kw)
    b = synthesize_session(tmp_path / "b", **kw)
    c = synthesize_session(tmp_path / "c", **{**kw, "seed": 5})
    for cid in a.camera_ids:
        sa, sb = seen[str(a.videos[cid])], seen[str(b.videos[cid])]
        assert sa == sb
        assert seen[str(c.videos[cid])][0] != sa[0]
        fa = VideoReader(a.videos[cid]).get_range(0, 30).astype(int)
        fb = VideoReader(b.videos[cid]).get_range(0, 30).astype(int)
        fc = VideoReader(c.videos[cid]).get_range(0, 30).astype(int)
        assert np.abs(fa - fb).mean() < 1.5 and np.abs(fa - fb).mean() < 0.2 * np.abs(fa - fc).mean()
    ja, jb = load_truth(a.truth_dir).joints(), load_truth(b.truth_dir).joints()
    for k in ja:
        np.testing.assert_array_equal(ja[k], jb[k])
    assert (a.truth_dir / "truth.json").read_text().replace(str(a.recording_dir), "") == (
        b.truth_dir / "truth.json"
    ).read_text().replace(str(b.recording_dir), "")
    assert (a.recording_dir / "session.json").read_text() == (b.recording_dir / "session.json").read_text()


def test_bad_arguments_are_usage_errors(tmp_path):
    with pytest.raises(UsageError, match="cameras must be 2 to 6"):
        synthesize_session(tmp_path / "x", cameras=7)
    with pytest.raises(UsageError, match="surface"):
        synthesize_session(tmp_path / "x", surface="carpet")
    with pytest.raises(UsageError, match="must not be inside the recording"):
        synthesize_session(tmp_path / "x", truth_dir=tmp_path / "x" / "truth")
    with pytest.raises(UsageError, match="size must be even"):
        synthesize_session(tmp_path / "x", size=(641, 360))


def test_truth_sidecar_files_are_complete(small_recording):
    rec, truth_dir = small_recording
    truth = load_truth(truth_dir)
    j = truth.joints()
    P = len(truth.meta["players"])
    assert j["joints"].shape[:1] == (P,) and j["joints"].shape[2:] == (24, 3)
    assert j["contacts"].shape == j["joints"].shape[:2] + (4,)
    assert list(j["joint_names"][:3]) == ["pelvis", "left_hip", "right_hip"]
    shapes = truth.shapes()
    assert len(shapes) == P and all(1.5 < s["height"] < 2.1 for s in shapes)
    for cid in truth.camera_ids:
        cam = truth.camera(cid)
        assert cam.width == truth.meta["size"][0] and cam.clock is not None
        rows = truth.faces(cid)
        assert len(rows) == len(truth.frames(cid)["pts_s"])
    assert all({"time_s", "position", "player", "kind", "cameras"} <= set(h) for h in truth.hits())
