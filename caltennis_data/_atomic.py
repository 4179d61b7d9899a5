"""Atomic file writes: write under a temporary name beside the target, then rename into place.

An interrupted or failed write never leaves a partial file under the final name, and a reader
never sees a half-written one (``os.replace`` is atomic on one file system). Every output file of
this package goes through here.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from caltennis_data.units import Pathlike

__all__ = ["atomic_path", "write_text_atomic", "write_bytes_atomic"]


def temporary_sibling(path: Path) -> Path:
    """``dir/.stem.tmp-PID.suffix``: hidden, unique per process, same suffix as ``path``.

    The suffix is kept because some writers pick the format from it (matplotlib, OpenCV, pyarrow).
    """
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


@contextmanager
def atomic_path(path: Pathlike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it is renamed to ``path``, on error removed.

    The parent folder is created. Example::

        with atomic_path(out / "plot.png") as tmp:
            fig.savefig(tmp)
    """
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_sibling(final)
    try:
        yield tmp
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text_atomic(path: Pathlike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes_atomic(path: Pathlike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
