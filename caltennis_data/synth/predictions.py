"""Synthetic monocular model outputs with a documented error structure.

``synthesize_predictions`` turns a synthetic session's truth into one prediction file per camera
(the format of :mod:`caltennis_data.predictions`: joints in **that camera's frame**, SMPL-24
order, ``frame_index`` + ``pts_s`` + ``track_id``, per-joint confidences and a 10-value shape
vector in ``betas``). Every error term is independent per (camera, player) -- each video is
processed by its own monocular model run -- and is drawn from ``seed``.

Error terms (parameters of :class:`PredictionProfile`, all in metres / seconds):

``depth_bias_rel``, ``depth_drift_rel``, ``depth_power``
    Translation of the whole body along the camera ray through the true pelvis by
    ``(b + w(t)) * z * (z / 10 m) ** (depth_power - 1)`` where ``z`` is the pelvis depth,
    ``b ~ N(0, depth_bias_rel)`` per track and ``w(t)`` a slow drift (two sinusoids with periods
    3-9 s, RMS ``depth_drift_rel``). ``depth_power = 1``: error proportional to distance;
    ``2``: growing with the square of distance.
``jitter_m``
    Per-frame, per-joint Gaussian noise (temporally white).
``extremity_m``
    Extra slowly-varying error (AR(1), 0.2 s time constant) on wrists/hands (x1) and
    ankles/toes (x0.8): pose errors concentrate in the hands and feet.
``shape_bias_rel``
    Per-view scale of the body about its pelvis (``1 + N(0, shape_bias_rel)``), so heights and
    limb lengths disagree between views; ``betas`` carries the truth's ``betas_like`` plus a
    per-view bias of the same relative size.
``float_bias_m``, ``float_drift_m``
    Vertical (court up) offset of the whole body: feet float (+) or sink (-), per-view bias plus a
    slow drift.
``id_switches_per_min``, ``breaks_per_min``, ``missing_frac``
    Identity switches (two tracks swap ids from a random frame on), trajectory breaks (0.1-0.5 s
    gap, then a new track id) and randomly missing frames; players whose pelvis is outside the
    image are not reported when ``drop_out_of_view``; with ``renumber_tracks`` the model's
    track ids are a random numbering from 1 (else track id = player index).

Profiles (:data:`PREDICTION_PROFILES`):

* ``perfect`` -- the truth in each camera's frame, every frame, track id = player index:
  metrics computed against the truth must give exactly 0.
* ``realistic`` -- all terms at levels like those reported for current monocular models
  (depth 5 % of distance bias + 3 % drift, 6 mm jitter, 3 cm extremities, 3 % shape bias,
  +-3 cm float, ~1 ID switch and 1.5 breaks per minute, 2 % missing frames).
* ``depth_heavy`` -- as realistic, with ``depth_power = 2`` and larger depth terms: the depth
  error grows strongly with distance (for the failure analysis).
* ``no_depth`` -- as realistic with every depth term 0 (pose, shape, float, ID errors only).
* ``jitter_only`` -- only per-frame jitter (for smoothness metrics).

The model's camera. A real monocular model predicts under the intrinsics it assumes, not the
recording's. ``model_camera`` chooses what the synthetic model assumed: ``"true"`` (the true
camera's intrinsics, recorded explicitly in the file), or a rule of
:data:`~caltennis_data.predictions.model_camera.INTRINSICS_RULES` (``"diagonal"``: WHAM, GVHMR;
``"max_side"``: TRAM, PromptHMR, GENMO). Its output (errors included) is then re-expressed from
the true camera to the assumed intrinsics with
:func:`~caltennis_data.predictions.model_camera.reexpress` -- same pixels, depth scaled by the focal
ratio, metric size kept -- which is how a perfect model that believes another focal length would
place the body. ``as_format`` writes the files in a model's native layout
(:mod:`caltennis_data.synth.native`) under that model's own rule.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from caltennis_data.errors import FormatError, UsageError
from caltennis_data.geometry import Camera
from caltennis_data.predictions import Predictions, save_predictions
from caltennis_data.predictions.model_camera import INTRINSICS_RULES, reexpress, rule_K
from caltennis_data.recording import SESSION_NOTES, read_session_notes
from caltennis_data.synth.native import NATIVE_FORMATS, native_camera, native_view, write_native
from caltennis_data.synth.skeleton import J
from caltennis_data.synth.truth import Truth, write_json
from caltennis_data.units import Pathlike

__all__ = [
    "PredictionProfile",
    "PREDICTION_PROFILES",
    "synthesize_predictions",
    "predictions_for_camera",
    "MODEL_CAMERAS",
    "OUTPUT_FORMATS",
]

#: what a synthetic model may assume about its camera (module docstring)
MODEL_CAMERAS = ("true",) + tuple(INTRINSICS_RULES)
#: ``as_format`` values: ours or a model's native layout
OUTPUT_FORMATS = ("ours",) + tuple(NATIVE_FORMATS)


@dataclass(frozen=True)
class PredictionProfile:
    """Parameters of the synthetic error model (see the module docstring)."""

    name: str
    depth_bias_rel: float = 0.0
    depth_drift_rel: float = 0.0
    depth_power: float = 1.0
    jitter_m: float = 0.0
    extremity_m: float = 0.0
    shape_bias_rel: float = 0.0
    float_bias_m: float = 0.0
    float_drift_m: float = 0.0
    id_switches_per_min: float = 0.0
    breaks_per_min: float = 0.0
    missing_frac: float = 0.0
    drop_out_of_view: bool = False
    renumber_tracks: bool = False

    def to_dict(self) -> dict:
        return {"type": "caltennis.synth_prediction_profile", **asdict(self)}


_REALISTIC = PredictionProfile(
    "realistic",
    depth_bias_rel=0.05,
    depth_drift_rel=0.03,
    depth_power=1.0,
    jitter_m=0.006,
    extremity_m=0.03,
    shape_bias_rel=0.03,
    float_bias_m=0.03,
    float_drift_m=0.015,
    id_switches_per_min=1.0,
    breaks_per_min=1.5,
    missing_frac=0.02,
    drop_out_of_view=True,
    renumber_tracks=True,
)

#: name -> profile
PREDICTION_PROFILES: Mapping[str, PredictionProfile] = {
    "perfect": PredictionProfile("perfect"),
    "realistic": _REALISTIC,
    "depth_heavy": replace(_REALISTIC, name="depth_heavy", depth_bias_rel=0.08, depth_drift_rel=0.05, depth_power=2.0),
    "no_depth": replace(_REALISTIC, name="no_depth", depth_bias_rel=0.0, depth_drift_rel=0.0),
    "jitter_only": PredictionProfile("jitter_only", jitter_m=0.01),
}

_HANDS = [J["left_wrist"], J["right_wrist"], J["left_hand"], J["right_hand"]]
_FEET = [J["left_ankle"], J["right_ankle"], J["left_foot"], J["right_foot"]]


def _slow(t: np.ndarray, rng: np.random.Generator, rms: float) -> np.ndarray:
    """Two random sinusoids with periods 3-9 s, total RMS ``rms``."""
    if rms == 0:
        return np.zeros_like(t)
    out = np.zeros_like(t)
    for _ in range(2):
        period = rng.uniform(3.0, 9.0)
        out += np.sin(2 * np.pi * t / period + rng.uniform(0, 2 * np.pi))
    return out * rms  # each sinusoid has RMS 1/sqrt(2); two of them: RMS 1


def _ar1(n: int, dt: np.ndarray, tau: float, sigma: float, rng: np.random.Generator, shape: tuple) -> np.ndarray:
    out = np.zeros((n,) + shape)
    if sigma == 0 or n == 0:
        return out
    x = rng.normal(0, sigma, shape)
    for i in range(n):
        a = np.exp(-dt[i] / tau) if i else 0.0
        x = a * x + np.sqrt(1 - a * a) * rng.normal(0, sigma, shape)
        out[i] = x
    return out


def _model_camera_fields(cam: Camera, model_camera: str | dict) -> dict:
    if isinstance(model_camera, dict):
        return model_camera
    if model_camera == "true":
        return {"model_intrinsics": "explicit", "model_K": np.array(cam.K), "model_image_size": cam.image_size}
    if model_camera not in INTRINSICS_RULES:
        raise UsageError(f"unknown model camera {model_camera!r}; choose one of {list(MODEL_CAMERAS)}")
    return {"model_intrinsics": model_camera, "model_K": None, "model_image_size": None}


def predictions_for_camera(
    truth: Truth, camera_id: str, profile: PredictionProfile, model: str, seed: int, model_camera: str | dict = "true"
) -> Predictions:
    """The synthetic model's outputs for one camera (a :class:`~caltennis_data.predictions.Predictions`).

    ``model_camera``: ``"true"``, a rule name, or the model-camera fields of
    :func:`caltennis_data.synth.native.native_camera` (module docstring).
    """
    cam = truth.camera(camera_id)
    mc = _model_camera_fields(cam, model_camera)
    K_model = (
        mc["model_K"] if mc["model_intrinsics"] == "explicit" else rule_K(mc["model_intrinsics"], cam.width, cam.height)
    )
    assumed = None if (mc["model_intrinsics"] == "explicit" and np.array_equal(K_model, cam.K)) else K_model
    fr = truth.frames(camera_id)
    st, pts, fidx = fr["session_time_s"], fr["pts_s"], fr["frame_index"]
    world = truth.joints_at(st)  # (P, N, 24, 3)
    shapes = truth.shapes()
    cam_index = truth.camera_ids.index(camera_id)
    track_of, keep = _tracking(profile, world.shape[0], st, np.random.default_rng([seed, cam_index, 0x1D]))
    rows = []
    for p in range(world.shape[0]):
        rng = np.random.default_rng([seed, cam_index, p, 0xE77])
        rows.append(_player_rows(profile, cam, world[p], st, shapes[p], assumed, keep[p], track_of[p], fidx, rng))
    f = np.concatenate([r.frame_index for r in rows]) if rows else np.zeros(0, np.int64)
    t = np.concatenate([r.track_id for r in rows]) if rows else np.zeros(0, np.int64)
    order = np.lexsort((t, f))
    pts_by_frame = dict(zip(fidx.tolist(), pts.tolist()))
    return Predictions(
        model=model,
        model_version=f"synthetic/{profile.name}/seed{seed}",
        session_id=truth.session_id,
        camera_id=camera_id,
        joint_set="smpl24",
        frame_index=f[order],
        track_id=t[order],
        joints_cam=np.concatenate([r.joints for r in rows])[order],
        pts_s=np.array([pts_by_frame[i] for i in f[order]], float),
        joint_conf=np.concatenate([r.conf for r in rows])[order],
        betas=np.concatenate([r.betas for r in rows])[order],
        intrinsics_source=f"synthetic model assuming the {model_camera if isinstance(model_camera, str) else 'native'} "
        "camera",
        **mc,
    )


def _tracking(
    profile: PredictionProfile, P: int, st: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(track id, reported) per player and frame, both (P, N): the model's numbering, trajectory
    breaks, identity switches and missing frames."""
    N = len(st)
    track_of = np.tile(np.arange(P)[:, None], (1, N))  # (P, N) track id per player per frame
    keep = np.ones((P, N), bool)
    if profile.renumber_tracks:
        perm = rng.permutation(P) + 1  # models number people from 1 in their own order
        track_of = np.tile(perm[:, None], (1, N))
    duration_min = max((st[-1] - st[0]) / 60.0, 1e-9)
    next_id = P + 1
    for p in range(P):
        n_breaks = rng.poisson(profile.breaks_per_min * duration_min)
        for _ in range(n_breaks):
            i0 = int(rng.integers(0, N))
            gap = int(np.searchsorted(st, st[i0] + rng.uniform(0.1, 0.5)))
            keep[p, i0:gap] = False
            track_of[p, gap:] = next_id
            next_id += 1
    if P >= 2:
        for _ in range(rng.poisson(profile.id_switches_per_min * duration_min)):
            i0 = int(rng.integers(0, N))
            a, b = rng.choice(P, 2, replace=False)
            ta, tb = track_of[a, i0:].copy(), track_of[b, i0:].copy()
            track_of[a, i0:], track_of[b, i0:] = tb, ta
    if profile.missing_frac > 0:
        keep &= ~(rng.random(N) < profile.missing_frac)[None, :]
    return track_of, keep


