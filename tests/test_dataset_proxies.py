"""Training proxies: frame-exact (same frames, same PTS), the original's frame resized, chosen by the loader."""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import pytest

from caltennis_data.dataset import layout
from caltennis_data.dataset.card import read_card_yaml, validate_card
from caltennis_data.dataset.pack import pack_recording
from caltennis_data.dataset.proxies import make_proxies
from caltennis_data.dataset.push import plan_push
from caltennis_data.dataset.reader import DatasetRoot
from caltennis_data.dataset.torch_dataset import MultiViewClipDataset
from caltennis_data.errors import UsageError
from caltennis_data.media.decode import VideoReader
from caltennis_data.media.framecode import read_frame_code
from caltennis_data.media.probe import probe_video
from caltennis_data.testing.dataset import make_recording

SID = "2026-03-14_test-court_A"
SIZE = (256, 144)  # originals; proxies at 128x72 and 192x108 (frame-code cells stay >= 3 px)


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def proxied(tmp_path_factory):
    base = tmp_path_factory.mktemp("proxies")
    # W_02 drops frames 5, 6 and 30 (irregular PTS): the proxy must keep the gap, not renumber.
    truth = make_recording(
        base / "rec",
        cameras=("W_01", "W_02"),
        n_frames=48,
        size=SIZE,
        vfr={"W_02": {"drop": [5, 6, 30]}},
        footage="natural",
    )
    root = base / "root"
    with pytest.warns(UserWarning):
        pack_recording(truth.recording, root, allow_protocol_errors=True, clip_seconds=1.0)
    originals = {p: _sha(p) for p in (root / layout.session_dir(SID) / "videos").glob("*.mov")}
    # CRF 16, not the default 20: frames this small carry more detail per pixel than 1080p footage
    # (at 1920x1080 -> 480x270 CRF 20 keeps >= 37 dB; benchmarks/bench_loader_real.py measures it).
    first = make_proxies(root, size=(128, 72), gop=8, crf=16)
    second = make_proxies(root, size=(192, 108), gop=8, crf=16)
    return root, truth, originals, first, second


@pytest.mark.slow
def test_same_frame_count_and_pts_as_the_original(proxied):
    root, _, _, first, second = proxied
    assert len(first.written) == 2 and len(second.written) == 2 and not first.skipped
    s = DatasetRoot(root).session(SID)
    for cam in s.camera_ids:
        orig = probe_video(s.video_path(cam))
        for row in s.proxies[cam]:
            p = probe_video(root / row["proxy_path"])
            assert p.frame_count == orig.frame_count == row["num_frames"]
            np.testing.assert_array_equal(p.pts_s, orig.pts_s)  # same ticks of the same time base
            assert (p.width, p.height) == (row["width"], row["height"])
            assert p.codec == "h264" and row["bytes"] == (root / row["proxy_path"]).stat().st_size


def test_proxy_frame_is_the_original_frame_resized(proxied):
    root, *_ = proxied
    s = DatasetRoot(root).session(SID)
    for cam in s.camera_ids:
        row = s.proxies[cam][0]
        w, h = row["width"], row["height"]
        with VideoReader(s.video_path(cam)) as o, VideoReader(root / row["proxy_path"]) as p:
            idx = np.arange(o.frame_count)
            orig, prox = o.get_frames(idx), p.get_frames(idx)
        for i in idx:
            ref = cv2.resize(orig[i], (w, h), interpolation=cv2.INTER_AREA)
            mse = np.mean((ref.astype(np.float64) - prox[i]) ** 2)
            psnr = 10 * np.log10(255.0**2 / max(mse, 1e-12))
            assert psnr >= 35.0, (cam, i, psnr)
            assert read_frame_code(prox[i]) == read_frame_code(orig[i]) == i, (cam, i)


def test_keyframe_every_gop_frames(proxied):
    root, *_ = proxied
    with VideoReader(root / layout.proxy_path(SID, "W_01", 128, 72)) as r:
        key = np.flatnonzero(r._ensure_index().keyframe)
    assert key[0] == 0 and np.max(np.diff(np.append(key, r.frame_count))) <= 8


def test_loader_reads_the_smallest_large_enough_proxy(proxied):
    root, truth, *_ = proxied
    s = DatasetRoot(root).session(SID)
    for size, expect in (((128, 72), "128x72"), ((160, 90), "192x108"), ((192, 108), "192x108"), ((200, 112), None)):
        for cam in s.camera_ids:
            got = s.proxy_path(cam, size)
            assert (got.stem.split("_")[-1] if got else None) == expect, (size, cam)
    kw = dict(num_frames=6, target_fps=30.0, stride_s=0.4)
    ds = MultiViewClipDataset(root, size=(160, 90), **kw)
    plain = MultiViewClipDataset(root, size=(160, 90), proxies=False, **kw)
    for i in range(len(ds)):
        a, b = ds[i], plain[i]
        np.testing.assert_array_equal(a["frame_indices"], b["frame_indices"])
        np.testing.assert_array_equal(a["K"], b["K"])  # intrinsics of the delivered 160x90 frames
        for v in range(a["frames"].shape[0]):
            for j in np.flatnonzero(a["valid"][v].numpy()):
                assert read_frame_code(a["frames"][v, j].numpy()) == int(a["frame_indices"][v, j])
        diff = np.abs(a["frames"].numpy().astype(int) - b["frames"].numpy()).mean()
        assert diff < 6.0  # the same pictures (a resize of a resize vs one resize)
    opened = {k[0] for k in ds.pool._cache._readers}
    assert opened and all("/proxies/" in p and p.endswith("_192x108.mp4") for p in opened)
    assert all("/videos/" in k[0] for k in plain.pool._cache._readers)


