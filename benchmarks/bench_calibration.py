"""Benchmark: automatic court calibration on synthetic sessions against their truth.

Targets (issue #5): success on >= 95 % of cameras; for successes RMSE <= 1.5 px at 1080p, camera
centre error <= 10 cm, rotation error <= 0.3 deg, focal error <= 2 %; <= 5 s per camera at 1080p
on 2 cores including frame reading.

Baselines measured in the same run:

* accuracy: the camera the protocol prescribes (its placement and aim, the metadata focal
  length): what a contributor gets without calibrating;
* runtime: reading the same frames alone (the floor of any calibration from video).

Usage::

    python benchmarks/bench_calibration.py [--sessions 6:hard,4:clay,2:grass] [--size 1920x1080]
        [--seconds 3] [--frames 9] [--work DIR] [--out benchmarks/results/calibration.md]

Synthetic sessions are cached in ``--work`` (re-used when present).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np


def _errors(est, truth):
    from caltennis_data.geometry.rotations import rotation_angle_between

    return (float(np.linalg.norm(est.centre - truth.centre)),
            float(np.degrees(rotation_angle_between(est.R_w2c, truth.R_w2c))),
            float(abs(est.focal_px / truth.focal_px - 1)))


def _protocol_camera(cid: str, truth):
    from caltennis_data.geometry.camera import Camera
    from caltennis_data.geometry.intrinsics import intrinsics_prior
    from caltennis_data.protocol import load_protocol

    pl = load_protocol().placement(cid)
    prior = intrinsics_prior(truth.width, truth.height, 24.0)
    return Camera.from_look_at(pl.position, pl.aim, prior.focal_px, truth.width, truth.height)


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", default="6:hard,4:clay,2:grass",
                    help="comma list of layout:surface (default 6:hard,4:clay,2:grass)")
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--frames", type=int, default=9)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--work", default="/tmp/caltennis_bench_calibration")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "calibration.md"))
    args = ap.parse_args(argv)

    from caltennis_data.calibration import calibrate_camera
    from caltennis_data.calibration.background import read_spread_frames
    from caltennis_data.errors import CalibrationError
    from caltennis_data.geometry.camera import load_camera
    from caltennis_data.synth import synthesize_session

    W, H = (int(v) for v in args.size.split("x"))
    work = Path(args.work)
    rows = []
    for k, spec in enumerate(args.sessions.split(",")):
        layout, surface = spec.split(":")
        rec = work / f"L{layout}_{surface}_{W}x{H}_s{args.seed + k}"
        truth_dir = Path(str(rec) + "-truth")
        if not (truth_dir / "cameras").is_dir():
            print(f"synthesizing {rec.name} ...", file=sys.stderr)
            synthesize_session(rec, cameras=int(layout), seconds=args.seconds, size=(W, H), surface=surface,
                               seed=args.seed + k, progress=False)
        for video in sorted(rec.glob("*.mov")):
            cid = video.stem
            truth = load_camera(truth_dir / "cameras" / f"{cid}.json")
            t0 = time.perf_counter()
            read_spread_frames(video, args.frames)
            t_read = time.perf_counter() - t0
            base = _errors(_protocol_camera(cid, truth), truth)
            # The rotation that an unmodelled principal-point offset turns into (see docs/calibration.md).
            pp_off = np.hypot(truth.K[0, 2] - (truth.width - 1) / 2, truth.K[1, 2] - (truth.height - 1) / 2)
            pp_deg = float(np.degrees(np.arctan(pp_off / truth.focal_px)))
            t0 = time.perf_counter()
            try:
                res = calibrate_camera(video, cid, frames=args.frames)
                err = _errors(res.camera, truth)
                row = dict(session=rec.name, camera=cid, ok=True, rmse=res.rmse_px * 1080.0 / H, centre=err[0],
                           rot=err[1], focal=err[2], conf=res.confidence, n_points=res.n_points, reason="")
            except CalibrationError as exc:
                row = dict(session=rec.name, camera=cid, ok=False, reason=str(exc))
            row.update(pp_deg=pp_deg, runtime=time.perf_counter() - t0, read=t_read, base_centre=base[0], base_rot=base[1],
                       base_focal=base[2])
            rows.append(row)
            print(row, file=sys.stderr)
    ok = [r for r in rows if r["ok"]]
    arr = {k: np.array([r[k] for r in ok]) for k in ("rmse", "centre", "rot", "focal", "conf")}
    rt = np.array([r["runtime"] for r in rows])
    rd = np.array([r["read"] for r in rows])
    meets = [r for r in ok if r["rmse"] <= 1.5 and r["centre"] <= 0.10 and r["rot"] <= 0.3 and r["focal"] <= 0.02]
    lines = [
        "# Calibration benchmark (synthetic sessions vs truth)",
        "",
        f"Machine: {platform.platform()}, {platform.processor() or platform.machine()}, os.cpu_count()={os.cpu_count()}; "
        f"Python {platform.python_version()}. Sessions: {args.sessions} at {W}x{H}, {args.seconds:g} s, "
        f"{args.frames} frames per camera, players on court, perturbed placements (synth defaults). "
        "The machine was shared with other jobs while this ran: runtimes are upper bounds.",
        "",
        f"**Success: {len(ok)}/{len(rows)} cameras ({100 * len(ok) / max(1, len(rows)):.0f} %; target >= 95 %).** "
        f"Successes meeting all four accuracy targets: {len(meets)}/{len(ok)}.",
        "",
        "| figure (successes) | median | p90 | max | target | protocol camera (no calibration), median |",
        "|---|---|---|---|---|---|",
        f"| RMSE at 1080p (px) | {_pct(arr['rmse'], 50):.2f} | {_pct(arr['rmse'], 90):.2f} | "
        f"{np.max(arr['rmse']) if len(ok) else float('nan'):.2f} | <= 1.5 | - |",
        f"| centre error (cm) | {100 * _pct(arr['centre'], 50):.1f} | {100 * _pct(arr['centre'], 90):.1f} | "
        f"{100 * np.max(arr['centre']) if len(ok) else float('nan'):.1f} | <= 10 | "
        f"{100 * np.median([r['base_centre'] for r in rows]):.1f} |",
        f"| rotation error (deg) | {_pct(arr['rot'], 50):.3f} | {_pct(arr['rot'], 90):.3f} | "
        f"{np.max(arr['rot']) if len(ok) else float('nan'):.3f} | <= 0.3 | "
        f"{np.median([r['base_rot'] for r in rows]):.3f} |",
        f"| focal error (%) | {100 * _pct(arr['focal'], 50):.2f} | {100 * _pct(arr['focal'], 90):.2f} | "
        f"{100 * np.max(arr['focal']) if len(ok) else float('nan'):.2f} | <= 2 | "
        f"{100 * np.median([r['base_focal'] for r in rows]):.2f} |",
        f"| runtime per camera incl. frame reading (s) | {_pct(rt, 50):.2f} | {_pct(rt, 90):.2f} | {np.max(rt):.2f} | "
        f"<= 5 | reading the frames alone: {np.median(rd):.2f} s (calibration / reading = "
        f"{np.median(rt) / max(np.median(rd), 1e-9):.1f}x) |",
        "",
        "`pp deg` is atan(|true principal-point offset| / f): the rotation error an unmodelled principal point",
        "alone causes (calibration fixes the principal point at the image centre).",
        "",
        "| session | camera | ok | RMSE px (1080p) | centre cm | rot deg | pp deg | focal % | conf | s | reason |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["ok"]:
            lines.append(f"| {r['session']} | {r['camera']} | yes | {r['rmse']:.2f} | {100 * r['centre']:.1f} | "
                         f"{r['rot']:.3f} | {r['pp_deg']:.3f} | {100 * r['focal']:.2f} | {r['conf']:.2f} | "
                         f"{r['runtime']:.1f} | |")
        else:
            lines.append(f"| {r['session']} | {r['camera']} | no | | | | {r['pp_deg']:.3f} | | | {r['runtime']:.1f} | "
                         f"{r['reason'][:140]} |")
    text = "\n".join(lines) + "\n"
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
