"""A light, documented reader of a local dataset root (no ``datasets``, no decoding).

This is what the evaluation, the statistics and the torch loaders use to find a session's
cameras, per-frame PTS, clock offsets and video files::

    root = DatasetRoot("data/caltennis")
    s = root.session("2026-03-14_caltech-court3_A")
    s.camera_ids                      # ('W_01', 'W_02', ...)
    s.cameras["W_01"]                 # caltennis_data.geometry.Camera (K, dist, R_w2c, t_w2c, size)
    s.pts_s("W_01")                   # (N,) float64 camera-clock PTS, strictly increasing
    s.offset_s("W_01")                # session_time = pts + offset_s (+ drift_ppm * 1e-6 * pts)
    s.clock("W_01")                   # its caltennis_data.clock.SessionClock
    s.session_times("W_01")           # (N,) float64 session-clock time of every frame
    s.video_path("W_01")              # absolute Path of the video, checked to be inside the root

Every path read from metadata goes through :func:`caltennis_data.dataset.layout.resolve_inside`;
every problem raises :class:`~caltennis_data.errors.DatasetError` naming the session, camera
and file.
"""

from __future__ import annotations

import glob
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from caltennis_data.clock import SessionClock
from caltennis_data.dataset import layout
from caltennis_data.dataset.features import ProxyRow, SessionRow, VideoRow, column_names, row_from_dict
from caltennis_data.errors import DatasetError
from caltennis_data.geometry import CalibrationQuality, Camera
from caltennis_data.units import Pathlike

__all__ = ["DatasetRoot", "SessionView", "read_table", "read_pts", "check_pts"]


