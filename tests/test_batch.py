"""``caltennis batch`` / ``run_batch``: the chain over many recordings as Ray tasks.

One local Ray (2 CPUs) is started for the module and stopped at its end; ``run_batch`` uses that
connection (``connect`` leaves a caller's Ray alone). The recordings are tiny (128x96, a few
frames: the real ``deface`` and verification run on them in a second or two) or, where a
calibration must come out, a few rendered court frames at 960x540
(:func:`caltennis_data.testing.batch.court_recording`).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import ray

from caltennis_data.batch import connect, run_batch
from caltennis_data.batch.plan import MEMORY_1080P, MEMORY_FLOOR, parse_steps, plan_batch, read_recording_list
from caltennis_data.batch.records import RECORDS_DIR
from caltennis_data.cli.main import main
from caltennis_data.dataset.pack import pack_recording
from caltennis_data.errors import PrivacyError, UsageError
from caltennis_data.testing.batch import court_recording
from caltennis_data.testing.cli import child_env, start_cli
from caltennis_data.testing.dataset import make_recording

PACK = {"allow_protocol_errors": True, "clip_seconds": 0.5}
CHAIN = ("deface", "verify", "pack")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _tiny(folder: Path, tag: str, seed: int, cameras=("X1", "X2")) -> Path:
    return make_recording(
        folder,
        session_id=f"2026-03-14_test-court_{tag}",
        cameras=cameras,
        n_frames=12,
        size=(128, 96),
        anonymized=False,
        seed=seed,
    ).recording


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _originals(recs) -> dict[str, str]:
    return {str(v): _digest(v) for r in recs for v in sorted(Path(r).glob("*.mov"))}


def _decoded(path: Path) -> list[np.ndarray]:
    import av

    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


def _same_outputs(rec_a: Path, rec_b: Path, root_a: Path, root_b: Path, cameras) -> None:
    """The outputs issue 18 asks to be identical: decoded frames, masks, calibration JSON, packed metadata."""
    for cam in cameras:
        fa, fb = _decoded(rec_a / "anonymized" / f"{cam}.mov"), _decoded(rec_b / "anonymized" / f"{cam}.mov")
        assert len(fa) == len(fb) > 0 and all(np.array_equal(a, b) for a, b in zip(fa, fb)), cam
        for rel in (f"anonymized/{cam}.masks.jsonl", f"calib/{cam}.json"):
            if (rec_a / rel).exists() or (rec_b / rel).exists():
                assert (rec_a / rel).read_bytes() == (rec_b / rel).read_bytes(), rel
    sid = json.loads((rec_a / "session.json").read_text())["session_id"]
    meta_a = sorted((root_a / "sessions" / sid / "meta").glob("*.parquet"))
    assert meta_a, "nothing packed"
    for p in meta_a:
        assert p.read_bytes() == (root_b / p.relative_to(root_a)).read_bytes(), p.name
    for p in sorted((root_a / "sessions" / sid).rglob("*.json")):
        if not p.name.endswith(("pack.json", "verify.json")):  # these name the folders they came from
            assert p.read_bytes() == (root_b / p.relative_to(root_a)).read_bytes(), p.name


# -- planning (no Ray) ---------------------------------------------------------------------------
def test_plan_has_the_grain_the_order_and_the_resources(tmp_path):
    a, b = _tiny(tmp_path / "a", "A", 0), _tiny(tmp_path / "b", "B", 1, cameras=("W_01", "W_02", "E_03"))
    (tmp_path / "list.txt").write_text("# two sessions\na\n\nb\n")
    recs = read_recording_list([tmp_path / "list.txt", a])  # a list file and a folder; a given twice
    assert recs == [a.resolve(), b.resolve()]
    steps = parse_steps("pack,deface,calibrate,verify,sync,check")
    assert steps == ("calibrate", "sync", "deface", "verify", "check", "pack")
    specs = plan_batch(recs, steps, tmp_path / "root")
    count = {s: sum(t.step == s for t in specs) for s in steps}
    assert count == {"calibrate": 5, "deface": 5, "verify": 5, "sync": 2, "check": 2, "pack": 2}
    keys = [t.key for t in specs]
    for t in specs:  # every task comes after what it waits for
        assert all(keys.index(k) < keys.index(t.key) for k in (*t.needs, *t.after))
        assert t.num_cpus == 1 and t.memory_bytes >= MEMORY_FLOOR
    v = next(t for t in specs if t.key == "2026-03-14_test-court_B/verify/E_03")
    assert v.needs == ("2026-03-14_test-court_B/deface/E_03",)
    pack_b = next(t for t in specs if t.key == "2026-03-14_test-court_B/pack")
    assert len(pack_b.after) == 3 * 3 + 2  # calibrate, deface, verify of 3 cameras; sync; check
    # Camera ids outside the protocol: one calibration of the whole session (its frame settled jointly)
    c = court_recording(
        tmp_path / "c", "2026-03-14_test-court_C", cameras=("N_05", "S_06"), names=("cam1", "cam2"), n_frames=1
    )
    joint = plan_batch([c], ("calibrate", "sync", "deface"), tmp_path / "root")
    assert [(t.key, t.camera) for t in joint if t.step == "calibrate"] == [("2026-03-14_test-court_C/calibrate", None)]
    assert next(t for t in joint if t.step == "sync").after == ("2026-03-14_test-court_C/calibrate",)
    assert sum(t.step == "deface" for t in joint) == 2
    big = court_recording(tmp_path / "big", "2026-03-14_test-court_D", cameras=("S_06",), size=(1920, 1080), n_frames=1)
    d = next(t for t in plan_batch([big], ("deface",), tmp_path / "root"))
    assert d.memory_bytes == MEMORY_1080P["deface"]  # the declared 1080p bound
    with pytest.raises(UsageError, match="unknown step"):
        parse_steps("deface,blur")
    shutil.copytree(a, tmp_path / "a2")
    with pytest.raises(UsageError, match="both have session id"):
        plan_batch(read_recording_list([a, tmp_path / "a2"]), ("pack",), tmp_path / "root")
    with pytest.raises(UsageError, match="not found"):
        (tmp_path / "bad.txt").write_text("nope\n")
        read_recording_list([tmp_path / "bad.txt"])


def test_connect_leaves_a_callers_ray_alone_and_refuses_bad_workers(local_ray):
    with connect(None, 1) as r:
        assert r.is_initialized()
    assert ray.is_initialized()  # the module's Ray: not ours to stop
    with pytest.raises(UsageError, match="max_workers"):
        with connect(None, 0):
            pass


# -- runs ----------------------------------------------------------------------------------------
def test_batch_reports_every_item_and_resumes(local_ray, tmp_path, capsys):
    a, b = _tiny(tmp_path / "a", "A", 0), _tiny(tmp_path / "b", "B", 1)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "X1.mov").write_text("not a video")
    root = tmp_path / "root"
    before = _originals([a, b, broken])
    code = main(
        [
            "batch",
            str(a),
            str(b),
            str(broken),
            "--root",
            str(root),
            "--steps",
            ",".join(CHAIN),
            "--allow-protocol-errors",
            "--clip-seconds",
            "0.5",
            "--json",
            "--no-progress",
        ]
    )
    report = json.loads(capsys.readouterr().out)
    assert code == 1 and not report["ok"]  # one item failed ...
    sessions = report["sessions"]
    for sid in ("2026-03-14_test-court_A", "2026-03-14_test-court_B"):  # ... and never stopped the others
        assert [r["status"] for s in CHAIN for r in sessions[sid][s]] == ["ok"] * 5, sessions[sid]
        assert (root / "sessions" / sid / "meta").is_dir()
    bad = sessions["broken"]
    assert bad["deface"][0]["status"] == "failed" and "X1.mov" in bad["deface"][0]["detail"]
    assert bad["verify"][0]["status"] == "skipped" and "deface/X1" in bad["verify"][0]["detail"]
    assert bad["pack"][0]["status"] == "failed"
    assert _originals([a, b, broken]) == before  # the originals are never touched
    # The single commands give the same outputs: deface + verify + pack of A by hand, x264 on the
    # one thread a batch task encodes with (at real sizes its default, 2, gives other bytes:
    # test_batch_threads.py; at 128x96 x264 runs one thread whatever it is given)
    manual = tmp_path / "manual"
    shutil.copytree(a, manual, ignore=shutil.ignore_patterns("anonymized", RECORDS_DIR))
    assert main(["deface", str(manual), str(manual / "anonymized"), "--encode-threads", "1"]) == 0
    assert main(["deface", "--verify", str(manual), str(manual / "anonymized")]) == 0
    assert (
        main(["pack", str(manual), str(tmp_path / "root_manual"), "--allow-protocol-errors", "--clip-seconds", "0.5"])
        == 0
    )
    capsys.readouterr()
    _same_outputs(a, manual, root, tmp_path / "root_manual", ("X1", "X2"))

    # Re-run: everything recorded is skipped; what failed is tried again.
    mtimes = {p: p.stat().st_mtime_ns for p in (a / "anonymized").iterdir()}
    again = run_batch([a, b, broken], root, steps=CHAIN, pack_options=PACK, progress=False)
    reused = {r["key"] for r in again.results if r["reused"]}
    assert reused == {r["key"] for r in again.results if r["session_id"] != "broken"}
    assert {p: p.stat().st_mtime_ns for p in (a / "anonymized").iterdir()} == mtimes
    # Stale and partial work is redone, and only that: a changed original of A/X1, a lost mask log of B/X2.
    make_recording(tmp_path / "other", cameras=("X1",), n_frames=12, size=(128, 96), anonymized=False, seed=7)
    shutil.copyfile(tmp_path / "other" / "X1.mov", a / "X1.mov")
    anon_b = b / "anonymized" / "X2.mov"
    old_b = _digest(anon_b)
    (b / "anonymized" / "X2.masks.jsonl").unlink()
    third = run_batch([a, b], root, steps=CHAIN, pack_options=PACK, progress=False)
    redone = {r["key"] for r in third.results if not r["reused"]}
    # B/X2's video is made again; when it comes out with the same bytes and masks, what reads it is
    # still up to date (records hold content hashes, not times)
    b_redone = {"deface/X2"} | (set() if _digest(anon_b) == old_b else {"verify/X2", "pack"})
    assert third.ok and redone == {f"2026-03-14_test-court_A/{k}" for k in ("deface/X1", "verify/X1", "pack")} | {
        f"2026-03-14_test-court_B/{k}" for k in b_redone
    }
    assert (b / "anonymized" / "X2.masks.jsonl").is_file()
    table = third.table()
    assert "2026-03-14_test-court_A" in table and f"10 of 10 tasks ok ({10 - len(redone)} up to date)" in table


def test_tasks_start_longest_chain_first_within_the_cpus_with_their_usage(local_ray, tmp_path):
    recs = [_tiny(tmp_path / t, t, i) for i, t in enumerate("AB")]
    one = run_batch(recs, tmp_path / "root1", steps="deface,verify", max_workers=1, progress=False)
    started = [r["key"].split("/", 1)[1] for r in sorted(one.results, key=lambda r: r["usage"]["start"])]
    # every deface (its chain: deface, verify) before any verify, not session after session
    assert started[:4] == ["deface/X1", "deface/X2"] * 2 and one.ok, started
    for r in one.results:
        u, d = r["usage"], r["driver"]
        assert d["submitted"] <= u["start"] + 0.05 and u["end"] <= d["collected"] + 0.05  # one clock
        assert 0 < u["cpu_task_thread_s"] <= u["cpu_s"] + 0.02 and u["settings"]["OMP_NUM_THREADS"] == "1"
    for rec in recs:  # new copies: nothing reused
        shutil.rmtree(rec / "anonymized")
        shutil.rmtree(rec / RECORDS_DIR)
    both = run_batch(recs, tmp_path / "root2", steps="deface,verify", progress=False)  # as many as CPUs (2)
    spans = [(r["usage"]["start"], r["usage"]["end"]) for r in both.results]
    most = max(sum(s <= t < e for s, e in spans) for t, _ in spans)
    assert both.ok and most == 2  # both CPUs used, never more tasks at once


def test_pack_in_a_batch_refuses_unverified_videos_like_pack(local_ray, tmp_path):
    rec = _tiny(tmp_path / "a", "A", 0)
    report = run_batch([rec], tmp_path / "root", steps="deface,pack", pack_options=PACK, progress=False)
    assert report.exit_code == 1  # anonymized, never verified: the gate refuses
    detail = next(r["detail"] for r in report.results if r["step"] == "pack")
    with warnings.catch_warnings(), pytest.raises(PrivacyError) as single:
        warnings.simplefilter("ignore")
        pack_recording(rec, tmp_path / "root_single", **PACK)
    assert detail == f"PrivacyError: {single.value}"
    assert not (tmp_path / "root" / "sessions").exists()


@pytest.mark.slow
def test_a_session_without_protocol_ids_is_calibrated_as_one_frame_like_calibrate(local_ray, tmp_path):
    # Two cameras at the end cameras' places, under ids outside the protocol: nothing but the
    # session's other cameras ties them to one frame. Calibrated one task per camera, each was
    # settled alone (no feet compared; the reference was whichever task finished first).
    cams = ("cam1", "cam2")
    rec = court_recording(tmp_path / "batch", "2026-03-14_test-court_A", cameras=("N_05", "S_06"), names=cams)
    single = Path(shutil.copytree(rec, tmp_path / "single"))
    report = run_batch([rec], tmp_path / "root", steps="calibrate", progress=False)
    assert [r["key"] for r in report.results] == ["2026-03-14_test-court_A/calibrate"] and report.ok, report.table()
    main(["calibrate", str(single), "--no-pictures"])
    for cam in cams:  # the same calibration JSON as `caltennis calibrate RECORDING`
        assert (rec / "calib" / f"{cam}.json").read_bytes() == (single / "calib" / f"{cam}.json").read_bytes(), cam
    frames = {c: json.loads((rec / "calib" / f"{c}.json").read_text())["session_frame"] for c in cams}
    # one camera is the session's reference; the other is tied to it by the feet or named untied
    assert sorted(str(f["tied_by"]) for f in frames.values()) in (["feet", "reference"], ["None", "reference"]), frames
    assert [f["tied"] for f in frames.values()].count(False) == [f["tied_by"] for f in frames.values()].count(None)
    again = run_batch([rec], tmp_path / "root", steps="calibrate", progress=False)
    assert [r["reused"] for r in again.results] == [True]


def _kill_first_deface_worker(anon: Path, killed: list[int], stop: threading.Event) -> None:
    """Kill the worker anonymizing a video into ``anon``: its temporaries (the mask spool from the
    first pass, then the video) are named by its pid."""
    while not stop.is_set():
        for p in anon.glob(".*.tmp-*") if anon.is_dir() else ():
            pid = int(p.name.split(".tmp-", 1)[1].split(".", 1)[0])
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
            return
        time.sleep(0.02)


@pytest.mark.slow
def test_killed_worker_and_killed_driver_end_in_a_clean_runs_outputs(local_ray, tmp_path):
    steps = ("calibrate", "deface", "verify", "pack")
    clean = court_recording(tmp_path / "clean", "2026-03-14_test-court_A", cameras=("S_06",), n_frames=12)
    hurt = tmp_path / "hurt"
    shutil.copytree(clean, hurt)
    before = _originals([hurt])
    assert run_batch([clean], tmp_path / "root_clean", steps=steps, pack_options=PACK, progress=False).ok
    # A driver joined to the module's Ray; a deface worker is killed mid-video (Ray retries the
    # task), then the driver itself is killed once the first video is anonymized.
    killed: list[int] = []
    stop = threading.Event()
    watcher = threading.Thread(target=_kill_first_deface_worker, args=(hurt / "anonymized", killed, stop))
    watcher.start()
    driver = start_cli(
        [
            "batch",
            hurt,
            "--root",
            tmp_path / "root",
            "--steps",
            ",".join(steps),
            "--no-progress",
            "--address",
            ray.get_runtime_context().gcs_address,
            "--allow-protocol-errors",
            "--clip-seconds",
            "0.5",
        ]
    )
    try:
        deadline = time.monotonic() + 240
        while not list((hurt / RECORDS_DIR).glob("deface.*.json")) and time.monotonic() < deadline:
            assert driver.poll() is None, driver.communicate()
            time.sleep(0.05)
        driver.send_signal(signal.SIGKILL)
        driver.communicate()
    finally:
        stop.set()
        watcher.join()
        if driver.poll() is None:
            driver.kill()
    assert killed, "no deface worker was seen writing"
    assert not (tmp_path / "root" / "sessions").exists()  # the driver died before packing
    final = run_batch([hurt], tmp_path / "root", steps=steps, pack_options=PACK, progress=False)
    assert final.ok, final.table()
    assert any(r["reused"] for r in final.results)  # the work done before the kill was kept
    assert killed[0] not in {r["pid"] for r in final.results}
    assert _originals([hurt]) == before
    _same_outputs(clean, hurt, tmp_path / "root_clean", tmp_path / "root", ("S_06",))
    assert not list((hurt / "anonymized").glob(".*.tmp-*"))  # no temporary left behind


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_node_cluster_runs_a_batch_with_the_same_outputs(local_ray, tmp_path):
    recs = [_tiny(tmp_path / t, t, i) for i, t in enumerate("AB")]
    copies = [shutil.copytree(r, tmp_path / f"local_{r.name}") for r in recs]
    assert run_batch(copies, tmp_path / "root_local", steps=CHAIN, pack_options=PACK, progress=False).ok
    port = _free_port()
    ray_cli = str(Path(sys.executable).with_name("ray"))
    env = child_env({"RAY_USAGE_STATS_ENABLED": "0"})
    common = ["--num-cpus", "1", "--block", "--disable-usage-stats", "--node-ip-address", "127.0.0.1"]
    nodes = [
        subprocess.Popen(
            [ray_cli, "start", "--head", "--port", str(port), "--include-dashboard", "false", *common],
            env=env,
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        address = f"127.0.0.1:{port}"
        time.sleep(1.0)
        nodes.append(
            subprocess.Popen(
                [ray_cli, "start", "--address", address, *common],
                env=env,
                start_new_session=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        out = subprocess.run(
            [sys.executable, "-c", _WAIT_FOR_NODES.format(address=address)],
            env=env,
            capture_output=True,
            text=True,
            timeout=240,
        )
        assert out.returncode == 0, out.stderr[-2000:]
        driver = start_cli(
            [
                "batch",
                *recs,
                "--root",
                tmp_path / "root",
                "--steps",
                ",".join(CHAIN),
                "--json",
                "--no-progress",
                "--address",
                address,
                "--allow-protocol-errors",
                "--clip-seconds",
                "0.5",
            ]
        )
        stdout, stderr = driver.communicate(timeout=300)
    finally:
        for node in nodes:  # --block: ending `ray start` ends that node's processes
            os.killpg(node.pid, signal.SIGTERM)
        for node in nodes:
            node.wait(timeout=60)
    assert driver.returncode == 0, stderr[-3000:]
    report = json.loads(stdout)
    node_ids = {r["node_id"] for s in report["sessions"].values() for rs in s.values() for r in rs}
    assert len(node_ids) == 2, node_ids  # tasks landed on both nodes
    for rec, copy in zip(recs, copies):
        _same_outputs(copy, rec, tmp_path / "root_local", tmp_path / "root", ("X1", "X2"))


_WAIT_FOR_NODES = """
import time, ray
ray.init(address="{address}", log_to_driver=False)
deadline = time.monotonic() + 200
while sum(n["Alive"] for n in ray.nodes()) < 2:
    assert time.monotonic() < deadline, ray.nodes()
    time.sleep(0.5)
"""
