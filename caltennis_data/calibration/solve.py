"""Solve and refine one camera from court-line evidence.

Unknowns: the pose (rotation vector, translation), the focal length (square pixels, principal
point fixed at the prior's, bounded to ``focal_bounds`` times the prior) and optionally one
radial distortion term ``k1``. Residuals, minimised jointly with a robust (soft-L1) loss:

* **line evidence**: every detected line pixel associated with a model line contributes its
  distance (pixels) to that line's projection. Pixels are undistorted with the current ``k1``
  so projected court lines stay straight. Associations are re-made a few times with a shrinking
  band (coarse-to-fine), so a hypothesis a few pixels off still locks on;
* **keypoints**: where two matched lines cross at a court keypoint (line-centre intersections,
  at more than ~6 degrees in the image), the distances of the keypoint's reprojection to the two
  fitted image lines (the point error where they cross at a right angle, and well conditioned
  where they cross at a shallow angle);
* **the net tape** (off the ground plane): its pixels against its two straight 3D halves, which
  also makes the principal point observable;
* **off-plane points** (optional, e.g. net-post tops from manual clicks): reprojection error.

Given sub-pixel measurements (``line_centres``, ``net_top``: :mod:`~caltennis_data.calibration.subpixel`),
their distances to the projected lines and net top replace the line pixels, keypoints and tape
pixels in the fit: the final, edge refinement of ``calibrate_image``.

The reported ``rmse_px`` is the keypoint reprojection RMSE in that sense; ``line_rmse_px`` the RMS distance of
the inlier line pixels (it includes the painted width). ``coverage`` is the fraction of the
model's line samples that project into the image *and* land on line pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from caltennis_data.calibration.lines import LineEvidence
from caltennis_data.calibration.occlusion import behind_net
from caltennis_data.calibration.settings import RefineSettings
from caltennis_data.calibration.subpixel import LineCentres, NetTopEdges, net_top_segments
from caltennis_data.geometry.camera import Camera
from caltennis_data.geometry.court import COURT, CourtModel
from caltennis_data.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

__all__ = [
    "SolveResult",
    "refine_camera",
    "keypoint_lines",
    "coverage",
    "refine_from_points",
    "net_tape_segments",
    "NET_TAPE_CENTRE_BELOW_TOP",
]


@dataclass(frozen=True)
class SolveResult:
    """A refined camera and its quality figures.

    Attributes:
        camera: The camera (K with the refined focal length, dist ``(k1, 0, 0, 0, 0)`` or ``()``).
        rmse_px: Keypoint reprojection RMSE (pixels) against the fitted line intersections.
        line_rmse_px: RMS distance (pixels) of inlier line pixels to their projected model lines.
        n_points: Number of keypoints used.
        n_lines: Number of model lines with evidence.
        focal_prior_ratio: Refined focal length / prior focal length.
        at_focal_bound: The focal length ended on its bound (the prior or the match is wrong).
        coverage: Fraction of visible model-line samples supported by line pixels.
        explained: Weighted fraction of the line pixels explained by the projected court.
        score: ``coverage * explained``.
        keypoints: Observed keypoints: name -> (x, y) pixel.
        lines_used: Names of the model lines with evidence.
        principal_point_estimated: The principal point was refined (else held at the prior's).
    """

    camera: Camera
    rmse_px: float
    line_rmse_px: float
    n_points: int
    n_lines: int
    focal_prior_ratio: float
    at_focal_bound: bool
    coverage: float
    explained: float
    score: float
    keypoints: dict = field(default_factory=dict)
    lines_used: tuple[str, ...] = ()
    principal_point_estimated: bool = False


def keypoint_lines(court: CourtModel = COURT) -> dict[str, tuple[str, str]]:
    """Court keypoints that are intersections of two painted lines: name -> (line along X, line along Y)."""
    out: dict[str, tuple[str, str]] = {}
    for end in ("far", "near"):
        base, serv = f"{end}_baseline", f"{end}_service_line"
        for side in ("left", "right"):
            for kind in ("doubles", "singles"):
                out[f"{end}_baseline_x_{side}_{kind}"] = (base, f"{side}_{kind}_sideline")
            out[f"{end}_service_x_{side}_singles"] = (serv, f"{side}_singles_sideline")
        out[f"{end}_t"] = (serv, "centre_service_line")
        out[f"{end}_baseline_x_centre_mark"] = (base, f"{end}_centre_mark")
    return {k: v for k, v in out.items() if k in court.keypoint_names}


def _rot_batch(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for rotation vectors (B, 3) -> rotation matrices (B, 3, 3)."""
    r = np.asarray(r, float)
    th = np.sqrt(r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1] + r[:, 2] * r[:, 2])
    small = th < 1e-12
    k = r / np.where(small, 1.0, th)[:, None]
    kx, ky, kz = k[:, 0], k[:, 1], k[:, 2]
    c, s_ = np.cos(th), np.sin(th)
    v = 1 - c
    R = np.stack(
        [
            c + kx * kx * v,
            kx * ky * v - kz * s_,
            kx * kz * v + ky * s_,
            ky * kx * v + kz * s_,
            c + ky * ky * v,
            ky * kz * v - kx * s_,
            kz * kx * v - ky * s_,
            kz * ky * v + kx * s_,
            c + kz * kz * v,
        ],
        axis=1,
    ).reshape(-1, 3, 3)
    R[small] = np.eye(3)
    return R


