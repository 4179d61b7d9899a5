"""The environment of the batch's Ray workers: large buffers on huge pages (glibc).

CenterFace's largest passes run without onnxruntime's memory arena (that is deface's memory
bound, :mod:`caltennis_data.privacy.memory`), so every inference allocates and frees activations
of hundreds of MB. glibc serves an allocation above its mmap threshold with a fresh ``mmap``
and gives it back with ``munmap``: every inference faults in, and the kernel zeroes, every 4 KiB
page of those buffers again. Measured in one process on a 1920x1080, 10-frame video
(``deface_video``, one thread, load ~20): 1.55 M minor page faults, 4.5 s of its 12.1 s CPU
time in the kernel. With glibc's ``glibc.malloc.hugetlb=1`` tunable, malloc asks for
transparent huge pages (``madvise(MADV_HUGEPAGE)``) on those mappings: 46 k faults, 2.0 s in the
kernel, the same peak RSS (1.26 GB) and the same output bytes (``benchmarks/results/batch.md``).
(Turning ``mmap`` off or keeping the heap instead saved more kernel time but raised the peak
RSS of a worker over three tasks to 2.0 GB, past the 2 GB a task declares: not used.)

The tunable is read when a process starts, so it is given to the workers' environment
(Ray's ``runtime_env``, merged with a job's own); it changes where memory pages come from, never
what is computed. Without transparent huge pages (``/sys/kernel/mm/transparent_hugepage/enabled``
``never``) or with another C library it has no effect.
"""

from __future__ import annotations

import os
from typing import Mapping

__all__ = ["worker_env", "HUGE_PAGES_TUNABLE"]

#: The glibc tunable that puts malloc's large mappings on transparent huge pages.
HUGE_PAGES_TUNABLE = "glibc.malloc.hugetlb=1"


def worker_env(environ: Mapping[str, str] = os.environ) -> dict[str, str]:
    """The environment variables a batch worker starts with (added to the caller's tunables)."""
    current = environ.get("GLIBC_TUNABLES", "")
    if "glibc.malloc.hugetlb=" in current:
        return {}  # the caller chose
    return {"GLIBC_TUNABLES": f"{current}:{HUGE_PAGES_TUNABLE}" if current else HUGE_PAGES_TUNABLE}
