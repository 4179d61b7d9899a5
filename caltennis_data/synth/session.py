"""``synthesize_session``: a synthetic multi-view recording plus its ground-truth sidecar.

What is made (see ``docs/formats.md``):

* ``OUT_DIR/`` -- exactly what a contributor delivers: ``<camera_id>.mov`` per camera of the
  protocol layout (H.264 or HEVC, AAC audio, Apple metadata: make, model, software,
  ``com.apple.quicktime.creationdate`` and ``creation_time`` = true start floored to the second,
  the 35 mm-equivalent focal length tag and the lens model on the video track) and
  ``session.json``. Nothing in it holds truth.
* ``TRUTH_DIR/`` (default ``<OUT_DIR>-truth``) -- :mod:`caltennis_data.synth.truth`.

Steps: players' bodies and outfits; cameras (:mod:`.scene`); clocks (:mod:`.timing`); the rally
(:mod:`.motion`) over the union of every camera's recording span; then per camera the static
background (:mod:`.background`), every frame drawn at its own session time (:mod:`.render`),
the audio track (:mod:`.audio`), and the file written by
:func:`caltennis_data.media.writer.write_video`. Everything is a function of ``seed``.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from caltennis_data.errors import UsageError
from caltennis_data.geometry.camera import Camera
from caltennis_data.media.framecode import draw_frame_code
from caltennis_data.media.writer import write_video
from caltennis_data.recording import SESSION_NOTES
from caltennis_data.synth.audio import AUDIO_RATE, hit_arrival_pts, synthesize_audio
from caltennis_data.synth.background import SURFACES, render_background
from caltennis_data.synth.faces import FaceTexture, face_textures
from caltennis_data.synth.motion import MOTION_RATE_HZ, Motion, interpolate, simulate_motion
from caltennis_data.synth.render import FrameRenderer, PlayerStyle, random_style
from caltennis_data.synth.scene import layout_cameras
from caltennis_data.synth.skeleton import CONTACT_JOINTS, JOINT_NAMES, BodyShape, random_body_shape
from caltennis_data.synth.timing import CameraTiming, SessionEpoch, camera_timing, session_clock
from caltennis_data.synth.truth import TRUTH_TYPE, default_truth_dir, write_camera, write_json, write_jsonl, write_npz
from caltennis_data.units import Pathlike

__all__ = ["SynthResult", "synthesize_session", "IPHONE_MODELS", "GENERATOR_VERSION"]

GENERATOR_VERSION = "2"
#: (model, lens model, software) of the simulated phones (main 1x camera, 24 mm equivalent)
IPHONE_MODELS = (
    ("iPhone 14 Pro", "iPhone 14 Pro back triple camera 6.86mm f/1.78", "17.5.1"),
    ("iPhone 15 Pro", "iPhone 15 Pro back triple camera 6.765mm f/1.78", "17.6.1"),
    ("iPhone 15 Pro Max", "iPhone 15 Pro Max back triple camera 6.765mm f/1.78", "18.1"),
    ("iPhone 16 Pro", "iPhone 16 Pro back triple camera 6.765mm f/1.78", "18.3.2"),
)


@dataclass(frozen=True)
class SynthResult:
    """What :func:`synthesize_session` made.

    Attributes:
        recording_dir: The recording folder (videos + session.json).
        truth_dir: The truth sidecar folder.
        session_id: The session id written in session.json.
        camera_ids: Cameras in layout order.
        videos: Path of each camera's video.
        seconds, fps, size, players, surface: The settings used.
        timings_s: Wall-clock seconds per stage (``motion``, ``render_encode:<camera>``, ``total``).
    """

    recording_dir: Path
    truth_dir: Path
    session_id: str
    camera_ids: tuple[str, ...]
    videos: dict[str, Path]
    seconds: float
    fps: float
    size: tuple[int, int]
    players: int
    surface: str
    timings_s: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "caltennis.synth_result",
            "recording_dir": str(self.recording_dir),
            "truth_dir": str(self.truth_dir),
            "session_id": self.session_id,
            "camera_ids": list(self.camera_ids),
            "videos": {k: str(v) for k, v in self.videos.items()},
            "seconds": self.seconds,
            "fps": self.fps,
            "size": list(self.size),
            "players": self.players,
            "surface": self.surface,
            "timings_s": dict(self.timings_s),
        }


@dataclass(frozen=True)
class _Settings:
    """The arguments of :func:`synthesize_session` that shape its output, as the caller gave them
    (``size`` and ``fps`` normalised)."""

    cameras: int
    seconds: float
    players: int
    surface: str
    size: tuple[int, int]
    fps: float
    codec: str
    vfr: bool
    drift_ppm: float
    frame_code: bool
    seed: int
    noise: bool
    crf: int


@dataclass(frozen=True)
class _Scene:
    """Everything drawn from the seed before any camera is rendered.

    Attributes:
        faces: The face textures (indexed by ``PlayerStyle.face_index``).
        shapes, styles: Body shape and outfit per player.
        cams: Cameras in layout order.
        clock: The session's wall clock.
        timing: Per camera (layout order) its frame timestamps and clock.
        phones: Per camera (model, lens model, software) of :data:`IPHONE_MODELS`.
        motion: The rally over the union of every camera's recording span.
        session_id: The id written in session.json.
    """

    faces: tuple[FaceTexture, ...]
    shapes: list[BodyShape]
    styles: list[PlayerStyle]
    cams: list[Camera]
    clock: SessionEpoch
    timing: list[CameraTiming]
    phones: list[tuple[str, str, str]]
    motion: Motion
    session_id: str


@dataclass(frozen=True)
class _CameraJob:
    """What one camera's render-and-encode needs (picklable, for worker processes)."""

    k: int
    cam: Camera
    tm: CameraTiming
    phone: tuple[str, str, str]
    onsets: list[float]
    dists: list[float]
    out: Path
    settings: _Settings
    shapes: list[BodyShape]
    styles: list[PlayerStyle]
    motion: Motion


