"""One recording folder as a contributor delivers it (layout in ``docs/formats.md``).

The one place that knows what a recording folder holds::

    RECORDING/
      <camera_id>.mov            one video per camera, named by camera id (any of VIDEO_SUFFIXES)
      session.json               the session notes (caltennis.session_notes)
      calib/<camera_id>.json     calibration (``caltennis calibrate``)
      sync.json                  the clock of every camera (``caltennis sync``)
      anonymized/<camera_id>.mov the anonymized video and its ``.verify.json`` (``caltennis deface``)

Every tool finds videos with :func:`discover_videos` (one extension list, case-insensitive, hidden
files skipped), reads ``session.json`` with :func:`read_session_notes` (one parser, one schema
check) and builds paths through :class:`Recording`, so a ``.m4v`` recording that syncs also
calibrates and packs.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from caltennis_data._json import read_json_object
from caltennis_data.errors import FormatError, UsageError
from caltennis_data.units import Pathlike

__all__ = [
    "VIDEO_SUFFIXES",
    "SESSION_NOTES",
    "SESSION_NOTES_TYPE",
    "CALIB_DIR",
    "SYNC_FILE",
    "ANONYMIZED_DIR",
    "NOTES_REQUIRED",
    "SessionNotes",
    "DeclaredPlacement",
    "CAMERA_PLACEMENTS",
    "Recording",
    "discover_videos",
    "is_video_file",
    "read_session_notes",
    "open_recording",
]

log = logging.getLogger(__name__)

#: Container suffixes treated as camera videos (compared in lower case).
VIDEO_SUFFIXES = (".mov", ".mp4", ".m4v", ".mkv")
#: The session notes; a folder holding it is a recording folder.
SESSION_NOTES = "session.json"
SESSION_NOTES_TYPE = "caltennis.session_notes"
CALIB_DIR = "calib"
SYNC_FILE = "sync.json"
ANONYMIZED_DIR = "anonymized"

#: Keys the dataset card needs from session.json, and their JSON kinds.
NOTES_REQUIRED: dict[str, type | tuple[type, ...]] = {
    "session_id": str,
    "date": str,
    "location": str,
    "layout": (str, int),
    "cameras": list,
    "consent": bool,
}
_NOTES_OPTIONAL: dict[str, type | tuple[type, ...]] = {
    "surface": str,
    "players": list,
    "activity": str,
    "notes": str,
    "schema_version": int,
    "type": str,
    "split": str,
    "camera_placements": dict,
}

#: The ``session.json`` field where a contributor says roughly where each camera stood (it settles
#: the court's end-for-end symmetry for camera ids outside the protocol, docs/calibration.md).
CAMERA_PLACEMENTS = "camera_placements"
#: Bounds of a declared position, metres in the court frame (a court with run-off is ~37 x 18 m).
PLACEMENT_MAX_XY_M = 100.0
PLACEMENT_MAX_Z_M = 50.0


@dataclass(frozen=True)
class DeclaredPlacement:
    """Where the contributor says a camera stood (one entry of ``camera_placements``).

    Exactly one of:
        position_m: (x, y) in metres, the court frame (X along the net to the right seen from the
            near baseline, Y towards the far baseline); approximate, a few metres are fine.
        protocol_camera: A protocol camera id whose placement the camera took (``"W_01"``).
    """

    camera_id: str
    position_m: tuple[float, float] | None = None
    protocol_camera: str | None = None


def _placements(value: Any, cams: list) -> tuple[dict[str, DeclaredPlacement], list[str]]:
    """Parse ``camera_placements``: (camera id -> placement, problems)."""
    out: dict[str, DeclaredPlacement] = {}
    problems: list[str] = []
    for cid, entry in value.items():
        where = f"{CAMERA_PLACEMENTS}[{cid!r}]"
        if isinstance(cams, list) and cams and cid not in cams:
            problems.append(f"{where}: {cid!r} is not in 'cameras' {cams}")
            continue
        if not isinstance(entry, dict) or len(entry) != 1 or not set(entry) <= {"position_m", "protocol_camera"}:
            problems.append(f'{where} must be {{"position_m": [x, y]}} or {{"protocol_camera": "W_01"}}, got {entry!r}')
            continue
        if "protocol_camera" in entry:
            name = entry["protocol_camera"]
            if not isinstance(name, str) or not name:
                problems.append(f"{where}.protocol_camera must be a camera id string, got {name!r}")
                continue
            out[cid] = DeclaredPlacement(cid, protocol_camera=name)
            continue
        pos = entry["position_m"]
        ok = isinstance(pos, list) and len(pos) in (2, 3)
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pos)
        if not ok:
            problems.append(f"{where}.position_m must be [x, y] (or [x, y, z]) in metres, got {pos!r}")
            continue
        if max(abs(pos[0]), abs(pos[1])) > PLACEMENT_MAX_XY_M or (
            len(pos) == 3 and not 0 <= pos[2] <= PLACEMENT_MAX_Z_M
        ):
            problems.append(
                f"{where}.position_m {pos} is off the court: |x|, |y| <= {PLACEMENT_MAX_XY_M:g} m"
                f" and 0 <= z <= {PLACEMENT_MAX_Z_M:g} m"
            )
            continue
        out[cid] = DeclaredPlacement(cid, position_m=(float(pos[0]), float(pos[1])))
    return out, problems


def is_video_file(path: Path) -> bool:
    """Whether ``path`` names a camera video: one of :data:`VIDEO_SUFFIXES`, not hidden (``.name``).

    The name decides, not the content: a broken link or a folder named ``W_01.mov`` is found, so
    the tool that opens it fails loudly instead of running without that camera.
    """
    return path.suffix.lower() in VIDEO_SUFFIXES and not path.name.startswith(".")


def discover_videos(folder: Pathlike) -> dict[str, list[Path]]:
    """Camera id (file stem) -> every video with that stem in ``folder`` (sorted; two is a duplicate)."""
    by_camera: dict[str, list[Path]] = {}
    for p in sorted(Path(folder).iterdir()):
        if is_video_file(p):
            by_camera.setdefault(p.stem, []).append(p)
    return by_camera


@dataclass(frozen=True)
class SessionNotes:
    """The parsed ``session.json``.

    Attributes:
        path: The file read.
        data: Its JSON object, as written.
        session_id: ``session_id`` (None when absent).
        cameras: ``cameras`` (empty when absent).
        split: ``split`` (None when absent).
        placements: ``camera_placements``: camera id -> :class:`DeclaredPlacement` (empty when absent).
        missing: Required keys (:data:`NOTES_REQUIRED`) that are absent or empty.
    """

    path: Path
    data: Mapping[str, Any]
    session_id: str | None
    cameras: tuple[str, ...]
    split: str | None
    missing: tuple[str, ...]
    placements: Mapping[str, DeclaredPlacement] = field(default_factory=dict)

    def get(self, key: str, default: Any = None) -> Any:
        return self.data.get(key, default)


def _kind_name(kinds: type | tuple[type, ...]) -> str:
    return kinds.__name__ if isinstance(kinds, type) else "/".join(k.__name__ for k in kinds)


def read_session_notes(path: Pathlike) -> SessionNotes:
    """Parse and check ``session.json`` against its schema (docs/formats.md).

    Raises:
        UsageError: The file may not be read (permission denied).
        FormatError: The file is missing or unreadable, not a JSON object, has another ``type`` or
            ``schema_version``, a field of the wrong kind, repeated camera ids, or a
            ``camera_placements`` entry that is malformed, off the court or for a camera not in
            ``cameras`` (every problem is named). Absent required fields are not an error: see ``missing``.
    """
    p = Path(path)
    data = read_json_object(p, "session notes", error=FormatError)
    problems = []
    if data.get("type", SESSION_NOTES_TYPE) != SESSION_NOTES_TYPE:
        problems.append(f"type is {data.get('type')!r}, expected {SESSION_NOTES_TYPE!r}")
    if data.get("schema_version", 1) != 1:
        problems.append(f"schema_version is {data.get('schema_version')!r}, this caltennis-data reads 1")
    for key, kinds in {**NOTES_REQUIRED, **_NOTES_OPTIONAL}.items():
        if key in data and data[key] is not None and not isinstance(data[key], kinds):
            problems.append(f"{key!r} must be {_kind_name(kinds)}, got {type(data[key]).__name__}")
    cams = data.get("cameras") or []
    if isinstance(cams, list):
        if not all(isinstance(c, str) for c in cams):
            problems.append("'cameras' must be a list of camera id strings")
        elif len(set(cams)) != len(cams):
            problems.append(f"duplicate camera ids in 'cameras' {cams}")
    placements: dict[str, DeclaredPlacement] = {}
    if isinstance(data.get(CAMERA_PLACEMENTS), dict):
        placements, wrong = _placements(data[CAMERA_PLACEMENTS], cams)
        problems += wrong
    if problems:
        raise FormatError(f"{p}: " + "; ".join(problems) + " (fix it against the schema in docs/formats.md)")
    missing = tuple(k for k in NOTES_REQUIRED if data.get(k) in (None, ""))
    return SessionNotes(
        path=p,
        data=data,
        session_id=data.get("session_id") or None,
        cameras=tuple(cams),
        split=data.get("split"),
        missing=missing,
        placements=placements,
    )


@dataclass(frozen=True)
class Recording:
    """A recording folder: its videos, its notes and the paths of what the tools write into it.

    Attributes:
        folder: The recording folder.
        found: Camera id -> every video with that stem (see :func:`discover_videos`).
        notes: The session notes, or None without ``session.json``.
    """

    folder: Path
    found: Mapping[str, tuple[Path, ...]]
    notes: SessionNotes | None = None

    @property
    def videos(self) -> dict[str, Path]:
        """Camera id -> its video (the first by name when a camera has two), for every video found."""
        return {c: paths[0] for c, paths in self.found.items()}

    @property
    def session_id(self) -> str:
        """``session_id`` of the notes, else the folder name."""
        return (self.notes.session_id if self.notes is not None else None) or self.folder.name

    @property
    def camera_ids(self) -> tuple[str, ...]:
        """The cameras of ``session.json`` when it lists them, else every camera with a video."""
        if self.notes is not None and self.notes.cameras:
            return self.notes.cameras
        return tuple(sorted(self.found))

    @property
    def listed_videos(self) -> dict[str, Path]:
        """Camera id -> video for :attr:`camera_ids` that have one (in that order)."""
        videos = self.videos
        return {c: videos[c] for c in self.camera_ids if c in videos}

    @property
    def cameras_without_video(self) -> tuple[str, ...]:
        return tuple(c for c in self.camera_ids if c not in self.found)

    @property
    def notes_path(self) -> Path:
        return self.folder / SESSION_NOTES

    @property
    def calib_dir(self) -> Path:
        return self.folder / CALIB_DIR

    def calib_file(self, camera: str) -> Path:
        return self.calib_dir / f"{camera}.json"

    @property
    def sync_file(self) -> Path:
        return self.folder / SYNC_FILE

    @property
    def anonymized_dir(self) -> Path:
        return self.folder / ANONYMIZED_DIR

    def anonymized_video(self, camera: str) -> Path | None:
        """``anonymized/<camera>.<ext>``: the original's suffix first, then :data:`VIDEO_SUFFIXES`."""
        folder = self.anonymized_dir
        if not folder.is_dir():
            return None
        found = discover_videos(folder).get(camera, [])
        original = self.found.get(camera)
        if original:
            same = [p for p in found if p.suffix.lower() == original[0].suffix.lower()]
            found = same + [p for p in found if p not in same]
        return found[0] if found else None


