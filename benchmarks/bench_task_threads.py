"""Benchmark: the CPUs one batch task keeps busy, with and without the task's CPU budget.

Run: ``nice python benchmarks/bench_task_threads.py [--frames 10] [--repeats 2] [--results DIR]``
(about 2 min on an idle 2-core machine).

Issue 18's scaling target (2 Ray workers >= 1.8x faster than 1 on 2 cores) needs a task that
declares one CPU to use one. On one 1920x1080 court video
(:func:`caltennis_data.testing.batch.court_recording`), each of ``deface``, ``verify`` and
``calibrate`` runs alone, in a fresh process with a Ray worker's environment, two ways in the same
run:

* ``pools by the machine``: the library calls as batch tasks made them before the budget (and as
  the single commands still do): decoder frame threads and OpenCV's pool sized by the machine's
  cores, x264 on ``ENCODE_THREADS`` (2), one onnxruntime thread, ``OMP_NUM_THREADS=1`` (Ray's);
* ``budget``: :func:`caltennis_data.batch.tasks.run_task`, as a Ray worker runs it (inside
  ``cpu_limit(1)``, x264 on 1 thread, the :func:`~caltennis_data._threads.thread_env` variables).

Per run it prints and writes (``batch_threads.md``) the wall time, the CPU time of the process
and of the thread that ran the task, their ratio (busy threads: independent of the machine's
load) and CPU / wall (the cores used: meaningful only when the machine is otherwise idle), with
the load average.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STEPS = ("deface", "verify", "calibrate")
MODES = ("pools by the machine", "budget")

#: One task in this (fresh) process: argv = recording, step, mode; prints its usage as JSON.
_CHILD = r"""
import json, sys
from pathlib import Path
from caltennis_data.batch.tasks import TaskSpec, run_task
from caltennis_data.batch.usage import TaskUsage
rec, step, mode = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
video = rec / "S_06.mov"
anon = rec / "anonymized" / "S_06.mov"
if mode == "budget":
    out = run_task(TaskSpec(f"a/{step}/S_06", step, str(rec), "a", "S_06", str(video), str(rec)))
    assert out["status"] == "ok", out
    usage = out["usage"]
else:
    with TaskUsage() as u:
        if step == "deface":
            from caltennis_data.privacy.video import deface_video
            deface_video(video, anon, num_threads=1)
        elif step == "verify":
            from caltennis_data.privacy.verify import verify_anonymization
            assert verify_anonymization(video, anon, num_threads=1).passed
        else:
            from caltennis_data.calibration import calibrate_recording
            calibrate_recording(rec, cameras=["S_06"], pictures=False)
    usage = u.as_dict()
print(json.dumps(usage))
"""


def _worker_env(mode: str) -> dict[str, str]:
    from caltennis_data._threads import thread_env
    from caltennis_data.batch.heap import worker_env

    env = dict(os.environ, PYTHONPATH=str(REPO), **worker_env(), OMP_NUM_THREADS="1")
    return {**env, **thread_env(1)} if mode == "budget" else env


def _one(rec: Path, step: str, mode: str) -> dict:
    load = os.getloadavg()[0]
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(rec), step, mode],
        env=_worker_env(mode),
        capture_output=True,
        text=True,
        check=True,
    )
    u = json.loads(out.stdout.strip().splitlines()[-1])
    return {
        "step": step,
        "mode": mode,
        "wall_s": u["wall_s"],
        "cpu_s": u["cpu_s"],
        "own_s": u["cpu_task_thread_s"],
        "ratio": u["threads_cpu_ratio"],
        "cores": u["cpu_s"] / u["wall_s"],
        "max_threads": u["max_threads"],
        "load": (load + os.getloadavg()[0]) / 2,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=10, help="frames of the 1080p video")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each task and mode")
    ap.add_argument("--results", type=Path, default=REPO / "benchmarks" / "results")
    args = ap.parse_args()
    from caltennis_data.testing.batch import court_recording

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        src = court_recording(
            Path(tmp) / "src", "2026-03-14_bench-court_A", cameras=("S_06",), size=(1920, 1080), n_frames=args.frames
        )
        for k in range(args.repeats):
            for mode in MODES:  # alternating, so that a change of load hits both
                rec = Path(tmp) / f"{k}_{mode.replace(' ', '_')}"
                shutil.copytree(src, rec)
                for step in STEPS:  # verify reads deface's output
                    rows.append(_one(rec, step, mode))
                    r = rows[-1]
                    print(
                        f"{step:9s} {mode:21s} wall {r['wall_s']:6.2f} s  CPU {r['cpu_s']:6.2f} s  own thread "
                        f"{r['own_s']:6.2f} s  CPU/own {r['ratio']:.3f}  CPU/wall {r['cores']:.2f}  load {r['load']:.1f}",
                        flush=True,
                    )
    lines = [
        "# One batch task's CPUs, with and without its CPU budget (`benchmarks/bench_task_threads.py`)",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}; one 1920x1080 video of {args.frames} frames, each task alone in a fresh "
        "process. CPU/own: CPU time of the process over that of the task's thread (busy threads, "
        "independent of the load); CPU/wall: cores used (meaningful only on an idle machine).",
        "",
        "| step | threads | wall s | CPU s | own thread s | CPU/own | CPU/wall | most threads | load |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['step']} | {r['mode']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['own_s']:.2f} | "
            f"{r['ratio']:.3f} | {r['cores']:.2f} | {r['max_threads']} | {r['load']:.1f} |"
        )
    args.results.mkdir(parents=True, exist_ok=True)
    (args.results / "batch_threads.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.results / 'batch_threads.md'}")


if __name__ == "__main__":
    main()
