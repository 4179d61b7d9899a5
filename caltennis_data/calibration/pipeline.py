"""Automatic court calibration of one camera or a whole recording.

Per camera: frames spread over the video -> median background (players vanish) -> line pixels and
lines -> hypothesis search -> refinement of the best hypotheses -> the 180-degree convention ->
quality gates, including the per-line verification of :mod:`~caltennis_data.calibration.verify`.
The protocol's placement and height are warnings in the result, not refusals. Failure is loud:
:class:`~caltennis_data.errors.CalibrationError` says why, and no file is written for that camera.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from caltennis_data.calibration.background import median_background, read_spread_frames
from caltennis_data.calibration.lines import LineEvidence, detect_lines, detect_lines_through_net
from caltennis_data.calibration.match import (
    ROT_Z_180,
    rename_for_twin,
    resolve_end_for_end,
    search_hypotheses,
    twin_line_name,
)
from caltennis_data.calibration.solve import SolveResult, refine_camera
from caltennis_data.calibration.verify import labelling_confidence, verify_labelling
from caltennis_data.errors import CalibrationError, UsageError
from caltennis_data.geometry.camera import Camera, save_camera
from caltennis_data.geometry.court import COURT, CourtModel
from caltennis_data.geometry.intrinsics import IntrinsicsPrior, intrinsics_prior
from caltennis_data.protocol import load_protocol
from caltennis_data.recording import CALIB_DIR, VIDEO_SUFFIXES, open_recording
from caltennis_data.units import Pathlike

__all__ = [
    "CalibrationResult",
    "calibrate_image",
    "calibrate_camera",
    "calibrate_recording",
    "placement_findings",
    "CALIBRATION_RESULT_TYPE",
]

log = logging.getLogger(__name__)

CALIBRATION_RESULT_TYPE = "caltennis.calibration_result"


@dataclass(frozen=True)
class CalibrationResult:
    """One calibrated camera and how good the calibration is.

    Attributes:
        camera_id: The camera's id.
        camera: The calibrated camera; its ``quality`` holds the quality fields written to JSON.
        rmse_px: Keypoint reprojection RMSE, pixels of this video.
        line_rmse_px: RMS distance of the line pixels to the projected court lines, pixels.
        n_points: Keypoints used.
        n_lines: Court lines with evidence.
        focal_prior_ratio: Refined focal length / prior.
        confidence: In [0, 1] (see :func:`~caltennis_data.calibration.verify.labelling_confidence`).
        method: ``"court_lines"`` or ``"manual"``.
        intrinsics: The intrinsics prior used (and its source).
        frames_used: PTS (seconds) of the frames the background was made from.
        end_for_end_flipped: The 180-degree twin was chosen (see docs/calibration.md).
        placement_distance_m: Horizontal distance from the protocol's placement (None if unknown).
        keypoints: Observed keypoints, name -> (x, y) pixel, named in the returned camera's court
            frame (after the 180-degree convention).
        runtime_s: Wall time of the calibration.
        warnings: Findings that did not stop the calibration (e.g. a camera away from its protocol
            placement or height, a given focal length the court disagrees with).
        line_support: Model line -> share of its visible length with line evidence (the lines in view).
    """

    camera_id: str
    camera: Camera
    rmse_px: float
    line_rmse_px: float
    n_points: int
    n_lines: int
    focal_prior_ratio: float
    confidence: float
    method: str
    intrinsics: IntrinsicsPrior
    frames_used: tuple[float, ...] = ()
    end_for_end_flipped: bool = False
    placement_distance_m: float | None = None
    keypoints: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    runtime_s: float = 0.0
    warnings: tuple[str, ...] = ()
    line_support: Mapping[str, float] = field(default_factory=dict)
    unexplained_frac: float = 0.0

    @property
    def position(self) -> np.ndarray:
        """(3,) camera centre in the court frame, metres."""
        return self.camera.centre

    @property
    def height_m(self) -> float:
        """Camera height above the court, metres."""
        return float(self.camera.centre[2])

    @property
    def heading_deg(self) -> float:
        """Horizontal viewing direction, degrees from +X towards +Y."""
        a = self.camera.optical_axis
        return float(np.degrees(np.arctan2(a[1], a[0])))

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": CALIBRATION_RESULT_TYPE,
            "camera_id": self.camera_id,
            "ok": True,
            "rmse_px": self.rmse_px,
            "line_rmse_px": self.line_rmse_px,
            "n_points": self.n_points,
            "n_lines": self.n_lines,
            "focal_prior_ratio": self.focal_prior_ratio,
            "confidence": self.confidence,
            "method": self.method,
            "intrinsics": self.intrinsics.to_dict(),
            "frames_used": list(self.frames_used),
            "position_m": self.position.tolist(),
            "height_m": self.height_m,
            "heading_deg": self.heading_deg,
            "focal_px": self.camera.focal_px,
            "dist": list(self.camera.dist),
            "end_for_end_flipped": self.end_for_end_flipped,
            "placement_distance_m": self.placement_distance_m,
            "keypoints": {k: list(v) for k, v in self.keypoints.items()},
            "runtime_s": self.runtime_s,
            "warnings": list(self.warnings),
            "line_support": dict(self.line_support),
        }

    def save(self, path: Pathlike) -> Path:
        """Write the calibration JSON (``caltennis_data.geometry.camera`` schema) atomically."""
        return save_camera(self.camera, path)


#: Largest share of the long detected lines inside the projected court that may lie along no
#: model line (other sports' lines, shadows): more is a wrong labelling (the net tape taken for a
#: service line leaves the real service lines unexplained). Set on the real-court dev set (correct
#: fits 0-0.19, the one wrong fit seen 0.30), see docs/calibration.md.
MAX_UNEXPLAINED = 0.25


#: Competitors within this relative score of the winner after the quick refinement are refined
#: fully before the ambiguity gate (2 %) is applied to converged solutions.
AMBIGUITY_RECHECK_MARGIN = 0.05


def _margin(best: float, others: list[float]) -> float:
    """Relative score gap of ``best`` to the best of ``others`` (1 when there is none)."""
    return 1.0 if not others or best <= 0 else (best - max(others)) / abs(best)


def _same_solution(a: Camera, b: Camera, tol_m: float = 0.5, tol_deg: float = 2.0) -> bool:
    """Two cameras are the same solution (up to the court's 180-degree twin)."""
    from caltennis_data.geometry.rotations import rotation_angle_between

    for R, c in ((b.R_w2c, b.centre), (b.R_w2c @ ROT_Z_180, ROT_Z_180 @ b.centre)):
        if np.linalg.norm(a.centre - c) < tol_m and np.degrees(rotation_angle_between(a.R_w2c, R)) < tol_deg:
            return True
    return False


def _near_placement(cam: Camera, position, radius_m: float) -> bool:
    """The camera (or its 180-degree twin) stands within ``radius_m`` of ``position`` (horizontally)."""
    p = np.asarray(position, float)[:2]
    c = cam.centre[:2]
    return bool(min(np.hypot(*(c - p)), np.hypot(*(-c - p))) <= radius_m)


#: Association bands (pixels at 1920 wide) of the protocol-start candidate, coarse to fine: the
#: protocol camera is typically a few tens of pixels off in the image.
PROTOCOL_START_BANDS_PX = (64.0, 32.0, 16.0, 8.0)
#: Extra fine-band passes of the final refinement, stopped once the camera moves less than this.
FINAL_EXTRA_PASSES, FINAL_CONVERGED_M = 3, 0.02
#: Focal-length bounds (x the prior) of the held-focal protocol start's wide-band stage.
PRIOR_FOCAL_HOLD = (0.995, 1.005)

#: Slack (metres) on the protocol's tripod-height tolerance for a *hypothesis* camera, whose focal
#: length is only the closed-form estimate from four lines (a few per cent off scales the height).
HYPOTHESIS_HEIGHT_SLACK_M = 0.5


def _tripod_spec() -> tuple[float, float, float]:
    """The protocol's (tripod height, its tolerance, position tolerance), metres."""
    spec = load_protocol()["camera"]
    return (
        float(spec.get("tripod_height_m", 1.65)),
        float(spec.get("tripod_height_tolerance_m", 0.2)),
        float(spec.get("position_tolerance_m", 2.0)),
    )


def _height_range(placement) -> tuple[float, float] | None:
    """Heights allowed for a hypothesis of a protocol camera (tripod height +- tolerance + slack)."""
    if placement is None:
        return None
    h0, tol, _ = _tripod_spec()
    return (max(0.3, h0 - tol - HYPOTHESIS_HEIGHT_SLACK_M), h0 + tol + HYPOTHESIS_HEIGHT_SLACK_M)


#: A refined protocol camera further than this many times the protocol's tolerances from its
#: placement (height: tripod height; position: horizontal distance) gets a warning
#: (:func:`placement_findings`); it is not refused (see docs/calibration.md).
PLACEMENT_GATE_FACTOR = 2.0


def placement_findings(who: str, cam: Camera, placement) -> list[str]:
    """Warnings when the refined camera is away from the protocol's placement (height, position).

    Findings, not refusals: a real tripod may be lower or further than the protocol says, and a
    camera that fits the court is kept (the per-line verification refuses mislabelled courts).
    """
    h0, h_tol, p_tol = _tripod_spec()
    out = []
    h = float(cam.centre[2])
    if abs(h - h0) > PLACEMENT_GATE_FACTOR * h_tol:
        out.append(
            f"{who}: the camera stands {h:.2f} m above the court; the protocol's tripod is {h0:g} +- {h_tol:g} m"
        )
    d = float(np.hypot(*(cam.centre[:2] - np.asarray(placement.position[:2], float))))
    if d > PLACEMENT_GATE_FACTOR * p_tol:
        out.append(
            f"{who}: the camera stands {d:.1f} m from its protocol placement (tolerance {p_tol:g} m); "
            "check the camera id"
        )
    return out


def _describe(r: SolveResult) -> str:
    """A labelling in words: where it puts the camera, its focal length and the lines it sees."""
    c = r.camera.centre
    lines = ", ".join(n for n in r.lines_used if "mark" not in n)
    return f"camera at ({c[0]:.1f}, {c[1]:.1f}, {c[2]:.1f}) m, f {r.camera.focal_px:.0f} px, lines [{lines}]"


def _rmse_term(rmse_px: float, height: int) -> float:
    """The keypoint RMSE part of the confidence: ``exp(-0.5 (r / 1.5)^2)``, r the RMSE per 1080 lines (at least itself)."""
    r = rmse_px / max(1.0, height / 1080.0) if np.isfinite(rmse_px) else 10.0
    return float(np.exp(-0.5 * (r / 1.5) ** 2))


#: Passes of the edge refinement (measure where the camera predicts, refine, measure again...),
#: stopped once the camera moves less than ``FINAL_CONVERGED_M``; it is skipped (the line-pixel
#: fit kept) with fewer than ``EDGE_MIN_POINTS`` located line centres.
EDGE_PASSES, EDGE_MIN_POINTS = 3, 200


def _refine_on_edges(
    image: np.ndarray, ev: LineEvidence, start: SolveResult, K0: np.ndarray, fine: dict, bands_px: tuple[float, ...]
) -> SolveResult:
    """Refine against the sub-pixel line centres and net top, re-measured after each pass.

    The line-pixel mask's centroids are biased by the surface colours on either side of a line
    (0.1-0.4 px); the edge midpoints are not (see :mod:`~caltennis_data.calibration.subpixel`).
    A pass that would lower the line-evidence score by more than 0.02 is not taken.
    """
    from caltennis_data.calibration.subpixel import ImageGradient, measure_court_lines, measure_net_top

    court = fine["court"]
    gradient = ImageGradient.of(image)  # once for every pass
    result = start
    for _ in range(EDGE_PASSES):
        centres = measure_court_lines(gradient, result.camera, court)
        if len(centres) < EDGE_MIN_POINTS:
            log.debug("edge refinement skipped: %d line centres located", len(centres))
            break
        top = measure_net_top(gradient, result.camera, court)
        try:
            again = refine_camera(ev, result.camera, K0, **fine, bands_px=bands_px, line_centres=centres, net_top=top)
        except (ValueError, np.linalg.LinAlgError) as exc:
            log.debug("edge refinement failed: %s", exc)
            break
        if again.at_focal_bound or again.score < start.score - 0.02:
            log.debug("edge refinement pass not taken (score %.3f -> %.3f)", start.score, again.score)
            break
        moved = float(np.linalg.norm(again.camera.centre - result.camera.centre))
        result = again
        if moved < FINAL_CONVERGED_M:
            break
    return result


def _keypoint_span(keypoints: Mapping[str, Any]) -> tuple[set[str], set[str]]:
    """The court lines across (along X) and along (Y) that the observed keypoints lie on.

    Keypoints on fewer than two lines each way (e.g. all on one baseline) do not determine a
    camera: a mislabelled court can fit them as well as the right one.
    """
    from caltennis_data.calibration.solve import keypoint_lines

    table = keypoint_lines()
    across = {table[k][0] for k in keypoints if k in table}
    along = {table[k][1] for k in keypoints if k in table}
    return across, along


def _height_prior(placement, sigma_m: float | None) -> tuple[float, float] | None:
    """(tripod height, sigma) of a protocol camera, or None."""
    if placement is None or sigma_m is None:
        return None
    return _tripod_spec()[0], float(sigma_m)


def _placement(camera_id: str):
    try:
        return load_protocol().placement(camera_id)
    except Exception:  # noqa: BLE001 - an unreadable protocol must not stop calibration
        return None


def _search_windows(ev: LineEvidence, K0: np.ndarray, windows, **kw) -> list:
    """Hypotheses pooled over focal windows (``(lo, hi)`` x the focal length of ``K0``), best first."""
    hyps, error = [], None
    for lo, hi in windows:
        mid = float(np.sqrt(lo * hi))
        Kw = K0.copy()
        Kw[0, 0] *= mid
        Kw[1, 1] *= mid
        try:
            hyps += search_hypotheses(ev, Kw, focal_bounds=(lo / mid, hi / mid), **kw)
        except CalibrationError as exc:
            error = error or exc
    if not hyps:
        raise error
    return sorted(hyps, key=lambda h: -h.score)


def calibrate_image(
    image: np.ndarray,
    *,
    camera_id: str,
    prior: IntrinsicsPrior,
    court: CourtModel = COURT,
    fit_k1: bool = False,
    focal_bounds: tuple[float, float] = (0.8, 1.2),
    n_candidates: int = 12,
    n_distinct: int = 4,
    frames_used: Iterable[float] = (),
    evidence: LineEvidence | None = None,
    min_confidence: float = 0.4,
    placement_radius_m: float | None = 8.0,
    principal_point: str | None = None,
    height_prior_sigma_m: float | None = None,
    height_prior_weight: float = 1.0,
    protocol_start: bool = True,
    through_net: bool = True,
    edge_refinement: bool = True,
    height_range_m: tuple[float, float] | None = None,
    focal_windows: tuple[tuple[float, float], ...] | None = None,
) -> CalibrationResult:
    """Calibrate one camera from one (background) RGB image (H, W, 3) uint8.

    Args:
        image: The image, ideally the median background of the recording.
        camera_id: The camera's id; its protocol placement settles the 180-degree symmetry.
        prior: Intrinsics prior (focal length, principal point, source).
        court: Court model (line widths).
        fit_k1: Refine one radial distortion term.
        focal_bounds: Allowed refined focal / prior focal.
        n_candidates: Best hypotheses considered.
        n_distinct: Distinct ones among them refined before choosing.
        frames_used: PTS of the frames behind ``image`` (recorded in the result).
        evidence: Pre-computed line evidence of ``image`` (else detected here).
        min_confidence: Refuse results below this confidence (see :func:`~caltennis_data.calibration.verify.labelling_confidence`).
        placement_radius_m: For a protocol camera id, only consider cameras within this distance
            (horizontally) of the protocol placement (or of its 180-degree twin); None: no limit.
        principal_point: Which principal-point coordinates the final refinement estimates (with a
            Gaussian prior at the prior's, see docs/calibration.md): ``"x"`` (the horizontal one,
            which the court lines constrain), ``"xy"`` or ``"fixed"`` (held at the prior's; also
            ``"centre"``). Default: ``"fixed"`` when ``prior`` has a known principal point, else ``"x"``.
        height_prior_sigma_m: For a protocol camera, a Gaussian prior on the camera height at the
            protocol's tripod height with this standard deviation; None: no prior.
        height_prior_weight: Weight of that prior (see :func:`~caltennis_data.calibration.solve.refine_camera`).
        protocol_start: For a protocol camera id, also refine the camera the protocol prescribes
            (its placement and aim) as one more candidate.
        through_net: When ``evidence`` is not given: detect the lines also where they are seen
            through the net mesh (``detect_lines(mesh_close_px="auto")``), and if that calibration
            fails, retry once with the plain detection; False: the plain detection only.
        focal_windows: Search the hypotheses in each of these focal ranges (f / prior focal
            length) with the prior's focal length moved to the window's centre, and pool them
            (default: one window, ``focal_bounds``). The two line families are told apart by the
            orthogonality of their directions through the focal length, so a long lens needs a
            window near its own focal length (an unknown focal length: several windows).
        height_range_m: Camera heights (metres) a hypothesis may have when the camera id has no
            protocol placement (default 0.3-15 m).
        edge_refinement: End with the refinement against the sub-pixel line centres and net top
            (:mod:`~caltennis_data.calibration.subpixel`) measured where the camera predicts them.

    Raises:
        CalibrationError: When the court is not visible enough, or no hypothesis is good.
    """
    if evidence is None and through_net:
        # The lines seen through the net mesh too (side cameras see the far court through it), and
        # only if that fails, once more with the plain detection, under the same gates. The other
        # order (plain first) cost a second calibration on the cameras that need the mesh, for the
        # same accuracy on the others (72 benchmark cameras, docs/calibration.md).
        kw = dict(
            camera_id=camera_id,
            prior=prior,
            court=court,
            fit_k1=fit_k1,
            focal_bounds=focal_bounds,
            n_candidates=n_candidates,
            n_distinct=n_distinct,
            frames_used=tuple(frames_used),
            min_confidence=min_confidence,
            placement_radius_m=placement_radius_m,
            principal_point=principal_point,
            height_prior_sigma_m=height_prior_sigma_m,
            height_prior_weight=height_prior_weight,
            protocol_start=protocol_start,
            through_net=False,
            edge_refinement=edge_refinement,
            height_range_m=height_range_m,
            focal_windows=focal_windows,
        )
        meshed, plain_detection = detect_lines_through_net(image)
        try:
            return calibrate_image(image, evidence=meshed, **kw)
        except CalibrationError as first:
            plain = plain_detection()
            if int(meshed.mask.sum()) == int(plain.mask.sum()):
                raise
            try:
                return calibrate_image(image, evidence=plain, **kw)
            except CalibrationError:
                raise first from None
    t0 = time.perf_counter()
    H, W = image.shape[:2]
    if (prior.width, prior.height) != (W, H):
        raise UsageError(
            f"camera {camera_id}: the intrinsics prior is for {prior.width}x{prior.height}, the image is {W}x{H}"
        )
    K0 = prior.K
    if principal_point is None:
        principal_point = "fixed" if prior.principal_point is not None else "x"
    if principal_point not in ("x", "xy", "fixed", "centre"):
        raise UsageError(f"camera {camera_id}: principal_point must be 'x', 'xy' or 'fixed', got {principal_point!r}")
    pp_held = principal_point in ("fixed", "centre")
    ev = evidence if evidence is not None else detect_lines(image)
    scale = W / 1920.0

    def bands(px) -> tuple[float, ...]:  # association bands given at 1920 wide, for this image
        return tuple(max(1.5, b * scale) for b in px)

    placement = _placement(camera_id)
    # The protocol id says roughly where the camera stands: labelings that put it somewhere else
    # entirely (e.g. the court squeezed into the net mesh) are not candidates.
    near = (placement.position, placement_radius_m) if placement is not None and placement_radius_m else None
    heights = _height_range(placement) if placement is not None else height_range_m
    search_error: CalibrationError | None = None
    try:
        hyps = _search_windows(
            ev,
            K0,
            focal_windows or (focal_bounds,),
            court=court,
            top_k=n_candidates,
            camera_id=camera_id,
            near=near,
            height_range=heights,
        )
    except CalibrationError as exc:
        if placement is None or not protocol_start:
            raise
        hyps, search_error = [], exc  # the protocol start below may still find the court
    quick: list[SolveResult] = []
    distinct = []
    for h in hyps:  # near-identical starting cameras refine to the same solution: refine one of them
        if not any(_same_solution(h.camera, d.camera, tol_m=1.0, tol_deg=3.0) for d in distinct):
            distinct.append(h)
    for h in distinct[:n_distinct]:
        try:
            quick.append(
                refine_camera(
                    ev,
                    h.camera,
                    K0,
                    court=court,
                    focal_bounds=focal_bounds,
                    fit_k1=False,
                    max_pixels=2000,
                    bands_px=bands((24, 8)),
                )
            )
        except (ValueError, np.linalg.LinAlgError) as exc:  # a degenerate start: skip it
            log.debug("hypothesis refinement failed: %s", exc)
    if placement is not None and protocol_start:
        # One more candidate: the camera the protocol prescribes (placement, aim, prior focal
        # length), refined from wide association bands. It competes with the line hypotheses on
        # the same score and passes the same gates.
        start = Camera.from_look_at(
            placement.position, placement.aim, prior.focal_px, W, H, camera_id=camera_id
        ).with_intrinsics(K0)  # the prior's principal point
        try:
            quick.append(
                refine_camera(
                    ev,
                    start,
                    K0,
                    court=court,
                    focal_bounds=focal_bounds,
                    fit_k1=False,
                    max_pixels=2000,
                    bands_px=bands(PROTOCOL_START_BANDS_PX),
                )
            )
        except (ValueError, np.linalg.LinAlgError) as exc:
            log.debug("protocol-start refinement failed: %s", exc)
        # And the same start with the focal length held at the prior through the wide bands,
        # freed only for the narrow ones: when the far lines are missing, focal length and
        # distance trade off along the grazing lines and the free start can slide to a focal bound.
        try:
            held = refine_camera(
                ev,
                start,
                K0,
                court=court,
                focal_bounds=PRIOR_FOCAL_HOLD,
                fit_k1=False,
                max_pixels=2000,
                bands_px=bands(PROTOCOL_START_BANDS_PX),
            )
            quick.append(
                refine_camera(
                    ev,
                    held.camera,
                    K0,
                    court=court,
                    focal_bounds=focal_bounds,
                    fit_k1=False,
                    max_pixels=2000,
                    bands_px=bands((24, 8)),
                )
            )
        except (ValueError, np.linalg.LinAlgError) as exc:
            log.debug("held-focal protocol-start refinement failed: %s", exc)
    if not quick:
        if search_error is not None:
            raise search_error
        raise CalibrationError(f"camera {camera_id}: none of the {len(hyps)} court hypotheses could be refined")
    if placement is not None and placement_radius_m:
        quick = [r for r in quick if _near_placement(r.camera, placement.position, placement_radius_m)] or quick
    quick.sort(key=lambda r: -(r.score - (1e9 if r.at_focal_bound else 0)))
    best = quick[0]
    # The final refinement's settings (also for the extra passes and the ambiguity re-check).
    fine = dict(
        court=court,
        focal_bounds=focal_bounds,
        fit_k1=fit_k1,
        fit_principal_point=not pp_held,
        min_tape_pixels=0,
        principal_point_axes="xy" if pp_held else principal_point,
        height_prior=_height_prior(placement, height_prior_sigma_m),
        height_prior_weight=height_prior_weight,
    )
    final = refine_camera(ev, best.camera, K0, **fine)
    # The fine bands again from where that ended, until the camera stops moving: along the grazing
    # side-camera lines one pass can stop short (a hard benchmark camera 32 cm off after one pass,
    # 11 cm after two, 2.5 cm after three).
    for _ in range(FINAL_EXTRA_PASSES):
        again = refine_camera(ev, final.camera, K0, **fine, bands_px=bands((6.0, 3.0)))
        moved = float(np.linalg.norm(again.camera.centre - final.camera.centre))
        if again.score < final.score - 1e-3:
            break
        final = again
        if moved < FINAL_CONVERGED_M:
            break
    # Margin to the best *different* solution.
    others = [r for r in quick[1:] if not r.at_focal_bound and not _same_solution(r.camera, best.camera)]
    margin = _margin(best.score, [r.score for r in others])
    # A near tie on the quick (coarse) refinement may be the same labeling not yet converged (e.g.
    # the 180-degree twin 0.6 m off): refine the close competitors like the winner and compare
    # converged solutions; one that converges onto the winner is not a different labeling.
    if margin < AMBIGUITY_RECHECK_MARGIN and others and final.score > 0:
        rechecked = []
        for r in sorted(others, key=lambda r: -r.score):
            if _margin(best.score, [r.score]) >= AMBIGUITY_RECHECK_MARGIN or len(rechecked) >= 2:
                rechecked.append(r.score * final.score / best.score if best.score > 0 else r.score)
                continue
            try:
                full = refine_camera(ev, r.camera, K0, **fine)
            except (ValueError, np.linalg.LinAlgError) as exc:
                log.debug("competitor refinement failed: %s", exc)
                rechecked.append(r.score * final.score / best.score if best.score > 0 else r.score)
                continue
            if full.at_focal_bound or _same_solution(full.camera, final.camera):
                continue
            rechecked.append(full.score)
        margin = _margin(final.score, rechecked)
    for r in quick:
        log.debug(
            "candidate: score %.3f coverage %.3f explained %.3f f/f0 %.3f centre %s",
            r.score,
            r.coverage,
            r.explained,
            r.focal_prior_ratio,
            np.round(r.camera.centre, 2).tolist(),
        )
    who = f"camera {camera_id}"
    max_rmse = float(load_protocol()["calibration"].get("rmse_px_max", 2.0))
    # Scaled to the image for large images; on small ones line positions are no finer than a pixel.
    allowed_rmse = max_rmse * max(1.0, H / 1080.0)

    warnings: list[str] = []
    runner_up = _describe(max(others, key=lambda r: r.score)) if others else "none"

    def gates(final: SolveResult):
        """The quality gates (each failure says why): (camera after the 180-degree convention, flipped,
        confidence, the per-line verification)."""
        cam, flipped = resolve_end_for_end(final.camera, None if placement is None else placement.position)
        try:
            if final.at_focal_bound:
                raise CalibrationError(
                    f"{who}: the refined focal length ({final.focal_prior_ratio:.2f} x the prior {prior.focal_px:.0f} px from "
                    f"{prior.source}) hit its bound {focal_bounds}; the metadata focal length or zoom is wrong, or the lines "
                    "were mismatched. Pass the right focal length, or calibrate manually with --manual"
                )
            if final.n_points < 4 or final.n_lines < 4:
                raise CalibrationError(
                    f"{who}: only {final.n_points} line intersections and {final.n_lines} court lines matched; need the "
                    "baseline and a sideline and at least 4 intersections (aim the camera at the half-court)"
                )
            span_x, span_y = _keypoint_span(final.keypoints)
            if len(span_x) < 2 or len(span_y) < 2:
                raise CalibrationError(
                    f"{who}: the {final.n_points} line intersections found lie on only {len(span_x)} court line(s) across "
                    f"({', '.join(sorted(span_x)) or 'none'}) and {len(span_y)} along ({', '.join(sorted(span_y)) or 'none'}); "
                    "need intersections on two lines each way (e.g. the baseline and the service line, and two sidelines), "
                    "else the fit is not determined; aim the camera at the half-court or calibrate manually with --manual"
                )
            if not np.isfinite(final.rmse_px) or final.rmse_px > allowed_rmse:
                raise CalibrationError(
                    f"{who}: the best court fit has a reprojection RMSE of {final.rmse_px:.2f} px > {allowed_rmse:.2f} px "
                    f"allowed ({max_rmse} px per 1080 lines, never less than {max_rmse} px); the court lines may be hidden "
                    "or the lens distorted"
                )
            if final.coverage < 0.5:
                raise CalibrationError(
                    f"{who}: the best court fit explains only {100 * final.coverage:.0f}% of the court lines it predicts "
                    "in view (need 50%); the lines may be mismatched"
                )
            check = verify_labelling(final.camera, ev, court, image=image)
            if check.missing:
                found = ", ".join(f"{c.name} {100 * c.support:.0f}%" for c in check.lines if c.name in check.missing)
                raise CalibrationError(
                    f"{who}: the best court fit predicts court line(s) in view that the image does not show ({found} of "
                    "their length has line evidence); the labelling is wrong or the lines are hidden. Make more of the "
                    "court visible, give the focal length, or calibrate manually with --manual"
                )
            if check.unexplained_frac > MAX_UNEXPLAINED:
                segs = "; ".join(f"({a[0]:.0f}, {a[1]:.0f})-({b[0]:.0f}, {b[1]:.0f})" for a, b in check.unexplained[:3])
                raise CalibrationError(
                    f"{who}: the best court fit leaves {100 * check.unexplained_frac:.0f}% of the long straight lines inside "
                    f"the court unexplained (image segments {segs}); the labelling is likely wrong (e.g. the net tape "
                    "or a kerb taken for a court line). Make more of the court visible, or calibrate manually with --manual"
                )
            if margin < 0.02:
                raise CalibrationError(
                    f"{who}: two different court labelings explain the lines equally well (score margin "
                    f"{100 * margin:.1f}%): {_describe(final)} vs {runner_up}; more of the court must be in view, "
                    "or calibrate manually with --manual"
                )
            if (
                placement is not None
                and placement_radius_m
                and not _near_placement(cam, placement.position, placement_radius_m)
            ):
                raise CalibrationError(
                    f"{who}: the refined camera stands at ({cam.centre[0]:.1f}, {cam.centre[1]:.1f}) m, more than "
                    f"{placement_radius_m:g} m from its protocol placement; refusing it (check the camera id, or use --manual)"
                )
            warnings[:] = placement_findings(who, cam, placement) if placement is not None else []
            conf = labelling_confidence(check, final.coverage, margin) * _rmse_term(final.rmse_px, H)
            if conf < min_confidence:
                raise CalibrationError(
                    f"{who}: the best court fit is not trustworthy (confidence {conf:.2f} < {min_confidence}: "
                    f"{final.n_points} keypoints, RMSE {final.rmse_px:.2f} px, {100 * final.coverage:.0f}% of the predicted "
                    f"lines found, score margin {100 * margin:.0f}%); more of the court must be in view, or use --manual"
                )
        except CalibrationError as gate_exc:
            if search_error is None:
                raise
            # The line hypotheses had already failed: say why first, then what the protocol start gave.
            detail = str(gate_exc).removeprefix(f"{who}: ")
            raise CalibrationError(
                f"{search_error} (refining from the protocol placement instead: {detail})"
            ) from gate_exc
        return cam, flipped, conf, check

    # The gates apply to the line-pixel fit (the edge refinement must not rescue a fit they refuse:
    # a 45 %-off focal prior's wrong fit crept over the coverage gate once refined on edges) and
    # again to the edge-refined camera.
    cam, flipped, conf, check = gates(final)
    if edge_refinement:
        final = _refine_on_edges(image, ev, final, K0, fine, bands((3.0,)))
        cam, flipped, conf, check = gates(final)
    keypoints = rename_for_twin(final.keypoints, court) if flipped else dict(final.keypoints)
    dist_m = None if placement is None else float(np.hypot(*(cam.centre[:2] - np.asarray(placement.position[:2]))))
    frames = tuple(float(t) for t in frames_used)
    cam = cam.with_quality(
        rmse_px=round(final.rmse_px, 4),
        method="court_lines",
        intrinsics_source=prior.source,
        frames_used=len(frames),
        n_points=final.n_points,
        n_lines=final.n_lines,
        focal_prior_ratio=round(final.focal_prior_ratio, 5),
        confidence=round(conf, 4),
        principal_point_estimated=final.principal_point_estimated,
    )
    return CalibrationResult(
        camera_id=camera_id,
        camera=cam,
        rmse_px=final.rmse_px,
        line_rmse_px=final.line_rmse_px,
        n_points=final.n_points,
        n_lines=final.n_lines,
        focal_prior_ratio=final.focal_prior_ratio,
        confidence=conf,
        method="court_lines",
        intrinsics=prior,
        frames_used=frames,
        end_for_end_flipped=flipped,
        placement_distance_m=dist_m,
        keypoints=keypoints,
        runtime_s=time.perf_counter() - t0,
        warnings=tuple(warnings),
        line_support={
            (twin_line_name(c.name) if flipped else c.name): round(c.support, 3)
            for c in check.lines
            if c.visible_px > 0
        },
        unexplained_frac=check.unexplained_frac,
    )


def _video_prior(
    video_path: Path, width: int, height: int, focal_length_35mm: float | str | None, model: str | None
) -> IntrinsicsPrior:
    """The intrinsics prior of a video: explicit arguments, else its metadata tags, else the default."""
    from caltennis_data.errors import MediaError
    from caltennis_data.media import probe_video

    if focal_length_35mm is None and model is None:
        try:
            info = probe_video(video_path)
            focal_length_35mm, model = info.focal_length_35mm, info.model
        except MediaError as exc:
            log.warning("%s: could not read metadata tags (%s); using the default focal length", video_path, exc)
    return intrinsics_prior(width, height, focal_length_35mm, model)


def calibrate_camera(
    video_path: Pathlike,
    camera_id: str | None = None,
    *,
    frames: int = 9,
    focal_length_35mm: float | str | None = None,
    model: str | None = None,
    principal_point: tuple[float, float] | None = None,
    fit_k1: bool = False,
    court: CourtModel = COURT,
) -> CalibrationResult:
    """Calibrate the camera that recorded ``video_path`` from the court lines.

    Args:
        video_path: The camera's video (never modified).
        camera_id: Its id (default: the file stem, as in a recording folder).
        frames: Number of frames spread over the video for the median background.
        focal_length_35mm: Override the metadata's 35 mm-equivalent focal length.
        model: Override the metadata's phone model.
        principal_point: The camera's known principal point ``(cx, cy)``, pixels of this video
            (e.g. from a checkerboard calibration of the phone); held fixed. Default: the image
            centre, with ``cx`` estimated (see docs/calibration.md).
        fit_k1: Refine one radial distortion term.
        court: Court model.

    Raises:
        CalibrationError: When the camera cannot be calibrated (the message says why).
    """
    t0 = time.perf_counter()
    path = Path(video_path)
    cid = camera_id or path.stem
    imgs, pts = read_spread_frames(path, frames)
    bg = median_background(imgs)
    H, W = bg.shape[:2]
    prior = _video_prior(path, W, H, focal_length_35mm, model).with_principal_point(principal_point)
    res = calibrate_image(bg, camera_id=cid, prior=prior, court=court, fit_k1=fit_k1, frames_used=pts)
    return _with_runtime(res, time.perf_counter() - t0)


def _with_runtime(res: CalibrationResult, runtime: float) -> CalibrationResult:
    from dataclasses import replace

    return replace(res, runtime_s=runtime)


def find_videos(recording_dir: Path) -> dict[str, Path]:
    """Camera id -> video of a recording folder (files named ``<camera_id>.<ext>``, see
    :func:`caltennis_data.recording.discover_videos`)."""
    return open_recording(recording_dir, notes="skip").videos


def _known_principal_point(known, camera_id: str, width: int, height: int) -> tuple[float, float] | None:
    """``(cx, cy)`` of a given principal point or intrinsics calibration (checked against the video's size)."""
    if known is None:
        return None
    if not hasattr(known, "principal_point"):  # a pair of numbers
        try:
            cx, cy = (float(v) for v in known)
        except (TypeError, ValueError):
            raise UsageError(
                f"camera {camera_id}: a principal point is (cx, cy) in pixels or an "
                f"IntrinsicsCalibration, got {known!r}"
            ) from None
        return cx, cy
    if (known.width, known.height) != (width, height):
        raise UsageError(
            f"camera {camera_id}: its intrinsics were measured on {known.width}x{known.height} video, "
            f"but its video here is {width}x{height}; measure them in the recording's format"
        )
    return known.principal_point


def calibrate_recording(
    recording_dir: Pathlike,
    cameras: Iterable[str] | None = None,
    frames: int = 9,
    out_dir: Pathlike | None = None,
    manual: Pathlike | Mapping | None = None,
    *,
    principal_points: Mapping[str, Any] | None = None,
    pictures: bool = True,
    progress: bool = False,
) -> dict[str, CalibrationResult | CalibrationError]:
    """Calibrate every camera of a recording; write ``calib/<camera>.json`` and pictures.

    Args:
        recording_dir: The recording folder (``<camera_id>.mov`` files).
        cameras: Camera ids to calibrate (default: every video).
        frames: Frames per camera for the median background.
        out_dir: Where to write (default ``RECORDING/calib``).
        manual: A manual-points JSON file (or its parsed content, see
            :mod:`caltennis_data.calibration.manual`); cameras it lists are calibrated from it.
        principal_points: Known principal points, camera id -> ``(cx, cy)`` pixels (see
            :func:`calibrate_camera`) or an :class:`~caltennis_data.calibration.checkerboard.IntrinsicsCalibration`
            (its image size must be the video's); the other cameras use the image centre.
        pictures: Also write ``overlay_<camera>.png`` and ``court_diagram.png``.
        progress: Show a progress bar on stderr.

    Returns:
        camera id -> result, or the :class:`CalibrationError` that camera failed with (nothing is
        written for a failed camera; a stale file from an earlier run is removed). The cameras'
        end-for-end choices are settled jointly into one court frame
        (:func:`~caltennis_data.calibration.session_frame.settle_session_frame`); a camera that
        cannot be tied to the others says so in its warnings and ``session_frame`` record.
    """
    from caltennis_data.calibration.manual import calibrate_manual, load_manual_points
    from caltennis_data.calibration.session_frame import declared_placements, settle_session_frame

    rec = Path(recording_dir)
    if not rec.is_dir():
        raise UsageError(f"{rec}: recording folder not found")
    videos = find_videos(rec)
    if not videos:
        raise UsageError(f"{rec}: no videos ({', '.join(VIDEO_SUFFIXES)}) in the recording folder")
    wanted = list(cameras) if cameras is not None else list(videos)
    missing = [c for c in wanted if c not in videos]
    if missing:
        raise UsageError(f"{rec}: no video for camera(s) {missing}; have {sorted(videos)}")
    manual_points = load_manual_points(manual) if manual is not None else {}
    declared = declared_placements(rec)  # a bad session.json "camera_placements" fails before the work
    known_pp = dict(principal_points or {})
    unknown = sorted(set(known_pp) - set(videos))
    if unknown:
        raise UsageError(f"{rec}: principal points given for camera(s) {unknown} with no video; have {sorted(videos)}")
    out = Path(out_dir) if out_dir is not None else rec / CALIB_DIR
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, CalibrationResult | CalibrationError] = {}
    backgrounds: dict[str, np.ndarray] = {}
    it = wanted
    if progress:
        from tqdm import tqdm

        it = tqdm(wanted, desc="calibrate", unit="camera")
    for cid in it:
        video = videos[cid]
        try:
            t0 = time.perf_counter()
            imgs, pts = read_spread_frames(video, frames)
            bg = median_background(imgs)
            backgrounds[cid] = bg
            H, W = bg.shape[:2]
            prior = _video_prior(video, W, H, None, None).with_principal_point(
                _known_principal_point(known_pp.get(cid), cid, W, H)
            )
            if cid in manual_points:
                res = calibrate_manual(manual_points[cid], camera_id=cid, prior=prior, frames_used=pts)
            else:
                res = calibrate_image(bg, camera_id=cid, prior=prior, frames_used=pts)
            results[cid] = _with_runtime(res, time.perf_counter() - t0)
        except CalibrationError as exc:
            results[cid] = exc
            stale = out / f"{cid}.json"
            if stale.exists():
                stale.unlink()
            log.warning("%s", exc)
    # One court frame for the session: each camera's end-for-end twin chosen jointly.
    earlier = [c for c in videos if c not in results and (out / f"{c}.json").is_file()]
    results, _ = settle_session_frame(
        rec, results, videos=videos, backgrounds=backgrounds, earlier=earlier, declared=declared
    )
    for cid, res in results.items():
        if isinstance(res, CalibrationResult):
            res.save(out / f"{cid}.json")
    if pictures:
        from caltennis_data.calibration.report import write_pictures

        write_pictures(results, backgrounds, out)
    return results
