"""The exception tree of caltennis-data.

Every error the library raises on bad input is a :class:`CaltennisError`. Messages say what was
wrong, the value found, and what to do about it, and name the file, camera or field involved.

    CaltennisError
    ├── UsageError            a call or command line that cannot be carried out as asked
    ├── FormatError           a file or record that does not follow its documented format
    │   ├── PredictionError   a prediction file (evaluation input) that is invalid
    │   └── DatasetError      a dataset root whose layout, card or metadata is invalid
    ├── MediaError            a video or audio file that cannot be probed or decoded
    │   ├── ProbeError
    │   ├── DecodeError
    │   └── FrameTimestampError   a requested time or index the video does not have
    ├── CalibrationError      a camera could not be calibrated (says why)
    ├── SyncError             cameras could not be synchronized (says why)
    ├── PrivacyError          a video without a passing face-anonymization verification
    ├── ProtocolError         a recording that breaks the capture protocol in a blocking way
    ├── MissingDependencyError  an optional package that is not installed
    └── BusyError             another caltennis process holds the lock of the same root or output

Each class carries the CLI exit code it maps to (:attr:`CaltennisError.exit_code`, see
:mod:`caltennis_data.cli.main`): data problems exit 1, usage problems exit 2, and what stopped a
command from finishing (a missing dependency, a lock another process held too long) exits 3.
"""

from __future__ import annotations

__all__ = [
    "CaltennisError",
    "UsageError",
    "FormatError",
    "PredictionError",
    "DatasetError",
    "MediaError",
    "ProbeError",
    "DecodeError",
    "FrameTimestampError",
    "CalibrationError",
    "SyncError",
    "PrivacyError",
    "ProtocolError",
    "MissingDependencyError",
    "BusyError",
]


class CaltennisError(Exception):
    """Base class of every error caltennis-data raises on purpose."""

    #: The ``caltennis`` exit code for this kind of error.
    exit_code: int = 1


class UsageError(CaltennisError, ValueError):
    """A call or command line that cannot be carried out as asked (CLI exit code 2)."""

    exit_code = 2


class FormatError(CaltennisError, ValueError):
    """A file or record that does not follow its documented format."""


class PredictionError(FormatError):
    """A prediction file given to the evaluation that is invalid."""


class DatasetError(FormatError):
    """A dataset root whose layout, card or metadata is invalid."""


class MediaError(CaltennisError):
    """A video or audio file that cannot be probed or decoded."""


class ProbeError(MediaError):
    """Probing a media file failed (missing, empty, not a video, corrupt)."""


class DecodeError(MediaError):
    """Decoding frames failed, or a decoder returned something other than what was asked."""


class FrameTimestampError(DecodeError, IndexError):
    """A frame index or timestamp that the video does not have.

    The message names the file, the queried value, the nearest value found, and a likely cause.
    """


class CalibrationError(CaltennisError):
    """A camera could not be calibrated; the message says why and what would help."""

    def reason(self, who: str) -> str:
        """Why, in short: the message without its ``who: `` prefix and without the advice (what
        follows its first "; " outside parentheses)."""
        text = str(self).removeprefix(f"{who}: ")
        depth = 0
        for i, ch in enumerate(text):
            depth += (ch == "(") - (ch == ")")
            if depth == 0 and text.startswith("; ", i):
                return text[:i]
        return text


class SyncError(CaltennisError):
    """Cameras could not be synchronized; the message says why."""


class PrivacyError(CaltennisError):
    """A video that has no passing face-anonymization verification where one is required."""


class ProtocolError(CaltennisError):
    """A recording that breaks the capture protocol in a way that blocks the requested step."""


class MissingDependencyError(CaltennisError, ImportError):
    """An optional package needed for the requested step is not installed (CLI exit code 3)."""

    exit_code = 3


class BusyError(CaltennisError):
    """Another caltennis process is writing the same dataset root or output and did not finish in
    time (CLI exit code 3: the command could not run; nothing was written)."""

    exit_code = 3
