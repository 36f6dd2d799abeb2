"""`mimetic bench eval` times one-at-a-time against batched evaluation on the same episodes
and prints the machine's load beside the figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.bench.evaluation import EvalBenchConfig, run


def test_bench_eval_reports_both_ways_on_the_same_episodes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = EvalBenchConfig(cases=("bc-lane-keeping", "diffusion-point-mass"), episodes=3,
                             demonstrations=2, training_steps=2, quick=True,
                             out_root=str(tmp_path))
    summary = json.loads((run(config) / "summary.json").read_text())
    assert set(summary["cases"]) == {"bc-lane-keeping", "diffusion-point-mass"}
    for found in summary["cases"].values():
        assert found["sequential"] > 0 and found["batched"] > 0
        assert found["speedup"] == pytest.approx(found["batched"] / found["sequential"])
        assert found["same_returns"]
        # one policy call per step for the whole batch: never more calls than one at a time
        assert found["batched_policy_calls"] <= found["sequential_policy_calls"]
    assert "Load average" in capsys.readouterr().out


def test_the_cases_are_checked() -> None:
    with pytest.raises(ValueError, match="cases"):
        EvalBenchConfig(cases=("pong",))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="episodes"):
        EvalBenchConfig(episodes=0)
