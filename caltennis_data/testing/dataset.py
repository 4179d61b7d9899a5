"""Small recordings with known truth for the dataset tests (frame-coded videos, known offsets).

:func:`make_recording` writes a complete recording folder (``docs/formats.md``): one frame-coded
video per camera (each frame carries its index, see :mod:`caltennis_data.media.framecode`),
``session.json``, ``calib/<camera>.json``, ``sync.json`` with the given offsets, and optionally
``anonymized/``: each video run through the real ``deface`` and ``deface --verify``
(:func:`anonymize_and_verify`), so its record is a real proof the privacy gate accepts. The
returned :class:`RecordingTruth` holds the PTS written and the true cameras and offsets, so tests can check the dataset against
values that did not go through the code under test.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Mapping, Sequence

import numpy as np

from caltennis_data.geometry import Camera, save_camera
from caltennis_data.testing.calibration import camera_for
from caltennis_data.testing.videos import make_test_video, vfr_pts

__all__ = ["RecordingTruth", "make_recording", "write_verify_record", "anonymize_and_verify", "reference_selection"]


@dataclass(frozen=True)
class RecordingTruth:
    """What :func:`make_recording` wrote: per camera PTS (camera clock), offsets and cameras."""

    recording: Path
    session_id: str
    pts_s: Mapping[str, np.ndarray]
    offsets_s: Mapping[str, float]
    cameras: Mapping[str, Camera]

    def session_times(self, camera_id: str) -> np.ndarray:
        return np.asarray(self.pts_s[camera_id]) + self.offsets_s[camera_id]


def reference_selection(
    times: np.ndarray, query: np.ndarray, half_interval_s: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The frame-selection rule of ``docs/dataset.md``, brute force and written apart from the
    library's (:mod:`caltennis_data.dataset.clip_plan`), for tests to compare against.

    Among the frames within ``h`` (default: half the median frame interval) of the query,
    ``t - h <= q < t + h`` compared at ``q + 1 ns``, the nearest, the later one on a tie; none
    means padding. Returns ``(frame_indices, valid)``, -1 where padded.
    """
    t_all = [float(x) for x in np.asarray(times)]
    h = 0.5 * float(np.median(np.diff(t_all))) if half_interval_s is None else float(half_interval_s)
    idx = []
    for q in np.asarray(query, dtype=float).tolist():
        best = -1
        for i, t in enumerate(t_all):
            d = q + 1e-9 - t
            if -h <= d < h and (best < 0 or abs(d) <= abs(q + 1e-9 - t_all[best])):
                best = i
        idx.append(best)
    idx_arr = np.array(idx, dtype=np.int64)
    return idx_arr, idx_arr >= 0


def write_verify_record(path: Path, video: Path, passed: bool = True, *, original: Path | None = None) -> Path:
    """Run the real verification of the anonymized ``video`` against its original and write its record.

    Args:
        path: Where the record goes: ``<video stem>.verify.json`` (where the gate looks).
        video: An output of ``deface`` (with its mask log beside it).
        passed: False makes a genuinely failing verification: it runs with a frame step one
            above the protocol's maximum, so the verification reports ``SETTINGS_BELOW_PROTOCOL``.
        original: The original (default: ``<video's folder>/../<video name>``, a recording's
            ``<camera>.mov`` for ``anonymized/<camera>.mov``).
    """
    from caltennis_data.privacy.proof import verification_minimum
    from caltennis_data.privacy.verify import verify_anonymization, verify_record_path

    video = Path(video)
    if Path(path) != verify_record_path(video):
        raise ValueError(f"the record of {video} must be {verify_record_path(video)}, not {path}")
    original = Path(original) if original is not None else video.parent.parent / video.name
    step = None if passed else verification_minimum().max_frame_step + 1
    result = verify_anonymization(original, video, frame_step=step, num_threads=1)
    if result.passed != passed:
        raise AssertionError(
            f"verification of {video} passed={result.passed}, expected {passed}: {[str(f) for f in result.findings]}"
        )
    return Path(path)


def anonymize_and_verify(original: Path, anonymized: Path) -> Path:
    """``deface`` ``original`` into ``anonymized`` and verify it (real tools, test-sized videos);
    returns the verification record's path."""
    from caltennis_data.privacy.verify import verify_record_path
    from caltennis_data.privacy.video import deface_video

    deface_video(original, anonymized)
    return write_verify_record(verify_record_path(anonymized), Path(anonymized), original=Path(original))