def _rot(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for one rotation vector (3,) -> (3, 3)."""
    return _rot_batch(np.asarray(r, float)[None, :3])[0]


def _camera(params: np.ndarray, K0: np.ndarray, width: int, height: int, fit_k1: bool, camera_id: str) -> Camera:
    R = axis_angle_to_matrix(params[:3])
    f = K0[0, 0] * params[6]
    dcx, dcy = (params[8], params[9]) if len(params) >= 10 else (0.0, 0.0)
    K = np.array([[f, 0, K0[0, 2] + dcx], [0, f, K0[1, 2] + dcy], [0, 0, 1.0]])
    dist = (float(params[7]), 0.0, 0.0, 0.0, 0.0) if fit_k1 else ()
    return Camera(K=K, R_w2c=R, t_w2c=params[3:6], width=width, height=height, dist=dist, camera_id=camera_id)


def _project(params: np.ndarray, K0: np.ndarray, X: np.ndarray, fit_k1: bool) -> np.ndarray:
    """Light projection for the residuals (no Camera validation): world (M, 3) -> pixels (M, 2)."""
    R = _rot(params[:3])
    pc = X @ R.T + params[3:6]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = pc[:, :2] / pc[:, 2:3]
    if fit_k1:
        xy = xy * (1 + params[7] * (xy**2).sum(1))[:, None]
    f = K0[0, 0] * params[6]
    uv = xy * f + K0[:2, 2] + params[8:10]
    uv[pc[:, 2] <= 0] = np.nan
    return uv


def _line_values(q: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """``a x + b y + c`` of points ``q`` (..., 2) on their lines ``(a, b, c)`` (..., 3): the signed
    distance where ``a^2 + b^2 = 1``."""
    return q[..., 0] * lines[..., 0] + q[..., 1] * lines[..., 1] + lines[..., 2]


def _undistort_norm(pix: np.ndarray, f, cx, cy, k1) -> np.ndarray:
    """Pixels (N, 2) to ideal normalized coordinates, inverting x_d = x (1 + k1 r^2).

    ``f``, ``cx``, ``cy``, ``k1`` are scalars (returns (N, 2)) or arrays (B,) of B cameras (returns (B, N, 2)).
    """
    batch = np.ndim(f) > 0
    f, cx, cy, k1 = (np.atleast_1d(np.asarray(v, float))[:, None] for v in (f, cx, cy, k1))
    xd = (pix[None, :, 0] - cx) / f
    yd = (pix[None, :, 1] - cy) / f
    if np.any(k1 != 0.0):
        x, y = xd.copy(), yd.copy()
        for _ in range(6):
            r = 1 + k1 * (x * x + y * y)
            x, y = xd / r, yd / r
        xd, yd = x, y
    out = np.stack([xd, yd], -1)
    return out if batch else out[0]


def _model_segments_norm(params: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Model segments (S, 2, 3) to normalized image lines (S, 3) (unit normal), ends (S, 2, 2), valid (S,).

    ``params`` (10,) for one camera, or (B, 10) for B cameras (then every output has a leading B axis).
    """
    P = np.asarray(params, float)
    batch = P.ndim == 2
    P = P if batch else P[None]
    R = _rot_batch(P[:, :3])
    pc = np.einsum("skj,bij->bski", ends, R) + P[:, None, None, 3:6]  # (B, S, 2, 3)
    za, zb = pc[:, :, 0, 2], pc[:, :, 1, 2]
    zmin = 0.05
    valid = (za > zmin) | (zb > zmin)
    # Clip a segment end behind the camera to just in front of it.
    a, b = pc[:, :, 0].copy(), pc[:, :, 1].copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        for src, dst, z_src, z_dst in ((a, b, za, zb), (b, a, zb, za)):
            bad = (z_src <= zmin) & (z_dst > zmin)
            if bad.any():
                s = (zmin - z_dst[bad]) / (z_src[bad] - z_dst[bad])
                src[bad] = dst[bad] + (src[bad] - dst[bad]) * s[:, None]
        na, nb = a[..., :2] / a[..., 2:3], b[..., :2] / b[..., 2:3]
    # the same line through the camera-frame ends (homogeneous): a x b, written out (np.cross is slow)
    ln = np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )
    nrm = np.sqrt(ln[..., 0] ** 2 + ln[..., 1] ** 2)
    valid &= nrm > 1e-12
    ln = ln / np.where(nrm > 1e-12, nrm, 1.0)[..., None]
    out = ln, np.stack([na, nb], -2), valid
    return out if batch else tuple(o[0] for o in out)