def read_table(path: Pathlike, table: str, *, what: str) -> list[dict[str, Any]]:
    """Rows of a metadata Parquet file, checked to have the columns of ``table``.

    Raises:
        DatasetError: Missing, unreadable (corrupt) or wrong-schema file; names ``what`` and the file.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{what}: {path} not found (moved or deleted?); re-pack the session")
    try:
        t = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise DatasetError(f"{what}: {path} is not a readable Parquet file ({exc}); re-pack the session") from exc
    missing = set(column_names(table)) - set(t.column_names)
    if missing:
        raise DatasetError(f"{what}: {path} lacks columns {sorted(missing)}; re-pack the session")
    return t.to_pylist()


def check_pts(pts: np.ndarray, *, what: str, source: Any, fix: str) -> None:
    """Raise :class:`DatasetError` unless ``pts`` (N,) is finite and strictly increasing.

    The message names ``what`` (session/camera), ``source`` (the file), the first bad frame and
    ``fix`` (what to do).
    """
    if not np.all(np.isfinite(pts)):
        raise DatasetError(
            f"{what}: {source} has frames without a finite timestamp (PTS) from frame "
            f"{int(np.argmin(np.isfinite(pts)))}; {fix}"
        )
    bad = np.flatnonzero(np.diff(pts) <= 0)
    if len(bad):
        i = int(bad[0])
        raise DatasetError(
            f"{what}: {source} timestamps not increasing at frame {i + 1} ({pts[i]:.6f} s then "
            f"{pts[i + 1]:.6f} s); {fix}"
        )


def read_pts(path: Pathlike, *, what: str) -> np.ndarray:
    """The (N,) float64 PTS column of a ``pts/<camera>.parquet`` file, checked.

    Raises:
        DatasetError: Unreadable file, non-finite values, frame_index not 0..N-1, or PTS not
            strictly increasing (the message gives the first bad frame).
    """
    rows_path = Path(path)
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not rows_path.is_file():
        raise DatasetError(f"{what}: PTS file {rows_path} not found (moved or deleted?); re-pack the session")
    try:
        t = pq.read_table(rows_path, columns=["frame_index", "pts_s"])
    except (pa.ArrowException, OSError, KeyError) as exc:
        raise DatasetError(
            f"{what}: {rows_path} is not a readable PTS Parquet file ({exc}); re-pack the session"
        ) from exc
    idx = t.column("frame_index").to_numpy(zero_copy_only=False)
    pts = np.asarray(t.column("pts_s").to_numpy(zero_copy_only=False), dtype=np.float64)
    if len(pts) == 0:
        raise DatasetError(f"{what}: {rows_path} has no frames")
    if not np.array_equal(idx, np.arange(len(pts))):
        raise DatasetError(f"{what}: {rows_path} frame_index is not 0..{len(pts) - 1}; re-pack the session")
    check_pts(pts, what=what, source=rows_path, fix="re-pack the session")
    pts.setflags(write=False)
    return pts


@dataclass(frozen=True, eq=False)
class SessionView:
    """One packed session of a dataset root (read lazily, cached).

    Attributes:
        root: The dataset root.
        session_id: The session's id.
        info: Its ``sessions`` row (a :class:`~caltennis_data.dataset.features.SessionRow`).
        videos: camera id -> its ``videos`` row (a :class:`~caltennis_data.dataset.features.VideoRow`),
            in the session's camera order.
    """

    root: Path
    session_id: str
    info: SessionRow
    videos: dict[str, VideoRow]
    _pts: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def camera_ids(self) -> tuple[str, ...]:
        return tuple(self.videos)

    @property
    def split(self) -> str:
        return self.info.split

    def _video(self, camera_id: str) -> VideoRow:
        try:
            return self.videos[camera_id]
        except KeyError:
            raise DatasetError(
                f"session {self.session_id}: no camera {camera_id!r} (has {list(self.videos)})"
            ) from None

    def _what(self, camera_id: str) -> str:
        return f"session {self.session_id} camera {camera_id}"

    def video_path(self, camera_id: str) -> Path:
        """Absolute path of the camera's video (inside the root, existing)."""
        rel = self._video(camera_id).video_path
        path = layout.resolve_inside(self.root, rel, what=f"{self._what(camera_id)} video_path")
        if not path.is_file():
            raise DatasetError(
                f"{self._what(camera_id)}: video {path} not found (moved or deleted?); "
                "restore it or re-pack the session"
            )
        return path

    def pts_s(self, camera_id: str) -> np.ndarray:
        """(N,) float64 per-frame PTS of the camera on its own clock, seconds (read-only)."""
        if camera_id not in self._pts:
            rel = self._video(camera_id).pts_path
            path = layout.resolve_inside(self.root, rel, what=f"{self._what(camera_id)} pts_path")
            pts = read_pts(path, what=self._what(camera_id))
            n = int(self._video(camera_id).num_frames)
            if len(pts) != n:
                raise DatasetError(
                    f"{self._what(camera_id)}: {path} has {len(pts)} frames, videos row says {n}; re-pack the session"
                )
            self._pts[camera_id] = pts
        return self._pts[camera_id]

    def offset_s(self, camera_id: str) -> float:
        """Clock offset of the camera: ``session_time = pts + offset_s (+ drift)``."""
        return float(self._video(camera_id).offset_s)

    def drift_ppm(self, camera_id: str) -> float:
        return float(self._video(camera_id).drift_ppm or 0.0)

    def clock(self, camera_id: str) -> SessionClock:
        """The camera's :class:`~caltennis_data.clock.SessionClock` (offset and drift as packed).

        Raises:
            DatasetError: Offset or drift past the bounds of :mod:`caltennis_data.clock`.
        """
        try:
            return SessionClock(self.offset_s(camera_id), self.drift_ppm(camera_id))
        except ValueError as exc:
            raise DatasetError(f"{self._what(camera_id)}: videos table {exc}; re-pack the session") from exc

    def session_times(self, camera_id: str) -> np.ndarray:
        """(N,) float64 session-clock time of each frame of the camera."""
        return self.clock(camera_id).session_time(self.pts_s(camera_id))

    def camera(self, camera_id: str) -> Camera:
        """The camera's calibration as packed (from its ``videos`` row)."""
        v = self._video(camera_id)
        return Camera(
            K=v.K,
            R_w2c=v.R_w2c,
            t_w2c=v.t_w2c,
            width=v.width,
            height=v.height,
            dist=tuple(v.dist or ()),
            camera_id=camera_id,
            quality=CalibrationQuality.from_json(  # NaN: not recorded
                {"rmse_px": v.reprojection_rmse_px} if np.isfinite(v.reprojection_rmse_px) else {},
                source=f"{self._what(camera_id)} (videos row)",
            ),
        )

    @cached_property
    def cameras(self) -> dict[str, Camera]:
        """camera id -> :class:`~caltennis_data.geometry.Camera`."""
        return {c: self.camera(c) for c in self.camera_ids}

    @cached_property
    def proxies(self) -> dict[str, list[ProxyRow]]:
        """camera id -> its ``proxies`` rows (training proxies, smallest first; ``[]`` if none)."""
        path = self.root / layout.meta_path(self.session_id, layout.PROXIES_CONFIG, self.split)
        out: dict[str, list[ProxyRow]] = {c: [] for c in self.camera_ids}
        if not path.is_file():
            return out
        for row in read_table(path, layout.PROXIES_CONFIG, what=f"session {self.session_id} proxies"):
            if row["camera_id"] not in out or row["session_id"] != self.session_id:
                raise DatasetError(
                    f"session {self.session_id}: {path} lists camera {row['camera_id']!r} of session "
                    f"{row['session_id']!r}, not one of this session's; run `caltennis proxies` again"
                )
            out[row["camera_id"]].append(row_from_dict(layout.PROXIES_CONFIG, row))
        for rows in out.values():
            rows.sort(key=lambda r: (int(r.width) * int(r.height), r.proxy_path))
        return out

    def proxy_path(self, camera_id: str, size: tuple[int, int]) -> Path | None:
        """The smallest proxy of the camera at least ``size`` = (width, height), or ``None``.

        Raises:
            DatasetError: The chosen proxy's file is missing or its path leaves the root.
        """
        w, h = int(size[0]), int(size[1])
        for row in self.proxies.get(camera_id, ()):
            if int(row["width"]) >= w and int(row["height"]) >= h:
                what = f"{self._what(camera_id)} proxy_path"
                path = layout.resolve_inside(self.root, row["proxy_path"], what=what)
                if not path.is_file():
                    raise DatasetError(f"{what}: {path} not found (moved or deleted?); run `caltennis proxies` again")
                return path
        return None

    @cached_property
    def clips(self) -> list[dict[str, Any]]:
        """This session's precomputed ``clips`` rows."""
        path = self.root / layout.meta_path(self.session_id, "clips", self.split)
        if int(self.info.num_clips) == 0:
            return []  # no file is written for a session without clips
        return read_table(path, "clips", what=f"session {self.session_id} clips")


