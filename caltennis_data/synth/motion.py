"""Tennis-like motion for the synthetic players: rallies, split steps, footwork and strokes.

The motion is generated on a fine session-time grid (:data:`MOTION_RATE_HZ`) and is the ground
truth: the renderer draws each frame from the grid interpolated *linearly* at the frame's
session time, and the truth sidecar stores the grid itself.

How a rally is built (all times in session seconds, positions in the court frame):

* **Shots** alternate between the two half-courts at intervals of 1.1-1.7 s, starting with a
  serve; the first stroke of each point is a serve with a jump. With one player a ball machine on
  the far side feeds every other ball (its "hits" have ``player = -1``).
* **Root path**: waypoints (hit position, planted from 0.12 s before to 0.25 s after the hit;
  ready position around the opponent's hit) joined by minimum-jerk segments, so speeds range from
  shuffles (~1 m/s) to sprints (~6 m/s).
* **Split step**: a 0.2 s two-footed hop ending just before the opponent strikes the ball.
* **Footwork**: a step planner keeps each foot *exactly* fixed while planted (contact = 1) and
  swings it on an arc to its next place when the body has moved away from it; jumps lift both.
* **Legs** by two-bone inverse kinematics to the planted feet (the pelvis is lowered when a wide
  stance needs it); **arms** by two-bone IK to keyframed wrist paths of forehands, two-handed
  backhands and serves; torso twist and lean follow the stroke; the head looks at the ball.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from caltennis_data.geometry.court import COURT
from caltennis_data.synth.skeleton import N_JOINTS, BodyShape, J

__all__ = ["MOTION_RATE_HZ", "Hit", "Motion", "simulate_motion", "interpolate"]

#: Sampling rate of the motion grid, Hz (4 samples per 60 fps frame).
MOTION_RATE_HZ = 240.0
BALL_RADIUS = 0.0335
RACKET_LENGTH = 0.686
_RACKET_HEAD_CENTRE = 0.50  # from the hand along the racket, m


@dataclass(frozen=True)
class Hit:
    """One ball strike.

    Attributes:
        time_s: Session time of the contact, seconds.
        position: (3,) contact point (racket head centre), court frame, metres.
        player: Index of the striking player, or -1 for the ball machine.
        kind: ``"serve"``, ``"forehand"``, ``"backhand"`` or ``"feed"``.
    """

    time_s: float
    position: tuple[float, float, float]
    player: int
    kind: str

    def to_dict(self) -> dict:
        return {"time_s": self.time_s, "position": list(self.position), "player": self.player, "kind": self.kind}


@dataclass(frozen=True)
class Motion:
    """The simulated truth on the motion grid.

    Attributes:
        time_s: (T,) session times, seconds, uniform at :data:`MOTION_RATE_HZ`.
        joints: (P, T, 24, 3) SMPL-ordered joints, court frame, metres.
        contacts: (P, T, 4) bool, ground contact of left ankle, left toe, right ankle, right toe.
        face_dir: (P, T, 3) unit vector the face points along.
        racket: (P, T, 2, 3) racket grip (the hand) and racket head centre.
        ball: (T, 3) ball centre (NaN while no ball is in play).
        hits: Ball strikes in time order.
        sides: Per player ``"near"`` / ``"far"``.
    """

    time_s: np.ndarray
    joints: np.ndarray
    contacts: np.ndarray
    face_dir: np.ndarray
    racket: np.ndarray
    ball: np.ndarray
    hits: tuple[Hit, ...]
    sides: tuple[str, ...] = field(default_factory=tuple)


def interpolate(time_s: np.ndarray, values: np.ndarray, t: float | np.ndarray, axis: int = 0) -> np.ndarray:
    """Linear interpolation of ``values`` (sampled at uniform ``time_s`` along ``axis``) at ``t``.

    Times outside the grid are clamped to its ends.
    """
    t = np.asarray(t, dtype=float)
    dt = time_s[1] - time_s[0]
    x = np.clip((t - time_s[0]) / dt, 0, len(time_s) - 1)
    i0 = np.minimum(np.floor(x).astype(int), len(time_s) - 2)
    w = x - i0
    v0 = np.take(values, i0, axis=axis)
    v1 = np.take(values, i0 + 1, axis=axis)
    shape = [1] * v0.ndim
    if np.ndim(t):
        shape[axis] = -1
    w = np.reshape(w, shape) if np.ndim(t) else w
    return v0 * (1 - w) + v1 * w


# -- small helpers ----------------------------------------------------------------------------
def _yaw_frame(yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """right, forward, up unit vectors of a body facing ``yaw`` (radians from +X)."""
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    right = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    return right, fwd, np.array([0.0, 0.0, 1.0])


def _smooth(s: np.ndarray | float) -> np.ndarray | float:
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10 - 15 * s + 6 * s * s)  # minimum-jerk profile


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _keyframes(s: float, keys: Sequence[tuple[float, np.ndarray]]) -> np.ndarray:
    """Smooth piecewise interpolation of keyframes (phase, value) at phase ``s``."""
    if s <= keys[0][0]:
        return np.asarray(keys[0][1], float)
    for (s0, v0), (s1, v1) in zip(keys[:-1], keys[1:]):
        if s <= s1:
            w = _smooth((s - s0) / (s1 - s0))
            return np.asarray(v0, float) * (1 - w) + np.asarray(v1, float) * w
    return np.asarray(keys[-1][1], float)


def _two_bone(
    root: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Middle joint and (reach-clamped) end of a two-bone chain from ``root`` towards ``target``."""
    d_vec = target - root
    d = float(np.linalg.norm(d_vec))
    d_c = float(np.clip(d, abs(l1 - l2) + 1e-3, (l1 + l2) * 0.999))
    u = d_vec / max(d, 1e-9)
    end = root + u * d_c
    n = pole - np.dot(pole, u) * u
    nn = np.linalg.norm(n)
    if nn < 1e-6:
        n = np.cross(u, [0.0, 0.0, 1.0])
        nn = np.linalg.norm(n) or 1.0
    n = n / nn
    cos_a = (l1 * l1 + d_c * d_c - l2 * l2) / (2 * l1 * d_c)
    a = np.arccos(np.clip(cos_a, -1, 1))
    mid = root + l1 * (np.cos(a) * u + np.sin(a) * n)
    return mid, end


