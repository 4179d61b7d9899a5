"""Manual calibration fallback: clicked pixels of named court keypoints.

When the automatic calibration fails (the court is hidden, a strange court), a person clicks a few
keypoints on one frame and writes them to a JSON file::

    {"type": "caltennis.manual_points", "schema_version": 1,
     "cameras": {
        "W_01": {"points": {"far_baseline_x_left_doubles": [412.5, 300.0],
                            "far_t": [1210.0, 352.5],
                            "net_post_left_top": [95.0, 210.0], ...},
                 "focal_length_35mm": 24.0}
     }}

* ``points``: keypoint name (any of ``COURT.keypoint_names``: the 14 standard line
  intersections, centre marks, ``net_x_left_doubles``, net-post and singles-stick tops,
  ``net_centre_top``) -> ``[x, y]`` pixel (origin at the centre of the top-left pixel, as in
  OpenCV), in the video's full resolution. Names are in the **court frame** (left = -X, far =
  +Y; see docs/calibration.md for which side each camera id stands on).
* ``focal_length_35mm`` (optional) overrides the metadata prior.
* At least 4 points; with 6 or more the focal length is refined too (off-plane points such as
  net-post tops make that well conditioned).

A single camera may also be given as ``{"type": "caltennis.manual_points", "camera_id": "W_01",
"points": {...}}``. The result has the same outputs as the automatic path, with
``method = "manual"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from caltennis_data._json import read_json_object
from caltennis_data.calibration.result import CalibrationResult
from caltennis_data.calibration.solve import refine_from_points
from caltennis_data.errors import CalibrationError, FormatError
from caltennis_data.geometry.court import COURT, CourtModel
from caltennis_data.geometry.intrinsics import IntrinsicsPrior, intrinsics_prior
from caltennis_data.protocol import load_protocol
from caltennis_data.units import Pathlike

__all__ = ["MANUAL_POINTS_TYPE", "load_manual_points", "calibrate_manual"]

MANUAL_POINTS_TYPE = "caltennis.manual_points"


def load_manual_points(source: Pathlike | Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """Parse a manual-points JSON file (or its content): camera id -> ``{"points": {...}, ...}``.

    Raises:
        FormatError: When the file is missing, not JSON, or does not follow the schema.
    """
    where = "<manual points>"
    if isinstance(source, Mapping):
        data = source
    else:
        path = Path(source)
        where = str(path)
        data = read_json_object(path, "manual points file", error=FormatError)
    if not isinstance(data, Mapping) or data.get("type") != MANUAL_POINTS_TYPE:
        raise FormatError(
            f'{where}: expected a JSON object with "type": "{MANUAL_POINTS_TYPE}" '
            "(see caltennis_data.calibration.manual for the schema)"
        )
    if data.get("schema_version", 1) != 1:
        raise FormatError(f"{where}: manual points schema_version {data['schema_version']} is not supported (1)")
    if "cameras" in data:
        cams = data["cameras"]
    elif "camera_id" in data:
        cams = {data["camera_id"]: {k: v for k, v in data.items() if k not in ("type", "schema_version", "camera_id")}}
    else:
        raise FormatError(f"{where}: needs 'cameras' (camera id -> entry) or 'camera_id' + 'points'")
    if not isinstance(cams, Mapping):
        raise FormatError(f"{where}: 'cameras' must be an object, got {type(cams).__name__}")
    out = {}
    for cid, entry in cams.items():
        if not isinstance(entry, Mapping) or not isinstance(entry.get("points"), Mapping):
            raise FormatError(f"{where}: camera {cid!r} needs a 'points' object (keypoint name -> [x, y])")
        pts = {}
        for name, xy in entry["points"].items():
            if name not in COURT.keypoint_names:
                raise FormatError(
                    f"{where}: camera {cid!r}: unknown keypoint {name!r}; known: {list(COURT.keypoint_names)}"
                )
            try:
                x, y = (float(v) for v in xy)
            except (TypeError, ValueError):
                raise FormatError(f"{where}: camera {cid!r}: point {name!r} must be [x, y], got {xy!r}") from None
            pts[name] = (x, y)
        out[str(cid)] = {**entry, "points": pts, "source": where}
    return out


def _entry_prior(entry: Mapping[str, Any], given: IntrinsicsPrior) -> IntrinsicsPrior:
    """The entry's own focal length (``focal_length_35mm``) as the prior, with the given principal point; else ``given``."""
    if entry.get("focal_length_35mm") is None:
        return given
    W, H = given.width, given.height
    prior = intrinsics_prior(W, H, entry["focal_length_35mm"])
    return IntrinsicsPrior(
        prior.focal_px,
        prior.f35_mm,
        W,
        H,
        "manual",
        str(entry["focal_length_35mm"]),
        principal_point=given.principal_point,
    )


