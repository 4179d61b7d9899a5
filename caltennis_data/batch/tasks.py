"""One batch task: a step of the contributor chain on one video, camera or session.

:func:`run_task` is what a Ray worker runs. It calls the same library function as the
single command (``calibrate``, ``sync``, ``deface``, ``deface --verify``, ``check``, ``pack``),
with the single command's defaults, and never raises for a problem of the data: it returns a
result dict whose ``status`` is ``"ok"`` or ``"failed"`` and whose ``detail`` says why, so one
failing item never stops the others. Before running, it compares the task's record
(:mod:`caltennis_data.batch.records`) with the current inputs and skips the work when they
match (``reused: True``).

Grain: ``calibrate`` per camera (per session when a camera has no protocol id,
:func:`~caltennis_data.batch.plan.calibrates_jointly`); ``deface`` and ``verify`` per video;
``sync``, ``check`` and ``pack`` per session.

Threads: a task uses the CPUs it declares to Ray (``num_cpus``, :func:`task_cpus`) and no more. It
runs inside :func:`caltennis_data._threads.cpu_limit` (decoders, OpenCV, BLAS), CenterFace gets
that many onnxruntime threads and x264 that many threads. x264's count changes the output's
bytes, so it is one of the ``deface`` task's recorded parameters (:func:`task_params`): a run with
another count redoes the videos instead of keeping those of the other setting.
"""

from __future__ import annotations

import logging
import os
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from caltennis_data._lock import output_lock
from caltennis_data._threads import cpu_limit
from caltennis_data.batch.records import file_hashes, load_matching_record, record_path, write_record
from caltennis_data.batch.usage import TaskUsage
from caltennis_data.errors import CaltennisError
from caltennis_data.recording import ANONYMIZED_DIR, is_video_file

__all__ = ["STEPS", "TaskSpec", "run_task", "task_cpus", "task_params"]

log = logging.getLogger(__name__)

#: The steps in the order they run on a session (``--steps`` picks a subset).
STEPS = ("calibrate", "sync", "deface", "verify", "check", "pack")
#: Steps that run once per camera/video; the others run once per session.
PER_CAMERA = ("calibrate", "deface", "verify")


@dataclass(frozen=True)
class TaskSpec:
    """One unit of work, as sent to a worker.

    Attributes:
        key: Unique name, ``<session>/<step>[/<camera>]``.
        step: One of :data:`STEPS`.
        recording: The recording folder (absolute).
        session_id: Its session id.
        camera: The camera (per-camera steps), else None.
        video: The camera's original video (per-camera steps), else None.
        root: The dataset root (``pack``).
        params: Step options recorded with the result (``pack``'s overrides, ...; see :func:`task_params`).
        needs: Keys of tasks that must have succeeded before this one runs.
        after: Keys of tasks that must have finished (whatever their outcome) before it runs.
        num_cpus: CPUs the task declares to Ray.
        memory_bytes: Memory the task declares to Ray.
        cost_s: Its estimated CPU time, seconds (only ranks the tasks: ``plan.dispatch_order``).
    """

    key: str
    step: str
    recording: str
    session_id: str
    camera: str | None = None
    video: str | None = None
    root: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    needs: tuple[str, ...] = ()
    after: tuple[str, ...] = ()
    num_cpus: float = 1.0
    memory_bytes: int = 1 << 30
    cost_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def task_cpus(spec: TaskSpec) -> int:
    """The threads a task's work may use: the CPUs it declares (at least one)."""
    return max(1, int(spec.num_cpus))


def task_params(spec: TaskSpec) -> dict[str, Any]:
    """The parameters a task's outputs depend on, as recorded: its ``params`` and, for ``deface``,
    x264's thread count (``encode_threads``: the task's CPUs unless ``params`` gives it)."""
    if spec.step == "deface":
        return {"encode_threads": task_cpus(spec), **spec.params}
    return dict(spec.params)


def _videos(rec: Path) -> list[Path]:
    from caltennis_data.sync.pipeline import find_videos

    return list(find_videos(rec).values())


def _cameras(rec: Path) -> list[str]:
    from caltennis_data.sync.pipeline import find_videos

    return list(find_videos(rec))


#: The files beside each anonymized video: its mask log and its verification record.
_PROOF_SUFFIXES = (".masks.jsonl", ".verify.json")


