"""What the calibration saw of each candidate labelling, for benchmarks that judge it.

A calibration refines several candidate labellings of the court and keeps at most one. To measure
whether a confidence separates right labellings from wrong ones, a benchmark needs every candidate
that reached the final gates, not only the one kept. Inside ``with audit_candidates() as records:``
:func:`~caltennis_data.calibration.pipeline.calibrate_image` refines and checks every distinct
candidate (at a cost: one full refinement each) and appends a :class:`CandidateRecord` per candidate
to ``records``; outside it nothing is recorded and nothing extra is computed. The records carry no
truth: the benchmark judges their cameras against its own.
"""

from __future__ import annotations

from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Iterator

from caltennis_data.geometry.camera import Camera

__all__ = ["CandidateRecord", "audit_candidates", "recording_candidates", "record_candidate"]


@dataclass(frozen=True)
class CandidateRecord:
    """One candidate labelling after the full line-pixel refinement and the per-line check.

    Attributes:
        camera_id: The camera calibrated.
        rank: Its place in the quick-refinement ranking (0: the quick winner).
        camera: The refined camera (before the edge refinement).
        score: The refined line-evidence score (coverage x explained).
        coverage: Share of the predicted line samples with evidence.
        rmse_px: Keypoint reprojection RMSE, pixels.
        worst_support: Smallest evidence share of a long visible model line.
        unexplained_frac: Share of the long in-court image lines along no model line.
        n_checked: Long model lines in view.
        margin: Relative score margin over the best other distinct candidate (negative: behind it).
        margin_surviving: The same over the other candidates that pass the gates (1: none).
        confidence: The confidence the result would report for it (with ``margin``).
        refusal: The first gate that refuses it (its message), or None when it passes them all
            (the margin and confidence gates aside).
    """

    camera_id: str
    rank: int
    camera: Camera
    score: float
    coverage: float
    rmse_px: float
    worst_support: float
    unexplained_frac: float
    n_checked: int
    margin: float
    margin_surviving: float
    confidence: float
    refusal: str | None

    def figures(self) -> dict:
        """Its figures as a plain dict (JSON-ready): every field but the camera and its id."""
        return {k: v for k, v in vars(self).items() if k not in ("camera", "camera_id")}


_RECORDS: ContextVar[list | None] = ContextVar("calibration_candidate_records", default=None)


@contextmanager
def audit_candidates() -> Iterator[list[CandidateRecord]]:
    """Collect a :class:`CandidateRecord` for every candidate of the calibrations run inside."""
    records: list[CandidateRecord] = []
    token = _RECORDS.set(records)
    try:
        yield records
    finally:
        _RECORDS.reset(token)


def recording_candidates() -> bool:
    """Inside :func:`audit_candidates`."""
    return _RECORDS.get() is not None


def record_candidate(record: CandidateRecord) -> None:
    """Append ``record`` to the active audit (nothing outside one)."""
    records = _RECORDS.get()
    if records is not None:
        records.append(record)
