"""The verification record as a proof: what it must bind, and the protocol's weakest settings.

A record ``<anonymized stem>.verify.json`` (type ``caltennis.deface_verification``, schema 3)
written by :func:`caltennis_data.privacy.verify.verify_anonymization` binds:

* ``camera_id``: the camera it verified (the original's file stem, ``<camera>.mov``);
* ``original_sha256``, ``anonymized_sha256``, ``mask_log_sha256``: the exact bytes of the
  original, of the anonymized video and of its mask log;
* ``settings``: the detector settings of the sensitive pass (``threshold``, ``scale``,
  ``frame_step``, ``cover_fraction``, ``model_sha256``, tiling) and the mask checks;
* ``tool_version`` and ``protocol_version``;
* ``counts`` (frames decoded, frames searched for faces, faces found, ...) and ``findings``
  (``caltennis check`` findings, :class:`~caltennis_data.protocol.findings.Finding`), located by
  ``unblurred_faces`` (frame, box, thumbnail).

Schema 2 records (written before schema 3; findings in the verification's own shape ``code,
severity, message, frame, pts, box, value, thumbnail``, no ``unblurred_faces``) bind the same
files and settings, so they are still read and accepted as proofs: a recording verified before
need not be verified again. Schema 1 (the anonymized file's hash only) is refused.

:func:`record_problems` lists every reason a record does not prove that a given file is a
verified anonymization; the gate (:mod:`caltennis_data.privacy.gate`), ``push`` and the
protocol checker all use it, so they refuse the same things. The weakest verification settings
accepted are the ``privacy.verification`` section of ``protocol.yaml``
(:func:`verification_minimum`); they are also the defaults of ``caltennis deface --verify``.

What a record cannot prove: that nobody recomputed the hashes by hand. It binds files to a
verification the toolkit ran, so a changed, swapped, copied, weakened or hand-written record
is refused; a deliberate forger with a text editor and ``sha256sum`` is out of its reach
(that would need a signing key, see ``docs/privacy.md``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Mapping

from caltennis_data.errors import FormatError
from caltennis_data.privacy.centerface import CENTERFACE_SHA256
from caltennis_data.protocol.codes import FINDING_CODES
from caltennis_data.protocol.spec import load_protocol

__all__ = [
    "VERIFY_RECORD_TYPE",
    "RECORD_SCHEMA_VERSION",
    "READABLE_SCHEMA_VERSIONS",
    "VerificationMinimum",
    "verification_minimum",
    "settings_problems",
    "record_problems",
    "search_offset",
    "searched_frames",
]

VERIFY_RECORD_TYPE = "caltennis.deface_verification"
#: Schema 3 = findings of the checker's type; 2 = the proof record with the verification's own
#: findings; 1 bound only the anonymized file's hash.
RECORD_SCHEMA_VERSION = 3
#: Schemas accepted as proofs (see the module docstring).
READABLE_SCHEMA_VERSIONS = (2, 3)
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


@dataclass(frozen=True)
class VerificationMinimum:
    """The weakest verification the protocol accepts (``protocol.yaml`` ``privacy.verification``).

    Attributes:
        max_threshold: CenterFace threshold of the sensitive pass, at most (lower finds more).
        min_scale: Upsampling of the sensitive pass, at least (3x finds 10 px faces).
        max_frame_step: Search every this many frames, at most (1 = every frame).
        min_cover_fraction: A face counts as masked when at least this share of its box is.
        model_sha256: The CenterFace model the pass must use.
        protocol_version: Version of the protocol file these came from.
    """

    max_threshold: float
    min_scale: float
    max_frame_step: int
    min_cover_fraction: float
    model_sha256: str
    protocol_version: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "max_threshold": self.max_threshold,
            "min_scale": self.min_scale,
            "max_frame_step": self.max_frame_step,
            "min_cover_fraction": self.min_cover_fraction,
            "model_sha256": self.model_sha256,
            "protocol_version": self.protocol_version,
        }


def verification_minimum(protocol=None) -> VerificationMinimum:
    """The ``privacy.verification`` section of the protocol (default: the shipped one).

    Raises:
        FormatError: When the section is missing or a value is not a number in range.
    """
    p = protocol if protocol is not None else load_protocol()
    try:
        v = p["privacy"]["verification"]
        out = VerificationMinimum(
            float(v["max_threshold"]),
            float(v["min_scale"]),
            int(v["max_frame_step"]),
            float(v["min_cover_fraction"]),
            str(v.get("model_sha256", CENTERFACE_SHA256)),
            str(p.version),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise FormatError(
            f"{p.source}: privacy.verification needs max_threshold, min_scale, max_frame_step and "
            f"min_cover_fraction ({type(exc).__name__}: {exc})"
        ) from exc
    if not (
        0 < out.max_threshold < 1
        and 1 <= out.min_scale <= 8
        and 1 <= out.max_frame_step <= 600
        and 0 < out.min_cover_fraction <= 1
    ):
        raise FormatError(f"{p.source}: privacy.verification values out of range: {out.to_dict()}")
    return out


def search_offset(frame_step: int, n_frames: int) -> int:
    """First frame the sensitive pass searches; then every ``frame_step``-th.

    Half a step plus one (``(step // 2 + 1) % step``): with the anonymizer's defaults (full pass
    every 60 frames, CenterFace every 3rd frame) these are frames *between* its full passes
    and not CenterFace frames, where its masks come from tracking and interpolation: the frames
    it is weakest on. At most ``n_frames // 2``, so a short video is still searched.

    >>> search_offset(60, 600), search_offset(30, 600), search_offset(1, 10), search_offset(60, 18)
    (31, 16, 0, 9)
    """
    return min((frame_step // 2 + 1) % frame_step, n_frames // 2)


def searched_frames(frame_step: int, n_frames: int) -> int:
    """How many frames the sensitive pass searches in a video of ``n_frames`` frames.

    >>> searched_frames(60, 600), searched_frames(3, 18), searched_frames(60, 18)
    (10, 6, 1)
    """
    off = search_offset(frame_step, n_frames)
    return max(0, -(-(n_frames - off) // frame_step))


def _num(settings: Mapping[str, Any], key: str) -> float | None:
    v = settings.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def settings_problems(settings: Any, minimum: VerificationMinimum | None = None) -> list[str]:
    """Why verification ``settings`` are weaker than the protocol's minimum (empty list: they are not)."""
    m = minimum or verification_minimum()
    if not isinstance(settings, Mapping):
        return ["the record has no detector settings"]
    out = []
    thr, scale, step, cover = (_num(settings, k) for k in ("threshold", "scale", "frame_step", "cover_fraction"))
    if thr is None or thr > m.max_threshold:
        out.append(f"threshold {settings.get('threshold')!r} is above the protocol's {m.max_threshold}")
    if scale is None or scale < m.min_scale:
        out.append(f"scale {settings.get('scale')!r} is below the protocol's {m.min_scale}")
    if step is None or step != int(step) or not 1 <= step <= m.max_frame_step:
        out.append(f"frame_step {settings.get('frame_step')!r} is not within 1..{m.max_frame_step} (the protocol's)")
    if cover is None or cover < m.min_cover_fraction:
        out.append(f"cover_fraction {settings.get('cover_fraction')!r} is below the protocol's {m.min_cover_fraction}")
    if settings.get("model_sha256") != m.model_sha256:
        out.append(
            f"detector model sha256 {str(settings.get('model_sha256'))[:12]}... is not the protocol's "
            f"CenterFace {m.model_sha256[:12]}..."
        )
    return out


def _sha(record: Mapping[str, Any], key: str) -> str | None:
    v = record.get(key)
    return v if isinstance(v, str) and _SHA256.match(v) else None


def _findings_well_formed(record: Mapping[str, Any]) -> bool:
    """Schema 3: each finding is a checker finding of a known code at its table severity, and
    ``unblurred_faces`` is a list. Schema 2 findings are read for their ``severity`` only."""
    if record.get("schema_version") == 2:
        return True
    if not isinstance(record.get("unblurred_faces"), list):
        return False
    return all(
        isinstance(f, Mapping)
        and isinstance(f.get("code"), str)
        and f["code"] in FINDING_CODES
        and FINDING_CODES[f["code"]].severity == f.get("severity")
        for f in record["findings"]
    )


def record_problems(
    record: Any,
    *,
    video_sha256: str,
    camera_id: str,
    original_sha256: str | None = None,
    mask_log_sha256: str | None = None,
    minimum: VerificationMinimum | None = None,
) -> list[str]:
    """Every reason ``record`` does not prove that the file with ``video_sha256`` is verified.

    Args:
        record: The parsed ``.verify.json``.
        video_sha256: sha256 of the exact bytes about to be packed or published.
        camera_id: The camera that file is for.
        original_sha256: sha256 of the recording's original ``<camera>.mov`` (when available: at
            pack time; ``push`` passes the value ``pack`` recorded).
        mask_log_sha256: sha256 of the mask log beside the anonymized video (when available).
        minimum: The protocol's weakest settings (default :func:`verification_minimum`).

    Returns:
        Human-readable reasons; empty when the record is a valid proof for that file.
    """
    if not isinstance(record, Mapping):
        return ["the record is not a JSON object"]
    if record.get("type") != VERIFY_RECORD_TYPE:
        return [f"not a verification record (type {record.get('type')!r}, expected {VERIFY_RECORD_TYPE!r})"]
    if record.get("schema_version") not in READABLE_SCHEMA_VERSIONS:
        return [
            f"schema_version {record.get('schema_version')!r} is not one of {READABLE_SCHEMA_VERSIONS}: an old or "
            "hand-written record binds neither the original nor the mask log; re-run the verification"
        ]
    out = []
    shas = {k: _sha(record, k) for k in ("original_sha256", "anonymized_sha256", "mask_log_sha256")}
    missing = [k for k, v in shas.items() if v is None]
    for key, kind in (
        ("camera_id", str),
        ("tool_version", str),
        ("settings", Mapping),
        ("counts", Mapping),
        ("findings", list),
        ("passed", bool),
    ):
        if not isinstance(record.get(key), kind):
            missing.append(key)
    if "findings" not in missing and not _findings_well_formed(record):
        missing.append("findings")
    if missing:
        return [
            f"the record lacks or has malformed {', '.join(missing)}: not a record written by "
            "`caltennis deface --verify`; re-run the verification"
        ]
    if record["passed"] is not True:
        n = sum(1 for f in record["findings"] if isinstance(f, Mapping) and f.get("severity") == "error")
        out.append(f"the verification failed with {n} error(s)")
    elif any(not isinstance(f, Mapping) or f.get("severity") == "error" for f in record["findings"]):
        out.append("the record says passed but lists errors (edited by hand?)")
    if record["camera_id"] != camera_id:
        out.append(f"the record is for camera {record['camera_id']!r}, not {camera_id!r}")
    if shas["anonymized_sha256"] != video_sha256:
        out.append(
            f"the record was made for other file contents (anonymized sha256 "
            f"{shas['anonymized_sha256'][:12]}... vs {video_sha256[:12]}... now): the video changed after "
            "verification, or the record belongs to another file; verify it again"
        )
    if shas["anonymized_sha256"] == shas["original_sha256"] or video_sha256 == shas["original_sha256"]:
        out.append(
            "the anonymized video is byte-identical to the original it was verified against: nothing was anonymized"
        )
    if original_sha256 is not None:
        if video_sha256 == original_sha256:
            out.append("this is the recording's raw original video, not an anonymized copy")
        elif shas["original_sha256"] != original_sha256:
            out.append(
                f"the record was verified against another original (sha256 {shas['original_sha256'][:12]}... "
                f"vs the recording's {original_sha256[:12]}...)"
            )
    if mask_log_sha256 is not None and shas["mask_log_sha256"] != mask_log_sha256:
        out.append(
            f"the mask log changed after verification (sha256 {mask_log_sha256[:12]}... vs the record's "
            f"{shas['mask_log_sha256'][:12]}...)"
        )
    weak = settings_problems(record["settings"], minimum)
    if weak:
        out.append("verification settings weaker than the protocol's: " + "; ".join(weak))
    counts, settings = record["counts"], record["settings"]
    frames, searched, step = counts.get("frames"), counts.get("frames_checked_for_faces"), _num(settings, "frame_step")
    if not (
        isinstance(frames, int)
        and frames > 0
        and isinstance(searched, int)
        and step
        and step == int(step)
        and searched >= searched_frames(int(step), frames)
    ):
        out.append(
            f"the record's counts (frames {frames!r}, searched {searched!r}) do not show a search of every "
            f"frame_step-th frame"
        )
    return out