@dataclass(frozen=True)
class _PlayerRows:
    """One player's reported rows (frames where the model saw them)."""

    frame_index: np.ndarray
    track_id: np.ndarray
    joints: np.ndarray
    conf: np.ndarray
    betas: np.ndarray


def _player_rows(
    profile: PredictionProfile,
    cam: Camera,
    world: np.ndarray,
    st: np.ndarray,
    shape: dict,
    assumed: np.ndarray | None,
    keep: np.ndarray,
    track_of: np.ndarray,
    fidx: np.ndarray,
    rng: np.random.Generator,
) -> _PlayerRows:
    """One player's outputs: the truth ``world`` (N, 24, 3) with the profile's errors, in the
    camera's frame (re-expressed to the ``assumed`` intrinsics), on the frames it is reported."""
    out, dz = _with_errors(profile, cam, world, st, rng)
    if assumed is not None:  # the same image seen through the intrinsics the model assumes
        hips = out[:, [J["left_hip"], J["right_hip"]]].mean(axis=1)
        out = reexpress(out, hips, cam, assumed)
    conf = np.ones((len(st), 24))
    if profile.extremity_m or profile.depth_bias_rel or profile.depth_drift_rel:
        conf[:, _HANDS] = 0.6
        conf[:, _FEET] = 0.7
        conf = np.clip(conf - 0.01 * np.abs(dz)[:, None], 0.05, 1.0)
    visible = keep.copy()
    if profile.drop_out_of_view:
        uv = cam.project(world[:, J["pelvis"]])
        inside = (
            np.isfinite(uv).all(1)
            & (uv[:, 0] >= 0)
            & (uv[:, 0] <= cam.width - 1)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] <= cam.height - 1)
        )
        visible &= inside
    betas_true = np.asarray(shape["betas_like"], float)
    betas = betas_true + rng.normal(0, 1.0, 10) * (profile.shape_bias_rel / 0.03 if profile.shape_bias_rel else 0.0)
    idx = np.flatnonzero(visible)
    return _PlayerRows(fidx[idx], track_of[idx], out[idx], conf[idx], np.tile(betas, (len(idx), 1)))


