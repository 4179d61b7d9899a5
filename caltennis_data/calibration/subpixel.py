"""Sub-pixel measurements of the court's painted lines and of the net top, where a camera predicts them.

Used by the final refinement (``calibration/solve.py``), once a camera is within a few pixels.

**Why.** The line-pixel mask of :mod:`~caltennis_data.calibration.lines` finds every line, but
its pixels' centroid is biased wherever the surface differs on the two sides of a line (court
colour inside the doubles lines, surround outside): 0.1-0.4 px per line at the true camera on
the benchmark, which costs several centimetres of camera centre and up to 1 % of focal length.
Here each line is measured by its two **edges**: across the predicted line, the sub-pixel
positions of the brightness rise onto the paint and the fall off it; the centre is their
midpoint. A step or ramp in the background moves neither edge.

**The net top** is the only evidence off the ground plane. One view of a plane leaves a
one-parameter family of cameras that fit it exactly: the vertical principal-point coordinate
``cy`` trades against the pitch (a shift of ``d`` px is a tilt of about ``d / f``; the centre
moves ~1 cm per 8 px). Only off-plane points tell the family apart, and weakly: along it the
net top moves ~0.1 px per px of ``cy``. The tape's *upper edge* is the net top itself (the cord
runs inside the folded tape; ITF Rule 3 measures the net height to it); seen from a tripod above
the net it is a step from whatever is behind onto white tape. On benchmark images at the true
camera (1080p) the located edge points are 0.00-0.04 px off on average (0.06 px each). Even so the
family stays nearly flat, so calibration holds ``cy`` (docs/calibration.md); the net top is then
a few hundred of ~1500 points.

The 3D net top is :meth:`~caltennis_data.geometry.court.CourtModel.net_polyline` (ITF heights,
1.07 m at the posts, 0.914 m at the centre strap, straight in between); a net off those heights
pulls the pose a little.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caltennis_data.calibration.lines import whiteness
from caltennis_data.calibration.occlusion import behind_net
from caltennis_data.geometry.camera import Camera
from caltennis_data.geometry.court import COURT, CourtModel

__all__ = [
    "NetTopEdges",
    "LineCentres",
    "ImageGradient",
    "measure_net_top",
    "measure_court_lines",
    "locate_bands",
    "net_top_segments",
]

#: Profile sampling step (pixels) and the smoothing (Gaussian sigma, pixels) of the gradient images.
_STEP, _GRADIENT_SIGMA_PX = 0.25, 0.7
#: The widest edge separation accepted for a band thinner than the blur (pixels).
_THIN_BAND_MAX_WIDTH_PX = 3.0


@dataclass(frozen=True)
class NetTopEdges:
    """Located points of the net's top edge.

    Attributes:
        world: (M, 3) the net-top points (court frame, metres) the searches started from.
        pixels: (M, 2) where the edge was found, pixels (distorted, as in the image).
        strength: (M,) the brightness rise across the edge (grey levels per pixel).
    """

    world: np.ndarray
    pixels: np.ndarray
    strength: np.ndarray

    def __len__(self) -> int:
        return len(self.world)


@dataclass(frozen=True)
class LineCentres:
    """Located centre points of painted court lines.

    Attributes:
        line: (M,) index into ``court.lines`` of each point's line.
        world: (M, 3) the centreline points (metres) the searches started from.
        pixels: (M, 2) the measured centre (midpoint of the two edges), pixels (distorted).
        width_px: (M,) the measured width (edge to edge), pixels.
        strength: (M,) the weaker edge's brightness change (grey levels per pixel).
    """

    line: np.ndarray
    world: np.ndarray
    pixels: np.ndarray
    width_px: np.ndarray
    strength: np.ndarray

    def __len__(self) -> int:
        return len(self.line)


def net_top_segments(court: CourtModel = COURT) -> np.ndarray:
    """The net top as two straight 3D segments (post to centre strap), (2, 2, 3)."""
    top = court.net_polyline(3)
    return np.stack([np.stack([top[0], top[1]]), np.stack([top[1], top[2]])])


def _net_top_points(court: CourtModel, spacing_m: float, post_margin_m: float, strap_half_m: float) -> np.ndarray:
    seg = net_top_segments(court)
    x = np.arange(seg[0, 0, 0] + post_margin_m, seg[1, 1, 0] - post_margin_m + 1e-9, spacing_m)
    x = x[np.abs(x) > strap_half_m]  # the white centre strap hides the edge's step
    hp, hc = seg[0, 0, 2], seg[0, 1, 2]
    return np.stack([x, np.zeros_like(x), hc + (hp - hc) * np.abs(x) / abs(seg[0, 0, 0])], axis=1)


def _in_image(uv: np.ndarray, W: int, H: int, margin: float) -> np.ndarray:
    return (
        np.isfinite(uv).all(1)
        & (uv[:, 0] > margin)
        & (uv[:, 0] < W - 1 - margin)
        & (uv[:, 1] > margin)
        & (uv[:, 1] < H - 1 - margin)
    )


@dataclass(frozen=True)
class ImageGradient:
    """An image's smoothed brightness gradient (grey levels per pixel), read along any direction.

    Made once per image (``ImageGradient.of(image)``) and passed to the ``measure_*`` functions
    when they are called repeatedly on the same image.
    """

    gx: np.ndarray
    gy: np.ndarray

    @classmethod
    def of(cls, image: "np.ndarray | ImageGradient") -> "ImageGradient":
        """The gradient of an RGB image's whiteness (channel minimum), or of a grey image."""
        import cv2

        if isinstance(image, ImageGradient):
            return image
        g = cv2.GaussianBlur(whiteness(image), (0, 0), _GRADIENT_SIGMA_PX)
        return cls(cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) / 8.0, cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) / 8.0)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the image."""
        return self.gx.shape[:2]

    def along(self, uv: np.ndarray, normal: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """Brightness rise along ``normal`` at offsets ``s`` in [-reach, reach] from ``uv``: (s (S,), rise (M, S)).

        Read from the smoothed gradient images (bicubic), not by differencing an interpolated
        profile: a profile interpolated between pixels is piecewise linear, and its steepest
        stretch sits between two pixel centres whatever the edge's true position.
        """
        import cv2

        s = np.arange(-reach, reach + 1e-9, _STEP)
        X = (uv[:, None, 0] + s[None] * normal[:, None, 0]).astype(np.float32)
        Y = (uv[:, None, 1] + s[None] * normal[:, None, 1]).astype(np.float32)
        gx = cv2.remap(self.gx, X, Y, cv2.INTER_CUBIC)
        gy = cv2.remap(self.gy, X, Y, cv2.INTER_CUBIC)
        return s, gx * normal[:, None, 0] + gy * normal[:, None, 1]


def _peak(s: np.ndarray, values: np.ndarray, window: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel argmax of each row of ``values`` within the (M, S) bool ``window``.

    Returns (position, peak value, interior: the peak is not on the window's end).
    """
    v = np.where(window, values, -np.inf)
    j = np.argmax(v, axis=1)
    rows = np.arange(len(j))
    jj = np.clip(j, 1, len(s) - 2)
    a, b, c = v[rows, jj - 1], v[rows, j], v[rows, jj + 1]
    interior = np.isfinite(a) & np.isfinite(c) & (jj == j)
    curv = a - 2 * b + c
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(interior & (curv < 0), 0.5 * (a - c) / curv, 0.0)
    return s[j] + np.clip(frac, -0.5, 0.5) * _STEP, b, interior


