"""The result of an evaluation: per-frame score chunks, exclusions, matches, and its summaries.

``EvaluationResult.summary()`` is the ``summary.json`` object, ``table()`` the paper's table and
``to_arrow()`` the ``per_frame.parquet`` table (schema in ``docs/evaluation.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from caltennis_data.evaluation.suite import METRIC_COLUMNS, SCENE_COLUMNS

__all__ = ["EvaluationResult", "SUMMARY_METRICS", "SHAPE_METRICS", "STRING_COLUMNS", "INT_COLUMNS"]

#: summary key -> (per-frame column, factor to the summary unit)
SUMMARY_METRICS: dict[str, tuple[str, float]] = {
    "translation_mm": ("translation_m", 1000.0),
    "pose_mm": ("pose_m", 1000.0),
    "mpjpe_mm": ("mpjpe_m", 1000.0),
    "pa_mpjpe_mm": ("pa_mpjpe_m", 1000.0),
    "pve_mm": ("pve_m", 1000.0),
    "foot_vel_mps": ("foot_vel_mps", 1.0),
    "foot_height_mm": ("foot_height_m", 1000.0),
    "stability_mm": ("stability_m", 1000.0),
    "stability_xcom_mm": ("stability_xcom_m", 1000.0),
    "contact_disagreement": ("contact_disagreement", 1.0),
    "consensus_dev_mm": ("consensus_dev_a_m", 1000.0),  # pooled with _b below
}
SHAPE_METRICS: dict[str, tuple[str, float]] = {
    "limb_length_mm": ("limb_length_m", 1000.0),
    "height_mm": ("height_m", 1000.0),
    "betas_l2": ("betas_l2", 1.0),
}
STRING_COLUMNS = ("model", "session_id", "camera_a", "camera_b", "pair", "person")
INT_COLUMNS = ("frame", "track_a", "track_b")


def _stats(values: np.ndarray) -> dict[str, float | int | None]:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "median": None, "p25": None, "p75": None, "n_frames": 0}
    p25, med, p75 = np.percentile(v, [25, 50, 75])
    return {"mean": float(v.mean()), "median": float(med), "p25": float(p25), "p75": float(p75),
            "n_frames": int(v.size)}


@dataclass
class EvaluationResult:
    """Per-frame scores of one or more models, with what was excluded and why.

    Attributes:
        chunks: Per-frame column chunks (each a dict of equal-length arrays); see :meth:`column`.
        exclusions: One row per (model, session, camera pair) with frame counts by reason.
        matches: One row per matched (model, session, pair, track_a, track_b).
        notes: Per (model, session): masked non-finite rows, cameras without partner views, fps.
        params: The parameters used (metrics, consensus, association).
    """

    chunks: list[dict[str, np.ndarray]] = field(default_factory=list)
    exclusions: list[dict[str, Any]] = field(default_factory=list)
    matches: list[dict[str, Any]] = field(default_factory=list)
    notes: list[dict[str, Any]] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)

    # -- access ---------------------------------------------------------------------------------
    @property
    def n_rows(self) -> int:
        """Scored (frame, pair, person) rows."""
        return sum(len(c["frame"]) for c in self.chunks)

    def column(self, name: str) -> np.ndarray:
        """One per-frame column over all chunks."""
        if not self.chunks:
            return np.zeros(0)
        return np.concatenate([c[name] for c in self.chunks])

    @property
    def models(self) -> list[str]:
        """Models in order of appearance."""
        seen: list[str] = []
        for c in self.chunks:
            m = str(c["model"][0]) if len(c["model"]) else None
            if m is not None and m not in seen:
                seen.append(m)
        for e in self.exclusions:
            if e["model"] not in seen:
                seen.append(e["model"])
        return seen

    def merged(self, other: "EvaluationResult") -> "EvaluationResult":
        """Both results together (e.g. several models or sessions)."""
        return EvaluationResult(self.chunks + other.chunks, self.exclusions + other.exclusions,
                                self.matches + other.matches, self.notes + other.notes,
                                {**self.params, **other.params})

    # -- summaries ------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` object: per model, each metric's mean/median/p25/p75/n_frames.

        Distances are in mm, velocities in m/s; ``pve_mm`` is null when no view had vertices;
        ``shape`` holds ``limb_length_mm``, ``height_mm``, ``betas_l2``; ``excluded`` the frame
        counts by reason.
        """
        models: dict[str, Any] = {}
        model_col = self.column("model").astype(str) if self.chunks else np.zeros(0, str)
        for m in self.models:
            sel = model_col == m
            entry: dict[str, Any] = {}
            for key, (col, f) in SUMMARY_METRICS.items():
                if key == "consensus_dev_mm":
                    vals = np.concatenate([self.column("consensus_dev_a_m")[sel], self.column("consensus_dev_b_m")[sel]])
                else:
                    vals = self.column(col)[sel] if self.chunks else np.zeros(0)
                s = _stats(vals * f)
                entry[key] = None if (key == "pve_mm" and s["n_frames"] == 0) else s
            entry["shape"] = {k: _stats((self.column(c)[sel] if self.chunks else np.zeros(0)) * f)
                              for k, (c, f) in SHAPE_METRICS.items()}
            ex = [e for e in self.exclusions if e["model"] == m]
            keys = ("grid_frames", "no_overlap", "missing_predictions", "unmatched_person", "matched")
            entry["excluded"] = {k: int(sum(e.get(k, 0) for e in ex)) for k in keys}
            entry["excluded"]["nonfinite_rows_masked"] = int(sum(n.get("n_masked_nonfinite", 0) for n in self.notes
                                                                 if n["model"] == m))
            entry["excluded"]["single_view_cameras"] = sorted({f"{n['session_id']}/{c}" for n in self.notes
                                                               if n["model"] == m for c in n.get("single_view", [])})
            entry["n_rows"] = int(sel.sum())
            entry["sessions"] = sorted({e["session_id"] for e in ex})
            models[m] = entry
        return {"type": "caltennis.evaluation_summary", "schema_version": 1, "models": models,
                "params": self.params}

    def table(self) -> str:
        """The paper's table as text: per model, mean (median) of each metric."""
        s = self.summary()["models"]
        cols = [("Translation", "translation_mm"), ("Pose", "pose_mm"), ("MPJPE", "mpjpe_mm"),
                ("PA-MPJPE", "pa_mpjpe_mm"), ("PVE", "pve_mm"), ("Foot-Vel", "foot_vel_mps"),
                ("Foot-Height", "foot_height_mm"), ("Stability", "stability_mm")]
        head = f"{'model':<16}" + "".join(f"{c:>16}" for c, _ in cols)
        lines = [head, f"{'':<16}" + "".join(f"{'(m/s)' if k.endswith('mps') else '(mm)':>16}" for _, k in cols)]
        for m, e in s.items():
            row = f"{m:<16}"
            for _, k in cols:
                st = e.get(k)
                if not st or st["n_frames"] == 0:
                    row += f"{'-':>16}"
                else:
                    fmt = "{:.2f} ({:.2f})" if k.endswith("mps") else "{:.0f} ({:.0f})"
                    row += f"{fmt.format(st['mean'], st['median']):>16}"
            lines.append(row)
        lines.append("mean (median) over scored frames, camera pairs and persons")
        return "\n".join(lines)

    def to_arrow(self):
        """All per-frame rows as a ``pyarrow.Table`` (the ``per_frame.parquet`` schema)."""
        import pyarrow as pa

        names = list(STRING_COLUMNS) + ["time_s"] + list(INT_COLUMNS) + list(METRIC_COLUMNS) + list(SCENE_COLUMNS)
        if not self.chunks:
            return pa.table({n: pa.array([], type=pa.string() if n in STRING_COLUMNS else
                                          (pa.int64() if n in INT_COLUMNS else pa.float64())) for n in names})
        tables = []
        for c in self.chunks:
            cols = {}
            for n in names:
                v = c[n]
                cols[n] = pa.array(v.astype(str)) if n in STRING_COLUMNS else pa.array(v)
            tables.append(pa.table(cols))
        return pa.concat_tables(tables)