def _render_camera(job: _CameraJob, on_frame=None) -> tuple[str, Path, list[dict], float]:
    """Render, encode and write one camera's video; returns (camera id, path, face rows, seconds)."""
    tc = time.perf_counter()
    cam, tm, phone, motion, k, s = job.cam, job.tm, job.phone, job.motion, job.k, job.settings
    seed = int(s.seed)
    bg = render_background(cam, s.surface, seed=seed)
    renderer = FrameRenderer(
        cam,
        bg,
        job.shapes,
        job.styles,
        face_textures(),
        noise_sigma=2.0 if s.noise else 0.0,
        seed=seed * 31 + k,
    )
    rows: list[dict] = []

    def frames():
        for i, (pts, st) in enumerate(zip(tm.pts_s, tm.session_time_s)):
            j = interpolate(motion.time_s, motion.joints, st, axis=1)
            fd = interpolate(motion.time_s, motion.face_dir, st, axis=1)
            rk = interpolate(motion.time_s, motion.racket, st, axis=1)
            ball = interpolate(motion.time_s, motion.ball, st)
            img, fboxes = renderer.render(j, fd, rk, ball, np.random.default_rng([seed, k, i]), noise=s.noise)
            if s.frame_code:
                draw_frame_code(img, i)
            rows.append(
                {
                    "frame_index": i,
                    "pts_s": float(pts),
                    "session_time_s": float(st),
                    "faces": [fb.to_dict() for fb in fboxes],
                }
            )
            if on_frame is not None:
                on_frame(1)
            yield _aligned(img)

    duration = float(tm.pts_s[-1]) + 1.0 / s.fps
    audio = synthesize_audio(duration, job.onsets, job.dists, np.random.default_rng([seed, k, 0xA0D]))
    path = job.out / f"{cam.camera_id}.mov"
    write_video(
        path,
        frames(),
        tm.pts_s,
        codec=s.codec,
        crf=s.crf,
        audio=audio,
        audio_rate=AUDIO_RATE,
        file_metadata={
            "com.apple.quicktime.creationdate": tm.creationdate,
            "com.apple.quicktime.make": "Apple",
            "com.apple.quicktime.model": phone[0],
            "com.apple.quicktime.software": phone[2],
        },
        video_metadata={
            "com.apple.quicktime.camera.focal_length.35mm_equivalent": "24.00mm",
            "com.apple.quicktime.camera.lens_model": phone[1],
        },
        creation_time=datetime.fromtimestamp(tm.creation_s, timezone.utc),
        threads=1,
    )
    return cam.camera_id, path, rows, time.perf_counter() - tc


