"""Issue 17, privacy gate: one hostile test per finding; none of them may get a face past pack or push.

The recording is generated on the fly: two 320x180, 1-s cameras whose videos show a real face
(scikit-image's astronaut / LFW crops, :mod:`caltennis_data.testing.privacy`), anonymized and
verified with the real tools. Every test copies it and attacks the copy.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

pytest.importorskip("onnxruntime")

from caltennis_data.cli.main import main  # noqa: E402
from caltennis_data.dataset import layout  # noqa: E402
from caltennis_data.dataset.pack import pack_recording  # noqa: E402
from caltennis_data.dataset.push import plan_push, push_dataset  # noqa: E402
from caltennis_data.errors import DatasetError, PrivacyError  # noqa: E402
from caltennis_data.privacy.masks import read_mask_log  # noqa: E402
from caltennis_data.privacy.verify import sha256_file  # noqa: E402
from caltennis_data.testing.dataset import anonymize_and_verify, make_recording  # noqa: E402
from caltennis_data.testing.privacy import FaceSpec, write_face_video  # noqa: E402

W, H, N, FPS = 320, 180, 30, 30.0
CAMS = ("W_01", "W_02")
SID = "2026-03-14_test-court_A"
FACES = {"W_01": [FaceSpec(32, 110, 60, 1.0, 0, 0)], "W_02": [FaceSpec(30, 200, 70, -1.0, 0, 7)]}


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A recording with faces, anonymized and verified with the real tools (the source of every attack)."""
    rec = make_recording(
        tmp_path_factory.mktemp("hostile") / "rec", cameras=CAMS, n_frames=N, fps=FPS, size=(W, H), anonymized=False
    ).recording
    for i, cam in enumerate(CAMS):
        write_face_video(rec / f"{cam}.mov", W, H, N, FACES[cam], seed=i, fps=FPS, audio=False, rotation_deg=0)
        anonymize_and_verify(rec / f"{cam}.mov", rec / "anonymized" / f"{cam}.mov")
    return rec


@pytest.fixture()
def rec(good, tmp_path):
    dst = tmp_path / "rec"
    shutil.copytree(good, dst)
    return dst


def _pack(rec: Path, root: Path, **kw):
    return pack_recording(rec, root, allow_protocol_errors=True, clip_seconds=0.5, **kw)


def _record(rec: Path, cam: str = "W_01") -> Path:
    return rec / "anonymized" / f"{cam}.verify.json"


def _edit(path: Path, **changes) -> dict:
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))
    return data


def _refused(rec: Path, root: Path, match: str) -> None:
    with pytest.raises(PrivacyError, match=match):
        _pack(rec, root)
    assert not (root / "sessions").exists()  # nothing packed


@pytest.fixture()
def no_network(monkeypatch):
    import huggingface_hub

    def boom(*a, **k):
        raise AssertionError("the push touched the network")

    for name in ("create_repo", "upload_folder", "upload_large_folder"):
        if hasattr(huggingface_hub.HfApi, name):
            monkeypatch.setattr(huggingface_hub.HfApi, name, boom)


@pytest.mark.slow
def test_the_genuine_recording_packs_and_pushes(rec, tmp_path, no_network):
    res = _pack(rec, tmp_path / "root")
    assert res.overrides == ("protocol_errors",)
    plan = push_dataset(tmp_path / "root", "user/caltennis", dry_run=True)
    assert f"sessions/{SID}/videos/W_01.mov" in plan.files and not plan.not_uploaded


# -- weakened verification ----------------------------------------------------------------------
def test_weakened_deface_and_verification_never_reach_verified(rec, tmp_path, capsys):
    orig, anon = rec / "W_01.mov", rec / "anonymized" / "W_01.mov"
    assert main(["deface", "--threshold", "0.999", str(orig), str(anon)]) == 0
    assert read_mask_log(anon.with_name("W_01.masks.jsonl"))[1] == {}  # masks nothing: the face is raw
    assert (
        main(["deface", "--verify", "--threshold", "0.999", "--step", "30", "--scale", "1", str(orig), str(anon)]) == 1
    )
    out = capsys.readouterr().out
    assert "SETTINGS_BELOW_PROTOCOL" in out and "FAIL" in out
    record = json.loads(_record(rec).read_text())
    assert record["passed"] is False
    _refused(rec, tmp_path / "root", "W_01.*verification failed")
    # the record edited to "passed" is still refused for its settings
    _edit(_record(rec), passed=True, findings=[])
    _refused(rec, tmp_path / "root", "weaker than the protocol's.*threshold 0.999.*scale 1.0")
    # the protocol's own settings find the unmasked face
    assert main(["deface", "--verify", str(orig), str(anon)]) == 1
    assert "FACES_UNMASKED" in capsys.readouterr().out
    _refused(rec, tmp_path / "root", "W_01.*verification failed")