def make_recording(
    out_dir: Path | str,
    *,
    session_id: str = "2026-03-14_test-court_A",
    cameras: Sequence[str] = ("W_01", "W_02", "E_03"),
    n_frames: int | Sequence[int] = 40,
    fps: float = 30.0,
    size: tuple[int, int] = (128, 96),
    offsets_s: Mapping[str, float] | None = None,
    vfr: Mapping[str, dict] | None = None,
    anonymized: bool = True,
    split: str = "train",
    gop: int = 8,
    crf: int = 20,
    seed: int = 0,
    footage: str = "coded",
    codec: str = "h264",
    bitrate: int | None = None,
    same_video: bool = False,
) -> RecordingTruth:
    """Write a recording folder with frame-coded videos and known truth.

    Args:
        out_dir: The recording folder to create.
        session_id: Its session id.
        cameras: Camera ids (protocol ids, so :func:`camera_for` can place them).
        n_frames: Frames per camera (one value or one per camera).
        fps: Nominal frame rate.
        size: (width, height).
        offsets_s: Per camera clock offset (``session_time = pts + offset``); default 0 and
            staggered values ``0.0, +0.1, -0.05, ...``.
        vfr: Per camera keyword arguments of :func:`caltennis_data.testing.videos.vfr_pts`
            (``drop=[...]``, ``slow_from``, ``slow_fps``, ``start_s``).
        anonymized: Also write ``anonymized/<camera>.mov`` (the real ``deface`` output) and its
            passing ``<camera>.verify.json`` (:func:`anonymize_and_verify`).
        split: The split written to ``session.json``.
        gop: Keyframe interval of the videos.
        crf: Encoder quality (x264 CRF).
        seed: Texture seed.
        footage: Picture content, ``"coded"`` or ``"natural"`` (:func:`make_test_video`).
        codec: ``"h264"`` or ``"hevc"``.
        bitrate: Target bit rate, bit/s, instead of ``crf``.
        same_video: Encode the first camera's video once and copy it for the others (one
            ``n_frames``, no ``vfr``): decode benchmarks get the same work per view for 1/V of
            the encode time.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    w, h = size
    counts = [n_frames] * len(cameras) if isinstance(n_frames, int) else list(n_frames)
    default_offsets = [0.0, 0.1, -0.05, 0.23, -0.17, 0.31]
    offs = {c: float(offsets_s[c]) if offsets_s else default_offsets[i % 6] for i, c in enumerate(cameras)}
    if same_video and (len(set(counts)) > 1 or vfr):
        raise ValueError("same_video needs one n_frames for every camera and no vfr")
    pts_all, cams = {}, {}
    (out / "calib").mkdir(exist_ok=True)
    for i, cam_id in enumerate(cameras):
        kw = dict((vfr or {}).get(cam_id, {}))
        pts, _ = vfr_pts(counts[i], fps, **kw)
        if same_video and i > 0:  # a byte copy of the first camera's video
            shutil.copyfile(out / f"{cameras[0]}.mov", out / f"{cam_id}.mov")
            video = SimpleNamespace(pts_s=pts_all[cameras[0]])
        else:
            video = make_test_video(
                out / f"{cam_id}.mov",
                pts_s=pts,
                width=w,
                height=h,
                fps=fps,
                gop=gop,
                crf=crf,
                seed=seed + i,
                footage=footage,
                codec=codec,
                bitrate=bitrate,
                preset="ultrafast" if codec == "hevc" else "veryfast",
            )
        pts_all[cam_id] = np.asarray(video.pts_s)
        cam = camera_for(cam_id, w, h, seed=seed + i)
        cam = cam.with_intrinsics(cam.K, (0.01 * (i + 1), -0.002, 0.0, 0.0, 0.0))
        cams[cam_id] = cam
        save_camera(cam, out / "calib" / f"{cam_id}.json", rmse_px=0.5 + 0.1 * i)
        if anonymized:
            anonymize_and_verify(out / f"{cam_id}.mov", out / "anonymized" / f"{cam_id}.mov")
    ref = cameras[0]
    (out / "sync.json").write_text(
        json.dumps(
            {
                "type": "caltennis.sync",
                "schema_version": 1,
                "reference": ref,
                "cameras": {
                    c: {
                        "offset_s": offs[c] - offs[ref],
                        "drift_ppm": 0.0,
                        "confidence": 0.9,
                        "method": "synthetic",
                        "synchronized": True,
                    }
                    for c in cameras
                },
                "pairs": [],
            }
        )
    )
    offs = {c: offs[c] - offs[ref] for c in cameras}
    (out / "session.json").write_text(
        json.dumps(
            {
                "type": "caltennis.session_notes",
                "schema_version": 1,
                "session_id": session_id,
                "date": "2026-03-14",
                "location": "Test court",
                "surface": "hard",
                "layout": str(len(cameras)),
                "cameras": list(cameras),
                "players": [{"id": "P01", "handedness": "right", "level": "club"}],
                "activity": "practice",
                "consent": True,
                "notes": "",
                "split": split,
            }
        )
    )
    return RecordingTruth(out, session_id, pts_all, offs, cams)
