"""Lab intrinsics from a checkerboard video: the principal point the court cannot measure.

One view of the court (a plane) leaves a one-parameter family of cameras: a vertical
principal-point shift of d px trades against a tilt of d/f, so court calibration holds ``cy`` at a
known value (or the image centre). This module measures it once per phone, from a video of a
printed checkerboard filmed with the same phone, lens and video format (docs/intrinsics.md).

Steps: frames spread over the video (:func:`~.background.spread_frame_indices`, decoded in
batches by :class:`~caltennis_data.media.VideoReader`) -> inner corners
(``cv2.findChessboardCornersSB`` on a copy about 960 px wide, then ``cv2.cornerSubPix`` at full
resolution) -> skip blurry views and views that repeat one already kept -> the most varied
``max_views`` -> ``cv2.calibrateCameraExtended`` (square pixels, no tangential distortion, k1 and
k2) -> one pass dropping outlier views -> gates on RMSE and on the principal point's standard error.

Measured on the synthetic board videos of :mod:`caltennis_data.testing.checkerboard` (960x540,
20 poses): ``findChessboardCornersSB`` alone places corners 0.10 px RMS from the truth, with
``CALIB_CB_ACCURACY`` 0.06 px at 4x the time, and followed by ``cornerSubPix`` 0.06 px at no
extra cost; on one such video the calibrated fx/cx/cy errors fell from (0.8, 0.3, 0.2) px to
(0.0, 0.1, 0.0) px.

Pixel coordinates are those of the stored frame as decoded (before any display rotation), with
pixel centres at integers: the convention of :class:`~caltennis_data.geometry.Camera` and of
``caltennis calibrate``.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from caltennis_data._atomic import write_text_atomic
from caltennis_data._json import jsonable, read_json_object
from caltennis_data.calibration.background import spread_frame_indices
from caltennis_data.errors import CalibrationError, FormatError, UsageError
from caltennis_data.geometry.intrinsics import FULL_FRAME_DIAGONAL_MM, IntrinsicsPrior
from caltennis_data.protocol import load_protocol
from caltennis_data.units import Pathlike

__all__ = [
    "IntrinsicsCalibration",
    "BoardView",
    "calibrate_intrinsics",
    "load_intrinsics",
    "detect_board",
    "INTRINSICS_TYPE",
]

log = logging.getLogger(__name__)

INTRINSICS_TYPE = "caltennis.intrinsics"
_SCHEMA_VERSION = 1

#: Corner detection runs on a copy downscaled by an integer factor to about this width (pixels):
#: 4x faster at 1920x1080, and cornerSubPix at full resolution restores the accuracy.
_DETECTION_WIDTH = 960
#: Frames decoded at once (a 1080p RGB frame is 6 MB).
_BATCH = 8


@dataclass(frozen=True)
class BoardView:
    """The board found in one frame.

    Attributes:
        corners: (cols * rows, 2) float32 inner-corner positions, pixels, in the detector's order.
        time_s: PTS of the frame, seconds.
        edge_width_px: Mean width of the black-white edges (``cv2.estimateChessboardSharpness``),
            pixels; a sharp frame measures about 2, motion or focus blur more.
    """

    corners: np.ndarray = field(repr=False)
    time_s: float
    edge_width_px: float


@dataclass(frozen=True)
class IntrinsicsCalibration:
    """A camera's intrinsics measured from a checkerboard video.

    Attributes:
        K: (3, 3) camera matrix, pixels (fx = fy: square pixels).
        dist: (5,) OpenCV distortion ``(k1, k2, p1, p2, k3)``; p1 = p2 = k3 = 0.
        width, height: Image size, pixels (the stored frame of the video).
        rmse_px: Reprojection RMSE over every corner of every view used, pixels.
        n_views: Views used in the final fit.
        std_px: Standard errors ``{"fx", "cx", "cy"}`` in pixels, from the fit's covariance.
        per_view_rmse_px: Reprojection RMSE of each view used, pixels.
        view_times_s: PTS of the frame of each view used, seconds.
        board: Inner corners ``(cols, rows)``.
        square_m: Side of one square, metres.
        source_video: The video it was measured from (None when unknown).
        frames_read: Frames of the video searched for the board.
        views_found: Frames in which the board was found (before blur/duplicate/outlier rejection).
        rotation_deg: Display rotation of the source video (metadata; the pixels are as stored).
    """

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int
    rmse_px: float
    n_views: int
    std_px: Mapping[str, float]
    per_view_rmse_px: tuple[float, ...] = ()
    view_times_s: tuple[float, ...] = ()
    board: tuple[int, int] = (0, 0)
    square_m: float = 0.0
    source_video: str | None = None
    frames_read: int = 0
    views_found: int = 0
    rotation_deg: int = 0

    @property
    def principal_point(self) -> tuple[float, float]:
        """``(cx, cy)``, pixels of the stored frame: what ``caltennis calibrate`` needs."""
        return float(self.K[0, 2]), float(self.K[1, 2])

    @property
    def focal_px(self) -> float:
        """Focal length, pixels."""
        return float((self.K[0, 0] + self.K[1, 1]) / 2)

    def intrinsics_prior(self) -> IntrinsicsPrior:
        """The court calibration's prior from this measurement: focal length and principal point.

        ``source`` is ``"checkerboard"``. The court calibration still refines the focal length
        around it (stabilisation crops and focus breathing change it a little between videos).
        """
        f35 = self.focal_px * FULL_FRAME_DIAGONAL_MM / math.hypot(self.width, self.height)
        detail = Path(self.source_video).name if self.source_video else ""
        return IntrinsicsPrior(
            self.focal_px, f35, self.width, self.height, "checkerboard", detail, principal_point=self.principal_point
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of docs/intrinsics.md (``"type": "caltennis.intrinsics"``)."""
        return jsonable(
            {
                "type": INTRINSICS_TYPE,
                "schema_version": _SCHEMA_VERSION,
                "K": np.asarray(self.K, float),
                "dist": np.asarray(self.dist, float).reshape(-1),
                "width": int(self.width),
                "height": int(self.height),
                "rmse_px": float(self.rmse_px),
                "n_views": int(self.n_views),
                "std_px": {k: float(self.std_px[k]) for k in ("fx", "cx", "cy")},
                "per_view_rmse_px": [round(float(e), 4) for e in self.per_view_rmse_px],
                "view_times_s": [round(float(t), 6) for t in self.view_times_s],
                "board": {"cols": int(self.board[0]), "rows": int(self.board[1]), "square_m": float(self.square_m)},
                "source_video": self.source_video,
                "frames_read": int(self.frames_read),
                "views_found": int(self.views_found),
                "rotation_deg": int(self.rotation_deg),
            }
        )

    def save(self, path: Pathlike) -> Path:
        """Write the intrinsics JSON atomically; returns the path."""
        return write_text_atomic(path, json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")

    @classmethod
    def load(cls, path: Pathlike) -> "IntrinsicsCalibration":
        """Read an intrinsics JSON file (see :func:`load_intrinsics`)."""
        return load_intrinsics(path)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "<intrinsics>") -> "IntrinsicsCalibration":
        """Validate and parse an intrinsics JSON object; ``where`` names it in errors.

        Raises:
            FormatError: A wrong type/version or a missing or invalid field (the message names it).
        """
        if data.get("type") != INTRINSICS_TYPE:
            raise FormatError(
                f"{where}: field 'type' must be {INTRINSICS_TYPE!r}, got {data.get('type')!r} "
                "(write it with `caltennis intrinsics`)"
            )
        if data.get("schema_version") != _SCHEMA_VERSION:
            raise FormatError(
                f"{where}: field 'schema_version' must be {_SCHEMA_VERSION}, got {data.get('schema_version')!r}"
            )
        width, height = _positive_int(data, "width", where), _positive_int(data, "height", where)
        K = _finite_array(data, "K", where, (3, 3))
        if K[0, 0] <= 0 or K[1, 1] <= 0 or K[0, 1] != 0 or K[1, 0] != 0 or list(K[2]) != [0, 0, 1]:
            raise FormatError(
                f"{where}: field 'K' must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {K.tolist()}"
            )
        if not (0 <= K[0, 2] <= width - 1 and 0 <= K[1, 2] <= height - 1):
            raise FormatError(
                f"{where}: field 'K': principal point ({K[0, 2]:g}, {K[1, 2]:g}) is outside the {width}x{height} image"
            )
        dist = _finite_array(data, "dist", where, None)
        if dist.ndim != 1 or dist.size not in (4, 5, 8):
            raise FormatError(f"{where}: field 'dist' must be a list of 4, 5 or 8 numbers, got {data['dist']!r}")
        std = data.get("std_px")
        if not isinstance(std, Mapping):
            raise FormatError(f'{where}: field \'std_px\' must be an object {{"fx", "cx", "cy"}}, got {std!r}')
        std_px = {k: _non_negative(std, k, where, prefix="std_px.") for k in ("fx", "cx", "cy")}
        board = data.get("board")
        if not isinstance(board, Mapping):
            raise FormatError(
                f'{where}: field \'board\' must be an object {{"cols", "rows", "square_m"}}, got {board!r}'
            )
        cols, rows = (_positive_int(board, k, where, prefix="board.") for k in ("cols", "rows"))
        source = data.get("source_video")
        if source is not None and not isinstance(source, str):
            raise FormatError(f"{where}: field 'source_video' must be a string or null, got {source!r}")
        per_view = _finite_array(data, "per_view_rmse_px", where, None, default=[])
        times = _finite_array(data, "view_times_s", where, None, default=[])
        return cls(
            K=K,
            dist=dist,
            width=width,
            height=height,
            rmse_px=_non_negative(data, "rmse_px", where),
            n_views=_positive_int(data, "n_views", where),
            std_px=std_px,
            per_view_rmse_px=tuple(per_view.tolist()),
            view_times_s=tuple(times.tolist()),
            board=(cols, rows),
            square_m=_non_negative(board, "square_m", where, prefix="board."),
            source_video=source,
            frames_read=_optional_int(data, "frames_read", where),
            views_found=_optional_int(data, "views_found", where),
            rotation_deg=_optional_int(data, "rotation_deg", where),
        )


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive_int(data: Mapping[str, Any], key: str, where: str, prefix: str = "") -> int:
    value = data.get(key)
    if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
        raise FormatError(f"{where}: field '{prefix}{key}' must be a positive integer, got {value!r}")
    return value


