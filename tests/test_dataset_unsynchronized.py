"""A camera that `caltennis sync` could not place in time is packed, but never used as synchronized.

The unsynchronized camera is put first, in the middle and last: the first position used to make
``pack`` loop forever (``t0 = min(...)`` of a NaN first is NaN, and a grid from NaN never ends).
"""

import json
import math
import multiprocessing as mp

import numpy as np
import pytest

from caltennis_data.dataset import DatasetRoot, pack_recording
from caltennis_data.dataset.clip_plan import ClipPlan, ClipSettings
from caltennis_data.dataset.pack import compute_clips
from caltennis_data.dataset.torch_dataset import MultiViewClipDataset
from caltennis_data.testing.dataset import make_recording

CAMERAS = ("W_01", "W_02", "E_03")


def _compute_in_child(times, out):
    out.put(compute_clips("S", "train", times, {c: c for c in times}, clip_seconds=1.0))


def _compute_with_timeout(times, seconds=20.0):
    """compute_clips in a forked child, so a hang fails the test instead of stalling the suite."""
    ctx = mp.get_context("fork")
    out = ctx.Queue()
    proc = ctx.Process(target=_compute_in_child, args=(times, out))
    proc.start()
    proc.join(seconds)
    if proc.is_alive():
        proc.terminate()
        proc.join()
        pytest.fail(f"compute_clips did not return within {seconds} s")
    return out.get(timeout=5)


@pytest.mark.parametrize("position", [0, 1, 2])
def test_clip_table_of_a_session_with_an_unsynchronized_camera(position):
    times = {c: np.arange(90) / 30.0 + 0.005 * i for i, c in enumerate(CAMERAS)}
    lost = CAMERAS[position]
    times[lost] = np.full(90, np.nan)
    clips = _compute_with_timeout(times)
    placed = [c for c in CAMERAS if c != lost]
    # back-to-back 1-s clips (30 frames spanning 0.967 s) from the earliest first frame of a placed
    # camera; that camera's 90 frames (2.967 s) hold exactly 3 of them
    t0 = 0.005 * min(CAMERAS.index(c) for c in placed)
    assert [c["start_time_s"] for c in clips] == pytest.approx([t0, t0 + 1.0, t0 + 2.0])
    assert all(c["camera_ids"] == placed for c in clips)  # 5 ms apart: within half a frame
    plan = ClipPlan.build("S", times, ClipSettings(num_frames=30, fps=30.0, min_views=3))
    assert len(plan) == 0  # the unsynchronized camera covers nothing


def test_plan_of_only_unsynchronized_cameras_is_empty():
    plan = ClipPlan.build("S", {"A": np.full(5, np.nan)}, ClipSettings(num_frames=2, fps=10.0))
    assert len(plan) == 0
    sel = plan.select(0.0)
    assert not sel.valid.any() and (sel.frame_indices == -1).all()


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return make_recording(tmp_path_factory.mktemp("unsync") / "rec", cameras=CAMERAS, n_frames=45, anonymized=False)


@pytest.mark.parametrize("position", [0, 1, 2])
def test_pack_keeps_an_unsynchronized_camera_out_of_the_clips(recording, tmp_path, caplog, position):
    ref = CAMERAS[1] if position == 0 else CAMERAS[0]
    lost = CAMERAS[position]
    cams = {
        c: {
            "offset_s": recording.offsets_s[c] - recording.offsets_s[ref],
            "drift_ppm": 0.0,
            "confidence": 1.0,
            "method": "audio",
            "synchronized": True,
        }
        for c in CAMERAS
    }
    cams[lost] = {
        "offset_s": None,
        "drift_ppm": 0.0,
        "confidence": 0.0,
        "method": "audio",
        "synchronized": False,
        "reason": "no ball hit matched",
    }
    sync = {"type": "caltennis.sync", "schema_version": 1, "reference": ref, "pairs": [], "cameras": cams}
    (tmp_path / "sync.json").write_text(json.dumps(sync))
    with pytest.warns(UserWarning):
        pack_recording(
            recording.recording,
            tmp_path / "root",
            sync_file=tmp_path / "sync.json",
            allow_unverified_faces=True,
            allow_protocol_errors=True,
            clip_seconds=0.5,
        )
    assert f"camera {lost} is NOT synchronized" in caplog.text
    s = next(DatasetRoot(tmp_path / "root").sessions())
    assert math.isnan(s.offset_s(lost)) and s.offset_s(ref) == 0.0
    placed = [c for c in CAMERAS if c != lost]
    first = min(recording.session_times(c)[0] - recording.offsets_s[ref] for c in placed)
    assert s.info["start_time_s"] == pytest.approx(first, abs=1e-9)
    assert s.clips and all(lost not in c["camera_ids"] for c in s.clips)
    ds = MultiViewClipDataset(tmp_path / "root", num_frames=4, target_fps=30.0)
    v = list(ds.clip_info(0).camera_ids).index(lost)
    assert not any(ds.clip_info(i).valid[v].any() for i in range(len(ds)))