def _associate(
    q: np.ndarray, lines_n: np.ndarray, seg_ends: np.ndarray, valid: np.ndarray, f: float, band_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest model line (within its extent and ``band_px``) of each point; -1 if none."""
    qh = np.concatenate([q, np.ones((len(q), 1))], 1)
    d = np.abs(qh @ lines_n.T) * f  # (N, S)
    a, b = seg_ends[:, 0], seg_ends[:, 1]
    ab = b - a
    L2 = (ab**2).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = ((q[:, None, :] - a[None]) * ab[None]).sum(-1) / L2[None]
        over = np.maximum(0, np.maximum(-s, s - 1)) * np.sqrt(L2)[None] * f
    d = np.where(valid[None] & (over < band_px) & np.isfinite(d), d, np.inf)
    j = np.argmin(d, axis=1)
    dm = d[np.arange(len(q)), j]
    j = np.where(dm < band_px, j, -1)
    return j, dm


def _fit_line_norm(q: np.ndarray) -> np.ndarray:
    m = q.mean(0)
    _, vecs = np.linalg.eigh((q - m).T @ (q - m))
    n = vecs[:, 0]
    return np.array([n[0], n[1], -n @ m])


def coverage(
    camera: Camera,
    evidence: LineEvidence,
    court: CourtModel = COURT,
    radius_px: float | None = None,
    spacing: float = 0.1,
) -> tuple[float, float, float]:
    """How well a camera explains the line evidence, both ways round.

    Returns:
        (coverage: fraction of the model-line samples in view (and not behind the net) that land on line pixels,
        explained: weighted fraction of the line pixels within ``radius_px`` of a projected model line,
        score: ``explained * coverage``, what hypotheses are ranked by).
    """
    import cv2

    radius = radius_px if radius_px is not None else max(2.0, evidence.width / 480)
    pts_list = [ln.sample(spacing) for ln in court.lines]
    pts = np.concatenate(pts_list)
    uv = camera.project(pts)
    ok = camera.sees(pts) & ~behind_net(camera.centre, pts, court)
    if not ok.any():
        return 0.0, 0.0, 0.0
    dt = evidence.distance_map()
    ui = np.clip(np.round(uv[ok, 0]).astype(int), 0, evidence.width - 1)
    vi = np.clip(np.round(uv[ok, 1]).astype(int), 0, evidence.height - 1)
    cov = float((dt[vi, ui] <= radius).mean())
    canvas = np.zeros((evidence.height, evidence.width), np.uint8)
    thick = max(1, int(round(2 * radius + 1)))
    for p in pts_list:
        q = camera.project(p)
        good = np.all(np.isfinite(q), axis=1) & (np.abs(q) < 1e5).all(axis=1)
        q = q[good]
        if len(q) >= 2:
            cv2.polylines(canvas, [np.round(q * 4).astype(np.int32)], False, 1, thick, lineType=cv2.LINE_8, shift=2)
    ex_u = evidence.points[:, 0].astype(int)
    ex_v = evidence.points[:, 1].astype(int)
    w = evidence.weights
    explained = float((w * canvas[ex_v, ex_u]).sum() / max(w.sum(), 1e-9))
    return cov, explained, cov * explained


def refine_camera(
    evidence: LineEvidence,
    init: Camera,
    K0: np.ndarray,
    settings: RefineSettings = RefineSettings(),
    *,
    extra_points: tuple[np.ndarray, np.ndarray] | None = None,
    net_top: NetTopEdges | None = None,
    line_centres: LineCentres | None = None,
) -> SolveResult:
    """Refine ``init`` against all line evidence (see the module docstring).

    Args:
        evidence: Line pixels of the image.
        init: Starting camera (e.g. a hypothesis).
        K0: (3, 3) prior intrinsics (focal length and principal point).
        settings: The knobs (:class:`~caltennis_data.calibration.settings.RefineSettings`).
        extra_points: Optional (world (M, 3), pixels (M, 2)) correspondences, e.g. net-post tops.
        net_top: Located points of the net's top edge (:func:`~caltennis_data.calibration.subpixel.measure_net_top`):
            their distances to the projected net top replace the net-tape line pixels (which are
            then left out), and count as off-plane evidence for ``settings.fit_principal_point``.
        line_centres: Located centres of the court lines
            (:func:`~caltennis_data.calibration.subpixel.measure_court_lines`): their distances to
            their projected lines replace the line pixels and the keypoints in the fit (the
            line-pixel association is still made, for the reported keypoints and figures).
    """
    problem = _problem(evidence, K0, settings, extra_points, net_top, line_centres)
    x, lo_full, hi_full = _start_vector(init, K0, settings, evidence.width)
    pp_estimated = False
    for it, band in enumerate(problem.bands):
        step = _band_fit(problem, x, lo_full, hi_full, band, max_nfev=40 if it < len(problem.bands) - 1 else 100)
        if step is None:
            break
        x, pp_estimated = step
    return _solve_result(problem, evidence, x, init.camera_id, pp_estimated)


@dataclass(frozen=True)
class _Problem:
    """The fixed inputs of one refinement.

    Attributes:
        K0, width, height, settings: The prior intrinsics, the image size and the knobs.
        bands: Association bands, coarse to fine, pixels.
        pts, wts: The line pixels used (a subset of at most ``settings.max_pixels``) and their weights.
        names: Model line names: the ground lines, then the two net-tape halves.
        ends: (S, 2, 3) their 3D end points.
        n_ground: Number of ground lines among them.
        kp_lines, kp_names, kp_world: The keypoints at line crossings (:func:`keypoint_lines`),
            their names and 3D positions.
        top: ``(segment ends, half of each point, pixels)`` of the located net top, or None.
        centres: ``(line index, pixels)`` of the located line centres, or None.
        extra_points: Off-plane correspondences, or None.
    """

    K0: np.ndarray
    width: int
    height: int
    settings: RefineSettings
    bands: tuple[float, ...]
    pts: np.ndarray
    wts: np.ndarray
    names: list[str]
    ends: np.ndarray
    n_ground: int
    kp_lines: dict
    kp_names: list[str]
    kp_world: np.ndarray
    top: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    centres: tuple[np.ndarray, np.ndarray] | None
    extra_points: tuple[np.ndarray, np.ndarray] | None


def _problem(
    evidence: LineEvidence,
    K0: np.ndarray,
    settings: RefineSettings,
    extra_points: tuple[np.ndarray, np.ndarray] | None,
    net_top: NetTopEdges | None,
    line_centres: LineCentres | None,
) -> _Problem:
    """The line pixels (subset), model segments and sub-pixel measurements of one refinement."""
    court = settings.court
    W, H = evidence.width, evidence.height
    scale = W / 1920.0
    bands = settings.bands_px
    if bands is None:
        bands = tuple(max(1.5, b * scale) for b in (24.0, 12.0, 6.0, 3.0))
    rng = np.random.default_rng(settings.seed)
    pts, wts = evidence.points, evidence.weights
    if len(pts) > settings.max_pixels:
        sel = rng.choice(len(pts), settings.max_pixels, replace=False)
        pts, wts = pts[sel], wts[sel]
    names = [ln.name for ln in court.lines]
    ends = np.stack([np.stack([np.asarray(ln.start), np.asarray(ln.end)]) for ln in court.lines])
    top = None
    if net_top is not None and len(net_top):
        top_half = (np.asarray(net_top.world)[:, 0] > 0).astype(int)  # segment 0: x < 0, 1: x > 0
        top = (net_top_segments(court), top_half, np.asarray(net_top.pixels, float))
    centres = None
    if line_centres is not None and len(line_centres):
        centres = (np.asarray(line_centres.line, int), np.asarray(line_centres.pixels, float))
    kp_lines = keypoint_lines(court)
    kp_names = list(kp_lines)
    return _Problem(
        K0=K0,
        width=W,
        height=H,
        settings=settings,
        bands=bands,
        pts=pts,
        wts=wts,
        names=names + ["net_tape_left", "net_tape_right"],
        ends=np.concatenate([ends, net_tape_segments(court)]),
        n_ground=len(names),
        kp_lines=kp_lines,
        kp_names=kp_names,
        kp_world=court.keypoints(kp_names),
        top=top,
        centres=centres,
        extra_points=extra_points,
    )


def _start_vector(
    init: Camera, K0: np.ndarray, settings: RefineSettings, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The full parameter vector of ``init`` and its bounds.

    Parameters: rotation vector (3), translation (3), f / f0, k1, principal-point offset (2, px).
    """
    focal_bounds = settings.focal_bounds
    f0 = K0[0, 0]
    r0 = matrix_to_axis_angle(init.R_w2c)
    k1_0 = float(init.dist[0]) if (settings.fit_k1 and init.dist) else 0.0
    ratio0 = float(np.clip(init.focal_px / f0, focal_bounds[0] + 1e-6, focal_bounds[1] - 1e-6))
    pp0 = init.K[:2, 2] - K0[:2, 2]
    x = np.concatenate([r0, init.t_w2c, [ratio0, k1_0], pp0])
    lo_full = np.full(10, -np.inf)
    hi_full = np.full(10, np.inf)
    lo_full[6], hi_full[6] = focal_bounds
    lo_full[7], hi_full[7] = -0.5, 0.5
    pp_max = settings.pp_bound_rel * width
    lo_full[8:10], hi_full[8:10] = -pp_max, pp_max
    return x, lo_full, hi_full


def _association(problem: _Problem, x: np.ndarray, band: float, **keypoint_kw):
    """Associate the line pixels with the model lines of camera ``x`` within ``band`` pixels.

    Returns (undistorted normalized pixels, line index of each pixel or -1, its distance, pixels,
    observed keypoints, the two fitted lines through each).
    """
    K0 = problem.K0
    f = K0[0, 0] * x[6]
    cx, cy = K0[0, 2] + x[8], K0[1, 2] + x[9]
    q = _undistort_norm(problem.pts, f, cx, cy, x[7])
    lines_n, seg_ends, valid = _model_segments_norm(x, problem.ends)
    assign, dist = _associate(q, lines_n, seg_ends, valid, f, band)
    ground = np.where(assign < problem.n_ground, assign, -1)
    obs_kp, obs_lines = _observed_keypoints(
        q, ground, problem.names, problem.kp_lines, f, cx, cy, x[7], problem.width, problem.height, **keypoint_kw
    )
    return q, assign, dist, obs_kp, obs_lines


def _band_fit(
    problem: _Problem, x: np.ndarray, lo_full: np.ndarray, hi_full: np.ndarray, band: float, max_nfev: int
) -> tuple[np.ndarray, bool] | None:
    """One coarse-to-fine stage: associate within ``band``, then fit; None with too few associated pixels.

    Returns the new full parameter vector and whether the principal point was free.
    """
    settings, K0 = problem.settings, problem.K0
    _, assign, _, obs_kp, obs_lines = _association(problem, x, band)
    use = assign >= 0
    if use.sum() < 20:
        return None
    # The principal point is observable only with off-plane evidence (the net tape).
    n_tape = int((assign >= problem.n_ground).sum()) if problem.top is None else len(problem.top[2])
    if problem.top is not None:  # the located net top stands in for the (biased) tape pixels
        use &= assign < problem.n_ground
    free = list(range(7)) + ([7] if settings.fit_k1 else [])
    pp_axes = {"x": [8], "y": [9], "xy": [8, 9]}[settings.principal_point_axes]
    fp_free = free + (pp_axes if (settings.fit_principal_point and n_tape >= settings.min_tape_pixels) else [])
    # The fitted image lines through the keypoints, in (undistorted) pixels: in normalized
    # coordinates they would pin the principal point to this iteration's value.
    f = K0[0, 0] * x[6]
    cx, cy = K0[0, 2] + x[8], K0[1, 2] + x[9]
    K_it_inv = np.linalg.inv(np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]]))
    kp_l1 = np.array([obs_lines[k][0] for k in obs_kp]).reshape(-1, 3) @ K_it_inv
    kp_l2 = np.array([obs_lines[k][1] for k in obs_kp]).reshape(-1, 3) @ K_it_inv
    kp_idx = [problem.kp_names.index(k) for k in obs_kp]
    res = _Residuals(problem, x.copy(), fp_free, use, assign, kp_idx, kp_l1, kp_l2, lo_full, hi_full)
    x0 = np.clip(x[fp_free], res.lo + 1e-9, res.hi - 1e-9)
    sol = least_squares(
        res,
        x0,
        jac=res.jacobian,
        bounds=(res.lo, res.hi),
        loss="soft_l1",
        f_scale=max(0.75, problem.width / 1920.0),
        method="trf",
        x_scale="jac",
        tr_solver="exact",
        max_nfev=max_nfev,
    )
    x = res.template.copy()
    x[fp_free] = sol.x
    return x, 8 in fp_free or 9 in fp_free


