"""Write an evaluation's outputs: summary JSON, per-frame Parquet, the table and the plots.

``OUT/summary.json``      per model: every metric's mean/median/p25/p75/n_frames, shape, exclusions
``OUT/per_frame.parquet`` one row per (model, session, camera pair, person, frame) with every metric
                          and the scene quantities (pelvis court X/Y, depth and distance per camera,
                          projected bbox height)
``OUT/table.txt``         the paper's table (mean (median))
``OUT/matches.json``      which tracks were matched across views, and exclusions per pair
``OUT/plots/*.png``       median pose vs translation error with IQR bars across models; per-metric
                          bars; error histograms; error over time per session
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from caltennis_data._atomic import atomic_path, write_text_atomic
from caltennis_data.evaluation.result import SHAPE_METRICS, SUMMARY_METRICS, EvaluationResult
from caltennis_data.units import Pathlike

__all__ = ["write_report", "plot_report"]


def write_report(result: EvaluationResult, out_dir: Pathlike, *, plots: bool = True) -> dict[str, Path]:
    """Write every output of ``result`` into ``out_dir`` (created); returns name -> path."""
    import pyarrow.parquet as pq

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"summary": out / "summary.json", "per_frame": out / "per_frame.parquet", "table": out / "table.txt",
             "matches": out / "matches.json"}
    summary = result.summary()
    write_text_atomic(paths["summary"], json.dumps(summary, indent=2) + "\n")
    write_text_atomic(paths["table"], result.table() + "\n")
    write_text_atomic(paths["matches"], json.dumps({"matches": result.matches, "exclusions": result.exclusions,
                                                     "notes": result.notes}, indent=2, default=float) + "\n")
    with atomic_path(paths["per_frame"]) as tmp:
        pq.write_table(result.to_arrow(), tmp)
    if plots:
        paths.update(plot_report(result, out / "plots", summary=summary))
    return paths


def plot_report(result: EvaluationResult, plot_dir: Pathlike, *, summary: dict | None = None) -> dict[str, Path]:
    """The figures of the report (matplotlib, Agg); returns name -> path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = Path(plot_dir)
    d.mkdir(parents=True, exist_ok=True)
    summary = summary or result.summary()
    models = list(summary["models"])
    paths: dict[str, Path] = {}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    # 1. median pose vs translation error, IQR bars (paper Fig. "Multi-view consistency analysis")
    fig, ax = plt.subplots(figsize=(5, 4))
    for i, m in enumerate(models):
        tr, po = summary["models"][m]["translation_mm"], summary["models"][m]["pose_mm"]
        if not tr or not po or tr["n_frames"] == 0:
            continue
        ax.errorbar(tr["median"], po["median"], xerr=[[tr["median"] - tr["p25"]], [tr["p75"] - tr["median"]]],
                    yerr=[[po["median"] - po["p25"]], [po["p75"] - po["median"]]], fmt="o", capsize=4,
                    color=colors[i % len(colors)], label=m)
    ax.set_xlabel("translation error (mm), median, IQR")
    ax.set_ylabel("pose error (mm), median, IQR")
    ax.set_title("cross-view disagreement")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths["pose_vs_translation"] = _save(fig, d / "pose_vs_translation.png")

    # 2. per-metric bars
    keys = [k for k in SUMMARY_METRICS if k != "contact_disagreement"] + [f"shape.{k}" for k in SHAPE_METRICS]
    cols = 4
    rows = int(np.ceil(len(keys) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.6 * rows), squeeze=False)
    for ax, k in zip(axes.ravel(), keys):
        vals, errs = [], []
        for m in models:
            e = summary["models"][m]
            st = e["shape"][k.split(".", 1)[1]] if k.startswith("shape.") else e.get(k)
            ok = bool(st) and st["n_frames"] > 0
            vals.append(st["median"] if ok else np.nan)
            errs.append([st["median"] - st["p25"], st["p75"] - st["median"]] if ok else [0, 0])
        x = np.arange(len(models))
        ax.bar(x, vals, yerr=np.array(errs).T if errs else None, capsize=3,
               color=[colors[i % len(colors)] for i in range(len(models))])
        if not np.isfinite(np.asarray(vals, float)).any():
            ax.text(0.5, 0.5, "no scored frames", ha="center", va="center", transform=ax.transAxes, color="0.4")
            ax.set_yticks([])
        ax.set_xticks(x, models, rotation=30, fontsize=7)
        ax.set_title(k, fontsize=9)
    for ax in axes.ravel()[len(keys):]:
        ax.axis("off")
    fig.suptitle("median and IQR per metric")
    fig.tight_layout()
    paths["metric_bars"] = _save(fig, d / "metric_bars.png")

    if result.n_rows == 0:
        return paths
    model_col = result.column("model").astype(str)
    # 3. histograms
    hist_cols = [("translation_m", 1000, "translation (mm)"), ("pose_m", 1000, "pose (mm)"),
                 ("pa_mpjpe_m", 1000, "PA-MPJPE (mm)"), ("foot_vel_mps", 1, "foot velocity (m/s)"),
                 ("foot_height_m", 1000, "foot height (mm)"), ("stability_m", 1000, "stability (mm)")]
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, (c, f, label) in zip(axes.ravel(), hist_cols):
        v_all = result.column(c) * f
        fin = v_all[np.isfinite(v_all)]
        if fin.size == 0:
            ax.set_title(f"{label}: no frames")
            continue
        bins = np.linspace(0, np.percentile(fin, 99) * 1.05 + 1e-9, 40)
        for i, m in enumerate(models):
            v = v_all[model_col == m]
            v = v[np.isfinite(v)]
            if v.size:  # values beyond the 99th percentile of all models go into the last bin
                ax.hist(np.clip(v, bins[0], bins[-1]), bins=bins, histtype="step", color=colors[i % len(colors)],
                        label=m, density=True)
        ax.set_xlabel(label)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("per-frame error distributions")
    fig.tight_layout()
    paths["histograms"] = _save(fig, d / "histograms.png")

    # 4. error over time per session
    sess_col = result.column("session_id").astype(str)
    t_col, tr_col, po_col = result.column("time_s"), result.column("translation_m"), result.column("pose_m")
    pair_col = result.column("person").astype(str)
    for sid in sorted(set(sess_col))[:20]:
        fig, axes = plt.subplots(2, 1, figsize=(10, 5), sharex=True)
        sel_s = sess_col == sid
        for i, m in enumerate(models):
            for j, person in enumerate(sorted(set(pair_col[sel_s & (model_col == m)]))):
                sel = sel_s & (model_col == m) & (pair_col == person)
                o = np.argsort(t_col[sel])
                kw = dict(color=colors[i % len(colors)], lw=0.8, label=m if j == 0 else None)
                axes[0].plot(t_col[sel][o], tr_col[sel][o] * 1000, **kw)
                axes[1].plot(t_col[sel][o], po_col[sel][o] * 1000, **kw)
        axes[0].set_ylabel("translation (mm)")
        axes[1].set_ylabel("pose (mm)")
        axes[1].set_xlabel("session time (s)")
        axes[0].legend(fontsize=7)
        axes[0].set_title(f"session {sid}: error over time (every pair and person)")
        fig.tight_layout()
        paths[f"over_time_{sid}"] = _save(fig, d / f"over_time_{sid}.png")
    return paths


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path
