"""`mimetic bench train` times the trainer beside a bare loop (vectors and a camera) and
torchrun with 1 and 2 processes, and prints the machine's load beside them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.bench.train import TrainBenchConfig, run
from mimetic.policies.bc import BCConfig


@pytest.mark.slow
def test_bench_train_reports_both_loops_and_both_process_counts(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = TrainBenchConfig(episodes=4, length=10, state_dim=4, action_dim=2, image=16,
                              steps=10, repeats=1, distributed_steps=5,
                              policy=BCConfig(hidden=(8,), features=8, keypoints=2),
                              out_root=str(tmp_path))
    summary = json.loads((run(config) / "summary.json").read_text())
    assert [row["inputs"] for row in summary["loops"]] == ["vector", "camera + vector"]
    for row in summary["loops"]:
        assert row["ratio"] == pytest.approx(row["trainer_samples_per_second"]
                                             / row["bare_samples_per_second"])
    assert [row["processes"] for row in summary["distributed"]] == [1, 2, 1, 2]
    assert all(row["samples_per_second"] > 0 for row in summary["distributed"])
    out = capsys.readouterr().out
    assert "load average" in out and "2 process(es)" in out