def _optional_int(data: Mapping[str, Any], key: str, where: str) -> int:
    """An integer field that older or hand-written files may leave out (0 then)."""
    value = data.get(key, 0)
    if not isinstance(value, int) or isinstance(value, bool):
        raise FormatError(f"{where}: field '{key}' must be an integer, got {value!r}")
    return value


def _non_negative(data: Mapping[str, Any], key: str, where: str, prefix: str = "") -> float:
    value = data.get(key)
    if not _is_number(value) or value < 0:
        raise FormatError(f"{where}: field '{prefix}{key}' must be a finite number >= 0, got {value!r}")
    return float(value)


def _finite_array(
    data: Mapping[str, Any], key: str, where: str, shape: tuple[int, ...] | None, default: Any = None
) -> np.ndarray:
    value = data.get(key, default)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or (shape is not None and arr.shape != shape) or not np.all(np.isfinite(arr)):
        want = "x".join(map(str, shape)) + " array" if shape else "list"
        raise FormatError(f"{where}: field {key!r} must be a {want} of finite numbers, got {value!r}")
    return arr


def load_intrinsics(path: Pathlike) -> IntrinsicsCalibration:
    """Read an intrinsics JSON file written by :meth:`IntrinsicsCalibration.save`.

    Raises:
        FormatError: Missing file, invalid JSON, or an invalid field (the message names the file and field).
    """
    p = Path(path)
    data = read_json_object(p, "intrinsics file", error=FormatError, hint="; re-run `caltennis intrinsics`")
    return IntrinsicsCalibration.from_dict(data, where=str(p))


