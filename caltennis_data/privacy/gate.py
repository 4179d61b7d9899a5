"""The privacy gate: packing or publishing a video requires a passing verification record.

Stable API (the dataset's ``pack``/``push`` call it for every video they include)::

    record = require_verified(video_path)                          # raises PrivacyError
    record = require_verified(video_path, allow_unverified=True)   # loud warning, never raises

A video passes when ``<video stem>.verify.json`` (written by
:func:`caltennis_data.privacy.verify.verify_anonymization`) exists next to it, has type
``caltennis.deface_verification``, ``passed: true``, and its ``anonymized_sha256`` equals the
sha256 of the file as it is now (so a video changed after verification is refused).

With ``allow_unverified=True`` the gate logs and warns loudly and returns a record with
``override=True`` and the reason; the caller stores :meth:`VerificationRecord.to_dict` in the
dataset's metadata so the override is visible to everyone downstream.
"""

from __future__ import annotations

import json
import logging
import sys
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

from caltennis_data.errors import PrivacyError
from caltennis_data.privacy.verify import VERIFY_RECORD_TYPE, sha256_file, verify_record_path

__all__ = ["VerificationRecord", "require_verified", "UnverifiedVideoWarning"]

log = logging.getLogger(__name__)


class UnverifiedVideoWarning(UserWarning):
    """A video was let through the privacy gate without a passing verification."""


@dataclass(frozen=True)
class VerificationRecord:
    """What the gate found for one video (stored by the dataset in its metadata).

    Attributes:
        video: The video path.
        sha256: sha256 of the video now.
        passed: Whether a passing, matching verification record exists.
        override: True when the video was let through with ``allow_unverified``.
        reason: Why it did not pass (empty when it did).
        record_path: The ``.verify.json`` read, if any.
        verified_utc: When the verification ran.
        original_sha256: sha256 of the original it was verified against.
        counts: The verification's counts (faces, masks, PSNR...).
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

    def to_dict(self) -> dict:
        return {"type": "caltennis.privacy_gate", **asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> "VerificationRecord":
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


def _check(video: Path, digest: str) -> tuple[str, dict | None]:
    rec = verify_record_path(video)
    if not rec.is_file():
        return (f"no verification record {rec.name}: run `caltennis deface --verify ORIGINAL {video}` "
                "first"), None
    try:
        data = json.loads(rec.read_text())
    except (OSError, ValueError) as exc:  # ValueError: invalid JSON or not UTF-8
        return f"verification record {rec} is unreadable ({exc}); re-run the verification", None
    if data.get("type") != VERIFY_RECORD_TYPE:
        return f"{rec} is not a verification record (type {data.get('type')!r})", data
    if data.get("anonymized_sha256") != digest:
        return (f"{rec} was made for other file contents (sha256 {str(data.get('anonymized_sha256'))[:12]}... "
                f"vs {digest[:12]}... now): the video changed after verification; verify it again"), data
    if data.get("passed") is not True:
        n = len([f for f in data.get("findings", []) if f.get("severity") == "error"])
        return f"verification failed with {n} error(s); see {rec}", data
    return "", data


def require_verified(video_path, *, allow_unverified: bool = False) -> VerificationRecord:
    """Return the verification of an anonymized video, or refuse it.

    Args:
        video_path: The anonymized video to be packed or published.
        allow_unverified: Let it through anyway (loud warning; ``override=True`` in the record).

    Returns:
        A :class:`VerificationRecord`.

    Raises:
        PrivacyError: When no passing record matches the file and ``allow_unverified`` is False.
    """
    video = Path(video_path)
    if not video.is_file():
        raise PrivacyError(f"video {video} does not exist; nothing to verify")
    digest = sha256_file(video)
    reason, data = _check(video, digest)
    rec_path = str(verify_record_path(video)) if data is not None else None
    common = dict(video=str(video), sha256=digest, record_path=rec_path,
                  verified_utc=(data or {}).get("created_utc"),
                  original_sha256=(data or {}).get("original_sha256"), counts=(data or {}).get("counts"))
    if not reason:
        return VerificationRecord(passed=True, **common)
    if not allow_unverified:
        raise PrivacyError(f"{video}: refused by the privacy gate: {reason}. Pass the explicit override "
                           "(allow_unverified / --allow-unverified) only if you accept publishing faces.")
    msg = (f"PRIVACY GATE OVERRIDDEN for {video}: {reason}. This video may show identifiable faces; "
           "the override is recorded in the dataset metadata.")
    log.warning(msg)
    warnings.warn(msg, UnverifiedVideoWarning, stacklevel=2)
    print(f"\n!!! WARNING: {msg}\n", file=sys.stderr)
    return VerificationRecord(passed=False, override=True, reason=reason, **common)