class _Residuals:
    """The residuals of one band's fit as a function of its free parameters (the others held at ``template``)."""

    def __init__(
        self,
        problem: _Problem,
        template: np.ndarray,
        fp_free: list[int],
        use: np.ndarray,
        assign: np.ndarray,
        kp_idx: list[int],
        kp_l1: np.ndarray,
        kp_l2: np.ndarray,
        lo_full: np.ndarray,
        hi_full: np.ndarray,
    ):
        """``template``: the full parameter vector; ``fp_free``: its free entries; ``use``: the line
        pixels in the fit, ``assign`` their model lines; ``kp_*``: the observed keypoints and their
        two fitted lines (pixels); ``lo_full``, ``hi_full``: the full vector's bounds."""
        self.problem, self.template, self.fp_free = problem, template, fp_free
        self.p_use, self.w_use, self.a_use = problem.pts[use], problem.wts[use], assign[use]
        self.kp_idx, self.kp_l1, self.kp_l2 = kp_idx, kp_l1, kp_l2
        self.lo, self.hi = lo_full[fp_free], hi_full[fp_free]
        self.sigma_pp = problem.settings.pp_sigma_rel * problem.width

    def batch(self, pf: np.ndarray) -> np.ndarray:
        """Residuals (B, M) of B free-parameter vectors (B, len(fp_free))."""
        problem, settings, K0 = self.problem, self.problem.settings, self.problem.K0
        p = np.repeat(self.template[None], len(pf), axis=0)
        p[:, self.fp_free] = pf
        fp = K0[0, 0] * p[:, 6]
        cxp, cyp = K0[0, 2] + p[:, 8], K0[1, 2] + p[:, 9]
        ln = _model_segments_norm(p, problem.ends)[0]  # (B, S, 3)
        if problem.centres is None:
            qq = _undistort_norm(self.p_use, fp, cxp, cyp, p[:, 7])
            lsel = ln[:, self.a_use]
            parts = [_line_values(qq, lsel) * fp[:, None] * np.sqrt(self.w_use)]
        else:
            lc_line, lc_pix = problem.centres
            qc = _undistort_norm(lc_pix, fp, cxp, cyp, p[:, 7])
            lsel = ln[:, lc_line]
            parts = [np.nan_to_num(_line_values(qc, lsel) * fp[:, None], nan=1e3)]
        if len(self.kp_idx) and problem.centres is None:
            Kp = np.zeros((len(p), 3, 3))
            Kp[:, 0, 0] = Kp[:, 1, 1] = fp
            Kp[:, 0, 2], Kp[:, 1, 2], Kp[:, 2, 2] = cxp, cyp, 1.0
            l1, l2 = self.kp_l1[None] @ Kp, self.kp_l2[None] @ Kp
            l1 = l1 / np.linalg.norm(l1[..., :2], axis=-1, keepdims=True)
            l2 = l2 / np.linalg.norm(l2[..., :2], axis=-1, keepdims=True)
            r_kp = _keypoint_line_residuals(p, problem.kp_world[self.kp_idx], l1, l2) * fp[:, None]
            parts.append(np.nan_to_num(r_kp, nan=1e3) * 3.0)
        if problem.top is not None:
            top_ends, top_half, top_pix = problem.top
            qt = _undistort_norm(top_pix, fp, cxp, cyp, p[:, 7])
            lt = _model_segments_norm(p, top_ends)[0][:, top_half]
            r_top = _line_values(qt, lt) * fp[:, None]
            parts.append(np.nan_to_num(r_top, nan=1e3))
        if problem.extra_points is not None:
            X, uv = problem.extra_points
            r_ex = np.stack([(_project(pb, K0, X, settings.fit_k1) - uv).ravel() for pb in p])
            parts.append(np.nan_to_num(r_ex, nan=1e3) * 3.0)
        parts.append(np.stack([p[:, 7] * 2.0, p[:, 8] / self.sigma_pp, p[:, 9] / self.sigma_pp], 1))  # weak priors
        if settings.height_prior is not None:
            Rp = _rot_batch(p[:, :3])
            z = -(Rp[:, :, 2] * p[:, 3:6]).sum(1)  # centre height: -(R^T t)_z
            h0, sigma = settings.height_prior
            parts.append(((z - h0) / sigma * settings.height_prior_weight)[:, None])
        return np.concatenate(parts, axis=1)

    def __call__(self, pf: np.ndarray) -> np.ndarray:
        return self.batch(pf[None])[0]

    def jacobian(self, pf: np.ndarray) -> np.ndarray:
        # Forward differences with scipy's default steps (sqrt(eps) relative, away from a
        # bound), all perturbed vectors evaluated in one batch: ~4x cheaper than one call each.
        h = _FD_STEP * np.where(pf >= 0, 1.0, -1.0) * np.maximum(1.0, np.abs(pf))
        h = np.where((pf + h > self.hi) | (pf + h < self.lo), -h, h)
        dx = (pf + h) - pf
        F = self.batch(np.concatenate([pf[None], pf[None] + np.diag(dx)]))
        return ((F[1:] - F[0]) / dx[:, None]).T


