"""Dataset statistics (``caltennis stats``): the paper's comparison table, for any dataset root.

Counts come from the dataset's metadata (frames, hours, sessions, players, cameras per session,
camera configurations, average sequence length). Pose statistics need poses: a model's per-view
predictions (a prediction folder), lifted into the court frame with each camera's calibration.

* **depth range**: 5th-95th percentile of the person-to-camera distance (from the pelvis, the hip
  mean, as in the evaluation) over every person, frame and view (each view sees its people at its
  own distance); the paper reports this 90 % interval (13.4-16.7 m for CalTennis);
* **people per video**: distinct tracks with at least ``min_track_frames`` frames;
* **pose-space coverage/uniformity** and **per-joint articulation**: of the lifted poses
  (:mod:`.pose_space`, :mod:`.articulation`).

:data:`PAPER_TABLE` holds the paper's figures for other datasets (its Table 1), shown side by side.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from caltennis_data._atomic import write_text_atomic
from caltennis_data.dataset.reader import DatasetRoot
from caltennis_data.errors import UsageError
from caltennis_data.evaluation.metrics import pelvis_joints, pelvis_position
from caltennis_data.predictions.lift import lift_predictions
from caltennis_data.stats.articulation import ROM_SOURCE, articulation
from caltennis_data.stats.pose_space import pose_space_metrics
from caltennis_data.units import Pathlike

__all__ = ["PAPER_TABLE", "DatasetStats", "dataset_stats", "lifted_poses", "save_dataset_stats"]

#: The paper's Table 1 (test splits): frames (M), average sequence length (s), 90 % depth range (m),
#: per-joint articulation, pose-space coverage. None where the paper gives "-".
PAPER_TABLE: Mapping[str, Mapping[str, Any]] = {
    "3DPW": {"frames_m": 0.05, "avg_seq_s": 45, "depth_m": (3.1, 7.4), "articulation": 0.699, "coverage": 0.58},
    "EMDB": {"frames_m": 0.11, "avg_seq_s": 42, "depth_m": (1.9, 2.7), "articulation": 0.699, "coverage": 0.60},
    "RICH": {"frames_m": 0.54, "avg_seq_s": 127, "depth_m": (4.2, 4.7), "articulation": 0.755, "coverage": 0.62},
    "HI4D": {"frames_m": 0.01, "avg_seq_s": 7, "depth_m": (2.7, 3.0), "articulation": 0.717, "coverage": 0.70},
    "Human3.6M": {"frames_m": 1.47, "avg_seq_s": 340, "depth_m": (4.5, 5.8), "articulation": None, "coverage": 0.89},
    "SportsPose": {"frames_m": 1.50, "avg_seq_s": 9, "depth_m": (0.7, 3.4), "articulation": None, "coverage": 0.47},
    "CalTennis (paper)": {
        "frames_m": 11.03,
        "avg_seq_s": 3365,
        "depth_m": (13.4, 16.7),
        "articulation": 0.702,
        "coverage": 0.85,
    },
}


@dataclass
class DatasetStats:
    """Everything ``caltennis stats`` reports (JSON via :meth:`to_dict`)."""

    counts: dict[str, Any]
    depth: dict[str, Any] | None = None
    people_per_video: dict[str, int] = field(default_factory=dict)
    pose_space: dict[str, Any] | None = None
    articulation: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)
    # Large arrays for the plots; not in the JSON.
    arrays: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "caltennis.dataset_stats",
            "counts": self.counts,
            "depth": self.depth,
            "people_per_video": self.people_per_video,
            "pose_space": self.pose_space,
            "articulation": self.articulation,
            "notes": self.notes,
            "paper_table": {k: dict(v) for k, v in PAPER_TABLE.items()},
        }

    def markdown(self) -> str:
        """The comparison table, this dataset beside the paper's rows."""
        c = self.counts
        dep = self.depth
        ours = {
            "frames_m": c["frames"] / 1e6,
            "avg_seq_s": c["avg_sequence_s"],
            "depth_m": (dep["p5_m"], dep["p95_m"]) if dep else None,
            "articulation": self.articulation["score"] if self.articulation else None,
            "coverage": self.pose_space["coverage"] if self.pose_space else None,
        }
        rows = {**PAPER_TABLE, "this dataset": ours}
        fmt = lambda v, f: "-" if v is None else f(v)  # noqa: E731
        lines = [
            "| dataset | frames (M) | avg. seq. (s) | depth range (m) | per-joint articulation | pose-space coverage |",
            "|---|---|---|---|---|---|",
        ]
        for name, r in rows.items():
            lines.append(
                f"| {name} | {fmt(r['frames_m'], lambda v: f'{v:.4g}')} | {fmt(r['avg_seq_s'], lambda v: f'{v:.0f}')} | "
                f"{fmt(r['depth_m'], lambda v: f'{v[0]:.1f}-{v[1]:.1f}')} | "
                f"{fmt(r['articulation'], lambda v: f'{100 * v:.1f}%')} | {fmt(r['coverage'], lambda v: f'{100 * v:.0f}%')} |"
            )
        more = [
            f"\nSessions: {c['sessions']}, videos: {c['videos']}, hours: {c['hours']:.4f}, players: {c['players']}, "
            f"cameras per session: {c['cameras_per_session']}, camera configurations: {c['camera_configurations']}."
        ]
        if self.pose_space:
            more.append(
                f"Pose space: k = {self.pose_space['k']} clusters on {self.pose_space['reference']}; uniformity "
                f"{100 * self.pose_space['uniformity']:.0f}%."
            )
        if self.articulation:
            more.append(f"Ranges of motion: {ROM_SOURCE}.")
        more += [f"Note: {n}" for n in self.notes]
        return "\n".join(lines + more) + "\n"