def _with_errors(
    profile: PredictionProfile, cam: Camera, world: np.ndarray, st: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(joints (N, 24, 3) in the camera frame with depth, shape, float, extremity and jitter errors,
    depth error (N,) of the pelvis)."""
    N = len(st)
    dt = np.diff(st, prepend=st[0])
    up_cam = cam.R_w2c @ np.array([0.0, 0.0, 1.0])
    jc = cam.world_to_camera(world)  # (N, 24, 3)
    pel = jc[:, J["pelvis"]]
    z = pel[:, 2]
    ray = pel / np.linalg.norm(pel, axis=1, keepdims=True)
    # depth: along the ray through the pelvis
    b = rng.normal(0, profile.depth_bias_rel)
    w = _slow(st, rng, profile.depth_drift_rel)
    dz = (b + w) * z * np.power(np.maximum(z, 1e-3) / 10.0, profile.depth_power - 1.0)
    out = jc + (dz[:, None] * ray)[:, None, :]
    # per-view shape bias: scale about the pelvis
    scale = 1.0 + rng.normal(0, profile.shape_bias_rel)
    pel_new = out[:, J["pelvis"]][:, None, :]
    out = pel_new + (out - pel_new) * scale
    # floating / sinking feet: vertical offset in the court frame
    fz = rng.normal(0, profile.float_bias_m) + _slow(st, rng, profile.float_drift_m)
    out = out + fz[:, None, None] * up_cam[None, None, :]
    # extremities and jitter
    if profile.extremity_m:
        ext = _ar1(N, dt, 0.2, profile.extremity_m, rng, (8, 3))
        out[:, _HANDS] += ext[:, :4]
        out[:, _FEET] += 0.8 * ext[:, 4:]
    if profile.jitter_m:
        out = out + rng.normal(0, profile.jitter_m, out.shape)
    return out, dz


def synthesize_predictions(
    recording: Pathlike,
    truth_dir: Pathlike,
    out_dir: Pathlike,
    model: str = "synthetic",
    profile: str | PredictionProfile = "realistic",
    seed: int = 0,
    *,
    as_format: str = "ours",
    model_camera: str | None = None,
) -> dict[str, Path]:
    """Write synthetic predictions for every camera of a synthetic recording.

    Args:
        recording: The recording folder (its ``session.json`` names the session).
        truth_dir: Its truth sidecar.
        out_dir: Prediction folder; files go to ``out_dir/<session_id>/<camera_id>.npz`` and
            ``out_dir/model.json`` names the model.
        model: Model name stored in the files (ours; a native layout names its own model).
        profile: A name in :data:`PREDICTION_PROFILES` or a :class:`PredictionProfile`.
        seed: Seed of the errors.
        as_format: ``"ours"`` (``out_dir/<session_id>/<camera_id>.npz``) or a native layout of
            :data:`~caltennis_data.synth.native.NATIVE_FORMATS`
            (``out_dir/<session_id>/<camera_id>/<the model's files>``, for ``--model-format``).
        model_camera: What the model assumed (:data:`MODEL_CAMERAS`); default ``"true"`` for
            ours, and the model's own rule for a native layout (which is the only choice there).

    Returns:
        camera id -> written file (the first file of a native layout's camera folder).
    """
    if as_format not in OUTPUT_FORMATS:
        raise UsageError(f"unknown output format {as_format!r}; choose one of {list(OUTPUT_FORMATS)}")
    if as_format != "ours" and model_camera not in (None, "native"):
        raise UsageError(
            f"--as {as_format} writes predictions under that model's own camera rule; "
            "--model-camera applies to --as ours only"
        )
    if isinstance(profile, str):
        if profile not in PREDICTION_PROFILES:
            raise UsageError(f"unknown prediction profile {profile!r}; choose one of {sorted(PREDICTION_PROFILES)}")
        prof = PREDICTION_PROFILES[profile]
    else:
        prof = profile
    truth = Truth(truth_dir)
    notes_path = Path(recording) / SESSION_NOTES
    if not notes_path.is_file():
        raise FormatError(f"{notes_path}: missing; pass the synthetic recording folder")
    notes = read_session_notes(notes_path)
    if notes.session_id != truth.session_id:
        raise UsageError(
            f"{notes_path}: session {notes.session_id!r} does not match the truth in {truth_dir} "
            f"({truth.session_id!r}); pass the truth folder of this recording"
        )
    out = Path(out_dir)
    written = {}
    for cid in truth.camera_ids:
        if as_format == "ours":
            pred = predictions_for_camera(truth, cid, prof, model, seed, model_camera or "true")
            written[cid] = save_predictions(pred, out / truth.session_id / f"{cid}.npz")
            continue
        cam = truth.camera(cid)
        native_model = NATIVE_FORMATS[as_format][0]
        pred = predictions_for_camera(truth, cid, prof, native_model, seed, native_camera(as_format, *cam.image_size))
        view = native_view(pred, as_format, n_frames=len(truth.frames(cid)["frame_index"]))
        written[cid] = write_native(view, as_format, out / truth.session_id / cid)[0]
    name = model if as_format == "ours" else NATIVE_FORMATS[as_format][0]
    write_json(
        out / "model.json",
        {
            "model": name,
            "model_version": f"synthetic/{prof.name}/seed{seed}",
            "profile": prof.to_dict(),
            "joint_set": "smpl24",
            "format": as_format,
            "model_camera": model_camera or ("true" if as_format == "ours" else "native"),
        },
    )
    return written
