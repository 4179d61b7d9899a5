"""White court-line pixels and straight image lines.

Line pixels: court lines are *thin bright ridges* of a *neutral* colour. Whatever the surface
(blue/green hard court, red clay, green grass), its darkest colour channel is low, while white
paint is high in every channel; so the detector works on the per-pixel minimum over R, G, B
("whiteness"). A white top-hat (whiteness minus its morphological opening with a square a few
line-widths wide) keeps structures thinner than the square and drops broad ones: shading,
shadows (steps, not ridges), mowing stripes. The threshold adapts to the local top-hat
noise, so worn, low-contrast lines on a flat surface still come out while textured trees and
fences stay out. This follows the idea of Farin et al.,
"Robust camera calibration for sport videos using court models" (SPIE 2004): a line pixel is
brighter than its neighbours at a distance tau on both sides.

Far lines seen through the net mesh (side cameras) are found by a second top-hat after a grey
closing that fills the mesh cords, in the large dense region the density test drops.

Near lines (a phone 1-3 m from a line sees it 15-30 px wide) are wider than the top-hat square
and dense: a second top-hat three times wider finds them, and the density test keeps dense pixels
in a window of one orientation and a neutral colour (not a mesh, fence or foliage). Both count
only as straight bands whose width, measured from their own pixels, follows a steady trend; of
each band its centre strip becomes line pixels.

Lines: probabilistic Hough segments on the cleaned mask are grouped into lines (same direction,
collinear within a few pixels) and each line is refitted by weighted total least squares to the
line pixels in a band around it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = [
    "LineEvidence",
    "ImageLine",
    "whiteness",
    "smoothed_whiteness",
    "line_response",
    "detect_lines",
    "detect_lines_through_net",
]


@dataclass(frozen=True)
class ImageLine:
    """A straight line in the image, with the extent and amount of its support.

    Attributes:
        coeffs: (3,) ``(a, b, c)`` with ``a*x + b*y + c = 0`` and ``a^2 + b^2 = 1`` (pixels).
        p0, p1: (2,) ends of the supporting pixels along the line.
        support: Number of line pixels within the band.
    """

    coeffs: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    support: int

    @property
    def length(self) -> float:
        """Length of the supported part in pixels."""
        return float(np.linalg.norm(self.p1 - self.p0))

    @property
    def direction(self) -> np.ndarray:
        """(2,) unit direction."""
        return np.array([-self.coeffs[1], self.coeffs[0]])

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) of points (N, 2) to the line."""
        return points @ self.coeffs[:2] + self.coeffs[2]

    def to_dict(self) -> dict:
        return {
            "type": "caltennis.image_line",
            "coeffs": self.coeffs.tolist(),
            "p0": self.p0.tolist(),
            "p1": self.p1.tolist(),
            "support": self.support,
        }


@dataclass(frozen=True)
class LineEvidence:
    """Everything the matcher and solver need from one (background) image.

    Attributes:
        mask: (H, W) bool, line pixels.
        points: (N, 2) float, (x, y) of the line pixels.
        weights: (N,) float, top-hat strength of each pixel relative to the median line pixel's.
        lines: Detected straight lines, strongest first.
        threshold: The median of the (local) top-hat threshold used (grey levels).
        width, height: Image size.
    """

    mask: np.ndarray
    points: np.ndarray
    weights: np.ndarray
    lines: tuple[ImageLine, ...]
    threshold: float
    width: int
    height: int

    def distance_map(self) -> np.ndarray:
        """(H, W) float32: distance (px) of each pixel to the nearest line pixel (computed once)."""
        import cv2

        cached = self.__dict__.get("_dt")
        if cached is None:
            cached = cv2.distanceTransform((~self.mask).astype(np.uint8), cv2.DIST_L2, 3)
            object.__setattr__(self, "_dt", cached)
        return cached

    def support_map(self, radius_px: float) -> np.ndarray:
        """(H, W) float32: +1 within ``radius_px`` of a line pixel, -0.5 elsewhere (hypothesis score)."""
        return np.where(self.distance_map() <= radius_px, 1.0, -0.5).astype(np.float32)


def whiteness(image: np.ndarray) -> np.ndarray:
    """Per-pixel minimum over the colour channels, float32 (H, W). Greyscale input is returned as is."""
    img = np.asarray(image)
    if img.ndim == 2:
        return img.astype(np.float32)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ValueError(f"image must be (H, W), (H, W, 3) or (H, W, 4), got {img.shape}")
    # np.minimum over the three planes: ~25x faster than .min(axis=2) on a 1080p frame (9.8 vs 237 ms).
    return np.minimum(np.minimum(img[..., 0], img[..., 1]), img[..., 2]).astype(np.float32)


