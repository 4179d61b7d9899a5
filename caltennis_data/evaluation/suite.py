"""The full metric suite for one camera pair and one matched person, streamed in chunks.

:func:`pair_metrics` computes every per-frame column of ``per_frame.parquet`` for one chunk of
aligned frames; :func:`stream_pair_metrics` runs it over a long run in chunks with a one-frame
halo on each side (every velocity is a central difference, so one neighbour is all a frame needs),
so memory stays bounded however long the session is. Two worker threads share the chunks (numpy
releases the GIL inside its kernels).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterator

import numpy as np

from caltennis_data._workers import single_threaded_blas
from caltennis_data.evaluation import metrics as M
from caltennis_data.evaluation.consensus import ConsensusParams, consensus_pose, view_deviation
from caltennis_data.evaluation.scene import pose_scene_features
from caltennis_data.geometry import Camera
from caltennis_data.predictions.joints import JointSet, com_weights, get_joint_set

__all__ = ["METRIC_COLUMNS", "SCENE_COLUMNS", "PER_JOINT_KEY", "pair_metrics", "stream_pair_metrics"]

#: per-frame metric columns (SI units: metres, m/s; contact_disagreement is a fraction)
METRIC_COLUMNS = (
    "translation_m",
    "pose_m",
    "mpjpe_m",
    "pa_mpjpe_m",
    "pve_m",
    "foot_vel_mps",
    "foot_height_m",
    "stability_m",
    "stability_xcom_m",
    "stability_a_m",
    "stability_b_m",
    "contact_disagreement",
    "limb_length_m",
    "height_m",
    "betas_l2",
    "consensus_dev_a_m",
    "consensus_dev_b_m",
)
#: key of the (N, J) per-joint pose error (m) in :func:`pair_metrics`' output (``per_joint.parquet``)
PER_JOINT_KEY = "pose_per_joint_m"
#: per-frame scene descriptors (for failure analysis)
SCENE_COLUMNS = (
    "court_x_m",
    "court_y_m",
    "depth_a_m",
    "depth_b_m",
    "cam_dist_a_m",
    "cam_dist_b_m",
    "bbox_h_a_px",
    "bbox_h_b_px",
    "body_height_a_m",
    "body_height_b_m",
    "spread_a_px",
    "spread_b_px",
    "foreshortening_a",
    "foreshortening_b",
)


def _bbox_height_px(joints: np.ndarray, camera: Camera) -> np.ndarray:
    """Height (px) of the projected joints' bounding box; NaN when a joint is behind the camera."""
    if camera.dist:
        v = camera.project(joints)[..., 1]
    else:  # distortion-free: only the image row is needed
        R, t, K = camera.R_w2c, camera.t_w2c, camera.K
        y = joints @ R[1] + t[1]
        z = joints @ R[2] + t[2]
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.where(z > 0, K[1, 1] * y / z + K[1, 2], np.nan)
    with np.errstate(invalid="ignore"):
        return v.max(axis=1) - v.min(axis=1)


