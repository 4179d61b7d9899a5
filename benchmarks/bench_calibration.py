"""Benchmark: automatic court calibration on synthetic sessions against their truth.

Targets (issue #5): success on >= 95 % of cameras; for successes RMSE <= 1.5 px at 1080p, camera
centre error <= 10 cm, rotation error <= 0.3 deg, focal error <= 2 %; <= 5 s per camera at 1080p
on 2 cores including frame reading.

Sessions: every surface x layout combination (``--surfaces`` x ``--layouts``), ``--repeats``
sessions each, seeds ``--seed``, ``--seed`` + 1, ... in that order: perturbed placements (the
synth defaults), players on court. Synthetic sessions are cached in ``--work`` (re-used when
present). The truth is read from the ``-truth`` sidecar only to score the results.

A success that misses the accuracy targets badly (centre > 30 cm, focal > 5 %, or rotation
> 1 deg more than the true principal-point offset alone explains: a mislabelled court, not
imprecision) is counted as a **wrong success**: worse than a loud failure, and reported
separately. (The vertical principal-point coordinate is not estimated, see docs/calibration.md:
its offset shows up as rotation error, which the rotation column reports in full; a second
calibration of each camera with its principal point measured from a checkerboard video, as
docs/intrinsics.md asks contributors to do once per phone, shows what remains, and the
line-of-sight error what the offset costs downstream.)

Baselines measured in the same run:

* accuracy: the camera the protocol prescribes (its placement and aim, the metadata focal
  length): what a contributor gets without calibrating;
* runtime: reading the same frames alone (the floor of any calibration from video).

Usage::

    python benchmarks/bench_calibration.py [--surfaces hard,clay,grass] [--layouts 2,4,6] [--repeats 1]
        [--seed 21] [--size 1920x1080] [--seconds 2] [--frames 9] [--work DIR]
        [--out benchmarks/results/calibration.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import zlib
from pathlib import Path

import numpy as np

#: A success this far off is a mislabelled court, not imprecision (see the module docstring).
WRONG_CENTRE_M, WRONG_ROT_DEG, WRONG_FOCAL = 0.30, 1.0, 0.05


def _errors(est, truth):
    from caltennis_data.geometry.rotations import rotation_angle_between

    return (
        float(np.linalg.norm(est.centre - truth.centre)),
        float(np.degrees(rotation_angle_between(est.R_w2c, truth.R_w2c))),
        float(abs(est.focal_px / truth.focal_px - 1)),
    )


def ray_error_deg(est, truth, nx: int = 16, ny: int = 9) -> float:
    """Median angle (deg) between the estimated and true lines of sight through a grid of pixels.

    What lifting a per-view prediction into the court frame depends on: a camera whose pitch
    absorbed an unmodelled principal-point offset still sends each pixel's ray where it belongs.
    """
    u, v = np.meshgrid(np.linspace(0, truth.width - 1, nx), np.linspace(0, truth.height - 1, ny))
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1)
    rays = []
    for cam in (est, truth):
        d = (cam.R_c2w @ np.linalg.solve(cam.K, pix.T)).T
        rays.append(d / np.linalg.norm(d, axis=1, keepdims=True))
    cos = np.clip((rays[0] * rays[1]).sum(1), -1.0, 1.0)
    return float(np.degrees(np.median(np.arccos(cos))))


def _protocol_camera(cid: str, truth):
    from caltennis_data.geometry.camera import Camera
    from caltennis_data.geometry.intrinsics import intrinsics_prior
    from caltennis_data.protocol import load_protocol

    pl = load_protocol().placement(cid)
    prior = intrinsics_prior(truth.width, truth.height, 24.0)
    return Camera.from_look_at(pl.position, pl.aim, prior.focal_px, truth.width, truth.height)


def _pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def _max(a):
    return float(np.max(a)) if len(a) else float("nan")


def board_principal_point(path: Path, truth) -> tuple[float, float]:
    """The principal point ``caltennis intrinsics`` measures from a checkerboard video filmed with
    ``truth``'s intrinsics (rendered once, cached at ``path``)."""
    from caltennis_data.calibration.checkerboard import calibrate_intrinsics
    from caltennis_data.testing.checkerboard import make_checkerboard_video

    W, H = truth.width, truth.height
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        off = (float(truth.K[0, 2] - (W - 1) / 2), float(truth.K[1, 2] - (H - 1) / 2))
        make_checkerboard_video(
            path,
            width=W,
            height=H,
            n_poses=16,
            frames_per_pose=1,
            focal_rel=float(truth.focal_px / W),
            principal_offset_px=off,
            k1=0.0,
            supersample=2,
            seed=zlib.crc32(path.stem.encode()),
        )
    return calibrate_intrinsics(path, (9, 6), 0.025, image_size=(W, H), frames=16).principal_point


