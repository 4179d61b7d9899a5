"""Privacy: consent is recorded in session.json, and each camera's anonymized video passed the
face-anonymization verification (``RECORDING/anonymized/<camera>.verify.json``, written by
``caltennis deface``) before the recording may be packed."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator

from caltennis_data.protocol.checks import register
from caltennis_data.protocol.context import CheckContext
from caltennis_data.protocol.findings import Finding, make_finding
from caltennis_data.protocol.tools import PrivacyProof
from caltennis_data.recording import SESSION_NOTES, open_recording

__all__ = ["verification_passed"]


#: Keys a verification record may use for its verdict, in order of preference.
def verification_passed(record: Any) -> bool | None:
    """The verdict of a verification record: its ``passed`` field (True/False), or None when it has none.

    The record is the one ``caltennis deface --verify`` writes (docs/formats.md, ``verify.json``);
    no other spelling of a verdict is taken for one.
    """
    if not isinstance(record, dict):
        return None
    passed = record.get("passed")
    return passed if isinstance(passed, bool) else None


@register("privacy")
def check_consent(ctx: CheckContext) -> Iterator[Finding]:
    """session.json says "consent": true."""
    notes = ctx.session_notes
    if notes is None:
        if (ctx.recording / SESSION_NOTES).exists():
            return  # invalid notes are reported by the files group
        yield make_finding(
            "CONSENT_NOT_RECORDED",
            "no session.json, so no record of the players' consent",
            file=SESSION_NOTES,
            expected={"consent": True},
        )
    elif notes.get("consent") is not True:
        yield make_finding(
            "CONSENT_NOT_RECORDED",
            f"session.json has consent={notes.get('consent')!r}, expected true",
            file=SESSION_NOTES,
            measured=notes.get("consent"),
            expected=True,
        )


def _anonymized_video(ctx: CheckContext, camera: str) -> Path | None:
    return open_recording(ctx.recording, notes="skip").anonymized_video(camera)


@register("privacy")
def check_anonymized(ctx: CheckContext) -> Iterator[Finding]:
    """Each camera has an anonymized video with a passing verification record that proves it.

    The record is the privacy tool's ``anonymized/<camera>.verify.json`` (type
    ``caltennis.deface_verification``). Beyond ``passed``, it must match the anonymized video's
    bytes (else ``PRIVACY_VERIFY_STALE``) and be a proof for it as the privacy gate checks it
    (:func:`caltennis_data.privacy.proof.record_problems`: this camera, the mask log beside
    the video, settings at least the protocol's; the original's hash is the pack gate's; else
    ``PRIVACY_VERIFY_INVALID``). A missing one is a warning for a fresh recording and an error
    when checking for packing. A failed verification is one ``PRIVACY_VERIFY_FAILED`` naming the
    codes of the record's errors (its findings are of this checker's code table).
    """
    for e in sorted(ctx.videos.values(), key=lambda v: v.camera):
        finding = _verification_finding(ctx, e.camera)
        if finding is not None:
            yield finding


def _verification_finding(ctx: CheckContext, camera: str) -> Finding | None:
    """What is wrong with the verification of ``camera``'s anonymized video (None: nothing)."""
    proof = ctx.tools.privacy
    rel = f"anonymized/{camera}.verify.json"
    path = ctx.recording / rel
    video = _anonymized_video(ctx, camera)
    if not path.exists():
        what = "no anonymized video" if video is None else f"anonymized/{video.name} is not verified"
        f = make_finding(
            "PRIVACY_NOT_VERIFIED",
            f"{what} ({rel} missing); faces are not yet anonymized and verified",
            camera=camera,
            file=rel,
        )
        ctx.note(camera, anonymized=False)
        return f.with_severity("error") if ctx.for_packing else f
    record, unreadable = _read_verification(path, rel, camera, proof.record_type if proof is not None else None)
    if unreadable is not None:
        return unreadable
    verdict = verification_passed(record)
    ctx.note(camera, anonymized=verdict)
    if not verdict:
        errors = [f for f in record.get("findings", []) if isinstance(f, dict) and f.get("severity") == "error"]
        codes = sorted({str(f.get("code")) for f in errors})
        return make_finding(
            "PRIVACY_VERIFY_FAILED",
            f"{rel}: verification failed with {len(errors)} error(s) {codes}",
            camera=camera,
            file=rel,
            measured=codes,
            expected=[],
        )
    if video is None:
        return make_finding(
            "PRIVACY_VERIFY_INVALID",
            f"{rel} passed but there is no anonymized/{camera}.mov it could belong to",
            camera=camera,
            file=rel,
        )
    if proof is None:
        return None  # no proof tool given: the pack gate (caltennis_data.privacy.gate) proves it
    return _proof_finding(proof, record, video, rel, camera)


def _read_verification(path: Path, rel: str, camera: str, want_type: str | None) -> tuple[Any, Finding | None]:
    """The parsed record with a verdict, or ``PRIVACY_VERIFY_INVALID`` when it is not one."""
    try:
        record = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, make_finding(
            "PRIVACY_VERIFY_INVALID", f"{rel} cannot be read as JSON: {exc}", camera=camera, file=rel
        )
    verdict = verification_passed(record)
    kind = record.get("type") if isinstance(record, dict) else None
    if verdict is None or (want_type and kind not in (None, want_type)):
        return None, make_finding(
            "PRIVACY_VERIFY_INVALID",
            f"{rel} is not a verification record (type {kind!r}, verdict {verdict!r})",
            camera=camera,
            file=rel,
            expected=want_type,
        )
    return record, None


def _proof_finding(proof: PrivacyProof, record: dict, video: Path, rel: str, camera: str) -> Finding | None:
    """``PRIVACY_VERIFY_STALE`` / ``PRIVACY_VERIFY_INVALID`` when a passing record does not prove ``video``."""
    digest = record.get("anonymized_sha256")
    now = proof.sha256_file(video)
    if digest != now:
        return make_finding(
            "PRIVACY_VERIFY_STALE",
            f"anonymized/{video.name} changed after it was verified "
            f"(sha256 differs from the record's {str(digest)[:12]}...)",
            camera=camera,
            file=f"anonymized/{video.name}",
        )
    log = video.with_name(video.stem + ".masks.jsonl")
    # the original's hash is compared by the pack gate (caltennis_data.privacy.gate), which
    # reads every original anyway; here an edited original is reported by the video checks
    problems = proof.record_problems(
        record,
        video_sha256=now,
        camera_id=camera,
        mask_log_sha256=proof.sha256_file(log) if log.is_file() else "missing",
    )
    if not problems:
        return None
    return make_finding(
        "PRIVACY_VERIFY_INVALID",
        f"{rel} does not prove anonymized/{video.name} verified: " + "; ".join(problems),
        camera=camera,
        file=rel,
    )