def pair_metrics(
    ja: np.ndarray,
    jb: np.ndarray,
    fps: float,
    joint_set: str | JointSet,
    cam_a: Camera | None = None,
    cam_b: Camera | None = None,
    params: M.MetricParams = M.MetricParams(),
    consensus: ConsensusParams = ConsensusParams(),
    betas_a: np.ndarray | None = None,
    betas_b: np.ndarray | None = None,
    verts_a: np.ndarray | None = None,
    verts_b: np.ndarray | None = None,
    floor_a: np.ndarray | None = None,
    floor_b: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Every per-frame metric and scene column for aligned court-frame joints of two views.

    Args:
        ja, jb: (N, J, 3) court frame, consecutive frames of a uniform grid at ``fps``.
        fps: Grid frame rate (Hz).
        joint_set: Joint set of both views.
        cam_a, cam_b: Cameras (consensus, depth, distance, bbox); scene columns are NaN without.
        params, consensus: Metric and consensus parameters.
        betas_a, betas_b: (N, B) shape coefficients, or None.
        verts_a, verts_b: (N, V, 3) court-frame vertices, or None (then ``pve_m`` is NaN).
        floor_a, floor_b: (N,) each view's floor height for the contact test when
            ``params.contact_floor == "view"``; None = estimated from these frames (give them when
            streaming a long run in chunks, computed once over the whole run).

    Returns:
        Column name -> (N,) float64 array (names in :data:`METRIC_COLUMNS`, :data:`SCENE_COLUMNS`),
        and :data:`PER_JOINT_KEY` -> (N, J) per-joint pose error (pelvis-relative, m).
    """
    js = joint_set if isinstance(joint_set, JointSet) else get_joint_set(joint_set)
    ja, jb = M._check_pair(ja, jb)
    n = ja.shape[0]
    nan = np.full(n, np.nan)
    pel = list(params.pelvis_joints(js))
    per_joint = M.pose_error_per_joint(ja, jb, pel)
    out: dict[str, np.ndarray] = {
        "translation_m": M.translation_error(ja, jb, pel),
        "pose_m": per_joint.mean(axis=1),
        "mpjpe_m": M.mpjpe(ja, jb),
        "pa_mpjpe_m": M.pa_mpjpe(ja, jb),
    }
    if verts_a is not None and verts_b is not None:
        out["pve_m"] = M.pve(verts_a, verts_b, M.pelvis_position(ja, pel), M.pelvis_position(jb, pel))
    else:
        out["pve_m"] = nan
    feet = list(js.feet)
    out["foot_vel_mps"] = M.foot_velocity_disagreement(ja, jb, fps, feet)
    out["foot_height_m"] = M.foot_height_disagreement(ja, jb, feet)
    thr = np.array([params.ankle_height_m] * 2 + [params.toe_height_m] * 2)
    if params.contact_floor == "view":
        if floor_a is None:
            floor_a = M.estimate_floor(ja[:, feet, 2], fps, params.floor_window_s)
        if floor_b is None:
            floor_b = M.estimate_floor(jb[:, feet, 2], fps, params.floor_window_s)
    else:
        floor_a = floor_b = None
    ga = M.grounded_mask(ja[:, feet], fps, thr, params.contact_speed_mps, floor_a)
    gb = M.grounded_mask(jb[:, feet], fps, thr, params.contact_speed_mps, floor_b)
    w = com_weights(js, params.com_sex)
    com_a, com_b = M.centre_of_mass(ja, w), M.centre_of_mass(jb, w)
    sa = M.stability_distance(ja, fps, js, params, grounded=ga, com=com_a)
    sb = M.stability_distance(jb, fps, js, params, grounded=gb, com=com_b)
    out["stability_m"] = np.abs(sa - sb)
    out["stability_a_m"], out["stability_b_m"] = sa, sb
    out["stability_xcom_m"] = np.abs(
        M.stability_distance(ja, fps, js, params, xcom=True, grounded=ga, com=com_a)
        - M.stability_distance(jb, fps, js, params, xcom=True, grounded=gb, com=com_b)
    )
    defined = M.contact_defined(ja[:, feet], fps, params.contact_speed_mps, floor_a)
    defined &= M.contact_defined(jb[:, feet], fps, params.contact_speed_mps, floor_b)
    out["contact_disagreement"] = M.contact_fraction(ga, gb, defined)
    shape = M.shape_consistency(ja, jb, js, betas_a, betas_b)
    out["limb_length_m"], out["height_m"], out["betas_l2"] = (
        shape["limb_length_m"],
        shape["height_m"],
        shape["betas_l2"],
    )
    if cam_a is not None and cam_b is not None:
        cons = consensus_pose([ja, jb], [cam_a, cam_b], consensus)
        out["consensus_dev_a_m"] = view_deviation(ja, cons)["mean_m"]
        out["consensus_dev_b_m"] = view_deviation(jb, cons)["mean_m"]
        pelvis_c = M.pelvis_position(cons, pel)
        out["court_x_m"], out["court_y_m"] = pelvis_c[:, 0], pelvis_c[:, 1]
        for tag, cam, j in (("a", cam_a, ja), ("b", cam_b, jb)):
            view = pose_scene_features(j, cam, pel)
            out[f"depth_{tag}_m"] = view["depth"]
            out[f"cam_dist_{tag}_m"] = view["cam_distance"]
            out[f"bbox_h_{tag}_px"] = _bbox_height_px(j, cam)
            out[f"body_height_{tag}_m"] = view["height"]
            out[f"spread_{tag}_px"] = view["joint_spread"]
            out[f"foreshortening_{tag}"] = view["foreshortening"]
    else:
        for c in ("consensus_dev_a_m", "consensus_dev_b_m") + SCENE_COLUMNS:
            out[c] = nan
    out[PER_JOINT_KEY] = per_joint
    return out


def stream_pair_metrics(
    get_chunk: Callable[[int, int], dict], n_frames: int, *, chunk_frames: int = 20000, workers: int = 2, **kw
) -> Iterator[tuple[int, int, dict[str, np.ndarray]]]:
    """Run :func:`pair_metrics` over ``n_frames`` consecutive frames in chunks.

    Args:
        get_chunk: ``get_chunk(start, stop)`` -> keyword arguments of :func:`pair_metrics` for
            frames ``start:stop`` (at least ``ja``, ``jb``; arrays sliced on axis 0).
        n_frames: Total frames of the run.
        chunk_frames: Frames per chunk (plus a one-frame halo each side).
        workers: Threads.
        **kw: Fixed keyword arguments of :func:`pair_metrics` (fps, joint_set, cameras, params).

    Yields:
        (start, stop, columns) in order, columns trimmed to frames ``start:stop``.
    """
    if chunk_frames < 3:
        raise ValueError(f"chunk_frames must be >= 3, got {chunk_frames}")

    def job(start: int) -> tuple[int, int, dict[str, np.ndarray]]:
        stop = min(n_frames, start + chunk_frames)
        lo, hi = max(0, start - 1), min(n_frames, stop + 1)
        arrays = get_chunk(lo, hi)
        if len(arrays["ja"]) != hi - lo or len(arrays["jb"]) != hi - lo:
            raise ValueError(
                f"get_chunk({lo}, {hi}) returned {len(arrays['ja'])}/{len(arrays['jb'])} frames, expected {hi - lo}"
            )
        cols = pair_metrics(**arrays, **kw)
        a, b = start - lo, start - lo + (stop - start)
        trimmed = {k: v[a:b] for k, v in cols.items()}
        return start, stop, trimmed

    starts = range(0, n_frames, chunk_frames)
    if workers <= 1:
        for s in starts:
            yield job(s)
        return
    # Our threads already use the cores; OpenBLAS threads on top of them spin and slow every
    # small matrix product down (measured 1.6x). Limit BLAS to one thread while streaming.
    with single_threaded_blas(), ThreadPoolExecutor(max_workers=workers) as pool:
        pending = []
        for s in starts:
            pending.append(pool.submit(job, s))
            if len(pending) >= 2 * workers:
                yield pending.pop(0).result()
        for f in pending:
            yield f.result()
