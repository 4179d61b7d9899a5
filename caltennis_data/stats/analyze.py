"""``caltennis analyze``: where models fail, from the outputs of ``caltennis evaluate``.

Reads each evaluation folder's ``per_frame.parquet`` (one row per model, session, camera pair,
person and frame; schema in :mod:`caltennis_data.evaluation.report`) and builds the analysis set:

* **frame key**: (session, camera pair, session time to the millisecond, court half of the
  person). Person ids are each model's own, so persons are matched across models by the half of
  the court they stand in (players of a tennis rally are on opposite halves); rows of one model
  sharing a key (doubles partners) are averaged.
* **analysis frames**: the keys every model scored (the paper's set F).
* **scene features** per frame, shared by all models: the pose-based ones from the evaluation's
  scene columns, averaged over models. A pair has two views; its depth-axis disagreement is
  dominated by the farther one (monocular depth error grows with distance), so a pair's depth
  and camera distance are those of its **farther view** and its scale (projected box height /
  focal length) that of its **smaller view**; body height, joint spread and foreshortening
  (:mod:`caltennis_data.evaluation.scene`) are the mean of the two. The video features (motion,
  acceleration, blur, motion blur) come from camera A's video in the dataset root, in a box
  around the person (the projection of a 2 m x 0.8 m x 0.8 m box standing at the person's court
  position). What cannot be computed is skipped and reported, never invented.
* **statistics** per metric (translation, pose, PA-MPJPE, MPJPE): :func:`.failure.analyze_failures`.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from caltennis_data._atomic import write_text_atomic
from caltennis_data.errors import FormatError, UsageError
from caltennis_data.stats.failure import FailureAnalysis, analyze_failures
from caltennis_data.stats.scene_features import SCENE_FEATURES, video_scene_features
from caltennis_data.units import Pathlike

__all__ = ["ANALYSIS_METRICS", "AnalysisResult", "analyze_evaluations", "load_per_frame"]

#: paper name -> per-frame column of the evaluation
ANALYSIS_METRICS = {"translation": "translation_m", "pose": "pose_m", "pa_mpjpe": "pa_mpjpe_m", "mpjpe": "mpjpe_m"}
#: seconds per cross-validation block
CV_BLOCK_S = 2.0


@dataclass
class AnalysisResult:
    """Per metric :class:`FailureAnalysis`, plus what was used and skipped."""

    analyses: dict[str, FailureAnalysis]
    models: list[str]
    n_frames: int
    frames_per_model: dict[str, int]
    skipped_features: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "caltennis.failure_analysis",
            "models": self.models,
            "n_frames": self.n_frames,
            "frames_per_model": self.frames_per_model,
            "skipped_features": self.skipped_features,
            "notes": self.notes,
            "metrics": {k: v.to_dict() for k, v in self.analyses.items()},
        }

    def markdown(self) -> str:
        """The paper's Spearman/AUC table, Jaccard and k_f, as Markdown."""
        lines = [f"Analysis frames (scored by every model): {self.n_frames}; per model: {self.frames_per_model}"]
        if self.skipped_features:
            lines.append("Skipped features: " + ", ".join(f"{k} ({v})" for k, v in self.skipped_features.items()))
        feats = next(iter(self.analyses.values())).features if self.analyses else []
        lines += ["", "| model | metric | " + " | ".join(feats) + " | AUC |", "|---|---|" + "---|" * (len(feats) + 1)]
        for m in self.models:
            for metric, fa in self.analyses.items():
                strongest = fa.strongest_feature(m)
                cells = [
                    (f"**{fa.spearman[m][f]:+.3f}**" if f == strongest else f"{fa.spearman[m][f]:+.3f}") for f in feats
                ]
                lines.append(f"| {m} | {metric} | " + " | ".join(cells) + f" | {fa.auc.get(m, float('nan')):.3f} |")
        for metric, fa in self.analyses.items():
            kf = ", ".join(f"k={k}: {100 * v:.1f}%" for k, v in fa.consensus.items())
            lines.append(f"\n{metric}: consensus failure counts {kf}")
            if len(self.models) > 1:
                pairs = [
                    f"{a}/{b} {fa.jaccard[a][b]:.2f}" for i, a in enumerate(self.models) for b in self.models[i + 1 :]
                ]
                lines.append(f"{metric}: Jaccard " + ", ".join(pairs))
        lines += [f"Note: {n}" for n in self.notes]
        return "\n".join(lines) + "\n"


