"""``MultiViewClipDataset``: synchronized multi-view clips on the session clock, as torch tensors.

Each item is one clip: ``T`` query times ``start + j / target_fps`` on the session clock, and
for each of ``V`` views the frame that shows each time (rule: :mod:`caltennis_data.dataset.clip_plan`).

Item (a dict; shapes for ``V`` views and ``T`` frames, ``H x W`` the decode size):

=================  ==========================  ==============================================
key                shape / dtype               meaning
=================  ==========================  ==============================================
``frames``         uint8 [V, T, H, W, 3]       RGB; [V, T, 3, H, W] with ``channels_first``;
                                               zeros where not ``valid``
``valid``          bool [V, T]                 False = padding (view doesn't cover that time)
``timestamps``     float64 [V, T]              session time of the frame shown (NaN if padded)
``query_times``    float64 [T]                 the clip's session times
``frame_indices``  int64 [V, T]                index of the frame in its video (-1 if padded)
``K``              float64 [V, 3, 3]           intrinsics **of the delivered frames** (scaled
                                               when ``size`` resizes)
``dist``           float64 [V, 5]              OpenCV k1, k2, p1, p2, k3 (zero-padded)
``R_w2c``          float64 [V, 3, 3]           court -> camera rotation
``t_w2c``          float64 [V, 3]              court -> camera translation, m
``image_size``     int64 [V, 2]                (width, height) of the delivered frames
``view_present``   bool [V]                    False for a requested camera the session lacks
``camera_ids``     list[str] (V)
``session_id``     str
``session_index``  int                         index of the session in :attr:`session_ids`
``clip_index``     int                         flat index of the clip in this dataset (LeRobot's
                                               ``index``)
=================  ==========================  ==============================================

``transform`` (a callable taking and returning the item dict) is applied to every item last.
:meth:`MultiViewClipDataset.from_hub` downloads only the sessions and cameras asked for
(:mod:`caltennis_data.dataset.hub`).

Workers: decoders are opened lazily in the process that uses them (keyed by ``os.getpid()``),
kept in a bounded LRU cache (``max_open_videos``), and views are decoded in parallel threads.
Nothing decoder-related is created in ``__init__``, so the dataset pickles and forks cleanly.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import torch
from torch.utils.data import Dataset, get_worker_info

from caltennis_data.dataset.clip_plan import ClipIndex, ClipPlan, ClipSettings, nominal_fps
from caltennis_data.dataset.reader import DatasetRoot, SessionView
from caltennis_data.errors import DatasetError, UsageError
from caltennis_data.geometry.camera import stack_cameras
from caltennis_data.units import Pathlike

__all__ = ["MultiViewClipDataset", "ClipInfo", "collate_clips", "DecoderPool"]


@dataclass(frozen=True, eq=False)
class ClipInfo:
    """What :meth:`MultiViewClipDataset.clip_info` knows of a clip before decoding it.

    The metadata fields of the item (module docstring), as numpy arrays for ``V`` views and ``T``
    frames. ``dataclasses.asdict(info)`` gives the same fields as a dict.

    Attributes:
        session_id: The clip's session.
        clip_index: Flat index of the clip in the dataset (-1 when not one of its clips).
        camera_ids: The ``V`` views, in item order.
        query_times: float64 [T], the clip's session times, s.
        frame_indices: int64 [V, T], index of the frame in its video (-1 if padded).
        valid: bool [V, T], False = padding.
        timestamps: float64 [V, T], session time of the frame shown (NaN if padded), s.
        view_present: bool [V], False for a requested camera the session lacks.
    """

    session_id: str
    clip_index: int
    camera_ids: list[str]
    query_times: np.ndarray
    frame_indices: np.ndarray
    valid: np.ndarray
    timestamps: np.ndarray
    view_present: np.ndarray


#: Reader caches inherited through fork, kept alive on purpose (see DecoderPool._this_process).
_INHERITED_FROM_PARENT: list[Any] = []


class DecoderPool:
    """Per-process bounded cache of readers (:class:`caltennis_data.media.ReaderCache`) for the loaders.

    Adds to the media cache what parallel view decoding needs: one lock per video (a reader is
    not thread-safe; different videos decode in parallel) and pickling without open decoders.

    Args:
        backend: Decoder backend of :class:`caltennis_data.media.VideoReader` (``None`` = its default).
        size: ``(width, height)`` to resize to at decode, or ``None`` for native size.
        max_open: Most readers kept open per process; the least recently used is closed. Must be
            at least the number of views of a clip (they are open at the same time).
    """

    def __init__(self, backend: str | None = None, size: tuple[int, int] | None = None, max_open: int = 16):
        if max_open < 1:
            raise ValueError(f"max_open must be >= 1, got {max_open}")
        self.backend, self.size, self.max_open = backend, size, max_open
        self._pid: int | None = None
        self._cache: Any = None
        self._locks: dict[str, threading.Lock] = {}
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, Any]:
        return {"backend": self.backend, "size": self.size, "max_open": self.max_open}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)

    def _this_process(self):
        if self._pid != os.getpid() or self._cache is None:
            from caltennis_data.media import ReaderCache

            if self._cache is not None:
                # Readers inherited through fork belong to the parent. Not even their deallocation
                # is safe here: freeing a PyAV codec context waits for the parent's slice threads,
                # which do not exist in the child, and the worker hangs at exit [measured, PyAV
                # 18.1.1]. Keep them referenced for the life of this process instead.
                _INHERITED_FROM_PARENT.append(self._cache)
            self._pid, self._cache = os.getpid(), ReaderCache(self.max_open)
            self._locks, self._lock = {}, threading.Lock()
        return self._cache

    def __len__(self) -> int:
        return len(self._cache) if self._cache is not None and self._pid == os.getpid() else 0

    def get_frames(self, path: Path, indices: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Frames ``indices`` of ``path`` as uint8 [N, H, W, 3] (any order, duplicates allowed),
        written into ``out`` when given (see :meth:`caltennis_data.media.VideoReader.get_frames`)."""
        cache = self._this_process()
        key = str(path)
        with self._lock:
            plock = self._locks.setdefault(key, threading.Lock())
        with plock:
            reader = cache.get(path, self.backend or "auto", size=self.size, threads=1)
            return reader.get_frames(np.asarray(indices, dtype=np.int64), out=out)

    def close(self) -> None:
        """Close every reader this process opened."""
        if self._cache is not None and self._pid == os.getpid():
            self._cache.clear()