def _solve_result(
    problem: _Problem, evidence: LineEvidence, x: np.ndarray, camera_id: str, pp_estimated: bool
) -> SolveResult:
    """The refined camera ``x`` and its figures, associated within the finest band."""
    settings, court = problem.settings, problem.settings.court
    cam = _camera(x, problem.K0, problem.width, problem.height, settings.fit_k1, camera_id)
    f = problem.K0[0, 0] * x[6]
    _, assign, dist, obs_kp, obs_lines = _association(
        problem, x, problem.bands[-1], max_spread_px=KEYPOINT_MAX_SPREAD_PX
    )
    if obs_kp:
        r = (
            _keypoint_line_residuals(
                x,
                court.keypoints(list(obs_kp)),
                np.array([obs_lines[k][0] for k in obs_kp]),
                np.array([obs_lines[k][1] for k in obs_kp]),
            )
            * f
        )
        rmse = float(np.sqrt(np.mean((r.reshape(-1, 2) ** 2).sum(1))))
    else:
        rmse = float("nan")
    use = assign >= 0
    line_rmse = float(np.sqrt(np.mean(dist[use] ** 2))) if use.any() else float("nan")
    n_ground = problem.n_ground
    counts = np.bincount(assign[use], minlength=len(problem.names))
    used = tuple(n for n, c in zip(problem.names[:n_ground], counts[:n_ground]) if c >= 15)
    cov, explained, score = coverage(cam, evidence, court)
    ratio = float(x[6])
    lo, hi = settings.focal_bounds
    at_bound = ratio <= lo * 1.01 or ratio >= hi * 0.99  # on or within 1 % of it
    return SolveResult(
        camera=cam,
        rmse_px=rmse,
        line_rmse_px=line_rmse,
        n_points=len(obs_kp),
        n_lines=len(used),
        focal_prior_ratio=ratio,
        at_focal_bound=at_bound,
        coverage=cov,
        explained=explained,
        score=score,
        keypoints={k: tuple(map(float, v)) for k, v in obs_kp.items()},
        lines_used=used,
        principal_point_estimated=pp_estimated,
    )