def _odd(x: float) -> int:
    k = max(3, int(round(x)))
    return k if k % 2 else k + 1


def smoothed_whiteness(image: np.ndarray) -> np.ndarray:
    """:func:`whiteness` after a 3x3 Gaussian (sigma 0.7): what the top-hats are taken of."""
    import cv2

    return cv2.GaussianBlur(whiteness(image), (3, 3), 0.7)


def _top_hat(w: np.ndarray, kernel_px: int | None) -> tuple[np.ndarray, np.ndarray]:
    """White top-hat of ``w`` with a square ``kernel_px`` wide (default width / 80), and the opening."""
    import cv2

    k = _odd(kernel_px if kernel_px is not None else w.shape[1] / 80)
    opened = cv2.morphologyEx(w, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)))
    return w - opened, opened


def line_response(image: np.ndarray, kernel_px: int | None = None) -> np.ndarray:
    """White top-hat of the whiteness image (H, W) float32: bright structures thinner than ``kernel_px``."""
    return _top_hat(smoothed_whiteness(image), kernel_px)[0]


def _local_threshold(resp: np.ndarray, min_level: float, factor: float) -> np.ndarray:
    """Per-pixel threshold: ``factor`` x the local mean top-hat (window width / 12, lines clipped out).

    Flat court surface has a low mean top-hat, so faint far lines pass there; trees, fences and
    the net mesh have a high one, so their clutter does not.
    """
    import cv2

    H, W = resp.shape
    med = float(np.median(resp[::4, ::4]))
    cap = np.minimum(resp, 3.0 * med + 1.0)
    k = _odd(W / 12)
    local = cv2.blur(cap, (k, k))
    return np.maximum(min_level, factor * local).astype(np.float32)


def detect_lines(
    image: np.ndarray,
    *,
    min_level: float = 6.0,
    kernel_px: int | None = None,
    max_lines: int = 60,
    max_texture: float | None = None,
    noise_factor: float = 4.0,
    max_density: float | None = 0.3,
    mesh_close_px: int | None | str = None,
) -> LineEvidence:
    """Line pixels and straight lines of an RGB image (H, W, 3) uint8 (the median background).

    Args:
        image: The image.
        min_level: Lowest top-hat threshold (grey levels), whatever the noise.
        noise_factor: The threshold is this times the local mean top-hat (see :func:`_local_threshold`).
        max_density: Drop line pixels where more than this share of a window (width / 40) is
            line pixels (the net mesh, foliage), except straight bands of steady width in a window
            of one orientation, neutral in colour (a near line: see :func:`_painted_bands`);
            None: keep all.
        kernel_px: Top-hat square side (default: width / 80, about 2.5x the widest line).
        max_lines: Keep at most this many lines (strongest first).
        mesh_close_px: Grey-closing square (px) that fills the net's mesh threads, for a second
            top-hat in the region the density test drops (far lines seen through the net); "auto":
            width / 384 (5 px at 1920), odd, at least 3; None (default): off. Calibration uses it
            (see ``calibrate_image``), and the plain detection only if that fails.
        max_texture: If given, drop line pixels where the line-free background's local standard
            deviation (grey levels, window width / 40) exceeds it (trees, fences). Off by default:
            it also removes lines on the court's own edge against the surround.
    """
    plain, through_net = _detection(
        image,
        min_level=min_level,
        kernel_px=kernel_px,
        max_lines=max_lines,
        max_texture=max_texture,
        noise_factor=noise_factor,
        max_density=max_density,
    )
    return plain() if mesh_close_px is None else through_net(mesh_close_px)


def detect_lines_through_net(image: np.ndarray, **kwargs) -> tuple[LineEvidence, Callable[[], LineEvidence]]:
    """The line evidence with the lines seen through the net mesh (``detect_lines(image,
    mesh_close_px="auto")``), and a function giving the plain :func:`detect_lines` evidence on
    demand, sharing the work both need (the same results as two calls).

    ``kwargs`` are :func:`detect_lines`'s, without ``mesh_close_px``.
    """
    plain, through_net = _detection(image, **kwargs)
    return through_net("auto"), plain