def load_per_frame(eval_dir: Pathlike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Columns of ``EVAL_DIR/per_frame.parquet`` and its ``summary.json``."""
    import pyarrow.parquet as pq

    d = Path(eval_dir)
    pf, sj = d / "per_frame.parquet", d / "summary.json"
    if not pf.is_file():
        raise UsageError(f"{d}: no per_frame.parquet; is this an output folder of `caltennis evaluate --out`?")
    try:
        table = pq.read_table(pf)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for damaged files
        raise FormatError(f"{pf}: cannot be read as Parquet ({exc}); re-run `caltennis evaluate`") from exc
    summary = json.loads(sj.read_text()) if sj.is_file() else {}
    return {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}, summary


def _keys(cols: dict[str, np.ndarray]) -> np.ndarray:
    half = np.where(np.asarray(cols["court_y_m"], float) >= 0, "far", "near")
    ms = np.round(np.asarray(cols["time_s"], float) * 1000).astype(np.int64)
    return np.array(
        [
            f"{s}|{a}|{b}|{t}|{h}"
            for s, a, b, t, h in zip(cols["session_id"], cols["camera_a"], cols["camera_b"], ms, half)
        ]
    )


def _group_mean(keys: np.ndarray, values: np.ndarray) -> dict[str, float]:
    order = np.argsort(keys, kind="stable")
    k, v = keys[order], np.asarray(values, float)[order]
    uniq, start = np.unique(k, return_index=True)
    sums = np.add.reduceat(np.where(np.isfinite(v), v, 0.0), start)
    cnt = np.add.reduceat(np.isfinite(v).astype(float), start)
    with np.errstate(invalid="ignore", divide="ignore"):
        return dict(zip(uniq, sums / cnt))


#: pose-based scene feature -> (column of view a, column of view b, how a pair combines its views)
_POSE_SCENE_COLUMNS = {
    "depth": ("depth_a_m", "depth_b_m", "max"),
    "cam_distance": ("cam_dist_a_m", "cam_dist_b_m", "max"),
    "height": ("body_height_a_m", "body_height_b_m", "mean"),
    "joint_spread": ("spread_a_px", "spread_b_px", "mean"),
    "foreshortening": ("foreshortening_a", "foreshortening_b", "mean"),
}
#: the features measured in the videos of the dataset root
_VIDEO_FEATURES = ("motion", "acceleration", "blur", "motion_blur")


@dataclass(frozen=True)
class _AnalysisFrames:
    """The analysis set: each model's rows and frame keys, and the keys every model scored.

    Attributes:
        rows: model -> per-frame column -> values (one per row of that model).
        keys: model -> frame key of each of its rows (:func:`_keys`).
        frames: the keys every model scored, sorted.
        per_model: model -> number of distinct frames it scored.
    """

    rows: dict[str, dict[str, np.ndarray]]
    keys: dict[str, np.ndarray]
    frames: np.ndarray
    per_model: dict[str, int]

    @property
    def models(self) -> list[str]:
        return list(self.rows)

    def per_frame(self, model: str, values: np.ndarray) -> np.ndarray:
        """``values`` (one per row of ``model``) averaged per analysis frame."""
        g = _group_mean(self.keys[model], values)
        return np.array([g[f] for f in self.frames])


def analyze_evaluations(
    eval_dirs: Sequence[Pathlike],
    *,
    out_dir: Pathlike | None = None,
    dataset: Pathlike | None = None,
    video_features: bool = True,
    max_video_frames: int = 3000,
    seed: int = 0,
    progress: bool = False,
) -> AnalysisResult:
    """Run the failure analysis on one or more evaluation output folders.

    Args:
        eval_dirs: Folders written by ``caltennis evaluate --out`` (one or several models each).
        out_dir: Where to write ``analysis.json``, ``analysis.md`` and the heatmaps (optional).
        dataset: Dataset root for the video features (default: the root recorded in the first
            evaluation's ``summary.json``).
        max_video_frames: At most this many analysis frames get video features (evenly spaced);
            the others get NaN for those features (imputed by the median in the regression).
        progress: Show a progress bar on stderr while the video features are measured.
    """
    if not eval_dirs:
        raise UsageError("give at least one evaluation folder")
    rows, root_hint = _rows_by_model(eval_dirs)
    fr = _analysis_frames(rows)
    notes = []
    if len(fr.models) == 1:
        notes.append("a single model: Jaccard, k_f and cross-model correlations are trivial")
    feats: dict[str, np.ndarray] = {}
    skipped: dict[str, str] = {}
    for name, (a, b, how) in _POSE_SCENE_COLUMNS.items():
        v = _scene_feature(fr, a, b, how)
        if v is None:
            skipped[name] = f"the evaluation did not record {a}/{b}"
        else:
            feats[name] = v
    _add_dataset_features(
        fr, dataset or root_hint, feats, skipped, video=video_features, max_frames=max_video_frames, progress=progress
    )
    ordered = {n: feats[n] for n in SCENE_FEATURES if n in feats}
    analyses = _metric_analyses(fr, ordered, seed, notes, skipped)
    result = AnalysisResult(analyses, fr.models, len(fr.frames), fr.per_model, skipped, notes)
    if out_dir is not None:
        _write(result, Path(out_dir))
    return result


def _rows_by_model(eval_dirs: Sequence[Pathlike]) -> tuple[dict[str, dict[str, np.ndarray]], Any]:
    """Model -> its per-frame columns over all folders (each model in one folder only), and the
    dataset root the first evaluation recorded."""
    rows: dict[str, dict[str, np.ndarray]] = {}
    root_hint = None
    for d in eval_dirs:
        cols, summary = load_per_frame(d)
        root_hint = root_hint or summary.get("params", {}).get("dataset_root")
        if not len(cols.get("model", [])):
            continue
        names = cols["model"].astype(str)
        for m in dict.fromkeys(names.tolist()):  # in order of appearance
            sel = names == m
            if m in rows:
                raise UsageError(f"model {m!r} appears in more than one evaluation folder; give each model once")
            rows[m] = {k: np.asarray(v)[sel] for k, v in cols.items()}
    if not rows:
        raise UsageError(f"no scored frames in {[str(d) for d in eval_dirs]}")
    return rows, root_hint


def _analysis_frames(rows: dict[str, dict[str, np.ndarray]]) -> _AnalysisFrames:
    """The frames every model scored; at least 10 of them."""
    models = list(rows)
    keys = {m: _keys(r) for m, r in rows.items()}
    shared = set(keys[models[0]])
    for m in models[1:]:
        shared &= set(keys[m])
    per_model = {m: len(set(k)) for m, k in keys.items()}
    if len(shared) < 10:
        raise UsageError(
            f"only {len(shared)} frames are scored by every model ({per_model} frames each); the models "
            "must be evaluated on the same sessions and cameras"
        )
    return _AnalysisFrames(rows, keys, np.array(sorted(shared)), per_model)


def _scene_feature(fr: _AnalysisFrames, col_a: str, col_b: str, how: str, scale_by=None) -> np.ndarray | None:
    """A scene feature shared by all models: the pair's two view columns combined (``how``), then
    averaged over each frame's rows and over models; None when the evaluation lacks the columns."""
    if col_a not in fr.rows[fr.models[0]]:
        return None
    combine = {"mean": lambda a, b: (a + b) / 2, "max": np.fmax, "min": np.fmin}[how]
    acc = []
    for m in fr.models:
        a, b = np.asarray(fr.rows[m][col_a], float), np.asarray(fr.rows[m][col_b], float)
        if scale_by is not None:
            fa, fb = scale_by(fr.rows[m])
            a, b = a / fa, b / fb
        acc.append(fr.per_frame(m, combine(a, b)))
    return np.nanmean(np.array(acc), axis=0)


def _add_dataset_features(
    fr: _AnalysisFrames,
    root_path: Pathlike | None,
    feats: dict[str, np.ndarray],
    skipped: dict[str, str],
    *,
    video: bool,
    max_frames: int,
    progress: bool,
) -> None:
    """Add to ``feats`` the features that need the dataset root (scale; the video features when
    ``video``), or say in ``skipped`` why they are missing."""
    root = None
    try:
        if root_path:
            from caltennis_data.dataset.reader import DatasetRoot

            root = DatasetRoot(root_path)
    except Exception as exc:  # noqa: BLE001 - features are skipped with the reason, not fatal
        skipped["video features"] = f"dataset root unavailable: {exc}"
    if root is None:
        skipped.setdefault("scale", "needs the dataset root (focal lengths)")
        for n in _VIDEO_FEATURES:
            skipped.setdefault(n, "needs the dataset root (videos); give --dataset")
        return
    focal = {(s.session_id, c): cam.focal_px for s in root.sessions() for c, cam in s.cameras.items()}

    def f_of(r):
        fa = np.array([focal.get((s, c), np.nan) for s, c in zip(r["session_id"], r["camera_a"])])
        fb = np.array([focal.get((s, c), np.nan) for s, c in zip(r["session_id"], r["camera_b"])])
        return fa, fb

    v = _scene_feature(fr, "bbox_h_a_px", "bbox_h_b_px", "min", scale_by=f_of)
    if v is not None:
        feats["scale"] = v
    if video:
        vf, why = _video_features(root, fr.frames, fr.rows, fr.keys, fr.models, max_frames, progress=progress)
        if why:
            for n in _VIDEO_FEATURES:
                skipped[n] = why
        feats.update(vf)


def _metric_analyses(
    fr: _AnalysisFrames, features: dict[str, np.ndarray], seed: int, notes: list[str], skipped: dict[str, str]
) -> dict[str, FailureAnalysis]:
    """Metric -> :func:`analyze_failures` on the frames where every model's error is finite
    (cross-validated in blocks of ``CV_BLOCK_S`` per session and pair); metrics an evaluation did
    not record are left out, those with fewer than 10 such frames noted."""
    parts = [f.split("|") for f in fr.frames]
    groups = np.array([f"{p[0]}|{p[1]}|{p[2]}|{int(int(p[3]) / 1000 // CV_BLOCK_S)}" for p in parts])
    analyses = {}
    for name, col in ANALYSIS_METRICS.items():
        if any(col not in fr.rows[m] for m in fr.models):
            continue
        errs = {m: fr.per_frame(m, fr.rows[m][col]) for m in fr.models}
        ok = np.all([np.isfinite(e) for e in errs.values()], axis=0)
        if ok.sum() < 10:
            notes.append(f"{name}: fewer than 10 frames with a finite error for every model; skipped")
            continue
        analyses[name] = analyze_failures(
            {m: e[ok] for m, e in errs.items()},
            {k: v[ok] for k, v in features.items()},
            metric=name,
            groups=groups[ok],
            seed=seed,
        )
        for k, why in analyses[name].skipped_features.items():
            skipped.setdefault(k, why)
    return analyses


def _standing_box(camera, x: float, y: float) -> np.ndarray:
    """Pixel box of a 2 m tall, 0.8 m wide box standing at court (x, y)."""
    c = np.array([[x + dx, y + dy, z] for dx in (-0.4, 0.4) for dy in (-0.4, 0.4) for z in (0.0, 2.0)])
    uv = camera.project(c)
    return np.concatenate([np.nanmin(uv, 0), np.nanmax(uv, 0)])


def _video_features(
    root, frames: np.ndarray, rows, keys, models, max_frames: int, *, progress: bool = False
) -> tuple[dict[str, np.ndarray], str]:
    from tqdm import tqdm

    from caltennis_data.clock import frames_shown_at
    from caltennis_data.media import VideoReader

    out = {n: np.full(len(frames), np.nan) for n in _VIDEO_FEATURES}
    pick = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int))
    gx = [_group_mean(keys[m], rows[m]["court_x_m"]) for m in models]
    gy = [_group_mean(keys[m], rows[m]["court_y_m"]) for m in models]
    by_video: dict[tuple[str, str], list[tuple[int, float, float, float]]] = {}
    for i in pick:
        sid, cam_a, _cam_b, ms, _half = frames[i].split("|")
        x = float(np.nanmean([g[frames[i]] for g in gx]))
        y = float(np.nanmean([g[frames[i]] for g in gy]))
        by_video.setdefault((sid, cam_a), []).append((i, int(ms) / 1000.0, x, y))
    try:
        bar = tqdm(
            by_video.items(), desc="analyze: video features", unit="video", file=sys.stderr, disable=not progress
        )
        for (sid, cam), items in bar:
            s = root.session(sid)
            times = s.session_times(cam)
            want = np.array([t for _, t, _, _ in items])
            idx = frames_shown_at(times, want, np.inf)[0]  # the frame shown at each scored time
            camera = s.camera(cam)
            boxes = np.stack([_standing_box(camera, x, y) for _, _, x, y in items])
            width = min(480, camera.width)
            reader = VideoReader(s.video_path(cam), size=(width, int(round(camera.height * width / camera.width))))
            vf = video_scene_features(reader.get_frames, idx, boxes, full_width=camera.width, analysis_width=width)
            for n, v in vf.items():
                out[n][[i for i, *_ in items]] = v
    except Exception as exc:  # noqa: BLE001 - report and skip the video features
        return {}, f"could not read the videos: {type(exc).__name__}: {exc}"
    return out, ""


def _write(result: AnalysisResult, out: Path) -> None:
    from caltennis_data.stats.plots import save_analysis_plots

    out.mkdir(parents=True, exist_ok=True)
    for name, text in (
        ("analysis.json", json.dumps(result.to_dict(), indent=2, default=float)),
        ("analysis.md", result.markdown()),
    ):
        write_text_atomic(out / name, text)
    save_analysis_plots(result.analyses, out)
