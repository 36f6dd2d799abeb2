"""`mimetic bench store` times appends in place against appends by copy, and counts the
episodes concurrent writers landed."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.bench.store import StoreBenchConfig, run


def test_bench_store_times_both_ways_and_counts_concurrent_appends(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = StoreBenchConfig(size_gb=0.002, steps=10, image=32, appends=2, writers=2,
                              writer_appends=3, folder=str(tmp_path), out_root=str(tmp_path))
    folder = run(config)
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["episodes"] >= 1 and summary["store_checks"]
    for way in ("in_place", "copy"):
        assert summary[way]["median_seconds"] > 0
    assert summary["speedup"] == pytest.approx(summary["copy"]["median_seconds"]
                                               / summary["in_place"]["median_seconds"])
    concurrent = summary["concurrent"]
    assert concurrent["landed"] == concurrent["expected"] == 6
    assert concurrent["problems"] == [] and concurrent["failed_writers"] == []
    assert "load average" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == [folder.name]  # stores removed


def test_the_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="size_gb"):
        StoreBenchConfig(size_gb=float("nan"))
    with pytest.raises(ValueError, match="writers"):
        StoreBenchConfig(writers=0)
