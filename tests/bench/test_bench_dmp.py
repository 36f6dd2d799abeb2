"""The DMP benchmark: one-thread processes, CPU times, both mimetic settings, ratios."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.bench.dmp import DmpBenchConfig, run


def test_bench_runs_both_settings_and_reports_missing_references(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = run(DmpBenchConfig(goals=20, reference_goals=2, repeats=1, out_root=str(tmp_path)))
    out = capsys.readouterr().out
    summary = json.loads((path / "summary.json").read_text())
    linear, constant = (summary["rows"]["mimetic (linear hold, 1 step)"],
                        summary["rows"]["mimetic (constant hold, 2 steps)"])
    assert linear["demonstrations"] == 210 and linear["goals"] == 20
    assert linear["hold"] == "linear" and constant["substeps"] == 2
    assert 0 < linear["mean_error"] < constant["mean_error"] < 0.5  # the linear hold's gain
    assert linear["demo_start_velocity"]["mean_error"] < linear["mean_error"]
    # movement_primitives and pydmps are not installed here and no --reference-python was
    # given: each row says so (asked for, the peer's absence is an error: tests/peers)
    assert "cannot import movement_primitives or pydmps" in summary["rows"]["pydmps"]["error"]
    assert "load average" in out and "CPU time" in out
