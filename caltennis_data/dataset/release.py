"""The public release's layout: read it into a recording folder, write it from a packed root.

The layout a third-party consumer of the released data reads (``docs/release.md``)::

    DIR/calib_json/<camera>.json    {"K": 3x3, "R_w2c": 3x3, "t_w2c": 3}  OpenCV pinhole, world->camera,
                                    no distortion key (the consumer assumes none)
    DIR/videos/<camera>.mp4         one video per camera (W_01, W_02, E_03, E_04, X1, X2)

:func:`import_release` turns such a folder into a recording folder (``docs/formats.md``) that
every ``caltennis`` command reads: ``<camera>.mp4``, ``calib/<camera>.json`` (the project's
calibration JSON, in the court frame), ``session.json`` and ``import.json`` (what was done).

* **Macro-block pads.** A video whose height is a multiple of 16 just above the calibrated height
  (1088 for 1080) carries a pad at the bottom; the consumer crops frames to ``[:1080]``. The
  importer writes a **cropped copy** (lossless, same PTS; :func:`caltennis_data.media.remux.crop_bottom_rows`)
  and records the crop in ``import.json``; the recording references the copy, so every reader
  sees 1080-row frames and needs no crop of its own. Removing bottom rows leaves K unchanged
  (pixel rows keep their coordinates). Before cropping, the pad rows must be flat (a repeat of the
  last picture row, or one colour) in sampled frames: rows with picture content mean the video
  was *resized* to 1088 (imageio's ``macro_block_size``), where a crop would not match K, and the
  import stops.
* **World frame.** Release cameras map the world into the camera. Which world is not stated
  anywhere we could read: ``world="court"`` takes it as this package's court frame
  (:mod:`caltennis_data.geometry.court`), ``world="corner"`` as a frame with its origin at a
  doubles corner, x along the court, y across it, z up (what the consumer's court box
  ``x in (-4, 28), y in (-4, 16)`` suggests). ``world="auto"`` projects the court lines with each
  candidate into each camera's median frame and keeps the one whose every long line is found
  (:func:`caltennis_data.calibration.verify.verify_labelling`); none or both -> an error.
  A folder written by :func:`export_easymocap` says it is in the court frame
  (``caltennis_export.json``), and carries the session notes and ``sync.json`` for a round trip.

The originals are only read. Every number read is bounded; errors name the file.
"""

from __future__ import annotations

import datetime as _dt
import os
import shutil
import uuid
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from caltennis_data import _version
from caltennis_data._json import read_json_object
from caltennis_data._paths import VIDEO_SUFFIXES, refuse_output_on_inputs
from caltennis_data.dataset import layout
from caltennis_data.errors import FormatError, UsageError
from caltennis_data.geometry import COURT, ITF, Camera, save_camera
from caltennis_data.units import Pathlike

__all__ = [
    "RELEASE_CAMERAS",
    "CALIB_DIR",
    "VIDEOS_DIR",
    "EXPORT_RECORD",
    "PADDED_HEIGHTS",
    "WORLD_FRAMES",
    "ImportResult",
    "import_release",
    "export_easymocap",
    "release_camera",
    "corner_to_court",
]

#: Camera ids of the public release (4-camera doubles and 2-camera sessions).
RELEASE_CAMERAS = ("W_01", "W_02", "E_03", "E_04", "X1", "X2")
CALIB_DIR, VIDEOS_DIR = "calib_json", "videos"
#: Written by :func:`export_easymocap` beside ``calib_json/``; the consumer ignores it.
EXPORT_RECORD = "caltennis_export.json"
EXPORT_TYPE = "caltennis.release_export"
IMPORT_TYPE = "caltennis.release_import"
#: Stored height -> calibrated height for the macro-block pads recognized without ``image_height``.
PADDED_HEIGHTS: Mapping[int, int] = {1088: 1080}
MACROBLOCK_ROWS = 16
WORLD_FRAMES = ("auto", "court", "corner")
#: Largest calibration JSON read, bytes; largest |t_w2c| and focal length accepted.
CALIB_JSON_MAX_BYTES = 1 << 20
T_MAX_M = 1000.0
FOCAL_MAX_PX = 100_000.0
#: A pad row may differ from the last picture row (or its own mean) by this much on average, grey levels.
PAD_FLAT_LEVELS = 3.0
PAD_SAMPLE_FRAMES = 5
#: A world frame passes in a camera when at least this many long court lines are in view and all are
#: found. Fewer can be matched by chance (3 lines projected onto the net tape pass the per-line check).
MIN_LINES_IN_VIEW = 4


