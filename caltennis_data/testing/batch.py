"""Small recordings for the batch tests and benchmark: court videos that calibrate, quickly.

:func:`court_recording` writes a recording folder whose videos are a few rendered frames of the
court seen by the protocol's end cameras (``S_06``, ``N_05``: they calibrate automatically at
960x540 and up), with ``session.json`` and a ``sync.json`` from
:func:`caltennis_data.testing.dataset.make_recording`, so every step of ``caltennis batch``
has real work: calibrate writes a calibration, deface and verify run CenterFace on every
frame, pack copies and indexes the videos. There is no audio, so ``sync`` is not part of it.
"""

from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path
from typing import Any, Sequence

from caltennis_data.media import write_video
from caltennis_data.testing.calibration import camera_for, render_frames
from caltennis_data.testing.dataset import make_recording
from caltennis_data.units import Pathlike

__all__ = ["court_recording", "FOCAL_TAG"]

#: The iPhone tag calibration reads its focal-length prior from.
FOCAL_TAG = {"com.apple.quicktime.camera.focal_length.35mm_equivalent": "24.00mm"}


def court_recording(
    out_dir: Pathlike,
    session_id: str,
    *,
    cameras: Sequence[str] = ("S_06", "N_05"),
    names: Sequence[str] | None = None,
    size: tuple[int, int] = (960, 540),
    n_frames: int = 6,
    fps: float = 30.0,
    seed: int = 0,
) -> Path:
    """Write a recording of ``n_frames`` rendered court frames per camera; returns its folder.

    Args:
        out_dir: The recording folder to create.
        session_id: Its session id (``YYYY-MM-DD_<place>_<tag>``).
        cameras: Protocol camera ids: where each camera stands (the end cameras calibrate at half resolution).
        names: The camera ids the recording gives them (its videos' names; default ``cameras``),
            e.g. ids outside the protocol for cameras standing at the protocol's places.
        size: (width, height).
        n_frames: Frames per video (players move between them; the court does not).
        fps: Frame rate.
        seed: Placement perturbation and player seed.
    """
    names = list(cameras if names is None else names)
    rec = make_recording(
        out_dir,
        session_id=session_id,
        cameras=cameras,
        n_frames=n_frames,
        fps=fps,
        size=size,
        anonymized=False,
        seed=seed,
    ).recording
    w, h = size
    for i, (cid, name) in enumerate(zip(cameras, names, strict=True)):
        cam = camera_for(cid, w, h, perturb_m=0.5, perturb_deg=1, seed=seed * 10 + i)
        frames = render_frames(cam, n_frames, players=2, surface="clay", seed=seed * 10 + i)
        write_video(
            rec / f"{name}.mov",
            frames,
            [float(Fraction(k) / Fraction(fps)) for k in range(n_frames)],
            crf=12,
            video_metadata=FOCAL_TAG,
        )
        if name != cid:
            (rec / f"{cid}.mov").unlink()
    rename = dict(zip(cameras, names))
    for notes in ("session.json", "sync.json"):  # the cameras by the recording's names
        path = rec / notes
        path.write_text(json.dumps(_renamed(json.loads(path.read_text()), rename)))
    return rec


def _renamed(obj: Any, rename: dict[str, str]) -> Any:
    """``obj`` (parsed JSON) with every key and string value in ``rename`` replaced."""
    if isinstance(obj, dict):
        return {rename.get(k, k): _renamed(v, rename) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_renamed(v, rename) for v in obj]
    return rename.get(obj, obj) if isinstance(obj, str) else obj
