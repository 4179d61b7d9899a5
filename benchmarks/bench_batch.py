"""Benchmark: ``caltennis batch`` on Ray with 1 and 2 workers vs the plain serial commands.

Run (defaults: 4 sessions x 2 cameras x 10 frames at 1080p, 9-11 min on an idle 2-core machine):
``nice python benchmarks/bench_batch.py [--sessions 4] [--cameras 2] [--frames 10]
[--results benchmarks/results] [--tag NAME] [--work DIR] [--runs serial,1,2]``

Issue 18 targets, on this 2-core machine with 4 short 1080p sessions: 2 workers run the chain
>= 1.8x faster than 1 worker, and 1 Ray worker is within 10 % of the plain serial commands.

In one run, on fresh copies of the same sessions each time
(:func:`caltennis_data.testing.batch.court_recording`: rendered court frames from the end
cameras at 1920x1080, which calibrate; no audio, so ``sync`` is left out and the sessions'
``sync.json`` is used):

1. serial: for each session, one after the other, the single commands a contributor types
   (``calibrate --no-pictures``, ``deface --workers 1``, ``deface --verify --workers 1``,
   ``check --for-packing``, ``pack --allow-protocol-errors``), each its own process;
2. ``run_batch(max_workers=1)`` on a local Ray (started once, its start-up timed apart);
3. ``run_batch(max_workers=2)`` on the same Ray.

Where the time goes, measured so that it means something on a loaded machine too
(:mod:`caltennis_data.batch.usage`): every task (every serial command) records its wall
interval, its CPU time (all its threads, and the thread that ran it alone), its most live
threads and the thread settings of its libraries; the driver records when it submitted and
collected each task (what is not the task's own wall time is Ray's share); the CPU time of
the Ray processes (raylet, GCS, idle workers) is read from ``/proc``. It prints the wall
times and the two ratios, the machine, the load average and how busy the machine's CPUs
were during each part (others' work included), per-step CPU time of each part, the 2-worker
run's occupancy (the time one of the two workers had nothing to do) and the Ray overhead,
and writes to ``--results``: ``batch_tasks<tag>.md`` (all of it plus one row per task) and
``batch_gantt<tag>.png`` (every task of every part on its worker's lane, against time).

``--work DIR`` keeps the generated sessions in ``DIR/src`` for the next run (the copies are
always fresh); ``--runs`` runs a subset of the parts (the ratios need all three).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STEPS = ("calibrate", "deface", "verify", "check", "pack")
PACK = {"allow_protocol_errors": True, "clip_seconds": 0.1}
COLORS = {"calibrate": "#4c72b0", "deface": "#dd8452", "verify": "#55a868", "check": "#c44e52", "pack": "#8172b3"}

#: Runs one single command under caltennis_data.batch.usage.TaskUsage (the same measurement as a
#: batch task) and writes its figures to argv[1]; the command itself is `python -m caltennis_data`.
_PROBE = r"""
import atexit, json, runpy, sys
from caltennis_data.batch.usage import TaskUsage
out = sys.argv.pop(1)
usage = TaskUsage().__enter__()
def _write():
    usage.__exit__(None, None, None)
    with open(out, "w") as fh:
        json.dump(usage.as_dict(), fh)
