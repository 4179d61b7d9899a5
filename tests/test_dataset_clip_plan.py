"""One clip plan: the packed ``clips`` table, ``MultiViewClipDataset`` and ``IterableClipDataset`` agree,
the frame-validity rule holds on every view at both ends of its video, and ranks get equal epochs."""

from __future__ import annotations

import multiprocessing as mp
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from caltennis_data.dataset.clip_plan import ClipPlan, ClipSettings
from caltennis_data.dataset.iterable import IterableClipDataset
from caltennis_data.dataset.pack import pack_recording
from caltennis_data.dataset.reader import DatasetRoot
from caltennis_data.dataset.torch_dataset import MultiViewClipDataset
from caltennis_data.errors import DatasetError
from caltennis_data.media.framecode import read_frame_code
from caltennis_data.testing.dataset import make_recording, reference_selection

SID = "2026-03-14_test-court_A"
# 60 fps; W_02 starts 12 ms late (0.72 of a frame), E_03 a quarter second early
OFFSETS = {"W_01": 0.0, "W_02": 0.012, "E_03": -0.25}
FPS = 60.0


@pytest.fixture(scope="module")
def packed(tmp_path_factory):
    base = tmp_path_factory.mktemp("plan")
    truth = make_recording(
        base / "rec", n_frames=(150, 140, 130), fps=FPS, offsets_s=OFFSETS, size=(128, 96), anonymized=False
    )
    root = base / "root"
    with pytest.warns(UserWarning):
        pack_recording(
            truth.recording,
            root,
            allow_protocol_errors=True,
            allow_unverified_faces=True,
            clip_seconds=0.5,
            clip_stride_s=0.25,
        )
    return root, truth


KW = dict(clip_seconds=0.5, stride_s=0.25, min_views=1)


def test_table_map_style_and_iterable_give_the_same_clips_and_frames(packed):
    root, truth = packed
    table = DatasetRoot(root).clips()
    ds = MultiViewClipDataset(root, target_fps=FPS, **KW)
    it = IterableClipDataset(root, target_fps=FPS, **KW)
    # the same clip starts: from the earliest first frame (E_03's), every 0.25 s
    first = min(truth.session_times(c)[0] for c in OFFSETS)
    starts = [r["start_time_s"] for r in table]
    assert starts[0] == pytest.approx(first, abs=1e-12)
    np.testing.assert_allclose(np.diff(starts), 0.25, atol=1e-9)
    assert [t for _, t in ds.start_times()] == starts
    assert [float(x["query_times"][0]) for x in it] == starts
    # the default target_fps is the rate the table was laid at (the videos' own 60 fps)
    assert MultiViewClipDataset(root, **KW).start_times() == ds.start_times()
    for k, row in enumerate(table):
        info = ds.clip_info(k)
        q = info.query_times
        assert len(q) == 30 and row["end_time_s"] - row["start_time_s"] == pytest.approx(0.5)
        for v, cam in enumerate(info.camera_ids):
            exp_idx, exp_ok = reference_selection(truth.session_times(cam), q)
            np.testing.assert_array_equal(info.frame_indices[v], exp_idx, err_msg=f"{k} {cam}")
            t = truth.session_times(cam)
            covers = exp_ok[0] and exp_ok[-1]
            assert (cam in row["camera_ids"]) == covers
            if covers:
                j = row["camera_ids"].index(cam)
                assert row["start_frames"][j] == exp_idx[exp_ok][0]
                assert row["num_frames"][j] == exp_idx[exp_ok][-1] - exp_idx[exp_ok][0] + 1
                assert row["video_paths"][j].endswith(f"{cam}.mov")
            assert np.all(np.abs(t[exp_idx[exp_ok]] - q[exp_ok]) < 0.5 / FPS + 1e-9)


