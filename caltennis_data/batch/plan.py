"""The task graph of a batch: which tasks, on what, after which, declaring what resources.

:func:`plan_batch` turns recording folders and a set of steps into :class:`TaskSpec` s, each
naming the tasks it must wait for. Per session, in this order: ``calibrate`` (per camera),
``sync`` (after calibration), ``deface`` (per video), ``verify`` (per video, needs its ``deface``),
``check`` and ``pack`` (after everything else of the session). A step that is not selected is
not waited for; its outputs from an earlier run are used as they are.

Calibration grain: a camera with a protocol id is tied to the court by its id alone, so its
calibration is the same whether it is solved alone or with the others: one task per camera.
A session with any camera outside the protocol's ids needs its cameras settled together (the
feet they share, one camera as the reference of the others,
:mod:`caltennis_data.calibration.session_frame`), so it gets one ``calibrate`` task for the
whole session, the same call as ``caltennis calibrate RECORDING`` (:func:`calibrates_jointly`).

Resources: every task declares one CPU and a memory bound scaled by the pixel count of the
videos it reads (the 1080p figures are :data:`MEMORY_1080P`), so Ray never starts more tasks on
a node than its memory holds.

Order: :func:`dispatch_order` ranks the tasks by their critical path (a task's estimated CPU
time, :data:`COST_1080P`, plus the longest chain of estimated times of the tasks waiting for
it), and the driver starts the ready task of the longest chain first. So every ``deface`` (whose
chain is deface, verify, check, pack) starts before the calibrations, and the short per-session
steps are left to fill the workers at the end instead of forming a tail behind the last
session's long tasks (measured: ``benchmarks/results/batch.md``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping, Sequence

from caltennis_data.batch.tasks import PER_CAMERA, STEPS, TaskSpec
from caltennis_data.errors import UsageError
from caltennis_data.units import Pathlike

__all__ = [
    "plan_batch",
    "read_recording_list",
    "parse_steps",
    "dispatch_order",
    "critical_paths",
    "calibrates_jointly",
    "MEMORY_1080P",
    "COST_1080P",
    "LIST_MAX_BYTES",
]

_GiB = 1 << 30
#: Memory each step declares for a 1920x1080 video (per-session steps: per camera), bytes.
#: deface/verify: the 2 GB per-task bound of issue 18 (streamed frames).
MEMORY_1080P: dict[str, int] = {
    "calibrate": _GiB,
    "sync": _GiB // 2,
    "deface": 2 * _GiB,
    "verify": 2 * _GiB,
    "check": _GiB,
    "pack": _GiB // 2,
}
#: Estimated CPU seconds of each step on one 1920x1080 video (per-session steps: per camera),
#: one thread: (per task, per frame). From the per-task CPU times of ``benchmarks/bench_batch.py``
#: (2-core AMD EPYC; deface's full-frame pass every 60 frames and verify's detection every 60th
#: frame are folded into the per-frame figure). They only rank tasks (:func:`dispatch_order`):
#: their relative size matters, not their value on another machine.
COST_1080P: dict[str, tuple[float, float]] = {
    "calibrate": (3.0, 0.0),
    "sync": (2.0, 0.01),
    "deface": (9.0, 0.45),
    "verify": (11.0, 0.2),
    "check": (0.3, 0.0),
    "pack": (0.6, 0.005),
}
#: The least any task declares, bytes (the interpreter, PyAV, onnxruntime).
MEMORY_FLOOR = 512 << 20
_PIXELS_1080P = 1920 * 1080
#: ``pack``'s options when not given (those of ``caltennis pack``), so a record compares what they mean.
PACK_DEFAULTS = {"allow_unverified_faces": False, "allow_protocol_errors": False, "clip_seconds": 2.0}
#: A recording list larger than this is not a list of folders.
LIST_MAX_BYTES = 16 << 20


def parse_steps(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"deface,verify"`` -> ``("deface", "verify")`` in run order; unknown names are a UsageError."""
    names = [s.strip() for s in (text.split(",") if isinstance(text, str) else text) if s.strip()]
    unknown = sorted(set(names) - set(STEPS))
    if unknown or not names:
        raise UsageError(
            f"--steps {','.join(names) or '(empty)'}: unknown step(s) {unknown}; choose from {','.join(STEPS)}"
        )
    return tuple(s for s in STEPS if s in names)


