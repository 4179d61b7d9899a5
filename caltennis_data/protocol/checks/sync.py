"""Sync: every camera's clock offset is resolved (``RECORDING/sync.json``, written by
``caltennis sync``; schema in docs/formats.md) with adequate confidence and plausible drift."""

from __future__ import annotations

import json
from typing import Iterator

from caltennis_data.protocol.checks import register
from caltennis_data.protocol.context import CheckContext
from caltennis_data.protocol.findings import Finding, make_finding

SYNC_TYPE = "caltennis.sync"


@register("sync")
def check_sync(ctx: CheckContext) -> Iterator[Finding]:
    """sync.json exists, is valid, and resolves each camera with confidence >= min_confidence."""
    cams = [e.camera for e in ctx.ok_videos()]
    if not cams:
        return
    path = ctx.recording / "sync.json"
    if not path.exists():
        yield make_finding("SYNC_MISSING", "no sync.json; run `caltennis sync` to synchronize the cameras",
                           file="sync.json")
        return
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        yield make_finding("SYNC_INVALID", f"sync.json cannot be read as JSON: {exc}", file="sync.json")
        return
    if not isinstance(data, dict) or data.get("type") != SYNC_TYPE or not isinstance(data.get("cameras"), dict):
        kind = data.get("type") if isinstance(data, dict) else type(data).__name__
        yield make_finding("SYNC_INVALID", f"sync.json must be a {SYNC_TYPE!r} object with a 'cameras' mapping, "
                           f"got type {kind!r}", file="sync.json", measured=kind, expected=SYNC_TYPE)
        return
    if data.get("schema_version", 1) != 1:
        yield make_finding("SYNC_INVALID", f"sync.json schema_version {data.get('schema_version')!r}, this "
                           "caltennis-data reads 1", file="sync.json", measured=data.get("schema_version"), expected=1)
        return
    ctx.sync = data
    s = ctx.section("sync")
    min_conf, max_drift = float(s.get("min_confidence", 0.5)), float(s.get("max_drift_ppm", 200.0))
    for cam in cams:
        rec = data["cameras"].get(cam)
        if not isinstance(rec, dict) or rec.get("offset_s") is None or rec.get("synchronized") is False:
            why = "absent from sync.json" if not isinstance(rec, dict) else "not synchronized"
            yield make_finding("SYNC_OFFSET_UNRESOLVED", f"clock offset {why}", camera=cam, file="sync.json")
            continue
        conf = rec.get("confidence")
        drift = rec.get("drift_ppm")
        ctx.note(cam, sync_offset_s=rec.get("offset_s"), sync_confidence=conf, sync_method=rec.get("method"))
        if conf is not None and float(conf) < min_conf:
            yield make_finding("SYNC_CONFIDENCE_LOW", f"sync confidence {float(conf):.2f}, expected >= {min_conf:g}",
                               camera=cam, file="sync.json", measured=float(conf), expected=min_conf)
        if drift is not None and abs(float(drift)) > max_drift:
            yield make_finding("SYNC_DRIFT_HIGH", f"clock drift {float(drift):.0f} ppm, expected |drift| <= "
                               f"{max_drift:g} ppm", camera=cam, file="sync.json", measured=float(drift),
                               expected=max_drift)
