"""Optional radial lens distortion (k1, k2), kept only when held-out court lines say it helps.

A solved camera (pinhole, no distortion) is re-fitted three ways against the sub-pixel centres of
the painted court lines (:func:`~caltennis_data.calibration.subpixel.measure_court_lines`): pose and
focal length alone (``"none"``), with ``k1``, and with ``k1, k2`` (OpenCV's radial terms; the
principal point stays where the camera has it). Each point's residual is its distance (pixels, in
the distorted image) to the projected court line, measured along the line's image normal.

A distortion model must earn its place on lines it was not fitted to: every court line in turn is
held out, the model is fitted to the others, and the held-out line's points are measured. The
held-out RMS of each model is compared; a richer model is chosen only if it beats the simpler one by
:data:`MIN_RELATIVE_GAIN` *and* :data:`MIN_GAIN_PX` (per 1920 px of width), and its coefficients are
plausible (:func:`_plausible`): bounded, a radial map that stays monotonic over the image, and a
``k2`` that does not overturn ``k1``. Otherwise the input camera comes back unchanged, model
``"none"`` (its pinhole refit on the line centres is only reported, in ``cameras``).

Too little evidence (fewer than :data:`MIN_LINES` lines with :data:`MIN_POINTS_PER_LINE` points)
is not a failure: the camera is returned as it was, with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.optimize import least_squares

from caltennis_data.calibration.subpixel import ImageGradient, LineCentres, measure_court_lines
from caltennis_data.geometry.camera import Camera
from caltennis_data.geometry.court import COURT, CourtModel
from caltennis_data.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle

__all__ = ["DistortionFit", "fit_radial_distortion", "DISTORTION_MODELS"]

#: The models tried, simplest first.
DISTORTION_MODELS = ("none", "k1", "k1k2")
#: A richer model must lower the held-out RMS by this fraction of the simpler model's ...
MIN_RELATIVE_GAIN = 0.10
#: ... and by at least this many pixels (per 1920 px of image width).
MIN_GAIN_PX = 0.05
#: Largest |k1| and |k2| accepted (normalized image coordinates; a phone's main lens is ~0.0-0.15,
#: a wide action camera ~0.3): beyond is not a lens but a fit gone astray.
MAX_ABS_K = 0.6
#: Evidence needed to try distortion at all.
MIN_LINES, MIN_POINTS_PER_LINE = 5, 15
#: Held-out residuals are capped at this many pixels (per 1920 px) in the RMS, so one mis-measured
#: point does not decide; the cap can only favour the simpler model.
HELD_OUT_CAP_PX = 8.0
#: Search half-width (pixels per 1920 px) of the final line-centre measurement, around the
#: camera of the last round below.
SEARCH_PX = 8.0
#: Smallest normalized radius of the farthest image corner (tan of the corner's half field angle)
#: for which distortion is tried: about a 62 mm 35-mm-equivalent lens. On a longer lens k1 r^3 is
#: hardly told apart from the focal length over the small field (and such lenses distort little);
#: on the real dev set the two broadcast long lenses where k1 was taken (r 0.22 and 0.30) got
#: slightly worse hand-keypoint errors, see docs/calibration.md.
MIN_CORNER_RADIUS = 0.35
#: Search half-widths (pixels per 1920 px) of the rounds of measure -> fit k1 before it, coarse to
#: fine: a distortion-free camera misplaces the lines at the image edges by up to ~16 px (a wide
#: club camera, issue 16).
MEASURE_ROUNDS_PX = (24.0, 12.0)


@dataclass(frozen=True)
class DistortionFit:
    """The outcome of :func:`fit_radial_distortion`.

    Attributes:
        model: The chosen model, one of :data:`DISTORTION_MODELS`.
        camera: The camera to use: the input camera, unchanged, when ``"none"`` is chosen; else the
            pose and focal length refitted with the chosen terms on every line, ``dist`` set.
        held_out_px: Model -> RMS (pixels) of the held-out lines' points (NaN when not measured).
        coefficients: Model -> ``(k1, k2)`` fitted on every line.
        cameras: Model -> its camera fitted on every line (chosen or not).
        n_points: Line-centre points used.
        n_lines: Court lines with enough points.
        reason: Why this model was chosen, in words.
    """

    model: str
    camera: Camera
    held_out_px: Mapping[str, float] = field(default_factory=dict)
    coefficients: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    cameras: Mapping[str, Camera] = field(default_factory=dict)
    n_points: int = 0
    n_lines: int = 0
    reason: str = ""

    @property
    def k1(self) -> float:
        return float(self.camera.dist[0]) if self.camera.dist else 0.0

    @property
    def k2(self) -> float:
        return float(self.camera.dist[1]) if len(self.camera.dist) > 1 else 0.0


def _unpack(p: np.ndarray, base: Camera, model: str) -> Camera:
    K = base.K.copy()
    K[0, 0] = base.K[0, 0] * p[6]
    K[1, 1] = base.K[1, 1] * p[6]
    k1 = p[7] if model in ("k1", "k1k2") else 0.0
    k2 = p[8] if model == "k1k2" else 0.0
    dist = (float(k1), float(k2), 0.0, 0.0, 0.0) if model != "none" else ()
    return Camera(
        K=K,
        R_w2c=axis_angle_to_matrix(p[:3]),
        t_w2c=p[3:6],
        width=base.width,
        height=base.height,
        dist=dist,
        camera_id=base.camera_id,
        extra=base.extra,
    )


def _pack(cam: Camera, base: Camera, model: str) -> np.ndarray:
    d = list(cam.dist) + [0.0, 0.0]
    p = [*matrix_to_axis_angle(cam.R_w2c), *cam.t_w2c, cam.K[0, 0] / base.K[0, 0]]
    if model in ("k1", "k1k2"):
        p.append(d[0])
    if model == "k1k2":
        p.append(d[1])
    return np.asarray(p, float)


def _residuals(cam: Camera, world: np.ndarray, direction: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Signed distances (pixels) of ``pixels`` to the projected lines, along each line's image normal."""
    uv = cam.project(world)
    ahead = cam.project(world + 0.01 * direction)
    t = ahead - uv
    t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-12)
    r = (pixels[:, 0] - uv[:, 0]) * -t[:, 1] + (pixels[:, 1] - uv[:, 1]) * t[:, 0]
    return np.nan_to_num(r, nan=1e3)


