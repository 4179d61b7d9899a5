"""Process pools whose workers never outlive the process that started them.

Every process pool of the package comes from :func:`worker_pool`. Each worker

* becomes the leader of its own process group (``os.setpgid(0, 0)``), so a terminal's Ctrl-C
  reaches only the parent, which then ends the workers, and killing a worker's group also
  ends any process the worker started itself (an encoder, a decoder helper);
* runs a daemon thread that checks every :data:`PARENT_POLL_S` seconds whether its parent is
  still the process that created the pool (``os.getppid()``); when the parent died (even by
  ``SIGKILL``, which runs no clean-up), the worker exits at once with status 1 instead of
  finishing its job for nobody and lingering.

When the ``with`` block is left by an exception (``KeyboardInterrupt`` included), the parent
cancels the queued jobs and kills every worker's process group instead of waiting for the
running jobs to finish.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import AbstractContextManager, contextmanager
from typing import Iterator

__all__ = ["worker_pool", "single_threaded_blas", "PARENT_POLL_S"]


def single_threaded_blas() -> AbstractContextManager:
    """A context in which BLAS (numpy's, scipy's) runs on one thread; the thread count is restored after.

    For code of many small matrix products, where BLAS threads cost more CPU than they save: a
    court calibration at 1080p spent a fifth to a third of its CPU time in OpenBLAS's second
    thread (2 cores, shared), for identical results.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


#: How often a worker checks that its parent is alive, seconds.
PARENT_POLL_S = 0.5


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(1)  # the parent is gone: nobody will read the result


def _worker_init(parent_pid: int) -> None:
    try:
        os.setpgid(0, 0)
    except OSError:  # pragma: no cover - not permitted (e.g. already a session leader)
        pass
    if os.getppid() != parent_pid:  # the parent died while this worker started
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="caltennis-parent-watch", daemon=True).start()


def _kill_workers(procs) -> None:
    for proc in procs:
        pid = getattr(proc, "pid", None)
        if not pid:
            continue
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            try:
                proc.kill()
            except Exception:  # noqa: BLE001 - already gone
                pass


@contextmanager
def worker_pool(max_workers: int, *, start_method: str = "spawn") -> Iterator[ProcessPoolExecutor]:
    """A :class:`ProcessPoolExecutor` of ``max_workers`` workers that die with their parent.

    Args:
        max_workers: Worker processes.
        start_method: ``"spawn"`` (default: safe with onnxruntime/OpenCV thread pools) or ``"fork"``.
    """
    pool = ProcessPoolExecutor(
        max_workers=max_workers,
        mp_context=multiprocessing.get_context(start_method),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        yield pool
    except BaseException:
        procs = list((getattr(pool, "_processes", None) or {}).values())  # gone after shutdown
        pool.shutdown(wait=False, cancel_futures=True)
        _kill_workers(procs)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
