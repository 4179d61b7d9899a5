"""Benchmark: optional radial distortion (k1, k2) on real pictures, judged by hand-marked keypoints.

Every item of the set (``manifest.json``, see ``bench_calibration_real.py``) is calibrated with the
focal length unknown (``calibrate_view``); on the items it calibrates **correctly** (hand-keypoint
RMS <= 0.6 % of the diagonal) the distortion stage
(:func:`caltennis_data.calibration.distortion.fit_radial_distortion`) is run on the same picture.
Per item: the chosen model, k1/k2, the held-out (leave-one-line-out) line RMS of each model, and
the hand-keypoint RMS of the pinhole camera, of the chosen camera and of the k1 fit (chosen or
not). The hand keypoints are the judge: the stage never sees them.

The pictures are third-party: read from the folder given, never copied into the repository.
``--cache DIR`` (outside the repository) keeps the ``calibrate_view`` cameras, so re-running the
stage alone is fast.

Usage::

    python benchmarks/bench_distortion_real.py --set DIR [--cache DIR] [--only ID,ID] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_calibration_real import CORRECT_FRAC, _read_rgb, keypoint_rms, write_report  # noqa: E402


def _solved_camera(img: np.ndarray, item_id: str, cache: Path | None):
    """The ``calibrate_view`` camera (no focal prior), or None with the failure's message."""
    from caltennis_data.calibration import calibrate_view
    from caltennis_data.errors import CalibrationError
    from caltennis_data.geometry.camera import load_camera, save_camera

    path = cache / f"{item_id}.json" if cache else None
    failed = cache / f"{item_id}.failed" if cache else None
    if path is not None and path.exists():
        return load_camera(path), None
    if failed is not None and failed.exists():
        return None, failed.read_text()
    try:
        cam = calibrate_view(img, camera_id=item_id).camera
    except CalibrationError as exc:
        if failed is not None:
            failed.write_text(str(exc))
        return None, str(exc)
    if path is not None:
        save_camera(cam, path)
    return cam, None


def run(set_dir: Path, cache: Path | None, only: set[str] | None) -> list[dict]:
    from caltennis_data.calibration.distortion import fit_radial_distortion

    manifest = json.loads((set_dir / "manifest.json").read_text())
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for item in manifest["items"]:
        if only and item["id"] not in only:
            continue
        img = _read_rgb(set_dir / item["image"])
        H, W = img.shape[:2]
        diag = float(np.hypot(W, H))
        cam, err = _solved_camera(img, item["id"], cache)
        row = {"id": item["id"], "view_type": item["view_type"], "size": f"{W}x{H}"}
        if cam is None:
            rows.append({**row, "status": "calibration failed"})
            print(f"{item['id']:14s} calibration failed: {(err or '')[:100]}", flush=True)
            continue
        rms0, n_kp = keypoint_rms(cam, item["keypoints_px"], W, H)
        if not rms0 <= CORRECT_FRAC * diag:
            rows.append({**row, "status": f"not correct ({100 * rms0 / diag:.2f} % of the diagonal)"})
            print(f"{item['id']:14s} not correct", flush=True)
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        fit = fit_radial_distortion(cam, img)
        secs, cpu = time.perf_counter() - t0, time.process_time() - c0
        rms1 = keypoint_rms(fit.camera, item["keypoints_px"], W, H)[0]
        k1_cam = fit.cameras.get("k1")
        rms_k1 = keypoint_rms(k1_cam, item["keypoints_px"], W, H)[0] if k1_cam is not None else float("nan")
        row.update(
            status="ok",
            model=fit.model,
            k1=fit.k1,
            k2=fit.k2,
            k1_alone=fit.coefficients.get("k1", (float("nan"), 0.0))[0],
            held_out_px={m: round(v, 4) for m, v in fit.held_out_px.items()},
            n_points=fit.n_points,
            n_lines=fit.n_lines,
            n_kp=n_kp,
            kp_rms_before=rms0 / diag,
            kp_rms_after=rms1 / diag,
            kp_rms_k1=rms_k1 / diag,
            reason=fit.reason,
            seconds=secs,
            cpu_s=cpu,
        )
        rows.append(row)
        h = fit.held_out_px
        print(
            f"{item['id']:14s} {fit.model:5s} k1 {fit.k1:+.4f} k2 {fit.k2:+.4f} (k1 alone {row['k1_alone']:+.4f}) "
            f"held-out none {h.get('none', np.nan):.3f} k1 {h.get('k1', np.nan):.3f} k1k2 {h.get('k1k2', np.nan):.3f} px; "
            f"kp {100 * rms0 / diag:.3f} -> {100 * rms1 / diag:.3f} % (k1 fit {100 * rms_k1 / diag:.3f} %)  {cpu:.1f}s",
            flush=True,
        )
    return rows


def summarise(rows: list[dict]) -> str:
    ok = [r for r in rows if r["status"] == "ok"]
    out = [
        "| item | view | size | model | k1 | k2 | held-out px: none / k1 / k1k2 | keypoint RMS % diag: pinhole -> chosen (k1 fit) | CPU s | why |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in ok:
        h = r["held_out_px"]
        held = " / ".join(f"{h[m]:.2f}" if m in h else "-" for m in ("none", "k1", "k1k2"))
        out.append(
            f"| {r['id']} | {r['view_type']} | {r['size']} | {r['model']} | {r['k1']:+.3f} | {r['k2']:+.3f} | {held} | "
            f"{100 * r['kp_rms_before']:.3f} -> {100 * r['kp_rms_after']:.3f} ({100 * r['kp_rms_k1']:.3f}) | {r['cpu_s']:.1f} | {r['reason'][:70]} |"
        )
    worse = [r["id"] for r in ok if r["kp_rms_after"] > r["kp_rms_before"] * 1.05 + 1e-5]
    better = [r["id"] for r in ok if r["kp_rms_after"] < r["kp_rms_before"] * 0.95 - 1e-5]
    chosen = [r["id"] for r in ok if r["model"] != "none"]
    out.append(
        f"\n{len(ok)} correctly calibrated items; distortion chosen on {len(chosen)} ({', '.join(chosen) or 'none'}); "
        f"keypoint RMS better by > 5 % on {len(better)} ({', '.join(better) or 'none'}), "
        f"worse by > 5 % on {len(worse)} ({', '.join(worse) or 'none'})."
    )
    skipped = [f"{r['id']} ({r['status']})" for r in rows if r["status"] != "ok"]
    if skipped:
        out.append(f"Not run (the pinhole calibration is not correct): {', '.join(skipped)}.")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--set", type=Path, required=True, help="folder with manifest.json and the pictures")
    ap.add_argument("--cache", type=Path, help="keep the calibrate_view cameras here (outside the repo)")
    ap.add_argument("--only", help="comma-separated item ids")
    ap.add_argument("--out", type=Path, help="markdown file for the results")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    rows = run(args.set, args.cache, set(args.only.split(",")) if args.only else None)
    text = (
        f"## Radial distortion on the real set\n\nMachine: {platform.machine()}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.1f}.\n\n" + summarise(rows)
    )
    write_report(text, rows, args.out, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