#: Relative step of the forward-difference Jacobian (scipy's default for '2-point').
_FD_STEP = float(np.sqrt(np.finfo(float).eps))

#: Height of the net tape's centreline below the net top (the tape is 5-6.35 cm tall; ITF Rule 3).
NET_TAPE_CENTRE_BELOW_TOP = 0.03


def net_tape_segments(court: CourtModel = COURT) -> np.ndarray:
    """The net tape's centreline as two straight 3D segments (post to centre strap), (2, 2, 3).

    The net top sags linearly from the posts to the centre strap (``CourtModel.net_polyline``),
    so each half is a straight line in space, off the ground plane.
    """
    return net_top_segments(court) - np.array([0.0, 0.0, NET_TAPE_CENTRE_BELOW_TOP])


def _observed_keypoints(
    q: np.ndarray,
    assign: np.ndarray,
    names: list[str],
    kp_lines: dict,
    f: float,
    cx: float,
    cy: float,
    k1: float,
    W: int,
    H: int,
    min_pixels: int = 15,
    min_sin: float = 0.1,
    max_spread_px: float | None = None,
) -> dict[str, np.ndarray]:
    """Intersections of fitted image lines at court keypoints (pixels, distorted), inside the image,
    and the two fitted lines (normalized, undistorted) through each.

    Only where the two lines cross at more than ~6 degrees (``min_sin``) in the image, and, with
    ``max_spread_px``, where the crossing is defined to within that along each line (see
    :func:`_crossing_spread`; the fit itself uses the distances to the two lines, which an
    ill-defined crossing does not make wrong, but a reported keypoint is a position).
    """
    fitted: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    spread: dict[str, tuple[float, float, float, int]] = {}  # (sigma, centre s, length, n), normalized
    for j, name in enumerate(names):
        sel = assign == j
        if sel.sum() >= min_pixels:
            qq = q[sel]
            ln = _fit_line_norm(qq)
            d = np.array([-ln[1], ln[0]])
            s = qq @ d
            fitted[name] = (ln, np.array([s.min(), s.max()]))
            sigma = max(float(np.sqrt(np.mean((qq @ ln[:2] + ln[2]) ** 2))), _QUANTIZATION_PX / f)
            spread[name] = (sigma, float(s.mean()), float(s.max() - s.min()) + 1.0 / f, len(qq))
    out: dict[str, np.ndarray] = {}
    out_lines: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for kp, (la, lb) in kp_lines.items():
        if la not in fitted or lb not in fitted:
            continue
        p = np.cross(fitted[la][0], fitted[lb][0])
        if abs(p[2]) < 1e-12:
            continue
        # Lines meeting at a shallow angle give an ill-defined intersection: not a keypoint.
        if abs(fitted[la][0][0] * fitted[lb][0][1] - fitted[la][0][1] * fitted[lb][0][0]) < min_sin:
            continue
        xy = p[:2] / p[2]
        # Only where both lines are actually seen near the intersection (not far extrapolations).
        near = True
        for name in (la, lb):
            ln, (smin, smax) = fitted[name]
            s = xy @ np.array([-ln[1], ln[0]])
            reach = 0.15 * (smax - smin) + 20.0 / f
            near &= (smin - reach) <= s <= (smax + reach)
        if not near:
            continue
        sin = abs(fitted[la][0][0] * fitted[lb][0][1] - fitted[la][0][1] * fitted[lb][0][0])
        if max_spread_px is not None and _crossing_spread(xy, fitted, spread, la, lb) / sin * f > max_spread_px:
            continue
        r2 = xy @ xy
        xd = xy * (1 + k1 * r2)
        pix = np.array([xd[0] * f + cx, xd[1] * f + cy])
        if -0.5 <= pix[0] <= W - 0.5 and -0.5 <= pix[1] <= H - 0.5:
            out[kp] = pix
            out_lines[kp] = (fitted[la][0], fitted[lb][0])
    return out, out_lines