def _aligned(img: np.ndarray, alignment: int = 64) -> np.ndarray:
    """A copy of ``img`` whose buffer starts on an ``alignment``-byte boundary.

    FFmpeg's RGB->YUV conversion takes different SIMD paths for differently aligned inputs and
    rounds differently; fixed alignment keeps encoded output identical for identical frames.
    """
    buf = np.empty(img.nbytes + alignment, np.uint8)
    off = (-buf.ctypes.data) % alignment
    out = buf[off : off + img.nbytes].reshape(img.shape)
    out[...] = img
    return out


def _checked_settings(
    cameras, seconds, players, surface, size, fps, codec, vfr, drift_ppm, frame_code, seed, noise, crf
) -> _Settings:
    """The settings of :func:`synthesize_session` (same names and order as :class:`_Settings`),
    refused with a :class:`UsageError` naming the bad one."""
    if int(cameras) not in (2, 3, 4, 5, 6):
        raise UsageError(f"cameras must be 2 to 6 (the protocol layouts), got {cameras}")
    if not 0 < float(seconds) <= 600:
        raise UsageError(f"seconds must be in (0, 600], got {seconds}")
    if int(players) not in (1, 2, 3, 4):
        raise UsageError(f"players must be 1..4, got {players}")
    if surface not in SURFACES:
        raise UsageError(f"surface must be one of {SURFACES}, got {surface!r}")
    w, h = int(size[0]), int(size[1])
    if w < 64 or h < 64 or w % 2 or h % 2:
        raise UsageError(f"size must be even and at least 64x64, got {w}x{h}")
    if not 1 <= float(fps) <= 240:
        raise UsageError(f"fps must be in [1, 240], got {fps}")
    if codec not in ("h264", "hevc"):
        raise UsageError(f"codec must be 'h264' or 'hevc', got {codec!r}")
    if abs(float(drift_ppm)) > 1000:
        raise UsageError(f"drift_ppm must be within +-1000 ppm, got {drift_ppm}")
    return _Settings(
        cameras, seconds, players, surface, (w, h), float(fps), codec, vfr, drift_ppm, frame_code, seed, noise, crf
    )


