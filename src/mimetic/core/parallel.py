"""Independent jobs in forked worker processes, in order, with a progress bar."""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from tqdm.auto import tqdm

Job = TypeVar("Job")


def map_jobs(function: Callable[[Job], Any], jobs: Sequence[Job], workers: int,
             desc: str, progress: bool = True) -> list[Any]:
    """``[function(job) for job in jobs]``, on up to ``workers`` forked processes (one job
    at a time in this process when ``workers <= 1`` or there is one job); results keep the
    jobs' order, so a run gives the same figures on any number of workers."""
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress)
    results: list[Any] = []
    try:
        if workers > 1 and len(jobs) > 1:
            with multiprocessing.get_context("fork").Pool(min(workers, len(jobs))) as pool:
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