def _detection(
    image: np.ndarray,
    *,
    min_level: float = 6.0,
    kernel_px: int | None = None,
    max_lines: int = 60,
    max_texture: float | None = None,
    noise_factor: float = 4.0,
    max_density: float | None = 0.3,
):
    """(plain(), through_net(mesh_close_px)): the two detections of :func:`detect_lines`, computed
    lazily, the top-hat, its threshold and the density test shared."""
    W = image.shape[1]
    w0 = smoothed_whiteness(image)
    resp, opened = _top_hat(w0, kernel_px)
    thr_map = _local_threshold(resp, min_level, noise_factor)
    mask0 = resp > thr_map
    k = _odd(W / 40)  # window of the density and texture tests
    dense = _DenseTest(image, w0, resp, mask0, k, max_density) if max_density is not None else None
    if dense is not None:
        mask0 = (mask0 & ~dense.dense) | dense.kept
    # Lines wider than the top-hat square (a phone 1-3 m from a line: 15-30 px at 1080p) vanish
    # in its opening. A second top-hat WIDE_FACTOR times wider finds them; its pixels count only
    # as painted bands of steady width between about the first square's third and the second's half.
    thin = (resp > thr_map) | (dense.mesh if dense is not None else False)
    wide = _wide_lines(w0, image, thin, thr_map, kernel_px, W)
    if wide is not None:
        wide_mask, wide_resp = wide
        mask0 |= wide_mask
        resp = np.where(wide_mask, np.maximum(resp, wide_resp), resp)

    def finish(mask: np.ndarray, resp_m: np.ndarray) -> LineEvidence:
        if max_texture is not None:
            mask &= _texture(opened, k) < max_texture
        return _evidence(mask, resp_m, float(np.median(thr_map)), max_lines)

    def through_net(mesh_close_px) -> LineEvidence:
        if dense is None:
            return finish(mask0.copy(), resp)
        mask2, resp2 = dense.through_net(mesh_close_px, kernel_px, thr_map, min_level, noise_factor)
        if mask2 is None:
            return finish(mask0.copy(), resp)
        return finish(mask0 | mask2, np.where(mask2, resp2, resp))

    return (lambda: finish(mask0.copy(), resp)), through_net


class _DenseTest:
    """The density test of :func:`detect_lines` and what it keeps, with the mesh measures it shares.

    Dense clutter (the net mesh, foliage, chain-link) lights a large share of a window (``k`` px);
    painted lines, even where they cross, only a thin strip of it: line pixels in windows more
    than ``max_density`` full are ``dense`` and dropped. But a near court line, or two crossing,
    lights a dense window too. What tells a net, a fence or foliage apart is texture: no single
    orientation in the window, and no paint colour. Dense pixels in an oriented window, neutral in
    colour, forming a straight band of steady width (measured from its own pixels) are ``kept``.
    The net itself (its tape and band are straight white bands too) is where closing the mesh
    cords lifts many pixels (``mesh``, see :meth:`through_net`): nothing is kept there.
    """

    def __init__(self, image, w0, resp, mask0, k, max_density):
        import cv2

        W = image.shape[1]
        self.w0, self.k, self.max_density = w0, k, max_density
        self.dense = cv2.blur(mask0.astype(np.float32), (k, k)) >= max_density
        self.closed = _mesh_closing(w0, _odd(W / 384))
        self.mesh = _mesh_lift(w0, self.closed, k) >= 0.25
        coherence, angle = _orientation(resp, k)
        cand = mask0 & self.dense & ~self.mesh & _neutral(image) & (coherence >= MIN_COHERENCE)
        self.kept = _painted_bands(cand, angle, W, stack_px=k)

    def through_net(self, mesh_close_px, kernel_px, thr_map, min_level, noise_factor):
        """(mask, response) of the far lines seen *through the net*, or (None, None).

        The dark mesh cords cut the grass into small bright cells that all pass the top-hat, so the
        whole net region is dense and dropped. A grey closing thinner than a mesh cell fills the
        cords (white paint stays). The mesh is where that closing lifts many pixels (>= 25 % of a
        window by > 4 grey levels); dense grass texture, fences and line junctions are barely
        changed by it. There, and only in dense regions of at least 1 % of the image, the top-hat
        of the closed image is thresholded again, no lower than the first pass, with the same
        density test. ``mesh_close_px`` "auto": width / 384 (5 px at 1920: fills dark cords up to
        4 px wide).
        """
        import cv2

        H, W = self.w0.shape
        if mesh_close_px == "auto":
            mesh_close_px = _odd(W / 384)
        if not mesh_close_px or not self.dense.any():
            return None, None
        wc = self.closed if mesh_close_px == _odd(W / 384) else _mesh_closing(self.w0, mesh_close_px)
        dense = self.dense & (_mesh_lift(self.w0, wc, self.k) >= 0.25)
        _, lab_d, st_d, _ = cv2.connectedComponentsWithStats(dense.astype(np.uint8), connectivity=8)
        large = st_d[:, cv2.CC_STAT_AREA] >= 0.01 * W * H
        large[0] = False
        dense = large[lab_d]
        if not dense.any():
            return None, None
        resp2 = _top_hat(wc, kernel_px)[0]
        thr2 = np.maximum(thr_map, _local_threshold(resp2, min_level, noise_factor))
        mask2 = dense & (resp2 > thr2)
        mask2 &= cv2.blur(mask2.astype(np.float32), (self.k, self.k)) < self.max_density
        return mask2, resp2


