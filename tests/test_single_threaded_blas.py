"""single_threaded_blas: BLAS on one thread inside the context, the thread count restored after."""

import numpy as np
import threadpoolctl

from caltennis_data._workers import single_threaded_blas


def _blas_threads() -> list[int]:
    return [p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"]


def test_blas_runs_on_one_thread_inside_and_is_restored_after():
    before = _blas_threads()
    assert before, "numpy's BLAS is not visible to threadpoolctl"
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):  # a known count to come back to
        outer = _blas_threads()
        with single_threaded_blas():
            assert _blas_threads() == [1] * len(outer)
            a = np.random.default_rng(0).random((200, 200))
            inside = a @ a  # BLAS still works
        assert _blas_threads() == outer
    assert np.allclose(inside, a @ a)
    assert _blas_threads() == before