def _fit(
    start: Camera, base: Camera, model: str, world: np.ndarray, direction: np.ndarray, pixels: np.ndarray, scale: float
) -> Camera:
    """Least-squares (soft-L1, 1 px scale) fit of pose, focal and the model's terms."""
    p0 = _pack(start, base, model)
    lo = np.full(len(p0), -np.inf)
    hi = np.full(len(p0), np.inf)
    lo[6], hi[6] = 0.5, 2.0
    lo[7:], hi[7:] = -2 * MAX_ABS_K, 2 * MAX_ABS_K
    p0 = np.clip(p0, lo + 1e-9, hi - 1e-9)

    def fun(p: np.ndarray) -> np.ndarray:
        return _residuals(_unpack(p, base, model), world, direction, pixels)

    sol = least_squares(fun, p0, bounds=(lo, hi), loss="soft_l1", f_scale=scale, x_scale="jac", max_nfev=200)
    return _unpack(sol.x, base, model)


def _max_radius(cam: Camera) -> float:
    """Largest normalized (undistorted-focal) radius of the image corners."""
    cx, cy, f = cam.K[0, 2], cam.K[1, 2], cam.focal_px
    corners = np.array(
        [[-0.5, -0.5], [cam.width - 0.5, -0.5], [-0.5, cam.height - 0.5], [cam.width - 0.5, cam.height - 0.5]]
    )
    return float(np.max(np.hypot(corners[:, 0] - cx, corners[:, 1] - cy)) / f)


