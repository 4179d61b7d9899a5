"""A batch task uses the CPUs it declares: the CPU budget, and x264's thread count as a recorded parameter.

No Ray: :func:`~caltennis_data.batch.tasks.run_task` is what a Ray worker runs, called here in
this process.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from caltennis_data._threads import configure_decoder, cpu_limit, decoder_threads
from caltennis_data.batch.records import record_path
from caltennis_data.batch.tasks import TaskSpec, run_task
from caltennis_data.media import VideoReader
from caltennis_data.privacy.video import ENCODE_THREADS, deface_video
from caltennis_data.testing.dataset import make_recording

SID = "2026-03-14_test-court_A"


def _recording(folder: Path, size=(256, 192), n_frames=12) -> Path:
    # 256x192: the smallest test size at which x264 really runs 2 threads (at 128x96 it uses one)
    return make_recording(
        folder, session_id=SID, cameras=("X1",), n_frames=n_frames, size=size, anonymized=False, seed=3
    ).recording


def _deface_spec(rec: Path, cpus: int) -> TaskSpec:
    return TaskSpec(f"{SID}/deface/X1", "deface", str(rec), SID, "X1", str(rec / "X1.mov"), str(rec), num_cpus=cpus)


def _x264_threads(video: Path) -> int:
    """The thread count x264 wrote into the stream's settings message (its SEI)."""
    m = re.search(rb" threads=(\d+) ", video.read_bytes())
    assert m, video
    return int(m.group(1))


def _decoded(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


def test_cpu_limit_sizes_the_pools_and_puts_them_back(tmp_path):
    rec = _recording(tmp_path / "r", size=(128, 96), n_frames=3)
    opencv_before = cv2.getNumThreads()
    assert (decoder_threads(0), decoder_threads(3)) == (0, 3)  # no budget: what the caller asked
    with cpu_limit(1):
        assert (decoder_threads(0), decoder_threads(3)) == (1, 1)
        assert cv2.getNumThreads() == 1
        with av.open(str(rec / "X1.mov")) as c:
            s = c.streams.video[0]
            configure_decoder(s)
            assert s.codec_context.thread_count == 1
        with VideoReader(rec / "X1.mov", threads=0) as reader:  # "automatic": the budget
            reader.get_frames([0])
            assert reader._decoder.threads == 1 and reader._decoder._stream.codec_context.thread_count == 1
        threadpoolctl = pytest.importorskip("threadpoolctl")
        assert {p["num_threads"] for p in threadpoolctl.threadpool_info()} <= {1}
    assert cv2.getNumThreads() == opencv_before and decoder_threads(0) == 0
    with av.open(str(rec / "X1.mov")) as c:
        configure_decoder(c.streams.video[0])
        assert c.streams.video[0].codec_context.thread_count == 0  # FFmpeg's automatic count, as before
    with pytest.raises(ValueError, match=">= 1"):
        with cpu_limit(0):
            pass


def test_a_deface_task_records_x264s_threads_and_redoes_another_count(tmp_path):
    rec = _recording(tmp_path / "r")
    anon = rec / "anonymized" / "X1.mov"
    record = record_path(rec, "deface", "X1")
    # A task declaring 2 CPUs encodes on 2 threads, and its record says so.
    two = run_task(_deface_spec(rec, 2))
    assert two["status"] == "ok" and not two["reused"] and two["usage"]["settings"]["cpu_budget"] == 2
    assert _x264_threads(anon) == 2 and json.loads(record.read_text())["params"] == {"encode_threads": 2}
    bytes_two = anon.read_bytes()
    # The same video by a task declaring 1 CPU (what a batch plans): the record of 2 threads is
    # stale, the video is made again on 1 thread, and its bytes and decoded frames change.
    one = run_task(_deface_spec(rec, 1))
    assert one["status"] == "ok" and not one["reused"] and one["usage"]["settings"]["cpu_budget"] == 1
    assert _x264_threads(anon) == 1 and json.loads(record.read_text())["params"] == {"encode_threads": 1}
    assert anon.read_bytes() != bytes_two
    # ... and they are what the library call with 1 x264 thread gives, not its default of 2.
    direct = {n: tmp_path / f"direct_{n}" / "X1.mov" for n in (1, ENCODE_THREADS)}
    for n, out in direct.items():
        deface_video(rec / "X1.mov", out, encode_threads=n)
    batch_frames = _decoded(anon)
    assert all(np.array_equal(a, b) for a, b in zip(batch_frames, _decoded(direct[1]), strict=True))
    assert not all(np.array_equal(a, b) for a, b in zip(batch_frames, _decoded(direct[ENCODE_THREADS])))
    assert (rec / "anonymized" / "X1.masks.jsonl").read_bytes() == direct[1].with_suffix(".masks.jsonl").read_bytes()
    again = run_task(_deface_spec(rec, 1))  # same count: up to date
    assert again["reused"] and again["status"] == "ok"


def test_a_deface_task_keeps_one_cpu_busy_where_the_pools_sized_by_the_machine_keep_more(tmp_path):
    # CPU time of the whole process over that of the thread that ran the work: 1.0 when nothing
    # else computes, more when the libraries' own threads (decoder, x264, OpenCV) work beside it;
    # unlike CPU / wall time it does not depend on the machine's load.
    from caltennis_data.batch.usage import TaskUsage
    from caltennis_data.testing.batch import court_recording

    rec = court_recording(tmp_path / "r", SID, cameras=("S_06",), size=(960, 540), n_frames=6)
    with TaskUsage() as free:  # the single command's pools: decoder threads by the cores, x264 on 2
        deface_video(rec / "S_06.mov", tmp_path / "free" / "S_06.mov")
    task = run_task(TaskSpec(f"{SID}/deface/S_06", "deface", str(rec), SID, "S_06", str(rec / "S_06.mov"), str(rec)))
    ratio = task["usage"]["threads_cpu_ratio"]
    assert task["status"] == "ok" and task["usage"]["settings"]["cpu_budget"] == 1
    assert ratio < 1.06 and free.figures["threads_cpu_ratio"] > ratio + 0.05, (ratio, free.figures)
