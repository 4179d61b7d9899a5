"""The static part of a synthetic camera's image: court, lines, net, fence, trees and sky.

Rendered once per camera by casting one ray per pixel (vectorised numpy, in row chunks) against
the ground plane, the net plane and posts, and the fence box around the court:

* **Ground**: surface colour (hard: blue court inside the doubles lines, green run-off; clay:
  orange with grain and brushed streaks; grass: green with mowing stripes) with multi-scale
  value-noise texture and wear behind the baselines. Court lines come from
  :data:`caltennis_data.geometry.court.COURT` (centrelines and widths, ITF geometry) and are
  anti-aliased with 6x20 tent-weighted samples over +-1 px of every pixel whose footprint is near a line.
* **Net**: vertical plane ``Y = 0`` between the posts, top following
  :meth:`~caltennis_data.geometry.court.CourtModel.net_polyline`; 4.5 cm mesh of 3 mm cords,
  6 cm white tape, white centre strap, dark posts. Kept as its own layer (colour, coverage,
  camera depth) so players behind it are drawn *under* it.
* **Surroundings**: a 3.6 m fence around the court (dark windscreen to 2.4 m, chain-link above),
  then a tree line and a sky gradient with clouds, all continuous in azimuth.
* **Lighting and optics**: a slow brightness gradient across the court, lens vignetting and a
  Gaussian point-spread function (sigma :data:`PSF_SIGMA_PX`).

Everything is float32 RGB in 0-255.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caltennis_data.geometry.camera import Camera
from caltennis_data.geometry.court import COURT, ITF, CourtModel

__all__ = ["SURFACES", "Background", "render_background", "FENCE_HALF_X", "FENCE_HALF_Y", "FENCE_HEIGHT"]

SURFACES = ("hard", "clay", "grass")
FENCE_HALF_X, FENCE_HALF_Y, FENCE_HEIGHT = 17.0, 21.5, 3.6
_WINDSCREEN_TOP = 2.4
_MESH_PITCH, _MESH_CORD = 0.045, 0.003
_TAPE = 0.06
_POST_RADIUS = 0.045
_SS = 4  # supersampling factor per axis (net)
PSF_SIGMA_PX = 0.5  # Gaussian lens blur of the static layers, pixels
_SSX, _SSY = 6, 20  # samples per pixel of court lines (far lines are thin *vertically*) ...


def _tent_samples(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """... spread over [-1, 1] px with tent weights: the pixel aperture convolved with a 1-px
    optical blur. Unlike a box filter, a tent filter keeps the intensity centroid of a line
    thinner than a pixel at its true sub-pixel position (no "pixel locking")."""
    ox = -1 + (2 * np.arange(nx) + 1) / nx
    oy = -1 + (2 * np.arange(ny) + 1) / ny
    su, sv = np.tile(ox, ny), np.repeat(oy, nx)
    w = (1 - np.abs(su)) * (1 - np.abs(sv))
    return su, sv, w / w.sum()


_TENT = _tent_samples(_SSX, _SSY)

_PALETTE = {
    "hard": {"court": (38, 92, 152), "runoff": (52, 108, 78), "line": (236, 238, 236)},
    "clay": {"court": (178, 84, 52), "runoff": (172, 82, 52), "line": (232, 226, 214)},
    "grass": {"court": (74, 138, 62), "runoff": (70, 130, 60), "line": (238, 240, 234)},
}


@dataclass(frozen=True)
class Background:
    """Static layers of one camera.

    Attributes:
        ground: (H, W, 3) float32 image without the net (ground, lines, fence, sky).
        net_rgb: (H, W, 3) float32 colour of the net layer.
        net_alpha: (H, W) float32 coverage of the net layer (0 where no net).
        net_depth: (H, W) float32 camera-frame depth of the net layer (inf where none).
        ground_mask: (H, W) bool, pixels whose first surface is the ground.
    """

    ground: np.ndarray
    net_rgb: np.ndarray
    net_alpha: np.ndarray
    net_depth: np.ndarray
    ground_mask: np.ndarray

    def composite(self) -> np.ndarray:
        """(H, W, 3) float32: the net over the ground, the picture with no players."""
        a = self.net_alpha[..., None]
        return self.ground * (1 - a) + self.net_rgb * a


class _Noise2D:
    """Bilinear value noise on a square grid covering [-extent, extent] metres."""

    def __init__(self, rng: np.random.Generator, cell: float, extent: float = 45.0):
        self.cell = cell
        self.extent = extent
        n = int(np.ceil(2 * extent / cell)) + 2
        self.grid = rng.uniform(-1, 1, (n, n)).astype(np.float32)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        g = self.grid
        fx = np.clip((x + self.extent) / self.cell, 0, g.shape[1] - 1.001)
        fy = np.clip((y + self.extent) / self.cell, 0, g.shape[0] - 1.001)
        ix, iy = fx.astype(np.int64), fy.astype(np.int64)
        wx, wy = fx - ix, fy - iy
        wx = wx * wx * (3 - 2 * wx)
        wy = wy * wy * (3 - 2 * wy)
        a = g[iy, ix] * (1 - wx) + g[iy, ix + 1] * wx
        b = g[iy + 1, ix] * (1 - wx) + g[iy + 1, ix + 1] * wx
        return a * (1 - wy) + b * wy


def _rays(camera: Camera, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World-frame ray directions (unnormalised) through pixel coordinates u, v (same shape)."""
    Kinv = np.linalg.inv(camera.K)
    x = Kinv[0, 0] * u + Kinv[0, 1] * v + Kinv[0, 2]
    y = Kinv[1, 1] * v + Kinv[1, 2]
    R = camera.R_w2c  # world direction = R_c2w @ (x, y, 1) = x * R[0] + y * R[1] + R[2]
    out = np.empty(np.shape(u) + (3,))
    for k in range(3):
        out[..., k] = x * R[0, k] + y * R[1, k] + R[2, k]
    return out


