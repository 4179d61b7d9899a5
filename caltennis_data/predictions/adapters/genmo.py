"""GENMO to our format.

GENMO (NVlabs) is built on the GVHMR code base and saves the same kind of result dictionary
(``torch.save``) with ``smpl_params_incam`` (SMPL-X, camera frame). Its exact demo file name and
keys are not pinned in ``../shared/reference/`` ("GENMO" has no row in §5), so this adapter
accepts that GVHMR-style dictionary and says so when the keys differ.
"""

from __future__ import annotations

from pathlib import Path

from caltennis_data.predictions.adapters._common import load_torch
from caltennis_data.predictions.adapters.gvhmr import from_incam_params
from caltennis_data.predictions.format import Predictions
from caltennis_data.units import Pathlike

__all__ = ["from_genmo", "NATIVE_FILE"]

NATIVE_FILE = "genmo_results.pt"


def from_genmo(path: Pathlike, session_id: str, camera_id: str, *, body_model: Pathlike | None = None,
               model_version: str = "", data: dict | None = None) -> Predictions:
    """Convert one video's GENMO result dictionary (GVHMR-style ``smpl_params_incam``)."""
    d = load_torch(Path(path)) if data is None else data
    return from_incam_params(d, str(path), "GENMO", session_id, camera_id, body_model=body_model,
                             model_version=model_version)