# -- wrist keyframes (heading frame of a right-hander: x right, y forward, z up from the pelvis) --
_FOREHAND = [  # (phase, racket wrist, other wrist, twist, lean)
    (-1.00, (0.18, 0.35, 0.12), (-0.02, 0.38, 0.16), 0.0, 0.25),
    (-0.45, (0.55, -0.30, 0.32), (0.25, 0.42, 0.30), -1.10, 0.20),
    (-0.12, (0.62, -0.05, -0.02), (0.05, 0.35, 0.20), -0.70, 0.25),
    (0.00, (0.50, 0.48, 0.02), (-0.15, 0.25, 0.15), -0.15, 0.25),
    (0.35, (-0.15, 0.42, 0.52), (-0.30, 0.10, 0.15), 0.65, 0.22),
    (0.70, (-0.32, 0.05, 0.60), (-0.25, 0.15, 0.12), 0.75, 0.22),
    (1.00, (0.18, 0.35, 0.12), (-0.02, 0.38, 0.16), 0.0, 0.25),
]
_BACKHAND = [  # two-handed: both wrists together
    (-1.00, (0.18, 0.35, 0.12), (-0.02, 0.38, 0.16), 0.0, 0.25),
    (-0.45, (-0.45, -0.28, 0.25), (-0.42, -0.18, 0.25), 1.15, 0.22),
    (-0.12, (-0.55, -0.02, -0.02), (-0.50, 0.05, 0.00), 0.70, 0.25),
    (0.00, (-0.40, 0.48, 0.02), (-0.32, 0.45, 0.04), 0.15, 0.25),
    (0.40, (0.25, 0.35, 0.55), (0.20, 0.32, 0.50), -0.70, 0.20),
    (0.70, (0.35, 0.05, 0.62), (0.28, 0.10, 0.58), -0.80, 0.20),
    (1.00, (0.18, 0.35, 0.12), (-0.02, 0.38, 0.16), 0.0, 0.25),
]
_SERVE = [
    (-1.00, (0.18, 0.35, 0.12), (-0.02, 0.38, 0.16), -1.0, 0.05),
    (-0.60, (0.40, -0.10, 0.05), (-0.05, 0.30, 0.30), -1.30, 0.00),
    (-0.35, (0.38, -0.22, 0.70), (-0.05, 0.25, 1.05), -1.30, -0.25),
    (-0.15, (0.30, -0.32, 0.45), (-0.10, 0.25, 0.70), -0.90, -0.20),
    (0.00, (0.15, 0.40, 1.10), (-0.20, 0.25, 0.20), 0.00, 0.15),
    (0.40, (-0.30, 0.35, -0.05), (-0.25, 0.10, 0.10), 0.70, 0.45),
    (1.00, (0.18, 0.35, 0.12), (-0.02, 0.38, 0.16), 0.0, 0.25),
]
_STROKE_WINDOWS = {"forehand": (0.70, 0.55), "backhand": (0.70, 0.55), "serve": (1.30, 0.60)}