# -- self-asserted records ----------------------------------------------------------------------
def test_hand_written_three_field_record_is_refused(rec, tmp_path):
    anon = rec / "anonymized" / "W_01.mov"
    shutil.copyfile(rec / "W_01.mov", anon)  # the raw video, presented as anonymized
    _record(rec).write_text(
        json.dumps({"type": "caltennis.deface_verification", "passed": True, "anonymized_sha256": sha256_file(anon)})
    )
    _refused(rec, tmp_path / "root", "schema_version")
    # with the schema number added it still lacks the bindings
    _edit(_record(rec), schema_version=2)
    _refused(rec, tmp_path / "root", "lacks or has malformed original_sha256, mask_log_sha256")


def test_a_schema_2_record_of_the_same_verification_still_packs_and_is_refused_alike(rec, tmp_path):
    """Recordings verified before schema 3 need not be verified again: the schema 2 record (the
    verification's own finding shape, no unblurred_faces) binds the same files and settings."""
    from caltennis_data.privacy.gate import require_verified

    data = json.loads(_record(rec).read_text())
    assert data["schema_version"] == 3 and isinstance(data["unblurred_faces"], list)
    old = {k: v for k, v in data.items() if k != "unblurred_faces"}
    old["schema_version"] = 2
    old["findings"] = [
        {"code": f["code"], "severity": f["severity"], "message": f["message"], "pts": f["start_s"]}
        for f in data["findings"]
    ]
    _record(rec).write_text(json.dumps(old))
    video, original = rec / "anonymized" / "W_01.mov", rec / "W_01.mov"
    assert require_verified(video, original=original).passed
    # refused for the same reasons as a schema 3 record
    _edit(_record(rec), passed=True, findings=[{"code": "FACES_UNMASKED", "severity": "error", "message": "x"}])
    with pytest.raises(PrivacyError, match="says passed but lists errors"):
        require_verified(video, original=original)
    _edit(_record(rec), findings=old["findings"], original_sha256="0" * 64)
    _refused(rec, tmp_path / "root", "W_01.*verified against another original")


def test_record_copied_next_to_the_raw_original_is_refused(rec, tmp_path):
    shutil.copyfile(_record(rec), rec / "W_01.verify.json")
    shutil.copyfile(rec / "anonymized" / "W_01.masks.jsonl", rec / "W_01.masks.jsonl")
    shutil.rmtree(rec / "anonymized")  # pack now takes the raw originals
    _refused(rec, tmp_path / "root", "W_01.*other file contents")
    # re-pointed at the raw file's bytes: it is the recording's original, nothing was anonymized
    _edit(rec / "W_01.verify.json", anonymized_sha256=sha256_file(rec / "W_01.mov"))
    _refused(rec, tmp_path / "root", "byte-identical to the original")
    _edit(rec / "W_01.verify.json", original_sha256="0" * 64)
    _refused(rec, tmp_path / "root", "raw original video")


def test_record_of_another_camera_is_refused(rec, tmp_path):
    anon = rec / "anonymized"
    for suffix in (".mov", ".verify.json", ".masks.jsonl"):
        shutil.copyfile(anon / f"W_01{suffix}", anon / f"W_02{suffix}")
    _refused(rec, tmp_path / "root", "W_02.*record is for camera 'W_01', not 'W_02'")
    _edit(anon / "W_02.verify.json", camera_id="W_02")  # relabelled: still verified against W_01's original
    _refused(rec, tmp_path / "root", "W_02.*verified against another original")


def test_anonymized_identical_to_the_original_is_refused(rec, tmp_path):
    anon = rec / "anonymized" / "W_01.mov"
    shutil.copyfile(rec / "W_01.mov", anon)
    raw = sha256_file(anon)
    _edit(_record(rec), anonymized_sha256=raw)  # the record re-pointed at the raw bytes
    _refused(rec, tmp_path / "root", "byte-identical to the original")
    _edit(_record(rec), original_sha256="1" * 64)  # and the original's hash disguised
    _refused(rec, tmp_path / "root", "raw original video")


def test_mask_log_changed_after_verification_is_refused(rec, tmp_path):
    log = rec / "anonymized" / "W_01.masks.jsonl"
    lines = log.read_text().splitlines()
    assert len(lines) > 2
    log.write_text("\n".join(lines[:2]) + "\n")  # masks dropped from the log
    _refused(rec, tmp_path / "root", "mask log changed after verification")
    log.unlink()
    _refused(rec, tmp_path / "root", "mask log .* is missing")