def synthesize_session(
    out_dir: Pathlike,
    *,
    cameras: int = 4,
    seconds: float = 10,
    players: int = 2,
    surface: str = "hard",
    size: tuple[int, int] = (1920, 1080),
    fps: float = 60,
    codec: str = "h264",
    vfr: bool = False,
    drift_ppm: float = 0.0,
    frame_code: bool = False,
    seed: int = 0,
    truth_dir: Pathlike | None = None,
    progress: bool = True,
    noise: bool = True,
    crf: int = 20,
    workers: int = 1,
) -> SynthResult:
    """Generate a synthetic recording folder and its truth sidecar.

    Args:
        out_dir: Recording folder to write (created; files of the same names are replaced).
        cameras: 2 to 6 (protocol layouts: X1,X2 / W_02,E_04,S_06 / W_01,W_02,E_03,E_04 / + S_06 / + N_05,S_06).
        seconds: Length of each camera's video, seconds.
        players: 1-4 (1: a ball machine feeds; 3-4: doubles).
        surface: ``"hard"``, ``"clay"`` or ``"grass"``.
        size: (width, height) of the videos, pixels.
        fps: Nominal frame rate.
        codec: ``"h264"`` or ``"hevc"``.
        vfr: Drop ~1.5 % of frames and jitter a few timestamps (variable frame rate).
        drift_ppm: Clock drift scale: each camera but the first gets a drift drawn uniformly in
            [-drift_ppm, drift_ppm] ppm (the first camera keeps 0).
        frame_code: Draw each frame's index in its top-left corner (for exactness tests).
        seed: Random seed: the same seed and settings give identical truth and frames.
        truth_dir: Where to write the truth (default ``<out_dir>-truth``); must be outside ``out_dir``.
        progress: Show a progress bar on stderr.
        noise: Add sensor noise (False for geometry tests).
        crf: Encoder quality (x264/x265 constant rate factor).
        workers: Cameras rendered in parallel processes (1 = in this process). The output does
            not depend on it.

    Returns:
        A :class:`SynthResult`.
    """
    settings = _checked_settings(
        cameras, seconds, players, surface, size, fps, codec, vfr, drift_ppm, frame_code, seed, noise, crf
    )
    t_start = time.perf_counter()
    out, truth = _output_dirs(out_dir, truth_dir)
    timings: dict[str, float] = {}
    scene = _draw_scene(settings, timings)
    out.mkdir(parents=True, exist_ok=True)
    jobs, hit_cams = _camera_jobs(settings, scene, out)
    videos, face_rows = _render_cameras(jobs, workers, progress, timings)
    write_json(out / SESSION_NOTES, _session_notes(settings, scene))
    tt = time.perf_counter()
    _write_truth(truth, out, settings, scene, face_rows, hit_cams)
    timings["truth"] = time.perf_counter() - tt
    timings["total"] = time.perf_counter() - t_start
    return SynthResult(
        recording_dir=out,
        truth_dir=truth,
        session_id=scene.session_id,
        camera_ids=tuple(c.camera_id for c in scene.cams),
        videos=videos,
        seconds=float(seconds),
        fps=settings.fps,
        size=settings.size,
        players=int(players),
        surface=surface,
        timings_s=timings,
    )


def _output_dirs(out_dir: Pathlike, truth_dir: Pathlike | None) -> tuple[Path, Path]:
    """The resolved recording and truth folders; refuses one inside the other."""
    out = Path(out_dir).resolve()
    truth = Path(truth_dir).resolve() if truth_dir is not None else default_truth_dir(out)
    if truth == out or out in truth.parents:
        raise UsageError(f"the truth folder {truth} must not be inside the recording {out}: tools would read it")
    if truth in out.parents:
        raise UsageError(f"the recording {out} must not be inside the truth folder {truth}")
    return out, truth


def _draw_scene(s: _Settings, timings: dict[str, float]) -> _Scene:
    """Players, cameras, clocks, phones and the rally, all drawn from ``s.seed`` in a fixed order."""
    rng = np.random.default_rng([int(s.seed), 0x5E55])
    faces = face_textures()
    shapes = [random_body_shape(rng) for _ in range(s.players)]
    used: set[int] = set()
    styles = [random_style(rng, faces, used) for _ in range(s.players)]
    cams = layout_cameras(s.cameras, s.size, rng)
    clock = session_clock(rng)
    timing = []
    for k, cam in enumerate(cams):
        d = 0.0 if k == 0 or not s.drift_ppm else float(rng.uniform(-abs(s.drift_ppm), abs(s.drift_ppm)))
        timing.append(camera_timing(cam.camera_id, clock, s.seconds, s.fps, rng, vfr=s.vfr, drift_ppm=d))
    phones = [IPHONE_MODELS[int(rng.integers(len(IPHONE_MODELS)))] for _ in cams]
    t0 = min(float(tm.session_time_s[0]) for tm in timing) - 0.5
    t1 = max(float(tm.session_time_s[-1]) for tm in timing) + 0.5
    tm0 = time.perf_counter()
    motion = simulate_motion(shapes, t0, t1, seed=int(s.seed))
    timings["motion"] = time.perf_counter() - tm0
    key = f"{s.seed}|{s.cameras}|{s.seconds}|{s.players}|{s.surface}|{s.size}|{s.fps}"
    digest = hashlib.sha1(key.encode()).hexdigest()[:6]
    return _Scene(
        faces=faces,
        shapes=shapes,
        styles=styles,
        cams=cams,
        clock=clock,
        timing=timing,
        phones=phones,
        motion=motion,
        session_id=f"{clock.date}_synthetic-court_{digest}",
    )