def open_recording(folder: Pathlike, *, notes: str = "strict") -> Recording:
    """Discover the videos of ``folder`` and parse its ``session.json`` when present.

    Args:
        folder: The recording folder.
        notes: ``"strict"``: an invalid ``session.json`` raises; ``"lenient"``: it is logged as a
            warning and the recording is read as if it had none; ``"skip"``: it is not read.

    Raises:
        UsageError: ``folder`` is not a directory, or ``notes`` is not one of the three.
        FormatError: ``session.json`` is present but invalid (``notes="strict"``, see
            :func:`read_session_notes`).
    """
    if notes not in ("strict", "lenient", "skip"):
        raise UsageError(f"notes must be 'strict', 'lenient' or 'skip', got {notes!r}")
    root = Path(folder)
    if not root.is_dir():
        raise UsageError(f"{root}: not a recording folder (no such directory)")
    parsed = None
    if notes != "skip" and (root / SESSION_NOTES).is_file():
        try:
            parsed = read_session_notes(root / SESSION_NOTES)
        except FormatError as exc:
            if notes == "strict":
                raise
            log.warning("%s; read as a recording without session notes", exc)
    found = {c: tuple(paths) for c, paths in discover_videos(root).items()}
    return Recording(folder=root, found=found, notes=parsed)
