"""Where a task's time goes: its wall and CPU time, and the threads its libraries ran.

:class:`TaskUsage` measures one piece of work in the process that runs it (a Ray task in a
worker, or a whole single command in the benchmark), as a ``with`` block::

    with TaskUsage() as usage:
        ...
    usage.as_dict()   # {"start", "end", "wall_s", "cpu_s", "cpu_task_thread_s", ...}

Figures (Linux; elsewhere the thread figures are None):

* ``start``/``end``: wall clock (``time.time()``, seconds since the epoch, so tasks of
  different worker processes share one time line); ``wall_s`` their difference.
* ``cpu_s``: CPU time of the whole process over the block (``getrusage(RUSAGE_SELF)``, user +
  system, every thread, also threads that ended inside the block), and its parts
  ``cpu_user_s``, ``cpu_system_s`` (the kernel's: mostly page faults of large buffers,
  ``minor_faults``); ``cpu_children_s``: of child processes that ended inside it.
* ``cpu_task_thread_s``: CPU time of the thread that ran the block (``/proc/self/task/<tid>``);
  ``cpu_s - cpu_task_thread_s`` is what the libraries' own threads (onnxruntime's intra-op
  pool, x264's frame and look-ahead threads, FFmpeg's decoder threads, OpenCV's and BLAS's
  pools) and the worker's background threads did. ``threads_cpu_ratio`` = ``cpu_s /
  cpu_task_thread_s``: 1.0 for single-threaded work, up to the number of busy threads for
  parallel work. Unlike ``cpu_s / wall_s`` it does not depend on the load of the machine.
* ``max_threads``: most threads alive in the process, sampled every :data:`SAMPLE_SECONDS`.
* ``settings``: :func:`thread_settings` at the end of the block.

The measurement costs one sampling thread that reads ``/proc/self/task`` ten times a second.
"""

from __future__ import annotations

import os
import resource
import sys
import threading
import time
from typing import Any

from caltennis_data._threads import THREAD_ENV, cpu_budget

__all__ = ["TaskUsage", "thread_settings", "SAMPLE_SECONDS", "THREAD_ENV"]

#: How often the number of live threads is sampled, seconds.
SAMPLE_SECONDS = 0.1
_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _rusage() -> tuple[resource.struct_rusage, resource.struct_rusage]:
    return resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)


def _thread_cpu(tid: int) -> float | None:
    """User + system CPU seconds of one thread of this process (Linux ``/proc``), else None."""
    try:
        with open(f"/proc/self/task/{tid}/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[1].split()  # the name in parentheses may hold spaces
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / _TICK  # fields 14, 15 of proc(5): utime, stime


def _n_threads() -> int | None:
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return None


def thread_settings() -> dict[str, Any]:
    """The thread settings this process's libraries have now.

    ``cpus`` (the CPUs this process may run on), ``cpu_budget`` (the CPUs its thread pools are
    sized to, :func:`caltennis_data._threads.cpu_limit`; None: the libraries' own defaults), the
    :data:`THREAD_ENV` variables (a batch sets them to a task's ``num_cpus`` in its workers), ``opencv_threads``
    (``cv2.getNumThreads()``, when OpenCV is loaded) and the BLAS/OpenMP pools threadpoolctl
    finds (when it is installed). onnxruntime's and x264's pools are sized by their callers
    (``num_threads`` of CenterFace; ``encode_threads`` of ``deface_video``), not here.
    """
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count()
    out: dict[str, Any] = {"cpus": cpus, "cpu_budget": cpu_budget(), **{k: os.environ.get(k) for k in THREAD_ENV}}
    cv2 = sys.modules.get("cv2")
    if cv2 is not None:
        out["opencv_threads"] = int(cv2.getNumThreads())
    from threadpoolctl import threadpool_info

    pools = {}
    for p in threadpool_info():
        pools[f"{p.get('user_api')}:{p.get('internal_api')}"] = p.get("num_threads")
    out["pools"] = pools
    return out


class TaskUsage:
    """Wall and CPU time and thread use of a ``with`` block (see the module docstring)."""

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._sampler: threading.Thread | None = None
        self.max_threads: int | None = None
        self.figures: dict[str, Any] = {}

    def _sample(self) -> None:
        while not self._stop.wait(SAMPLE_SECONDS):
            n = _n_threads()
            if n is not None:
                self.max_threads = max(self.max_threads or 0, n - 1)  # not counting the sampler

    def __enter__(self) -> "TaskUsage":
        self._tid = threading.get_native_id()
        self.max_threads = _n_threads()
        self._sampler = threading.Thread(target=self._sample, name="caltennis-usage", daemon=True)
        self._sampler.start()
        self._start = time.time()
        self._ru0, self._kids0 = _rusage()
        self._thread0 = _thread_cpu(self._tid)
        return self

    def __exit__(self, *exc: object) -> None:
        ru1, kids1 = _rusage()
        thread1 = _thread_cpu(self._tid)
        end = time.time()
        self._stop.set()
        if self._sampler is not None:
            self._sampler.join()
        user, system = ru1.ru_utime - self._ru0.ru_utime, ru1.ru_stime - self._ru0.ru_stime
        cpu = user + system
        task_thread = None if thread1 is None or self._thread0 is None else thread1 - self._thread0
        self.figures = {
            "start": self._start,
            "end": end,
            "wall_s": end - self._start,
            "cpu_s": cpu,
            "cpu_user_s": user,
            "cpu_system_s": system,
            "minor_faults": ru1.ru_minflt - self._ru0.ru_minflt,
            "cpu_children_s": (kids1.ru_utime + kids1.ru_stime) - (self._kids0.ru_utime + self._kids0.ru_stime),
            "cpu_task_thread_s": task_thread,
            "threads_cpu_ratio": cpu / task_thread if task_thread else None,
            "max_threads": self.max_threads,
            "settings": thread_settings(),
        }

    def as_dict(self) -> dict[str, Any]:
        """The figures, rounded for a report (times to 1 ms)."""
        return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in self.figures.items()}
