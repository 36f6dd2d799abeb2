"""The one executor: worker counts, ordered results on any number of workers and start
methods, a callback per finished job, picklable jobs checked up front, threads limited."""

from __future__ import annotations

import os
from functools import partial

import pytest
import torch  # loaded before the jobs run, as a torch job's own module loads it

from mimetic.core.executor import LocalExecutor, check_picklable, limit_threads, worker_count


def test_a_requested_count_is_kept_and_zero_means_one_per_usable_core(
        monkeypatch: pytest.MonkeyPatch) -> None:
    assert worker_count(3) == 3
    if hasattr(os, "sched_getaffinity"):
        assert worker_count(0) == len(os.sched_getaffinity(0))
    monkeypatch.delattr(os, "sched_getaffinity", raising=False)  # macOS, Windows
    monkeypatch.setattr(os, "cpu_count", lambda: 6)
    assert worker_count(0) == 6
    monkeypatch.setattr(os, "cpu_count", lambda: None)
    assert worker_count(0) == 1


def _square(value: int) -> int:
    return value * value


def _threads(_: int) -> tuple[int, int]:
    from threadpoolctl import threadpool_info

    return torch.get_num_threads(), max(p["num_threads"] for p in threadpool_info())


@pytest.mark.parametrize("workers,start", [(1, "fork"), (2, "fork"), (2, "spawn")])
def test_results_keep_the_jobs_order_and_each_is_reported_as_it_finishes(
        workers: int, start: str) -> None:
    jobs = list(range(7))
    seen: dict[int, int] = {}
    out = LocalExecutor(workers, start).map(  # type: ignore[arg-type]
        _square, jobs, "squares", progress=False, on_result=seen.__setitem__)
    assert out == [v * v for v in jobs]
    assert seen == {v: v * v for v in jobs}


def test_jobs_run_with_one_torch_and_blas_thread() -> None:
    for workers in (1, 2):
        assert set(LocalExecutor(workers).map(_threads, [0, 1], progress=False)) == {(1, 1)}


def test_a_closure_is_refused_before_any_worker_starts() -> None:
    offset = 3
    with pytest.raises(TypeError, match="module-level function"):
        LocalExecutor(2).map(lambda v: v + offset, [1, 2], progress=False)
    with pytest.raises(TypeError, match=r"jobs\[1\]"):
        check_picklable(_square, [1, lambda: 0])
    check_picklable(partial(_square), [1, 2])  # a partial of a module function is plain


def test_limit_threads_restores_the_callers_threads() -> None:
    before = torch.get_num_threads()
    with limit_threads(1):
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before
    with pytest.raises(ValueError, match="threads"):
        LocalExecutor(1, threads=0)


def test_a_study_without_torch_does_not_load_it() -> None:
    import subprocess
    import sys

    code = ("import sys\nfrom mimetic.core.executor import LocalExecutor\n"
            "LocalExecutor(1).map(abs, [-1, 2], progress=False)\nprint('torch' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "False"


def test_a_torch_imported_inside_the_block_starts_with_one_thread() -> None:
    import subprocess
    import sys

    code = ("import os\nfrom mimetic.core.executor import limit_threads\n"
            "with limit_threads(1):\n    import torch\n    inside = torch.get_num_threads()\n"
            "print(inside, 'OMP_NUM_THREADS' in os.environ)")
    environment = {k: v for k, v in __import__("os").environ.items()
                   if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, env=environment)
    assert done.stdout.split() == ["1", "False"]
