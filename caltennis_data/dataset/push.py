"""``caltennis push``: publish a dataset root to the Hugging Face Hub.

Before anything is uploaded: the card is validated (:func:`caltennis_data.dataset.card.validate_card`),
every session is read back (:class:`caltennis_data.DatasetRoot`: metadata, PTS, paths inside the
root), and every video must pass the privacy gate: ``deface_status == "verified"`` and
:func:`caltennis_data.privacy.require_verified` on the packed file (its verification record,
beside it, must match its sha256). Nothing is uploaded when any check fails.

The upload is ``huggingface_hub.HfApi().upload_large_folder`` where it exists (huggingface_hub
< 2), else ``upload_folder``, which in huggingface_hub 2.x is itself resumable and batched;
re-running continues where it stopped. ``dry_run=True`` only lists what would be uploaded; it never touches the network.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from caltennis_data.dataset import layout
from caltennis_data.dataset.card import validate_card
from caltennis_data.dataset.reader import DatasetRoot
from caltennis_data.errors import DatasetError, PrivacyError
from caltennis_data.units import Pathlike

__all__ = ["PushPlan", "plan_push", "push_dataset"]

log = logging.getLogger(__name__)

#: Patterns never uploaded (staging folders of interrupted packs, temporary files, caches).
IGNORE_PATTERNS = (f"{layout.STAGING_DIR}/**", "**/.*.tmp-*", ".cache/**", "**/__pycache__/**")


@dataclass(frozen=True)
class PushPlan:
    """What would be uploaded: ``files`` (relative POSIX paths, sorted) and their total size."""

    root: Path
    repo_id: str
    files: tuple[str, ...]
    total_bytes: int

    def to_dict(self) -> dict[str, Any]:
        return {"type": "caltennis.push_plan", "root": str(self.root), "repo_id": self.repo_id,
                "files": list(self.files), "num_files": len(self.files), "total_bytes": self.total_bytes}


def _uploadable(root: Path) -> list[str]:
    out = []
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if any(part.startswith(".") for part in Path(rel).parts):
            continue  # .staging, temporary files, .git, .cache
        if p.is_symlink():
            layout.resolve_inside(root, rel, what="file to upload")  # a symlink out of the root is refused
        if p.is_file():
            out.append(rel)
    return out


def plan_push(root: Pathlike, repo_id: str) -> PushPlan:
    """Validate ``root`` for publishing and list the files to upload.

    Raises:
        DatasetError: Invalid card, unreadable metadata, a path escaping the root.
        PrivacyError: A video without a passing face-anonymization verification.
    """
    root = Path(root).resolve()
    problems = validate_card(root)
    if problems:
        raise DatasetError(f"{root}: the dataset card is invalid: " + "; ".join(problems))
    ds = DatasetRoot(root)
    if not ds.session_ids:
        raise DatasetError(f"{root}: no sessions to publish; pack a recording first")
    from caltennis_data.privacy.gate import require_verified
    refused = []
    for s in ds.sessions():
        for cam in s.camera_ids:
            row = s.videos[cam]
            video = s.video_path(cam)
            s.pts_s(cam)  # metadata readable and consistent
            if row["deface_status"] != "verified" or not row["verify_path"]:
                refused.append(f"session {s.session_id} camera {cam} ({row['video_path']}): {row['deface_status']}")
                continue
            layout.resolve_inside(root, row["verify_path"], what=f"session {s.session_id} camera {cam} verify_path")
            try:
                require_verified(video)  # the record beside the packed video must match its sha256
            except PrivacyError as exc:
                refused.append(f"session {s.session_id} camera {cam}: {exc}")
    if refused:
        raise PrivacyError("refusing to publish videos without a passing face-anonymization verification: "
                           + "; ".join(refused) + ". Run `caltennis deface` and re-pack these sessions.")
    files = _uploadable(root)
    total = sum((root / f).stat().st_size for f in files)
    return PushPlan(root, repo_id, tuple(files), total)


def push_dataset(root: Pathlike, repo_id: str, dry_run: bool = False, *, private: bool = True) -> PushPlan:
    """Validate and upload a dataset root to the Hub dataset repo ``repo_id``.

    Args:
        root: The dataset root.
        repo_id: ``"user/name"`` of the Hub dataset repo (created if missing).
        dry_run: Only validate and return the plan; no network access.
        private: Create the repo private (when it does not exist yet).

    Returns:
        The :class:`PushPlan` (what was, or would be, uploaded).
    """
    if "/" not in repo_id or repo_id.count("/") != 1:
        raise DatasetError(f"repo id must look like 'user/name', got {repo_id!r}")
    plan = plan_push(root, repo_id)
    if dry_run:
        return plan
    from huggingface_hub import HfApi

    api = HfApi()
    api.create_repo(repo_id, repo_type="dataset", private=private, exist_ok=True)
    log.info("uploading %d files (%.1f MB) to %s", len(plan.files), plan.total_bytes / 1e6, repo_id)
    upload_large = getattr(api, "upload_large_folder", None)
    if upload_large is not None:  # huggingface_hub < 2.x: the resumable large-folder upload
        upload_large(repo_id=repo_id, folder_path=str(plan.root), repo_type="dataset",
                     allow_patterns=list(plan.files), ignore_patterns=list(IGNORE_PATTERNS))
    else:  # huggingface_hub >= 2.x: upload_folder itself is resumable and batched (hf_xet)
        api.upload_folder(repo_id=repo_id, folder_path=str(plan.root), repo_type="dataset",
                          allow_patterns=list(plan.files), ignore_patterns=list(IGNORE_PATTERNS),
                          commit_message="caltennis push")
    return plan
