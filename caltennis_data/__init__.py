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
# --- synth ---
# --- protocol ---
# --- calibration ---
# --- sync ---
# --- privacy ---
# --- predictions ---
# --- dataset ---
# --- evaluation ---
# --- stats ---
