"""One finding of ``caltennis check``: a code from the table, a severity, where, what, and what to do."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping

from caltennis_data.protocol.codes import SEVERITIES, code_info

__all__ = ["Finding", "make_finding", "FINDING_TYPE"]

FINDING_TYPE = "caltennis.finding"


@dataclass(frozen=True)
class Finding:
    """A rule a recording breaks (or a fact worth recording).

    Attributes:
        code: Stable UPPER_SNAKE code of :data:`~caltennis_data.protocol.codes.FINDING_CODES`.
        severity: ``error``, ``warning``, ``info``, or ``ignore`` (set only by an overrides file).
        message: What was found, with the measured and the expected value.
        camera: Camera id the finding concerns, or None for the whole recording.
        file: Path relative to the recording folder, or None.
        start_s: Start of the time range concerned, in the camera's PTS seconds, or None.
        end_s: End of that time range, or None.
        suggestion: What to do about it (defaults to the code table's suggestion).
        measured: The measured value (JSON-able), or None.
        expected: The expected value or range (JSON-able), or None.
        default_severity: The code table's severity, kept when an override changed ``severity``.

    Example:
        >>> f = make_finding("VIDEO_FPS_MISMATCH", "average 30.00 fps, expected 60 +- 0.5",
        ...                  camera="W_01", file="W_01.mov", measured=30.0, expected=60.0)
        >>> f.severity, f.is_error
        ('error', True)
    """

    code: str
    severity: str
    message: str
    camera: str | None = None
    file: str | None = None
    start_s: float | None = None
    end_s: float | None = None
    suggestion: str = ""
    measured: Any = None
    expected: Any = None
    default_severity: str = ""

    def __post_init__(self) -> None:
        info = code_info(self.code)  # raises for an undocumented code
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity must be one of {SEVERITIES}, got {self.severity!r}")
        if not self.default_severity:
            object.__setattr__(self, "default_severity", info.severity)

    @property
    def group(self) -> str:
        """The check group of the code."""
        return code_info(self.code).group

    @property
    def is_error(self) -> bool:
        return self.severity == "error"

    def __str__(self) -> str:
        """One line: ``ERROR CODE camera: message``."""
        where = f" {self.camera}" if self.camera else ""
        return f"{self.severity.upper()} {self.code}{where}: {self.message}"

    def with_severity(self, severity: str) -> "Finding":
        """A copy with another severity (``default_severity`` is kept)."""
        return replace(self, severity=severity)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (see docs/checker.md, "JSON report")."""
        return {
            "code": self.code,
            "severity": self.severity,
            "default_severity": self.default_severity,
            "group": self.group,
            "camera": self.camera,
            "file": self.file,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "message": self.message,
            "suggestion": self.suggestion,
            "measured": self.measured,
            "expected": self.expected,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Finding":
        known = {
            "code",
            "severity",
            "message",
            "camera",
            "file",
            "start_s",
            "end_s",
            "suggestion",
            "measured",
            "expected",
            "default_severity",
        }
        return cls(**{k: v for k, v in d.items() if k in known})


def make_finding(
    code: str,
    message: str,
    *,
    camera: str | None = None,
    file: str | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    suggestion: str | None = None,
    measured: Any = None,
    expected: Any = None,
) -> Finding:
    """A finding with the code table's default severity and suggestion (``suggestion`` overrides it)."""
    info = code_info(code)
    return Finding(
        code=code,
        severity=info.severity,
        message=message,
        camera=camera,
        file=file,
        start_s=start_s,
        end_s=end_s,
        suggestion=info.suggestion if suggestion is None else suggestion,
        measured=_plain(measured),
        expected=_plain(expected),
    )


def _plain(value: Any) -> Any:
    """numpy scalars/arrays and tuples to JSON-able Python values."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value
