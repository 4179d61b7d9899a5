"""Benchmark: CPU time of ``calibrate_view`` on the real dev set, this checkout against a base checkout.

The machine is shared, so the two are measured in the same run, interleaved item by item: for
each picture, ``bench_calibration_real.py --only ID`` of the base checkout, then of this one,
each in its own process (``PYTHONPATH`` set to its checkout). The CPU time is the process time
of the calibration call alone (what ``bench_calibration_real.py`` reports), so imports and
reading the picture are not in it. Every outcome field of the two runs is compared too (the
speed work must not change any result).

Usage::

    git worktree add /tmp/base <commit>
    python benchmarks/bench_calibration_speed_real.py --set DIR --base /tmp/base \
        --out benchmarks/results/calibration_speed_real.md [--only ID,...] [--json ROWS.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
#: The fields of a row that are outcomes (everything but the timings).
OUTCOME_FIELDS = (
    "verdict",
    "error",
    "rms_px",
    "rms_frac",
    "n_kp",
    "confidence",
    "f35_est",
    "rmse_px",
    "height_m",
    "warnings",
    "unexplained",
    "worst_line",
)


def run_item(checkout: Path, set_dir: Path, item_id: str) -> list[dict]:
    """The rows of ``bench_calibration_real.py --only item_id`` run from ``checkout``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rows.json"
        env = dict(os.environ, PYTHONPATH=str(checkout))
        cmd = [sys.executable, str(checkout / "benchmarks" / "bench_calibration_real.py")]
        cmd += ["--set", str(set_dir), "--only", item_id, "--out", str(Path(tmp) / "r.md"), "--json", str(out)]
        cmd += ["--conditions", "no_prior,wrong_prior"]  # the calibrate_view path, as in its results
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())


def same_outcome(a: dict, b: dict) -> list[str]:
    """The outcome fields on which rows a and b differ (exact equality; NaN equals NaN)."""
    diff = []
    for k in OUTCOME_FIELDS:
        x, y = a.get(k), b.get(k)
        if isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y):
            continue
        if x != y:
            diff.append(k)
    return diff


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", required=True, type=Path, help="the real dev set (manifest.json and pictures)")
    ap.add_argument("--base", required=True, type=Path, help="a checkout of the base commit")
    ap.add_argument("--only", default=None, help="comma-separated item ids")
    ap.add_argument("--out", type=Path, default=None, help="markdown file for the results")
    ap.add_argument("--json", type=Path, default=None, help="also write {'base': rows, 'this': rows} here")
    args = ap.parse_args(argv)
    manifest = json.loads((args.set / "manifest.json").read_text())
    ids = [it["id"] for it in manifest["items"]]
    if args.only:
        ids = [i for i in ids if i in set(args.only.split(","))]
    rows: dict[str, list[dict]] = {"base": [], "this": []}
    loads = [os.getloadavg()]
    for item_id in ids:
        for name, checkout in (("base", args.base), ("this", HERE)):
            rows[name] += run_item(checkout, args.set, item_id)
        loads.append(os.getloadavg())
        b, t = rows["base"][-1], rows["this"][-1]
        print(
            f"{item_id:14s} cpu base {b['cpu_s']:.2f} s  this {t['cpu_s']:.2f} s  load {loads[-1][0]:.1f}", flush=True
        )
    text = summarise(rows, loads, args.base)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


def summarise(rows: dict[str, list[dict]], loads: list[tuple], base: Path) -> str:
    pairs = list(zip(rows["base"], rows["this"]))
    n_fields = len(pairs) * len(OUTCOME_FIELDS)
    diffs = [(b["id"], b["condition"], same_outcome(b, t)) for b, t in pairs]
    n_diff = sum(len(d) for *_, d in diffs)
    commit = subprocess.run(["git", "-C", str(base), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    la = np.array(loads)
    lines = [
        "# Calibration speed on the real dev set (`calibrate_view`, this checkout vs base)",
        "",
        f"Machine: {platform.platform()}, os.cpu_count()={os.cpu_count()}; Python {platform.python_version()}; "
        f"load average (1 min) during the run {la[:, 0].min():.1f}-{la[:, 0].max():.1f}. Base: "
        f"`{commit.stdout.strip() or base}`, run interleaved item by item with this checkout. CPU = the "
        "process time of the calibration call.",
        "",
        f"**Outcomes: {n_fields - n_diff} of {n_fields} fields equal** ({len(pairs)} runs x "
        f"{len(OUTCOME_FIELDS)} fields: {', '.join(OUTCOME_FIELDS)}).",
        "",
        "| condition | size | runs | base CPU median / max (s) | this CPU median / max (s) | ratio of medians |",
        "|---|---|---|---|---|---|",
    ]
    for cond in sorted({b["condition"] for b, _ in pairs}):
        for label, pick in (("1920x1080", lambda r: r["size"] == "1920x1080"), ("all", lambda r: True)):
            sel = [(b, t) for b, t in pairs if b["condition"] == cond and pick(b)]
            if not sel:
                continue
            cb = np.array([b["cpu_s"] for b, _ in sel])
            ct = np.array([t["cpu_s"] for _, t in sel])
            lines.append(
                f"| {cond} | {label} | {len(sel)} | {np.median(cb):.2f} / {cb.max():.2f} | "
                f"{np.median(ct):.2f} / {ct.max():.2f} | {np.median(ct) / np.median(cb):.2f} |"
            )
    lines += [
        "",
        "| item | condition | size | verdict | base CPU s | this CPU s | fields differing |",
        "|---|---|---|---|---|---|---|",
    ]
    for (b, t), (_, _, d) in zip(pairs, diffs):
        lines.append(
            f"| {b['id']} | {b['condition']} | {b['size']} | {t['verdict']} | {b['cpu_s']:.2f} | {t['cpu_s']:.2f} | "
            f"{', '.join(d) or 'none'} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
