"""PromptHMR (``pipeline/pipeline.py`` -> ``results.pkl``) to our format.

``joblib.dump`` of a dict (read with the restricted unpickler of
:mod:`caltennis_data.predictions.safe_load`). ``results["people"][track_id]["smplx_cam"]`` holds
SMPL-X in the **camera** frame: ``rotmat`` (T, 55, 3, 3), ``pose`` (T, 75) axis-angle, ``shape``
(T, B), ``trans`` (T, 3), ``contact``, ``static_conf_logits``; the person's 0-based video frames
are in ``people[tid]["frames"]``. ``results["camera"]`` holds ``img_focal`` and ``img_center``
(the intrinsics PromptHMR used: ``pipeline/tools.py::est_camera`` gives ``max(w, h)`` and the image
centre, or the SLAM calibration), read as the prediction's ``model_K``. ``smplx_world`` /
``camera_world`` (gravity-aligned, arbitrary heading) are not used. Joints: SMPL-X 22 body joints
from the user's SMPL-X model (``body_model``), or a ``joints_cam`` / ``joints`` (T, 22|55, 3)
entry in ``smplx_cam``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caltennis_data.errors import PredictionError
from caltennis_data.predictions.adapters._common import (
    build_predictions,
    focal_camera_or_rule,
    joints_or_params,
    load_pickle,
    rotmat_params,
)
from caltennis_data.predictions.format import Predictions
from caltennis_data.units import Pathlike

__all__ = ["from_prompthmr", "NATIVE_FILE"]

NATIVE_FILE = "results.pkl"


def from_prompthmr(
    path: Pathlike,
    session_id: str,
    camera_id: str,
    *,
    body_model: Pathlike | None = None,
    model_version: str = "",
    data: dict | None = None,
    image_size: tuple[int, int] | None = None,
) -> Predictions:
    """Convert one video's ``results.pkl`` (or its loaded ``data``) to :class:`Predictions`."""
    src = str(path)
    d = load_pickle(Path(path)) if data is None else data
    people = d.get("people") if isinstance(d, dict) else None
    if not people:
        raise PredictionError(f"{src}: no 'people' in PromptHMR results")
    cam_d = d.get("camera") or {}
    has_camera = "img_focal" in cam_d and "img_center" in cam_d
    model_camera = focal_camera_or_rule(
        cam_d if has_camera else None, "PromptHMR", Path(src).name, keys="camera.", image_size=image_size
    )
    tracks, joint_set = [], None
    for tid, person in sorted(people.items(), key=lambda kv: str(kv[0])):
        cam = person.get("smplx_cam")
        if cam is None:
            raise PredictionError(f"{src}: person {tid} has no 'smplx_cam' (the camera-frame output)")
        frames = person.get("frames", person.get("frame_ids"))
        if frames is None:
            raise PredictionError(f"{src}: person {tid} has no 'frames' / 'frame_ids'")
        params = rotmat_params(cam["rotmat"], cam["shape"], cam["trans"], body_joints=21)
        native = cam.get("joints_cam", cam.get("joints"))
        joints = joints_or_params(native, params, src, "PromptHMR", body_model, "smplx", 22)
        js = "smplx55" if joints.shape[1] == 55 else "smplx22"
        if joint_set not in (None, js):
            raise PredictionError(f"{src}: persons with different joint counts")
        joint_set = js
        tracks.append(
            {
                "track_id": int(tid) if str(tid).lstrip("-").isdigit() else len(tracks),
                "frame_index": np.asarray(frames).reshape(-1),
                "joints_cam": joints,
                **params,
            }
        )
    return build_predictions(
        model="PromptHMR",
        model_version=model_version,
        session_id=session_id,
        camera_id=camera_id,
        joint_set=joint_set or "smplx22",
        tracks=tracks,
        source=src,
        camera=model_camera,
    )