def _anonymized_files(rec: Path) -> list[Path]:
    anon = rec / ANONYMIZED_DIR
    if not anon.is_dir():
        return []
    return [
        p
        for p in anon.iterdir()
        if p.is_file() and (is_video_file(p) or (not p.name.startswith(".") and p.name.endswith(_PROOF_SUFFIXES)))
    ]


def _session_files(rec: Path, *, anonymized: bool) -> list[Path]:
    files = [*_videos(rec), rec / "session.json", rec / "sync.json", *sorted((rec / "calib").glob("*.json"))]
    return files + (_anonymized_files(rec) if anonymized else [])


def _anonymized_video(spec: TaskSpec) -> Path:
    return Path(spec.recording) / "anonymized" / Path(str(spec.video)).name


def _masks_of(video: Path) -> Path:
    return video.with_name(video.stem + ".masks.jsonl")


def _inputs(spec: TaskSpec) -> list[Path]:
    rec = Path(spec.recording)
    if spec.step == "calibrate" and spec.camera is None:  # the session's cameras settled together
        return [*_videos(rec), rec / "session.json", rec / "sync.json"]
    if spec.step == "calibrate":  # session.json: declared placements
        return [Path(str(spec.video)), rec / "session.json"]
    if spec.step == "deface":
        return [Path(str(spec.video))]
    if spec.step == "verify":
        anon = _anonymized_video(spec)
        return [Path(str(spec.video)), anon, _masks_of(anon)]
    if spec.step == "sync":
        return [*_videos(rec), rec / "session.json", *sorted((rec / "calib").glob("*.json"))]
    return _session_files(rec, anonymized=True)  # check, pack


def _outputs(spec: TaskSpec) -> tuple[Path, list[Path]]:
    rec = Path(spec.recording)
    if spec.step == "calibrate":
        cams = [spec.camera] if spec.camera is not None else _cameras(rec)
        return rec, [rec / "calib" / f"{c}.json" for c in cams]
    if spec.step == "deface":
        anon = _anonymized_video(spec)
        return rec, [anon, _masks_of(anon)]
    if spec.step == "verify":
        from caltennis_data.privacy.verify import verify_record_path

        return rec, [verify_record_path(_anonymized_video(spec))]
    if spec.step == "sync":
        return rec, [rec / "sync.json"]
    if spec.step == "check":
        return rec, [rec / "check.json"]
    from caltennis_data.dataset import layout

    root = Path(spec.root)
    session = root / layout.session_dir(spec.session_id)
    return root, sorted(p for p in session.rglob("*") if p.is_file()) if session.is_dir() else []


def _calibrate(spec: TaskSpec) -> tuple[str, str]:
    from caltennis_data.calibration import calibrate_recording
    from caltennis_data.errors import CalibrationError

    cameras = None if spec.camera is None else [spec.camera]  # None: every camera, settled together
    results = calibrate_recording(spec.recording, cameras=cameras, pictures=False)
    failed = [str(r) for r in results.values() if isinstance(r, CalibrationError)]
    if failed:
        return "failed", "; ".join(failed)
    return "ok", "; ".join(
        f"{c}: {r.method}, RMSE {r.rmse_px:.2f} px, confidence {r.confidence:.2f}" for c, r in results.items()
    )


def _sync(spec: TaskSpec) -> tuple[str, str]:
    from caltennis_data.sync import sync_recording

    res = sync_recording(spec.recording)
    bad = {c: s.reason for c, s in res.cameras.items() if not s.synchronized}
    if bad:
        return "failed", "; ".join(f"{c} not synchronized: {why}" for c, why in bad.items())
    return "ok", f"reference {res.reference}, {len(res.cameras)} cameras synchronized"


def _deface(spec: TaskSpec) -> tuple[str, str]:
    from caltennis_data.privacy.video import deface_video

    dst = _anonymized_video(spec)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with output_lock(dst, "deface output"):  # one writer of a video and its mask log at a time
        r = deface_video(
            spec.video, dst, num_threads=task_cpus(spec), encode_threads=task_params(spec)["encode_threads"]
        )
    return "ok", f"{r.n_frames} frames, {r.n_frames_masked} masked, {r.fps:.1f} frames/s"


