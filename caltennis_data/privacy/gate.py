"""The privacy gate: packing or publishing a video requires a verification record that proves it.

Stable API (the dataset's ``pack``/``push`` call it for every video they include)::

    record = require_verified(video, camera_id="W_01", original=REC / "W_01.mov")   # raises PrivacyError
    record = require_verified(video, ..., allow_unverified=True)                     # one warning, never raises

A video passes when ``<video stem>.verify.json`` (or ``record_path``) is a schema-3 (or 2) record of
:func:`caltennis_data.privacy.verify.verify_anonymization` and
:func:`caltennis_data.privacy.proof.record_problems` finds nothing: it passed; it is for this
camera; its anonymized sha256 is the sha256 of ``video`` as it is now; the video differs from
the original; the original it names is the recording's ``original`` (when given) and the mask
log it names is the one beside the video (``mask_log``, when present); its settings are at
least the protocol's (``protocol.yaml`` ``privacy.verification``); its counts show the search.

With ``allow_unverified=True`` the gate warns (one :class:`UnverifiedVideoWarning`) and returns a record with
``override=True`` and the reason; the caller stores :meth:`VerificationRecord.to_dict` in the
dataset's metadata so the override is visible to everyone downstream.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

from caltennis_data.errors import PrivacyError, UsageError
from caltennis_data.privacy.masks import mask_log_path
from caltennis_data.privacy.proof import record_problems
from caltennis_data.privacy.verify import sha256_file, verify_record_path

__all__ = ["VerificationRecord", "require_verified", "require_same_bytes", "UnverifiedVideoWarning"]


class UnverifiedVideoWarning(UserWarning):
    """A video was let through the privacy gate without a passing verification."""


@dataclass(frozen=True)
class VerificationRecord:
    """What the gate found for one video (stored by the dataset in its metadata).

    Attributes:
        video: The video path.
        sha256: sha256 of the video now.
        passed: Whether a verification record proves the video anonymized and verified.
        override: True when the video was let through with ``allow_unverified``.
        reason: Why it did not pass (empty when it did).
        record_path: The ``.verify.json`` read, if any.
        verified_utc: When the verification ran.
        original_sha256: sha256 of the original it was verified against.
        counts: The verification's counts (faces, masks, PSNR...).
        camera_id: The camera the gate checked it for.
        mask_log_sha256: sha256 of the mask log the record binds.
        settings: The detector settings of the verification.
        tool_version: caltennis-data version that verified it.
    """

    video: str
    sha256: str
    passed: bool
    override: bool = False
    reason: str = ""
    record_path: str | None = None
    verified_utc: str | None = None
    original_sha256: str | None = None
    counts: dict | None = None
    camera_id: str | None = None
    mask_log_sha256: str | None = None
    settings: dict | None = None
    tool_version: str | None = None

    def to_dict(self) -> dict:
        return {"type": "caltennis.privacy_gate", **asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "VerificationRecord":
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


def _read_record(rec: Path, video: Path) -> tuple[str, dict | None]:
    if not rec.is_file():
        return (f"no verification record {rec.name}: run `caltennis deface --verify ORIGINAL {video}` first"), None
    try:
        data = json.loads(rec.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:  # ValueError: invalid JSON or not UTF-8
        return f"verification record {rec} is unreadable ({exc}); re-run the verification", None
    if not isinstance(data, dict):
        return f"verification record {rec} is not a JSON object; re-run the verification", None
    return "", data


def _sha256(path: Path, what: str) -> str:
    try:
        return sha256_file(path)
    except PermissionError as exc:  # access, not content: a usage error (exit 2), as everywhere
        reason = exc.strerror or "Permission denied"
        raise UsageError(f"cannot read {what} {path} to hash it ({reason}); fix its permissions") from exc
    except OSError as exc:
        raise PrivacyError(
            f"cannot read {what} {path} to hash it ({exc.strerror or exc}); fix its permissions or path"
        ) from exc


def require_verified(
    video_path,
    *,
    camera_id: str | None = None,
    original=None,
    original_sha256: str | None = None,
    mask_log=None,
    mask_log_sha256: str | None = None,
    record_path=None,
    allow_unverified: bool = False,
) -> VerificationRecord:
    """Return the verification of an anonymized video, or refuse it.

    Args:
        video_path: The anonymized video exactly as it will be packed or published.
        camera_id: The camera it is for (default: the video's file stem, ``<camera>.mov``).
        original: The recording's original ``<camera>.mov``; its sha256 must be the record's
            and differ from the video's (``pack`` passes it).
        original_sha256: The original's sha256 when the file itself is not at hand (``push``
            passes what ``pack`` recorded).
        mask_log: The mask log; given, it must exist (default ``<video stem>.masks.jsonl``
            beside the video, checked when it exists).
        mask_log_sha256: The mask log's sha256 when the file itself is not at hand (``push``).
        record_path: The verification record (default ``<video stem>.verify.json``).
        allow_unverified: Let it through anyway (loud warning; ``override=True`` in the record).

    Returns:
        A :class:`VerificationRecord`.

    Raises:
        PrivacyError: When the record does not prove the file verified and ``allow_unverified`` is False.
    """
    video = Path(video_path)
    if not video.is_file():
        raise PrivacyError(f"video {video} does not exist; nothing to verify")
    camera_id = video.stem if camera_id is None else camera_id
    rec = Path(record_path) if record_path is not None else verify_record_path(video)
    digest = _sha256(video, "video")
    log_file = Path(mask_log) if mask_log is not None else mask_log_path(video)
    log_sha = _sha256(log_file, "mask log") if log_file.is_file() else mask_log_sha256
    reason, data = _read_record(rec, video)
    if data is not None and original is not None and not Path(original).is_file():
        reason, data = (
            (
                f"the recording has no original {original} to check the record against (every camera "
                "needs its original video beside session.json)"
            ),
            None,
        )
    elif data is not None and mask_log is not None and log_sha is None:
        reason, data = f"the mask log {log_file} is missing: the record's mask-log hash cannot be checked", None
    elif data is not None and original is not None:
        original_sha256 = _sha256(Path(original), "original video")
    if data is not None:
        problems = record_problems(
            data, video_sha256=digest, camera_id=camera_id, original_sha256=original_sha256, mask_log_sha256=log_sha
        )
        reason = f"{rec.name}: " + "; ".join(problems) if problems else ""
    d = data or {}
    common = dict(
        video=str(video),
        sha256=digest,
        record_path=str(rec) if data is not None else None,
        verified_utc=d.get("created_utc"),
        original_sha256=d.get("original_sha256"),
        counts=d.get("counts"),
        camera_id=camera_id,
        mask_log_sha256=d.get("mask_log_sha256"),
        settings=d.get("settings"),
        tool_version=d.get("tool_version"),
    )
    if not reason:
        return VerificationRecord(passed=True, **common)
    if not allow_unverified:
        raise PrivacyError(
            f"{video}: refused by the privacy gate: {reason}. Pass the explicit override "
            "(allow_unverified=True; on the command line --allow-unverified-faces) only if you "
            "accept publishing faces."
        )
    msg = (
        f"PRIVACY GATE OVERRIDDEN for {video}: {reason}. This video may show identifiable faces; "
        "the override is recorded in the dataset metadata."
    )
    warnings.warn(msg, UnverifiedVideoWarning, stacklevel=2)  # once: the CLI prints each warning once
    return VerificationRecord(passed=False, override=True, reason=reason, **common)


def require_same_bytes(copy, verified: VerificationRecord) -> str:
    """sha256 of ``copy`` (a packed copy of a gated video); refuses it unless it equals the gated bytes.

    Raises:
        PrivacyError: When the copy's bytes differ from what the gate checked (the source changed
            during the copy, or the copy is corrupt).
    """
    digest = _sha256(Path(copy), "packed copy")
    if digest != verified.sha256:
        raise PrivacyError(
            f"{copy}: the packed copy's sha256 {digest[:12]}... differs from the "
            f"{verified.sha256[:12]}... the privacy gate checked in {verified.video}: the source changed while it was copied; "
            "pack again"
        )
    return digest
