"""Write an evaluation's outputs: summary JSON, per-frame Parquet, the table and the plots.

``OUT/summary.json``      per model: every metric's mean/median/p25/p75/n_frames, shape, exclusions
``OUT/per_frame.parquet`` one row per (model, session, camera pair, person, frame) with every metric
                          and the scene quantities (pelvis court X/Y, depth and distance per camera,
                          projected bbox height)
``OUT/per_joint.parquet`` the same rows, with each joint's pelvis-relative cross-view error
``OUT/consensus.parquet`` the session-wide N-view consensus track (every linked view fused)
``OUT/consensus_views.parquet`` each view's deviation from that consensus
``OUT/table.txt``         the paper's table (mean (median))
``OUT/matches.json``      which tracks were matched across views, and exclusions per pair
``OUT/plots/*.png``       median pose vs translation error with IQR bars across models; per-metric
                          bars; error histograms; error over time per session; per-joint error
                          correlation (upper vs lower body); accuracy vs runtime / parameter count
                          (when the result has :func:`~caltennis_data.evaluation.run_model` timings);
                          cross-view projections on the video frames (when videos are given)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Mapping

import numpy as np

from caltennis_data._atomic import atomic_path, write_text_atomic
from caltennis_data.evaluation.result import SHAPE_METRICS, SUMMARY_METRICS, EvaluationResult
from caltennis_data.predictions.joints import SMPL24_NAMES
from caltennis_data.units import Pathlike

__all__ = [
    "write_report",
    "plot_report",
    "BODY_GROUPS",
    "body_group",
    "joint_error_correlation",
    "plot_joint_correlation",
    "plot_accuracy_vs_cost",
]

_PELVIS = ("pelvis", "left_hip", "right_hip")
_LOWER = ("left_knee", "right_knee", "left_ankle", "right_ankle", "left_foot", "right_foot")
#: Body regions of the joint-error correlation figure, by joint name (the paper's "Joint Error
#: Correlations": upper body, pelvis/hips, lower body); joints of no region (fingers, face) are left out.
BODY_GROUPS: dict[str, tuple[str, ...]] = {
    # the other SMPL joints (spine to hands, in SMPL order), and the SMPL-X head joints
    "upper": tuple(n for n in SMPL24_NAMES if n not in _PELVIS + _LOWER)
    + ("jaw", "left_eye_smplhf", "right_eye_smplhf"),
    "pelvis": _PELVIS,
    "lower": _LOWER,
}


def body_group(name: str) -> str | None:
    """The :data:`BODY_GROUPS` region of a joint name, or None."""
    for g, names in BODY_GROUPS.items():
        if name in names:
            return g
    return None


def joint_error_correlation(
    result: EvaluationResult, model: str | None = None
) -> tuple[list[str], list[str], np.ndarray, int]:
    """Pearson correlation between the per-joint error series of one model (over its scored rows).

    Args:
        result: An evaluation result (per-joint errors of every row).
        model: The model (default: the first).

    Returns:
        (joint names ordered upper / pelvis / lower, their groups, (J, J) correlation matrix,
        rows used). Rows with any NaN among these joints are left out; a joint whose error is
        constant over the rows has NaN correlations.
    """
    model = model if model is not None else (result.models[0] if result.models else None)
    sel = result.column("model").astype(str) == model if result.chunks else None
    names, errs = result.per_joint_errors(sel)
    keep = [i for g in BODY_GROUPS for i, n in enumerate(names) if body_group(n) == g]
    errs = errs[:, keep]
    ok = np.isfinite(errs).all(axis=1)
    x = errs[ok]
    if len(x) < 3:
        return (
            [names[i] for i in keep],
            [body_group(names[i]) for i in keep],
            np.full((len(keep),) * 2, np.nan),
            int(len(x)),
        )
    x = x - x.mean(axis=0)
    sd = np.sqrt((x * x).sum(axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = (x.T @ x) / np.outer(sd, sd)
    return [names[i] for i in keep], [body_group(names[i]) for i in keep], corr, int(len(x))


def write_report(
    result: EvaluationResult,
    out_dir: Pathlike,
    *,
    plots: bool = True,
    videos: Mapping[tuple[str, str], Pathlike] | None = None,
) -> dict[str, Path]:
    """Write every output of ``result`` into ``out_dir`` (created); returns name -> path.

    ``videos`` ((session id, camera id) -> video path) adds the cross-view figures
    (``plots/cross_view_<model>_<session>_<a>-<b>.png``) for the pairs whose videos are given.
    """
    import pyarrow.parquet as pq

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "summary": out / "summary.json",
        "per_frame": out / "per_frame.parquet",
        "table": out / "table.txt",
        "matches": out / "matches.json",
        "per_joint": out / "per_joint.parquet",
        "consensus": out / "consensus.parquet",
        "consensus_views": out / "consensus_views.parquet",
    }
    summary = result.summary()
    write_text_atomic(paths["summary"], json.dumps(summary, indent=2) + "\n")
    write_text_atomic(paths["table"], result.table() + "\n")
    write_text_atomic(
        paths["matches"],
        json.dumps(
            {"matches": result.matches, "exclusions": result.exclusions, "notes": result.notes}, indent=2, default=float
        )
        + "\n",
    )
    for key, table in (
        ("per_frame", result.to_arrow),
        ("per_joint", result.per_joint_arrow),
        ("consensus", result.consensus_arrow),
        ("consensus_views", result.consensus_views_arrow),
    ):
        with atomic_path(paths[key]) as tmp:
            pq.write_table(table(), tmp)
    if plots:
        paths.update(plot_report(result, out / "plots", summary=summary))
        if videos and result.cross_view:
            from caltennis_data.evaluation.crossview import write_cross_view_figures

            paths.update(write_cross_view_figures(result.cross_view, videos, out / "plots"))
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
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    paths: dict[str, Path] = {
        "pose_vs_translation": _plot_pose_vs_translation(summary, colors, d / "pose_vs_translation.png"),
        "metric_bars": _plot_metric_bars(summary, colors, d / "metric_bars.png"),
    }
    if result.n_rows == 0:
        return paths
    paths["histograms"] = _plot_histograms(result, models, colors, d / "histograms.png")
    paths.update(_plot_over_time(result, models, colors, d))
    # 5. per-joint error correlation (paper Fig. "Joint Error Correlations")
    paths["joint_correlation"] = plot_joint_correlation(result, d / "joint_correlation.png")
    # 6. accuracy vs runtime / parameter count (paper appendix "Model performance trade-offs")
    if result.params.get("timing"):
        paths["accuracy_vs_cost"] = plot_accuracy_vs_cost(summary, result.params["timing"], d / "accuracy_vs_cost.png")
    return paths


def _plot_pose_vs_translation(summary: dict, colors: list[str], path: Path) -> Path:
    """1. Median pose vs translation error, IQR bars (paper Fig. "Multi-view consistency analysis")."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4))
    for i, m in enumerate(summary["models"]):
        tr, po = summary["models"][m]["translation_mm"], summary["models"][m]["pose_mm"]
        if not tr or not po or tr["n_frames"] == 0:
            continue
        ax.errorbar(
            tr["median"],
            po["median"],
            xerr=[[tr["median"] - tr["p25"]], [tr["p75"] - tr["median"]]],
            yerr=[[po["median"] - po["p25"]], [po["p75"] - po["median"]]],
            fmt="o",
            capsize=4,
            color=colors[i % len(colors)],
            label=m,
        )
    ax.set_xlabel("translation error (mm), median, IQR")
    ax.set_ylabel("pose error (mm), median, IQR")
    ax.set_title("cross-view disagreement")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _plot_metric_bars(summary: dict, colors: list[str], path: Path) -> Path:
    """2. Median and IQR of every summary metric, one panel per metric, one bar per model."""
    import matplotlib.pyplot as plt

    models = list(summary["models"])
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
        ax.bar(
            x,
            vals,
            yerr=np.array(errs).T if errs else None,
            capsize=3,
            color=[colors[i % len(colors)] for i in range(len(models))],
        )
        if not np.isfinite(np.asarray(vals, float)).any():
            ax.text(0.5, 0.5, "no scored frames", ha="center", va="center", transform=ax.transAxes, color="0.4")
            ax.set_yticks([])
        ax.set_xticks(x, models, rotation=30, fontsize=7)
        ax.set_title(k, fontsize=9)
    for ax in axes.ravel()[len(keys) :]:
        ax.axis("off")
    fig.suptitle("median and IQR per metric")
    fig.tight_layout()
    return _save(fig, path)


