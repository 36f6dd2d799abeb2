"""The BC throughput benchmark runs both trainers and reports their ratio."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.algorithms.bc import BCConfig
from mimetic.bench.bc import BcBenchConfig, run


def test_bench_bc_reports_both_rates(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = BcBenchConfig(episodes=4, length=10, state_dim=4, action_dim=2, steps=5,
                           bc=BCConfig(batch_size=8, hidden=(8,), features=8),
                           out_root=str(tmp_path))
    summary = json.loads((run(config) / "summary.json").read_text())
    assert summary["bare_samples_per_second"] > 0 and summary["mimetic_samples_per_second"] > 0
    assert summary["ratio"] == pytest.approx(summary["mimetic_samples_per_second"]
                                             / summary["bare_samples_per_second"])
    assert "of the bare loop" in capsys.readouterr().out
