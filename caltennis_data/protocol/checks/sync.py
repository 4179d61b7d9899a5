"""Sync: every camera's clock offset is resolved (``RECORDING/sync.json``, written by
``caltennis sync``; schema in docs/formats.md) with adequate confidence and plausible drift.

Without sync.json, and unless ``--quick``, the checker synchronizes the recording itself with
:func:`caltennis_data.sync.sync_recording` (audio) into a temporary file, writing nothing into
the recording.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from typing import Any, Iterator

from caltennis_data.errors import CaltennisError, FormatError
from caltennis_data.protocol.checks import register
from caltennis_data.protocol.context import CheckContext, optional_module
from caltennis_data.protocol.findings import Finding, make_finding

SYNC_TYPE = "caltennis.sync"


def _records_from_result(result: Any) -> dict[str, dict]:
    """camera id -> plain record from a :class:`caltennis_data.sync.SyncResult` (or its dict)."""
    cams = result.get("cameras", {}) if isinstance(result, dict) else getattr(result, "cameras", {})
    out = {}
    for cam, rec in cams.items():
        if not isinstance(rec, dict):
            rec = {k: getattr(rec, k, None) for k in ("offset_s", "drift_ppm", "confidence", "method",
                                                      "synchronized", "reason")}
        off = rec.get("offset_s")
        if isinstance(off, float) and math.isnan(off):
            rec = {**rec, "offset_s": None}
        out[str(cam)] = rec
    return out


def _read_sync_file(path: Path) -> tuple[dict[str, dict] | None, Finding | None]:
    load_sync, _ = optional_module("caltennis_data.sync", "load_sync")
    if load_sync is not None:  # the sync capability's own reader validates its format
        try:
            return _records_from_result(load_sync(path)), None
        except (FormatError, ValueError, TypeError, KeyError) as exc:
            return None, make_finding("SYNC_INVALID", f"sync.json is not valid: {exc}", file="sync.json")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, make_finding("SYNC_INVALID", f"sync.json cannot be read as JSON: {exc}", file="sync.json")
    if not isinstance(data, dict) or data.get("type") != SYNC_TYPE or not isinstance(data.get("cameras"), dict):
        kind = data.get("type") if isinstance(data, dict) else type(data).__name__
        return None, make_finding("SYNC_INVALID", f"sync.json must be a {SYNC_TYPE!r} object with a 'cameras' "
                                  f"mapping, got type {kind!r}", file="sync.json", measured=kind, expected=SYNC_TYPE)
    if data.get("schema_version", 1) != 1:
        return None, make_finding("SYNC_INVALID", f"sync.json schema_version {data.get('schema_version')!r}, this "
                                  "caltennis-data reads 1", file="sync.json", expected=1)
    return _records_from_result(data), None


def _compute_sync(ctx: CheckContext) -> Iterator[Finding | dict]:
    """Run the sync capability into a temporary file; yields findings, then the records (a dict)."""
    sync_recording, why = optional_module("caltennis_data.sync", "sync_recording")
    if sync_recording is None:
        yield make_finding("CHECK_UNAVAILABLE", f"cannot synchronize here: {why}")
        return
    with tempfile.TemporaryDirectory(prefix="caltennis-check-sync-") as tmp:
        try:
            result = sync_recording(ctx.recording, out=Path(tmp) / "sync.json", plot=False)
        except ImportError as exc:
            yield make_finding("CHECK_UNAVAILABLE", f"cannot synchronize here: {type(exc).__name__}: {exc}")
            return
        except CaltennisError as exc:
            for e in ctx.ok_videos():
                yield make_finding("SYNC_OFFSET_UNRESOLVED", f"synchronization failed: {exc}", camera=e.camera)
            yield {}
            return
    yield _records_from_result(result)


@register("sync")
def check_sync(ctx: CheckContext) -> Iterator[Finding]:
    """Every camera's clock offset is resolved (from sync.json, or computed here unless --quick)
    with confidence >= min_confidence and |drift| <= max_drift_ppm."""
    cams = [e.camera for e in ctx.ok_videos()]
    if not cams:
        return
    path = ctx.recording / "sync.json"
    source = "sync.json"
    records: dict[str, dict] | None = None
    if path.exists():
        records, problem = _read_sync_file(path)
        if problem is not None:
            yield problem
            return
    elif not ctx.quick:
        source = "computed by the checker"
        for item in _compute_sync(ctx):
            if isinstance(item, dict):
                records = item
            else:
                yield item
    if records is None:
        how = "--quick does not synchronize" if ctx.quick else "and it could not be computed here"
        yield make_finding("SYNC_MISSING", f"no sync.json ({how}); sync not checked", file="sync.json")
        return
    if not records:
        return
    ctx.sync = records
    s = ctx.section("sync")
    min_conf, max_drift = float(s.get("min_confidence", 0.5)), float(s.get("max_drift_ppm", 200.0))
    where = "sync.json" if source == "sync.json" else None
    for cam in cams:
        rec = records.get(cam)
        if not isinstance(rec, dict) or rec.get("offset_s") is None or rec.get("synchronized") is False:
            why = (f"absent from the sync result ({source})" if not isinstance(rec, dict)
                   else f"not synchronized ({source}){': ' + rec['reason'] if rec.get('reason') else ''}")
            yield make_finding("SYNC_OFFSET_UNRESOLVED", f"clock offset {why}", camera=cam, file=where)
            continue
        conf = rec.get("confidence")
        drift = rec.get("drift_ppm")
        ctx.note(cam, sync_offset_s=rec.get("offset_s"), sync_confidence=conf, sync_method=rec.get("method"),
                 sync_source=source)
        if conf is not None and float(conf) < min_conf:
            yield make_finding("SYNC_CONFIDENCE_LOW", f"sync confidence {float(conf):.2f}, expected >= {min_conf:g}",
                               camera=cam, file=where, measured=float(conf), expected=min_conf)
        if drift is not None and abs(float(drift)) > max_drift:
            yield make_finding("SYNC_DRIFT_HIGH", f"clock drift {float(drift):.0f} ppm, expected |drift| <= "
                               f"{max_drift:g} ppm", camera=cam, file=where, measured=float(drift),
                               expected=max_drift)