atexit.register(_write)
sys.argv[0] = "caltennis"
runpy.run_module("caltennis_data", run_name="__main__", alter_sys=True)
"""


# -- machine -------------------------------------------------------------------------------------


def _cpu_busy() -> tuple[int, int]:
    """(busy, total) jiffies of all CPUs of the machine since boot (/proc/stat)."""
    with open("/proc/stat") as fh:
        f = [int(x) for x in fh.readline().split()[1:]]
    idle = f[3] + f[4]
    return sum(f) - idle, sum(f)


def _tree_cpu(root: int) -> float:
    """CPU seconds (user + system) of the live descendants of process ``root`` (/proc)."""
    parent, cpu = {}, {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat", "rb") as fh:
                f = fh.read().rsplit(b")", 1)[1].split()
        except OSError:
            continue
        parent[int(d)], cpu[int(d)] = int(f[1]), (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    total = 0.0
    for pid in cpu:
        p = parent.get(pid)
        while p and p != root:
            p = parent.get(p)
        if p == root:
            total += cpu[pid]
    return total


class Part:
    """One part of the benchmark: wall time, load, how busy the machine was, and its tasks."""

    def __init__(self, name: str):
        self.name, self.tasks, self.extra = name, [], {}

    def __enter__(self) -> "Part":
        self.load0, self.busy0, self.t0 = os.getloadavg(), _cpu_busy(), time.time()
        self.tree0 = _tree_cpu(os.getpid())
        return self

    def __exit__(self, *exc) -> None:
        self.t1, self.load1, busy1 = time.time(), os.getloadavg(), _cpu_busy()
        self.wall = self.t1 - self.t0
        self.machine_busy = (busy1[0] - self.busy0[0]) / max(1, busy1[1] - self.busy0[1])
        self.tree_cpu = _tree_cpu(os.getpid()) - self.tree0


# -- the three parts -----------------------------------------------------------------------------


def _command(part: Part, step: str, session: str, probe_dir: Path, *args) -> int:
    """One serial command under the probe; its task row goes to ``part.tasks``."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    figures = probe_dir / f"{len(part.tasks)}.json"
    start = time.time()
    proc = subprocess.Popen(
        [sys.executable, "-c", _PROBE, str(figures), *map(str, args)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    end = time.time()
    usage = json.loads(figures.read_text()) if figures.is_file() else {}
    usage.update(
        start=start,
        end=end,
        wall_s=end - start,
        cpu_s=ru.ru_utime + ru.ru_stime,  # the whole process
        cpu_user_s=ru.ru_utime,
        cpu_system_s=ru.ru_stime,
        minor_faults=ru.ru_minflt,
    )
    if usage.get("cpu_task_thread_s"):
        usage["threads_cpu_ratio"] = usage["cpu_s"] / usage["cpu_task_thread_s"]
    part.tasks.append(
        {
            "step": step,
            "session_id": session,
            "camera": None,
            "status": proc.returncode,
            "usage": usage,
            "pid": proc.pid,
        }
    )
    return proc.returncode


def _serial(part: Part, recs: list[Path], root: Path, probe_dir: Path) -> None:
    probe_dir.mkdir(parents=True, exist_ok=True)
    for rec in recs:
        sid = json.loads((rec / "session.json").read_text())["session_id"]
        for step, args in (
            ("calibrate", ("calibrate", rec, "--no-pictures")),
            ("deface", ("deface", rec, rec / "anonymized", "--workers", "1")),
            ("verify", ("deface", "--verify", rec, rec / "anonymized", "--workers", "1")),
            ("check", ("check", rec, "--for-packing")),
            ("pack", ("pack", rec, root, "--allow-protocol-errors", "--clip-seconds", "0.1")),
        ):
            _command(part, step, sid, probe_dir, *args)


def _copies(src: list[Path], dst: Path) -> list[Path]:
    return [Path(shutil.copytree(r, dst / r.name)) for r in src]


# -- analysis ------------------------------------------------------------------------------------


def _occupancy(tasks: list[dict[str, Any]], t0: float, t1: float, slots: int) -> dict[str, float]:
    """Seconds with 0..slots tasks running, the idle slot-seconds, and the tail (seconds from the
    last moment all slots were busy to the end)."""
    events = sorted([(t["usage"]["start"], 1) for t in tasks] + [(t["usage"]["end"], -1) for t in tasks])
    n, last, at = 0, t0, {k: 0.0 for k in range(slots + 1)}
    full_until = t0
    for when, d in events:
        at[min(n, slots)] += when - last
        if n >= slots:
            full_until = when
        n, last = n + d, when
    at[0] += max(0.0, t1 - last)
    idle = sum((slots - k) * s for k, s in at.items())
    return {"by_running": at, "idle_slot_s": idle, "idle_share": idle / (slots * (t1 - t0)), "tail_s": t1 - full_until}


def _lanes(tasks: list[dict[str, Any]]) -> list[int]:
    """A lane per task such that the tasks of one lane do not overlap (interval partitioning)."""
    order = sorted(range(len(tasks)), key=lambda i: tasks[i]["usage"]["start"])
    ends: list[float] = []
    lane = [0] * len(tasks)
    for i in order:
        u = tasks[i]["usage"]
        free = [k for k, e in enumerate(ends) if e <= u["start"] + 1e-6]
        k = free[0] if free else len(ends)
        if k == len(ends):
            ends.append(0.0)
        ends[k], lane[i] = u["end"], k
    return lane


def _per_step(part: Part) -> dict[str, dict[str, float]]:
    out = {}
    for s in STEPS:
        us = [t["usage"] for t in part.tasks if t["step"] == s and t.get("usage")]
        if not us:
            continue
        ratios = [u["threads_cpu_ratio"] for u in us if u.get("threads_cpu_ratio")]
        out[s] = {
            "n": len(us),
            "wall_s": sum(u["wall_s"] for u in us),
            "cpu_s": sum(u["cpu_s"] + u.get("cpu_children_s", 0.0) for u in us),
            "task_thread_s": sum(u.get("cpu_task_thread_s") or 0.0 for u in us),
            "system_s": sum(u.get("cpu_system_s") or 0.0 for u in us),
            "faults": sum(u.get("minor_faults") or 0 for u in us),
            "ratio": statistics.median(ratios) if ratios else float("nan"),
            "max_threads": max((u.get("max_threads") or 0) for u in us),
        }
    return out


def _ray_overhead(part: Part) -> dict[str, float]:
    gaps = [
        (t["driver"]["collected"] - t["driver"]["submitted"]) - t["usage"]["wall_s"]
        for t in part.tasks
        if t.get("driver") and t.get("usage")
    ]
    return {"sum_s": sum(gaps), "median_s": statistics.median(gaps) if gaps else 0.0, "max_s": max(gaps, default=0.0)}


def _simulate(order: list, seconds: dict[str, float], slots: int) -> float:
    """The makespan of ``order`` on ``slots`` idle workers, each task taking ``seconds[key]``, with
    run_batch's rule: whenever a worker is free, the first task of ``order`` whose tasks it waits
    for have finished starts."""
    pending, running, done_at, t = list(order), [], {}, 0.0
    while pending or running:
        while len(running) < slots:
            ready = next((s for s in pending if all(done_at.get(k, 1e300) <= t for k in (*s.needs, *s.after))), None)
            if ready is None:
                break
            pending.remove(ready)
            running.append((t + seconds[ready.key], ready.key))
        running.sort()
        t, key = running.pop(0)
        done_at[key] = t
    return t


def _model(specs: list, part: "Part") -> str:
    """Idle-machine makespans from the measured task CPU times: plan order vs critical-path order."""
    from caltennis_data.batch.plan import dispatch_order

    by_key = {t["key"]: t for t in part.tasks if t.get("key")}
    gap = max(0.0, _ray_overhead(part)["median_s"])
    seconds = {s.key: by_key[s.key]["usage"]["cpu_s"] + gap for s in specs if s.key in by_key}
    specs = [s for s in specs if s.key in seconds]
    one = _simulate(specs, seconds, 1)
    plan2, crit2 = _simulate(specs, seconds, 2), _simulate(dispatch_order(specs), seconds, 2)
    return (
        f"- model of an idle machine (each task lasting its CPU time in '{part.name}' + the median Ray share "
        f"{gap:.2f} s; no contention between the two workers): 1 worker {one:.1f} s; 2 workers in plan order "
        f"{plan2:.1f} s (**{one / plan2:.2f}x**), in critical-path order {crit2:.1f} s (**{one / crit2:.2f}x**)"
    )


def _gantt(parts: list[Part], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heights = [1 + max(_lanes(p.tasks), default=0) for p in parts]
    fig, axes = plt.subplots(
        len(parts),
        1,
        figsize=(12, 1.0 + sum(0.6 + 0.35 * h for h in heights)),
        gridspec_kw={"height_ratios": heights},
        squeeze=False,
    )
    span = max(p.wall for p in parts)
    for ax, p in zip(axes[:, 0], parts):
        lanes = _lanes(p.tasks)
        for t, lane in zip(p.tasks, lanes):
            u = t["usage"]
            ax.barh(
                lane,
                u["end"] - u["start"],
                left=u["start"] - p.t0,
                height=0.8,
                color=COLORS[t["step"]],
                edgecolor="black",
                linewidth=0.4,
            )
            if u["end"] - u["start"] > span / 60:
                ax.text(u["start"] - p.t0 + 0.3, lane, t["session_id"][-1], va="center", fontsize=7)
        n = 1 + max(lanes, default=0)
        ax.set_yticks(range(n), [f"lane {k}" for k in range(n)])
        ax.set_xlim(0, span * 1.01)
        ax.invert_yaxis()
        ax.set_title(
            f"{p.name}: {p.wall:.1f} s wall, machine CPUs {100 * p.machine_busy:.0f} % busy, "
            f"load {p.load0[0]:.1f}->{p.load1[0]:.1f}",
            fontsize=9,
            loc="left",
        )
    axes[-1, 0].set_xlabel("seconds since the start of the part (letter: session)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in COLORS.values()]
    fig.legend(handles, list(COLORS), loc="upper right", ncol=len(COLORS), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _task_rows(part: Part) -> list[str]:
    rows = []
    lanes = _lanes(part.tasks)
    for t, lane in sorted(zip(part.tasks, lanes), key=lambda x: x[0]["usage"]["start"]):
        u, s = t["usage"], t["usage"].get("settings", {})
        over = ""
        if t.get("driver"):
            over = f"{(t['driver']['collected'] - t['driver']['submitted']) - u['wall_s']:.2f}"
        rows.append(
            f"| {part.name} | {t['session_id'][-1]} | {t['step']} | {t.get('camera') or ''} | {lane} | {t.get('pid')} | "
            f"{u['start'] - part.t0:.1f} | {u['wall_s']:.1f} | {u['cpu_s'] + u.get('cpu_children_s', 0.0):.1f} | "
            f"{(u.get('cpu_task_thread_s') or 0):.1f} | {(u.get('cpu_system_s') or 0):.1f} | "
            f"{(u.get('minor_faults') or 0) / 1e3:.0f} | {u.get('threads_cpu_ratio') or float('nan'):.2f} | "
            f"{u.get('max_threads')} | {s.get('OMP_NUM_THREADS')} | {s.get('opencv_threads')} | "
            f"{json.dumps(s.get('pools'))} | {over} |"
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--cameras", type=int, default=2, choices=(1, 2))
    ap.add_argument("--frames", type=int, default=10, help="frames per video (1080p)")
    ap.add_argument("--results", type=Path, default=REPO / "benchmarks" / "results", help="folder of the outputs")
    ap.add_argument("--tag", default="", help="suffix of the output names (batch_tasks<tag>.md, batch_gantt<tag>.png)")
    ap.add_argument("--work", type=Path, default=None, help="keep the generated sessions here for the next run")
    ap.add_argument("--runs", default="serial,1,2", help="parts to run (serial, 1, 2)")
    args = ap.parse_args()
    runs = [r.strip() for r in args.runs.split(",") if r.strip()]

    import ray

    from caltennis_data.batch import run_batch
    from caltennis_data.batch.plan import plan_batch
    from caltennis_data.testing.batch import court_recording

    load0 = os.getloadavg()
    keep = args.work is not None
    work = args.work if keep else Path(tempfile.mkdtemp(prefix="bench-batch-"))
    copies = work / f"copies-{os.getpid()}"
    cams = ("S_06", "N_05")[: args.cameras]
    t0 = time.perf_counter()
    src = []
    for i in range(args.sessions):
        d = work / "src" / f"{args.cameras}x{args.frames}" / f"s{i}"
        if not (keep and (d / "session.json").is_file() and all((d / f"{c}.mov").is_file() for c in cams)):
            shutil.rmtree(d, ignore_errors=True)
            court_recording(
                d,
                f"2026-03-14_bench-court_{chr(65 + i)}",
                cameras=cams,
                size=(1920, 1080),
                n_frames=args.frames,
                seed=i,
            )
        src.append(d)
    make_s = time.perf_counter() - t0
    plan = plan_batch(src, STEPS, work / "root-plan", PACK)  # the tasks' keys and order, for the model

    parts: list[Part] = []
    try:
        if "serial" in runs:
            with Part("serial commands") as p:
                _serial(p, _copies(src, copies / "serial"), copies / "root_serial", copies / "probe")
            parts.append(p)
            print(f"serial commands: {p.wall:.1f} s", flush=True)
        ray_start_s = None
        if any(r in runs for r in ("1", "2")):
            t = time.perf_counter()
            ray.init(
                address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.WARNING
            )
            ray_start_s = time.perf_counter() - t
            try:
                for n in (1, 2):
                    if str(n) not in runs:
                        continue
                    recs = _copies(src, copies / f"ray{n}")
                    with Part(f"run_batch, {n} Ray worker{'s' if n > 1 else ''}") as p:
                        rep = run_batch(
                            recs, copies / f"root_ray{n}", steps=STEPS, max_workers=n, pack_options=PACK, progress=False
                        )
                    p.tasks = [r for r in rep.results if r.get("usage")]  # a skipped task never ran
                    p.extra["slots"] = n
                    p.extra["statuses"] = {
                        s: sorted({r["status"] for r in rep.results if r["step"] == s}) for s in STEPS
                    }
                    parts.append(p)
                    print(f"{p.name}: {p.wall:.1f} s (run_batch {rep.seconds:.1f} s)", flush=True)
            finally:
                ray.shutdown()
    finally:
        shutil.rmtree(copies, ignore_errors=True)
        if not keep:
            shutil.rmtree(work, ignore_errors=True)
    load1 = os.getloadavg()
    by = {p.name.split(",")[-1].strip(): p for p in parts}
    serial, one, two = by.get("serial commands"), by.get("1 Ray worker"), by.get("2 Ray workers")

    lines = [
        "# Batch on Ray vs serial commands (issue 18)\n",
        f"Machine: {platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"Ray {ray.__version__}. Load average (1/5/15 min) before {load0[0]:.1f}/{load0[1]:.1f}/{load0[2]:.1f}, "
        f"after {load1[0]:.1f}/{load1[1]:.1f}/{load1[2]:.1f}.\n",
        f"Work: {args.sessions} sessions x {args.cameras} camera(s) x {args.frames} frames at 1920x1080 "
        f"(made in {make_s:.1f} s); steps {','.join(STEPS)}."
        + (f" Local Ray start-up {ray_start_s:.1f} s (not in the figures)." if ray_start_s else "")
        + "\n",
        "| part | wall s | machine CPUs busy (all users) | load 1 min before -> after | CPU s of its tasks "
        "| of that, the task's own thread | CPU s of all its processes |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in parts:
        cpu = sum(t["usage"]["cpu_s"] + t["usage"].get("cpu_children_s", 0.0) for t in p.tasks)
        own = sum(t["usage"].get("cpu_task_thread_s") or 0.0 for t in p.tasks)
        tree = p.tree_cpu if p is not serial else cpu
        lines.append(
            f"| {p.name} | {p.wall:.1f} | {100 * p.machine_busy:.0f} % | {p.load0[0]:.1f} -> {p.load1[0]:.1f} "
            f"| {cpu:.1f} | {own:.1f} | {tree:.1f} |"
        )
    lines.append("")
    if one and two:
        lines.append(f"- 2 workers vs 1: **{one.wall / two.wall:.2f}x** faster (target >= 1.8x)")
    if one and serial:
        lines.append(
            f"- 1 Ray worker vs serial: **{one.wall / serial.wall:.3f}** of the serial time "
            "(target within 10 %: <= 1.1; below 1 the batch is the faster)"
        )
    for p in parts:
        if p.extra.get("slots"):
            occ = _occupancy(p.tasks, p.t0, p.t1, p.extra["slots"])
            ov = _ray_overhead(p)
            lines.append(
                f"- {p.name}: tasks running "
                + ", ".join(f"{k}: {s:.1f} s" for k, s in occ["by_running"].items())
                + f"; idle worker-seconds {occ['idle_slot_s']:.1f} ({100 * occ['idle_share']:.0f} %), "
                f"tail {occ['tail_s']:.1f} s; Ray's share per task (collected - submitted - task wall) "
                f"median {ov['median_s']:.2f} s, max {ov['max_s']:.2f} s, sum {ov['sum_s']:.1f} s; "
                f"statuses {p.extra['statuses']}"
            )
    base = one or two
    if base is not None:
        lines.append(_model(plan, base))
    rss = [
        t.get("peak_rss_mb")
        for p in parts
        for t in p.tasks
        if t["step"] in ("deface", "verify") and t.get("peak_rss_mb")
    ]
    if rss:
        lines.append(f"- peak RSS of a worker after deface/verify tasks: max {max(rss):.0f} MB (over {len(rss)} tasks)")
    lines += [
        "",
        "Per step: tasks, sum of wall s, sum of CPU s, of that the task's own thread, median "
        "CPU/own-thread ratio (threads at work), most live threads; CPU s in the kernel and minor page "
        "faults (serial: of the command's process, its interpreter start included):",
        "",
        "| part | " + " | ".join(STEPS) + " |",
        "|---|" + "---|" * len(STEPS),
    ]
    for p in parts:
        ps = _per_step(p)
        lines.append(
            f"| {p.name} | "
            + " | ".join(
                (
                    f"{d['n']}: {d['wall_s']:.1f} / {d['cpu_s']:.1f} / {d['task_thread_s']:.1f} s, x{d['ratio']:.2f}, "
                    f"{d['max_threads']} thr; kernel {d['system_s']:.1f} s, {d['faults'] / 1e6:.2f} M faults"
                )
                if (d := ps.get(s))
                else "-"
                for s in STEPS
            )
            + " |"
        )
    summary = "\n".join(lines) + "\n"
    print(summary)
    args.results.mkdir(parents=True, exist_ok=True)
    table = [
        "",
        "## Tasks",
        "",
        "start: seconds since the part began; lane: a row of the Gantt chart (tasks of one lane do not overlap); "
        "ratio: CPU / own-thread CPU; Ray s: collected - submitted - task wall.",
        "",
        "| part | session | step | camera | lane | pid | start | wall s | CPU s | own thread s | kernel s | "
        "k faults | ratio | most threads | OMP_NUM_THREADS | OpenCV threads | BLAS/OpenMP pools | Ray s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in parts:
        table += _task_rows(p)
    out_md = args.results / f"batch_tasks{args.tag}.md"
    out_md.write_text(summary + "\n".join(table) + "\n")
    out_png = args.results / f"batch_gantt{args.tag}.png"
    if parts:
        _gantt(parts, out_png)
    print(f"wrote {out_md} and {out_png}")


if __name__ == "__main__":
    main()
