"""Hostile writes: swapped arguments, foreign folders, crashes inside the session swap, races.

Every case checks the inputs and earlier outputs byte for byte afterwards (0 data loss), and runs
the CLI in a child process with a time limit (0 hangs).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest

from caltennis_data._lock import exclusive_lock, lock_path_for
from caltennis_data.cli.main import main
from caltennis_data.dataset import layout
from caltennis_data.dataset.card import read_card_yaml, validate_card
from caltennis_data.dataset.pack import pack_recording
from caltennis_data.dataset.reader import DatasetRoot
from caltennis_data.errors import BusyError, UsageError
from caltennis_data.testing.cli import HANG_TIMEOUT_S, child_env, run_cli, start_cli
from caltennis_data.testing.dataset import make_recording

SID_A, SID_B = "2026-03-14_court_A", "2026-03-15_court_B"


def _tree(folder: Path) -> dict[str, str]:
    """relative path -> sha256 of every file under ``folder`` (symlinks by target)."""
    return {
        p.relative_to(folder).as_posix(): (
            f"-> {p.readlink()}" if p.is_symlink() else hashlib.sha256(p.read_bytes()).hexdigest()
        )
        for p in sorted(folder.rglob("*"))
        if p.is_file() or p.is_symlink()
    }


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    base = tmp_path_factory.mktemp("hostile-rec")
    a = make_recording(base / "A", session_id=SID_A, cameras=("X1", "X2"), n_frames=30, size=(128, 96))
    b = make_recording(base / "B", session_id=SID_B, cameras=("X1", "X2"), n_frames=30, size=(128, 96), seed=5)
    return a.recording, b.recording


def _pack(rec: Path, root: Path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tiny test videos break the capture protocol (overridden)
        return pack_recording(rec, root, allow_protocol_errors=True, clip_seconds=0.5, **kw)


# -- deface never writes over its inputs -------------------------------------------------------
@pytest.mark.slow
def test_deface_refuses_outputs_on_inputs_and_originals_stay_byte_identical(recordings, tmp_path, capsys):
    rec = tmp_path / "rec"
    shutil.copytree(recordings[0], rec)
    (rec / "X1_link.mov").symlink_to("X1.mov")
    before = _tree(rec)
    cases = [
        ([rec / "anonymized", rec], "contains the input"),  # folder arguments swapped
        ([rec / "anonymized" / "X1.mov", rec / "X2.mov"], "recording folder"),  # onto another camera's original
        ([rec, rec], "input folder"),
        ([rec / "X1_link.mov", rec / "anonymized" / ".." / "X1.mov"], "is the input"),  # through a symlink
        ([rec / "X1.mov", rec], "is the input"),  # OUTPUT a folder: REC/X1.mov itself
        ([rec / "anonymized" / "X1.mov", rec / "X9.mov"], "recording folder"),  # a new video among the originals
    ]
    for args, reason in cases:  # refused before any work: in-process is enough (no child to time out)
        assert main(["deface", *map(str, args)]) == 2, args
        err = capsys.readouterr().err
        assert reason in err and "usage error" in err, err
    assert _tree(rec) == before


# -- pack never overwrites a folder that is not a dataset root ---------------------------------
def test_pack_refuses_a_non_empty_folder_that_is_not_a_dataset_root(recordings, tmp_path, capsys):
    mine = tmp_path / "my_project"
    (mine / "meta").mkdir(parents=True)
    (mine / "README.md").write_text("# my project\n")
    (mine / "meta" / "info.json").write_text(json.dumps({"name": "not a dataset"}))
    (mine / "notes.txt").write_text("keep me")
    before = _tree(mine)
    assert main(["pack", str(recordings[0]), str(mine), "--allow-protocol-errors", "--clip-seconds", "0.5"]) == 2
    assert "not a CalTennis dataset root" in capsys.readouterr().err
    assert _tree(mine) == before
    (mine / "meta" / "info.json").unlink()  # no info at all, but user files: refused too
    before = _tree(mine)
    with pytest.raises(UsageError, match="not empty and not a CalTennis dataset root"):
        _pack(recordings[0], mine)
    assert _tree(mine) == before and sorted(p.name for p in mine.iterdir()) == ["README.md", "meta", "notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _pack(recordings[0], empty).session_id == SID_A  # an empty folder becomes a root


# -- a crash inside the session swap loses nothing ---------------------------------------------
_CRASH = """
import os, shutil, sys, warnings
from pathlib import Path
import caltennis_data.dataset.pack as P
point = sys.argv[3]
real_replace, real_rmtree = os.replace, shutil.rmtree
def replace(src, dst):
    if point == "before_rename_in" and Path(dst).parent.name == "sessions":
        os._exit(9)  # killed: no finally, no cleanup
    return real_replace(src, dst)