def _line_rects(court: CourtModel) -> np.ndarray:
    """(L, 4) axis-aligned painted rectangles x0, x1, y0, y1 of every court line."""
    rects = []
    for ln in court.lines:
        poly = ln.polygon()
        rects.append([poly[:, 0].min(), poly[:, 0].max(), poly[:, 1].min(), poly[:, 1].max()])
    return np.asarray(rects)


def _net_top(x: np.ndarray, court: CourtModel) -> np.ndarray:
    hp, hc = ITF["net_height_posts"], ITF["net_height_centre"]
    return hc + (hp - hc) * np.minimum(np.abs(x) / court.x_net_post, 1.0)


def _net_sample(cam_c: np.ndarray, d: np.ndarray, t_limit: np.ndarray, court: CourtModel):
    """Coverage (0/1), colour and ray parameter of the net layer for rays ``d`` (N, 3)."""
    n = len(d)
    cov = np.zeros(n, np.float32)
    col = np.zeros((n, 3), np.float32)
    tt = np.full(n, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -cam_c[1] / d[:, 1]
    xn = cam_c[0] + t * d[:, 0]
    zn = cam_c[2] + t * d[:, 2]
    top = _net_top(xn, court)
    inside = (t > 0) & (t < t_limit) & (np.abs(xn) <= court.x_net_post) & (zn >= 0) & (zn <= top)
    tape = inside & (zn >= top - _TAPE)
    strap = inside & (np.abs(xn) <= 0.025)
    fx = np.mod(xn, _MESH_PITCH) < _MESH_CORD
    fz = np.mod(zn, _MESH_PITCH) < _MESH_CORD
    band = inside & (zn < 0.04)
    cord = inside & (fx | fz | band)
    white = tape | strap
    cov[cord | white] = 1.0
    col[cord] = (22, 24, 26)
    col[white] = (240, 240, 238)
    tt[inside] = t[inside]
    # posts: vertical cylinders at x = +-x_net_post
    dh = d[:, :2]
    dh2 = np.maximum((dh * dh).sum(1), 1e-12)
    for sx in (-1.0, 1.0):
        p = np.array([sx * court.x_net_post, 0.0])
        ts = ((p - cam_c[:2]) * dh).sum(1) / dh2
        dist = np.linalg.norm(cam_c[:2] + ts[:, None] * dh - p, axis=1)
        zs = cam_c[2] + ts * d[:, 2]
        hit = (
            (ts > 0)
            & (dist <= _POST_RADIUS)
            & (zs >= 0)
            & (zs <= ITF["net_height_posts"] + 0.04)
            & (ts < tt)
            & (ts < t_limit)
        )
        cov[hit] = 1.0
        col[hit] = (30, 52, 40)
        tt[hit] = ts[hit]
    return cov, col, tt


@dataclass(frozen=True)
class _Textures:
    """The random textures of a session's static scene (drawn from the seed in a fixed order)."""

    surface: str
    palette: dict
    noises: list  # value noise at 6 m, 1.3 m, 25 cm and 6 cm cells
    grain: _Noise2D | None  # clay grain
    az_phase: np.ndarray  # (8,) phases of the tree line's sinusoids


@dataclass(frozen=True)
class _RayHits:
    """Where the centre rays of a block of pixels first meet the scene.

    Attributes:
        d: (N, 3) world-frame ray directions (unnormalised).
        t_ground: (N,) ray parameter at the ground plane (inf if the ray rises).
        t_fence: (N,) ray parameter at the fence box.
        is_ground, is_fence, is_sky: (N,) bool, which surface each ray sees first.
    """

    d: np.ndarray
    t_ground: np.ndarray
    t_fence: np.ndarray
    is_ground: np.ndarray
    is_fence: np.ndarray
    is_sky: np.ndarray


def render_background(
    camera: Camera, surface: str = "hard", seed: int = 0, court: CourtModel = COURT, lines: bool = True
) -> Background:
    """Render the static layers of ``camera`` (see the module docstring).

    Args:
        camera: The true camera (no distortion is modelled for synthetic cameras).
        surface: ``"hard"``, ``"clay"`` or ``"grass"``.
        seed: Seed of the textures (one value per session keeps the court the same in every view).
        court: The court model whose lines are painted.
        lines: Paint the court lines (False only for tests).
    """
    if surface not in SURFACES:
        raise ValueError(f"surface must be one of {SURFACES}, got {surface!r}")
    if camera.dist:
        raise ValueError(f"synthetic rendering models no lens distortion, got dist={camera.dist}")
    rng = np.random.default_rng([seed, 0xC0])
    noises = [_Noise2D(rng, cell) for cell in (6.0, 1.3, 0.25, 0.06)]
    grain = _Noise2D(rng, 0.02, extent=45.0) if surface == "clay" else None
    tex = _Textures(surface, _PALETTE[surface], noises, grain, rng.uniform(0, 2 * np.pi, 8))
    rects = _line_rects(court) if lines else None
    H, W = camera.height, camera.width
    ground = np.zeros((H, W, 3), np.float32)
    net_rgb = np.zeros((H, W, 3), np.float32)
    net_a = np.zeros((H, W), np.float32)
    net_z = np.full((H, W), np.inf, np.float32)
    gmask = np.zeros((H, W), bool)
    chunk = max(8, 65536 // W)
    for r0 in range(0, H, chunk):
        r1 = min(H, r0 + chunk)
        vv, uu = np.mgrid[r0:r1, 0:W].astype(np.float64)
        hits = _cast_rays(camera, _rays(camera, uu, vv).reshape(-1, 3))
        col = np.zeros((len(hits.d), 3), np.float32)
        gi = np.flatnonzero(hits.is_ground)
        col[gi] = _ground_colour(camera, hits, gi, r0, tex, rects)
        fi = np.flatnonzero(hits.is_fence)
        if len(fi):
            col[fi] = _fence_colour(camera.centre + hits.t_fence[fi, None] * hits.d[fi], hits.d[fi], tex)
        si = np.flatnonzero(hits.is_sky)
        if len(si):
            col[si] = _sky_or_trees(hits.d[si], tex.az_phase, rng_noise=tex.noises)
        _render_net_rows(camera, hits, r0, court, net_rgb, net_a, net_z)
        ground[r0:r1] = col.reshape(r1 - r0, W, 3)
        gmask[r0:r1] = hits.is_ground.reshape(r1 - r0, W)
    return _apply_optics(camera, ground, net_rgb, net_a, net_z, gmask)


def _cast_rays(camera: Camera, d: np.ndarray) -> _RayHits:
    """Intersect rays ``d`` from the camera centre with the ground plane and the fence box."""
    c = camera.centre
    with np.errstate(divide="ignore", invalid="ignore"):
        tg = np.where(d[:, 2] < 0, -c[2] / d[:, 2], np.inf)
        tfx = (np.sign(d[:, 0]) * FENCE_HALF_X - c[0]) / d[:, 0]
        tfy = (np.sign(d[:, 1]) * FENCE_HALF_Y - c[1]) / d[:, 1]
    tf = np.minimum(np.where(np.isfinite(tfx), tfx, np.inf), np.where(np.isfinite(tfy), tfy, np.inf))
    is_ground = tg < tf
    zf = c[2] + tf * d[:, 2]
    is_fence = ~is_ground & (zf <= FENCE_HEIGHT)
    is_sky = ~is_ground & ~is_fence
    return _RayHits(d=d, t_ground=tg, t_fence=tf, is_ground=is_ground, is_fence=is_fence, is_sky=is_sky)


def _ground_colour(
    camera: Camera, hits: _RayHits, gi: np.ndarray, r0: int, tex: _Textures, rects: np.ndarray | None
) -> np.ndarray:
    """(len(gi), 3) colour of the ground pixels ``gi`` of a block starting at row ``r0``: surface,
    texture, wear and sunlight, then the court lines (``rects``; None paints none)."""
    noises, pal = tex.noises, tex.palette
    c = camera.centre
    P = c + hits.t_ground[gi, None] * hits.d[gi]
    X, Y = P[:, 0], P[:, 1]
    xd_out, yb_out = ITF["doubles_width"] / 2, ITF["length"] / 2
    base = np.where(
        (np.abs(X) <= xd_out)[:, None] & (np.abs(Y) <= yb_out)[:, None],
        np.asarray(pal["court"], np.float32),
        np.asarray(pal["runoff"], np.float32),
    )
    shade = 1 + 0.035 * noises[0](X, Y) + 0.025 * noises[1](X, Y) + 0.02 * noises[2](X, Y) + 0.015 * noises[3](X, Y)
    # wear behind/around the baselines and on the centre of the court
    wear_zone = np.exp(-(((np.abs(Y) - yb_out) / 1.6) ** 2)) * np.exp(-((X / 3.0) ** 2))
    wear = np.clip(wear_zone * (0.7 + 0.6 * noises[1](X + 7, Y)), 0, 1)
    if tex.surface == "hard":
        base = base * (1 + 0.10 * wear)[:, None]
    elif tex.surface == "clay":
        shade = shade + 0.07 * tex.grain(X, Y) + 0.03 * np.sin(Y * 9.0 + 2 * noises[1](X, Y))
        base = base * (1 - 0.08 * wear)[:, None]
    else:
        stripes = np.where(np.floor((Y + 40) / 1.95) % 2 == 0, 1.05, 0.95)
        shade = shade * stripes
        brown = np.asarray((150, 128, 82), np.float32)
        base = base * (1 - 0.8 * wear)[:, None] + brown * (0.8 * wear)[:, None]
    gcol = base * shade[:, None]
    # sunlight gradient across the court
    gcol *= (0.94 + 0.06 * np.tanh((X + 0.4 * Y) / 12.0))[:, None]
    if rects is not None:
        _paint_lines(camera, hits, gi, r0, X, Y, tex, rects, gcol)
    return gcol


def _paint_lines(
    camera: Camera,
    hits: _RayHits,
    gi: np.ndarray,
    r0: int,
    X: np.ndarray,
    Y: np.ndarray,
    tex: _Textures,
    rects: np.ndarray,
    gcol: np.ndarray,
) -> None:
    """Blend the court lines into ``gcol`` (the ground pixels ``gi`` at court points X, Y), with
    tent-weighted supersamples over the pixels whose footprint is near a line."""
    c, W, d = camera.centre, camera.width, hits.d
    # ground footprint of a pixel: range / f across, stretched by 1 / sin(grazing angle)
    dn = np.linalg.norm(d[gi], axis=1)
    foot = hits.t_ground[gi] * dn / camera.focal_px
    margin = foot / np.maximum(np.abs(d[gi, 2]) / dn, 0.02) * 3.0
    near_each = np.stack(
        [(X >= x0 - margin) & (X <= x1 + margin) & (Y >= y0 - margin) & (Y <= y1 + margin) for x0, x1, y0, y1 in rects]
    )  # (L, n) which lines each pixel is near
    near = near_each.any(0)
    ni = gi[near]
    if not len(ni):
        return
    rows, cols = np.divmod(ni, W)
    su, sv, wt = _TENT
    ds = _rays(camera, (cols[:, None] + su).reshape(-1), (rows[:, None] + r0 + sv).reshape(-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = np.where(ds[:, 2] < 0, -c[2] / ds[:, 2], np.inf)
    ns = len(su)
    Xs = (c[0] + ts * ds[:, 0]).reshape(len(ni), ns)
    Ys = (c[1] + ts * ds[:, 1]).reshape(len(ni), ns)
    inl = np.zeros((len(ni), ns), bool)
    sub_near = near_each[:, near]
    for li, (x0, x1, y0, y1) in enumerate(rects):
        rows_l = np.flatnonzero(sub_near[li])
        if len(rows_l):
            xs_, ys_ = Xs[rows_l], Ys[rows_l]
            inl[rows_l] |= (xs_ >= x0) & (xs_ <= x1) & (ys_ >= y0) & (ys_ <= y1)
    inl &= np.isfinite(ts).reshape(len(ni), ns)
    cov = (inl @ wt).astype(np.float32)
    pal = tex.palette
    lc = np.asarray(pal["line"], np.float32) * (1 + 0.02 * tex.noises[3](X[near], Y[near]))[:, None]
    if tex.surface == "clay":
        lc = lc * 0.85 + np.asarray(pal["court"], np.float32) * 0.15
    gcol[near] = gcol[near] * (1 - cov[:, None]) + lc * cov[:, None]


def _fence_colour(Pf: np.ndarray, d: np.ndarray, tex: _Textures) -> np.ndarray:
    """Colour of rays ``d`` meeting the fence at ``Pf``: windscreen, posts, top bar; the chain-link
    above the windscreen shows the trees and sky, darkened."""
    noises = tex.noises
    along = np.where(np.abs(np.abs(Pf[:, 0]) - FENCE_HALF_X) < 1e-6, Pf[:, 1], Pf[:, 0])
    zfi = Pf[:, 2]
    screen = zfi <= _WINDSCREEN_TOP
    fab = 1 + 0.04 * noises[2](along, zfi * 3) + 0.03 * noises[1](along, zfi)
    fcol = np.where(
        screen[:, None],
        np.asarray((24, 58, 40), np.float32) * fab[:, None],
        _sky_or_trees(d, tex.az_phase, rng_noise=noises) * 0.75,
    )
    post = np.mod(along + 1.5, 3.0) < 0.07
    fcol[post] = (60, 64, 62)
    topbar = np.abs(zfi - FENCE_HEIGHT) < 0.03
    fcol[topbar] = (70, 74, 72)
    return fcol


def _render_net_rows(
    camera: Camera,
    hits: _RayHits,
    r0: int,
    court: CourtModel,
    net_rgb: np.ndarray,
    net_a: np.ndarray,
    net_z: np.ndarray,
) -> None:
    """Supersample the net layer over the pixels of a block (rows from ``r0``) near the net and
    write its colour, coverage and camera depth into the full-image layers."""
    c, W = camera.centre, camera.width
    t_surf = np.minimum(hits.t_ground, hits.t_fence)
    near_net = np.flatnonzero(_net_candidate(c, hits.d, t_surf, court))
    if not len(near_net):
        return
    sub = (np.arange(_SS) + 0.5) / _SS - 0.5
    rows, cols = np.divmod(near_net, W)
    su = np.tile(sub, _SS)
    sv = np.repeat(sub, _SS)
    uu_s = (cols[:, None] + su[None, :]).reshape(-1)
    vv_s = (rows[:, None] + r0 + sv[None, :]).reshape(-1)
    ds = _rays(camera, uu_s, vv_s)
    with np.errstate(divide="ignore", invalid="ignore"):
        tgs = np.where(ds[:, 2] < 0, -c[2] / ds[:, 2], np.inf)
    covs, cols_s, tts = _net_sample(c, ds, np.minimum(tgs, np.repeat(hits.t_fence[near_net], _SS * _SS)), court)
    k = len(near_net)
    covs = covs.reshape(k, -1)
    a = covs.mean(1)
    rgb = (cols_s.reshape(k, -1, 3) * covs[..., None]).sum(1) / np.maximum(covs.sum(1), 1e-6)[:, None]
    tts = tts.reshape(k, -1)
    tmin = np.where(np.isfinite(tts), tts, np.inf).min(1)
    # camera-frame depth of the hit: t * (R d)_z
    dz_cam = (ds.reshape(k, -1, 3) @ camera.R_w2c.T)[:, 0, 2]
    zc = tmin * dz_cam
    rr, cc = rows + r0, cols
    net_a[rr, cc] = a
    net_rgb[rr, cc] = rgb
    net_z[rr, cc] = np.where(a > 0, zc, np.inf)


def _apply_optics(
    camera: Camera, ground: np.ndarray, net_rgb: np.ndarray, net_a: np.ndarray, net_z: np.ndarray, gmask: np.ndarray
) -> Background:
    """The layers through the lens: vignetting and the point-spread function."""
    H, W = camera.height, camera.width
    # lens vignetting
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    r2 = ((xx - camera.K[0, 2]) ** 2 + (yy - camera.K[1, 2]) ** 2) / (W * W / 4 + H * H / 4)
    vig = (1 - 0.18 * r2)[..., None]
    # lens point-spread function: lines thinner than a pixel spread over neighbours, as in a
    # real camera (and sub-pixel line positions stay measurable instead of locking to pixels)
    import cv2

    blur = lambda a: cv2.GaussianBlur(a, (0, 0), PSF_SIGMA_PX, borderType=cv2.BORDER_REPLICATE)  # noqa: E731
    ground = blur(ground)
    pre = blur(net_rgb * net_a[..., None])
    net_a = blur(net_a)
    net_rgb = pre / np.maximum(net_a, 1e-6)[..., None]
    return Background(ground=ground * vig, net_rgb=net_rgb * vig, net_alpha=net_a, net_depth=net_z, ground_mask=gmask)


def _net_candidate(c: np.ndarray, d: np.ndarray, t_surf: np.ndarray, court: CourtModel) -> np.ndarray:
    """Pixels whose centre ray passes near the net rectangle or a post (to be supersampled)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -c[1] / d[:, 1]
    xn = c[0] + t * d[:, 0]
    zn = c[2] + t * d[:, 2]
    m = 0.25
    return (
        (t > 0)
        & (t < t_surf * 1.05 + 1.0)
        & (np.abs(xn) <= court.x_net_post + m)
        & (zn >= -m)
        & (zn <= ITF["net_height_posts"] + m)
    )


def _sky_or_trees(d: np.ndarray, az_phase: np.ndarray, rng_noise) -> np.ndarray:
    """Colour of rays that leave over the fence: a tree line, then sky with clouds."""
    horiz = np.hypot(d[:, 0], d[:, 1])
    el = np.arctan2(d[:, 2], horiz)
    az = np.arctan2(d[:, 1], d[:, 0])
    tree = (
        0.10
        + 0.035 * np.sin(3 * az + az_phase[0])
        + 0.02 * np.sin(7 * az + az_phase[1])
        + 0.012 * np.sin(19 * az + az_phase[2])
        + 0.008 * np.sin(43 * az + az_phase[3])
    )
    is_tree = el < tree
    out = np.empty((len(d), 3), np.float32)
    leaf = 1 + 0.18 * rng_noise[3](az * 30, el * 30) + 0.1 * rng_noise[2](az * 10, el * 10)
    out[is_tree] = np.asarray((38, 66, 36), np.float32) * leaf[is_tree, None]
    s = np.clip(el / 0.6, 0, 1)[:, None]
    sky = np.asarray((206, 222, 236), np.float32) * (1 - s) + np.asarray((112, 158, 218), np.float32) * s
    cloud = np.clip(rng_noise[0](az * 40, el * 60) * 1.4 + rng_noise[1](az * 40, el * 60) * 0.5 - 0.2, 0, 1)[:, None]
    sky = sky * (1 - 0.7 * cloud) + np.asarray((246, 246, 248), np.float32) * 0.7 * cloud
    out[~is_tree] = sky[~is_tree]
    return out
