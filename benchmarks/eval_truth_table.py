"""Consistency metrics next to the true error of the same predictions, on synthetic sessions.

For the synth helper's prediction profiles on a small synthetic session (4 cameras, 2 players),
scores the predictions with the truth's cameras and offsets, then prints, per metric, the mean
cross-view disagreement, half of it, and the mean true error of the two views on the same frames
(the lower bound: half the disagreement <= mean true error). Writes a Markdown table and a figure.

It also measures what the settled definitions change (docs/evaluation.md, "Definitions
settled"): per scored row, the translation with the hip-mean pelvis against joint 0, and the
one-way PA-MPJPE in the two directions of each pair (which the symmetric mean removes).

    python benchmarks/eval_truth_table.py [--out benchmarks/results]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from caltennis_data.evaluation import evaluate_session
from caltennis_data.evaluation import metrics as M
from caltennis_data.evaluation.align import prepare_view
from caltennis_data.predictions import load_prediction_dir
from caltennis_data.synth import load_truth
from caltennis_data.testing.evaluation import consistency_vs_truth
from caltennis_data.testing.sessions import small_predictions, small_session

PROFILES = ("perfect", "realistic", "no_depth", "depth_heavy")
UNITS = {"foot_vel_mps": ("m/s", 1.0)}


def run(profile: str, rec: Path, truth_dir: Path) -> dict:
    truth = load_truth(truth_dir)
    preds = {cam: p for (_, cam), p in load_prediction_dir(small_predictions(rec, truth_dir, profile)).items()}
    cams = {c: truth.camera(c) for c in truth.camera_ids}
    offsets = {c: truth.offset_s(c) for c in cams}
    drift = {c: cams[c].clock.drift_ppm for c in cams}
    pts = {c: truth.frames(c)["pts_s"] for c in cams}
    r = evaluate_session(preds, cams, offsets, pts, drift_ppm=drift)
    views = {c: prepare_view(p, cams[c], offsets[c], drift_ppm=drift[c], video_pts_s=pts[c]) for c, p in preds.items()}
    cmp = consistency_vs_truth(r, views, truth.joints_at, fps=60.0)
    summ = r.summary()["models"]["synthetic"]
    return {
        "comparison": cmp,
        "excluded": summ["excluded"],
        "stability_mm": summ["stability_mm"],
        "definitions": definition_effects(r, views),
    }


def definition_effects(result, views) -> dict:
    """Hip-mean vs joint-0 translation and the two one-way PA-MPJPEs, on the scored rows."""
    d_tr, pa_ab, pa_ba = [], [], []
    for c in result.chunks:
        ca, cb = str(c["camera_a"][0]), str(c["camera_b"][0])
        for ta, tb in {(int(a), int(b)) for a, b in zip(c["track_a"], c["track_b"])}:
            sel = (c["track_a"] == ta) & (c["track_b"] == tb)
            t = c["time_s"][sel]
            ja = views[ca].tracks[ta].at(t, max_gap_s=views[ca].max_gap_s)[0]
            jb = views[cb].tracks[tb].at(t, max_gap_s=views[cb].max_gap_s)[0]
            d_tr.append(np.abs(M.translation_error(ja, jb, (1, 2)) - M.translation_error(ja, jb, (0,))))
            pa_ab.append(M.pa_mpjpe(ja, jb, direction="a_to_b"))
            pa_ba.append(M.pa_mpjpe(ja, jb, direction="b_to_a"))
    d_tr, pa_ab, pa_ba = (np.concatenate(x) if x else np.zeros(0) for x in (d_tr, pa_ab, pa_ba))
    return {
        "rows": int(d_tr.size),
        "translation_hips_vs_joint0_mm": {"mean": float(np.mean(d_tr) * 1e3), "max": float(np.max(d_tr) * 1e3)},
        "pa_mpjpe_a_to_b_mm": float(np.mean(pa_ab) * 1e3),
        "pa_mpjpe_b_to_a_mm": float(np.mean(pa_ba) * 1e3),
        "pa_mpjpe_one_way_max_row_diff_mm": float(np.max(np.abs(pa_ab - pa_ba)) * 1e3),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="benchmarks/results")
    args = ap.parse_args(argv)
    rec, truth_dir = small_session("small")
    results = {p: run(p, rec, truth_dir) for p in PROFILES}
    lines = [
        "| profile | metric | cross-view (mean) | half | true error (mean of views) | bound holds (frames) | frames |",
        "|---|---|---|---|---|---|---|",
    ]
    for prof, res in results.items():
        for k, v in res["comparison"].items():
            if not v.get("n_frames"):
                continue
            unit, f = UNITS.get(k, ("mm", 1000.0))
            true = 0.5 * (v["true_a"] + v["true_b"])
            lines.append(
                f"| {prof} | {k.rsplit('_', 1)[0]} ({unit}) | {v['consistency'] * f:.2f} | "
                f"{v['half_consistency'] * f:.2f} | {true * f:.2f} | {100 * v['frames_bound_holds']:.1f} % | "
                f"{v['n_frames']} |"
            )
    lines += [
        "",
        "What the settled definitions change (per scored row):",
        "",
        "| profile | rows | translation: hip mean vs joint 0, mean / max diff (mm) | "
        "PA-MPJPE a onto b / b onto a, mean (mm) | one-way max row diff (mm) |",
        "|---|---|---|---|---|",
    ]
    for prof, res in results.items():
        d = res["definitions"]
        lines.append(
            f"| {prof} | {d['rows']} | {d['translation_hips_vs_joint0_mm']['mean']:.2f} / "
            f"{d['translation_hips_vs_joint0_mm']['max']:.2f} | {d['pa_mpjpe_a_to_b_mm']:.2f} / "
            f"{d['pa_mpjpe_b_to_a_mm']:.2f} | {d['pa_mpjpe_one_way_max_row_diff_mm']:.2f} |"
        )
    table = "\n".join(lines)
    print(table)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "eval_truth.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    (out / "eval_truth_table.md").write_text(table + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ["translation_m", "pose_m", "mpjpe_m", "pa_mpjpe_m", "foot_height_m"]
    fig, axes = plt.subplots(1, len(PROFILES), figsize=(4 * len(PROFILES), 3.4), sharey=False)
    for ax, prof in zip(axes, PROFILES):
        cmp = results[prof]["comparison"]
        x = np.arange(len(keys))
        half = [cmp[k].get("half_consistency", np.nan) * 1000 for k in keys]
        true = [0.5 * (cmp[k].get("true_a", np.nan) + cmp[k].get("true_b", np.nan)) * 1000 for k in keys]
        ax.bar(x - 0.2, half, 0.4, label="half cross-view disagreement")
        ax.bar(x + 0.2, true, 0.4, label="true error (mean of views)")
        ax.set_xticks(x, [k.rsplit("_", 1)[0] for k in keys], rotation=30, fontsize=8)
        ax.set_title(prof)
        ax.set_ylabel("mm")
    axes[0].legend(fontsize=7)
    fig.suptitle("consistency is a lower bound on the true error (synthetic session, 4 cameras, 2 players)")
    fig.tight_layout()
    fig.savefig(out / "eval_truth.png", dpi=110)
    print(f"wrote {out / 'eval_truth_table.md'} and {out / 'eval_truth.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