def _camera_jobs(s: _Settings, scene: _Scene, out: Path) -> tuple[list[_CameraJob], list[dict]]:
    """One job per camera, and per hit the sound's arrival at every camera (for the truth)."""
    hit_cams: list[dict] = [{} for _ in scene.motion.hits]
    jobs = []
    for k, (cam, tm, phone) in enumerate(zip(scene.cams, scene.timing, scene.phones)):
        # audio: every hit, delayed by its distance to this camera
        onsets, dists = [], []
        for h, hit in enumerate(scene.motion.hits):
            arr_pts, delay = hit_arrival_pts(hit.time_s, np.array(hit.position), cam.centre, tm.offset_s, tm.drift_ppm)
            onsets.append(arr_pts)
            dists.append(delay * 343.0)
            hit_cams[h][cam.camera_id] = {
                "delay_s": delay,
                "arrival_session_s": hit.time_s + delay,
                "arrival_pts_s": arr_pts,
            }
        job = _CameraJob(k, cam, tm, phone, onsets, dists, out, s, scene.shapes, scene.styles, scene.motion)
        jobs.append(job)
    return jobs, hit_cams


def _render_cameras(
    jobs: list[_CameraJob], workers: int, progress: bool, timings: dict[str, float]
) -> tuple[dict[str, Path], dict[str, list[dict]]]:
    """Run every camera job, here or in ``workers`` processes: (videos, face rows) per camera."""
    videos: dict[str, Path] = {}
    face_rows: dict[str, list[dict]] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        total = sum(len(job.tm.pts_s) for job in jobs)
        bar = tqdm(total=total, unit="frame", desc="caltennis synth", leave=False)
    workers = max(1, min(int(workers or 1), len(jobs)))
    try:
        if workers == 1:
            for job in jobs:
                cid, path, rows, secs = _render_camera(job, bar.update if bar is not None else None)
                videos[cid], face_rows[cid], timings[f"render_encode:{cid}"] = path, rows, secs
        else:
            from caltennis_data._workers import worker_pool

            with worker_pool(workers, start_method="fork") as pool:
                for cid, path, rows, secs in pool.map(_render_camera, jobs):
                    videos[cid], face_rows[cid], timings[f"render_encode:{cid}"] = path, rows, secs
                    if bar is not None:
                        bar.update(len(rows))
    finally:
        if bar is not None:
            bar.close()
    return videos, face_rows


def _session_notes(s: _Settings, scene: _Scene) -> dict[str, Any]:
    """The recording's session.json: what a contributor writes, no truth."""
    return {
        "type": "caltennis.session_notes",
        "schema_version": 1,
        "session_id": scene.session_id,
        "date": scene.clock.date,
        "location": "Synthetic court (caltennis synth)",
        "surface": s.surface,
        "layout": str(int(s.cameras)),
        "cameras": [c.camera_id for c in scene.cams],
        "players": [
            {"id": f"P{i + 1:02d}", "handedness": sh.handedness, "level": "synthetic"}
            for i, sh in enumerate(scene.shapes)
        ],
        "activity": "practice" if s.players == 1 else ("doubles" if s.players > 2 else "match"),
        "consent": True,
        "notes": "synthetic session generated by caltennis-data",
    }