def test_rerun_keeps_originals_untouched_and_table_card_push(proxied):
    root, _, originals, first, _ = proxied
    again = make_proxies(root, size=(128, 72), gop=8, crf=16)
    assert again.written == [] and sorted(again.kept) == sorted(first.written)
    assert {p: _sha(p) for p in originals} == originals  # never touched
    assert validate_card(root) == []
    cfg = {c["config_name"]: c for c in read_card_yaml(root)["configs"]}
    assert cfg["proxies"]["data_files"] == [{"split": "train", "path": layout.meta_glob("proxies", "train")}]
    plan = plan_push(root, "u/x")
    assert plan.not_uploaded == ()
    assert set(first.written) <= set(plan.files)
    assert layout.meta_path(SID, "proxies", "train") in plan.files


def test_refusals(proxied, tmp_path):
    root, *_ = proxied
    with pytest.raises(UsageError, match="even"):
        make_proxies(root, size=(127, 72))
    with pytest.raises(UsageError, match="gop"):
        make_proxies(root, size=(128, 72), gop=0)
    res = make_proxies(root, size=(256, 144))  # not smaller than the originals
    assert res.written == [] and len(res.skipped) == 2 and "already small" in res.skipped[0]
    res = make_proxies(root, size=(128, 96))  # another aspect ratio
    assert res.written == [] and "aspect ratio" in res.skipped[0]


def test_worker_items_arrive_in_shared_memory_frame_exact(proxied):
    import multiprocessing as mp

    import torch

    from caltennis_data.dataset.torch_dataset import collate_clips

    root, *_ = proxied
    ds = MultiViewClipDataset(root, size=(128, 72), num_frames=6, target_fps=30.0, stride_s=0.5)
    dl = torch.utils.data.DataLoader(
        ds,
        batch_size=1,
        num_workers=1,
        collate_fn=collate_clips,
        timeout=120,
        multiprocessing_context=mp.get_context("fork"),
    )
    n = 0
    for batch in dl:
        assert batch["frames"].is_shared()  # sent through shared memory (the buffer starts uninitialised)
        for v, t in batch["valid"][0].nonzero().tolist():
            assert read_frame_code(batch["frames"][0, v, t].numpy()) == int(batch["frame_indices"][0, v, t])
        assert (batch["frames"][0][~batch["valid"][0]] == 0).all()  # padding is black
        n += 1
    assert n == len(ds)


def test_repack_keeps_the_proxies_of_unchanged_videos_only(tmp_path):
    import warnings

    from caltennis_data.testing.videos import make_test_video

    truth = make_recording(tmp_path / "rec", cameras=("W_01", "W_02"), n_frames=12, anonymized=False)
    root = tmp_path / "root"
    kw = dict(allow_protocol_errors=True, allow_unverified_faces=True, clip_seconds=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pack_recording(truth.recording, root, **kw)
    made = make_proxies(root, size=(64, 48), gop=4)
    before = {p: _sha(root / p) for p in made.written}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = pack_recording(truth.recording, root, **kw)  # the same videos: proxies kept
    assert again.replaced and not any("proxy" in w for w in again.warnings)
    s = DatasetRoot(root).session(SID)
    assert {r["proxy_path"] for c in s.camera_ids for r in s.proxies[c]} == set(before)
    assert {p: _sha(root / p) for p in before} == before
    assert make_proxies(root, size=(64, 48), gop=4).written == []  # rows and files in place
    # W_02 re-recorded (other pictures, same timing): its proxy no longer shows its frames
    make_test_video(truth.recording / "W_02.mov", pts_s=truth.pts_s["W_02"], width=128, height=96, gop=8, seed=7)
    with pytest.warns(UserWarning, match="proxy dropped by the re-pack.*W_02_64x48.mp4.*changed"):
        third = pack_recording(truth.recording, root, **kw)
    assert any("W_02_64x48" in w for w in third.warnings)
    s = DatasetRoot(root).session(SID)
    assert [r["camera_id"] for c in s.camera_ids for r in s.proxies[c]] == ["W_01"]
    assert not (root / layout.proxy_path(SID, "W_02", 64, 48)).exists()
    assert s.proxy_path("W_02", (64, 48)) is None and s.proxy_path("W_01", (64, 48)) is not None
    assert _sha(root / layout.proxy_path(SID, "W_01", 64, 48)) == before[layout.proxy_path(SID, "W_01", 64, 48)]
    assert validate_card(root) == []


def test_generator_based_builder_has_the_proxies_config(proxied, tmp_path):
    from caltennis_data.dataset.features import hf_features
    from loading_script import CalTennisBuilder

    root, *_ = proxied
    b = CalTennisBuilder(config_name="proxies", data_dir=str(root), cache_dir=str(tmp_path / "cache"))
    b.download_and_prepare()
    got = b.as_dataset(split="train")
    assert got.features == hf_features("proxies")
    s = DatasetRoot(root).session(SID)
    want = {(r["camera_id"], r["proxy_path"], r["bytes"]) for c in s.camera_ids for r in s.proxies[c]}
    assert {(r["camera_id"], r["proxy_path"], r["bytes"]) for r in got} == want and len(want) == 4


def test_make_recording_same_video_copies_the_first_view(tmp_path):
    truth = make_recording(tmp_path / "rec", cameras=("W_01", "W_02"), n_frames=6, anonymized=False, same_video=True)
    a, b = truth.recording / "W_01.mov", truth.recording / "W_02.mov"
    assert _sha(a) == _sha(b) and probe_video(b).frame_count == 6
    np.testing.assert_array_equal(truth.pts_s["W_01"], truth.pts_s["W_02"])
    with pytest.raises(ValueError, match="same_video"):
        make_recording(tmp_path / "r2", cameras=("W_01", "W_02"), n_frames=[6, 7], anonymized=False, same_video=True)
