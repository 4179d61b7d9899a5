"""caltennis-data: the toolkit behind the CalTennis multi-view tennis benchmark.

Import direction (the bottom layer first; a module imports only from the rows above its own,
never the reverse, so no function-local imports are needed to dodge cycles):

    errors, units, _version           (exceptions; unit aliases; the version)
      <- bounds                       (bounds on numbers read from files and flags)
      <- clock, _optional, _atomic, _json, _lock, _workers, _threads   (clock; helpers: imports, writes, locks, pools, thread budget)
      <- recording, sync_file         (a recording folder: its videos, session.json, paths; the sync.json record)
      <- _paths                       (output paths that cannot destroy inputs)
      <- geometry                     (court and camera model)
      <- media                        (probing, decoding, writing video)
      <- protocol, predictions        (capture protocol and layouts; prediction format, pose tracks)
      <- synth                        (synthetic sessions, truth, synthetic model outputs)
      <- calibration, sync, privacy   (the contributor's tools)
      <- checking                     (the protocol checker wired to those tools)
      <- dataset                      (layout, clip plan, pack/push, load_dataset, torch loaders)
      <- evaluation                   (metrics, scoring)
      <- stats                        (dataset statistics, failure analysis)
      <- viewer                       (the browser page of a session)
      <- batch                        (Ray tasks over many recordings and sessions)
      <- demo, testing                (the whole chain on a synthetic session; test factories)
      <- cli                          (a thin layer over all of the above)

Packages on one row do not import each other. Beside the package, the top-level package
``loading_script`` holds the dataset card template (data, read by ``dataset``) and a
``datasets`` builder (above ``dataset``). ``tests/test_package_layers.py`` checks all of this.

The names exported here are the public API. Deliberately internal: anything under a module or
package whose name starts with ``_``, the CLI modules, and helpers not listed in ``__all__``.

Only the version and the exception types are imported eagerly. Every other public name is looked
up in :data:`_EXPORTS` and its module imported on first access (PEP 562), so ``import
caltennis_data`` and ``caltennis --help`` stay fast and a command pays only for what it uses
(scipy, torch, onnxruntime, PyAV...).
"""

from __future__ import annotations

import importlib
from typing import Any

from caltennis_data import errors as _errors
from caltennis_data._version import __version__
from caltennis_data.errors import (
    BusyError,
    CalibrationError,
    CaltennisError,
    DatasetError,
    DecodeError,
    FormatError,
    FrameTimestampError,
    MediaError,
    MissingDependencyError,
    PredictionError,
    PrivacyError,
    ProbeError,
    ProtocolError,
    SyncError,
    UsageError,
)

#: The exception types, in errors.py's order (its ``__all__``; the import above names each for
#: static tools, and tests/test_package_api.py checks the two agree).
_ERRORS: tuple[str, ...] = tuple(_errors.__all__)