def _verify(spec: TaskSpec) -> tuple[str, str]:
    from caltennis_data.privacy.verify import verify_anonymization

    r = verify_anonymization(spec.video, _anonymized_video(spec), num_threads=task_cpus(spec))
    if not r.passed:
        return "failed", "verification FAILED: " + "; ".join(str(f) for f in r.findings[:3])
    c = r.counts
    return "ok", (
        f"passed: {c['faces_in_original']} faces on {c['frames_checked_for_faces']} frames, "
        f"{c['masks_checked']} masks checked"
    )


def _check(spec: TaskSpec) -> tuple[str, str]:
    from caltennis_data.protocol import check_recording

    report = check_recording(spec.recording, for_packing=True)
    report.write_json(Path(spec.recording) / "check.json")
    if report.exit_code != 0:
        codes = sorted({f.code for f in report.findings if getattr(f, "is_error", False)})
        return "failed", "protocol check FAILED: " + (", ".join(codes) or f"exit code {report.exit_code}")
    return "ok", "protocol check passed"


def _pack(spec: TaskSpec) -> tuple[str, str]:
    from caltennis_data.dataset.pack import pack_recording

    with warnings.catch_warnings():  # the overrides' warnings are in the result (and its metadata)
        warnings.simplefilter("ignore")
        r = pack_recording(spec.recording, spec.root, **spec.params)
    extra = f"; overrides: {', '.join(r.overrides)}" if r.overrides else ""
    return "ok", f"{len(r.cameras)} cameras, {r.num_clips} clips{extra}"


_RUN = {"calibrate": _calibrate, "sync": _sync, "deface": _deface, "verify": _verify, "check": _check, "pack": _pack}


def run_task(spec: TaskSpec | dict[str, Any]) -> dict[str, Any]:
    """Run (or skip, when its record matches) one task; never raises for a data problem.

    Returns:
        ``{"key", "step", "session_id", "camera", "status": "ok"|"failed", "detail", "reused",
        "seconds", "pid", "peak_rss_mb", "usage"}``; ``usage`` is the task's
        :class:`~caltennis_data.batch.usage.TaskUsage` (wall and CPU time, threads).
    """
    if isinstance(spec, dict):
        spec = TaskSpec(**{**spec, "needs": tuple(spec.get("needs", ())), "after": tuple(spec.get("after", ()))})
    with cpu_limit(task_cpus(spec)), TaskUsage() as usage:
        out = _run_task(spec)
    return {**out, "peak_rss_mb": _peak_rss_mb(), "usage": usage.as_dict()}


def _run_task(spec: TaskSpec) -> dict[str, Any]:
    t0 = time.perf_counter()
    out = {
        "key": spec.key,
        "step": spec.step,
        "session_id": spec.session_id,
        "camera": spec.camera,
        "reused": False,
        "pid": os.getpid(),
    }
    rec_file = record_path(Path(spec.recording), spec.step, spec.camera)
    try:
        inputs = file_hashes(Path(spec.recording), _inputs(spec))
        base, _ = _outputs(spec)
        params = task_params(spec)
        prior = load_matching_record(rec_file, params=params, inputs=inputs, output_base=base)
        if prior is not None:
            return {
                **out,
                "status": prior["status"],
                "detail": prior["detail"],
                "reused": True,
                "seconds": time.perf_counter() - t0,
            }
        if rec_file.exists():
            rec_file.unlink()  # stale: the outputs are about to change
        status, detail = _RUN[spec.step](spec)
        base, produced = _outputs(spec)
        write_record(
            rec_file,
            step=spec.step,
            item=spec.camera,
            params=params,
            inputs=inputs,
            outputs=file_hashes(base, produced),
            status=status,
            detail=detail,
        )
    except CaltennisError as exc:  # the data's problem, said by the library: reported, not raised
        status, detail = "failed", f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - one item's crash must not stop the batch
        log.debug("task %s crashed", spec.key, exc_info=True)
        status, detail = "failed", f"could not run: {type(exc).__name__}: {exc}"
    return {**out, "status": status, "detail": detail, "seconds": time.perf_counter() - t0}


def _peak_rss_mb() -> float:
    """Peak resident memory of this worker process so far (over every task it ran), MB."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