def measure_net_top(
    image: "np.ndarray | ImageGradient",
    camera: Camera,
    court: CourtModel = COURT,
    *,
    spacing_m: float = 0.02,
    search_px: float | None = None,
    min_rise: float = 4.0,
    post_margin_m: float = 0.15,
    strap_half_m: float = 0.06,
) -> NetTopEdges:
    """Locate the net's top edge near where ``camera`` predicts it.

    Args:
        image: The (background) RGB image (H, W, 3) uint8, greyscale, or its :class:`ImageGradient`.
        camera: The current estimate; its prediction must be within ``search_px`` of the edge.
        court: Court model (net heights).
        spacing_m: Spacing of the search points along the net.
        search_px: Half-length of each search, pixels (default 4 px at 1920 wide, at least 3).
        min_rise: Smallest brightness rise (grey levels per pixel) accepted as the edge.
        post_margin_m: Skip this much next to each post (the post's own edges).
        strap_half_m: Skip this much either side of the centre strap.

    Returns:
        The located points (possibly none: the net is out of view, hidden or featureless).
    """
    gradient = ImageGradient.of(image)
    H, W = gradient.shape
    half = float(search_px) if search_px is not None else max(3.0, 4.0 * W / 1920.0)
    world = _net_top_points(court, spacing_m, post_margin_m, strap_half_m)
    uv, depth = camera.project(world, return_depth=True)
    uv_below = camera.project(world - np.array([0.0, 0.0, 0.01]))
    down = uv_below - uv  # image direction of "down the net" at each point
    nrm = np.linalg.norm(np.nan_to_num(down), axis=1)
    ok = (depth > 0.5) & _in_image(uv, W, H, half + 2.0) & np.isfinite(uv_below).all(1) & (nrm > 1e-6)
    if not ok.any():
        return NetTopEdges(np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0))
    world, uv, down = world[ok], uv[ok], down[ok] / nrm[ok, None]
    s, rise = gradient.along(uv, down, half + 1.0)
    offset, peak, interior = _peak(s, rise, np.broadcast_to(np.abs(s) <= half, rise.shape))
    # A step onto the tape: a clear rise, not on the end of the search (the edge may lie beyond).
    good = interior & (peak >= min_rise)
    return NetTopEdges(world=world[good], pixels=(uv + offset[:, None] * down)[good], strength=peak[good].astype(float))


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (M, K) of points p (M, 2) to segments a-b (K, 2)."""
    ab = b - a
    L2 = np.maximum((ab**2).sum(1), 1e-12)
    t = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(-1) / L2[None], 0.0, 1.0)
    return np.linalg.norm(p[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=-1)


def measure_court_lines(
    image: "np.ndarray | ImageGradient",
    camera: Camera,
    court: CourtModel = COURT,
    *,
    lines: tuple[str, ...] | None = None,
    spacing_px: float = 4.0,
    search_px: float | None = None,
    min_rise: float = 3.0,
) -> LineCentres:
    """Locate the centres of the painted court lines near where ``camera`` predicts them.

    Each line is sampled every ``spacing_px`` along its projection; at each sample the image is
    read across the line, the best pair of edges (a rise, then a fall, about the predicted width
    apart) within ``search_px`` of the prediction is found, and each edge is located to a
    fraction of a pixel. Samples are skipped where another line, the image border, or the net
    (for lines seen through it) is within reach, and where the edges are too weak or the
    measured width is far from the predicted one.

    Args:
        image: The (background) RGB image (H, W, 3) uint8, greyscale, or its :class:`ImageGradient`.
        camera: The current estimate (within ``search_px`` of the lines).
        court: Court model (line positions and widths).
        lines: Names of the lines to measure (default: all).
        spacing_px: Spacing of the samples along each line's projection, pixels.
        search_px: How far from the prediction a line's centre may be (default 3 px at 1920
            wide, at least 2).
        min_rise: Smallest brightness change (grey levels per pixel) accepted as an edge.
    """
    gradient = ImageGradient.of(image)
    H, W = gradient.shape
    search = float(search_px) if search_px is not None else max(2.0, 3.0 * W / 1920.0)
    chosen = [i for i, ln in enumerate(court.lines) if lines is None or ln.name in lines]
    # Every line's projected centreline (for the "another line within reach" test).
    seg_a, seg_b, seg_line = [], [], []
    for i, ln in enumerate(court.lines):
        pts = ln.sample(0.25)
        uv = camera.project(pts)
        good = np.isfinite(uv).all(1) & (np.abs(uv) < 1e5).all(1)
        for j in range(len(pts) - 1):
            if good[j] and good[j + 1]:
                seg_a.append(uv[j])
                seg_b.append(uv[j + 1])
                seg_line.append(i)
    seg_a, seg_b, seg_line = np.array(seg_a).reshape(-1, 2), np.array(seg_b).reshape(-1, 2), np.array(seg_line, int)
    out = {k: [] for k in ("line", "world", "pixels", "width", "strength")}
    for i in chosen:
        ln = court.lines[i]
        d = ln.direction
        across = np.array([-d[1], d[0], 0.0]) * (ln.width / 2)
        X = ln.sample(0.01)
        uv, depth = camera.project(X, return_depth=True)
        ok = (depth > 0.5) & _in_image(uv, W, H, search + 12.0) & ~behind_net(camera.centre, X, court)
        if ok.sum() < 2:
            continue
        # Thin the samples to about one per ``spacing_px`` of image length.
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(np.nan_to_num(uv), axis=0), axis=1))])
        bucket = np.floor(arc / spacing_px)
        first = np.concatenate([[True], bucket[1:] != bucket[:-1]])
        idx = np.flatnonzero(ok & first)
        if len(idx) < 2:
            continue
        X, uv = X[idx], uv[idx]
        ahead = camera.project(X + d * 0.01)
        tangent = ahead - uv
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], 1)
        edge_l, edge_r = camera.project(X - across), camera.project(X + across)
        half_w = np.abs(((edge_r - edge_l) * normal).sum(1)) / 2
        good = np.isfinite(half_w) & (half_w < 40)
        # Another line within reach of the profile spoils it.
        reach = half_w + search + 2.0
        others = seg_line != i
        if others.any():
            dist = _segment_distance(uv, seg_a[others], seg_b[others]).min(1)
            good &= dist > reach + 2.0
        if good.sum() < 2:
            continue
        X, uv, normal, half_w = X[good], uv[good], normal[good], half_w[good]
        centre, width, strength, keep = locate_bands(gradient, uv, normal, half_w, search, min_rise)
        out["line"].append(np.full(int(keep.sum()), i))
        out["world"].append(X[keep])
        out["pixels"].append((uv + centre[:, None] * normal)[keep])
        out["width"].append(width[keep])
        out["strength"].append(strength[keep])
    if not out["line"]:
        return LineCentres(np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    return LineCentres(
        line=np.concatenate(out["line"]),
        world=np.concatenate(out["world"]),
        pixels=np.concatenate(out["pixels"]),
        width_px=np.concatenate(out["width"]),
        strength=np.concatenate(out["strength"]).astype(float),
    )


def locate_bands(
    grey: "np.ndarray | ImageGradient",
    uv: np.ndarray,
    normal: np.ndarray,
    half_w: np.ndarray,
    search: float,
    min_rise: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Locate bright bands (painted lines) across ``normal`` near ``uv``, from their two edges.

    Args:
        grey: (H, W) grey image (e.g. :func:`~caltennis_data.calibration.lines.whiteness`), or its
            gradient when several calls share one image.
        uv: (M, 2) predicted band centres, pixels.
        normal: (M, 2) unit image directions across the bands.
        half_w: (M,) predicted half-widths, pixels.
        search: How far (pixels) from ``uv`` a centre may be.
        min_rise: Smallest brightness change (grey levels per pixel) accepted as an edge.

    Returns:
        (centre offset along ``normal`` (M,), width (M,), the weaker edge's strength (M,), keep (M,)
        bool: both edges found, strong enough, and about the predicted width apart).
    """
    gradient = ImageGradient.of(grey)
    s, rise = gradient.along(uv, normal, float(half_w.max() + search + 1.5))
    # The pair of edges about the predicted width apart: a centre c within ``search`` of the
    # prediction maximising rise(c - w/2) - rise(c + w/2).
    c_grid = np.arange(-search, search + 1e-9, _STEP)
    idx_l = np.clip(np.rint((c_grid[None] - half_w[:, None] - s[0]) / _STEP).astype(int), 0, len(s) - 1)
    idx_r = np.clip(np.rint((c_grid[None] + half_w[:, None] - s[0]) / _STEP).astype(int), 0, len(s) - 1)
    pair = np.take_along_axis(rise, idx_l, 1) - np.take_along_axis(rise, idx_r, 1)
    pair = np.nan_to_num(pair, nan=-np.inf, posinf=-np.inf, neginf=-np.inf)
    c = c_grid[np.argmax(pair, axis=1)]
    # Each edge near where that pair puts it, on its own side of the centre.
    win = np.maximum(1.5, 0.5 * half_w)[:, None]
    left = (s[None] <= c[:, None]) & (np.abs(s[None] - (c - half_w)[:, None]) <= win)
    right = (s[None] >= c[:, None]) & (np.abs(s[None] - (c + half_w)[:, None]) <= win)
    pos_l, up, in_l = _peak(s, rise, left)
    pos_r, down, in_r = _peak(s, -rise, right)
    width = pos_r - pos_l
    strength = np.minimum(up, down)
    keep = in_l & in_r & (strength >= min_rise) & (width > 0)
    # About the predicted width apart; a band thinner than the blur shows its edges ~2 sigma apart
    # (the extremes of a blurred line's derivative), whatever its own width.
    slack = np.maximum(1.5, half_w)
    keep &= (width >= 2 * half_w - slack) & (width <= np.maximum(2 * half_w + slack, _THIN_BAND_MAX_WIDTH_PX))
    return (pos_l + pos_r) / 2, width, strength, keep