def session_specs(surfaces, layouts, repeats: int, seed: int, size) -> list[tuple[str, int, str, int]]:
    """(name, layout, surface, seed) of every benchmark session, in seed order."""
    W, H = size
    out = []
    k = 0
    for _ in range(repeats):
        for surface in surfaces:
            for layout in layouts:
                out.append((f"L{layout}_{surface}_{W}x{H}_s{seed + k}", int(layout), surface, seed + k))
                k += 1
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--surfaces", default="hard,clay,grass")
    ap.add_argument("--layouts", default="2,4,6")
    ap.add_argument("--repeats", type=int, default=1, help="sessions per surface x layout")
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--frames", type=int, default=9)
    ap.add_argument("--seed", type=int, default=21)
    ap.add_argument("--work", default="/tmp/caltennis_bench_calibration")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "calibration.md"))
    ap.add_argument(
        "--no-board",
        action="store_true",
        help="skip the second calibration of each camera with its principal point measured from a checkerboard video",
    )
    ap.add_argument(
        "--audit",
        help="also refine, gate and judge every candidate labelling of each camera against the truth and write "
        "them as JSON rows here (slower: the timings are then not comparable)",
    )
    args = ap.parse_args(argv)

    from contextlib import nullcontext

    from caltennis_data.calibration import calibrate_camera
    from caltennis_data.calibration.background import read_spread_frames
    from caltennis_data.calibration.candidates import audit_candidates
    from caltennis_data.errors import CalibrationError
    from caltennis_data.geometry.camera import load_camera
    from caltennis_data.recording import is_video_file
    from caltennis_data.synth import synthesize_session

    W, H = (int(v) for v in args.size.split("x"))
    work = Path(args.work)
    specs = session_specs(args.surfaces.split(","), args.layouts.split(","), args.repeats, args.seed, (W, H))
    for name, layout, surface, seed in specs:
        rec = work / name
        if not (Path(str(rec) + "-truth") / "cameras").is_dir():
            print(f"synthesizing {name} ...", file=sys.stderr)
            synthesize_session(
                rec, cameras=layout, seconds=args.seconds, size=(W, H), surface=surface, seed=seed, progress=False
            )
    load_before = os.getloadavg()
    rows, audited = [], []
    for name, _layout, surface, _seed in specs:
        rec = work / name
        truth_dir = Path(str(rec) + "-truth")
        for video in sorted(p for p in rec.iterdir() if is_video_file(p)):  # not an interrupted run's .tmp
            cid = video.stem
            truth = load_camera(truth_dir / "cameras" / f"{cid}.json")
            t0 = time.perf_counter()
            read_spread_frames(video, args.frames)
            t_read = time.perf_counter() - t0
            base = _errors(_protocol_camera(cid, truth), truth)
            # The rotation that an unmodelled principal-point offset turns into (see docs/calibration.md).
            pp_off = np.hypot(truth.K[0, 2] - (truth.width - 1) / 2, truth.K[1, 2] - (truth.height - 1) / 2)
            pp_deg = float(np.degrees(np.arctan(pp_off / truth.focal_px)))
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                with audit_candidates() if args.audit else nullcontext([]) as records:
                    try:
                        res = calibrate_camera(video, cid, frames=args.frames)
                    finally:
                        audited += [_judged_candidate(c, name, truth, pp_deg) for c in records]
                err = _errors(res.camera, truth)
                wrong = err[0] > WRONG_CENTRE_M or err[1] > WRONG_ROT_DEG + pp_deg or err[2] > WRONG_FOCAL
                row = dict(
                    session=name,
                    surface=surface,
                    camera=cid,
                    ok=True,
                    wrong=wrong,
                    rmse=res.rmse_px * 1080.0 / H,
                    centre=err[0],
                    rot=err[1],
                    focal=err[2],
                    ray=ray_error_deg(res.camera, truth),
                    conf=res.confidence,
                    n_points=res.n_points,
                    pp_fit=bool(res.camera.quality.principal_point_estimated),
                    reason="",
                )
            except CalibrationError as exc:
                row = dict(session=name, surface=surface, camera=cid, ok=False, wrong=False, reason=str(exc))
            row.update(
                pp_deg=pp_deg,
                runtime=time.perf_counter() - t0,
                cpu=time.process_time() - c0,
                read=t_read,
                base_centre=base[0],
                base_rot=base[1],
                base_focal=base[2],
            )
            if not args.no_board:
                # The contributor's workflow for the principal point the court cannot measure: the
                # phone films a checkerboard once (here: a board video rendered with this camera's
                # intrinsics), `caltennis intrinsics` measures it, calibration holds it fixed.
                pp = board_principal_point(work / "boards" / f"{name}_{cid}.mov", truth)
                row.update(board_pp_err=float(np.hypot(pp[0] - truth.K[0, 2], pp[1] - truth.K[1, 2])))
                try:
                    known = calibrate_camera(video, cid, frames=args.frames, principal_point=pp)
                    kerr = _errors(known.camera, truth)
                    row.update(known_ok=True, known_centre=kerr[0], known_rot=kerr[1], known_focal=kerr[2])
                except CalibrationError:
                    row.update(known_ok=False)
            rows.append(row)
            print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}, file=sys.stderr)
    load_after = os.getloadavg()
    text = report(rows, args, (W, H), specs, load_before, load_after)
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    if args.audit:
        import json

        Path(args.audit).write_text(json.dumps(audited, indent=1))
    return 0