def _texture(opened: np.ndarray, k: int) -> np.ndarray:
    """(H, W) local standard deviation (grey levels, k x k window) of the line-free background."""
    import cv2

    m1 = cv2.blur(opened, (k, k))
    m2 = cv2.blur(opened * opened, (k, k))
    return np.sqrt(np.maximum(m2 - m1 * m1, 0.0))


def _evidence(mask: np.ndarray, resp: np.ndarray, threshold: float, max_lines: int) -> LineEvidence:
    """The line evidence of a line-pixel mask: specks dropped, pixels weighted, lines fitted."""
    import cv2

    H, W = mask.shape
    # Drop specks: components too small to be a piece of line.
    _, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    big = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]) >= max(8, W // 120)
    big[0] = False
    mask = big[lab]
    ys, xs = np.nonzero(mask)
    points = np.stack([xs, ys], axis=1).astype(np.float64)
    # Weights proportional to the top-hat response: weighted fits then centre on the ridge with
    # sub-pixel precision even where a thin far line lights a single pixel row.
    r = resp[ys, xs].astype(np.float64)
    weights = np.clip(r / max(float(np.median(r)) if len(r) else 1.0, 1e-6), 0.05, 3.0)
    lines = _fit_lines(mask, points, weights, W, H, 5 * max_lines)[:max_lines]
    return LineEvidence(
        mask=mask, points=points, weights=weights, lines=tuple(lines), threshold=threshold, width=W, height=H
    )


#: Smallest orientation coherence (0: no direction, 1: one direction) of a window whose dense
#: line pixels may still be paint (see :func:`_orientation`).
MIN_COHERENCE = 0.5
#: Smallest min/max ratio over R, G, B of a painted-line pixel (white paint is neutral).
MIN_NEUTRAL = 0.72
#: Largest RMS deviation of a painted band's width from its trend along it, over the mean width.
MAX_WIDTH_VARIATION = 0.15
#: The wide top-hat's square is this many times the first one's.
WIDE_FACTOR = 3


def _neutral(image: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels of a neutral colour (min over R, G, B >= MIN_NEUTRAL x max), as white paint is."""
    img = np.asarray(image)
    if img.ndim == 2:
        return np.ones(img.shape, bool)
    mx = np.maximum(np.maximum(img[..., 0], img[..., 1]), img[..., 2]).astype(np.float32)
    mn = np.minimum(np.minimum(img[..., 0], img[..., 1]), img[..., 2]).astype(np.float32)
    return mn >= MIN_NEUTRAL * np.maximum(mx, 1.0)


def _orientation(resp: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(coherence, angle), (H, W) float32 each, of the top-hat response over a k x k window.

    From the structure tensor of the response's gradient: the coherence is 1 where every edge in
    the window runs one way (one straight line, however wide), near 0 for a mesh, a chain-link
    fence or foliage; the angle (radians, -pi/2..pi/2) is the dominant gradient direction.
    """
    import cv2

    r = np.minimum(resp, float(np.percentile(resp[::4, ::4], 99)) + 1.0)
    gx = cv2.Sobel(r, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(r, cv2.CV_32F, 0, 1, ksize=3)
    jxx, jyy, jxy = (cv2.blur(g, (k, k)) for g in (gx * gx, gy * gy, gx * gy))
    coherence = np.sqrt((jxx - jyy) ** 2 + 4 * jxy**2) / (jxx + jyy + 1e-6)
    return coherence, 0.5 * np.arctan2(2 * jxy, jxx - jyy)


def _band_width(xs: np.ndarray, ys: np.ndarray) -> tuple[float, float, float]:
    """(length, width, width variation) of a pixel set taken as one straight band.

    The axis from the second moments; the width in each of six stretches of the length is its
    pixel count over the stretch's length. Perspective makes a line's width change steadily along
    it, so the variation is the RMS deviation of those widths from a straight-line trend, over
    their mean (inf if the widths span more than a factor 4 or a stretch is empty).
    """
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    d = pts - pts.mean(0)
    evecs = np.linalg.eigh(d.T @ d / len(d))[1]
    s = d @ evecs[:, 1]
    length = float(s.max() - s.min()) + 1.0
    q = np.minimum(((s - s.min()) / length * 6).astype(int), 5)
    widths = np.bincount(q, minlength=6) / (length / 6)
    mean = float(widths.mean())
    if widths.min() <= 0 or widths.max() > 4 * widths.min():
        return length, mean, np.inf
    t = np.arange(6.0)
    resid = widths - np.polyval(np.polyfit(t, widths, 1), t)
    return length, mean, float(np.sqrt(np.mean(resid**2)) / mean)


#: Orientation classes :func:`_painted_bands` splits the candidates into (two staggered sets).
_N_ORIENTATIONS = 6


def _painted_bands(
    cand: np.ndarray,
    angle: np.ndarray,
    W: int,
    min_width: float = 0.0,
    max_width: float | None = None,
    stack_px: float | None = None,
) -> np.ndarray:
    """(H, W) bool: the pixels of ``cand`` that form straight bands of steady width.

    The candidates are split by their local orientation ``angle`` (so that lines meeting at a
    corner or a T come apart) into _N_ORIENTATIONS classes, twice with the classes staggered by
    half a class; a connected part of one class is a painted line if its width (from its own
    pixels, :func:`_band_width`) follows a steady trend along it (MAX_WIDTH_VARIATION) and is at
    most a sixth of its length (and within the bounds given); shadow gaps, wedges and blobs are not.
    With ``stack_px``, bands with another band parallel to them closer than that alongside are
    dropped, both (see :func:`_drop_stacked`).
    """
    import cv2

    out = np.zeros(cand.shape, bool)
    ys, xs = np.nonzero(cand)
    if not len(xs):
        return out
    bands = []  # (pixel xs, pixel ys, centre mask) of each accepted band
    min_len = max(12, W / 50)
    step = np.pi / _N_ORIENTATIONS
    a_pts = angle[ys, xs] + np.pi / 2
    for offset in (0.0, 0.5 * step):
        cls = np.floor((a_pts + offset) / step).astype(np.int32) % _N_ORIENTATIONS
        for c in range(_N_ORIENTATIONS):
            sel = cls == c
            if sel.sum() < 20:
                continue
            cy, cx = ys[sel], xs[sel]
            y0, x0 = cy.min(), cx.min()
            sub = np.zeros((cy.max() - y0 + 1, cx.max() - x0 + 1), np.uint8)  # the class's bounding box
            sub[cy - y0, cx - x0] = 1
            _, lab, stats, _ = cv2.connectedComponentsWithStats(sub, connectivity=8)
            ids = lab[cy - y0, cx - x0]
            big = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]) >= min_len
            big &= stats[:, cv2.CC_STAT_AREA] >= 20
            big[0] = False
            order = np.argsort(ids, kind="stable")
            ids_s = ids[order]
            starts = np.flatnonzero(np.r_[True, ids_s[1:] != ids_s[:-1]])
            ends = np.r_[starts[1:], len(ids_s)]
            for a, e in zip(starts, ends):
                if not big[ids_s[a]]:
                    continue
                members = order[a:e]
                length, width, var = _band_width(cx[members], cy[members])
                if (
                    length >= min_len
                    and width * 6 <= length
                    and var <= MAX_WIDTH_VARIATION
                    and width >= min_width
                    and (max_width is None or width <= max_width)
                ):
                    centre, bend = _centre_strip(cx[members], cy[members])
                    if bend <= max(1.0, 0.1 * width):  # straight: its middle bends <= 1 px or width / 10
                        bands.append((cx[members], cy[members], centre))
    if stack_px is not None:
        bands = _drop_stacked(bands, cand.shape, stack_px)
    for bx, by, centre in bands:
        out[by[centre], bx[centre]] = True
    return out


#: Largest angle (radians) between two bands that :func:`_drop_stacked` takes as parallel.
_STACK_ANGLE = np.radians(8.0)


def _drop_stacked(bands: list, shape: tuple, stack_px: float) -> list:
    """The bands without those that run alongside a parallel band closer than ``stack_px``.

    Two court lines are parallel only 1.37 m apart or more on the ground, and a line near
    enough to be dense in a window is never within one window of a parallel one; a stack of
    parallel bands inside one window is a structure: the net's tape over the court lines seen
    through the net (a synthetic end view), a fence's rails, stand rows. The two staggered
    orientation passes find most bands twice: bands sharing half their pixels are one band.
    """
    W = shape[1]
    axes = []
    for bx, by, _ in bands:
        pts = np.stack([bx, by], 1).astype(np.float64)
        m = pts.mean(0)
        u = np.linalg.eigh((pts - m).T @ (pts - m))[1][:, 1]
        axes.append((m, u, {int(v) for v in (by.astype(np.int64) * W + bx)}))
    stacked = [False] * len(bands)
    for i in range(len(bands)):
        for j in range(i + 1, len(bands)):
            (mi, ui, si), (_mj, uj, sj) = axes[i], axes[j]
            if abs(float(ui @ uj)) < np.cos(_STACK_ANGLE):
                continue
            if len(si & sj) >= 0.5 * min(len(si), len(sj)):
                continue  # the same band from the other orientation pass
            # the part of j alongside i: its pixels within i's extent along i's axis
            pi = np.stack([bands[i][0], bands[i][1]], 1) - mi
            pj = np.stack([bands[j][0], bands[j][1]], 1) - mi
            s_i, s_j = pi @ ui, pj @ ui
            along = (s_j >= s_i.min()) & (s_j <= s_i.max())
            if along.sum() < 0.25 * min(len(s_i), len(s_j)):
                continue
            n = np.array([-ui[1], ui[0]])
            gap = abs(float(np.median(pj[along] @ n)) - float(np.median(pi @ n)))
            if gap < stack_px:
                stacked[i] = stacked[j] = True
    return [b for b, st in zip(bands, stacked) if not st]


def _centre_strip(xs: np.ndarray, ys: np.ndarray, half_px: float = 1.0) -> tuple[np.ndarray, float]:
    """((N,) bool, bend px): the pixels of a band within ``half_px`` of its centre line, and how much
    that centre line bends (RMS distance of the stretch centres from their straight-line fit).

    The centre is the mean across-band position in each 4 px stretch along it: a wide line's pixels
    become a thin ridge at its middle, as the thin lines' are, for the line fits and the support maps.
    A skyline or a hill's edge is a band of steady width too, but not a straight one.
    """
    pts = np.stack([xs, ys], axis=1).astype(np.float64)
    d = pts - pts.mean(0)
    evecs = np.linalg.eigh(d.T @ d)[1]
    s, t = d @ evecs[:, 1], d @ evecs[:, 0]
    b = ((s - s.min()) // 4).astype(int)
    n = np.bincount(b)
    mid = np.bincount(b, weights=t) / np.maximum(n, 1)
    used = np.flatnonzero(n > 0)
    bend = 0.0
    if len(used) >= 3:
        fit = np.polyval(np.polyfit(used.astype(float), mid[used], 1), used.astype(float))
        bend = float(np.sqrt(np.mean((mid[used] - fit) ** 2)))
    return np.abs(t - mid[b]) <= half_px, bend


def _wide_lines(
    w0: np.ndarray, image: np.ndarray, thin: np.ndarray, thr_map: np.ndarray, kernel_px: int | None, W: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """(mask, response) of the lines too wide for the first top-hat, or None if there are none.

    The second top-hat is taken at half resolution (a square WIDE_FACTOR x the first one's side
    at full resolution) and brought back; its pixels not already thin-line pixels that are neutral
    in colour count only as straight bands of steady width (:func:`_painted_bands`) between a third
    of the first square and half the second.
    """
    import cv2

    k0 = _odd(kernel_px if kernel_px is not None else W / 80)
    H = w0.shape[0]
    half = cv2.resize(w0, (max(1, W // 2), max(1, H // 2)), interpolation=cv2.INTER_AREA)
    resp_h = _top_hat(half, _odd(WIDE_FACTOR * k0 / 2))[0]
    resp_w = cv2.resize(resp_h, (W, H), interpolation=cv2.INTER_LINEAR)
    cand = (resp_w > thr_map) & ~thin & _neutral(image)
    if not cand.any():
        return None
    angle = _orientation(resp_w, _odd(WIDE_FACTOR * k0))[1]
    mask = _painted_bands(cand, angle, W, min_width=k0 / 3, max_width=WIDE_FACTOR * k0 / 2)
    if not mask.any():
        return None
    return mask, resp_w


def _mesh_closing(w0: np.ndarray, size: int) -> np.ndarray:
    """Grey closing of the whiteness with a ``size`` square: fills the dark cords of a net mesh."""
    import cv2

    return cv2.morphologyEx(w0, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_RECT, (size, size)))


def _mesh_lift(w0: np.ndarray, closed: np.ndarray, k: int) -> np.ndarray:
    """Share of each k x k window that the mesh closing lifts by more than 4 grey levels."""
    import cv2

    return cv2.blur(((closed - w0) > 4.0).astype(np.float32), (k, k))


def _tls_fit(pts: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted total-least-squares line (a, b, c), a^2 + b^2 = 1, through points (N, 2)."""
    m = (pts * w[:, None]).sum(0) / w.sum()
    d = pts - m
    cov = (d * w[:, None]).T @ d
    evals, evecs = np.linalg.eigh(cov)
    n = evecs[:, 0]
    return np.array([n[0], n[1], -n @ m])


def _runs(occ: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [a, e) of the True runs of a 1D boolean array."""
    d = np.diff(np.concatenate([[0], occ.astype(np.int8), [0]]))
    return list(zip(np.nonzero(d == 1)[0].tolist(), np.nonzero(d == -1)[0].tolist()))


def _ridge_extent(sd: np.ndarray, band: float) -> tuple[float, float]:
    """The across-line extent of a painted line: the run of occupied 1-px bins around 0.

    Thick (near) lines are wider than the fitting band; taking all of their pixels keeps the fit
    centred and stops a second, parallel copy from being fitted to the leftovers.
    """
    lim = int(np.ceil(3 * band))
    if len(sd) == 0:
        return -band, band
    hist = np.bincount(np.clip(np.round(sd).astype(int) + lim, 0, 2 * lim), minlength=2 * lim + 1)
    floor = max(2, 0.05 * hist[lim - 1 : lim + 2].max())
    lo = hi = lim
    while lo > 0 and hist[lo - 1] >= floor:
        lo -= 1
    while hi < 2 * lim and hist[hi + 1] >= floor:
        hi += 1
    return max(-3 * band, min(-band, lo - lim - 0.5)), min(3 * band, max(band, hi - lim + 0.5))


#: How far (px, anywhere in the image) a line's refit may move from the reference line of the
#: pixel neighbourhood ``_fit_lines`` works on before the neighbourhood is re-centred.
_REFIT_SLACK_PX = 40.0


def _hough_candidates(
    mask: np.ndarray, points: np.ndarray, W: int, H: int
) -> list[tuple[int, np.ndarray, tuple[float, float]]]:
    """Candidate lines, most supported first: (pixels within the band, reference line (a, b, c), span).

    Probabilistic Hough segments on the mask, grouped into lines (the same direction within 2
    degrees, both ends within a few pixels of the group's first, longest segment). The span is the
    stretch along the line that the group's segments cover plus 10 % of the image diagonal: a refit
    may not wander to a collinear piece elsewhere (a fence post).
    """
    import cv2

    diag = float(np.hypot(W, H))
    segs = cv2.HoughLinesP(
        mask.astype(np.uint8) * 255,
        1,
        np.pi / 720,
        threshold=max(15, W // 60),
        minLineLength=max(12, W // 50),
        maxLineGap=max(3, W // 200),
    )
    if segs is None:
        return []
    segs = segs.reshape(-1, 4).astype(np.float64)
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    tol = max(2.0, W / 500)
    clusters: list[list[int]] = []
    reps: list[np.ndarray] = []
    for i in np.argsort(-lengths):
        x0, y0, x1, y1 = segs[i]
        d = np.array([x1 - x0, y1 - y0]) / max(lengths[i], 1e-9)
        for ci, rep in enumerate(reps):
            dev = abs(rep[0] * d[0] + rep[1] * d[1])  # sin of the angle between the directions
            if dev > 0.035:
                continue
            if abs(rep[0] * x0 + rep[1] * y0 + rep[2]) < tol and abs(rep[0] * x1 + rep[1] * y1 + rep[2]) < tol:
                clusters[ci].append(i)
                break
        else:
            n = np.array([-d[1], d[0]])
            reps.append(np.array([n[0], n[1], -(n[0] * x0 + n[1] * y0)]))
            clusters.append([i])
    band = max(2.0, W / 480)
    cand = []
    for rep, members in zip(reps, clusters):
        dist = np.abs(points @ rep[:2] + rep[2])
        d = np.array([-rep[1], rep[0]])
        se = np.concatenate([segs[members][:, :2] @ d, segs[members][:, 2:] @ d])
        span = (se.min() - 0.1 * diag, se.max() + 0.1 * diag)
        cand.append((int((dist < band).sum()), rep, span))
    cand.sort(key=lambda c: -c[0])
    return cand


def _longest_run(s: np.ndarray, W: int, diag: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(order, keep): the pixels, sorted along the line by ``order``, of the longest run of support.

    1D occupancy of the positions ``s`` along the line in small bins; islands shorter than 4 bins
    (where another line crosses the extension of this one) are dropped, gaps of up to 2.5 % of the
    image diagonal bridged, and the run with the most pixels kept. None if there is no island.
    """
    order_s = np.argsort(s)
    ss = s[order_s]
    binw = max(3.0, W / 320)
    b = np.floor((ss - ss[0]) / binw).astype(int)
    occ = np.zeros(b[-1] + 1, bool)
    occ[b] = True
    islands = [(a, e) for a, e in _runs(occ) if e - a >= 4]
    if not islands:
        return None
    merged = [list(islands[0])]
    for a, e in islands[1:]:
        if (a - merged[-1][1]) * binw <= 0.025 * diag:
            merged[-1][1] = e
        else:
            merged.append([a, e])
    counts = [int(((b >= a) & (b < e)).sum()) for a, e in merged]
    a, e = merged[int(np.argmax(counts))]
    return order_s, (b >= a) & (b < e)


class _Neighbourhood:
    """The line pixels near a candidate (within ``reach`` of a reference line), re-centred on demand.

    While a refit stays within _REFIT_SLACK_PX of the reference anywhere in the image, no pixel
    outside them can come within 3 bands of it (a line's distance to a pixel changes by at most its
    largest change at an image corner); when it moves further, the neighbourhood is re-centred on
    it. The same lines as fitting against every pixel, several times faster.
    """

    def __init__(self, points, weights, rep, span, reach, W, H):
        self.points, self.weights, self.rep, self.span, self.reach = points, weights, rep, span, reach
        self.corners = np.array([[0.0, 0.0], [W, 0.0], [0.0, H], [W, H]])
        self.ref = None

    def around(self, coeffs: np.ndarray) -> None:
        aligned = coeffs if coeffs[:2] @ self.rep[:2] >= 0 else -coeffs  # the same line, normal as rep's
        if self.ref is not None:
            moved = np.abs(self.corners @ (aligned[:2] - self.ref[:2]) + (aligned[2] - self.ref[2])).max()
            if moved <= _REFIT_SLACK_PX:
                return
        self.ref = aligned
        self.sub = np.nonzero(np.abs(self.points @ aligned[:2] + aligned[2]) < self.reach)[0]
        self.pts, self.w = self.points[self.sub], self.weights[self.sub]
        along = self.pts @ np.array([-self.rep[1], self.rep[0]])
        self.in_span = (along >= self.span[0]) & (along <= self.span[1])


def _refit_piece(nb: _Neighbourhood, claimed: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray] | None:
    """(coeffs, selection in nb's pixels): three refits of the candidate to its unclaimed pixels in its ridge."""
    coeffs, sel = nb.rep, None
    for _ in range(3):
        nb.around(coeffs)
        sd = nb.pts @ coeffs[:2] + coeffs[2]
        near = (np.abs(sd) < 3 * band) & ~claimed[nb.sub] & nb.in_span
        lo_w, hi_w = _ridge_extent(sd[near], band)
        sel = near & (sd >= lo_w) & (sd <= hi_w)
        if sel.sum() < 10:
            return None
        coeffs = _tls_fit(nb.pts[sel], nb.w[sel])
    return coeffs, sel


def _fit_lines(
    mask: np.ndarray, points: np.ndarray, weights: np.ndarray, W: int, H: int, max_lines: int
) -> list[ImageLine]:
    """Straight lines of the line pixels, most supported first (at most ``max_lines``).

    Sequential fitting: the strongest candidate (:func:`_hough_candidates`) claims its pixels, the
    next ones are refitted on what is left, so one painted line gives one image line (not several
    drifting copies). A candidate may hold several collinear pieces (a line and a post): up to
    three are taken from it, each the longest run of its support (:func:`_longest_run`).
    """
    if len(points) < 10:
        return []
    diag = float(np.hypot(W, H))
    band = max(2.0, W / 480)
    min_len = max(12, W / 50)
    claimed = np.zeros(len(points), bool)
    lines: list[ImageLine] = []
    for _, rep, span in _hough_candidates(mask, points, W, H):
        nb = _Neighbourhood(points, weights, rep, span, 3 * band + _REFIT_SLACK_PX, W, H)
        for _attempt in range(3):
            piece = _refit_piece(nb, claimed, band)
            if piece is None:
                break
            coeffs, sel = piece
            dirn = np.array([-coeffs[1], coeffs[0]])
            run = _longest_run(nb.pts[sel] @ dirn, W, diag)
            if run is None:
                break
            order_s, keep = run
            ss = (nb.pts[sel] @ dirn)[order_s][keep]
            count = int(keep.sum())
            if ss[-1] - ss[0] < min_len or count < max(10, 0.4 * (ss[-1] - ss[0])):
                break
            run_idx = nb.sub[np.nonzero(sel)[0][order_s[keep]]]
            coeffs = _tls_fit(points[run_idx], weights[run_idx])
            claimed[run_idx] = True
            # The ends along the *refitted* line (its normal may have flipped sign in the refit).
            foot = -coeffs[2] * coeffs[:2]
            dirn = np.array([-coeffs[1], coeffs[0]])
            s_run = points[run_idx] @ dirn
            lo, hi = float(s_run.min()), float(s_run.max())
            lines.append(ImageLine(coeffs=coeffs, p0=foot + lo * dirn, p1=foot + hi * dirn, support=count))
            if len(lines) >= max_lines:
                return sorted(lines, key=lambda ln: -ln.support)
    return sorted(lines, key=lambda ln: -ln.support)