@dataclass(frozen=True)
class ImportResult:
    """What :func:`import_release` wrote: the recording, its cameras, crops and world frame."""

    recording: Path
    session_id: str
    cameras: tuple[str, ...]
    crops: dict[str, int] = field(default_factory=dict)
    world: str = "court"
    world_check: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "caltennis.import_result",
            "recording": str(self.recording),
            "session_id": self.session_id,
            "cameras": list(self.cameras),
            "rows_cropped": dict(self.crops),
            "world": self.world,
            "world_check": self.world_check,
        }


# -- world frames ------------------------------------------------------------------------------
def corner_to_court() -> tuple[np.ndarray, np.ndarray]:
    """``(M, c)`` with ``x_corner = M @ x_court + c``: origin at the near-right doubles corner (outer
    line edges, ITF), x along the court to the far baseline (+Y), y across it to the left
    sideline (-X), z up; right-handed."""
    M = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    c = np.array([ITF["length"] / 2, ITF["doubles_width"] / 2, 0.0])
    return M, c


def _in_court_frame(R: np.ndarray, t: np.ndarray, world: str) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera rotation and translation of a ``world``-frame camera, in the court frame."""
    if world == "court":
        return R, t
    M, c = corner_to_court()  # x_cam = R (M x_court + c) + t
    return R @ M, R @ c + t


# -- reading the release -----------------------------------------------------------------------
def _bounded_matrix(data: Mapping[str, Any], key: str, shape: tuple[int, ...], path: Path) -> np.ndarray:
    if key not in data:
        raise FormatError(f"{path}: no {key!r}; a release calibration needs K (3x3), R_w2c (3x3), t_w2c (3)")
    try:
        arr = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"{path}: {key} is not a list of numbers") from None
    if arr.size == int(np.prod(shape)) and arr.shape != shape:
        arr = arr.reshape(shape)  # t_w2c as [[tx], [ty], [tz]]
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise FormatError(f"{path}: {key} must be finite numbers of shape {shape}, got shape {arr.shape}")
    return arr


def release_camera(path: Pathlike, camera_id: str, width: int, height: int, *, world: str = "court") -> Camera:
    """The camera of one ``calib_json/<camera>.json`` for a ``width`` x ``height`` image, in the court
    frame (``world`` says which frame the file is in: ``"court"`` or ``"corner"``).

    Raises:
        FormatError: Missing keys, numbers out of bounds (focal length, principal point outside the
            image, skew, a non-rotation, |t| > 1 km), naming the file.
    """
    path = Path(path)
    if path.is_file() and path.stat().st_size > CALIB_JSON_MAX_BYTES:
        raise FormatError(
            f"{path}: {path.stat().st_size} bytes; a release calibration is under "
            f"{CALIB_JSON_MAX_BYTES} bytes (wrong file?)"
        )
    data = read_json_object(path, "release calibration", error=FormatError)
    K = _bounded_matrix(data, "K", (3, 3), path)
    R = _bounded_matrix(data, "R_w2c", (3, 3), path)
    t = _bounded_matrix(data, "t_w2c", (3,), path)
    dist: tuple[float, ...] = ()
    if data.get("dist") is not None:  # OpenCV (k1, k2, p1, p2[, k3...]), flat or as the consumer's 1x5 zeros
        d = _bounded_matrix(data, "dist", (int(np.size(data["dist"])),), path)
        if len(d) not in (4, 5, 8):
            raise FormatError(f"{path}: dist must have 4, 5 or 8 OpenCV coefficients, got {len(d)}")
        dist = tuple(float(x) for x in d) if np.any(d) else ()
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    problems = []
    if not (0 < fx <= FOCAL_MAX_PX and 0 < fy <= FOCAL_MAX_PX):
        problems.append(f"focal lengths fx={fx:g}, fy={fy:g} px must be within (0, {FOCAL_MAX_PX:g}]")
    if not (0 <= cx <= width and 0 <= cy <= height):
        problems.append(f"principal point ({cx:g}, {cy:g}) px lies outside the {width}x{height} image")
    if abs(K[0, 1]) > 1e-6 * fx or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        problems.append(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) <= 0:
        problems.append("R_w2c is not a rotation (orthonormal, det +1)")
    if np.abs(t).max() > T_MAX_M:
        problems.append(f"|t_w2c| component {np.abs(t).max():g} m exceeds {T_MAX_M:g} m")
    if problems:
        raise FormatError(f"{path}: " + "; ".join(problems))
    R, t = _in_court_frame(R, t, world)
    try:
        return Camera(K=K, R_w2c=R, t_w2c=t, width=width, height=height, dist=dist, camera_id=camera_id)
    except ValueError as exc:
        raise FormatError(f"{path}: {exc}") from exc


def _release_cameras(release: Path) -> list[str]:
    calib_dir, videos_dir = release / CALIB_DIR, release / VIDEOS_DIR
    for d in (calib_dir, videos_dir):
        if not d.is_dir():
            raise FormatError(
                f"{release}: no {d.name}/ folder; a release folder holds {CALIB_DIR}/<camera>.json "
                f"and {VIDEOS_DIR}/<camera>.mp4"
            )
    calibs = sorted(p.stem for p in calib_dir.glob("*.json"))
    videos = sorted(p.stem for p in videos_dir.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES)
    if not calibs:
        raise FormatError(f"{calib_dir}: no <camera>.json")
    for cam in sorted(set(calibs) ^ set(videos)):
        have, lack = (
            (calib_dir / f"{cam}.json", videos_dir / f"{cam}.mp4")
            if cam in calibs
            else (videos_dir / f"{cam}.mp4", calib_dir / f"{cam}.json")
        )
        raise FormatError(f"{have} has no partner {lack}: every camera needs both")
    order = {c: i for i, c in enumerate(RELEASE_CAMERAS)}
    cams = sorted(calibs, key=lambda c: (order.get(c, len(order)), c))
    for cam in cams:
        layout.check_id(cam, f"{calib_dir / (cam + '.json')} camera id")
    return cams


def _release_video(release: Path, cam: str) -> Path:
    for p in sorted((release / VIDEOS_DIR).iterdir()):
        if p.stem == cam and p.suffix.lower() in VIDEO_SUFFIXES:
            return p
    raise FormatError(f"{release / VIDEOS_DIR / (cam + '.mp4')}: not found")  # pragma: no cover - checked before


def _pad_rows(video: Path, width: int, height: int, image_height: int | None) -> int:
    """Rows of macro-block pad at the bottom of a ``width`` x ``height`` video (0 when none)."""
    target = image_height if image_height is not None else PADDED_HEIGHTS.get(height, height)
    if target == height:
        return 0
    pad = height - target
    if not (0 < pad < MACROBLOCK_ROWS and height % MACROBLOCK_ROWS == 0 and target % 2 == 0):
        raise FormatError(
            f"{video}: {width}x{height} is not a {target}-row picture padded to a multiple of "
            f"{MACROBLOCK_ROWS} rows; give the calibrated height (--image-height) or fix the video"
        )
    return pad


def _check_flat_pad(video: Path, keep: int) -> dict[str, float]:
    """Refuse a 'pad' whose rows carry picture content; returns the measured flatness."""
    from caltennis_data.calibration.background import read_spread_frames

    frames, _ = read_spread_frames(video, PAD_SAMPLE_FRAMES)
    worst = 0.0
    for f in frames:
        grey = f.astype(np.float64).mean(axis=2)
        pad, last = grey[keep:], grey[keep - 1]
        repeat = float(np.abs(pad - last).mean(axis=1).max())
        flat = float(np.abs(pad - pad.mean()).mean())
        worst = max(worst, min(repeat, flat))
    if worst > PAD_FLAT_LEVELS:
        raise FormatError(
            f"{video}: rows {keep}..{keep + len(grey) - keep - 1} carry picture content (they differ "
            f"from the last picture row by {worst:.1f} grey levels on average): this looks like a "
            f"video resized to {len(grey)} rows, not padded; cropping it would not match K. Re-export "
            f"the video at {keep} rows"
        )
    return {"pad_rows_mean_abs_levels": round(worst, 3), "frames_checked": len(frames)}


def _check_world(cameras: Mapping[str, Mapping[str, Camera]], videos: Mapping[str, Path]) -> tuple[str, str]:
    """The world frame whose court lines every camera sees (``world="auto"``)."""
    from caltennis_data.calibration.lines import detect_lines
    from caltennis_data.calibration.verify import verify_labelling
    from caltennis_data.calibration.view import read_view

    images = {cam: read_view(path)[0] for cam, path in videos.items()}
    evidence = {cam: detect_lines(img) for cam, img in images.items()}
    passed, why = [], {}
    for world, cams in cameras.items():
        missing = {}
        for cam, camera in cams.items():
            ver = verify_labelling(camera, evidence[cam], COURT, image=images[cam])
            if not ver.ok or ver.n_checked < MIN_LINES_IN_VIEW:
                missing[cam] = list(ver.missing) or [
                    f"only {ver.n_checked} long court lines in view (needs {MIN_LINES_IN_VIEW})"
                ]
        if missing:
            why[world] = "; ".join(f"{c}: {', '.join(m)}" for c, m in missing.items())
        else:
            passed.append(world)
    if len(passed) != 1:
        detail = " | ".join(f"{w}: {why[w]}" if w in why else f"{w}: all lines found" for w in cameras)
        raise FormatError(
            f"cannot tell the release's world frame from the court lines ({detail}); "
            "look at the frames and pass --world court or --world corner"
        )
    return passed[0], f"court lines found in every camera with world={passed[0]}; not with " + ", ".join(
        f"{w} ({why[w]})" for w in why
    )


def import_release(
    release_dir: Pathlike,
    out_recording: Pathlike,
    *,
    session_id: str | None = None,
    world: str = "auto",
    image_height: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> ImportResult:
    """Read a release folder (``calib_json/``, ``videos/``) into a new recording folder.

    Args:
        release_dir: The release folder (only read).
        out_recording: The recording folder to create (must not exist, or be empty).
        session_id: Its session id (default: the export record's, else the folder name).
        world: The frame of the release's extrinsics, one of :data:`WORLD_FRAMES`; a folder with
            an export record is in the court frame whatever is given.
        image_height: The calibrated image height, when a pad is not one of :data:`PADDED_HEIGHTS`.
        progress: Called with a short message per step.

    Raises:
        FormatError: A missing or invalid file (named), a video that is neither the calibrated
            size nor a flat macro-block pad of it, a world frame that cannot be told.
        UsageError: ``out_recording`` exists and is not empty, or lies on the release.
    """
    release, out = Path(release_dir), Path(out_recording)
    say = progress or (lambda msg: None)
    if world not in WORLD_FRAMES:
        raise UsageError(f"world must be one of {WORLD_FRAMES}, got {world!r}")
    if not release.is_dir():
        raise UsageError(f"release folder {release} not found")
    refuse_output_on_inputs(out, [release], what="OUT_RECORDING")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"{out} exists and is not an empty folder; import into a new folder")
    cams = _release_cameras(release)
    record_path = release / EXPORT_RECORD
    record = read_json_object(record_path, "export record", error=FormatError) if record_path.is_file() else None
    if record is not None and record.get("type") != EXPORT_TYPE:
        raise FormatError(f"{record_path}: 'type' is {record.get('type')!r}, expected {EXPORT_TYPE!r}")
    notes = dict(record.get("session_notes") or {}) if record else {}
    sid = session_id or notes.get("session_id") or release.name
    layout.check_id(sid, "session id (pass --session-id)")

    # everything is read and checked before anything is written
    sources, sizes, pads = _probe_release_videos(release, cams, image_height)
    frames = (
        ("court",)
        if record is not None or world == "court"
        else ("corner",)
        if world == "corner"
        else ("court", "corner")
    )
    candidates = {
        w: {cam: release_camera(release / CALIB_DIR / f"{cam}.json", cam, *sizes[cam], world=w) for cam in cams}
        for w in frames
    }
    pad_checks = {cam: _check_flat_pad(sources[cam], sizes[cam][1]) for cam in cams if pads[cam]}

    stage = out.parent / f".{out.name}.importing-{os.getpid()}-{uuid.uuid4().hex[:6]}"
    stage.mkdir(parents=True)
    try:
        provenance, videos = {}, {}
        for cam in cams:
            videos[cam] = stage / f"{cam}.mp4"
            provenance[cam] = _copy_release_video(
                cam, sources[cam], videos[cam], sizes[cam], pads[cam], pad_checks.get(cam), say
            )
        crops = {cam: pads[cam] for cam in cams if pads[cam]}
        if record is not None:
            chosen, check = "court", f"{EXPORT_RECORD}: written by caltennis export in the court frame"
        elif len(frames) == 1:
            chosen, check = frames[0], "given (--world); not checked"
        else:
            say("checking the world frame against the court lines")
            chosen, check = _check_world(candidates, videos)
        for cam, camera in candidates[chosen].items():
            save_camera(camera, stage / "calib" / f"{cam}.json")
        layout.write_json_atomic(stage / "session.json", _imported_notes(notes, sid, cams, release))
        if record is not None and record.get("sync"):
            from caltennis_data.sync.result import SyncResult  # the one sync.json parser, with its bounds

            SyncResult.from_dict(record["sync"], source=f"{record_path} 'sync'")  # FormatError naming it
            layout.write_json_atomic(stage / "sync.json", record["sync"])
        layout.write_json_atomic(
            stage / "import.json",
            {
                "type": IMPORT_TYPE,
                "caltennis_data_version": _version.__version__,
                "imported_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "release": str(release.resolve()),
                "world": chosen,
                "world_check": check,
                "cameras": provenance,
            },
        )
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.exists():
            out.rmdir()  # empty (checked above)
        os.replace(stage, out)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
    say(f"imported {len(cams)} cameras into {out}" + (f" (cropped: {crops})" if crops else ""))
    return ImportResult(out, sid, tuple(cams), crops, chosen, check)


def _probe_release_videos(
    release: Path, cams: Sequence[str], image_height: int | None
) -> tuple[dict[str, Path], dict[str, tuple[int, int]], dict[str, int]]:
    """Each camera's release video, calibrated (width, height) and rows of pad (checked upright)."""
    from caltennis_data.media.probe import probe_video

    sources, sizes, pads = {}, {}, {}
    for cam in cams:
        src = sources[cam] = _release_video(release, cam)
        info = probe_video(src)
        if info.rotation:
            raise FormatError(
                f"{src}: rotated {info.rotation} degrees by its display matrix; release videos "
                "are stored upright, and K would not match the rotated frames"
            )
        pads[cam] = _pad_rows(src, info.width, info.height, image_height)
        sizes[cam] = (info.width, info.height - pads[cam])
    return sources, sizes, pads


def _copy_release_video(
    cam: str,
    src: Path,
    dst: Path,
    size: tuple[int, int],
    pad: int,
    pad_check: dict[str, float] | None,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """Copy (crop the pad of, or remux) one release video to ``dst``; returns its provenance entry."""
    from caltennis_data.media.remux import crop_bottom_rows, remux

    w, h = size
    entry: dict[str, Any] = {"source_video": f"{VIDEOS_DIR}/{src.name}", "stored_size": [w, h + pad]}
    if pad:
        say(f"camera {cam}: cropping the {pad}-row pad of {src.name} ({w}x{h + pad}) losslessly")
        crop_bottom_rows(src, dst, h)
        entry.update(video="cropped copy", rows_cropped=pad, rows_kept=h, pad_check=pad_check)
    elif src.suffix.lower() == ".mp4":
        say(f"camera {cam}: copying {src.name}")
        shutil.copyfile(src, dst)
        entry["video"] = "copy"
    else:
        say(f"camera {cam}: remuxing {src.name} into MP4")
        remux(src, dst)
        entry["video"] = "remuxed copy (packets unchanged)"
    return entry


def _imported_notes(notes: Mapping[str, Any], sid: str, cams: Sequence[str], release: Path) -> dict[str, Any]:
    """The ``session.json`` of an imported recording: the export record's notes over defaults."""
    return {
        "type": "caltennis.session_notes",
        "schema_version": 1,
        "date": "",
        "location": "",
        "surface": "",
        "players": [],
        "activity": "",
        "notes": f"imported from the release folder {release.name}",
        "split": "train",
        **notes,
        "session_id": sid,
        "cameras": list(cams),
        "layout": notes.get("layout") or str(len(cams)),
    }


# -- writing the release -----------------------------------------------------------------------
def export_easymocap(
    root: Pathlike, session_id: str, out_dir: Pathlike, *, progress: Callable[[str], None] | None = None
) -> Path:
    """Write one packed session in the release layout (``calib_json/``, ``videos/<camera>.mp4``).

    The calibration files hold ``K``, ``R_w2c``, ``t_w2c`` in the court frame, plus ``dist`` when
    the camera has distortion (the consumer ignores it: undistort first if that matters) and
    ``width``/``height``. ``caltennis_export.json`` carries the session notes and ``sync.json`` so
    :func:`import_release` restores the recording exactly. Videos that are not MP4 are remuxed
    (packets copied, not re-encoded).

    Raises:
        UsageError: ``out_dir`` exists and is not empty, or lies on the root.
        DatasetError: The root or session is not readable (from :class:`DatasetRoot`).
    """
    from caltennis_data.dataset.reader import DatasetRoot
    from caltennis_data.media.remux import remux

    root, out = Path(root), Path(out_dir)
    say = progress or (lambda msg: None)
    refuse_output_on_inputs(out, [root], what="OUT")
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UsageError(f"{out} exists and is not an empty folder; export into a new folder")
    session = DatasetRoot(root).session(session_id)
    sdir = root / layout.session_dir(session_id)
    stage = out.parent / f".{out.name}.exporting-{os.getpid()}-{uuid.uuid4().hex[:6]}"
    (stage / CALIB_DIR).mkdir(parents=True)
    (stage / VIDEOS_DIR).mkdir()
    try:
        cameras = {}
        for cam in session.camera_ids:
            camera = session.camera(cam)
            calib = {
                "K": camera.K.tolist(),
                "R_w2c": camera.R_w2c.tolist(),
                "t_w2c": camera.t_w2c.tolist(),
                "width": camera.width,
                "height": camera.height,
            }
            if any(camera.dist):
                calib["dist"] = list(camera.dist)
                warnings.warn(
                    f"camera {cam} has lens distortion {list(camera.dist)}: written as 'dist', which "
                    "readers of this layout that assume none ignore (undistort their 2D input first)",
                    stacklevel=2,
                )
            layout.write_json_atomic(stage / CALIB_DIR / f"{cam}.json", calib)
            src = session.video_path(cam)
            dst = stage / VIDEOS_DIR / f"{cam}.mp4"
            say(f"camera {cam}: writing {dst.name}")
            if src.suffix.lower() == ".mp4":
                shutil.copyfile(src, dst)
            else:
                remux(src, dst)
            cameras[cam] = {"source_video": src.name, "distortion": bool(any(camera.dist))}
        notes = read_json_object(sdir / "session.json", "session notes", error=FormatError)
        sync_file = sdir / "sync.json"
        sync = read_json_object(sync_file, "sync file", error=FormatError) if sync_file.is_file() else None
        layout.write_json_atomic(
            stage / EXPORT_RECORD,
            {
                "type": EXPORT_TYPE,
                "caltennis_data_version": _version.__version__,
                "world": "court",
                "exported_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "session_notes": notes,
                "sync": sync,
                "cameras": cameras,
            },
        )
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.exists():
            out.rmdir()
        os.replace(stage, out)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
    say(f"exported session {session_id} ({len(cameras)} cameras) to {out}")
    return out