def _plausible(k1: float, k2: float, r_max: float, k1_alone: float | None) -> str:
    """Empty if ``(k1, k2)`` is a plausible lens over radii up to ``r_max``; else why not."""
    if abs(k1) > MAX_ABS_K or abs(k2) > MAX_ABS_K:
        return f"|k1| or |k2| above {MAX_ABS_K} (k1 {k1:.3f}, k2 {k2:.3f})"
    r = np.linspace(0.0, r_max, 64)
    rd = r * (1 + k1 * r**2 + k2 * r**4)
    if np.any(np.diff(rd) <= 0):
        return f"the radial map folds over inside the image (k1 {k1:.3f}, k2 {k2:.3f})"
    if k1_alone is not None:
        if k1 * k1_alone < 0 and abs(k1_alone) > 1e-3:
            return f"k1 changes sign when k2 is added ({k1_alone:.3f} -> {k1:.3f})"
        if abs(k2) * r_max**2 > abs(k1) and abs(k2) * r_max**4 > 1e-3:
            return f"k2 outweighs k1 at the image corner (k1 {k1:.3f}, k2 {k2:.3f})"
    return ""


def fit_radial_distortion(
    camera: Camera,
    image: "np.ndarray | ImageGradient",
    court: CourtModel = COURT,
    *,
    centres: LineCentres | None = None,
) -> DistortionFit:
    """Fit optional radial distortion to a solved camera, kept only if held-out lines improve.

    Args:
        camera: The solved camera (its ``dist`` is ignored: the fits start from no distortion).
        image: The (background) RGB image the camera was solved on, or its :class:`ImageGradient`.
        court: Court model.
        centres: Line centres already measured (skips the measurement rounds; they must come from
            this image).

    Returns:
        A :class:`DistortionFit`; its ``camera`` is the one to use.
    """
    base = camera.with_intrinsics(camera.K, ())
    r_corner = _max_radius(base)
    if r_corner < MIN_CORNER_RADIUS:
        return DistortionFit(
            "none",
            camera,
            reason=f"a long lens (image corner at normalized radius {r_corner:.2f} < {MIN_CORNER_RADIUS}, about "
            f"{21.6 / r_corner:.0f} mm 35-mm equivalent): distortion is not told apart from the focal length",
        )
    scale_px = max(0.5, camera.width / 1920.0)
    if centres is None:
        centres = _measure_centres(ImageGradient.of(image), base, court, scale_px)
    counts = np.bincount(centres.line, minlength=len(court.lines)) if len(centres) else np.zeros(len(court.lines), int)
    lines = [i for i in range(len(court.lines)) if counts[i] >= MIN_POINTS_PER_LINE]
    keep = np.isin(centres.line, lines)
    n_points = int(keep.sum())
    if len(lines) < MIN_LINES:
        return DistortionFit(
            "none",
            camera,
            n_points=n_points,
            n_lines=len(lines),
            reason=f"{len(lines)} court lines with {MIN_POINTS_PER_LINE}+ located points (need {MIN_LINES})",
        )
    world, direction, pixels = _arrays(centres, court)
    points = (world[keep], direction[keep], pixels[keep], centres.line[keep])
    full, held = _fit_models(base, points, lines, court, scale_px)
    coeffs = {m: ((c.dist[0], c.dist[1]) if c.dist else (0.0, 0.0)) for m, c in full.items()}
    chosen, reason = _choose_model(held, coeffs, _max_radius(full["none"]), scale_px)
    return DistortionFit(
        chosen,
        camera if chosen == "none" else full[chosen],
        held_out_px=held,
        coefficients=coeffs,
        cameras=full,
        n_points=n_points,
        n_lines=len(lines),
        reason=reason,
    )


