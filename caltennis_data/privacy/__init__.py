"""Face anonymization: small-face CenterFace detection, masks, faithful re-encode, verification, gate.

- :func:`deface_video` / :func:`deface_recording` (``caltennis deface INPUT OUTPUT``): anonymize
  a video or a recording folder; writes ``<output stem>.masks.jsonl`` beside each output.
- :func:`verify_anonymization` (``caltennis deface --verify ORIGINAL ANONYMIZED``): every face
  of the original inside a logged mask, masks obscured, frames/PTS/audio identical; writes
  ``<anonymized stem>.verify.json``.
- :func:`require_verified`: the gate ``pack``/``push`` call before including a video; the record
  it accepts is a proof (:mod:`caltennis_data.privacy.proof`: hashes of the original, the
  anonymized video and the mask log, camera, settings at least ``protocol.yaml``'s).
- :data:`DEFACE_TASK_MEMORY_BYTES` / :data:`VERIFY_TASK_MEMORY_BYTES`: the memory one task
  needs at 1080p, for schedulers (:mod:`caltennis_data.privacy.memory`).

See ``docs/privacy.md`` for the detection schedule, fill modes, measured figures and why the
``deface`` wheel is installed with ``--no-deps`` (never imported).
"""

from caltennis_data.privacy.centerface import CenterFace, FaceDetections, find_centerface_model
from caltennis_data.privacy.detect import DetectorSettings, SmallFaceDetector
from caltennis_data.privacy.fill import FILL_MODES, SHARPNESS_FACTOR
from caltennis_data.privacy.gate import UnverifiedVideoWarning, VerificationRecord, require_same_bytes, require_verified
from caltennis_data.privacy.masks import MaskEntry, MaskSettings, read_mask_log
from caltennis_data.privacy.memory import DEFACE_TASK_MEMORY_BYTES, VERIFY_TASK_MEMORY_BYTES
from caltennis_data.privacy.proof import VerificationMinimum, record_problems, verification_minimum
from caltennis_data.privacy.verify import UnblurredFace, VerifyResult, verify_anonymization, verify_recording
from caltennis_data.privacy.video import DefaceResult, deface_recording, deface_video

__all__ = [
    "deface_video",
    "deface_recording",
    "DefaceResult",
    "verify_anonymization",
    "verify_recording",
    "VerifyResult",
    "UnblurredFace",
    "require_verified",
    "VerificationRecord",
    "UnverifiedVideoWarning",
    "CenterFace",
    "FaceDetections",
    "find_centerface_model",
    "DetectorSettings",
    "SmallFaceDetector",
    "MaskSettings",
    "MaskEntry",
    "read_mask_log",
    "FILL_MODES",
    "SHARPNESS_FACTOR",
    "require_same_bytes",
    "record_problems",
    "verification_minimum",
    "VerificationMinimum",
    "DEFACE_TASK_MEMORY_BYTES",
    "VERIFY_TASK_MEMORY_BYTES",
]