def rmtree(path, *a, **k):
    if point == "before_delete_old" and "old" in Path(path).name:
        os._exit(9)
    return real_rmtree(path, *a, **k)
P.os.replace, P.shutil.rmtree = replace, rmtree
warnings.simplefilter("ignore")
P.pack_recording(sys.argv[1], sys.argv[2], allow_protocol_errors=True, clip_seconds=0.25)
"""


@pytest.mark.parametrize("point", ["before_rename_in", "before_delete_old"])
def test_crash_inside_the_session_swap_is_recovered_by_the_next_pack(recordings, tmp_path, point):
    root = tmp_path / "root"
    _pack(recordings[0], root)
    old_session = _tree(root / layout.session_dir(SID_A))
    proc = subprocess.run(
        [sys.executable, "-c", _CRASH, str(recordings[0]), str(root), point],
        capture_output=True,
        text=True,
        timeout=HANG_TIMEOUT_S,
        env=child_env(),
    )
    assert proc.returncode == 9, proc.stderr  # it really died inside the swap
    # the next pack, of ANOTHER recording, must not lose session A
    _pack(recordings[1], root)
    ds = DatasetRoot(root)
    assert set(ds.session_ids) == {SID_A, SID_B}
    got = _tree(root / layout.session_dir(SID_A))
    if point == "before_rename_in":
        assert got == old_session  # the aside copy was put back, byte for byte
    else:
        assert ds.session(SID_A).info["clip_seconds"] == 0.25  # the new copy was already in: kept
    assert not list(root.glob(f"{layout.STAGING_DIR}/*"))  # no aside copy or half-built session left
    assert validate_card(root) == [] and json.loads((root / layout.INFO_PATH).read_text())["sessions"] == 2


# -- concurrent writers ------------------------------------------------------------------------
@pytest.mark.slow
def test_concurrent_packs_leave_info_and_card_consistent(recordings, tmp_path, monkeypatch):
    """Pack A renders its card slowly; pack B swaps in meanwhile. Without the root lock, A's stale
    card (one session, no override) overwrote B's; with it, B waits and sees both sessions."""
    import caltennis_data.dataset.pack as pack_mod

    root = tmp_path / "root"
    real_render = pack_mod.render_card
    first = threading.Event()

    def slow_first_render(*a, **k):
        text = real_render(*a, **k)
        if not first.is_set():
            first.set()
            time.sleep(2.0)
        return text

    monkeypatch.setattr(pack_mod, "render_card", slow_first_render)
    rec_b_unverified = tmp_path / "B"
    shutil.copytree(recordings[1], rec_b_unverified)
    shutil.rmtree(rec_b_unverified / "anonymized")  # B is packed with the faces override
    errors: list[BaseException] = []

    def run(fn):
        try:
            fn()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    ta = threading.Thread(target=run, args=(lambda: _pack(recordings[0], root),))
    ta.start()
    assert first.wait(30)
    tb = threading.Thread(target=run, args=(lambda: _pack(rec_b_unverified, root, allow_unverified_faces=True),))
    tb.start()
    ta.join(60)
    tb.join(60)
    assert not errors, errors
    info = json.loads((root / layout.INFO_PATH).read_text())
    card = (root / layout.CARD_PATH).read_text()
    assert info["sessions"] == 2 and read_card_yaml(root)["caltennis"]["sessions"] == 2
    assert f"{SID_B}: unverified faces" in card and "Overrides used when packing: none" not in card