#: (column, scale, label) of the per-frame error histograms.
_HISTOGRAMS = (
    ("translation_m", 1000, "translation (mm)"),
    ("pose_m", 1000, "pose (mm)"),
    ("pa_mpjpe_m", 1000, "PA-MPJPE (mm)"),
    ("foot_vel_mps", 1, "foot velocity (m/s)"),
    ("foot_height_m", 1000, "foot height (mm)"),
    ("stability_m", 1000, "stability (mm)"),
)


def _plot_histograms(result: EvaluationResult, models: list[str], colors: list[str], path: Path) -> Path:
    """3. Per-frame error distributions of every model (:data:`_HISTOGRAMS`)."""
    import matplotlib.pyplot as plt

    model_col = result.column("model").astype(str)
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, (c, f, label) in zip(axes.ravel(), _HISTOGRAMS):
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
                ax.hist(
                    np.clip(v, bins[0], bins[-1]),
                    bins=bins,
                    histtype="step",
                    color=colors[i % len(colors)],
                    label=m,
                    density=True,
                )
        ax.set_xlabel(label)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("per-frame error distributions")
    fig.tight_layout()
    return _save(fig, path)


def _plot_over_time(result: EvaluationResult, models: list[str], colors: list[str], d: Path) -> dict[str, Path]:
    """4. Translation and pose error over time, one figure per session (the first 20)."""
    import matplotlib.pyplot as plt

    paths: dict[str, Path] = {}
    model_col = result.column("model").astype(str)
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


