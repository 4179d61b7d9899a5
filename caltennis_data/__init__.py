"""caltennis-data: the toolkit behind the CalTennis multi-view tennis benchmark.

Import direction (a module imports only from layers to its left, never the reverse, so no
function-local imports are needed to dodge cycles):

    errors, units, _optional
      <- geometry, media              (court/camera model; probing, decoding, writing video)
      <- protocol, predictions        (capture protocol and layouts; prediction format, pose tracks)
      <- synth                        (synthetic sessions, truth, synthetic model outputs)
      <- calibration, sync, privacy   (the contributor's tools)
      <- dataset                      (layout, pack/push, load_dataset, torch loaders)
      <- evaluation                   (metrics, scoring)
      <- stats                        (dataset statistics, failure analysis)
      <- demo, cli                    (thin layers over all of the above)

The names exported here are the public API. Deliberately internal: anything under a module or
package whose name starts with ``_``, the CLI modules, and helpers not listed in ``__all__``.
"""

from caltennis_data._version import __version__
from caltennis_data.errors import (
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
from caltennis_data.geometry import (
    COURT,
    ITF,
    STANDARD_KEYPOINTS,
    Camera,
    CourtLine,
    CourtModel,
    IntrinsicsPrior,
    focal_px_from_35mm,
    intrinsics_prior,
    load_camera,
    save_camera,
)

__all__ = [
    "__version__",
    # errors
    "CaltennisError", "UsageError", "FormatError", "PredictionError", "DatasetError", "MediaError",
    "ProbeError", "DecodeError", "FrameTimestampError", "CalibrationError", "SyncError", "PrivacyError",
    "ProtocolError", "MissingDependencyError",
    # geometry
    "COURT", "ITF", "STANDARD_KEYPOINTS", "Camera", "CourtLine", "CourtModel", "IntrinsicsPrior",
    "focal_px_from_35mm", "intrinsics_prior", "load_camera", "save_camera",
]

# Each capability adds its public names below, in its own block (imports + __all__ += [...]).
# --- media ---
from caltennis_data.media import (  # noqa: E402
    DecoderBackend, ReaderCache, VideoProbe, VideoReader, get_reader, probe_video, read_audio, write_video,
)

__all__ += ["probe_video", "VideoProbe", "VideoReader", "DecoderBackend", "ReaderCache", "get_reader",
            "write_video", "read_audio"]
# --- synth ---
from caltennis_data.synth import (  # noqa: E402
    PREDICTION_PROFILES, PredictionProfile, SynthResult, Truth, contact_sheet, load_truth, synthesize_predictions,
    synthesize_session,
)

__all__ += ["synthesize_session", "synthesize_predictions", "SynthResult", "PREDICTION_PROFILES", "PredictionProfile",
            "contact_sheet", "load_truth", "Truth"]
# --- protocol ---
from caltennis_data.protocol import (  # noqa: E402
    FINDING_CODES, CameraPlacement, CheckConfig, CheckReport, Finding, Layout, Protocol, check_recording,
    load_check_config, load_protocol,
)

__all__ += ["load_protocol", "Protocol", "Layout", "CameraPlacement", "check_recording", "CheckReport",
            "Finding", "FINDING_CODES", "CheckConfig", "load_check_config"]
# --- calibration ---
from caltennis_data.calibration import CalibrationResult, calibrate_camera, calibrate_recording  # noqa: E402
from caltennis_data.geometry.draw import draw_court_diagram, draw_court_overlay  # noqa: E402

__all__ += ["calibrate_camera", "calibrate_recording", "CalibrationResult", "draw_court_overlay", "draw_court_diagram"]
# --- sync ---
from caltennis_data.sync import (  # noqa: E402
    CameraSync, PairEstimate, PoseTrack, SyncResult, load_sync, pose_pair_offset, save_sync, solve_offsets,
    sync_recording, validate_sync,
)

__all__ += ["CameraSync", "PairEstimate", "PoseTrack", "SyncResult", "load_sync", "pose_pair_offset", "save_sync",
            "solve_offsets", "sync_recording", "validate_sync"]
# --- privacy ---
from caltennis_data.privacy import (  # noqa: E402
    DefaceResult, VerificationRecord, VerifyResult, deface_recording, deface_video, require_verified,
    verify_anonymization,
)

__all__ += ["deface_video", "deface_recording", "verify_anonymization", "require_verified", "DefaceResult",
            "VerifyResult", "VerificationRecord"]
# --- predictions ---
from caltennis_data.predictions import Predictions, load_predictions, save_predictions  # noqa: E402
from caltennis_data.predictions.adapters import from_genmo, from_gvhmr, from_prompthmr, from_tram, from_wham  # noqa: E402
from caltennis_data.predictions.directory import load_prediction_dir  # noqa: E402

__all__ += ["Predictions", "save_predictions", "load_predictions", "load_prediction_dir",
            "from_wham", "from_gvhmr", "from_tram", "from_prompthmr", "from_genmo"]
# --- dataset ---
from caltennis_data.dataset import DatasetRoot, load_dataset, pack_recording, push_dataset  # noqa: E402

# The torch loaders import torch (~2 s), so they load on first attribute access. Other blocks may
# add names to _LAZY (name -> module) rather than define a second __getattr__.
_LAZY: dict[str, str] = globals().get("_LAZY", {})
_LAZY.update({"MultiViewClipDataset": "caltennis_data.dataset.torch_dataset",
              "collate_clips": "caltennis_data.dataset.torch_dataset",
              "IterableClipDataset": "caltennis_data.dataset.iterable"})


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'caltennis_data' has no attribute {name!r}")


__all__ += ["load_dataset", "pack_recording", "push_dataset", "DatasetRoot", "MultiViewClipDataset",
            "collate_clips", "IterableClipDataset"]
# --- evaluation ---
from caltennis_data.evaluation import EvaluationResult, evaluate, evaluate_session  # noqa: E402
from caltennis_data.evaluation.runner import run_model  # noqa: E402

__all__ += ["evaluate", "evaluate_session", "run_model", "EvaluationResult"]
# --- stats ---
from caltennis_data.stats import (  # noqa: E402
    AnalysisResult, DatasetStats, analyze_evaluations, dataset_stats, pose_space_metrics, save_dataset_stats,
)

__all__ += ["dataset_stats", "save_dataset_stats", "DatasetStats", "analyze_evaluations", "AnalysisResult",
            "pose_space_metrics"]
# --- demo ---
from caltennis_data.demo import DemoReport, run_demo  # noqa: E402

__all__ += ["run_demo", "DemoReport"]
