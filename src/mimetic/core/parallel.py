"""Independent jobs in forked worker processes, in order, with a progress bar."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from tqdm.auto import tqdm

Job = TypeVar("Job")


def worker_count(requested: int) -> int:
    """``requested`` worker processes, or for 0 one per CPU core this process may use."""
    if requested:
        return requested
    if hasattr(os, "sched_getaffinity"):  # Linux: the cores this process is allowed
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def map_jobs(function: Callable[[Job], Any], jobs: Sequence[Job], workers: int,
             desc: str, progress: bool = True, start_method: str = "fork") -> list[Any]:
    """``[function(job) for job in jobs]``, on up to ``workers`` processes (one job at a time
    in this process when ``workers <= 1`` or there is one job); results keep the jobs'
    order, so a run gives the same figures on any number of workers.

    ``start_method="spawn"`` starts clean interpreters (``function`` and the jobs must
    pickle): needed where the parent may hold state a forked child cannot use, such as an
    EGL context (a forked child that renders with MuJoCo can hang on it)."""
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress)
    results: list[Any] = []
    try:
        if workers > 1 and len(jobs) > 1:
            with multiprocessing.get_context(start_method).Pool(min(workers, len(jobs))) as pool:
                for result in pool.imap(function, jobs):
                    results.append(result)
                    bar.update()
        else:
            for job in jobs:
                results.append(function(job))
                bar.update()
    finally:
        bar.close()
    return results
