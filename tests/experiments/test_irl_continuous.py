"""``mimetic run irl-continuous`` on a tiny budget: every output is written and the summary
holds finite figures for every method."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mimetic.algorithms.irl_continuous import PPOConfig
from mimetic.experiments.irl_continuous import IrlContinuousConfig, _binned_curve, run
from mimetic.irl.gcl import GCLConfig


def test_tiny_run_writes_everything(tmp_path: Path) -> None:
    config = IrlContinuousConfig(tasks=("cost-map",), quick=True, out_root=str(tmp_path),
                                 progress=False, gcl=GCLConfig(lcr=0.01, mono=0.01))
    folder = run(config)
    summary = json.loads((folder / "summary.json").read_text())
    task = summary["tasks"]["cost-map"]
    assert set(task["methods"]) == {"ppo-true", "bc", "gcl", "gail", "airl"}
    assert task["expert"]["success"] == 1.0
    for method, row in task["methods"].items():
        assert math.isfinite(row["return"]["mean"]), method
        assert row["return"]["low"] <= row["return"]["mean"] <= row["return"]["high"]
        if method in ("gcl", "gail", "airl"):
            assert math.isfinite(row["reoptimised_return"]["mean"])
            assert -1.0 <= row["correlation"]["mean"] <= 1.0
            assert -1.0 <= row["map_correlation"]["mean"] <= 1.0
            assert row["env_steps"] == 3840
    assert any("re-optimised minus the expert" in s for s in task["sentences"])
    assert any("minus PPO on the true reward" in s for s in task["sentences"])
    for name in ("return-vs-steps", "reoptimised-vs-steps", "learned-vs-true-reward"):
        assert (folder / "plots" / f"cost-map-{name}.png").stat().st_size > 1000
    assert {p.name for p in (folder / "videos").iterdir()} >= {"cost-map-gcl.mp4",
                                                               "cost-map-expert.mp4"}
    assert "| GCL |" in (folder / "summary.md").read_text()


def test_workers_do_not_change_the_figures(tmp_path: Path) -> None:
    tiny = {"tasks": ("cost-map",), "methods": ("bc", "airl"), "training_seeds": 2,
            "demonstrations": 2, "episodes": 3, "steps": 480, "reoptimise_steps": 240,
            "bc_steps": 5, "videos": False, "progress": False, "true_reward_reference": False,
            "ppo": PPOConfig(n_envs=2, n_steps=120)}
    figures = []
    for workers in (1, 2):
        folder = run(IrlContinuousConfig(**tiny, workers=workers,  # type: ignore[arg-type]
                                         out_root=str(tmp_path / str(workers))))
        summary = json.loads((folder / "summary.json").read_text())
        figures.append({m: r["return"] for m, r in summary["tasks"]["cost-map"]["methods"]
                        .items()})
    assert figures[0] == figures[1]


def test_binned_curve_means_over_seeds() -> None:
    curves = [[(10, 1.0), (20, 3.0)], [(10, 3.0), (20, 5.0)]]
    xs, means, lows, highs = _binned_curve(curves, bins=2)
    assert xs == [10.0, 20.0] and means == [2.0, 4.0]
    assert lows[0] < 2.0 < highs[0]


def test_config_errors() -> None:
    with pytest.raises(ValueError, match="tasks"):
        IrlContinuousConfig(tasks=("hopper",))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="reference_python"):
        IrlContinuousConfig(reference_python="/no/such/python")
    with pytest.raises(ValueError, match="episodes"):
        IrlContinuousConfig(episodes=0)
