"""One executor for every fan-out: independent jobs on worker processes, in order, with a
progress bar and a callback as each job finishes.

A job is a picklable, module-level function applied to plain inputs (configs, arrays, seeds;
no closures, no open environments), so it runs the same in this process, in a forked or a
spawned worker, or on another backend behind the same interface. :class:`LocalExecutor`
checks that the function and every job pickle before it starts any worker, and names the
job that does not. Results keep the jobs' order, so a run gives the same figures on any
number of workers.

``on_result(index, result)`` is called in the calling process as each job finishes (in
completion order): a study saves each finished cell there, so a killed study loses only
the jobs in flight.

Workers run with ``threads`` torch and BLAS threads each (:func:`limit_threads`), so two
workers on two cores do not oversubscribe them.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, TypeVar

from tqdm.auto import tqdm

Job = TypeVar("Job")
Result = TypeVar("Result")
StartMethod = Literal["fork", "spawn", "forkserver"]


def worker_count(requested: int) -> int:
    """``requested`` worker processes, or for 0 one per CPU core this process may use."""
    if requested:
        return requested
    if hasattr(os, "sched_getaffinity"):  # Linux: the cores this process is allowed
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""Read by OpenMP, MKL and OpenBLAS when they load (torch's OpenMP pool: at ``import torch``)."""


@contextlib.contextmanager
def limit_threads(threads: int = 1) -> Iterator[None]:
    """Run the block with ``threads`` torch intra-op threads and ``threads`` BLAS/OpenMP
    threads (threadpoolctl), restoring the caller's after.

    One thread per process is what reinforcement-learning loops and small networks want on a
    CPU (SAC is 8x slower with two torch threads than with one), and what a benchmark needs
    for CPU times that compare. A study that never uses torch (the tabular ones) does not
    load it: where torch is not imported yet, the block sets ``OMP_NUM_THREADS`` and friends,
    so a torch imported inside it starts with ``threads`` threads (and keeps them)."""
    from threadpoolctl import threadpool_limits

    if threads < 1:
        raise ValueError(f"threads: expected >= 1, got {threads}")
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update({name: str(threads) for name in THREAD_VARIABLES})
    torch: Any = sys.modules.get("torch")
    previous = torch.get_num_threads() if torch is not None else None
    if torch is not None:
        torch.set_num_threads(threads)
    try:
        with threadpool_limits(limits=threads):
            yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        if torch is not None and previous is not None:
            torch.set_num_threads(previous)


class Executor(Protocol):
    """What a fan-out needs: ``map`` in order, with a callback per finished job."""

    @property
    def workers(self) -> int:
        """Processes (or remote workers) jobs are spread over."""
        ...

    def map(self, function: Callable[[Job], Result], jobs: Sequence[Job], desc: str = "",
            progress: bool = True,
            on_result: Callable[[int, Result], None] | None = None) -> list[Result]:
        """``[function(job) for job in jobs]``; ``on_result(i, result)`` as each finishes."""
        ...


def _run_limited(arguments: tuple[Callable[[Any], Any], int, int, Any]) -> tuple[int, Any]:
    function, threads, index, job = arguments
    with limit_threads(threads):
        return index, function(job)


def check_picklable(function: Callable[..., Any], jobs: Sequence[Any]) -> None:
    """Raise a TypeError naming ``function`` or the first job that does not pickle (a lambda,
    a closure, an open file or environment), before any worker starts."""
    try:
        pickle.dumps(function)
    except Exception as error:
        raise TypeError(f"{getattr(function, '__qualname__', function)!r}: a job function must "
                        f"be a module-level function (it is sent to worker processes): "
                        f"{error}") from None
    for index, job in enumerate(jobs):
        try:
            pickle.dumps(job)
        except Exception as error:
            raise TypeError(f"jobs[{index}]: does not pickle ({error}); pass plain inputs "
                            "(configs, arrays, seeds), not closures or open resources") from None


@dataclass(frozen=True)
class LocalExecutor:
    """Jobs on up to ``workers`` local processes (in this process when ``workers <= 1`` or
    there is one job).

    ``start_method="spawn"`` starts clean interpreters: needed where the parent holds state a
    forked child cannot use, such as an EGL context (a forked child that renders with MuJoCo
    can hang on it). Jobs are checked to pickle whatever the start method, so a study that
    runs forked also runs spawned and on other backends."""

    workers: int = 1
    start_method: StartMethod = "fork"
    threads: int = 1
    """Torch and BLAS threads per job in worker processes (and in this process when it runs
    the jobs itself)."""

    def __post_init__(self) -> None:
        if self.workers < 0:
            raise ValueError(f"workers: expected >= 0 (0: one per core), got {self.workers}")
        if self.threads < 1:
            raise ValueError(f"threads: expected >= 1, got {self.threads}")

    def map(self, function: Callable[[Job], Result], jobs: Sequence[Job], desc: str = "",
            progress: bool = True,
            on_result: Callable[[int, Result], None] | None = None) -> list[Result]:
        jobs = list(jobs)
        workers = worker_count(self.workers)
        results: dict[int, Any] = {}
        bar = tqdm(total=len(jobs), desc=desc, disable=not progress)

        def finished(index: int, result: Any) -> None:
            results[index] = result
            bar.update()
            if on_result is not None:
                on_result(index, result)

        try:
            if workers > 1 and len(jobs) > 1:
                check_picklable(function, jobs)
                context = multiprocessing.get_context(self.start_method)
                payload = [(function, self.threads, i, job) for i, job in enumerate(jobs)]
                with context.Pool(min(workers, len(jobs))) as pool:
                    for index, result in pool.imap_unordered(_run_limited, payload):
                        finished(index, result)
            else:
                with limit_threads(self.threads):
                    for index, job in enumerate(jobs):
                        finished(index, function(job))
        finally:
            bar.close()
        return [results[i] for i in range(len(jobs))]

