"""The contributor's tools the checker may use, passed in as one typed record.

The checker sits below calibration, sync and privacy in the import direction
(``caltennis_data/__init__.py``), so it never imports them: a caller above them builds a
:class:`CheckTools` (:func:`caltennis_data.checking.default_tools` wires the shipped ones) and
passes it to :func:`~caltennis_data.protocol.checker.check_recording`. A tool left out is
reported as ``CHECK_UNAVAILABLE`` where the checker would have used it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

from caltennis_data.errors import CaltennisError
from caltennis_data.geometry import Camera
from caltennis_data.sync_file import SyncResult

__all__ = ["CheckTools", "PrivacyProof", "Calibrate", "Synchronize"]

#: ``calibrate(recording, cameras)``: camera id -> its calibration (with the quality fields in
#: ``Camera.quality``) or the error it failed with; writes nothing into the recording.
Calibrate = Callable[[Path, Sequence[str]], Mapping[str, "Camera | CaltennisError"]]
#: ``synchronize(recording)``: the recording's clocks; writes nothing into the recording.
Synchronize = Callable[[Path], SyncResult]


@dataclass(frozen=True)
class PrivacyProof:
    """How to check that a verification record proves an anonymized video.

    Attributes:
        record_type: The ``type`` of a verification record.
        sha256_file: sha256 (hex) of a file's bytes.
        record_problems: ``record_problems(record, video_sha256=, camera_id=, mask_log_sha256=)``:
            every reason the record does not prove the video verified (empty when it does).
    """

    record_type: str
    sha256_file: Callable[[Path], str]
    record_problems: Callable[..., list[str]]


@dataclass(frozen=True)
class CheckTools:
    """The tools of one check run (each optional).

    Attributes:
        calibrate: Calibrates cameras without a ``calib/<camera>.json`` (full mode only).
        synchronize: Synchronizes a recording without ``sync.json`` (full mode only).
        privacy: Proves verification records (their hashes and settings).
    """

    calibrate: Calibrate | None = None
    synchronize: Synchronize | None = None
    privacy: PrivacyProof | None = None