def test_the_12_ms_late_camera_shows_the_nearest_frame_in_table_and_loader(packed):
    root, truth = packed
    table = DatasetRoot(root).clips()
    # W_01 frame 60 is at session time 1.0 s; W_02's frames are at k/60 + 0.012 s, so its nearest
    # frame to 1.0 s is 59 (0.9953 s, 4.7 ms away), not 60 (1.012 s, 12 ms away)
    start = truth.session_times("W_01")[60]
    row = next(r for r in table if abs(r["start_time_s"] - start) < 1e-9)
    assert row["start_frames"][row["camera_ids"].index("W_01")] == 60
    assert row["start_frames"][row["camera_ids"].index("W_02")] == 59
    ds = MultiViewClipDataset(root, target_fps=FPS, **KW)
    item = ds.item_at(SID, row["start_time_s"])
    v = item["camera_ids"].index("W_02")
    assert int(item["frame_indices"][v, 0]) == 59 and read_frame_code(item["frames"][v, 0].numpy()) == 59
    assert list(map(tuple, ds.start_times())) == [(SID, r["start_time_s"]) for r in table]
    # and the iterable gives the same item, pixels included
    it = IterableClipDataset(root, target_fps=FPS, **KW)
    same = next(x for x in it if abs(float(x["query_times"][0]) - row["start_time_s"]) < 1e-12)
    assert torch.equal(same["frames"], item["frames"]) and torch.equal(same["frame_indices"], item["frame_indices"])


@pytest.mark.parametrize("cam", list(OFFSETS))
def test_valid_only_within_half_a_frame_at_both_ends_of_every_view(packed, cam):
    root, truth = packed
    t = truth.session_times(cam)
    h = 0.5 / FPS
    ds = MultiViewClipDataset(root, num_frames=1, target_fps=FPS)
    cases = [  # (query time, frame expected or -1 for padding)
        (t[0] - 1.2 * h, -1),
        (t[0] - h, 0),
        (t[0] - 0.8 * h, 0),
        (t[0] + 0.99 * h, 0),
        (t[0] + h, 1),
        (t[-1] - h, len(t) - 1),
        (t[-1] + 0.8 * h, len(t) - 1),
        (t[-1] + h, -1),
        (t[-1] + 1.2 * h, -1),
    ]
    for q, frame in cases:
        item = ds.item_at(SID, q)
        v = item["camera_ids"].index(cam)
        assert int(item["frame_indices"][v, 0]) == frame, (cam, q - t[0], q - t[-1])
        assert bool(item["valid"][v, 0]) == (frame >= 0)
        if frame >= 0:
            assert read_frame_code(item["frames"][v, 0].numpy()) == frame
            assert float(item["timestamps"][v, 0]) == pytest.approx(t[frame], abs=1e-12)
        else:
            assert (item["frames"][v, 0] == 0).all() and np.isnan(float(item["timestamps"][v, 0]))


def test_queries_at_the_video_rate_never_show_a_frame_twice(packed):
    """The demo's bug: W_02's first frame shown for two query times, both marked valid."""
    root, _ = packed
    ds = MultiViewClipDataset(root, target_fps=FPS, clip_seconds=1.0, min_views=1)
    for k in range(len(ds)):
        info = ds.clip_info(k)
        for v, cam in enumerate(info.camera_ids):
            shown = info.frame_indices[v][info.valid[v]]
            assert len(shown) == len(set(shown.tolist())), (k, cam)
            assert np.all(np.diff(shown) == 1), (k, cam)  # no gaps in these videos: consecutive frames
            gap = np.abs(info.timestamps[v][info.valid[v]] - info.query_times[info.valid[v]])
            assert np.all(gap < 0.5 / FPS + 1e-9)


def test_clip_count_is_bounded_before_allocating():
    times = {"A": np.arange(100) / 10.0}
    plan = ClipPlan.build("S", times, ClipSettings(num_frames=2, fps=10.0, stride_s=1e-3))
    # starts every 1 ms from the first frame while the last query s + 0.1 < 9.9 + 0.05 (half a frame)
    assert len(plan) == 9_850
    with pytest.raises(DatasetError, match=r"session S: 9,85. clips .* \(limit 1,000\)"):
        ClipPlan.build("S", times, ClipSettings(num_frames=2, fps=10.0, stride_s=1e-3, max_clips=1000))
    # a camera a day away costs its own clips, not the empty day between
    far = {"A": np.arange(100) / 10.0, "B": 86_000.0 + np.arange(100) / 10.0}
    plan = ClipPlan.build("S", far, ClipSettings(num_frames=10, fps=10.0))
    assert len(plan) == 20 and plan.starts[10] == pytest.approx(86_000.0)