def _measure_centres(gradient: ImageGradient, base: Camera, court: CourtModel, scale_px: float) -> LineCentres:
    """The line centres, measured in wide rounds (a k1 fitted after each, so lines a pinhole fit
    misplaces are found) and then a final narrow one around the last camera."""
    probe = base
    for search in MEASURE_ROUNDS_PX:
        centres = measure_court_lines(gradient, probe, court, search_px=search * scale_px)
        if len(centres) < MIN_LINES * MIN_POINTS_PER_LINE:
            break
        world, direction, pixels = _arrays(centres, court)
        probe = _fit(probe, base, "k1", world, direction, pixels, scale_px)
        if _plausible(probe.dist[0], 0.0, _max_radius(probe), None):
            probe = base
            break
    return measure_court_lines(gradient, probe, court, search_px=SEARCH_PX * scale_px)


def _fit_models(
    base: Camera, points: tuple, lines: list[int], court: CourtModel, scale_px: float
) -> tuple[dict[str, Camera], dict[str, float]]:
    """Each model fitted on every line, and its held-out RMS (each line left out in turn, px)."""
    world, direction, pixels, line_of = points
    cap = HELD_OUT_CAP_PX * scale_px
    full: dict[str, Camera] = {}
    held: dict[str, float] = {}
    for model in DISTORTION_MODELS:
        start = full["k1"] if model == "k1k2" else base
        full[model] = _fit(start, base, model, world, direction, pixels, scale_px)
        out = []
        for i in lines:
            fold = line_of != i
            if not _spans_both_ways(court, [j for j in lines if j != i]):
                continue
            cam_i = _fit(full[model], base, model, world[fold], direction[fold], pixels[fold], scale_px)
            out.append(np.minimum(np.abs(_residuals(cam_i, world[~fold], direction[~fold], pixels[~fold])), cap))
        held[model] = float(np.sqrt(np.mean(np.concatenate(out) ** 2))) if out else float("nan")
    return full, held


def _choose_model(
    held: Mapping[str, float], coeffs: Mapping[str, tuple[float, float]], r_max: float, scale_px: float
) -> tuple[str, str]:
    """The richest model whose held-out gain over the simpler one clears the margins and is plausible."""
    chosen, reason = "none", "distortion does not improve the held-out lines"
    if not np.isfinite(held["none"]):
        reason = "no court line can be held out with the pose still determined (need 2 lines each way without it)"
    for simpler, richer in (("none", "k1"), ("k1", "k1k2")):
        if richer == "k1k2" and chosen != "k1":
            break
        a, b = held[simpler], held[richer]
        gain_ok = (
            np.isfinite(a) and np.isfinite(b) and b < a * (1 - MIN_RELATIVE_GAIN) and a - b > MIN_GAIN_PX * scale_px
        )
        if not gain_ok:
            if richer == "k1k2":
                reason += f"; k2 does not improve them further ({a:.2f} -> {b:.2f} px)"
            elif np.isfinite(a):
                reason += f" (held-out RMS {a:.2f} px without, {b:.2f} px with k1)"
            break
        k1, k2 = coeffs[richer]
        why_not = _plausible(k1, k2, r_max, coeffs["k1"][0] if richer == "k1k2" else None)
        if why_not:
            reason = f"{richer} refused: {why_not}" if richer == "k1" else f"{reason}; k1k2 refused: {why_not}"
            break
        chosen, reason = richer, f"{richer} lowers the held-out line RMS {held['none']:.2f} -> {b:.2f} px"
    return chosen, reason


def _arrays(centres: LineCentres, court: CourtModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    directions = np.array([ln.direction for ln in court.lines])
    return centres.world, directions[centres.line], centres.pixels


def _spans_both_ways(court: CourtModel, lines: list[int]) -> bool:
    """At least two of ``lines`` run along X and two along Y (the pose is determined without the held-out one)."""
    d = np.array([court.lines[i].direction for i in lines])
    return int((np.abs(d[:, 0]) > 0.9).sum()) >= 2 and int((np.abs(d[:, 1]) > 0.9).sum()) >= 2