# -- corners ------------------------------------------------------------------------------------


def board_object_points(board: tuple[int, int], square_m: float) -> np.ndarray:
    """(cols * rows, 3) float32 inner corners on the board plane, metres, in the detector's order."""
    cols, rows = board
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_m
    return np.c_[grid, np.zeros(len(grid))].astype(np.float32)


def _min_corner_spacing(corners: np.ndarray, board: tuple[int, int]) -> float:
    """Smallest distance between neighbouring inner corners, pixels."""
    grid = corners.reshape(board[1], board[0], 2)
    along = np.linalg.norm(np.diff(grid, axis=1), axis=2)
    across = np.linalg.norm(np.diff(grid, axis=0), axis=2)
    return float(min(along.min(), across.min()))


def detect_board(grey: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """Inner corners of the board in a grey (H, W) uint8 frame, pixels, or None when not found.

    ``cv2.findChessboardCornersSB`` on a copy downscaled to about 960 px wide, then
    ``cv2.cornerSubPix`` at full resolution with a window below the corner spacing. A view whose
    refinement moves a corner by more than half its window is dropped (the refinement locked on
    something else).
    """
    import cv2

    h, w = grey.shape[:2]
    factor = max(1, w // _DETECTION_WIDTH)
    small = grey if factor == 1 else cv2.resize(grey, (w // factor, h // factor), interpolation=cv2.INTER_AREA)
    found, corners = cv2.findChessboardCornersSB(small, tuple(board))
    if not found:
        return None
    coarse = ((corners.reshape(-1, 2) + 0.5) * factor - 0.5).astype(np.float32)
    half = int(np.clip(0.4 * _min_corner_spacing(coarse, board), 2, 12))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    fine = cv2.cornerSubPix(grey, coarse.reshape(-1, 1, 2).copy(), (half, half), (-1, -1), criteria).reshape(-1, 2)
    if np.abs(fine - coarse).max() > 0.5 * half:
        return None
    return fine


def edge_width_px(grey: np.ndarray, board: tuple[int, int], corners: np.ndarray) -> float:
    """Mean width of the board's black-white edges, pixels (``cv2.estimateChessboardSharpness``)."""
    import cv2

    sharpness = cv2.estimateChessboardSharpness(grey, tuple(board), corners.reshape(-1, 1, 2))[0]
    return float(sharpness[0])


def view_distance_px(a: np.ndarray, b: np.ndarray) -> float:
    """Mean distance between the corners of two views, pixels; the detector may number a board
    from either end, so the reversed order counts as the same view."""
    return float(min(np.linalg.norm(a - b, axis=1).mean(), np.linalg.norm(a - b[::-1], axis=1).mean()))


def most_varied_views(views: list[BoardView], n: int) -> list[BoardView]:
    """At most ``n`` views, chosen greedily to be as far from each other as possible (farthest point).

    Returned in video order.
    """
    if len(views) <= n:
        return list(views)
    chosen = [0]
    nearest = np.array([view_distance_px(v.corners, views[0].corners) for v in views])
    while len(chosen) < n:
        i = int(np.argmax(nearest))
        chosen.append(i)
        nearest = np.minimum(nearest, [view_distance_px(v.corners, views[i].corners) for v in views])
    return [views[i] for i in sorted(chosen)]


@dataclass
class _Search:
    """What the search of a video found (counts are of frames)."""

    views: list[BoardView] = field(default_factory=list)
    frames_read: int = 0
    found: int = 0
    blurry: int = 0
    duplicates: int = 0


def _add_view(
    search: _Search,
    grey: np.ndarray,
    time_s: float,
    board: tuple[int, int],
    max_edge_width_px: float,
    min_change_px: float,
) -> None:
    """Look for the board in one frame and keep the view if it is sharp and new."""
    corners = detect_board(grey, board)
    if corners is None:
        return
    search.found += 1
    width = edge_width_px(grey, board, corners)
    if width > max_edge_width_px:
        search.blurry += 1
    elif any(view_distance_px(corners, v.corners) < min_change_px for v in search.views):
        search.duplicates += 1
    else:
        search.views.append(BoardView(corners, time_s, width))


def find_board_views(
    video: Path,
    board: tuple[int, int],
    frames: int,
    *,
    max_edge_width_px: float,
    min_change_px: float,
    progress: bool = False,
) -> _Search:
    """Search ``frames`` frames spread over the video (every frame of a shorter one) for the board;
    keep the sharp, distinct views. ``min_change_px``: a view whose corners lie on average closer
    than this to those of a kept view repeats it (pixels)."""
    import cv2

    from caltennis_data.media import VideoReader

    search = _Search()
    with VideoReader(video, threads=0) as reader:
        pts = reader.pts_s
        idx = list(range(len(pts))) if frames >= len(pts) else spread_frame_indices(pts, frames)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(idx), desc="intrinsics", unit="frame")
        try:
            for start in range(0, len(idx), _BATCH):
                batch = idx[start : start + _BATCH]
                for i, rgb in zip(batch, reader.get_frames(batch)):
                    search.frames_read += 1
                    _add_view(
                        search,
                        cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY),
                        float(pts[i]),
                        board,
                        max_edge_width_px,
                        min_change_px,
                    )
                if bar is not None:
                    bar.update(len(batch))
        finally:
            if bar is not None:
                bar.close()
    return search


# -- the fit ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Fit:
    rmse_px: float
    K: np.ndarray
    dist: np.ndarray
    std_intrinsics: np.ndarray
    per_view_rmse_px: np.ndarray


def fit_intrinsics(views: list[BoardView], board: tuple[int, int], square_m: float, size: tuple[int, int]) -> _Fit:
    """``cv2.calibrateCameraExtended`` with square pixels, no tangential distortion, k1 and k2."""
    import cv2

    obj = board_object_points(board, square_m)
    flags = cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    rmse, K, dist, _, _, std, _, per_view = cv2.calibrateCameraExtended(
        [obj] * len(views),
        [v.corners.astype(np.float32) for v in views],
        tuple(size),
        np.eye(3),
        np.zeros(5),
        flags=flags,
    )
    return _Fit(float(rmse), K, dist.reshape(-1)[:5], std.reshape(-1), per_view.reshape(-1))


def outlier_views(per_view_rmse_px: np.ndarray, factor: float = 3.0, floor_px: float = 0.5) -> np.ndarray:
    """Boolean mask of views whose RMSE exceeds ``factor`` x the median and ``floor_px`` pixels."""
    e = np.asarray(per_view_rmse_px, float)
    return e > max(factor * float(np.median(e)), floor_px)


def _check_board(board: Any, square_m: Any) -> tuple[tuple[int, int], float]:
    try:
        cols, rows = (int(v) for v in board)
        ok = cols == tuple(board)[0] and rows == tuple(board)[1]
    except (TypeError, ValueError):
        ok = False
    if not ok or min(cols, rows) < 3:
        raise UsageError(
            f"board must be (cols, rows) inner-corner counts, each >= 3 (a 10x7-square board has 9x6 "
            f"inner corners), got {board!r}"
        )
    if not (isinstance(square_m, (int, float)) and math.isfinite(square_m) and 0 < square_m < 1):
        raise UsageError(
            f"square_m must be the side of one square in metres (0 < square_m < 1, e.g. 0.025), got {square_m!r}"
        )
    return (cols, rows), float(square_m)


def _protocol_size() -> tuple[int, int]:
    video = load_protocol()["video"]
    return int(video.get("width", 1920)), int(video.get("height", 1080))


def _checked_fit(
    path: Path, fit: _Fit, n_views: int, max_rmse_px: float, max_principal_std_px: float
) -> dict[str, float]:
    """The standard errors (``fx``, ``cx``, ``cy``, px) of a fit of ``n_views`` views, once its RMSE and
    principal point are within the limits (pixels of this video).

    Raises:
        CalibrationError: The RMSE or the principal point's standard error is above its limit.
    """
    std = {
        "fx": float(max(fit.std_intrinsics[0], fit.std_intrinsics[1])),
        "cx": float(fit.std_intrinsics[2]),
        "cy": float(fit.std_intrinsics[3]),
    }
    if fit.rmse_px > max_rmse_px:
        raise CalibrationError(
            f"{path}: reprojection RMSE {fit.rmse_px:.2f} px over {n_views} views is above "
            f"{max_rmse_px:.2f} px: the corners do not fit one camera. Likely causes: a board that is not "
            "flat (glue the print on a rigid plate), motion blur or rolling shutter (hold each pose still), or "
            "stabilisation (turn Enhanced Stabilization and Action mode off)."
        )
    worst = max(std["cx"], std["cy"])
    if worst > max_principal_std_px:
        raise CalibrationError(
            f"{path}: the principal point is poorly determined (standard error cx {std['cx']:.2f} px, cy "
            f"{std['cy']:.2f} px; limit {max_principal_std_px:.2f} px) from {n_views} views: they are too "
            "alike. Tilt the board more (20-45 degrees, towards and away from you, left and right) and cover the "
            "corners of the frame too."
        )
    return std


def calibrate_intrinsics(
    video: Pathlike,
    board: tuple[int, int],
    square_m: float,
    *,
    max_views: int = 40,
    frames: int = 120,
    min_views: int = 10,
    image_size: tuple[int, int] | None = None,
    max_rmse_px: float = 1.0,
    max_principal_std_px: float = 2.0,
    max_edge_width_px: float = 5.0,
    progress: bool = False,
) -> IntrinsicsCalibration:
    """Measure a camera's intrinsics from a video of a printed checkerboard.

    Args:
        video: The board video, filmed with the phone, lens and format of the recordings (never modified).
        board: Inner corners ``(cols, rows)``: a board of 10 x 7 squares has 9 x 6.
        square_m: Side of one printed square, metres (measure the print; it sets no intrinsic, only the
            scale of the board poses).
        max_views: At most this many views enter the fit, the most varied ones.
        frames: Frames spread over the video that are searched for the board.
        min_views: Fewer sharp, distinct views than this is an error.
        image_size: Required ``(width, height)`` of the video; default the protocol's (1920, 1080).
        max_rmse_px: Largest acceptable reprojection RMSE, pixels of a 1080-line frame (scaled).
        max_principal_std_px: Largest acceptable standard error of cx or cy, pixels of a 1080-line frame.
        max_edge_width_px: Views whose board edges are wider than this (blur), pixels, are skipped.
        progress: Show a progress bar on stderr.

    Raises:
        UsageError: An invalid ``board``/``square_m`` or a missing video.
        MediaError: A video that cannot be probed or decoded.
        CalibrationError: A video of another size; too few views with the board; an RMSE or a
            principal-point standard error above the limits (each message says what to do).
    """
    from caltennis_data.media import probe_video

    path = Path(video)
    board, square_m = _check_board(board, square_m)
    if not path.exists():
        raise UsageError(f"{path}: video not found")
    if max_views < min_views:
        raise UsageError(f"max_views ({max_views}) must be >= min_views ({min_views})")
    probe = probe_video(path)
    want = tuple(image_size) if image_size is not None else _protocol_size()
    if (probe.width, probe.height) != want:
        raise CalibrationError(
            f"{path}: the video is {probe.width}x{probe.height}, but intrinsics must be measured in the format the "
            f"cameras record ({want[0]}x{want[1]}): the principal point and focal length are in its pixels. "
            "Film the board again with the same phone, lens (1x) and video format."
        )
    scale = probe.height / 1080  # limits are in pixels of a 1080-line frame
    search = find_board_views(
        path, board, frames, max_edge_width_px=max_edge_width_px, min_change_px=0.02 * probe.width, progress=progress
    )
    counts = (
        f"the board ({board[0]}x{board[1]} inner corners) was found in {search.found} of {search.frames_read} "
        f"frames read; {search.blurry} were too blurry (edges wider than {max_edge_width_px:g} px) and "
        f"{search.duplicates} repeated a view already kept"
    )
    if len(search.views) < min_views:
        raise CalibrationError(
            f"{path}: only {len(search.views)} usable views, need at least {min_views}: {counts}. Check that "
            f"--board counts inner corners (a 10x7-square board is 9x6); fill a good part of the frame with the "
            "board, tilt it 20-45 degrees in varied directions and move it over the whole frame, hold each pose "
            "still for a moment, and use more light (less motion blur)."
        )
    views = most_varied_views(search.views, max_views)
    fit = fit_intrinsics(views, board, square_m, want)
    bad = outlier_views(fit.per_view_rmse_px, floor_px=0.5 * scale)
    if bad.any() and len(views) - int(bad.sum()) >= min_views:
        log.info(
            "%s: dropping %d outlier view(s) (RMSE %s px)",
            path,
            int(bad.sum()),
            np.round(fit.per_view_rmse_px[bad], 2).tolist(),
        )
        views = [v for v, b in zip(views, bad) if not b]
        fit = fit_intrinsics(views, board, square_m, want)
    std = _checked_fit(path, fit, len(views), max_rmse_px * scale, max_principal_std_px * scale)
    return IntrinsicsCalibration(
        K=fit.K,
        dist=fit.dist,
        width=probe.width,
        height=probe.height,
        rmse_px=fit.rmse_px,
        n_views=len(views),
        std_px=std,
        per_view_rmse_px=tuple(float(e) for e in fit.per_view_rmse_px),
        view_times_s=tuple(v.time_s for v in views),
        board=board,
        square_m=square_m,
        source_video=str(path),
        frames_read=search.frames_read,
        views_found=search.found,
        rotation_deg=int(probe.rotation),
    )