def _group_boxes(ax, groups: list[str]) -> None:
    colors = {"upper": "tab:blue", "pelvis": "tab:orange", "lower": "tab:green"}
    start = 0
    for i in range(1, len(groups) + 1):
        if i == len(groups) or groups[i] != groups[start]:
            ax.add_patch(_rect(start - 0.5, i - start, colors[groups[start]]))
            start = i


def _rect(lo: float, size: int, color: str):
    from matplotlib.patches import Rectangle

    return Rectangle((lo, lo), size, size, fill=False, lw=2, ec=color)


def plot_joint_correlation(result: EvaluationResult, path: Pathlike) -> Path:
    """One heat map per model of the per-joint error correlations, upper body (blue box), pelvis
    and hips (orange) and lower body (green); the title gives the mean correlation within the
    upper body, within the lower body and between them."""
    import matplotlib.pyplot as plt

    models = result.models or ["-"]
    fig, axes = plt.subplots(1, len(models), figsize=(5.2 * len(models), 4.8), squeeze=False)
    for ax, m in zip(axes[0], models):
        names, groups, corr, n = joint_error_correlation(result, m)
        if n < 3 or not names:
            ax.text(0.5, 0.5, "too few scored frames", ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
            continue
        im = ax.imshow(corr, vmin=-1, vmax=1, cmap="RdBu_r")
        ax.set_xticks(range(len(names)), names, rotation=90, fontsize=6)
        ax.set_yticks(range(len(names)), names, fontsize=6)
        _group_boxes(ax, groups)
        g = np.array(groups)
        up, lo = g == "upper", g == "lower"
        off = ~np.eye(len(g), dtype=bool)
        within_up = np.nanmean(corr[np.ix_(up, up)][off[np.ix_(up, up)]]) if up.sum() > 1 else np.nan
        within_lo = np.nanmean(corr[np.ix_(lo, lo)][off[np.ix_(lo, lo)]]) if lo.sum() > 1 else np.nan
        between = np.nanmean(corr[np.ix_(up, lo)]) if up.any() and lo.any() else np.nan
        ax.set_title(
            f"{m} ({n} frames)\nmean r: upper {within_up:.2f}, lower {within_lo:.2f}, upper-lower {between:.2f}",
            fontsize=8,
        )
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    fig.suptitle("Pearson correlation of per-joint pose errors (pelvis-relative, cross-view)", fontsize=9)
    fig.tight_layout()
    return _save(fig, Path(path))


def plot_accuracy_vs_cost(summary: dict, timing: dict, path: Pathlike) -> Path:
    """Per model: mean MPJPE (top) and mean translation error (bottom) against inference time per
    frame (left) and parameter count (right), from the :func:`~caltennis_data.evaluation.run_model`
    timings (paper appendix, "Model Performance Trade-Offs")."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    have_params = False
    for i, (m, t) in enumerate(timing.items()):
        e = summary["models"].get(m)
        if not e:
            continue
        for row, key in enumerate(("mpjpe_mm", "translation_mm")):
            st = e.get(key)
            if not st or not st["n_frames"]:
                continue
            for col, x in enumerate((t.get("ms_per_frame"), t.get("n_parameters"))):
                if not x:
                    continue
                have_params |= col == 1
                ax = axes[row, col]
                ax.plot(x, st["mean"], "o", color=colors[i % len(colors)], ms=8)
                ax.annotate(m, (x, st["mean"]), fontsize=8, xytext=(5, 5), textcoords="offset points")
    for row, label in enumerate(("MPJPE", "translation")):
        axes[row, 0].set_ylabel(f"mean cross-view {label} (mm)")
        for ax in axes[row]:
            ax.set_xscale("log")
            ax.margins(0.25)
    axes[1, 0].set_xlabel("inference time (ms per frame, as run by run_model)")
    axes[1, 1].set_xlabel("parameter count")
    if not have_params:
        for ax in axes[:, 1]:
            ax.text(
                0.5,
                0.5,
                "no parameter counts\n(run_model(..., n_parameters=...))",
                ha="center",
                va="center",
                transform=ax.transAxes,
                color="0.4",
            )
    fig.suptitle("accuracy vs cost")
    fig.tight_layout()
    return _save(fig, Path(path))


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return path
