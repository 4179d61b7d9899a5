"""Frame-exact decoding, proven with the frame code drawn into every frame of the test videos."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from caltennis_data.errors import DecodeError, FrameTimestampError, UsageError
from caltennis_data.media import DecoderBackend, ReaderCache, VideoReader, read_frame_code
from caltennis_data.testing.videos import make_test_video

N = 72


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("decode")
    out = {}
    for codec in ("h264", "hevc"):
        out[(codec, "cfr")] = make_test_video(d / f"cfr_{codec}.mov", n_frames=N, codec=codec, gop=12)
        # VFR: drops at 60 fps, then Auto-FPS style 30 fps with another drop, odd start.
        out[(codec, "vfr")] = make_test_video(
            d / f"vfr_{codec}.mp4",
            n_frames=N,
            codec=codec,
            gop=12,
            drop=[5, 6, 7, 20, 60],
            slow_from=40,
            slow_fps=30,
            start_s=0.35,
        )
    return out


def codes(frames: np.ndarray) -> list[int]:
    return [read_frame_code(f) for f in frames]


def reader(tv, backend, **kw) -> VideoReader:
    if backend == "decord" and tv.codec != "h264":
        pytest.skip("decord refuses HEVC (tested in test_decord_refuses_hevc)")
    return VideoReader(tv.path, backend, **kw)


CASES = [
    (c, k, b)
    for c in ("h264", "hevc")
    for k in ("cfr", "vfr")
    for b in ("pyav", "decord")
    if not (b == "decord" and c == "hevc")
]


@pytest.mark.parametrize("codec,kind,backend", CASES)
def test_sparse_any_order_with_duplicates(videos, codec, kind, backend):
    tv = videos[(codec, kind)]
    r = reader(tv, backend)
    assert r.frame_count == N
    np.testing.assert_array_equal(r.pts_s, tv.pts_s)
    idx = np.random.default_rng(7).integers(0, N, size=30)
    idx = np.r_[idx, idx[:3], [N - 1, 0]]
    frames = r.get_frames(idx)
    assert frames.shape == (idx.size, tv.height, tv.width, 3) and frames.dtype == np.uint8
    assert codes(frames) == idx.tolist()


@pytest.mark.parametrize("codec,kind,backend", CASES)
def test_contiguous_ranges(videos, codec, kind, backend):
    r = reader(videos[(codec, kind)], backend)
    assert codes(r.get_range(30, 55)) == list(range(30, 55))
    assert codes(r.get_range(3, 20, 4)) == list(range(3, 20, 4))
    assert codes(r.get_range(0, 5)) == list(range(5))  # backwards after a later range: reseeks


@pytest.mark.parametrize("codec,kind,backend", CASES)
def test_by_timestamp(videos, codec, kind, backend):
    tv = videos[(codec, kind)]
    r = reader(tv, backend)
    want = np.array([50, 2, 41, 41, 71, 0, 33])
    jitter = np.array([0.004, -0.006, 0.0, 0.002, -0.003, 0.001, -0.0049])  # < half an interval
    frames, idx = r.get_frames_at(tv.pts_s[want] + jitter)
    assert idx.tolist() == want.tolist()
    assert codes(frames) == want.tolist()


@pytest.mark.parametrize("codec,kind,backend", CASES)
def test_decode_time_resize(videos, codec, kind, backend):
    r = reader(videos[(codec, kind)], backend, size=(96, 72))
    idx = [44, 3, 17, 60]
    frames = r.get_frames(idx)
    assert frames.shape == (4, 72, 96, 3)
    assert codes(frames) == idx
    assert r.frame_size == (96, 72)


@pytest.mark.parametrize("kind", ["cfr", "vfr"])
@pytest.mark.parametrize("size", [None, (64, 48)])
def test_backends_return_identical_frames(videos, kind, size):
    tv = videos[("h264", kind)]
    idx = [0, 13, 14, 40, 41, 70, 25]
    a = VideoReader(tv.path, "pyav", size=size).get_frames(idx)
    b = VideoReader(tv.path, "decord", size=size).get_frames(idx)
    if size is None:
        np.testing.assert_array_equal(a, b)  # the same swscale conversion: bit-identical
    else:  # PyAV converts and resizes in one swscale call, decord's frames are resized by OpenCV
        # 4.7 levels on this small, saturated texture (chroma is resampled once, not twice);
        # 0.8 on natural 1080p footage resized to 960x540 (measured).
        assert codes(a) == codes(b) == idx
        assert np.mean(np.abs(a.astype(int) - b)) < 6.0


def test_resize_at_decode_into_a_given_buffer(videos):
    import cv2

    tv = videos[("h264", "cfr")]
    idx = [5, 60, 5, 61]
    full = VideoReader(tv.path).get_frames(idx)
    buf = np.zeros((3, len(idx), 72, 96), np.uint8)  # channels first: the reader writes a transposed view
    got = VideoReader(tv.path, size=(96, 72)).get_frames(idx, out=buf.transpose(1, 2, 3, 0))
    assert got.base is buf or np.shares_memory(got, buf)
    assert codes(buf.transpose(1, 2, 3, 0)) == idx
    for g, f in zip(buf.transpose(1, 2, 3, 0), full):  # swscale area at the output size ~ OpenCV area
        ref = cv2.resize(f, (96, 72), interpolation=cv2.INTER_AREA)
        assert np.mean(np.abs(g.astype(int) - ref)) < 6.0  # see test_backends_return_identical_frames
    with pytest.raises(UsageError, match="out must be"):
        VideoReader(tv.path, size=(96, 72)).get_frames(idx, out=np.zeros((4, 72, 95, 3), np.uint8))


def test_decoded_pixels_are_close_to_what_was_written(videos):
    from caltennis_data.testing.videos import coded_frames

    tv = videos[("h264", "cfr")]
    truth = list(coded_frames(N, tv.width, tv.height))
    got = VideoReader(tv.path).get_frames([0, 37])
    for g, i in zip(got, [0, 37]):
        assert np.mean(np.abs(g.astype(int) - truth[i].astype(int))) < 6.0  # crf 20 of a noisy texture


def test_decord_refuses_hevc(videos):
    r = VideoReader(videos[("hevc", "cfr")].path, "decord")
    with pytest.raises(DecodeError, match="decord"):
        r.get_frames([3])
    assert VideoReader(videos[("hevc", "cfr")].path, "auto").resolved_backend is DecoderBackend.PYAV


def test_long_gop_deep_seek(tmp_path):
    tv = make_test_video(tmp_path / "longgop.mp4", n_frames=150, gop=None, width=64, height=48)  # x264 default GOP 250
    r = VideoReader(tv.path)
    assert codes(r.get_frames([149, 75, 148, 1])) == [149, 75, 148, 1]


def test_index_errors_name_the_file(videos):
    tv = videos[("h264", "vfr")]
    r = VideoReader(tv.path)
    for bad in ([N], [-1], [0, N + 5]):
        with pytest.raises(FrameTimestampError, match=tv.path.name) as ei:
            r.get_frames(bad)
        assert "out of range" in str(ei.value)
    with pytest.raises(IndexError):  # FrameTimestampError is also an IndexError
        r[N]
    with pytest.raises(FrameTimestampError):
        r.get_range(10, N + 1)


def test_timestamps_outside_the_video_or_in_a_gap(videos):
    tv = videos[("h264", "vfr")]
    r = VideoReader(tv.path)
    with pytest.raises(FrameTimestampError, match="before the first frame"):
        r.get_frames_at([tv.pts_s[0] - 0.05])
    with pytest.raises(FrameTimestampError, match="after the last frame"):
        r.get_frames_at([tv.pts_s[-1] + 0.1])
    # Slots 5-7 are dropped: the middle of that gap is 2 intervals away from any frame.
    gap_mid = 0.35 + 6 / 60
    with pytest.raises(FrameTimestampError, match="gap") as ei:
        r.get_frames_at([gap_mid])
    # gap_mid is as far from frame 4 as from frame 5: the one rule (clock.frames_shown_at) takes the later
    assert tv.path.name in str(ei.value) and "nearest is frame 5" in str(ei.value)
    # An explicit tolerance accepts it.
    _, idx = r.get_frames_at([gap_mid], tolerance_s=0.04)
    assert idx.tolist() == [5]


def test_reader_pickles_and_reopens(videos):
    tv = videos[("hevc", "vfr")]
    r = VideoReader(tv.path)
    r.get_frames([3])
    r2 = pickle.loads(pickle.dumps(r))
    assert r2._decoder is None
    assert codes(r2.get_frames([9, 2])) == [9, 2]


def test_inherited_decoder_is_replaced_not_used(videos):
    tv = videos[("h264", "cfr")]
    r = VideoReader(tv.path)
    r.get_frames([1])
    parent = r._decoder
    r._pid = -12345  # what a forked child sees: the decoder was opened by another process
    assert codes(r.get_frames([2])) == [2]
    assert r._decoder is not parent and parent._container is not None  # parent's left alone


def test_reader_cache_is_bounded_lru(videos):
    cache = ReaderCache(max_open=2)
    paths = [videos[k].path for k in [("h264", "cfr"), ("h264", "vfr"), ("hevc", "cfr")]]
    r0 = cache.get(paths[0])
    r0.get_frames([0])
    assert cache.get(paths[0]) is r0
    cache.get(paths[1])
    cache.get(paths[2])
    assert len(cache) == 2
    assert r0._decoder is None  # evicted readers are closed
    assert codes(r0.get_frames([5])) == [5]  # ...and still usable
    cache._pid = -1
    assert len(cache) == 0  # a new process starts with an empty cache


@pytest.mark.parametrize("codec,kind", [(c, k) for c in ("h264", "hevc") for k in ("cfr", "vfr")])
@pytest.mark.parametrize("threads", [1, 0])
def test_strided_and_random_requests_are_exact(videos, codec, kind, threads):
    """Frames not asked for reach the decoder as skippable; every frame asked for still comes
    back exact, in any pattern (strided as a 30-fps clip of 60-fps video, random, after seeks)."""
    tv = videos[(codec, kind)]
    r = VideoReader(tv.path, "pyav", threads=threads)
    n = r.frame_count
    rng = np.random.default_rng(3)
    for _ in range(6):
        start, step = int(rng.integers(0, n - 8)), int(rng.integers(1, 4))
        idx = np.arange(start, n, step)[: int(rng.integers(1, 20))]
        assert codes(r.get_frames(idx)) == idx.tolist()
    idx = np.sort(rng.choice(n, 15, replace=False))
    assert codes(r.get_frames(idx)) == idx.tolist()
    r.close()


@pytest.mark.parametrize("codec", ["h264", "hevc"])
@pytest.mark.parametrize("threads", [1, 0])
def test_frames_not_asked_for_are_not_decoded_when_nothing_refers_to_them(tmp_path, codec, threads):
    # camera-like footage: the encoders put non-reference B-frames between the references
    tv = make_test_video(tmp_path / f"b_{codec}.mp4", n_frames=48, codec=codec, gop=24, footage="natural")
    r = VideoReader(tv.path, "pyav", threads=threads)
    dec = r._decoder_for_this_process()
    seen = []
    inner = dec._decoded_frames

    def counting():
        for f in inner():
            seen.append(f.pts)
            yield f

    dec._decoded_frames = counting
    for idx in (np.arange(0, 48, 2), np.arange(1, 48, 2), np.arange(30, 34)):
        seen.clear()
        assert codes(r.get_frames(idx)) == idx.tolist()
        every = (idx[-1] + 1) if idx[0] < 24 else idx[-1] - 24 + 1  # all frames from the keyframe on
        assert len(seen) < every, (idx, len(seen), every)
    r.close()