def _epoch(root, rank, workers):
    it = IterableClipDataset(
        root, rank=rank, world_size=2, shuffle=True, seed=4, target_fps=FPS, num_frames=2, stride_s=0.15
    )
    dl = torch.utils.data.DataLoader(
        it, batch_size=None, num_workers=workers, multiprocessing_context=mp.get_context("fork") if workers else None
    )
    return it, [(x["session_id"], round(float(x["query_times"][0]), 9)) for x in dl]


def test_iterable_two_ranks_two_workers_equal_epochs_and_len(packed):
    root, _ = packed
    every = {
        (s, round(t, 9))
        for s, t in MultiViewClipDataset(root, target_fps=FPS, num_frames=2, stride_s=0.15).start_times()
    }
    assert len(every) % 4 == 3  # an uneven count: 19: the old split gave ranks 10 and 9 clips
    got = [_epoch(root, rank, workers=2) for rank in range(2)]
    lens = [len(it) for it, _ in got]
    assert lens == [len(items) for _, items in got] == [-(-len(every) // 2)] * 2
    assert set(got[0][1]) | set(got[1][1]) == every


@pytest.mark.slow  # ~23 s on 2 cores: two spawned torch processes, each with two DataLoader workers
def test_torch_distributed_gloo_two_ranks_do_not_hang(packed, tmp_path):
    """Two gloo processes all-reduce once per clip: unequal epochs would block one of them forever."""
    root, _ = packed
    script = tmp_path / "ddp.py"
    script.write_text(
        textwrap.dedent(f"""
        import multiprocessing as mp, sys, torch, torch.distributed as dist
        from caltennis_data.dataset.iterable import IterableClipDataset

        def run(rank):
            dist.init_process_group("gloo", init_method="file://{tmp_path / "pg"}", rank=rank, world_size=2)
            it = IterableClipDataset({str(root)!r}, rank=rank, world_size=2, shuffle=True, seed=1,
                                     target_fps=60.0, num_frames=2, stride_s=0.15)
            dl = torch.utils.data.DataLoader(it, batch_size=1, num_workers=2, collate_fn=lambda b: len(b),
                                             multiprocessing_context=mp.get_context("fork"))
            steps = 0
            for n in dl:
                dist.all_reduce(torch.ones(1))
                steps += 1
            dist.barrier()
            with open({str(tmp_path)!r} + f"/rank{{rank}}.txt", "w") as fh:  # one file each: no interleaved output
                fh.write(f"{{len(it)}} {{steps}}")
            dist.destroy_process_group()

        if __name__ == "__main__":
            torch.multiprocessing.spawn(run, nprocs=2, join=True)
    """)
    )
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (len0, steps0), (len1, steps1) = ((tmp_path / f"rank{r}.txt").read_text().split() for r in (0, 1))
    assert len0 == steps0 == len1 == steps1 and int(len0) > 0  # equal epochs, each of len() steps


def test_a_packed_offset_past_the_bounds_is_refused(packed, tmp_path):
    import shutil

    import pyarrow.parquet as pq

    from caltennis_data.dataset import layout
    from caltennis_data.dataset.features import rows_to_table

    root = tmp_path / "root"
    shutil.copytree(packed[0], root)
    path = root / layout.meta_path(SID, "videos", "train")
    rows = pq.read_table(path).to_pylist()
    rows[1]["offset_s"] = 1e12  # a hostile or corrupt videos table: W_02 "a million days" away
    pq.write_table(rows_to_table("videos", rows), path)
    with pytest.raises(DatasetError, match=r"session .* camera W_02: videos table offset_s=1e\+12 s is outside"):
        MultiViewClipDataset(root, target_fps=FPS, **KW)