class MultiViewClipDataset(Dataset):
    """Synchronized multi-view clips of a dataset root, a map-style ``torch.utils.data.Dataset``.

    Args:
        source: A dataset root folder, a Hub repo id, or a :class:`DatasetRoot`.
        num_frames: Frames per clip ``T`` (at ``target_fps``). Give this or ``clip_seconds``.
        clip_seconds: Clip length in seconds (``T = round(clip_seconds * target_fps)``).
        target_fps: Rate of the query times, Hz. Default: the median over all videos of their own
            rate (``1 / median frame interval``, :func:`~caltennis_data.dataset.clip_plan.nominal_fps`),
            the rate ``caltennis pack`` lays the ``clips`` table at (with ``cameras``, over those cameras).
        stride_s: Step between clip starts, s (default: the clip length, i.e. non-overlapping).
        cameras: Cameras to return, in this order (default: each session's own cameras). A
            requested camera a session lacks is padded (``view_present = False``, all invalid).
        min_views: Keep clips covered by at least this many of the views (a view covers a clip
            when its first and last query times fall within the video, see
            :mod:`~caltennis_data.dataset.clip_plan`); the other views are padded where they
            have no frame, possibly for the whole clip (``valid`` says which slots are real).
        split: ``"train"`` (default), ``"validation"``, ``"test"``, or ``None`` for every split
            (a training loader never sees test sessions unless asked to).
        sessions: Restrict to these session ids.
        clips: Use these precomputed clip rows instead of a grid (e.g. the ``clips`` config
            loaded with ``datasets``, filtered); each needs ``session_id`` and ``start_time_s``.
        size: ``(width, height)`` to resize every view to at decode (needed when views differ).
            Default ``None``: native size, so a 4-view 2-s item at 1080p and 30 Hz is 1.5 GB.
        channels_first: Return frames as [V, T, 3, H, W].
        backend: Decoder backend of :class:`caltennis_data.media.VideoReader` (default: its default).
        tolerance_s: Half-width of the time a frame is shown (``t - h <= q < t + h``), s.
            Default: half of each view's median frame interval.
        max_open_videos: Readers kept open per worker process (LRU).
        decode_threads: Threads decoding views in parallel (default: number of views, at most 8).
        transform: Called on every item (the dict above) as the last step; returns the item.
        proxies: With ``size``, read each view from its smallest training proxy at least that
            large (``caltennis proxies``; same frames and PTS as the original, resized), else
            from the original. ``False``: always the originals.

    Raises:
        DatasetError: Bad root or metadata (names session/camera/file), no clip at all.
    """

    def __init__(
        self,
        source: Pathlike | DatasetRoot,
        *,
        num_frames: int | None = None,
        clip_seconds: float | None = None,
        target_fps: float | None = None,
        stride_s: float | None = None,
        cameras: Sequence[str] | None = None,
        min_views: int = 1,
        split: str | None = "train",
        sessions: Sequence[str] | None = None,
        clips: Iterable[Mapping[str, Any]] | None = None,
        size: tuple[int, int] | None = None,
        channels_first: bool = False,
        backend: str | None = None,
        tolerance_s: float | None = None,
        max_open_videos: int = 16,
        decode_threads: int | None = None,
        transform: Callable[[dict[str, Any]], Any] | None = None,
        proxies: bool = True,
    ):
        if transform is not None and not callable(transform):
            raise UsageError(f"transform must be callable (item dict -> item), got {type(transform).__name__}")
        self.transform = transform
        if isinstance(source, DatasetRoot):
            self.root = source
        elif hasattr(source, "features") and hasattr(source, "column_names"):
            raise UsageError(
                "a loaded `datasets` table does not know where its videos are: pass the dataset root "
                "(or repo id) as source and the loaded clips as clips=, e.g. "
                "MultiViewClipDataset(root, clips=load_dataset(root, 'clips', split='train'), ...)"
            )
        else:
            from caltennis_data.dataset.hf import resolve_root

            self.root = DatasetRoot(resolve_root(source))
        if (num_frames is None) == (clip_seconds is None):
            raise ValueError(f"give exactly one of num_frames or clip_seconds, got {num_frames=} {clip_seconds=}")
        if min_views < 1:
            raise ValueError(f"min_views must be >= 1, got {min_views}")
        if size is not None and (len(size) != 2 or min(size) <= 0):
            raise ValueError(f"size must be (width, height) > 0, got {size}")
        self.split, self.cameras = split, tuple(cameras) if cameras is not None else None
        self.min_views, self.size, self.channels_first = min_views, tuple(size) if size else None, channels_first
        self.backend, self.tolerance_s = backend, tolerance_s
        wanted = set(sessions) if sessions is not None else None
        views = [s for s in self.root.sessions(split) if wanted is None or s.session_id in wanted]
        if wanted is not None and wanted - {s.session_id for s in views}:
            raise DatasetError(
                f"{self.root.root}: sessions {sorted(wanted - {s.session_id for s in views})} "
                f"not found (split={split!r})"
            )
        if not views:
            raise DatasetError(f"{self.root.root}: no sessions (split={split!r})")
        self._sessions: dict[str, SessionView] = {s.session_id: s for s in views}
        #: The sessions of this dataset in id order; an item's ``session_index`` indexes it.
        self.session_ids: tuple[str, ...] = tuple(self._sessions)
        if target_fps is None:
            # the cameras used only: from_hub(cameras=...) has not downloaded the others' PTS
            target_fps = nominal_fps(s.session_times(c) for s in views for c in self._views_of(s) if c in s.videos)
        if not 0 < target_fps <= 1000:  # also False for NaN
            raise ValueError(f"target_fps must be in (0, 1000] Hz, got {target_fps}")
        self.target_fps = float(target_fps)
        if num_frames is None:
            self.settings = ClipSettings.from_seconds(
                clip_seconds, self.target_fps, stride_s=stride_s, min_views=min_views, tolerance_s=tolerance_s
            )
        else:
            self.settings = ClipSettings(
                num_frames, self.target_fps, stride_s=stride_s, min_views=min_views, tolerance_s=tolerance_s
            )
        self.num_frames = self.settings.num_frames
        self.duration_s = self.settings.span_s  # first to last query time
        self.stride_s = self.settings.step_s
        self._plans: dict[str, ClipPlan] = {}
        self._starts: dict[str, np.ndarray] = {}
        if clips is not None:
            by_session: dict[str, list[float]] = {}
            for row in clips:
                sid = row["session_id"]
                if sid not in self._sessions:
                    raise DatasetError(f"clip row names session {sid!r}, not in {self.root.root} (split={split!r})")
                by_session.setdefault(sid, []).append(float(row["start_time_s"]))
            self._starts = {sid: np.asarray(v) for sid, v in by_session.items()}
        else:
            self._starts = {sid: self.plan(sid).starts for sid in self._sessions}
        keys = tuple(k for k in self._sessions if len(self._starts.get(k, ())) > 0)
        self.index = ClipIndex(keys, tuple(len(self._starts[k]) for k in keys))
        if len(self.index) == 0:
            raise DatasetError(
                f"{self.root.root}: no clip of {self.num_frames} frames at {self.target_fps} Hz is "
                f"covered by >= {min_views} views (split={split!r}); use shorter clips or fewer views"
            )
        self.pool = DecoderPool(backend, self.size, max_open_videos)
        self.decode_threads = decode_threads
        self.proxies = bool(proxies)
        self._executor: ThreadPoolExecutor | None = None
        self._executor_pid: int | None = None

    # -- metadata ----------------------------------------------------------------------------
    def _views_of(self, s: SessionView) -> tuple[str, ...]:
        return self.cameras if self.cameras is not None else s.camera_ids

    def plan(self, session_id: str) -> ClipPlan:
        """The :class:`~caltennis_data.dataset.clip_plan.ClipPlan` of a session with this dataset's
        settings and cameras (metadata only; built on first use)."""
        if session_id not in self._plans:
            s = self._sessions[session_id]
            times = {cam: s.session_times(cam) for cam in self._views_of(s) if cam in s.videos}
            self._plans[session_id] = ClipPlan.build(session_id, times, self.settings)
        return self._plans[session_id]

    def __len__(self) -> int:
        return len(self.index)

    def start_times(self) -> list[tuple[str, float]]:
        """``(session_id, start_time_s)`` of every clip, in index order."""
        return [(sid, float(t)) for sid in self.index.keys for t in self._starts[sid]]

    def clip_info(self, index: int) -> ClipInfo:
        """Metadata of clip ``index`` without decoding: session, query times, frame selection
        (a :class:`ClipInfo`; ``dataclasses.asdict`` of it for a dict)."""
        sid, k = self.index.locate(index)
        return self.clip_info_at(sid, float(self._starts[sid][k]), index if index >= 0 else index + len(self))

    def clip_info_at(self, session_id: str, start_time_s: float, clip_index: int = -1) -> ClipInfo:
        """Like :meth:`clip_info` for any session and start time (``clip_index`` is just carried)."""
        sid = session_id
        if sid not in self._sessions:
            raise DatasetError(f"session {sid!r} is not in this dataset (split={self.split!r})")
        s = self._sessions[sid]
        sel = self.plan(sid).select(start_time_s)
        row = {cam: v for v, cam in enumerate(sel.camera_ids)}
        cams = self._views_of(s)
        V, T = len(cams), self.num_frames
        fi = np.full((V, T), -1, np.int64)
        valid = np.zeros((V, T), bool)
        ts = np.full((V, T), np.nan)
        present = np.zeros(V, bool)
        for v, cam in enumerate(cams):
            if cam in row:
                present[v] = True
                fi[v], valid[v], ts[v] = sel.frame_indices[row[cam]], sel.valid[row[cam]], sel.timestamps[row[cam]]
        return ClipInfo(
            session_id=sid,
            clip_index=int(clip_index),
            camera_ids=list(cams),
            query_times=sel.query_times,
            frame_indices=fi,
            valid=valid,
            timestamps=ts,
            view_present=present,
        )

    def _calibration(self, s: SessionView, cams: Sequence[str], present: np.ndarray) -> dict[str, np.ndarray]:
        got = [s.cameras[c] for c, p in zip(cams, present) if p]
        st = stack_cameras(got)
        V = len(cams)
        out = {
            "K": np.zeros((V, 3, 3)),
            "dist": np.zeros((V, 5)),
            "R_w2c": np.zeros((V, 3, 3)),
            "t_w2c": np.zeros((V, 3)),
            "image_size": np.zeros((V, 2), np.int64),
        }
        for k in out:
            out[k][present] = st[k]
        if self.size is not None:
            w, h = self.size
            for v in np.flatnonzero(present):
                sx, sy = w / out["image_size"][v, 0], h / out["image_size"][v, 1]
                K = out["K"][v].copy()
                # pixel centres at integer coordinates: u' + 0.5 = sx * (u + 0.5)
                K[0, 0], K[0, 1], K[0, 2] = K[0, 0] * sx, K[0, 1] * sx, (K[0, 2] + 0.5) * sx - 0.5
                K[1, 1], K[1, 2] = K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5
                out["K"][v] = K
                out["image_size"][v] = (w, h)
        return out

    # -- decoding ----------------------------------------------------------------------------
    def _pool_executor(self, n: int) -> ThreadPoolExecutor | None:
        if n <= 1:
            return None
        if self._executor is None or self._executor_pid != os.getpid():
            # A pool inherited through fork has no threads in the child: make a new one.
            self._executor = ThreadPoolExecutor(max_workers=self.decode_threads or min(n, 8))
            self._executor_pid = os.getpid()
        return self._executor

    def __getstate__(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["_executor"], d["_executor_pid"] = None, None
        return d

    def _decode_view(self, s: SessionView, cam: str, fi: np.ndarray, valid: np.ndarray, out: np.ndarray) -> None:
        """Decode one view's frames straight into ``out`` ([T, H, W, 3] or [T, 3, H, W], padding zeroed)."""
        path = s.video_path(cam)  # checked even when no frame is needed: a missing file is an error
        if self.proxies and self.size is not None:
            path = s.proxy_path(cam, self.size) or path
        rows = np.flatnonzero(valid)
        if rows.size == 0:
            return
        dest = out.transpose(0, 2, 3, 1) if self.channels_first else out  # a [T, H, W, 3] view
        try:
            if rows[-1] - rows[0] + 1 == rows.size:  # the usual case: the reader writes into the item
                self.pool.get_frames(path, fi[rows], out=dest[rows[0] : rows[-1] + 1])
            else:  # padding inside the clip (a gap of dropped frames)
                dest[rows] = self.pool.get_frames(path, fi[rows], out=np.empty((rows.size,) + dest.shape[1:], np.uint8))
        except UsageError as exc:  # the file's frames are not the size its videos row says
            raise DatasetError(f"session {s.session_id} camera {cam}: {exc}") from exc

    def __getitem__(self, index: int) -> dict[str, Any]:
        return self._finish(self._decode(self.clip_info(index)))

    def item_at(self, session_id: str, start_time_s: float, clip_index: int = -1) -> dict[str, Any]:
        """The decoded item of the clip of ``session_id`` starting at ``start_time_s`` (session clock)."""
        return self._finish(self._decode(self.clip_info_at(session_id, start_time_s, clip_index)))

    def _finish(self, item: dict[str, Any]) -> Any:
        item["session_index"] = self.session_ids.index(item["session_id"])
        return self.transform(item) if self.transform is not None else item

    @classmethod
    def from_hub(
        cls,
        repo_id: str,
        *,
        revision: str | None = None,
        sessions: Sequence[str] | None = None,
        split: str | None = "train",
        cameras: Sequence[str] | None = None,
        local_dir: Pathlike | None = None,
        progress: Callable[[str], None] | None = None,
        **kwargs: Any,
    ) -> "MultiViewClipDataset":
        """The dataset of a Hub repo, downloading only ``sessions`` / ``split`` and ``cameras``.

        Args:
            repo_id: ``owner/name`` of the Hub dataset repo.
            revision: Branch, tag or commit (resolved to a commit once).
            sessions, split, cameras: What to download and load (see the class arguments).
            local_dir, progress: See :func:`caltennis_data.dataset.hub.download_root`.
            **kwargs: The other arguments of the class (``num_frames``, ``delta_timestamps``, ...).
        """
        from caltennis_data.dataset.hub import download_root

        hub_keys = ("tqdm_class", "snapshot_download", "resolve_commit")
        hub = {k: kwargs.pop(k) for k in hub_keys if k in kwargs}
        job = download_root(
            repo_id,
            revision=revision,
            sessions=sessions,
            split=split,
            cameras=cls._cameras_to_download(cameras, kwargs),
            local_dir=local_dir,
            progress=progress,
            **hub,
        )
        if cameras is not None:
            kwargs["cameras"] = cameras
        return cls(job.local_dir, sessions=sessions, split=split, **kwargs)

    @staticmethod
    def _cameras_to_download(cameras: Sequence[str] | None, kwargs: Mapping[str, Any]) -> Sequence[str] | None:
        """The cameras whose videos :meth:`from_hub` fetches (``None``: all)."""
        return cameras

    def _decode_views(self, args: Sequence[tuple]) -> None:
        """:meth:`_decode_view` for each view's arguments, in parallel threads (all open at once)."""
        if len(args) > self.pool.max_open:
            raise ValueError(
                f"max_open_videos={self.pool.max_open} is less than the {len(args)} views of a clip; "
                "raise it (the views of one clip are open at the same time)"
            )
        ex = self._pool_executor(len(args))
        results = (
            ex.map(lambda a: self._decode_view(*a), args)
            if ex is not None
            else map(lambda a: self._decode_view(*a), args)
        )
        list(results)  # re-raise the first error of any view

    def _frame_size(self, s: SessionView, cams: Sequence[str], present: np.ndarray) -> tuple[int, int]:
        """(width, height) of the delivered frames: ``size``, else the views' one native size."""
        sizes = {(s.videos[c]["width"], s.videos[c]["height"]) for c, p in zip(cams, present) if p}
        if self.size is None and len(sizes) > 1:
            raise DatasetError(
                f"session {s.session_id}: views have different sizes {sorted(sizes)}; "
                "pass size=(width, height) to resize at decode"
            )
        return self.size if self.size is not None else (next(iter(sizes)) if sizes else (1, 1))

    def _decode(self, info: ClipInfo) -> dict[str, Any]:
        s = self._sessions[info.session_id]
        cams, present = info.camera_ids, info.view_present
        w, h = self._frame_size(s, cams, present)
        jobs = [(v, c) for v, c in enumerate(cams) if present[v]]
        shape = (len(cams), self.num_frames) + ((3, h, w) if self.channels_first else (h, w, 3))
        t = _item_buffer(shape)  # the only full-size buffer: views decode into it
        frames = t.numpy()
        frames[~info.valid] = 0  # padding is black (a missing view is all invalid)
        self._decode_views([(s, c, info.frame_indices[v], info.valid[v], frames[v]) for v, c in jobs])
        calib = self._calibration(s, cams, present)
        item: dict[str, Any] = {"frames": t}
        for k in ("valid", "timestamps", "query_times", "frame_indices", "view_present"):
            item[k] = torch.from_numpy(np.ascontiguousarray(getattr(info, k)))
        for k, a in calib.items():
            item[k] = torch.from_numpy(a)
        item.update(camera_ids=list(cams), session_id=s.session_id, clip_index=info.clip_index)
        return item

    def __repr__(self) -> str:
        return (
            f"MultiViewClipDataset({str(self.root.root)!r}, clips={len(self)}, T={self.num_frames} "
            f"@ {self.target_fps:g} Hz, split={self.split!r}, cameras={self.cameras})"
        )


def _item_buffer(shape: tuple[int, ...]) -> torch.Tensor:
    """An uninitialised uint8 tensor for an item's frames. In a DataLoader worker it lives in
    shared memory, so the item (and a batch of one, see :func:`_stack`) reaches the main process
    without being copied: at 960x540 a 4-view 2-s 60 Hz item is 746 MB."""
    if get_worker_info() is None:
        return torch.empty(shape, dtype=torch.uint8)
    storage = torch.UntypedStorage._new_shared(int(np.prod(shape)))
    return torch.empty(0, dtype=torch.uint8).set_(storage).view(shape)


def _stack(parts: Sequence[torch.Tensor]) -> torch.Tensor:
    """``torch.stack``; in a DataLoader worker, straight into shared memory (as torch's default
    collate does), which saves the copy the worker would otherwise make to send the batch. A
    batch of one tensor already in shared memory (:func:`_item_buffer`) is a view of it."""
    if get_worker_info() is None:
        return torch.stack(list(parts))
    if len(parts) == 1 and parts[0].is_shared():
        return parts[0].unsqueeze(0)
    elem = parts[0]
    numel = sum(p.numel() for p in parts)
    storage = elem._typed_storage()._new_shared(numel, device=elem.device)
    out = elem.new(storage).resize_(len(parts), *elem.shape)
    return torch.stack(list(parts), out=out)


def collate_clips(batch: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Batch clip items, padding a different number of views with invalid views.

    Tensors get a leading batch dimension ``B``; when items have different ``V`` (sessions
    with different cameras and ``cameras=None``), every per-view tensor is padded to the
    largest ``V`` with zeros, ``valid = False``, ``view_present = False`` and NaN timestamps.
    ``camera_ids`` becomes a list of lists (padded with ``""``), ``session_id`` and
    ``clip_index`` lists. Use as ``DataLoader(ds, batch_size=B, collate_fn=collate_clips)``.
    """
    if not batch:
        raise ValueError("cannot collate an empty batch")
    V = max(len(b["camera_ids"]) for b in batch)
    out: dict[str, Any] = {}
    per_view = (
        "frames",
        "valid",
        "timestamps",
        "frame_indices",
        "view_present",
        "K",
        "dist",
        "R_w2c",
        "t_w2c",
        "image_size",
    )
    for key in per_view:
        parts = []
        for b in batch:
            x = b[key]
            if x.shape[0] < V:
                pad = torch.zeros((V - x.shape[0],) + tuple(x.shape[1:]), dtype=x.dtype)
                if key == "timestamps":
                    pad.fill_(float("nan"))
                if key == "frame_indices":
                    pad.fill_(-1)
                x = torch.cat([x, pad])
            parts.append(x)
        out[key] = _stack(parts)
    out["query_times"] = torch.stack([b["query_times"] for b in batch])
    out["camera_ids"] = [list(b["camera_ids"]) + [""] * (V - len(b["camera_ids"])) for b in batch]
    out["session_id"] = [b["session_id"] for b in batch]
    out["clip_index"] = torch.tensor([b["clip_index"] for b in batch])
    out["session_index"] = torch.tensor([b["session_index"] for b in batch])
    return out