def lifted_poses(
    root: DatasetRoot, predictions: Mapping[tuple[str, str], Any], *, progress: bool = False
) -> dict[tuple[str, str], dict]:
    """Per (session, camera): court-frame joints (N, J, 3), track ids (N,), camera distance (N,).

    ``progress`` shows a bar on stderr (one step per video's predictions).
    """
    from tqdm import tqdm

    out = {}
    for (sid, cam), pred in tqdm(
        predictions.items(), desc="stats: lift", unit="video", file=sys.stderr, disable=not progress
    ):
        if sid not in root.session_ids:
            raise UsageError(
                f"predictions for session {sid!r}, which is not in {root.root} (has {list(root.session_ids)})"
            )
        camera = root.session(sid).camera(cam)
        world = lift_predictions(pred, camera)["joints"]  # through the model's camera (re-expressed)
        out[(sid, cam)] = {
            "joints": world,
            "track_id": np.asarray(pred.track_id),
            "distance": np.linalg.norm(
                pelvis_position(world, pelvis_joints("hips", pred.joint_set)) - camera.centre, axis=-1
            ),
        }
    return out


def dataset_stats(
    root: Pathlike | DatasetRoot,
    predictions: Pathlike | None = None,
    *,
    k: int = 500,
    min_track_frames: int = 30,
    seed: int = 0,
    progress: bool = False,
) -> DatasetStats:
    """Compute the statistics of a dataset root (pose statistics when ``predictions`` is given).

    Args:
        root: A dataset root (or an open :class:`~caltennis_data.dataset.DatasetRoot`).
        predictions: A prediction folder (``docs/formats.md``) whose poses are measured.
        k: Pose-space clusters (500 as in the paper; fewer for small datasets: k is capped at a
            tenth of the frames, and the cap is reported in ``notes``).
        progress: Show a progress bar on stderr while the poses are lifted.
    """
    ds = root if isinstance(root, DatasetRoot) else DatasetRoot(root)
    frames = 0
    durations, cams_per_session, configs, players = [], [], {}, set()
    for s in ds.sessions():
        cams_per_session.append(len(s.camera_ids))
        layout = str(s.info.layout or len(s.camera_ids))  # "camera_layout" was read here: no such column
        configs[layout] = configs.get(layout, 0) + 1
        players.update(str(p) for p in s.info.player_ids or [])
        for cam in s.camera_ids:
            pts = s.pts_s(cam)
            frames += len(pts)
            step = float(np.median(np.diff(pts))) if len(pts) > 1 else 0.0
            durations.append(float(pts[-1] - pts[0] + step) if len(pts) else 0.0)
    if not cams_per_session:
        raise UsageError(f"{ds.root}: the dataset has no sessions; pack one with `caltennis pack`")
    counts = {
        "sessions": len(cams_per_session),
        "videos": len(durations),
        "frames": frames,
        "hours": float(sum(durations) / 3600.0),
        "players": len(players),
        "cameras_per_session": {str(n): cams_per_session.count(n) for n in sorted(set(cams_per_session))},
        "camera_configurations": configs,
        "avg_sequence_s": float(np.mean(durations)),
    }
    stats = DatasetStats(counts)
    if predictions is None:
        stats.notes.append("no predictions given: pose statistics (depth, people, coverage, articulation) skipped")
        return stats
    from caltennis_data.predictions.directory import load_prediction_dir

    lifted = lifted_poses(ds, load_prediction_dir(predictions), progress=progress)
    if not lifted:
        raise UsageError(f"{predictions}: no prediction files found")
    dist = np.concatenate([v["distance"] for v in lifted.values()])
    p5, p50, p95 = np.percentile(dist, [5, 50, 95])
    stats.depth = {"p5_m": float(p5), "median_m": float(p50), "p95_m": float(p95), "n": int(dist.size)}
    for (sid, cam), v in lifted.items():
        ids, n = np.unique(v["track_id"], return_counts=True)
        stats.people_per_video[f"{sid}/{cam}"] = int((n >= min_track_frames).sum())
    joints = np.concatenate([v["joints"][:, :24] for v in lifted.values()])
    score, per = articulation(joints)
    stats.articulation = {"score": score, "per_joint": per, "source": ROM_SOURCE}
    k_used = int(min(k, max(2, len(joints) // 10)))
    if k_used < k:
        stats.notes.append(f"only {len(joints)} poses: k reduced from {k} to {k_used} clusters")
    metrics, space = pose_space_metrics({"dataset": joints}, k=k_used, seed=seed)
    m = metrics["dataset"]
    stats.pose_space = {
        "k": k_used,
        "coverage": m.coverage,
        "uniformity": m.uniformity,
        "reference": "the uniform range-of-motion reference pose space",
        "n_poses": m.n_frames,
    }
    from caltennis_data.stats.pose_space import canonical_poses

    stats.arrays = {
        "distance": dist,
        "pca": space.project(canonical_poses(joints))[:, :2],
        "centres": space.centres[:, :2],
        "joints": joints,
    }
    return stats


def save_dataset_stats(stats: DatasetStats, out_dir: Pathlike) -> list[Path]:
    """Write ``stats.json``, ``stats.md`` and the plots into ``out_dir``; returns the paths."""
    import json

    from caltennis_data.stats.plots import save_dataset_plots

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in (
        ("stats.json", json.dumps(stats.to_dict(), indent=2, default=float)),
        ("stats.md", stats.markdown()),
    ):
        written.append(write_text_atomic(out / name, text))
    return written + save_dataset_plots(stats, out)
