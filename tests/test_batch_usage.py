"""Where a batch's time goes: task accounting, the start order, the workers' environment (no Ray)."""

from __future__ import annotations

import hashlib
import threading
import time

from caltennis_data.batch.heap import HUGE_PAGES_TUNABLE, worker_env
from caltennis_data.batch.plan import critical_paths, dispatch_order
from caltennis_data.batch.tasks import TaskSpec
from caltennis_data.batch.usage import TaskUsage


def _burn(seconds: float) -> None:
    """Busy this thread for about ``seconds`` of its own CPU time (hashing releases the GIL)."""
    end = time.thread_time() + seconds
    block = b"x" * (1 << 20)
    while time.thread_time() < end:
        hashlib.sha256(block).digest()


def test_usage_tells_the_task_thread_from_the_library_threads():
    t0 = time.thread_time()
    with TaskUsage() as alone:
        _burn(0.3)
    own = time.thread_time() - t0  # the same thread's CPU, by another clock
    a = alone.figures
    assert abs(a["cpu_task_thread_s"] - own) < 0.05  # /proc ticks are 10 ms
    assert a["cpu_s"] >= a["cpu_task_thread_s"] - 0.02 and a["threads_cpu_ratio"] < 1.3
    assert a["start"] < a["end"] and a["wall_s"] >= a["cpu_task_thread_s"] - 0.05

    stop = threading.Event()

    def helper() -> None:  # a library's pool thread, busy while the task runs
        while not stop.is_set():
            _burn(0.01)

    with TaskUsage() as shared:
        th = threading.Thread(target=helper)
        th.start()
        _burn(0.3)
        stop.set()
        th.join()
    s = shared.figures
    assert s["max_threads"] >= 2
    # the helper ran about as long as the task thread: twice the CPU of the task thread alone
    assert s["cpu_s"] - s["cpu_task_thread_s"] > 0.15 and s["threads_cpu_ratio"] > 1.5
    assert set(s["settings"]) >= {"cpus", "OMP_NUM_THREADS"}


def _spec(key: str, cost: float, needs=(), after=()) -> TaskSpec:
    return TaskSpec(key, "deface", "/r", "s", needs=tuple(needs), after=tuple(after), cost_s=cost)


def test_the_longest_chain_starts_first():
    # session a: a short first step before a long one; session b: one middle-sized step
    a1, a2, b1 = _spec("a1", 1.0), _spec("a2", 10.0, needs=("a1",)), _spec("b1", 5.0)
    c = _spec("c", 0.5, after=("a2", "b1"))  # after both
    plan = [b1, a1, a2, c]
    assert critical_paths(plan) == {"b1": 5.5, "a1": 11.5, "a2": 10.5, "c": 0.5}
    assert [s.key for s in dispatch_order(plan)] == ["a1", "a2", "b1", "c"]
    same = [_spec("x", 2.0), _spec("y", 2.0)]
    assert [s.key for s in dispatch_order(same)] == ["x", "y"]  # ties keep plan order


def test_workers_get_huge_pages_unless_the_caller_chose():
    assert worker_env({}) == {"GLIBC_TUNABLES": HUGE_PAGES_TUNABLE}
    assert worker_env({"GLIBC_TUNABLES": "glibc.malloc.arena_max=2"}) == {
        "GLIBC_TUNABLES": "glibc.malloc.arena_max=2:" + HUGE_PAGES_TUNABLE
    }
    assert worker_env({"GLIBC_TUNABLES": "glibc.malloc.hugetlb=0"}) == {}
