"""PyAV decode backend: seek to a keyframe, decode forward, pick frames by PTS.

With an output size, colour conversion and resize are one swscale call at that size (area
interpolation when shrinking), and the full-size RGB frame is never made, except for an integer
downscale (1920x1080 -> 960x540), where swscale's unscaled RGB conversion plus OpenCV's area
resize (which has a fast path for integer factors, and writes into the reader's buffer) costs
less. CPU per 1080p frame, measured (2 cores, loaded): to 960x540 one swscale call 3.6 ms, RGB +
``cv2.resize`` 1.9 ms; to 512x288 one swscale call 2.0 ms, RGB + ``cv2.resize`` 10.0 ms.

Frames that are not asked for are sent to the decoder with ``skip_frame = NONREF`` (decided per
packet, by its PTS): a non-reference B-frame in a GOP's lead-in, or between the frames of a
30-fps clip of 60-fps video, is never decoded. Measured on 60 s of camera-like 1080p60 H.264 at
24 Mbit/s (three B-frames per P-frame, GOP 60), this against the base's skipping (only far before
a target), interleaved, 6 random starts, single-threaded: CPU per delivered frame of a 30-fps
request -8.5 % (per start -20 % to +5 %; the frames between the targets are non-reference ones
for half the starts), of a 60-fps request unchanged (-0.1 %). ``tests/test_media_decode.py``
proves that frames are skipped and every asked-for one exact.

RGB conversion uses a :class:`av.video.reformatter.VideoReformatter` owned by this backend, i.e.
by this process (swscale ``threads=1`` by default). PyAV's implicit ``frame.to_ndarray(
format="rgb24")`` shares a reformatter whose threaded swscale context a forked DataLoader worker
inherits with dead threads: the worker then hangs on its first conversion [measured, PyAV
18.1.1]. A reformatter created in the worker itself does not (tests/test_media_fork.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from caltennis_data.errors import DecodeError
from caltennis_data.media.decode.base import FrameBackend
from caltennis_data.media.probe import PacketIndex

__all__ = ["PyAVBackend", "frame_to_rgb"]

#: Decode forward instead of seeking when the target is at most this many frames ahead.
_FORWARD_LIMIT = 24


def _integer_downscale(frame, size: tuple[int, int]) -> bool:
    """True when ``size`` divides the frame by the same integer in both directions."""
    w, h = size
    return frame.width % w == 0 and frame.height % h == 0 and frame.width // w == frame.height // h > 1


def frame_to_rgb(frame, size: tuple[int, int] | None, reformatter, *, threads: int = 1) -> np.ndarray:
    """A decoded ``av.VideoFrame`` as (H, W, 3) uint8 RGB, the backend's conversion (module docstring).

    At ``size`` in one swscale call (area when shrinking), except for ``None``, the stored size or
    an integer downscale, where the frame comes at its stored size (resize it with
    :func:`caltennis_data.media.decode.base.resize_frame`, as the reader does). The array may be a
    view of the converted frame. ``reformatter`` is this process's
    :class:`av.video.reformatter.VideoReformatter`.
    """
    if size is None or (frame.width, frame.height) == tuple(size) or _integer_downscale(frame, size):
        out = reformatter.reformat(frame, format="rgb24", threads=threads)
    else:
        w, h = size
        shrink = w < frame.width and h < frame.height
        out = reformatter.reformat(
            frame,
            width=w,
            height=h,
            format="rgb24",
            interpolation="AREA" if shrink else "BILINEAR",
            threads=threads,
        )
    return out.to_ndarray()


class PyAVBackend(FrameBackend):
    """Frame-exact decoding with PyAV (see the module docstring)."""

    name = "pyav"
    resizes = True

    def __init__(
        self, path: Path, index: PacketIndex, threads: int, size: tuple[int, int] | None = None, *, sws_threads: int = 1
    ) -> None:
        import av
        from av.video.reformatter import VideoReformatter

        super().__init__(path, index, threads, size)
        try:
            self._container = av.open(str(path))
        except av.error.FFmpegError as exc:
            raise DecodeError(f"{path}: cannot be opened for decoding ({exc})") from exc
        self._stream = self._container.streams.video[0]
        cc = self._stream.codec_context
        if threads != 1:
            cc.thread_type = "AUTO"
            cc.thread_count = int(threads)
        else:  # one thread means one: PyAV's default is FFmpeg's automatic count of slice threads
            cc.thread_count = 1
        self._reformatter = VideoReformatter()
        self._sws_threads = int(sws_threads)
        self._pts_to_index = {int(p): i for i, p in enumerate(index.pts.tolist())}
        self._keyframes = np.flatnonzero(index.keyframe)
        if self._keyframes.size == 0 or self._keyframes[0] != 0:
            self._keyframes = np.concatenate([[0], self._keyframes]).astype(np.int64)
        self._frames = None  # iterator of decoded frames
        self._pos = -1  # index of the last frame taken from the iterator
        self._skipping = False
        self._wanted: frozenset[int] = frozenset()  # PTS of the frames the current call asks for
        self._skip_ok = True

    def _keyframe_at_or_before(self, i: int) -> int:
        k = int(np.searchsorted(self._keyframes, i, side="right")) - 1
        return int(self._keyframes[max(k, 0)])

    def _seek(self, key_index: int) -> None:
        import av

        target = int(self.index.pts[key_index])
        try:
            if key_index == 0:
                self._container.seek(0, stream=self._stream, backward=True, any_frame=False)
            else:
                self._container.seek(target, stream=self._stream, backward=True, any_frame=False)
        except av.error.FFmpegError as exc:
            raise DecodeError(f"{self.path}: seeking to frame {key_index} failed ({exc})") from exc
        self._frames = self._decoded_frames()
        self._pos = key_index - 1  # (a seek may land earlier: frames are matched by PTS)

    def _decoded_frames(self):
        """Decoded frames from the current position. Packets are demuxed here, so that a packet
        that is no frame asked for reaches the decoder with ``skip_frame = NONREF``: a frame no
        other frame refers to (a non-reference B-frame) is then not decoded at all. The decision
        is per packet (its own PTS, read when it is sent, also with frame threads), so it holds
        for a GOP's lead-in and for the frames between the frames of a 30-fps clip of 60-fps
        video. Keyframes and reference frames are always decoded."""
        cc = self._stream.codec_context
        for packet in self._container.demux(self._stream):
            pts = packet.pts
            self._set_skipping(
                self._skip_ok
                and packet.size > 0
                and pts is not None
                and not packet.is_keyframe
                and pts not in self._wanted
            )
            yield from cc.decode(packet)  # an empty packet (the end) flushes the decoder

    def _set_skipping(self, on: bool) -> None:
        if on != self._skipping:
            self._stream.codec_context.skip_frame = "NONREF" if on else "DEFAULT"
            self._skipping = on

    def _to_rgb(self, frame) -> np.ndarray:
        return frame_to_rgb(frame, self.size, self._reformatter, threads=self._sws_threads)

    def _next_frame(self, want: int):
        import av

        try:
            return next(self._frames)
        except StopIteration:
            return None
        except av.error.FFmpegError as exc:
            raise DecodeError(
                f"{self.path}: decoding failed while looking for frame {want} ({exc}); the file is corrupt."
            ) from exc

    def decode(self, indices: np.ndarray) -> Iterator[np.ndarray]:
        self._wanted = frozenset(int(p) for p in self.index.pts[np.asarray(indices, dtype=np.int64)].tolist())
        for t in indices:
            yield self._decode_one(int(t))

    def _decode_one(self, t: int) -> np.ndarray:
        key = self._keyframe_at_or_before(t)
        forward_ok = (
            self._frames is not None and self._pos < t and (key <= self._pos or t - self._pos <= _FORWARD_LIMIT)
        )
        attempts = [key] if not forward_ok else [None, key]
        # If a seek lands after the target (a seek index coarser than the packets), fall back to
        # an earlier keyframe, and finally to decoding from the start.
        earlier = self._keyframes[self._keyframes < key]
        if earlier.size:
            attempts.append(int(earlier[-1]))
        attempts.append(0)
        for n_try, start in enumerate(attempts):
            if start is not None:
                self._seek(start)
            # a retry decodes every frame: a target skipped by mistake is caught by the PTS check
            self._skip_ok = n_try == 0 or (n_try == 1 and attempts[0] is None)
            while True:
                frame = self._next_frame(t)
                if frame is None:
                    break
                idx = self._pts_to_index.get(frame.pts) if frame.pts is not None else None
                if idx is None:
                    continue  # e.g. a frame an edit list hides
                self._pos = idx
                if idx == t:
                    return self._to_rgb(frame)
                if idx > t:
                    break
        raise DecodeError(
            f"{self.path}: frame {t} (pts {self.index.pts_s[t]:.6f} s) was not produced by the decoder; "
            "the file is corrupt or its index disagrees with its data."
        )

    def close(self) -> None:
        if self._container is not None:
            self._container.close()
            self._container = None
            self._frames = None