def _judged_candidate(c, session: str, truth, pp_deg: float) -> dict:
    """A candidate labelling (``audit_candidates``) judged against the camera's truth, as :func:`main` judges results."""
    from caltennis_data.calibration.match import resolve_end_for_end

    # A candidate is in its own end-for-end convention: compare the twin nearer the truth.
    centre, rot, focal = _errors(resolve_end_for_end(c.camera, truth.centre)[0], truth)
    wrong = centre > WRONG_CENTRE_M or rot > WRONG_ROT_DEG + pp_deg or focal > WRONG_FOCAL
    verdict = "wrong" if wrong else "correct"
    return dict(session=session, camera=c.camera_id, verdict=verdict, centre_m=centre, **c.figures())


def report(rows, args, size, specs, load_before, load_after) -> str:
    """The markdown report: distribution per figure, success rate, baselines, per-camera rows."""
    W, H = size
    ok = [r for r in rows if r["ok"]]
    right = [r for r in ok if not r["wrong"]]
    arr = {k: np.array([r[k] for r in ok]) for k in ("rmse", "centre", "rot", "focal", "conf", "ray")}
    known = [r for r in rows if r.get("known_ok")]
    karr = {k: np.array([r[f"known_{k}"] for r in known]) for k in ("centre", "rot", "focal")}
    rt = np.array([r["runtime"] for r in rows])
    cpu = np.array([r["cpu"] for r in rows])
    rd = np.array([r["read"] for r in rows])
    okm = np.array([r["ok"] for r in rows], bool)
    rt_ok = rt[okm]
    meets = [r for r in ok if r["rmse"] <= 1.5 and r["centre"] <= 0.10 and r["rot"] <= 0.3 and r["focal"] <= 0.02]
    n_pp = sum(r["pp_fit"] for r in ok)
    surf = []
    for s in args.surfaces.split(","):
        rs = [r for r in rows if r["surface"] == s]
        surf.append(f"{s} {sum(r['ok'] and not r['wrong'] for r in rs)}/{len(rs)}")
    lines = [
        "# Calibration benchmark (synthetic sessions vs truth)",
        "",
        f"Machine: {platform.platform()}, {platform.processor() or platform.machine()}, os.cpu_count()={os.cpu_count()}; "
        f"Python {platform.python_version()}; os.getloadavg() before {tuple(round(v, 2) for v in load_before)}, "
        f"after {tuple(round(v, 2) for v in load_after)} (the cores are shared with other jobs: wall times are "
        "upper bounds, CPU times are this process's).",
        "",
        f"Sessions: {len(specs)} ({args.repeats} x surfaces {args.surfaces} x layouts {args.layouts}; seeds "
        f"{specs[0][3]}-{specs[-1][3]}), {W}x{H}, {args.seconds:g} s at 60 Hz, {args.frames} frames per camera, "
        f"players on court, perturbed placements (synth defaults): {len(rows)} cameras.",
        "",
        f"**Success: {len(right)}/{len(rows)} cameras ({100 * len(right) / max(1, len(rows)):.0f} %; target >= 95 %)"
        f"; wrong successes (centre > {100 * WRONG_CENTRE_M:.0f} cm, rotation > {WRONG_ROT_DEG:g} deg + pp deg or focal > "
        f"{100 * WRONG_FOCAL:.0f} %): {len(ok) - len(right)}; loud failures: {len(rows) - len(ok)}.** "
        f"Per surface: {', '.join(surf)}. Successes meeting all four accuracy targets: {len(meets)}/{len(ok)}. "
        f"Principal point estimated: {n_pp}/{len(ok)}.",
        "",
        "| figure (all successes, unless said) | median | p90 | max | target | protocol camera (no calibration), median |",
        "|---|---|---|---|---|---|",
        f"| RMSE at 1080p (px) | {_pct(arr['rmse'], 50):.2f} | {_pct(arr['rmse'], 90):.2f} | "
        f"{_max(arr['rmse']):.2f} | <= 1.5 | - |",
        f"| centre error (cm) | {100 * _pct(arr['centre'], 50):.1f} | {100 * _pct(arr['centre'], 90):.1f} | "
        f"{100 * _max(arr['centre']):.1f} | <= 10 | {100 * np.median([r['base_centre'] for r in rows]):.1f} |",
        f"| rotation error (deg) | {_pct(arr['rot'], 50):.3f} | {_pct(arr['rot'], 90):.3f} | "
        f"{_max(arr['rot']):.3f} | <= 0.3 | {np.median([r['base_rot'] for r in rows]):.3f} |",
        f"| focal error (%) | {100 * _pct(arr['focal'], 50):.2f} | {100 * _pct(arr['focal'], 90):.2f} | "
        f"{100 * _max(arr['focal']):.2f} | <= 2 | {100 * np.median([r['base_focal'] for r in rows]):.2f} |",
        f"| wall time per camera incl. frame reading, every camera (s) | {_pct(rt, 50):.2f} | {_pct(rt, 90):.2f} | "
        f"{_max(rt):.2f} | <= 5 | reading the frames alone: {np.median(rd):.2f} s (calibration / reading = "
        f"{np.median(rt) / max(np.median(rd), 1e-9):.1f}x) |",
        f"| the same, successes only (s) | {_pct(rt_ok, 50):.2f} | {_pct(rt_ok, 90):.2f} | {_max(rt_ok):.2f} | <= 5 | "
        f"failures: {', '.join(f'{t:.1f}' for t in rt[~okm]) or 'none'} |",
        f"| CPU time per camera, every camera (s) | {_pct(cpu, 50):.2f} | {_pct(cpu, 90):.2f} | {_max(cpu):.2f} | - | - |",
        f"| line-of-sight error, median over a 16x9 pixel grid (deg) | {_pct(arr['ray'], 50):.3f} | "
        f"{_pct(arr['ray'], 90):.3f} | {_max(arr['ray']):.3f} | - | - |",
        "",
    ]
    if known:
        bpp = np.array([r["board_pp_err"] for r in rows])
        lines += [
            f"**With the principal point measured from a checkerboard** (the workflow of docs/intrinsics.md: a "
            f"16-view board video rendered with each camera's intrinsics, `calibrate_intrinsics`, then "
            f"`calibrate_camera(..., principal_point=...)`, held fixed): {len(known)}/{len(rows)} cameras calibrated; "
            f"board principal-point error median {np.median(bpp):.2f} px, max {bpp.max():.2f} px.",
            "",
            "| figure (principal point from the board) | median | p90 | max | target |",
            "|---|---|---|---|---|",
            f"| centre error (cm) | {100 * _pct(karr['centre'], 50):.1f} | {100 * _pct(karr['centre'], 90):.1f} | "
            f"{100 * _max(karr['centre']):.1f} | <= 10 |",
            f"| rotation error (deg) | {_pct(karr['rot'], 50):.3f} | {_pct(karr['rot'], 90):.3f} | "
            f"{_max(karr['rot']):.3f} | <= 0.3 |",
            f"| focal error (%) | {100 * _pct(karr['focal'], 50):.2f} | {100 * _pct(karr['focal'], 90):.2f} | "
            f"{100 * _max(karr['focal']):.2f} | <= 2 |",
            "",
        ]
    lines += [
        "`pp deg` is atan(|true principal-point offset| / f): the rotation error an unmodelled principal point",
        "alone causes; `pp` says which principal-point coordinate the calibration estimated (x: the horizontal one; no: none, the image centre or the given one).",
        "",
        "`rot (board pp)` is the rotation error with the principal point measured from the checkerboard.",
        "",
        "| session | camera | ok | RMSE px (1080p) | centre cm | rot deg | pp deg | rot (board pp) deg | ray deg | pp "
        "| focal % | conf | wall s | cpu s | reason |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        kr = f"{r['known_rot']:.3f}" if r.get("known_ok") else ("failed" if "known_ok" in r else "")
        if r["ok"]:
            lines.append(
                f"| {r['session']} | {r['camera']} | {'WRONG' if r['wrong'] else 'yes'} | {r['rmse']:.2f} | "
                f"{100 * r['centre']:.1f} | {r['rot']:.3f} | {r['pp_deg']:.3f} | {kr} | {r['ray']:.3f} | "
                f"{'x' if r['pp_fit'] else 'no'} | {100 * r['focal']:.2f} | {r['conf']:.2f} | "
                f"{r['runtime']:.1f} | {r['cpu']:.1f} | |"
            )
        else:
            lines.append(
                f"| {r['session']} | {r['camera']} | no | | | | {r['pp_deg']:.3f} | {kr} | | | | | "
                f"{r['runtime']:.1f} | {r['cpu']:.1f} | {r['reason'][:140]} |"
            )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
