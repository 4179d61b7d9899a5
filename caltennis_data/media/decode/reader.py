"""Frame-exact random access to a video: :class:`VideoReader`.

:class:`VideoReader` selects frames by *presentation timestamp*: the packet index of the file
(every frame's PTS, from the container, in presentation order) defines frame ``i``; a backend
must return exactly the frames whose PTS are ``pts[i]``. Nothing assumes a constant frame rate.

Decoders open lazily and per process: the reader remembers the process id it opened its decoder
in, and a forked DataLoader worker that inherits the reader opens its own (the inherited one is
kept alive but never used, as closing or freeing it would join threads that do not exist in the
child). Readers pickle without their decoder.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from caltennis_data._threads import decoder_threads
from caltennis_data.clock import default_half_interval, frames_shown_at
from caltennis_data.errors import DecodeError, FrameTimestampError, UsageError
from caltennis_data.media.decode.base import DecoderBackend, FrameBackend, resize_frame
from caltennis_data.media.decode.decord_backend import DecordBackend, decord_refusal
from caltennis_data.media.decode.pyav_backend import PyAVBackend
from caltennis_data.media.decode.torchcodec_backend import TorchCodecBackend
from caltennis_data.media.probe import PacketIndex, codec_name, display_rotation, open_container, scan_video_packets
from caltennis_data.units import Pathlike

__all__ = ["VideoReader", "keep_inherited"]

#: Decoders inherited from a parent process, kept alive on purpose in the child. Freeing an
#: inherited decord reader runs its destructor, which hangs the forked child forever (measured,
#: decord 0.6.0: it waits on decoder threads that do not exist after ``fork``). PyAV readers did
#: not hang (measured, also with decoder threads); they are set aside too, as a precaution.
_INHERITED: list = []


def keep_inherited(obj) -> None:
    """Keep an object opened by the parent process alive (never destroyed) in this child."""
    if obj is not None:
        _INHERITED.append(obj)


def _make_backend(
    kind: DecoderBackend, path: Path, index: PacketIndex, codec: str, threads: int, size: tuple[int, int] | None
) -> FrameBackend:
    if kind is DecoderBackend.DECORD:
        reason = decord_refusal(path, index, codec)
        if reason:
            raise DecodeError(f'{path}: the decord backend is not exact on this file: {reason}. Use backend="pyav".')
        return DecordBackend(path, index, threads, size, rotation=display_rotation(path))
    if kind is DecoderBackend.TORCHCODEC:
        return TorchCodecBackend(path, index, threads, size)
    return PyAVBackend(path, index, threads, size)


class VideoReader:
    """Frame-exact random access to one video.

    Args:
        path: The video file (never modified).
        backend: ``"auto"`` (PyAV), ``"pyav"``, ``"decord"`` or ``"torchcodec"`` (or a :class:`DecoderBackend`).
        size: Optional output ``(width, height)``, area interpolation when shrinking. PyAV
            converts and resizes in one swscale call at that size (for an integer factor it
            converts at full size and resizes with OpenCV, which is cheaper there); decord's and
            torchcodec's frames are resized with OpenCV (the two differ by rounding, never by frame).
        threads: Decoder threads per reader (1 suits DataLoader workers; 0 = automatic).
        tolerance_s: Default tolerance of :meth:`get_frames_at`; ``None`` = half a nominal frame
            interval.

    Frame ``i`` is the ``i``-th frame in presentation order (``pts_s[i]``). Frames are returned as
    stored, not rotated by the display matrix (see ``VideoProbe.rotation``). Example::

        reader = VideoReader("W_01.mov", size=(640, 360))
        clip = reader.get_range(120, 240)                 # (120, 360, 640, 3) uint8
        frames, idx = reader.get_frames_at([1.5, 2.0])    # nearest frames by PTS
    """

    def __init__(
        self,
        path: Pathlike,
        backend: DecoderBackend | str = DecoderBackend.AUTO,
        *,
        size: tuple[int, int] | None = None,
        threads: int = 1,
        tolerance_s: float | None = None,
    ) -> None:
        self.path = Path(path)
        try:
            self.backend = DecoderBackend(backend)
        except ValueError:
            raise UsageError(f"backend must be one of {[b.value for b in DecoderBackend]}, got {backend!r}") from None
        if size is not None:
            if len(size) != 2 or int(size[0]) <= 0 or int(size[1]) <= 0:
                raise UsageError(f"size must be (width, height) with positive values, got {size!r}")
            size = (int(size[0]), int(size[1]))
        self.size = size
        self.threads = int(threads)
        self.default_tolerance_s = tolerance_s
        self._index: PacketIndex | None = None
        self._codec = ""
        self._native_size = (0, 0)
        self._decoder: FrameBackend | None = None
        self._pid: int | None = None

    # -- index (plain data; cheap, computed once, survives pickling) -------------------------

    def _ensure_index(self) -> PacketIndex:
        if self._index is None:
            container = open_container(self.path)
            try:
                if not container.streams.video:
                    raise DecodeError(f"{self.path}: has no video stream; nothing to decode.")
                vs = container.streams.video[0]
                self._codec = codec_name(vs.codec_context)
                self._native_size = (int(vs.codec_context.width), int(vs.codec_context.height))
                self._index = scan_video_packets(container, vs, self.path)
            finally:
                container.close()
        return self._index

    @property
    def pts_s(self) -> np.ndarray:
        """(N,) presentation time of every frame, seconds (read-only copy)."""
        return self._ensure_index().pts_s.copy()

    @property
    def frame_count(self) -> int:
        return int(self._ensure_index().pts.size)

    def __len__(self) -> int:
        return self.frame_count

    @property
    def codec(self) -> str:
        self._ensure_index()
        return self._codec

    @property
    def frame_size(self) -> tuple[int, int]:
        """Output (width, height): ``size`` if given, else the stored size."""
        self._ensure_index()
        return self.size or self._native_size

    @property
    def resolved_backend(self) -> DecoderBackend:
        """The backend actually used (``AUTO`` resolves to ``PYAV``)."""
        return DecoderBackend.PYAV if self.backend is DecoderBackend.AUTO else self.backend

    # -- decoder (lazy, per process) ------------------------------------------------------------

    def _decoder_for_this_process(self) -> FrameBackend:
        pid = os.getpid()
        if self._decoder is None or self._pid != pid:
            if self._decoder is not None:
                keep_inherited(self._decoder)  # the parent's: neither close nor free it here
            self._decoder = None
            index = self._ensure_index()
            threads = decoder_threads(self.threads)  # at most a batch task's CPUs (caltennis_data._threads)
            self._decoder = _make_backend(self.resolved_backend, self.path, index, self._codec, threads, self.size)
            self._pid = pid
        return self._decoder

    def close(self) -> None:
        """Close this process's decoder (the index is kept; the reader can be used again)."""
        if self._decoder is not None:
            if self._pid == os.getpid():
                self._decoder.close()
            else:
                keep_inherited(self._decoder)
        self._decoder = None
        self._pid = None

    def __enter__(self) -> "VideoReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_decoder"] = None
        state["_pid"] = None
        return state

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finalizer
            pass

    # -- frames -------------------------------------------------------------------------------

    def _check_indices(self, indices: Sequence[int] | np.ndarray) -> np.ndarray:
        arr = np.asarray(indices)
        if arr.ndim != 1:
            arr = arr.reshape(-1)
        if arr.size and not np.issubdtype(arr.dtype, np.integer):
            if not np.all(np.equal(np.mod(arr, 1), 0)):
                raise UsageError(f"{self.path}: frame indices must be integers, got {arr[:5]!r}")
            arr = arr.astype(np.int64)
        arr = arr.astype(np.int64, copy=False)
        n = self.frame_count
        bad = arr[(arr < 0) | (arr >= n)]
        if bad.size:
            raise FrameTimestampError(
                f"{self.path}: frame index {int(bad[0])} is out of range: the video has {n} frames (0..{n - 1}). "
                "Negative indices are not wrapped."
            )
        return arr

    def get_frames(self, indices: Sequence[int] | np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Frames by index, in the order asked (any order, duplicates allowed).

        Args:
            indices: Frame indices.
            out: Optional (N, H, W, 3) uint8 destination (e.g. a view of a preallocated batch,
                also a transposed one); decoded frames are written straight into it.

        Returns:
            (N, H, W, 3) uint8 RGB (``out`` when given).

        Raises:
            FrameTimestampError: An index outside ``0..frame_count-1``.
            DecodeError: The decoder failed or did not produce a requested frame.
        """
        arr = self._check_indices(indices)
        w, h = self.frame_size
        if out is None:
            out = np.empty((arr.size, h, w, 3), np.uint8)
        elif out.shape != (arr.size, h, w, 3) or out.dtype != np.uint8:
            raise UsageError(f"{self.path}: out must be uint8 {(arr.size, h, w, 3)}, got {out.dtype} {out.shape}")
        if arr.size == 0:
            return out
        uniq, inverse = np.unique(arr, return_inverse=True)
        # Rows of `out` per unique index: each decoded frame goes straight to its first row.
        order = np.argsort(inverse.reshape(-1), kind="stable")
        bounds = np.searchsorted(inverse.reshape(-1)[order], np.arange(uniq.size + 1))
        decoder = self._decoder_for_this_process()
        native = self._native_size[::-1]
        expect = {native, (h, w)} if decoder.resizes else {native}
        n = 0
        for n, frame in enumerate(decoder.decode(uniq), start=1):
            rows = order[bounds[n - 1] : bounds[n]]
            if frame.shape[:2] not in expect:
                raise DecodeError(
                    f"{self.path}: the decoder returned a {frame.shape[1]}x{frame.shape[0]} frame, "
                    f"the stream is {native[1]}x{native[0]}"
                )
            resize_frame(frame, self.size, out[rows[0]])
            if rows.size > 1:
                out[rows[1:]] = out[rows[0]]
            if n == uniq.size:
                break
        if n != uniq.size:
            raise DecodeError(f"{self.path}: the decoder returned {n} frames for {uniq.size} requested")
        return out

    def get_frame(self, index: int) -> np.ndarray:
        """One frame (H, W, 3) uint8 RGB."""
        return self.get_frames([index])[0]

    def __getitem__(self, index: int) -> np.ndarray:
        return self.get_frame(index)

    def get_range(self, start: int, stop: int, step: int = 1) -> np.ndarray:
        """Frames ``start, start+step, ... < stop`` (like ``range``; both ends must be in the video)."""
        n = self.frame_count
        if step <= 0:
            raise UsageError(f"step must be positive, got {step}")
        if not (0 <= start < n) or not (start < stop <= n):
            raise FrameTimestampError(
                f"{self.path}: range [{start}, {stop}) is outside the video's frames 0..{n - 1} (or empty)."
            )
        return self.get_frames(np.arange(start, stop, step))

    def nearest_indices(self, times_s: Sequence[float] | np.ndarray, tolerance_s: float | None = None) -> np.ndarray:
        """Index of the frame whose PTS is nearest each time, checked against the tolerance.

        The rule is :func:`caltennis_data.clock.frames_shown_at` (as for the dataset's clips):
        the nearest frame, the later one on a tie, accepted when ``pts - tol <= t < pts + tol``.

        Raises:
            FrameTimestampError: A time with no frame within ``tolerance_s`` (before the video,
                after it, or in a gap of dropped frames); the message gives the nearest frame.
        """
        index = self._ensure_index()
        pts = index.pts_s
        times = np.asarray(times_s, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(times)):
            raise UsageError(f"{self.path}: times must be finite, got {times[~np.isfinite(times)][:3]!r}")
        tol = tolerance_s if tolerance_s is not None else self.default_tolerance_s
        if tol is None:
            tol = default_half_interval(pts)
        nearest, ok = frames_shown_at(pts, times, tol)  # the clip plan's rule: nearest, later on a tie
        bad = np.flatnonzero(~ok)
        if bad.size:
            j = int(bad[0])
            t, i = float(times[j]), int(nearest[j])
            if t < pts[0]:
                cause = f"it is before the first frame (the video starts at {pts[0]:.6f} s)"
            elif t > pts[-1]:
                cause = f"it is after the last frame (the video ends at {pts[-1]:.6f} s)"
            else:
                cause = "it falls in a gap between frames (dropped frames or a frame-rate change)"
            raise FrameTimestampError(
                f"{self.path}: no frame within {tol * 1e3:.2f} ms of t={t:.6f} s: the nearest is frame {i} at "
                f"{pts[i]:.6f} s ({(pts[i] - t) * 1e3:+.2f} ms); {cause}. If t is a session time, convert it "
                "with camera_pts = session_time - offset_s first."
            )
        return nearest.astype(np.int64)

    def get_frames_at(
        self, times_s: Sequence[float] | np.ndarray, tolerance_s: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The frames nearest the given presentation times.

        Args:
            times_s: (N,) times in this video's clock (camera PTS), seconds.
            tolerance_s: Largest accepted distance to the nearest frame; ``None`` = the reader's
                default (half a frame interval).

        Returns:
            ``(frames (N, H, W, 3) uint8, indices (N,) int64)``.
        """
        idx = self.nearest_indices(times_s, tolerance_s)
        return self.get_frames(idx), idx

    def __repr__(self) -> str:
        return f"VideoReader({str(self.path)!r}, backend={self.backend.value!r}, size={self.size})"