def calibrate_manual(
    entry: Mapping[str, Any],
    *,
    camera_id: str,
    prior: IntrinsicsPrior,
    court: CourtModel = COURT,
    frames_used: Iterable[float] = (),
    focal_bounds: tuple[float, float] = (0.8, 1.2),
) -> CalibrationResult:
    """Calibrate one camera from clicked keypoints (one entry of :func:`load_manual_points`).

    Raises:
        CalibrationError: Too few points, points outside the image, or a poor fit.
    """
    prior = _entry_prior(entry, prior)
    W, H = prior.width, prior.height
    pts = dict(entry["points"])
    who = f"camera {camera_id} (manual points)"
    if len(pts) < 4:
        raise CalibrationError(
            f"{who}: only {len(pts)} points given; need at least 4 named keypoints "
            "(6 or more to refine the focal length)"
        )
    names = list(pts)
    px = np.array([pts[n] for n in names], float)
    outside = [n for n, (x, y) in zip(names, px) if not (-0.5 <= x <= W - 0.5 and -0.5 <= y <= H - 0.5)]
    if outside:
        raise CalibrationError(
            f"{who}: points {outside} lie outside the {W}x{H} image; clicks must be in full-resolution pixels"
        )
    world = court.keypoints(names)
    planar = np.allclose(world[:, 2], 0)
    fit_focal = len(pts) >= 6
    try:
        cam, rmse, ratio = refine_from_points(
            world, px, prior.K, W, H, focal_bounds=focal_bounds, fit_focal=fit_focal, camera_id=camera_id
        )
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise CalibrationError(f"{who}: the points do not determine a camera ({exc}); check the names") from exc
    if cam.centre[2] <= 0:
        raise CalibrationError(
            f"{who}: the points put the camera below the court; names are probably "
            "mirrored (left/right or near/far swapped)"
        )
    rmse_1080 = rmse * 1080.0 / H
    max_rmse = 2.0 * float(load_protocol()["calibration"].get("rmse_px_max", 2.0))  # clicks are coarser
    if rmse_1080 > max_rmse:
        raise CalibrationError(
            f"{who}: the clicked points fit with an RMSE of {rmse:.2f} px ({rmse_1080:.2f} px "
            f"at 1080p) > {max_rmse}; a point is misnamed or misplaced"
        )
    if fit_focal and (ratio <= focal_bounds[0] + 1e-3 or ratio >= focal_bounds[1] - 1e-3):
        raise CalibrationError(
            f"{who}: the refined focal length ({ratio:.2f} x the prior) hit its bound; a point "
            "is misnamed, or give focal_length_35mm"
        )
    conf = float(np.exp(-0.5 * (rmse_1080 / 1.5) ** 2) * min(1.0, len(pts) / 6.0) * (0.9 if planar else 1.0))
    placement = load_protocol().placement(camera_id)
    dist_m = None if placement is None else float(np.hypot(*(cam.centre[:2] - np.asarray(placement.position[:2]))))
    frames = tuple(float(t) for t in frames_used)
    cam = cam.with_quality(
        rmse_px=round(rmse, 4),
        method="manual",
        intrinsics_source=prior.source,
        frames_used=len(frames),
        n_points=len(pts),
        n_lines=0,
        focal_prior_ratio=round(ratio, 5),
        confidence=round(conf, 4),
    )
    return CalibrationResult(
        camera_id=camera_id,
        camera=cam,
        rmse_px=rmse,
        line_rmse_px=float("nan"),
        n_points=len(pts),
        n_lines=0,
        focal_prior_ratio=ratio,
        confidence=conf,
        method="manual",
        intrinsics=prior,
        frames_used=frames,
        placement_distance_m=dist_m,
        keypoints={n: tuple(map(float, p)) for n, p in zip(names, px)},
    )
