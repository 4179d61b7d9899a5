"""Clip geometry on the session clock: which frame of each view shows a given session time.

Pure NumPy, no decoding, so the loaders and the tests share exactly one implementation.

Rule (documented in ``docs/dataset.md``): for a query time ``q`` on the session clock, a view
shows the frame whose session time ``pts + offset_s (+ drift)`` is nearest to ``q`` (ties go
to the earlier frame), **if** that frame is within ``tolerance_s`` of ``q``; otherwise the view
is padded at ``q`` (``valid = False``, ``frame_index = -1``, black pixels). The default
tolerance is half the view's median frame interval, so inside a video every query is served,
and only times before its first frame, after its last frame, or inside a gap of dropped frames
are padded. A padded slot never shows a wrong frame.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["nearest_frames", "default_tolerance", "clip_starts", "ClipIndex", "query_times"]


def default_tolerance(session_times: np.ndarray) -> float:
    """Half the median frame interval of a view (plus 1 µs for rounding), seconds."""
    if len(session_times) < 2:
        return 1e-6
    return 0.5 * float(np.median(np.diff(session_times))) + 1e-6


def nearest_frames(session_times: np.ndarray, query: np.ndarray, tolerance_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest frame of one view for each query time.

    Args:
        session_times: (N,) strictly increasing session-clock time of each frame.
        query: (T,) query times on the session clock.
        tolerance_s: Largest accepted ``|frame time - query|``, seconds.

    Returns:
        ``frame_indices`` (T,) int64 (``-1`` where not valid) and ``valid`` (T,) bool.

    Example:
        >>> nearest_frames(np.array([0.0, 0.1, 0.2]), np.array([-0.2, 0.04, 0.06, 0.25, 0.4]), 0.05)
        (array([-1,  0,  1,  2, -1]), array([False,  True,  True,  True, False]))
    """
    t = np.asarray(session_times, dtype=np.float64)
    q = np.asarray(query, dtype=np.float64)
    right = np.clip(np.searchsorted(t, q, side="left"), 0, len(t) - 1)
    left = np.clip(right - 1, 0, len(t) - 1)
    pick = np.where(np.abs(t[left] - q) <= np.abs(t[right] - q), left, right)
    valid = np.abs(t[pick] - q) <= tolerance_s
    return np.where(valid, pick, -1).astype(np.int64), valid


def query_times(start_s: float, num_frames: int, fps: float) -> np.ndarray:
    """(T,) session times ``start_s + j / fps`` of a clip's frames."""
    return float(start_s) + np.arange(int(num_frames), dtype=np.float64) / float(fps)


def clip_starts(spans: Sequence[tuple[float, float]], duration_s: float, stride_s: float, min_views: int) -> np.ndarray:
    """Start times of the clips of one session.

    A view *covers* a clip when its span ``(first, last)`` session time (each widened by the
    view's tolerance by the caller) contains the whole clip. Clips are laid on a grid of step
    ``stride_s`` from the earliest first frame; a clip is kept when at least ``min_views``
    views cover it.

    Args:
        spans: Per view, (first, last) covered session time.
        duration_s: Clip duration (time of the last query minus the first), s.
        stride_s: Step between clip starts, s.
        min_views: Minimum covering views.
    """
    if not spans:
        return np.zeros(0)
    a = np.array([s[0] for s in spans], dtype=float)
    b = np.array([s[1] for s in spans], dtype=float)
    placed = np.isfinite(a) & np.isfinite(b)  # an unsynchronized view (NaN offset) covers no clip
    if not placed.any():
        return np.zeros(0)
    a, b = a[placed], b[placed]
    t0, t1 = float(a.min()), float(b.max())
    n = int(np.floor((t1 - duration_s - t0) / stride_s + 1e-9)) + 1
    if n <= 0:
        return np.zeros(0)
    starts = t0 + np.arange(n) * stride_s
    covered = (a[None, :] <= starts[:, None] + 1e-9) & (b[None, :] >= starts[:, None] + duration_s - 1e-9)
    return starts[covered.sum(axis=1) >= min_views]


@dataclass(frozen=True)
class ClipIndex:
    """Flat index over per-session clip lists: cumulative sizes + ``bisect``.

    Attributes:
        keys: One key per group (a session id).
        sizes: Clips per group.
    """

    keys: tuple[str, ...]
    sizes: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.keys) != len(self.sizes):
            raise ValueError(f"keys and sizes differ in length: {len(self.keys)} vs {len(self.sizes)}")
        object.__setattr__(self, "_cum", tuple(np.cumsum(self.sizes, dtype=np.int64).tolist()))

    def __len__(self) -> int:
        return int(self._cum[-1]) if self._cum else 0  # type: ignore[attr-defined]

    def locate(self, index: int) -> tuple[str, int]:
        """(group key, index within the group) of flat ``index`` (negative counts from the end).

        Example:
            >>> ClipIndex(("a", "b", "c"), (2, 0, 3)).locate(2)
            ('c', 0)
        """
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(f"clip index {index} out of range for {n} clips")
        g = bisect_right(self._cum, index)  # type: ignore[attr-defined]
        before = self._cum[g - 1] if g else 0  # type: ignore[attr-defined]
        return self.keys[g], int(index - before)