#: module -> the public names it provides, imported on first access. Grouped by capability in the
#: import direction above; a capability adds its names to its own row.
_EXPORTS: dict[str, tuple[str, ...]] = {
    "caltennis_data.clock": ("SessionClock",),
    "caltennis_data.recording": (
        "Recording",
        "SessionNotes",
        "open_recording",
        "read_session_notes",
        "discover_videos",
        "VIDEO_SUFFIXES",
    ),
    "caltennis_data.bounds": ("FPS_MAX_HZ", "CLIP_SECONDS_MAX", "GRID_FRAMES_MAX", "OFFSET_MAX_S", "DRIFT_MAX_PPM"),
    "caltennis_data.geometry": (
        "COURT",
        "ITF",
        "STANDARD_KEYPOINTS",
        "Camera",
        "CourtLine",
        "CourtModel",
        "IntrinsicsPrior",
        "focal_px_from_35mm",
        "intrinsics_prior",
        "load_camera",
        "save_camera",
        "CalibrationQuality",
    ),
    "caltennis_data.geometry.draw": ("draw_court_overlay", "draw_court_diagram"),
    "caltennis_data.media": (
        "probe_video",
        "VideoProbe",
        "VideoReader",
        "DecoderBackend",
        "ReaderCache",
        "get_reader",
        "write_video",
        "read_audio",
        "capture_time",
        "hdr_format",
    ),
    "caltennis_data.synth": (
        "synthesize_session",
        "synthesize_predictions",
        "SynthResult",
        "PREDICTION_PROFILES",
        "PredictionProfile",
        "contact_sheet",
        "load_truth",
        "Truth",
    ),
    "caltennis_data.protocol": (
        "load_protocol",
        "Protocol",
        "Layout",
        "CameraPlacement",
        "CheckReport",
        "Finding",
        "FINDING_CODES",
        "CheckConfig",
        "load_check_config",
    ),
    "caltennis_data.protocol.tools": ("CheckTools", "PrivacyProof"),
    "caltennis_data.checking": ("check_recording",),
    "caltennis_data.calibration": (
        "calibrate_camera",
        "calibrate_recording",
        "calibrate_view",
        "CalibrationResult",
        "CalibrationSettings",
        "calibrate_intrinsics",
        "IntrinsicsCalibration",
        "load_intrinsics",
        "settle_session_frame",
        "SessionFrame",
    ),
    "caltennis_data.calibration.distortion": ("fit_radial_distortion", "DistortionFit"),
    "caltennis_data.sync": (
        "CameraSync",
        "PairEstimate",
        "PoseTrack",
        "SyncResult",
        "load_sync",
        "pose_pair_offset",
        "save_sync",
        "solve_offsets",
        "sync_recording",
        "validate_sync",
    ),
    "caltennis_data.privacy": (
        "deface_video",
        "deface_recording",
        "verify_anonymization",
        "require_verified",
        "DefaceResult",
        "VerifyResult",
        "UnblurredFace",
        "VerificationRecord",
        "record_problems",
        "verification_minimum",
        "DEFACE_TASK_MEMORY_BYTES",
        "VERIFY_TASK_MEMORY_BYTES",
    ),
    "caltennis_data.predictions": ("Predictions", "save_predictions", "load_predictions"),
    "caltennis_data.predictions.directory": ("load_prediction_dir",),
    "caltennis_data.predictions.adapters": ("from_wham", "from_gvhmr", "from_tram", "from_prompthmr", "from_genmo"),
    "caltennis_data.predictions.model_camera": ("reexpress", "rule_K", "MODEL_RULES"),
    "caltennis_data.dataset": ("load_dataset", "pack_recording", "push_dataset", "DatasetRoot"),
    "caltennis_data.dataset.clip_plan": ("ClipPlan", "ClipSettings"),
    "caltennis_data.dataset.torch_dataset": ("MultiViewClipDataset", "ClipInfo", "collate_clips"),
    "caltennis_data.dataset.iterable": ("IterableClipDataset",),
    "caltennis_data.dataset.delta_timestamps": ("DeltaTimestampsDataset",),
    "caltennis_data.dataset.release": ("import_release", "export_easymocap", "ImportResult"),
    "caltennis_data.evaluation": (
        "evaluate",
        "evaluate_session",
        "EvaluationResult",
        "EvaluationShard",
        "plan_shards",
        "evaluate_shard",
        "merge_shards",
    ),
    "caltennis_data.dataset.proxies": ("make_proxies",),
    "caltennis_data.evaluation.runner": ("run_model",),
    "caltennis_data.stats": (
        "dataset_stats",
        "save_dataset_stats",
        "DatasetStats",
        "analyze_evaluations",
        "AnalysisResult",
        "pose_space_metrics",
    ),
    "caltennis_data.viewer": ("build_viewer", "ViewerBuild", "serve_viewer", "ViewerServer"),
    "caltennis_data.batch.evaluate": ("batch_evaluate", "BatchEvaluation"),
    "caltennis_data.batch": ("run_batch", "BatchReport"),
    "caltennis_data.demo": ("run_demo", "DemoReport"),
}

_MODULE_OF: dict[str, str] = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *_ERRORS, *_MODULE_OF]


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module 'caltennis_data' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