def _write_truth(
    truth: Path, out: Path, s: _Settings, scene: _Scene, face_rows: dict[str, list[dict]], hit_cams: list[dict]
) -> None:
    """Write the truth sidecar (:mod:`caltennis_data.synth.truth`)."""
    motion = scene.motion
    for cam, tm in zip(scene.cams, scene.timing):
        write_camera(truth / "cameras" / f"{cam.camera_id}.json", cam, tm.offset_s, tm.drift_ppm)
        write_npz(
            truth / "frames" / f"{cam.camera_id}.npz",
            frame_index=np.arange(len(tm.pts_s), dtype=np.int64),
            pts_s=tm.pts_s,
            session_time_s=tm.session_time_s,
            dropped_nominal_index=tm.dropped.astype(np.int64),
        )
        write_jsonl(truth / "faces" / f"{cam.camera_id}.jsonl", face_rows[cam.camera_id])
    write_npz(
        truth / "joints.npz",
        session_time_s=motion.time_s,
        joints=motion.joints,
        contacts=motion.contacts,
        face_dir=motion.face_dir,
        racket=motion.racket,
        ball=motion.ball,
        joint_names=np.array(JOINT_NAMES),
        contact_joints=np.array(CONTACT_JOINTS),
    )
    write_json(
        truth / "shapes.json",
        {
            "type": "caltennis.synth_shapes",
            "players": [{"player": i, **sh.to_dict()} for i, sh in enumerate(scene.shapes)],
        },
    )
    write_json(
        truth / "hits.json",
        {
            "type": "caltennis.synth_hits",
            "speed_of_sound_m_s": 343.0,
            "hits": [{**h.to_dict(), "cameras": hit_cams[n]} for n, h in enumerate(motion.hits)],
        },
    )
    write_json(truth / "truth.json", _truth_meta(out, s, scene))


def _truth_meta(out: Path, s: _Settings, scene: _Scene) -> dict[str, Any]:
    """truth.json: the settings, the conventions, and per camera and player what was drawn."""
    return {
        "type": TRUTH_TYPE,
        "schema_version": 1,
        "generator_version": GENERATOR_VERSION,
        "seed": int(s.seed),
        "session_id": scene.session_id,
        "recording_dir": str(out),
        "cameras_layout": str(int(s.cameras)),
        "seconds": float(s.seconds),
        "fps": s.fps,
        "size": list(s.size),
        "surface": s.surface,
        "codec": s.codec,
        "vfr": bool(s.vfr),
        "drift_ppm_scale": float(s.drift_ppm),
        "frame_code": bool(s.frame_code),
        "noise": bool(s.noise),
        "epoch_utc": scene.clock.epoch_utc,
        "utc_offset_min": scene.clock.utc_offset_min,
        "motion_rate_hz": MOTION_RATE_HZ,
        "session_time_convention": "session_time = pts * (1 + drift_ppm * 1e-6) + offset_s",
        "creation_time_convention": "floor(epoch_utc + offset_s) to whole seconds",
        "cameras": {
            tm.camera_id: {
                "offset_s": tm.offset_s,
                "drift_ppm": tm.drift_ppm,
                "n_frames": int(len(tm.pts_s)),
                "n_dropped": int(len(tm.dropped)),
                "start_wall_utc": tm.start_wall_utc,
                "creation_s": tm.creation_s,
                "creationdate": tm.creationdate,
                "creation_time": tm.creation_time,
                "model": ph[0],
                "video": f"{tm.camera_id}.mov",
                "f35_mm_true": float(cam.extra.get("f35_mm_true", 0.0)),
                "dropped_nominal_index": tm.dropped.tolist(),
            }
            for tm, ph, cam in zip(scene.timing, scene.phones, scene.cams)
        },
        "players": [
            {
                "player": i,
                "side": scene.motion.sides[i],
                "handedness": sh.handedness,
                "height_m": sh.height,
                "style": st.to_dict(),
                "face_source": scene.faces[st.face_index].source,
            }
            for i, (sh, st) in enumerate(zip(scene.shapes, scene.styles))
        ],
        "files": {
            "cameras": "cameras/<camera>.json",
            "frames": "frames/<camera>.npz",
            "joints": "joints.npz",
            "shapes": "shapes.json",
            "faces": "faces/<camera>.jsonl",
            "hits": "hits.json",
        },
    }
