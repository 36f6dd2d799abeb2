"""Run directories: layout, JSON conversion, metrics CSV, atomic writes."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from mimetic.reporting.runs import RunDirectory, to_jsonable


@dataclass(frozen=True)
class _Inner:
    rate: float = 0.5


@dataclass(frozen=True)
class _Config:
    name: str = "x"
    sizes: tuple[int, ...] = (1, 2)
    inner: _Inner = field(default_factory=_Inner)
    path: Path = Path("/tmp/a")


def test_config_json_round_trips_nested_dataclasses(tmp_path: Path) -> None:
    run = RunDirectory(tmp_path / "run")
    run.write_config(_Config())
    loaded = json.loads((tmp_path / "run" / "config.json").read_text())
    assert loaded == {"name": "x", "sizes": [1, 2], "inner": {"rate": 0.5}, "path": "/tmp/a"}


def test_to_jsonable_converts_numpy_and_non_finite_values() -> None:
    value = to_jsonable({"a": np.arange(3), "b": np.float32(1.5), "c": float("nan"),
                         "d": float("inf")})
    assert value == {"a": [0, 1, 2], "b": 1.5, "c": None, "d": "inf"}
    json.dumps(value)  # must be serialisable


def test_create_makes_distinct_directories_for_runs_started_together(tmp_path: Path) -> None:
    first = RunDirectory.create("demo", tmp_path)
    second = RunDirectory.create("demo", tmp_path)
    assert first.path != second.path
    assert first.path.parent == tmp_path


def test_metrics_csv_has_the_union_of_columns(tmp_path: Path) -> None:
    run = RunDirectory(tmp_path)
    run.log_series("a", loss=[1.0, 0.5])
    run.log("b", 3, margin=0.1)
    path = run.flush_metrics()
    rows = list(csv.DictReader(path.open()))
    assert [r["series"] for r in rows] == ["a", "a", "b"]
    assert rows[1]["loss"] == "0.5" and rows[2]["loss"] == ""
    assert rows[2]["margin"] == "0.1" and rows[2]["step"] == "3"


def test_log_series_rejects_ragged_columns(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="different lengths"):
        RunDirectory(tmp_path).log_series("a", x=[1, 2], y=[1])


def test_a_failed_write_leaves_the_previous_summary_intact(tmp_path: Path) -> None:
    run = RunDirectory(tmp_path)
    run.write_summary({"value": 1})
    with pytest.raises(TypeError):
        run.write_summary({"value": object()})  # not JSON serialisable
    assert json.loads((tmp_path / "summary.json").read_text()) == {"value": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary left