def read_recording_list(paths: Sequence[Pathlike]) -> list[Path]:
    """Recording folders from folders and text files listing them (one a line; ``#`` comments;
    relative lines are relative to the list's folder). Duplicates are dropped.

    Raises:
        UsageError: A path that is neither a folder nor a readable list, or a listed folder missing.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = [p]
        elif p.is_file():
            if p.stat().st_size > LIST_MAX_BYTES:
                raise UsageError(
                    f"{p}: a recording list of {p.stat().st_size} bytes is larger than "
                    f"{LIST_MAX_BYTES}; give recording folders or a list of them, one a line"
                )
            lines = [ln.strip() for ln in p.read_text(encoding="utf-8").splitlines()]
            found = [(p.parent / ln) for ln in lines if ln and not ln.startswith("#")]
            missing = [str(f) for f in found if not f.is_dir()]
            if missing:
                raise UsageError(f"{p}: listed recording folder(s) not found: {', '.join(missing[:5])}")
        else:
            raise UsageError(f"{p}: no such recording folder or recording list")
        out += [f.resolve() for f in found]
    return list(dict.fromkeys(out))


def _session_id(rec: Path) -> str:
    try:
        sid = json.loads((rec / "session.json").read_text(encoding="utf-8")).get("session_id")
    except (OSError, ValueError, AttributeError):
        sid = None
    return sid if isinstance(sid, str) and sid else rec.name


def _size(video: Path) -> tuple[int, int]:
    """(pixels per frame, frames) of a video; 1080p and no frames when it cannot be read."""
    from caltennis_data.errors import MediaError
    from caltennis_data.media import probe_video

    try:
        p = probe_video(video)
        return int(p.width) * int(p.height), max(0, int(p.frame_count or 0))
    except (MediaError, OSError, ValueError, TypeError):
        return _PIXELS_1080P, 0  # the task itself reports the unreadable video


def calibrates_jointly(cameras: Sequence[str]) -> bool:
    """Whether a session's cameras are calibrated in one task (any camera id outside the protocol)."""
    from caltennis_data.protocol import load_protocol

    protocol = load_protocol()
    return any(protocol.placement(c) is None for c in cameras)


def _memory(step: str, pixels: int) -> int:
    return max(MEMORY_FLOOR, int(MEMORY_1080P[step] * pixels / _PIXELS_1080P))


def _cost(step: str, sizes: Sequence[tuple[int, int]]) -> float:
    """Estimated CPU seconds of a step over videos of these (pixels, frames) (:data:`COST_1080P`)."""
    per_task, per_frame = COST_1080P[step]
    return sum((per_task + per_frame * frames) * pixels / _PIXELS_1080P for pixels, frames in sizes)


def critical_paths(specs: Sequence[TaskSpec]) -> dict[str, float]:
    """Each task's estimated CPU time plus the longest chain of estimated times waiting for it, s."""
    waiting_for: dict[str, list[TaskSpec]] = {s.key: [] for s in specs}
    for s in specs:
        for k in (*s.needs, *s.after):
            if k in waiting_for:
                waiting_for[k].append(s)
    out: dict[str, float] = {}
    for s in reversed(specs):  # plan order: a task comes after those it waits for
        out[s.key] = s.cost_s + max((out[t.key] for t in waiting_for[s.key]), default=0.0)
    return out


def dispatch_order(specs: Sequence[TaskSpec]) -> list[TaskSpec]:
    """The tasks by start priority: the longest critical path first, then plan order."""
    path = critical_paths(specs)
    return sorted(specs, key=lambda s: -path[s.key])  # stable: ties keep plan order


def plan_batch(
    recordings: Sequence[Path], steps: Sequence[str], root: Pathlike, pack_options: Mapping[str, Any] | None = None
) -> list[TaskSpec]:
    """The tasks of a batch, in an order where every task comes after those it waits for.

    Args:
        recordings: Recording folders (:func:`read_recording_list`).
        steps: Steps to run (:func:`parse_steps`).
        root: The dataset root ``pack`` writes to.
        pack_options: Keyword arguments of :func:`~caltennis_data.dataset.pack.pack_recording`
            (``allow_protocol_errors``, ``allow_unverified_faces``, ``clip_seconds``).

    Raises:
        UsageError: Two recordings with one session id (their packs would replace each other).
    """
    from caltennis_data.sync.pipeline import find_videos

    seen: dict[str, Path] = {}
    specs: list[TaskSpec] = []
    root_s = str(Path(root).resolve())
    for rec in recordings:
        sid = _session_id(rec)
        if sid in seen:
            raise UsageError(f"recordings {seen[sid]} and {rec} both have session id {sid!r}; give each session once")
        seen[sid] = rec
        try:
            videos = find_videos(rec)
        except UsageError:
            videos = {}
        sizes = {cam: _size(v) for cam, v in videos.items()}
        pixels = {cam: px for cam, (px, _) in sizes.items()}
        total = sum(pixels.values()) or _PIXELS_1080P
        keys: dict[str, list[str]] = {}
        joint = calibrates_jointly(list(videos))
        for step in steps:
            if step in PER_CAMERA and not (step == "calibrate" and joint):
                for cam, video in videos.items():
                    key = f"{sid}/{step}/{cam}"
                    needs = (f"{sid}/deface/{cam}",) if step == "verify" and "deface" in steps else ()
                    specs.append(
                        TaskSpec(
                            key,
                            step,
                            str(rec),
                            sid,
                            cam,
                            str(video),
                            root_s,
                            needs=needs,
                            memory_bytes=_memory(step, pixels[cam]),
                            cost_s=_cost(step, [sizes[cam]]),
                        )
                    )
                    keys.setdefault(step, []).append(key)
                continue
            earlier = {"calibrate": (), "sync": ("calibrate",), "check": STEPS[:4], "pack": STEPS[:5]}[step]
            after = tuple(k for s in earlier for k in keys.get(s, ()))
            params = {**PACK_DEFAULTS, **(pack_options or {})} if step == "pack" else {}
            key = f"{sid}/{step}"
            specs.append(
                TaskSpec(
                    key,
                    step,
                    str(rec),
                    sid,
                    root=root_s,
                    params=params,
                    after=after,
                    memory_bytes=_memory(step, total),
                    cost_s=_cost(step, list(sizes.values()) or [(_PIXELS_1080P, 0)]),
                )
            )
            keys[step] = [key]
    return specs