def test_the_packed_copy_is_hashed_after_copying(rec, tmp_path, monkeypatch):
    from caltennis_data.dataset import pack as pack_mod

    real = shutil.copyfile

    def swap(src, dst, *a, **k):  # the source changes while it is copied: the raw video lands in the root
        if Path(src).name == "W_01.mov":
            src = rec / "W_01.mov"
        return real(src, dst, *a, **k)

    monkeypatch.setattr(pack_mod.shutil, "copyfile", swap)
    with pytest.raises(PrivacyError, match="packed copy's sha256 .* differs"):
        _pack(rec, tmp_path / "root")
    assert not (tmp_path / "root" / "sessions").exists()


# -- push ---------------------------------------------------------------------------------------
@pytest.fixture()
def root(rec, tmp_path):
    r = tmp_path / "root"
    _pack(rec, r)
    return r


def _push_fails(root: Path, capsys, match: str) -> str:
    assert main(["push", str(root), "user/caltennis", "--dry-run"]) == 1
    err = capsys.readouterr().err
    assert match in err, err
    return err


def test_push_lists_unreferenced_files_and_exits_1(root, rec, capsys, no_network):
    stray = root / "sessions" / SID / "W_01_orig.mov"
    shutil.copyfile(rec / "W_01.mov", stray)
    (root / "notes.txt").write_text("x")
    plan = plan_push(root, "user/caltennis")
    assert plan.not_uploaded == ("notes.txt", f"sessions/{SID}/W_01_orig.mov")  # sorted
    assert not set(plan.not_uploaded) & set(plan.files)
    err = _push_fails(root, capsys, "would NOT be uploaded")
    assert f"sessions/{SID}/W_01_orig.mov" in err and "notes.txt" in err
    with pytest.raises(DatasetError, match="W_01_orig.mov"):
        push_dataset(root, "user/caltennis")  # the real push refuses too, before any upload


def test_push_reverifies_the_packed_videos(root, rec, capsys, no_network):
    video = root / layout.video_path(SID, "W_01")
    record = root / layout.verify_path(SID, "W_01")
    keep = record.read_text()
    _edit(record, settings={**json.loads(keep)["settings"], "scale": 1.0})  # weakened after packing
    _push_fails(root, capsys, "scale 1.0 is below")
    record.write_text(keep)
    shutil.copyfile(rec / "W_01.mov", video)  # raw video swapped in, record re-pointed at it
    _edit(record, anonymized_sha256=sha256_file(video))
    _push_fails(root, capsys, "raw original video")
    record.write_text(
        json.dumps({"type": "caltennis.deface_verification", "passed": True, "anonymized_sha256": sha256_file(video)})
    )
    _push_fails(root, capsys, "schema_version")
    record.write_text(keep)
    shutil.copyfile(root / layout.video_path(SID, "W_02"), video)  # another camera's verified video
    _push_fails(root, capsys, "other file contents")


def _rewrite_json(path: Path, **changes) -> None:
    data = json.loads(path.read_text())
    data.update(changes)
    path.write_text(json.dumps(data))


def test_push_revalidates_calibration_json(root, capsys, no_network):
    calib = root / layout.calib_path(SID, "W_02")
    keep = calib.read_text()
    good = json.loads(keep)
    bad_k = [[-abs(good["K"][0][0]), 0, good["K"][0][2]], good["K"][1], good["K"][2]]
    for changes, match in (
        ({"K": bad_k}, "focal lengths in K must be positive"),
        ({"R_w2c": (2 * np.asarray(good["R_w2c"])).tolist()}, "proper rotation"),
        ({"t_w2c": [good["t_w2c"][0] + 1.0, *good["t_w2c"][1:]]}, "differs from the calibration"),
        ({"camera_id": "W_01"}, "says camera_id 'W_01'"),
    ):
        _rewrite_json(calib, **changes)
        _push_fails(root, capsys, match)
        calib.write_text(keep)
    calib.write_text(keep.replace(str(good["K"][0][0]), "NaN", 1))
    _push_fails(root, capsys, "finite")


def test_push_revalidates_the_tables(root, capsys, no_network):
    clips = root / layout.meta_path(SID, "clips", "train")
    t = pq.read_table(clips)
    rows = t.to_pylist()
    rows[0]["num_frames"] = [n + 10_000 for n in rows[0]["num_frames"]]
    pq.write_table(t.from_pylist(rows, schema=t.schema), clips)
    _push_fails(root, capsys, "outside its")
    rows[0]["num_frames"] = t.to_pylist()[0]["num_frames"]
    rows[0]["camera_ids"] = ["X9"] + rows[0]["camera_ids"][1:]
    pq.write_table(t.from_pylist(rows, schema=t.schema), clips)
    _push_fails(root, capsys, "not one of the session's videos")
    clips.write_bytes(b"PAR1 not parquet")
    _push_fails(root, capsys, "not a readable Parquet")