class DatasetRoot:
    """A local dataset root, read through its per-session metadata files.

    Args:
        root: The folder (as written by :func:`caltennis_data.pack_recording`).

    Raises:
        DatasetError: ``meta/info.json`` missing or of another format version.
    """

    def __init__(self, root: Pathlike):
        self.root = Path(root).resolve()
        self.info = layout.read_info(self.root)
        self._sessions: dict[str, SessionView] = {}

    def __repr__(self) -> str:
        return f"DatasetRoot({str(self.root)!r}, sessions={len(self.session_ids)})"

    @cached_property
    def session_ids(self) -> tuple[str, ...]:
        """Ids of the packed sessions, sorted."""
        ids = []
        for path in sorted(glob.glob(str(self.root / layout.SESSIONS_DIR / "*" / "meta" / "*-sessions.parquet"))):
            ids.append(Path(path).parent.parent.name)
        return tuple(sorted(set(ids)))

    def sessions(self, split: str | None = None) -> Iterator[SessionView]:
        """The sessions (of ``split`` if given), in id order."""
        for sid in self.session_ids:
            s = self.session(sid)
            if split is None or s.split == split:
                yield s

    def session(self, session_id: str) -> SessionView:
        """One session by id.

        Raises:
            DatasetError: Unknown session, or its metadata is missing/corrupt/inconsistent.
        """
        if session_id in self._sessions:
            return self._sessions[session_id]
        sdir = self.root / layout.session_dir(session_id)
        found = glob.glob(str(sdir / "meta" / "*-sessions.parquet"))
        if not found:
            raise DatasetError(f"{self.root}: no session {session_id!r} (has {list(self.session_ids)})")
        if len(found) > 1:
            raise DatasetError(f"session {session_id}: several sessions tables {found}; re-pack the session")
        what = f"session {session_id}"
        rows = read_table(found[0], "sessions", what=what)
        if len(rows) != 1 or rows[0]["session_id"] != session_id:
            raise DatasetError(f"{what}: {found[0]} must hold exactly this session's row; re-pack the session")
        info = row_from_dict("sessions", rows[0])
        vrows = read_table(self.root / layout.meta_path(session_id, "videos", info.split), "videos", what=what)
        by_cam = {r["camera_id"]: row_from_dict("videos", r) for r in vrows}
        missing = [c for c in info.camera_ids if c not in by_cam]
        if missing:
            raise DatasetError(
                f"{what}: cameras {missing} are listed in the session but have no videos row; re-pack the session"
            )
        view = SessionView(self.root, session_id, info, {c: by_cam[c] for c in info.camera_ids})
        self._sessions[session_id] = view
        return view

    def clips(self, split: str | None = None) -> list[dict[str, Any]]:
        """All precomputed ``clips`` rows (of ``split`` if given), session by session."""
        return [c for s in self.sessions(split) for c in s.clips]
