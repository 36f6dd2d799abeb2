"""Worker counts and ordered job maps."""

from __future__ import annotations

import os

import pytest

from mimetic.core.parallel import map_jobs, worker_count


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


def test_results_keep_the_jobs_order_on_any_number_of_workers() -> None:
    jobs = list(range(7))
    assert map_jobs(_square, jobs, 1, "squares", progress=False) == [v * v for v in jobs]
    assert map_jobs(_square, jobs, 2, "squares", progress=False) == [v * v for v in jobs]