def _first_line_with(stream, text: str, timeout_s: float) -> str | None:
    """The first line of ``stream`` containing ``text``, with the lines before it; None on time-out or EOF."""
    seen: list[str] = []
    found = threading.Event()

    def read():
        for line in stream:
            seen.append(line)
            if text in line:
                found.set()
                return

    threading.Thread(target=read, daemon=True).start()
    return "".join(seen) if found.wait(timeout_s) else None


@pytest.mark.slow
def test_deface_waits_for_another_writer_of_the_same_output_or_fails_clearly(recordings, tmp_path):
    rec = tmp_path / "rec"
    shutil.copytree(recordings[0], rec)
    out = tmp_path / "anon"
    out.mkdir()
    lock = lock_path_for(out)
    with exclusive_lock(lock, "test holder"):
        res = run_cli(["deface", rec / "X1.mov", out / "X1.mov"], env={"CALTENNIS_LOCK_TIMEOUT_S": "1"})
        assert res.returncode == 3 and "locked by another caltennis process" in res.stderr, res.stderr
        assert not list(out.iterdir())  # nothing written while another run held the output
        waiting = start_cli(["deface", rec / "X1.mov", out / "X1.mov", "--mode", "solid"])
        # released only once the child says it waits (its start-up takes seconds on a loaded machine)
        said = _first_line_with(waiting.stderr, "waiting", timeout_s=HANG_TIMEOUT_S)
        assert said is not None and waiting.poll() is None, said  # still waiting for the lock
        assert not list(out.iterdir())
    _, err = waiting.communicate(timeout=HANG_TIMEOUT_S)
    assert waiting.returncode == 0, said + err
    header = json.loads((out / "X1.masks.jsonl").read_text().splitlines()[0])
    assert header["mode"] == "solid"


def test_lock_times_out_with_busy_error_and_is_released_on_exit(tmp_path):
    lock = tmp_path / ".x.lock"
    with exclusive_lock(lock, "thing"):
        with pytest.raises(BusyError, match="thing is locked"):
            with exclusive_lock(lock, "thing", timeout_s=0.2):
                pass
    # a holder that is killed releases the lock: the OS drops it with the process
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, os, time; fd = os.open(%r, os.O_RDWR | os.O_CREAT); "
            "fcntl.flock(fd, fcntl.LOCK_EX); print('held', flush=True); time.sleep(60)" % str(lock),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(BusyError):
        with exclusive_lock(lock, "thing", timeout_s=0.2):
            pass
    holder.kill()
    holder.wait(10)
    with exclusive_lock(lock, "thing", timeout_s=5):
        pass


def test_synth_refuses_to_write_over_a_real_recording(recordings, tmp_path, capsys):
    rec = tmp_path / "rec"
    shutil.copytree(recordings[0], rec)
    before = _tree(rec)
    assert main(["synth", str(rec), "--cameras", "2", "--seconds", "0.5", "--size", "160x90"]) == 2
    assert "did not write" in capsys.readouterr().err
    assert _tree(rec) == before


def test_evaluate_to_an_output_another_run_is_writing_fails_clearly(tmp_path):
    from caltennis_data._lock import output_lock

    out = tmp_path / "out"
    with output_lock(out, "test holder"):
        res = run_cli(
            ["evaluate", tmp_path, "--predictions", tmp_path, "--out", out], env={"CALTENNIS_LOCK_TIMEOUT_S": "0.5"}
        )
    assert res.returncode == 3 and "evaluate output" in res.stderr and "locked" in res.stderr, res.stderr
    assert not out.exists()
