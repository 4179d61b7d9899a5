"""Files and container: which videos the recording holds, whether each opens and probes, and the
session notes (``session.json``, schema in docs/formats.md)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterator

from caltennis_data.errors import MissingDependencyError, ProbeError
from caltennis_data.protocol.checks import register
from caltennis_data.protocol.context import CheckContext, VideoEntry, optional_module
from caltennis_data.protocol.findings import Finding, make_finding

__all__ = ["discover_videos", "SESSION_NOTES_TYPE"]

SESSION_NOTES_TYPE = "caltennis.session_notes"
#: Extensions that look like video but are not protocol files (reported, not checked).
_OTHER_VIDEO_EXTENSIONS = {".avi", ".mkv", ".m4v", ".3gp", ".webm", ".mts", ".m2ts", ".hevc", ".h264", ".mpg"}
#: ISO base media (MP4/QuickTime) top-level box types a file may start with.
_ISO_BOXES = {b"ftyp", b"moov", b"mdat", b"wide", b"free", b"skip", b"pnot", b"uuid"}
#: Keys the dataset card needs from session.json, and their JSON kinds.
_NOTES_FIELDS: dict[str, type | tuple[type, ...]] = {
    "session_id": str, "date": str, "location": str, "layout": (str, int), "cameras": list, "consent": bool,
}
_NOTES_OPTIONAL: dict[str, type | tuple[type, ...]] = {
    "surface": str, "players": list, "activity": str, "notes": str, "schema_version": int, "type": str,
}


def discover_videos(recording: Path, extensions: list[str]) -> tuple[dict[str, list[Path]], list[Path]]:
    """Video files of a recording by camera id (file stem), and stray video-like files.

    Returns:
        ``(by_camera, others)``: ``by_camera[camera_id]`` lists every path with that stem and a
        protocol extension (sorted; more than one is a duplicate), ``others`` the video-like files
        with another extension. Hidden files (``.name``, e.g. our own temporary files) are skipped.
    """
    exts = {e.lower() for e in extensions}
    by_camera: dict[str, list[Path]] = {}
    others = []
    for p in sorted(recording.iterdir()):
        if p.name.startswith("."):
            continue
        suffix = p.suffix.lower()
        if suffix in exts:
            by_camera.setdefault(p.stem, []).append(p)
        elif suffix in _OTHER_VIDEO_EXTENSIONS and p.is_file():
            others.append(p)
    return by_camera, others


def _unreadable_reason(path: Path) -> str | None:
    """Why ``path`` cannot be read as a file, or None. Opens it for real (permission bits lie to root)."""
    if path.is_symlink() and not path.exists():
        return f"a broken symbolic link (to {os.readlink(path)!r})"
    if path.is_dir():
        return "a folder, not a file"
    if not path.is_file():
        return "not a regular file"
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        return f"cannot be opened ({exc.strerror or exc})"
    return None


def _looks_like_iso_media(path: Path) -> bool:
    with open(path, "rb") as fh:
        head = fh.read(12)
    return len(head) >= 8 and head[4:8] in _ISO_BOXES


def _probe_function():
    """:func:`caltennis_data.media.probe_video`; without it nothing can be checked (exit 3)."""
    for module in ("caltennis_data.media", "caltennis_data.media.probe"):
        fn, why = optional_module(module, "probe_video")
        if fn is not None:
            return fn
    raise MissingDependencyError(f"the checker needs caltennis_data.media.probe_video to read videos: {why}")


@register("files")
def check_videos(ctx: CheckContext) -> Iterator[Finding]:
    """Discover the camera videos; each must be a readable, non-empty MP4/QuickTime file that probes."""
    exts = list(ctx.section("recording").get("video_extensions", [".mov", ".mp4"]))
    by_camera, others = discover_videos(ctx.recording, exts)
    for p in others:
        yield make_finding("FILE_UNEXPECTED", f"{p.name}: extension {p.suffix!r} is not one of {exts}; not checked",
                           file=p.name, measured=p.suffix, expected=exts)
    if not by_camera:
        yield make_finding("RECORDING_EMPTY", f"{ctx.recording}: no video files ({', '.join(exts)}) found",
                           measured=0, expected=">= 2 videos")
        return
    probe_video = _probe_function()
    for camera, paths in sorted(by_camera.items()):
        if len(paths) > 1:
            yield make_finding("CAMERA_DUPLICATE", f"camera {camera} has {len(paths)} videos: "
                               f"{', '.join(p.name for p in paths)}; expected one", camera=camera,
                               file=paths[1].name, measured=[p.name for p in paths], expected=1)
        path = paths[0]
        entry = VideoEntry(camera=camera, path=path, rel=path.name)
        ctx.videos[camera] = entry
        ctx.note(camera, file=path.name)
        reason = _unreadable_reason(path)
        if reason is not None:
            entry.ok = False
            yield make_finding("FILE_UNREADABLE", f"{path.name} is {reason}", camera=camera, file=path.name)
            continue
        if path.stat().st_size == 0:
            entry.ok = False
            yield make_finding("FILE_EMPTY", f"{path.name} has 0 bytes", camera=camera, file=path.name,
                               measured=0, expected="> 0 bytes")
            continue
        ctx.note(camera, size_bytes=path.stat().st_size)
        if not _looks_like_iso_media(path):
            entry.ok = False
            yield make_finding("FILE_NOT_VIDEO", f"{path.name} does not start like an MP4/QuickTime file "
                               "(no ftyp/moov/mdat box)", camera=camera, file=path.name)
            continue
        try:
            entry.probe = probe_video(path)
        except ProbeError as exc:
            entry.ok = False
            yield make_finding("FILE_CORRUPT", f"{path.name} cannot be probed: {exc}", camera=camera, file=path.name)


@register("files")
def check_session_notes(ctx: CheckContext) -> Iterator[Finding]:
    """session.json exists, is a caltennis.session_notes object, and has the fields the dataset needs."""
    name = str(ctx.section("recording").get("session_notes", "session.json"))
    path = ctx.recording / name
    if not path.exists():
        yield make_finding("SESSION_NOTES_MISSING", f"{name} not found in the recording", file=name)
        return
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        yield make_finding("SESSION_NOTES_INVALID", f"{name} cannot be read as JSON: {exc}", file=name)
        return
    if not isinstance(data, dict):
        yield make_finding("SESSION_NOTES_INVALID", f"{name} must hold a JSON object, got {type(data).__name__}",
                           file=name)
        return
    problems = []
    if data.get("type", SESSION_NOTES_TYPE) != SESSION_NOTES_TYPE:
        problems.append(f"type is {data.get('type')!r}, expected {SESSION_NOTES_TYPE!r}")
    if data.get("schema_version", 1) != 1:
        problems.append(f"schema_version is {data.get('schema_version')!r}, this caltennis-data reads 1")
    for key, kinds in {**_NOTES_FIELDS, **_NOTES_OPTIONAL}.items():
        if key in data and data[key] is not None and not isinstance(data[key], kinds):
            want = kinds.__name__ if isinstance(kinds, type) else "/".join(k.__name__ for k in kinds)
            problems.append(f"{key!r} must be {want}, got {type(data[key]).__name__}")
    if isinstance(data.get("cameras"), list) and not all(isinstance(c, str) for c in data["cameras"]):
        problems.append("'cameras' must be a list of camera id strings")
    if problems:
        yield make_finding("SESSION_NOTES_INVALID", f"{name}: " + "; ".join(problems), file=name)
        return
    ctx.session_notes = data
    missing = [k for k in _NOTES_FIELDS if data.get(k) in (None, "")]
    if missing:
        yield make_finding("SESSION_NOTES_INCOMPLETE", f"{name} lacks {missing}", file=name,
                           measured=sorted(set(_NOTES_FIELDS) - set(missing)), expected=list(_NOTES_FIELDS))