def _stroke_pose(kind: str, s: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    keys = {"forehand": _FOREHAND, "backhand": _BACKHAND, "serve": _SERVE}[kind]
    racket = _keyframes(s, [(k[0], np.array(k[1])) for k in keys])
    other = _keyframes(s, [(k[0], np.array(k[2])) for k in keys])
    twist = float(_keyframes(s, [(k[0], np.array([k[3]])) for k in keys])[0])
    lean = float(_keyframes(s, [(k[0], np.array([k[4]])) for k in keys])[0])
    return racket, other, twist, lean


_READY = (np.array([0.18, 0.35, 0.12]), np.array([-0.02, 0.38, 0.16]))


# -- the rally ------------------------------------------------------------------------------------
@dataclass
class _PlayerPlan:
    side: str  # near/far
    home: np.ndarray  # (2,)
    waypoints: list = field(default_factory=list)  # (t, xy)
    strokes: list = field(default_factory=list)  # (t_hit, kind)
    jumps: list = field(default_factory=list)  # (t_start, t_end, height, half_width)
    walks: list = field(default_factory=list)  # (t_start, t_end): between points, facing where walking

    @property
    def facing(self) -> float:
        return np.pi / 2 if self.side == "near" else -np.pi / 2

    @property
    def fsign(self) -> float:
        return 1.0 if self.side == "near" else -1.0


def _plan_rally(n_players: int, t0: float, t1: float, rng: np.random.Generator):
    """Each player's plan, the shots ``(t, player, kind)`` and the court sides, drawn from ``rng``."""
    sides = ["near", "far", "near", "far"][:n_players] if n_players != 1 else ["near"]
    plans = _home_positions(sides, rng)
    hits_meta, breaks = _shot_schedule(sides, t0, t1, rng)
    # Waypoints per player: ready/split-step around others' shots, planted at own hits.
    for i, plan in enumerate(plans):
        _plan_breaks(plan, breaks, t0, rng)
        _plan_footwork(plan, i, len(plans), sides, hits_meta, t0, rng)
        plan.waypoints.sort(key=lambda w: w[0])
    return plans, hits_meta, sides


def _home_positions(sides: list[str], rng: np.random.Generator) -> list[_PlayerPlan]:
    """A plan per player with its home position: behind the baseline, or at the net in doubles."""
    yb = COURT.y_baseline
    plans = []
    doubles = len(sides) >= 3
    for i, side in enumerate(sides):
        sgn = -1.0 if side == "near" else 1.0
        if doubles:
            k = sum(1 for s in sides[:i] if s == side)
            home = np.array([(-2.4 if k == 0 else 2.4) + rng.normal(0, 0.3), sgn * (yb + 0.4 if k == 0 else 7.5)])
        else:
            home = np.array([rng.normal(0, 0.3), sgn * (yb + 0.6 + rng.uniform(0, 0.6))])
        plans.append(_PlayerPlan(side=side, home=home))
    return plans


def _shot_schedule(sides: list[str], t0: float, t1: float, rng: np.random.Generator):
    """The shots ``(t, player, kind)`` of the points over [t0, t1], and the breaks between points."""
    n_players = len(sides)
    hits_meta = []  # (t, player, kind)
    breaks = [(t0 - 1.0, t0 + 1.2)]  # players walk in from behind the baseline before the first serve
    t = t0 + 1.6
    k = 0
    server = 0
    point_shots = int(rng.integers(3, 8))
    while t < t1 - 0.3:
        shot_side = sides[server] if k % 2 == 0 else ("far" if sides[server] == "near" else "near")
        cand = [i for i, s in enumerate(sides) if s == shot_side]
        kind = "serve" if k == 0 else ("forehand" if rng.random() < 0.6 else "backhand")
        if not cand:  # one player: the far side is a ball machine
            hits_meta.append((t, -1, "feed"))
        else:
            who = cand[0] if k == 0 or len(cand) == 1 else int(rng.choice(cand))
            hits_meta.append((t, who, kind))
        k += 1
        gap = float(rng.uniform(1.15, 1.7)) if kind != "serve" else float(rng.uniform(1.0, 1.3))
        if n_players == 1:
            gap = float(rng.uniform(0.95, 1.25))
        t += gap
        if k >= point_shots and t < t1 - 5.0:  # point over: walk to the back fence and back
            b0 = t - gap + 0.6
            t += float(rng.uniform(3.2, 4.2))
            breaks.append((b0, t - 1.8))
            k = 0
            server = (server + 1) % max(1, len(sides)) if n_players > 1 else 0
            point_shots = int(rng.integers(3, 8))
    return hits_meta, breaks


def _plan_breaks(plan: _PlayerPlan, breaks: list[tuple[float, float]], t0: float, rng: np.random.Generator) -> None:
    """Between points: walk towards the back fence, turn, walk back (the first break: walk in)."""
    fs, yb = plan.fsign, COURT.y_baseline
    for b0, b1 in breaks:
        back = np.array([np.clip(plan.home[0] + rng.normal(0, 2.0), -6, 6), -fs * (yb + rng.uniform(2.5, 4.0))])
        if b0 < t0:  # the walk-in: from a little behind the home position
            back = plan.home + np.array([rng.normal(0, 0.8), -fs * rng.uniform(0.8, 1.6)])
            plan.waypoints.append((b0, back))
            plan.waypoints.append((b0 + 0.3, back))
        else:
            plan.waypoints.append((b0 + 0.2 + 0.45 * (b1 - b0), back))
            plan.waypoints.append((b0 + 0.2 + 0.55 * (b1 - b0), back))
        plan.walks.append((b0, b1))


def _reachable(last_t: float, last_p: np.ndarray, t_arr: float, target: np.ndarray, vmax: float) -> np.ndarray:
    """``target``, or as far towards it as an average speed ``vmax`` allows since ``(last_t, last_p)``."""
    d = target - last_p
    dist = float(np.linalg.norm(d))
    lim = vmax * max(t_arr - last_t, 0.0)
    return target if dist <= lim else last_p + d * (lim / dist)


def _plan_footwork(
    plan: _PlayerPlan, i: int, n_plans: int, sides: list[str], hits_meta: list, t0: float, rng: np.random.Generator
) -> None:
    """Player ``i``'s waypoints, strokes and jumps around every shot of the rally."""
    fs, yb = plan.fsign, COURT.y_baseline
    last_t, last_p = t0 + 0.3, plan.home.copy()  # where the rally footwork starts from
    for th, who, kind in hits_meta:
        if who == i:
            if kind == "serve":
                xs = np.sign(rng.normal()) * rng.uniform(0.6, 2.2) if n_plans < 3 else plan.home[0]
                pos = np.array([xs, -fs * (yb + 0.25)])
                plan.waypoints.append((th - 1.6, pos))
                plan.waypoints.append((th + 0.05, pos))
                plan.jumps.append((th - 0.10, th + 0.22, 0.22, 0.16))
                last_t, last_p = th + 0.05, pos
            else:
                r = rng.random()
                reach = rng.uniform(0, 0.9) if r < 0.55 else rng.uniform(0.9, 2.3) if r < 0.9 else rng.uniform(2.3, 3.2)
                pos = plan.home + np.array([np.sign(rng.normal()) * reach, fs * rng.uniform(-0.6, 2.0)])
                pos[0] = np.clip(pos[0], -6.5, 6.5)
                pos = _reachable(last_t, last_p, th - 0.12, pos, 3.0)  # a sprint averages <= 3 m/s (peaks ~5.6)
                plan.waypoints.append((th - 0.12, pos))
                plan.waypoints.append((th + 0.25, pos))
                last_t, last_p = th + 0.25, pos
            plan.strokes.append((th, kind))
        else:
            other_side = who == -1 or sides[who] != plan.side
            if other_side and th - 0.5 > last_t:  # opponent strikes: recover, be ready, split step
                rp = _reachable(last_t, last_p, th - 0.3, plan.home + rng.normal(0, 0.25, 2), 2.4)
                plan.waypoints.append((th - 0.3, rp))
                plan.waypoints.append((th + 0.12, rp))
                plan.jumps.append((th - 0.24, th - 0.03, 0.07 + 0.03 * rng.random(), 0.26))
                last_t, last_p = th + 0.12, rp


def _root_path(plan: _PlayerPlan, times: np.ndarray) -> np.ndarray:
    wps = plan.waypoints
    ts = np.array([w[0] for w in wps])
    ps = np.stack([w[1] for w in wps])
    out = np.empty((len(times), 2))
    idx = np.searchsorted(ts, times, side="right") - 1
    for n, t in enumerate(times):
        i = idx[n]
        if i < 0:
            out[n] = ps[0]
        elif i >= len(ts) - 1:
            out[n] = ps[-1]
        else:
            w = _smooth((t - ts[i]) / max(ts[i + 1] - ts[i], 1e-6))
            out[n] = ps[i] * (1 - w) + ps[i + 1] * w
    return out


def _ball_path(times: np.ndarray, hit_list: list[Hit], rng: np.random.Generator) -> np.ndarray:
    ball = np.full((len(times), 3), np.nan)
    for a, b in zip(hit_list[:-1], hit_list[1:]):
        if b.time_s - a.time_s > 2.2:
            continue  # the point ended between them
        pa, pb = np.array(a.position), np.array(b.position)
        dur = b.time_s - a.time_s
        tb = a.time_s + dur * rng.uniform(0.62, 0.72)  # bounce time
        bounce = pa + (pb - pa) * 0.78
        bounce[2] = BALL_RADIUS
        m = (times >= a.time_s) & (times <= b.time_s)
        tt = times[m]
        for seg_mask, p0, p1, t0_, t1_ in (
            (tt <= tb, pa, bounce, a.time_s, tb),
            (tt > tb, bounce, pb, tb, b.time_s),
        ):
            tau = (tt[seg_mask] - t0_) / (t1_ - t0_)
            T = t1_ - t0_
            # ballistic in z: z(tau) = z0 + (z1 - z0) tau + 0.5 g T^2 tau (1 - tau)
            xy = p0[:2] + (p1[:2] - p0[:2]) * tau[:, None]
            z = p0[2] + (p1[2] - p0[2]) * tau + 0.5 * 9.81 * T * T * tau * (1 - tau)
            sel = np.flatnonzero(m)[seg_mask]
            ball[sel, :2] = xy
            ball[sel, 2] = np.maximum(z, BALL_RADIUS)
    return ball


def simulate_motion(shapes: Sequence[BodyShape], t0: float, t1: float, seed: int = 0) -> Motion:
    """Simulate a rally between ``len(shapes)`` players (1-4) over session times [t0, t1].

    Args:
        shapes: One :class:`BodyShape` per player (players 0, 2 on the near side, 1, 3 far).
        t0, t1: Session time span to cover, seconds.
        seed: Random seed; the same inputs give identical motion.

    Returns:
        The :class:`Motion` on a uniform :data:`MOTION_RATE_HZ` grid.
    """
    P = len(shapes)
    if not 1 <= P <= 4:
        raise ValueError(f"players must be 1..4, got {P}")
    if t1 <= t0:
        raise ValueError(f"t1 must be after t0, got [{t0}, {t1}]")
    rng = np.random.default_rng([seed, 0x5EED])
    n = int(np.ceil((t1 - t0) * MOTION_RATE_HZ)) + 1
    times = t0 + np.arange(n) / MOTION_RATE_HZ
    plans, hits_meta, sides = _plan_rally(P, t0, t1, rng)

    joints = np.zeros((P, n, N_JOINTS, 3))
    contacts = np.zeros((P, n, 4), bool)
    face = np.zeros((P, n, 3))
    racket = np.zeros((P, n, 2, 3))
    roots = [_root_path(p, times) for p in plans]

    # first pass: hit positions need the racket at contact; simulate bodies, then read contacts.
    # The ball (for gaze) is computed from a provisional hit list of heading-frame estimates.
    provisional = []
    for th, who, kind in hits_meta:
        if who < 0:
            provisional.append(Hit(th, (0.0, COURT.y_baseline + 0.5, 0.9), -1, kind))
        else:
            r = interpolate(times, roots[who], th)
            provisional.append(Hit(th, (float(r[0]), float(r[1]), 1.0), who, kind))
    gaze_ball = _ball_path(times, provisional, np.random.default_rng([seed, 7]))

    for i, (shape, plan) in enumerate(zip(shapes, plans)):
        _simulate_player(i, shape, plan, times, roots[i], gaze_ball, joints, contacts, face, racket)

    hits = []
    for th, who, kind in hits_meta:
        if who < 0:
            pos = (float(rng.uniform(-1, 1)), COURT.y_baseline + 1.0, 0.9)
        else:
            rk = interpolate(times, racket[who], th)
            pos = tuple(float(v) for v in rk[1])
        hits.append(Hit(float(th), pos, int(who), kind))
    ball = _ball_path(times, hits, np.random.default_rng([seed, 11]))
    return Motion(times, joints, contacts, face, racket, ball, tuple(hits), tuple(sides))


_BASE_HALF_STANCE = 0.17  # lateral distance of a planted foot from the root path, m


@dataclass(frozen=True)
class _Moment:
    """What a player's plan prescribes at one sample of the motion grid.

    Attributes:
        t: Session time, seconds.
        speed: Root speed, m/s.
        walking: Between points (facing where walking).
        jump: ``(t_start, t_end, height, half_width)`` of the jump under way, or None.
        jump_z: Height of the body above its standing height in that jump, metres.
        stroke: ``(kind, phase)`` of the stroke under way (phase -1..0 to the hit, 0..1 after), or None.
    """

    t: float
    speed: float
    walking: bool
    jump: tuple[float, float, float, float] | None
    jump_z: float
    stroke: tuple[str, float] | None


@dataclass(frozen=True)
class _Torso:
    """The trunk of one sample: twisted heading frame, spine, neck, head, collars and shoulders."""

    yaw: float
    right: np.ndarray
    forward: np.ndarray
    lean: np.ndarray  # unit vector from the pelvis up the spine
    spine: tuple[np.ndarray, np.ndarray, np.ndarray]
    neck: np.ndarray
    head: np.ndarray
    collar: dict[str, np.ndarray]
    shoulder: dict[str, np.ndarray]


def _simulate_player(i, shape: BodyShape, plan: _PlayerPlan, times, root_xy, ball, joints, contacts, face, racket):
    """Fill player ``i``'s rows of ``joints``, ``contacts``, ``face`` and ``racket``, sample by sample."""
    dt = times[1] - times[0]
    hand_sign = 1.0 if shape.handedness == "right" else -1.0
    vel = np.gradient(root_xy, dt, axis=0)
    speed = np.linalg.norm(vel, axis=1)
    yaw = plan.facing
    feet = {}  # foot -> dict(pos (2,), yaw, swing: None | (t0, t1, start, target, h, kind), land_t)
    for f, s in (("L", -1.0), ("R", 1.0)):
        right, _, _ = _yaw_frame(yaw)
        feet[f] = {"pos": root_xy[0] + s * _BASE_HALF_STANCE * right[:2], "yaw": yaw, "swing": None, "land_t": -9.0}
    jumps = sorted(plan.jumps)
    strokes = sorted(plan.strokes)
    for n, t in enumerate(times):
        m = _moment(plan, jumps, strokes, t, speed[n])
        yaw = _turn(plan.facing, yaw, vel[n], m, dt)
        right, _, up = _yaw_frame(yaw)
        _step_feet(feet, m, yaw, right, times, root_xy, vel)
        pelvis = np.array([root_xy[n, 0], root_xy[n, 1], shape.pelvis_height - _crouch(m, jumps) + m.jump_z])
        rw, ow, twist, lean = _wrist_targets(m, hand_sign)
        pelvis, hips, leg = _legs(shape, pelvis, yaw, twist, feet, t)
        torso = _torso(shape, pelvis, yaw, twist, lean, up)
        arm, grip, rdir = _arms(shape, pelvis, yaw, up, torso, rw, ow, hand_sign, m.stroke)
        _store_joints(joints[i, n], pelvis, hips, leg, torso, arm)
        for k, f in enumerate(("L", "L", "R", "R")):
            contacts[i, n, k] = feet[f]["swing"] is None
        face[i, n] = _face_direction(torso, ball[n], plan.fsign, m.walking, up)
        racket[i, n, 0] = grip
        racket[i, n, 1] = grip + rdir * _RACKET_HEAD_CENTRE


def _moment(plan: _PlayerPlan, jumps: list, strokes: list, t: float, speed: float) -> _Moment:
    """The walk, jump and stroke under way at time ``t``."""
    walking = any(w0 <= t <= w1 for w0, w1 in plan.walks)
    jump = next((j for j in jumps if j[0] <= t <= j[1]), None)
    jump_z = 0.0
    if jump is not None:
        s = (t - jump[0]) / (jump[1] - jump[0])
        jump_z = jump[2] * np.sin(np.pi * s)
    stroke = None
    for th, kind in strokes:
        pre, post = _STROKE_WINDOWS[kind]
        if th - pre <= t <= th + post:
            s = (t - th) / pre if t < th else (t - th) / post
            stroke = (kind, float(s))
            break
    return _Moment(t=t, speed=speed, walking=walking, jump=jump, jump_z=jump_z, stroke=stroke)


def _turn(base: float, yaw: float, v: np.ndarray, m: _Moment, dt: float) -> float:
    """The next heading: face the net (``base``); when running fast, turn partly into the running
    direction; between points, face where walking."""
    sp = m.speed
    target_yaw = base
    if m.walking:
        target_yaw = np.arctan2(v[1], v[0]) if sp > 0.35 else yaw
    elif sp > 2.2:
        dyaw = _wrap(np.arctan2(v[1], v[0]) - base)
        if abs(dyaw) > np.pi / 2:  # moving backwards: turn sideways, not around
            dyaw = np.sign(dyaw) * (np.pi - abs(dyaw))
        target_yaw = base + np.clip(dyaw, -1.3, 1.3) * min(1.0, (sp - 2.2) / 2.0) * 0.8
    return yaw + _wrap(target_yaw - yaw) * min(1.0, dt * 6.0)


def _step_feet(feet: dict, m: _Moment, yaw: float, right: np.ndarray, times, root_xy, vel) -> None:
    """Advance both feet: lift both into a jump, start a step when a planted foot lags, land."""
    t = m.t
    for f, s_lat in (("L", -1.0), ("R", 1.0)):
        foot = feet[f]
        if m.jump is not None:
            if foot["swing"] is None or foot["swing"][5] != "jump":
                cur = _foot_xy(foot, t)
                land_root = interpolate(times, root_xy, m.jump[1])
                r_land, _, _ = _yaw_frame(yaw)
                target = land_root + s_lat * m.jump[3] * r_land[:2]
                foot["swing"] = (t, m.jump[1], cur, target, m.jump[2], "jump")
        elif foot["swing"] is None:
            _maybe_start_step(foot, feet["R" if f == "L" else "L"], s_lat, m, yaw, right, times, root_xy, vel)
        if foot["swing"] is not None and t >= foot["swing"][1]:
            foot["pos"] = np.asarray(foot["swing"][3], float).copy()
            foot["yaw"] = yaw
            foot["swing"] = None
            foot["land_t"] = t


def _maybe_start_step(foot: dict, other: dict, s_lat: float, m: _Moment, yaw, right, times, root_xy, vel) -> None:
    """Swing a planted foot towards its next place when the body has moved (or turned) away from it."""
    t, sp = m.t, m.speed
    hw = _BASE_HALF_STANCE + (0.08 if m.stroke is not None else 0.0)
    lead = min(0.25, 0.06 + 0.06 * sp)
    nom_ahead = interpolate(times, root_xy, t + lead) + s_lat * hw * right[:2]
    err = np.linalg.norm(nom_ahead - foot["pos"])
    err_other = (
        np.linalg.norm(interpolate(times, root_xy, t + lead) - s_lat * hw * right[:2] - other["pos"])
        if other["swing"] is None
        else 0
    )
    yaw_err = abs(_wrap(foot["yaw"] - yaw))
    osw = other["swing"]
    if osw is None:
        can = t - other["land_t"] > 0.04
    else:  # running: the next foot may leave before the other lands (flight phase)
        can = sp > 2.5 and osw[5] == "step" and (t - osw[0]) > 0.55 * (osw[1] - osw[0])
    thresh = 0.14 if sp < 1.0 else 0.10
    if can and (err > thresh or yaw_err > 0.6) and err >= err_other:
        D = float(np.clip(0.28 - 0.045 * sp, 0.12, 0.28))
        nom_land = interpolate(times, root_xy, t + D) + s_lat * hw * right[:2]
        target = nom_land + interpolate(times, vel, t + D) * D * 0.5
        h = float(min(0.16, 0.05 + 0.018 * sp))
        foot["swing"] = (t, t + D, foot["pos"].copy(), target, h, "step")


def _crouch(m: _Moment, jumps: list) -> float:
    """How far the pelvis is below its standing height: speed, stroke, landing and running bob."""
    sp, t = m.speed, m.t
    crouch = 0.05 + 0.03 * min(sp, 4.0) / 4.0
    if m.stroke is not None and m.stroke[0] != "serve":
        crouch += 0.07 * np.exp(-((m.stroke[1] * 2.5) ** 2))
    if m.jump is None:
        recent = [j for j in jumps if 0 <= t - j[1] <= 0.3]
        if recent:  # absorb the landing: knees bend and straighten again (continuous)
            crouch += 0.08 * np.sin(np.pi * (t - recent[-1][1]) / 0.3)
    if m.jump is None:  # running bob, fading in with speed
        crouch += 0.02 * float(np.clip(sp - 1.0, 0.0, 1.0)) * (1 + np.sin(2 * np.pi * t * 3.2))
    return crouch


def _wrist_targets(m: _Moment, hand_sign: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(racket wrist, other wrist, twist, lean) of the stroke under way or the ready position,
    mirrored for a left-hander."""
    if m.stroke is not None:
        rw, ow, twist, lean = _stroke_pose(m.stroke[0], m.stroke[1])
    else:
        rw, ow, twist, lean = _READY[0], _READY[1], 0.0, 0.25 + 0.05 * min(m.speed, 5) / 5
    twist *= hand_sign
    rw = rw * np.array([hand_sign, 1, 1])
    ow = ow * np.array([hand_sign, 1, 1])
    return rw, ow, twist, lean


def _legs(shape: BodyShape, pelvis: np.ndarray, yaw: float, twist: float, feet: dict, t: float):
    """(pelvis, hips, legs): hips on the twisted pelvis, legs by two-bone IK to the feet; the pelvis
    drops (and then shifts) so that planted feet never slide."""
    L_leg = shape.thigh + shape.shin
    pel_yaw = yaw + 0.45 * twist
    pr, _, _ = _yaw_frame(pel_yaw)
    hips = {
        f: pelvis + s * shape.hip_half_width * pr - np.array([0, 0, 0.02 * shape.height])
        for f, s in (("L", -1.0), ("R", 1.0))
    }
    ankles, foot_dirs, lifts = {}, {}, {}
    for f in ("L", "R"):
        xy, z, fyaw = _foot_state(feet[f], t, yaw)
        ankles[f] = np.array([xy[0], xy[1], shape.ankle_height + z])
        foot_dirs[f] = np.array([np.cos(fyaw), np.sin(fyaw), 0.0])
        lifts[f] = z
    # lower the pelvis if a leg cannot reach its ankle (so planted feet never slide)
    drop = 0.0
    for f in ("L", "R"):
        h = hips[f]
        horiz = np.linalg.norm(h[:2] - ankles[f][:2])
        reach = 0.985 * L_leg
        zmax = ankles[f][2] + np.sqrt(max(reach * reach - horiz * horiz, 0.04))
        drop = max(drop, h[2] - zmax)
    drop = min(drop, 0.15)
    if drop > 0:
        pelvis[2] -= drop
        for f in hips:
            hips[f][2] -= drop
    # still out of reach: the body leans towards the foot
    for f in ("L", "R"):
        d = ankles[f] - hips[f]
        dn = np.linalg.norm(d)
        if dn > 0.985 * L_leg:
            shift = d / dn * (dn - 0.985 * L_leg)
            pelvis = pelvis + shift
            for g in hips:
                hips[g] = hips[g] + shift
    leg = {}
    for f in ("L", "R"):
        knee, ank = _two_bone(hips[f], ankles[f], shape.thigh, shape.shin, foot_dirs[f] + np.array([0, 0, 0.1]))
        toe = ank + foot_dirs[f] * shape.foot - np.array([0, 0, shape.ankle_height - 0.025])
        if lifts[f] > 0.01:  # toe points down a little in swing
            toe[2] -= 0.3 * min(lifts[f], 0.1)
        leg[f] = (knee, ank, toe)
    return pelvis, hips, leg


def _torso(shape: BodyShape, pelvis: np.ndarray, yaw: float, twist: float, lean: float, up: np.ndarray) -> _Torso:
    """The trunk twisted by ``twist`` and leaning forward by ``lean`` (radians) over the pelvis."""
    tor_yaw = yaw + twist
    tr, tf, _ = _yaw_frame(tor_yaw)
    lean_v = np.cos(lean) * up + np.sin(lean) * tf
    Ls = shape.spine
    neck = pelvis + lean_v * Ls
    return _Torso(
        yaw=tor_yaw,
        right=tr,
        forward=tf,
        lean=lean_v,
        spine=(pelvis + lean_v * 0.20 * Ls, pelvis + lean_v * 0.45 * Ls, pelvis + lean_v * 0.65 * Ls),
        neck=neck,
        head=neck + (0.85 * up + 0.15 * lean_v) / np.linalg.norm(0.85 * up + 0.15 * lean_v) * shape.neck,
        collar={
            f: pelvis + lean_v * 0.88 * Ls + s * 0.40 * shape.shoulder_half_width * tr
            for f, s in (("L", -1.0), ("R", 1.0))
        },
        shoulder={
            f: pelvis + lean_v * 0.90 * Ls + s * shape.shoulder_half_width * tr for f, s in (("L", -1.0), ("R", 1.0))
        },
    )


def _face_direction(torso: _Torso, ball: np.ndarray, fsign: float, walking: bool, up: np.ndarray) -> np.ndarray:
    """Unit face direction: at the ball (limited neck rotation), else at the far side; while walking,
    ahead and a little down."""
    look = ball if np.all(np.isfinite(ball)) else np.array([0.0, -8.0 * fsign, 1.0])
    gaze = look - (torso.head + np.array([0, 0, 0.08]))
    gyaw = np.arctan2(gaze[1], gaze[0])
    dy = np.clip(_wrap(gyaw - torso.yaw), -1.35, 1.35)
    gpitch = np.clip(np.arctan2(gaze[2], np.hypot(gaze[0], gaze[1])), -0.6, 0.7)
    if walking:  # look where you walk, a little down
        dy, gpitch = 0.0, -0.12
    fy = torso.yaw + dy
    return np.array([np.cos(fy) * np.cos(gpitch), np.sin(fy) * np.cos(gpitch), np.sin(gpitch)])


def _arms(shape: BodyShape, pelvis, yaw: float, up, torso: _Torso, rw, ow, hand_sign: float, stroke):
    """(arms, racket grip, racket direction): arms by two-bone IK to the wrist targets (heading frame
    at the pelvis); the racket leaves the hand along the forearm, bent up by the wrist."""
    hr, hf, _ = _yaw_frame(yaw)

    def to_world(o):
        return pelvis + o[0] * hr + o[1] * hf + o[2] * up

    kind_s = stroke if stroke is not None else ("ready", 0.0)
    racket_side = "R" if hand_sign > 0 else "L"
    other_side = "L" if racket_side == "R" else "R"
    wrist_t = {racket_side: to_world(rw), other_side: to_world(ow)}
    arm = {}
    for f, s in (("L", -1.0), ("R", 1.0)):
        out = s * torso.right
        pole = 0.6 * out - 0.8 * up - 0.2 * torso.forward
        if kind_s[0] == "serve" and -0.6 < kind_s[1] < 0.0 and f == racket_side:
            pole = out + 0.3 * up - 0.4 * torso.forward
        elbow, wrist = _two_bone(torso.shoulder[f], wrist_t[f], shape.upper_arm, shape.forearm, pole)
        fd = (wrist - elbow) / np.linalg.norm(wrist - elbow)
        hand = wrist + fd * shape.hand
        arm[f] = (elbow, wrist, hand)
    eh, wh, hh = arm[racket_side]
    fd = (wh - eh) / np.linalg.norm(wh - eh)
    rdir = fd + 0.25 * up
    rdir /= np.linalg.norm(rdir)
    return arm, hh, rdir


def _store_joints(jt: np.ndarray, pelvis, hips: dict, leg: dict, torso: _Torso, arm: dict) -> None:
    """Write one sample's joints into ``jt`` (24, 3), SMPL order."""
    jt[J["pelvis"]] = pelvis
    jt[J["left_hip"]], jt[J["right_hip"]] = hips["L"], hips["R"]
    jt[J["spine1"]], jt[J["spine2"]], jt[J["spine3"]] = torso.spine
    jt[J["left_knee"]], jt[J["left_ankle"]], jt[J["left_foot"]] = leg["L"]
    jt[J["right_knee"]], jt[J["right_ankle"]], jt[J["right_foot"]] = leg["R"]
    jt[J["neck"]], jt[J["head"]] = torso.neck, torso.head
    jt[J["left_collar"]], jt[J["right_collar"]] = torso.collar["L"], torso.collar["R"]
    jt[J["left_shoulder"]], jt[J["right_shoulder"]] = torso.shoulder["L"], torso.shoulder["R"]
    jt[J["left_elbow"]], jt[J["left_wrist"]], jt[J["left_hand"]] = arm["L"]
    jt[J["right_elbow"]], jt[J["right_wrist"]], jt[J["right_hand"]] = arm["R"]


def _foot_xy(foot: dict, t: float) -> np.ndarray:
    return _foot_state(foot, t, foot["yaw"])[0]


def _foot_state(foot: dict, t: float, body_yaw: float) -> tuple[np.ndarray, float, float]:
    """(ground xy, lift height, foot yaw) of a foot at time ``t``."""
    sw = foot["swing"]
    if sw is None:
        return foot["pos"], 0.0, foot["yaw"]
    t0, t1, start, target, h, kind = sw
    s = float(np.clip((t - t0) / max(t1 - t0, 1e-6), 0, 1))
    w = _smooth(s)
    xy = np.asarray(start) * (1 - w) + np.asarray(target) * w
    z = h * np.sin(np.pi * s)  # a jump lifts both feet with the body (h = jump height)
    fyaw = foot["yaw"] + _wrap(body_yaw - foot["yaw"]) * w
    return xy, z, fyaw