# -- workers ------------------------------------------------------------------------------------
def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not yet reaped by init) is dead
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_pool_workers_exit_when_their_parent_is_killed(tmp_path):
    code = textwrap.dedent("""
        import sys, time
        from caltennis_data._workers import worker_pool
        with worker_pool(2) as pool:
            futs = [pool.submit(time.sleep, 120) for _ in range(2)]
            while len(pool._processes) < 2:
                time.sleep(0.05)
            time.sleep(1.0)  # both workers started their job
            print(" ".join(str(p) for p in pool._processes), flush=True)
            time.sleep(120)
    """)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env)
    try:
        pids = [int(p) for p in parent.stdout.readline().split()]
        assert len(pids) == 2 and all(_alive(p) for p in pids)
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 5.0
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in pids), "pool workers outlived their SIGKILLed parent"
    finally:
        parent.kill()
        for p in pids if "pids" in locals() else []:
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass


# -- bounded verification memory ----------------------------------------------------------------
@pytest.mark.slow
def test_sensitive_pass_runs_on_bounded_tiles_and_finds_what_the_whole_frame_pass_finds(monkeypatch):
    from caltennis_data.privacy import verify
    from caltennis_data.privacy.centerface import CenterFace
    from caltennis_data.privacy.verify import COARSE_SCALE, TILE_OVERLAP_PX, _sensitive, tile_grid
    from caltennis_data.testing.privacy import render_face_scene

    # the 1080p tiling (8 tiles of <= 3 MP) scaled down 9x in area, so that the test is quick
    monkeypatch.setattr(verify, "TILE_MAX_PX", 500_000)
    w, h = 640, 360
    grid = tile_grid(w, h, 3.0)
    right = next(t for t in grid if t[1] == 0 and t[0] > 0)
    below = next(t for t in grid if t[0] == 0 and t[1] > 0)
    assert len(grid) >= 4 and grid[0][2] - right[0] >= TILE_OVERLAP_PX and grid[0][3] - below[1] >= TILE_OVERLAP_PX
    mx, my = (right[0] + grid[0][2]) // 2, (below[1] + grid[0][3]) // 2  # mid-overlap: the tiles' borders
    # small faces on the tile borders, and one larger than the overlap, lying whole in no tile
    big = 110
    assert big > grid[0][3] - below[1]  # taller than the overlap: centred on it, it lies whole in no tile
    faces = [
        FaceSpec(14, mx, 60, body=False),
        FaceSpec(20, 80, my, body=False, source=5),
        FaceSpec(big, 470, my, body=False, source=9),
    ]
    frame = render_face_scene(w, h, 1, faces, seed=1).frames[0]
    model = CenterFace(num_threads=1)
    shapes = []
    real = model.detect_batch

    def spy(images, *a, **k):
        shapes.append(images.shape[1:3])
        return real(images, *a, **k)

    monkeypatch.setattr(model, "detect_batch", spy)
    boxes, _ = _sensitive(model, frame, 0.2, 3.0)
    assert max(a * b for a, b in shapes) <= 500_000
    assert (round(h * COARSE_SCALE), round(w * COARSE_SCALE)) in shapes  # the whole-frame coarse pass
    monkeypatch.setattr(model, "detect_batch", real)
    whole = model.detect(frame, 0.2, scale=3.0).boxes  # the old, unbounded pass
    assert len(whole) >= len(faces)
    for b in whole:  # every face the whole-frame pass finds is found (IoU >= 0.5) by the tiles
        ious = [_iou(b, t) for t in boxes]
        assert max(ious) >= 0.5, (b, boxes)


def _iou(a, b) -> float:
    x1, y1, x2, y2 = max(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x2 - x1) * max(0.0, y2 - y1)
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def test_interrupting_the_parent_ends_its_workers_at_once():
    from caltennis_data._workers import worker_pool

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with worker_pool(2) as pool:
            pool.submit(time.sleep, 60)
            while not pool._processes:
                time.sleep(0.05)
            time.sleep(1.0)
            pids = list(pool._processes)
            raise KeyboardInterrupt  # Ctrl-C in the parent: no waiting for the 60-s job
    assert time.monotonic() - t0 < 20
    deadline = time.monotonic() + 5.0
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in pids)
