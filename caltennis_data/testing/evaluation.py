"""Synthetic multi-view predictions with known truth, for evaluation tests, benchmarks and examples.

:func:`make_eval_session` simulates tennis motion (:func:`caltennis_data.synth.motion.simulate_motion`),
places the protocol's cameras (:func:`caltennis_data.synth.scene.layout_cameras`), gives each
camera its own clock (offset, PTS) and turns the truth into per-camera :class:`Predictions` in the
camera frame with a chosen error profile:

* ``"perfect"``: the truth itself;
* ``"depth"``: a smooth random error along each camera's viewing ray (std ``depth_sigma_m``)
  plus small isotropic joint noise (``joint_sigma_m``), the dominant monocular failure;
* ``"iid"``: independent isotropic noise per joint and frame.

Nothing here is read by library code paths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from caltennis_data.geometry import Camera
from caltennis_data.predictions.format import Predictions
from caltennis_data.synth.motion import interpolate, simulate_motion
from caltennis_data.synth.scene import layout_cameras
from caltennis_data.synth.skeleton import random_body_shape

__all__ = ["EvalSession", "make_eval_session", "eval_session_for", "noisy_predictions"]


@dataclass
class EvalSession:
    """A synthetic session for evaluation tests.

    Attributes:
        session_id: Its id.
        cameras: camera id -> Camera.
        offsets_s: camera id -> clock offset (session = pts + offset).
        pts: camera id -> (F,) per-frame PTS.
        truth_time_s, truth_joints: the motion grid and (P, T, 24, 3) court-frame truth.
    """

    session_id: str
    cameras: dict[str, Camera]
    offsets_s: dict[str, float]
    pts: dict[str, np.ndarray]
    truth_time_s: np.ndarray
    truth_joints: np.ndarray

    def truth_at(self, times: np.ndarray, player: int = 0) -> np.ndarray:
        """(N, 24, 3) court-frame truth of ``player`` at session ``times``."""
        return interpolate(self.truth_time_s, self.truth_joints[player], np.asarray(times, float), axis=0)


def make_eval_session(duration_s: float = 4.0, n_players: int = 1, n_cameras: int = 2, fps: float = 60.0,
                      seed: int = 0, session_id: str = "synth_eval") -> EvalSession:
    """A simulated session with ``n_cameras`` of the protocol layout and independent clocks."""
    rng = np.random.default_rng(seed)
    shapes = [random_body_shape(rng) for _ in range(n_players)]
    motion = simulate_motion(shapes, -1.0, duration_s + 1.0, seed=seed)
    cams = layout_cameras(n_cameras, (640, 360), rng)
    cameras, offsets, pts = {}, {}, {}
    for cam in cams:
        cameras[cam.camera_id] = cam
        offsets[cam.camera_id] = float(rng.uniform(-0.5, 0.5))
        start = float(rng.uniform(0.0, 0.2))
        n = int(duration_s * fps)
        pts[cam.camera_id] = start + np.arange(n) / fps - offsets[cam.camera_id] + 0.0
    return EvalSession(session_id, cameras, offsets, pts, motion.time_s, motion.joints)


def eval_session_for(cameras: dict[str, Camera], offsets_s: dict[str, float], pts: dict[str, np.ndarray], *,
                     n_players: int = 1, seed: int = 0, session_id: str = "synth_eval") -> EvalSession:
    """Simulated motion for given cameras and clocks (e.g. those of a packed test recording)."""
    rng = np.random.default_rng(seed)
    shapes = [random_body_shape(rng) for _ in range(n_players)]
    times = np.concatenate([np.asarray(pts[c], float) + offsets_s[c] for c in cameras])
    motion = simulate_motion(shapes, float(times.min()) - 1.0, float(times.max()) + 1.0, seed=seed)
    return EvalSession(session_id, dict(cameras), dict(offsets_s), {c: np.asarray(pts[c], float) for c in cameras},
                       motion.time_s, motion.joints)


def noisy_predictions(sess: EvalSession, profile: str = "depth", *, model: str = "synthetic",
                      depth_sigma_m: float = 0.3, joint_sigma_m: float = 0.02, seed: int = 0,
                      joint_set: str = "smpl24") -> dict[str, Predictions]:
    """Per-camera predictions of every player (track id = player index) with an error profile."""
    if profile not in ("perfect", "depth", "iid"):
        raise ValueError(f"profile must be 'perfect', 'depth' or 'iid', got {profile!r}")
    rng = np.random.default_rng(seed)
    out = {}
    P = sess.truth_joints.shape[0]
    for cid, cam in sess.cameras.items():
        pts = sess.pts[cid]
        t = pts + sess.offsets_s[cid]
        rows_j, rows_f, rows_t, rows_p = [], [], [], []
        for p in range(P):
            truth = sess.truth_at(t, p)
            jc = cam.world_to_camera(truth)
            if profile == "depth":
                # smooth depth error: random walk low-passed over ~0.5 s, scaled to depth_sigma_m
                n = len(t)
                k = max(1, int(0.5 / np.median(np.diff(t))))
                raw = rng.normal(size=n + k)
                smooth = np.convolve(raw, np.ones(k) / k, mode="valid")[:n]
                smooth = smooth / (smooth.std() + 1e-12) * depth_sigma_m
                ray = jc[:, :1] / np.linalg.norm(jc[:, :1], axis=-1, keepdims=True)  # pelvis ray
                # joint noise low-passed over ~0.1 s (models are temporally smooth), std joint_sigma_m
                kj = max(1, int(0.1 / np.median(np.diff(t))))
                jn = rng.normal(size=(n + kj - 1,) + jc.shape[1:])
                jn = np.apply_along_axis(lambda x: np.convolve(x, np.ones(kj) / np.sqrt(kj), mode="valid"), 0, jn)
                jc = jc + smooth[:, None, None] * ray + joint_sigma_m * jn[:n]
            elif profile == "iid":
                jc = jc + rng.normal(scale=joint_sigma_m, size=jc.shape)
            rows_j.append(jc)
            rows_f.append(np.arange(len(t)))
            rows_t.append(pts)
            rows_p.append(np.full(len(t), p))
        order = np.lexsort((np.concatenate(rows_p), np.concatenate(rows_f)))
        out[cid] = Predictions(model, "test", sess.session_id, cid, joint_set,
                               frame_index=np.concatenate(rows_f)[order], track_id=np.concatenate(rows_p)[order],
                               joints_cam=np.concatenate(rows_j)[order], pts_s=np.concatenate(rows_t)[order])
    return out


def view_joints_on_grid(pred: Predictions, sess: EvalSession, times: np.ndarray, track_id: int) -> np.ndarray:
    """Court-frame joints of one track of ``pred`` at session ``times`` (the pipeline's alignment)."""
    from caltennis_data.evaluation.align import prepare_view

    view = prepare_view(pred, sess.cameras[pred.camera_id], sess.offsets_s[pred.camera_id],
                        video_pts_s=sess.pts[pred.camera_id])
    return view.tracks[track_id].at(times, max_gap_s=view.max_gap_s)[0]


def truth_comparison(result, sess: EvalSession, preds: dict[str, Predictions], fps: float) -> dict[str, dict]:
    """Each distance metric's cross-view value next to the true error of the same predictions.

    Rows of ``result`` are matched to truth by track id = player index (as in
    :func:`noisy_predictions`). For each metric: ``consistency`` (mean cross-view value),
    ``true_a`` / ``true_b`` (mean error of each view against the truth, same frames and
    definition), ``half_consistency`` and ``bound_holds`` (half the disagreement <= mean true error).
    """
    from caltennis_data.evaluation import metrics as M

    fns = {
        "translation_m": lambda x, y: M.translation_error(x, y),
        "pose_m": lambda x, y: M.pose_error(x, y),
        "mpjpe_m": lambda x, y: M.mpjpe(x, y),
        "pa_mpjpe_m": lambda x, y: M.pa_mpjpe(x, y),
        "foot_vel_mps": lambda x, y: M.foot_velocity_disagreement(x, y, fps),
        "foot_height_m": lambda x, y: M.foot_height_disagreement(x, y),
    }
    cons = {k: [] for k in fns}
    ta = {k: [] for k in fns}
    tb = {k: [] for k in fns}
    for chunk in result.chunks:
        ca, cb = str(chunk["camera_a"][0]), str(chunk["camera_b"][0])
        trk_a, trk_b = int(chunk["track_a"][0]), int(chunk["track_b"][0])
        t = chunk["time_s"]
        ja = view_joints_on_grid(preds[ca], sess, t, trk_a)
        jb = view_joints_on_grid(preds[cb], sess, t, trk_b)
        truth = sess.truth_at(t, trk_a)
        for k, f in fns.items():
            c = chunk[k]
            ea, eb = f(ja, truth), f(jb, truth)
            ok = np.isfinite(c) & np.isfinite(ea) & np.isfinite(eb)
            cons[k].append(c[ok])
            ta[k].append(ea[ok])
            tb[k].append(eb[ok])
    out = {}
    for k in fns:
        c, a, b = (np.concatenate(v[k]) if v[k] else np.zeros(0) for v in (cons, ta, tb))
        true_mean = 0.5 * (a.mean() + b.mean()) if a.size else float("nan")
        out[k] = {"consistency": float(c.mean()) if c.size else float("nan"), "true_a": float(a.mean()) if a.size else float("nan"),
                  "true_b": float(b.mean()) if b.size else float("nan"), "half_consistency": float(c.mean() / 2) if c.size else float("nan"),
                  "bound_holds": bool(c.size and c.mean() / 2 <= true_mean + 1e-12), "n_frames": int(c.size)}
    return out
