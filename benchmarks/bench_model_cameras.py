"""Benchmark: scoring predictions made under a model's own camera, with calibrated cameras (issue 22).

Run:  python benchmarks/bench_model_cameras.py [--seconds 3] [--out benchmarks/results/model_cameras.md]
          [--work DIR]

On a demo-like synthetic session (4 cameras at 1920x1080, 2 players; shorter than the demo's
10 s so that it runs in a few minutes) the cameras are calibrated from the court lines by
``caltennis_data.calibration.calibrate_recording`` (as the demo does; a camera that fails gets
the demo's simulated clicks). Clock offsets are the truth's (sync is not under test here).

1. **Perfect model under the WHAM/GVHMR camera** (focal = image diagonal, principal point at the
   centre), written in our format and in GVHMR's native layout: Translation, Pose, MPJPE and
   Foot-Height (median and mean over scored frames) with the calibrated cameras and with the true
   cameras, re-expressed (the target) and with the paper's literal lift (the baseline, what the
   adapters did before: the model's camera-frame output taken as the calibrated camera's).
   Also the perfect model under the *true* intrinsics (our synthetic default) for reference.
   Targets: calibrated Translation median <= 40 mm, Pose <= 2 mm, Foot-Height median <= 20 mm;
   true cameras <= 1 mm everywhere.
2. **Depth-biased model (realistic profile) in each native layout** vs. the same predictions in
   our format: the largest absolute difference over every summary statistic; target <= 1e-9.

The truth sidecar is read here only (benchmarks may), never by the library.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from caltennis_data.evaluation import evaluate_session
from caltennis_data.geometry import load_camera
from caltennis_data.geometry.rotations import rotation_angle_between
from caltennis_data.predictions.adapters import convert_folder
from caltennis_data.synth import PREDICTION_PROFILES, load_truth, synthesize_predictions, synthesize_session
from caltennis_data.synth.native import NATIVE_FORMATS, native_camera, native_view
from caltennis_data.synth.predictions import predictions_for_camera

METRICS = ("translation_mm", "pose_mm", "mpjpe_mm", "foot_height_mm")


def machine() -> str:
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    return (
        f"{platform.platform()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, load average {load[0]:.2f}"
    )


def calibrate(rec: Path, truth_dir: Path) -> tuple[dict, list[str], list[str]]:
    from caltennis_data.calibration import calibrate_recording
    from caltennis_data.demo import _simulated_clicks

    results = calibrate_recording(rec, pictures=False)
    failed = [c for c, r in results.items() if isinstance(r, Exception)]
    if failed:
        clicks = _simulated_clicks(truth_dir, failed, rec / "manual_clicks.json", 0)
        calibrate_recording(rec, cameras=failed, manual=clicks, pictures=False)
    truth = load_truth(truth_dir)
    cams = {c: load_camera(rec / "calib" / f"{c}.json") for c in truth.camera_ids}
    lines = []
    for c, est in cams.items():
        tru = truth.camera(c)
        lines.append(
            f"| {c} | {est.quality.method or ''} | {100 * np.linalg.norm(est.centre - tru.centre):.1f} | "
            f"{np.degrees(rotation_angle_between(est.R_w2c, tru.R_w2c)):.3f} | "
            f"{100 * (est.focal_px / tru.focal_px - 1):+.2f} | "
            f"{est.K[0, 2] - tru.K[0, 2]:+.1f}, {est.K[1, 2] - tru.K[1, 2]:+.1f} |"
        )
    return cams, failed, lines


def score(preds: dict, cams: dict, truth, lift: str) -> dict:
    offs = {c: truth.offset_s(c) for c in cams}
    pts = {c: truth.frames(c)["pts_s"] for c in cams}
    res = evaluate_session(preds, cams, offs, pts, lift=lift)
    return next(iter(res.summary()["models"].values()))


def flat_stats(s, prefix="") -> dict:
    out = {}
    if isinstance(s, dict):
        for k, v in s.items():
            out.update(flat_stats(v, f"{prefix}{k}."))
    elif isinstance(s, (int, float)) and not isinstance(s, bool):
        out[prefix[:-1]] = float(s)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", default="benchmarks/results/model_cameras.md")
    ap.add_argument("--work", default=None, help="working folder (default: a temporary one, removed)")
    args = ap.parse_args(argv)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="bench-model-cameras-"))
    t0 = time.perf_counter()
    rec, truth_dir = work / "recording", work / "truth"
    if not (rec / "session.json").is_file():
        synthesize_session(
            rec, cameras=4, seconds=args.seconds, players=2, size=(1920, 1080), seed=0, truth_dir=truth_dir, workers=2
        )
    t_synth = time.perf_counter() - t0
    cams_cal, failed, calib_lines = calibrate(rec, truth_dir)
    t_cal = time.perf_counter() - t0 - t_synth
    truth = load_truth(truth_dir)
    cams_true = {c: truth.camera(c) for c in truth.camera_ids}

    # 1. the perfect model
    perfect = PREDICTION_PROFILES["perfect"]
    diag = {c: predictions_for_camera(truth, c, perfect, "perfect-diagonal", 0, "diagonal") for c in cams_true}
    true_k = {c: predictions_for_camera(truth, c, perfect, "perfect-true-K", 0, "true") for c in cams_true}
    synthesize_predictions(rec, truth_dir, work / "gvhmr-perfect", profile="perfect", as_format="gvhmr")
    gvhmr = {k[1]: v for k, v in convert_folder(work / "gvhmr-perfect", "gvhmr").items()}
    rows, table = {}, []
    for name, preds in (
        ("perfect, diagonal focal (ours)", diag),
        ("perfect, diagonal focal (GVHMR native)", gvhmr),
        ("perfect, true intrinsics (ours)", true_k),
    ):
        for cam_name, cams in (("calibrated", cams_cal), ("true", cams_true)):
            for lift in ("reexpress", "literal"):
                s = score(preds, cams, truth, lift)
                rows[f"{name} | {cam_name} | {lift}"] = {m: (s[m]["median"], s[m]["mean"]) for m in METRICS}
                table.append(
                    f"| {name} | {cam_name} | {lift} | "
                    + " | ".join(f"{s[m]['median']:.1f} / {s[m]['mean']:.1f}" for m in METRICS)
                    + f" | {s[METRICS[0]]['n_frames']} |"
                )
    t_perfect = time.perf_counter() - t0 - t_synth - t_cal

    # 2. the depth-biased model in every native layout vs ours
    realistic = PREDICTION_PROFILES["realistic"]
    eq_lines, worst = [], 0.0
    for fmt in sorted(NATIVE_FORMATS):
        synthesize_predictions(rec, truth_dir, work / f"{fmt}-realistic", profile="realistic", seed=1, as_format=fmt)
        native = {k[1]: v for k, v in convert_folder(work / f"{fmt}-realistic", fmt).items()}
        ours = {
            c: native_view(
                predictions_for_camera(
                    truth, c, realistic, NATIVE_FORMATS[fmt][0], 1, native_camera(fmt, *cams_true[c].image_size)
                ),
                fmt,
                n_frames=len(truth.frames(c)["frame_index"]),
            )
            for c in cams_true
        }
        a, b = (
            flat_stats(score(native, cams_cal, truth, "reexpress")),
            flat_stats(score(ours, cams_cal, truth, "reexpress")),
        )
        assert set(a) == set(b)
        diffs = [abs(a[k] - b[k]) for k in a if np.isfinite(a[k]) or np.isfinite(b[k])]
        d = max(diffs) if diffs else float("nan")
        worst = max(worst, d)
        eq_lines.append(
            f"| {fmt} | {NATIVE_FORMATS[fmt][0]} | {a['translation_mm.median']:.1f} | "
            f"{a['pose_mm.median']:.1f} | {len(diffs)} | {d:.2e} |"
        )
    t_total = time.perf_counter() - t0

    key = "perfect, diagonal focal (ours) | calibrated | reexpress"
    cal = rows[key]
    gv = rows["perfect, diagonal focal (GVHMR native) | calibrated | reexpress"]
    tru = [v for k, r in rows.items() if "| true | reexpress" in k and "diagonal" in k for v in r.values()]
    worst_true = max(max(a, b) for a, b in tru)
    checks = [
        ("Translation median, calibrated, diagonal-focal perfect model", cal["translation_mm"][0], 40.0),
        ("Pose median, calibrated", cal["pose_mm"][0], 2.0),
        ("Foot-Height median, calibrated", cal["foot_height_mm"][0], 20.0),
        ("Translation median, calibrated, GVHMR native file", gv["translation_mm"][0], 40.0),
        ("worst median/mean of any metric, true cameras", worst_true, 1.0),
        ("native layout vs our format, largest difference (mm)", worst, 1e-9),
    ]
    md = [
        "# Model cameras: perfect and depth-biased models scored with calibrated cameras (issue 22)",
        "",
        f"Machine: {machine()}.",
        "",
        f"Session: synthetic, 4 cameras, 1920x1080 @ 60 fps, {args.seconds:g} s, 2 players, seed 0 "
        f"(the demo's layout, shorter); calibrated from the court lines"
        + (f" ({', '.join(failed)} from the demo's simulated clicks)" if failed else "")
        + "; clock offsets from the truth. Times: synthesis {:.0f} s, calibration {:.0f} s, perfect-model scoring "
        "{:.0f} s, total {:.0f} s.".format(t_synth, t_cal, t_perfect, t_total),
        "",
        "## Calibration errors (vs the synthetic truth)",
        "",
        "| camera | method | centre (cm) | rotation (deg) | focal (%) | principal point (px) |",
        "|---|---|---|---|---|---|",
        *calib_lines,
        "",
        "## 1. Perfect model: median / mean over scored frames (mm)",
        "",
        "`reexpress` = the prediction re-expressed from the model's assumed intrinsics to the calibrated "
        "camera's (same pixels, depth scaled by the focal ratio, metric size kept), then lifted; "
        "`literal` = the paper's lift of the camera-frame output as predicted (the baseline).",
        "",
        "| predictions | cameras | lift | Translation | Pose | MPJPE | Foot-Height | frames |",
        "|---|---|---|---|---|---|---|---|",
        *table,
        "",
        "## 2. Depth-biased (realistic) model: native layout vs. our format, calibrated cameras",
        "",
        "| format | model | Translation median (mm) | Pose median (mm) | statistics compared | largest difference |",
        "|---|---|---|---|---|---|",
        *eq_lines,
        "",
        "## Targets",
        "",
        "| target | measured | limit | met |",
        "|---|---|---|---|",
        *[f"| {n} | {v:.3g} | {lim:g} | {'yes' if v <= lim else 'NO'} |" for n, v, lim in checks],
        "",
    ]
    text = "\n".join(md)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    out.with_suffix(".json").write_text(json.dumps({"rows": rows, "checks": checks, "machine": machine()}, indent=1))
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if all(v <= lim for _, v, lim in checks) else 1


if __name__ == "__main__":
    raise SystemExit(main())
