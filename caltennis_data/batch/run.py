"""``run_batch``: the contributor chain over many recordings, as Ray tasks.

The driver (this process) plans the tasks (:mod:`caltennis_data.batch.plan`), submits each one
to Ray when the tasks it waits for have finished, with its declared CPU and memory, the ready
task with the longest critical path first and no more at once than the cluster has CPUs (or
``max_workers``), and collects the results as they come. Ray retries a task whose worker died
(``max_retries``); a task that still cannot finish is reported failed, and the tasks that need it are skipped. A
failing item never stops the others. One progress bar on stderr counts every task, with the
per-step counts and an ETA.

Every output is written by the library functions the single commands use, atomically, then
recorded (:mod:`caltennis_data.batch.records`), so a re-run after any interruption (a killed
worker, a killed driver) redoes exactly what is missing, stale or half-written.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

from caltennis_data._threads import thread_env
from caltennis_data.batch.cluster import connect
from caltennis_data.batch.heap import worker_env
from caltennis_data.batch.plan import dispatch_order, parse_steps, plan_batch, read_recording_list
from caltennis_data.batch.report import BatchReport
from caltennis_data.batch.tasks import STEPS, TaskSpec, run_task, task_cpus
from caltennis_data.errors import DatasetError, UsageError
from caltennis_data.units import Pathlike

__all__ = ["run_batch", "TASK_RETRIES"]

#: How often Ray reruns a task whose worker process died.
TASK_RETRIES = 3


def _remote_task(spec: dict[str, Any]) -> dict[str, Any]:
    """What a Ray worker runs: the task, plus the node it ran on."""
    import ray

    out = run_task(spec)
    out["node_id"] = ray.get_runtime_context().get_node_id()
    return out


def _skipped(spec: TaskSpec, why: str) -> dict[str, Any]:
    return {
        "key": spec.key,
        "step": spec.step,
        "session_id": spec.session_id,
        "camera": spec.camera,
        "status": "skipped",
        "detail": why,
        "reused": False,
        "seconds": 0.0,
        "node_id": None,
    }


def _crashed(spec: TaskSpec, exc: BaseException) -> dict[str, Any]:
    return {
        **_skipped(
            spec,
            f"could not run after {TASK_RETRIES} retries: {type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''}",
        ),
        "status": "failed",
    }


class _Progress:
    """One tqdm bar over all tasks; its postfix shows each step's finished/total."""

    def __init__(self, specs: Sequence[TaskSpec], enabled: bool):
        self.total = {s: sum(t.step == s for t in specs) for s in STEPS}
        self.done = dict.fromkeys(STEPS, 0)
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=len(specs), desc="batch", unit="task", file=sys.stderr, dynamic_ncols=True)
            self._postfix()

    def _postfix(self) -> None:
        assert self.bar is not None
        self.bar.set_postfix_str(" ".join(f"{s} {self.done[s]}/{n}" for s, n in self.total.items() if n), refresh=False)

    def advance(self, step: str) -> None:
        self.done[step] += 1
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _check_root(root: Path, steps: Sequence[str]) -> None:
    if "pack" not in steps:
        return
    from caltennis_data.dataset.pack import check_root

    try:
        check_root(root)
    except DatasetError as exc:
        raise UsageError(f"--root {root}: {exc}") from exc


def run_batch(
    recordings: Sequence[Pathlike],
    root: Pathlike,
    *,
    steps: str | Sequence[str] = STEPS,
    address: str | None = None,
    max_workers: int | None = None,
    pack_options: Mapping[str, Any] | None = None,
    progress: bool = True,
) -> BatchReport:
    """Run the contributor chain over many recordings on Ray; returns the :class:`BatchReport`.

    Args:
        recordings: Recording folders, or text files listing them (one a line).
        root: The dataset root ``pack`` adds the sessions to.
        steps: The steps to run (a subset of ``check,calibrate,sync,deface,verify,pack``; they
            run in the chain's order whatever order they are given in).
        address: None: a local Ray on this machine; ``"auto"`` or ``"HOST:PORT"``: join that cluster.
        max_workers: Most tasks at once (default: the CPUs Ray has).
        pack_options: Passed to :func:`~caltennis_data.dataset.pack.pack_recording`
            (``allow_protocol_errors``, ``allow_unverified_faces``, ``clip_seconds``): the same
            gates and overrides as ``caltennis pack``.
        progress: Show the progress bar on stderr.

    Raises:
        UsageError: Bad steps, missing recordings, a root that is not a dataset root, a session
            given twice, ``max_workers`` < 1, no cluster at ``address``; checked before any work.
        MissingDependencyError: Ray is not installed (``pip install 'caltennis-data[ray]'``).
    """
    chosen = parse_steps(steps)
    if max_workers is not None and max_workers < 1:
        raise UsageError(f"max_workers must be >= 1, got {max_workers}")
    recs = read_recording_list(recordings)
    if not recs:
        raise UsageError("no recordings given")
    root_p = Path(root)
    _check_root(root_p, chosen)
    specs = plan_batch(recs, chosen, root_p, pack_options)
    report = BatchReport(chosen, str(root_p.resolve()))
    t0 = time.perf_counter()
    with connect(address, max_workers) as ray:
        env = worker_env()  # large buffers on huge pages (heap.py)
        remote = ray.remote(_remote_task)
        results: dict[str, dict[str, Any]] = {}
        submitted: dict[str, float] = {}  # wall clock at submission: with the task's usage, Ray's share
        waiting = dispatch_order(specs)  # the longest critical path first (plan.py)
        running: dict[Any, TaskSpec] = {}
        bar = _Progress(specs, progress)
        try:
            while waiting or running:
                # no more tasks in flight than CPUs: Ray would start queued tasks in its own
                # order, not the critical-path order (a cluster may grow: asked every round)
                limit = max_workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
                for spec in list(waiting):
                    if len(running) >= limit:
                        break
                    if any(k not in results for k in (*spec.needs, *spec.after)):
                        continue
                    waiting.remove(spec)
                    failed = [k for k in spec.needs if results[k]["status"] != "ok"]
                    if failed:
                        results[spec.key] = _skipped(spec, f"needs {', '.join(failed)}, which did not succeed")
                        bar.advance(spec.step)
                        continue
                    ref = remote.options(
                        num_cpus=spec.num_cpus,
                        memory=spec.memory_bytes,
                        max_retries=TASK_RETRIES,
                        name=f"caltennis-{spec.step} {spec.key}",
                        # the thread pools sized when a library loads: to the task's CPUs too
                        runtime_env={"env_vars": {**env, **thread_env(task_cpus(spec))}},
                    ).remote(spec.to_dict())
                    running[ref] = spec
                    submitted[spec.key] = time.time()
                if not running:
                    continue
                done, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
                for ref in done:
                    spec = running.pop(ref)
                    try:
                        results[spec.key] = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001 - a worker that died past its retries
                        results[spec.key] = _crashed(spec, exc)
                    results[spec.key]["driver"] = {"submitted": submitted[spec.key], "collected": time.time()}
                    bar.advance(spec.step)
        except BaseException:
            for ref in running:
                ray.cancel(ref, force=True)
            raise
        finally:
            bar.close()
    report.results = [results[s.key] for s in specs]
    report.seconds = time.perf_counter() - t0
    return report
