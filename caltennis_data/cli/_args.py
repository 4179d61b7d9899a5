"""Argument types of the ``caltennis`` commands: every flag is checked when it is parsed.

Each name is an ``argparse`` ``type=``: a bad value is a usage error (exit 2) reported by the
parser before the command does any work. Missing input paths are usage errors too. The
``check_*`` functions raise :class:`UsageError` themselves, for outputs whose kind depends on
other arguments (``caltennis deface``) and for checks across arguments.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Callable

from caltennis_data.bounds import check_clip_seconds, check_fps
from caltennis_data.errors import UsageError

__all__ = [
    "fps",
    "clip_seconds",
    "seconds",
    "frame_size",
    "non_negative_int",
    "positive_int",
    "int_in",
    "float_in",
    "existing_dir",
    "existing_file",
    "existing_path",
    "add_radial_distortion",
    "output_dir",
    "output_file",
    "check_output_dir",
    "check_output_file",
    "check_distinct",
]


def _typed(convert: Callable[[str], object], name: str) -> Callable[[str], object]:
    def parse(text: str) -> object:
        try:
            return convert(text)
        except UsageError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"invalid {name} value {text!r}") from None

    parse.__name__ = name  # argparse names the type in its messages
    return parse


def float_in(
    low: float, high: float, *, low_open: bool = True, high_open: bool = False, unit: str = ""
) -> Callable[[str], object]:
    """A finite float within the interval ``(low, high]`` (open/closed ends as given)."""
    lo, hi = "(" if low_open else "[", ")" if high_open else "]"

    def convert(text: str) -> float:
        x = float(text)
        ok = math.isfinite(x) and (x > low if low_open else x >= low) and (x < high if high_open else x <= high)
        if not ok:
            raise UsageError(f"must be within {lo}{low:g}, {high:g}{hi}{unit}, got {text!r}")
        return x

    return _typed(convert, "number")


def int_in(low: int, high: int | None = None) -> Callable[[str], object]:
    """An integer ``>= low`` (and ``<= high`` when given)."""

    def convert(text: str) -> int:
        x = int(text)
        if x < low or (high is not None and x > high):
            bound = f"within [{low}, {high}]" if high is not None else f">= {low}"
            raise UsageError(f"must be an integer {bound}, got {text!r}")
        return x

    return _typed(convert, "integer")


#: A frame or grid rate in Hz, within (0, 1000].
fps = _typed(lambda t: check_fps(float(t), "the rate"), "rate")
#: A clip length in s, within (0, 3600].
clip_seconds = _typed(lambda t: check_clip_seconds(float(t), "the clip length"), "seconds")
#: A recording length in s, within (0, 1 day].
seconds = float_in(0.0, 86400.0, unit=" s")
non_negative_int = int_in(0)
positive_int = int_in(1)


#: Largest side of a frame size given on the command line (8K), pixels.
FRAME_SIDE_MAX = 7680


def _frame_size(text: str) -> tuple[int, int]:
    parts = str(text).lower().split("x")
    if len(parts) != 2:
        raise UsageError(f"size must look like 1920x1080, got {text!r}")
    w, h = int(parts[0]), int(parts[1])
    if not (16 <= w <= FRAME_SIDE_MAX and 16 <= h <= FRAME_SIDE_MAX):
        raise UsageError(f"size must be WIDTHxHEIGHT with each side within [16, {FRAME_SIDE_MAX}], got {text!r}")
    return w, h


#: A frame size ``WIDTHxHEIGHT`` in pixels, each side within [16, 7680].
frame_size = _typed(_frame_size, "size")


def _path(kind: str, test: Callable[[Path], bool]) -> Callable[[str], object]:
    def convert(text: str) -> str:
        p = Path(text)
        if not p.exists():
            raise UsageError(f"{text}: no such {kind}")
        if not test(p):
            raise UsageError(f"{text}: not a {kind}")
        return text

    return _typed(convert, kind)


#: An existing folder / file / either (missing input is a usage error, exit 2).
existing_dir = _path("folder", Path.is_dir)
existing_file = _path("file", Path.is_file)
existing_path = _path("file or folder", lambda p: True)


def _output(kind: str, bad: Callable[[Path], bool]) -> Callable[[str], str]:
    def convert(text: str) -> str:
        p = Path(text)
        if bad(p):
            other = "folder" if kind == "file" else "file"
            raise UsageError(f"{text} is an existing {other}; expected a {kind} to write")
        for parent in p.absolute().parents:
            if parent.exists():
                if not parent.is_dir():
                    raise UsageError(f"{text}: {parent} is a file, so nothing can be written under it")
                break
        return text

    return convert


#: Raise UsageError unless the path can be written as a folder (absent or a folder, under folders)
#: or as a file (absent or a file, under folders); for outputs whose kind depends on other arguments.
check_output_dir = _output("folder", lambda p: p.exists() and not p.is_dir())
check_output_file = _output("file", lambda p: p.is_dir())
#: A folder to write (absent or an existing folder, never an existing file).
output_dir = _typed(check_output_dir, "output folder")
#: A file to write (absent or an existing file, never a folder).
output_file = _typed(check_output_file, "output file")


def check_distinct(paths: list[str], option: str) -> None:
    """Refuse the same path given twice to ``option`` (it would be counted twice)."""
    seen: dict[Path, str] = {}
    for text in paths:
        real = Path(text).resolve()
        if real in seen:
            raise UsageError(f"{option} {text} is given twice (also as {seen[real]}); each folder once")
        seen[real] = text


def add_radial_distortion(p) -> None:
    """``--radial-distortion`` of ``calibrate`` and ``calibrate-view`` (``CalibrationSettings.radial_distortion``)."""
    p.add_argument(
        "--radial-distortion",
        action="store_true",
        help="also fit radial distortion (k1, k2), kept only when it lowers the residuals of held-out court "
        "lines (docs/calibration.md; off by default)",
    )
