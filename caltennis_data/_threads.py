"""One CPU budget for every thread pool this process starts: :func:`cpu_limit`.

Without a budget (the single commands) each library sizes its own pools from the machine's
cores, as it always did: FFmpeg's decoders run frame threads (``thread_type="AUTO"``), OpenCV
and the BLAS/OpenMP libraries one thread per core. A batch task declares N CPUs to Ray
(:mod:`caltennis_data.batch`) and runs inside ``cpu_limit(N)``, so that what it uses is what it
declared (a 1080p ``deface`` used ~1.5 cores with the pools sized by the machine,
``benchmarks/results/batch.md``):

* video decoders opened in the block get at most N threads (:func:`decoder_threads` for the
  :class:`~caltennis_data.media.decode.VideoReader`, :func:`configure_decoder` for a PyAV
  stream opened directly); decoded frames do not depend on the decoder's thread count;
* OpenCV's pool is set to N (``cv2.setNumThreads``) and the BLAS/OpenMP pools already loaded are
  limited to N (threadpoolctl), both put back at the end;
* :func:`thread_env` gives the environment variables that size OpenMP, MKL, OpenBLAS and numexpr
  when a library loads; they are read once per process, so they go into the environment a
  worker process starts with (Ray's ``runtime_env``), not here.

Pools whose thread count changes what they compute are not sized here but by their callers'
arguments, recorded with the output: x264's (``encode_threads`` of
:func:`caltennis_data.privacy.video.deface_video`; its bytes depend on it) and onnxruntime's
(``num_threads`` of CenterFace).

The budget belongs to the process (as OpenCV's and OpenMP's pools do): one block at a time,
on the thread that runs the task.
"""

from __future__ import annotations

import importlib.util
from contextlib import ExitStack, contextmanager
from typing import Any, Iterator

__all__ = ["cpu_limit", "cpu_budget", "decoder_threads", "configure_decoder", "thread_env", "THREAD_ENV"]

#: Environment variables that size the thread pools of OpenMP, MKL, OpenBLAS and numexpr.
THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")

_budget: int | None = None


def cpu_budget() -> int | None:
    """The CPUs the current :func:`cpu_limit` block may use, or None outside one."""
    return _budget


def decoder_threads(requested: int = 0) -> int:
    """Decoder threads to open a decoder with: ``requested`` (0 = automatic), at most the budget."""
    if _budget is None:
        return requested
    return _budget if requested <= 0 else min(requested, _budget)


def configure_decoder(stream: Any) -> None:
    """Set the threads of a PyAV video stream before its first decode: FFmpeg's automatic frame
    threads without a budget, at most the budget inside :func:`cpu_limit`."""
    stream.thread_type = "AUTO"
    n = decoder_threads(0)
    if n:
        stream.codec_context.thread_count = n


def thread_env(n: int) -> dict[str, str]:
    """The :data:`THREAD_ENV` variables for a process that may use ``n`` CPUs."""
    return dict.fromkeys(THREAD_ENV, str(int(n)))


@contextmanager
def cpu_limit(n: int) -> Iterator[None]:
    """Run the block with this process's thread pools sized to ``n`` CPUs (module docstring).

    Raises:
        ValueError: ``n`` < 1.
    """
    global _budget
    n = int(n)
    if n < 1:
        raise ValueError(f"a CPU budget must be >= 1, got {n}")
    before = _budget
    _budget = n
    with ExitStack() as undo:
        if importlib.util.find_spec("cv2") is not None:
            import cv2

            previous = cv2.getNumThreads()
            cv2.setNumThreads(n)
            undo.callback(cv2.setNumThreads, previous)
        from threadpoolctl import threadpool_limits

        undo.enter_context(threadpool_limits(limits=n))
        undo.callback(_restore, before)
        yield


def _restore(before: int | None) -> None:
    global _budget
    _budget = before
