"""Privacy: consent is recorded in session.json, and each camera's anonymized video passed the
face-anonymization verification (``RECORDING/anonymized/<camera>.verify.json``, written by
``caltennis deface``) before the recording may be packed."""

from __future__ import annotations

import json
from typing import Any, Iterator

from caltennis_data.protocol.checks import register
from caltennis_data.protocol.context import CheckContext
from caltennis_data.protocol.findings import Finding, make_finding

__all__ = ["verification_passed"]

#: Keys a verification record may use for its verdict, in order of preference.
_VERDICT_KEYS = ("passed", "verified", "ok", "valid")


def verification_passed(record: Any) -> bool | None:
    """The verdict of a verification record (True/False), or None when it has none."""
    if not isinstance(record, dict):
        return None
    for key in _VERDICT_KEYS:
        if isinstance(record.get(key), bool):
            return record[key]
    unmasked = record.get("unmasked_faces", record.get("faces_unmasked"))
    if isinstance(unmasked, (int, list)):
        return (unmasked if isinstance(unmasked, int) else len(unmasked)) == 0
    return None


@register("privacy")
def check_consent(ctx: CheckContext) -> Iterator[Finding]:
    """session.json says "consent": true."""
    notes = ctx.session_notes
    if notes is None:
        if (ctx.recording / "session.json").exists():
            return  # invalid notes are reported by the files group
        yield make_finding("CONSENT_NOT_RECORDED", "no session.json, so no record of the players' consent",
                           file="session.json", expected={"consent": True})
    elif notes.get("consent") is not True:
        yield make_finding("CONSENT_NOT_RECORDED", f"session.json has consent={notes.get('consent')!r}, expected true",
                           file="session.json", measured=notes.get("consent"), expected=True)


@register("privacy")
def check_anonymized(ctx: CheckContext) -> Iterator[Finding]:
    """Each camera has a passing anonymization verification (an error only when checking for packing)."""
    for e in sorted(ctx.videos.values(), key=lambda v: v.camera):
        rel = f"anonymized/{e.camera}.verify.json"
        path = ctx.recording / rel
        if not path.exists():
            f = make_finding("PRIVACY_NOT_VERIFIED", f"no {rel}; faces are not yet anonymized and verified",
                             camera=e.camera, file=rel)
            yield f.with_severity("error") if ctx.for_packing else f
            ctx.note(e.camera, anonymized=False)
            continue
        try:
            record = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            yield make_finding("PRIVACY_VERIFY_INVALID", f"{rel} cannot be read as JSON: {exc}", camera=e.camera, file=rel)
            continue
        verdict = verification_passed(record)
        ctx.note(e.camera, anonymized=verdict)
        if verdict is None:
            yield make_finding("PRIVACY_VERIFY_INVALID", f"{rel} has no verdict (one of {list(_VERDICT_KEYS)})",
                               camera=e.camera, file=rel)
        elif not verdict:
            detail = record.get("message") or record.get("summary") or ""
            yield make_finding("PRIVACY_VERIFY_FAILED", f"{rel}: verification failed {detail}".rstrip(),
                               camera=e.camera, file=rel, measured=False, expected=True)