#: Largest uncertainty (px, one sigma) along either line of a reported keypoint (where two lines cross).
KEYPOINT_MAX_SPREAD_PX = 1.0
#: Smallest across-line scatter assumed of a line's pixels (px): the pixel grid's own, 1 / sqrt(12).
_QUANTIZATION_PX = 12**-0.5


def _crossing_spread(xy: np.ndarray, fitted: dict, spread: dict, la: str, lb: str) -> float:
    """Uncertainty (normalized units) across the two lines at their crossing ``xy``, combined.

    A line fitted to n pixels over a length L with scatter sigma is known across itself, at a
    distance t from the pixels' centre, to sigma * sqrt(1/n + 12 t^2 / (n L^2)); divided by the
    sine of the crossing angle this is the keypoint's uncertainty along the other line. A short
    piece (a line seen through the net over 23 px) crossing another at 8 degrees put a keypoint
    7 px off while the camera was right.
    """
    var = 0.0
    for name in (la, lb):
        ln = fitted[name][0]
        sigma, s0, length, n = spread[name]
        t = float(xy @ np.array([-ln[1], ln[0]])) - s0
        var += sigma**2 * (1.0 / n + 12.0 * t**2 / (n * length**2))
    return float(np.sqrt(var))


def _keypoint_line_residuals(params: np.ndarray, world: np.ndarray, l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """Distances (normalized units, (2M,)) of reprojected keypoints to the two fitted lines through each.

    Where the lines cross at a right angle this is the point reprojection error; where they cross
    at a shallow angle it stays well conditioned (a point error along the lines is not observable).
    ``params`` (B, 10) and lines (B, M, 3) give (B, 2M).
    """
    P = np.asarray(params, float)
    batch = P.ndim == 2
    P, l1, l2 = (P, l1, l2) if batch else (P[None], l1[None], l2[None])
    R = _rot_batch(P[:, :3])
    pc = np.einsum("kj,bij->bki", world, R) + P[:, None, 3:6]
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = pc[..., :2] / pc[..., 2:3]
    d1, d2 = _line_values(xy, l1), _line_values(xy, l2)
    out = np.stack([d1, d2], -1).reshape(len(P), -1)
    out = np.where(np.repeat(pc[..., 2], 2, axis=1) > 0, out, np.nan)
    return out if batch else out[0]


def refine_from_points(
    world: np.ndarray,
    pixels: np.ndarray,
    K0: np.ndarray,
    width: int,
    height: int,
    *,
    init: Camera | None = None,
    focal_bounds: tuple[float, float] = (0.8, 1.2),
    fit_focal: bool = True,
    camera_id: str = "",
) -> tuple[Camera, float, float]:
    """PnP from point correspondences (world (N, 3), pixels (N, 2)), then focal + pose refinement.

    Returns:
        (camera, rmse_px, focal / prior ratio).
    """
    import cv2

    world = np.asarray(world, float)
    pixels = np.asarray(pixels, float)
    if init is None:
        ok, rvec, tvec = cv2.solvePnP(world, pixels, K0, None, flags=cv2.SOLVEPNP_SQPNP)
        if not ok:
            raise ValueError("solvePnP failed")
        R0, t0 = axis_angle_to_matrix(rvec.ravel()), tvec.ravel()
        ratio0 = 1.0
    else:
        R0, t0, ratio0 = init.R_w2c, init.t_w2c, init.focal_px / K0[0, 0]
    x0 = np.concatenate([matrix_to_axis_angle(R0), t0, [ratio0]])

    def residuals(p: np.ndarray) -> np.ndarray:
        return (
            _camera(np.concatenate([p, [0.0, 0.0, 0.0]]), K0, width, height, False, camera_id).project(world) - pixels
        ).ravel()

    if fit_focal and len(world) >= 5:
        lo = np.array([-np.inf] * 6 + [focal_bounds[0]])
        hi = np.array([np.inf] * 6 + [focal_bounds[1]])
        sol = least_squares(
            lambda p: np.nan_to_num(residuals(p), nan=1e4),
            np.clip(x0, lo + 1e-9, hi - 1e-9),
            bounds=(lo, hi),
            method="trf",
            x_scale="jac",
        )
        x = sol.x
    else:
        sol = least_squares(
            lambda p: np.nan_to_num(residuals(np.concatenate([p, [ratio0]])), nan=1e4), x0[:6], method="lm"
        )
        x = np.concatenate([sol.x, [ratio0]])
    cam = _camera(np.concatenate([x, [0.0, 0.0, 0.0]]), K0, width, height, False, camera_id)
    err = np.linalg.norm(cam.project(world) - pixels, axis=1)
    return cam, float(np.sqrt(np.mean(err**2))), float(x[6])
