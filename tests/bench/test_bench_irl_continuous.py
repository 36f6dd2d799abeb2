"""``mimetic bench irl-continuous`` on a tiny budget (ours only: the peer needs its venv)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.bench.irl_continuous import IrlContinuousBenchConfig, _markdown, _ratios, run
from mimetic.irl.ppo import PPOConfig


def test_tiny_bench(tmp_path: Path) -> None:
    config = IrlContinuousBenchConfig(tasks=("cost-map",), methods=("gail", "gcl"), steps=960,
                                      demonstrations=2, out_root=str(tmp_path),
                                      ppo=PPOConfig(n_envs=2, n_steps=240, batch_size=120,
                                                    n_epochs=1))
    summary = json.loads((run(config) / "summary.json").read_text())
    assert [(r["method"], r["env_steps"]) for r in summary["rows"]] == [("gail", 960),
                                                                        ("gcl", 960)]
    assert all(r["steps_per_cpu_second"] > 0 for r in summary["rows"])
    assert summary["ratios"] == []


def test_ratios_pair_libraries_by_task_and_method() -> None:
    rows = [{"task": "t", "library": "mimetic", "method": "gail", "env_steps": 100,
             "seconds": 1.0, "cpu_seconds": 1.0, "steps_per_second": 100.0,
             "steps_per_cpu_second": 100.0},
            {"task": "t", "library": "imitation 1.0.1", "method": "gail", "env_steps": 100,
             "seconds": 2.0, "cpu_seconds": 4.0, "steps_per_second": 50.0,
             "steps_per_cpu_second": 25.0}]
    (ratio,) = _ratios(rows)
    assert ratio["cpu_ratio"] == pytest.approx(4.0) and ratio["wall_ratio"] == pytest.approx(2.0)
    text = _markdown({"rows": rows, "ratios": [ratio], "load_before": [1, 1, 1],
                      "load_after": [1, 1, 1]})
    assert "4.00x (2.00x)" in text


def test_config_errors() -> None:
    with pytest.raises(ValueError, match="steps"):
        IrlContinuousBenchConfig(steps=0)
    with pytest.raises(ValueError, match="tasks"):
        IrlContinuousBenchConfig(tasks=("hopper",))  # type: ignore[arg-type]
