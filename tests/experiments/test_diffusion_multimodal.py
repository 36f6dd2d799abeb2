"""The multimodal comparison: paired test episodes disjoint from the demonstrations, mode
coverage, the passing side, and an end-to-end run on tiny budgets."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mimetic.algorithms.bc import LearnerConfig
from mimetic.algorithms.diffusion import DiffusionLearnerConfig
from mimetic.core.types import Trajectory
from mimetic.experiments.diffusion_multimodal import (
    DiffusionMultimodalConfig,
    demonstrations,
    passing_side,
    run,
)
from mimetic.policies.bc import BCConfig
from mimetic.policies.diffusion import DiffusionConfig
from mimetic.training.config import TrainerConfig


def _tiny(workers: int = 1) -> DiffusionMultimodalConfig:
    trainer = TrainerConfig(steps=5, batch_size=16, checkpoint_every=0)
    return DiffusionMultimodalConfig(
        demonstrations=4, training_seeds=2, evaluation_episodes=3, horizon=50, videos=1,
        workers=workers, progress=False,
        bc_mse=LearnerConfig(BCConfig(head="deterministic", hidden=(8,), features=8), trainer),
        bc_gmm=LearnerConfig(BCConfig(head="gmm", hidden=(8,), features=8, gmm_modes=2),
                             trainer),
        diffusion=DiffusionLearnerConfig(DiffusionConfig(
            prediction_horizon=8, action_horizon=4, down_dims=(8, 16), step_embedding=8),
            trainer),
        ddim_steps=3, fast_steps=2)


def test_passing_side_is_the_sign_of_x_when_level_with_the_obstacle() -> None:
    path = np.array([[0.0, -0.8], [-0.2, -0.3], [-0.4, 0.01], [0.3, 0.5]])
    trajectory = Trajectory(observations=path, actions=np.zeros((3, 2)))
    assert passing_side(trajectory) == -1
    assert passing_side(Trajectory(observations=path[:2], actions=np.zeros((1, 2)))) == 0


def test_demonstrations_hold_both_modes_and_differ_between_training_seeds() -> None:
    config = replace(_tiny(), demonstrations=40)
    first, seeds = demonstrations(config, 0)
    second, other = demonstrations(config, 1)
    sides = np.array([passing_side(t) for t in first])
    assert 0.25 < np.mean(sides > 0) < 0.75 and np.all(sides != 0)
    assert not set(seeds) & set(other)
    assert not np.array_equal(first[0].actions, second[0].actions)


def test_run_scores_every_method_on_the_same_episodes(tmp_path: Path) -> None:
    path = run(replace(_tiny(), out_root=str(tmp_path)))
    summary = json.loads((path / "summary.json").read_text())
    methods = [row["method"] for row in summary["rows"]]
    assert methods == ["expert", "bc-mse", "bc-gmm", "diffusion-ddpm", "diffusion-ddim",
                       "diffusion-dpm-solver++"]
    expert = summary["rows"][0]
    assert expert["success"] == 1.0 and expert["left"] + expert["right"] == 1.0
    for row in summary["rows"][1:]:
        assert row["success_low"] <= row["success"] <= row["success_high"]
        assert len(row["per_seed"]) == 2 and row["seconds_per_chunk"] >= 0
    ddpm = next(r for r in summary["rows"] if r["method"] == "diffusion-ddpm")
    ddim = next(r for r in summary["rows"] if r["method"] == "diffusion-ddim")
    assert ddpm["seconds_per_chunk"] > ddim["seconds_per_chunk"]  # 100 steps vs 3
    assert len(summary["differences"]) == 7
    assert all("significant" in d["sentence"] for d in summary["differences"])
    for name in summary["plots"] + summary["videos"]:
        assert (path / name).stat().st_size > 0
    assert len(summary["videos"]) == 3
    assert "| BC (MSE) |" in (path / "summary.md").read_text()


def test_parallel_training_seeds_give_the_same_figures(tmp_path: Path) -> None:
    one = json.loads((run(replace(_tiny(1), videos=0, out_root=str(tmp_path / "a")))
                      / "summary.json").read_text())
    two = json.loads((run(replace(_tiny(2), videos=0, out_root=str(tmp_path / "b")))
                      / "summary.json").read_text())
    for a, b in zip(one["rows"], two["rows"], strict=False):
        assert a["success"] == b["success"] and a.get("per_seed") == b.get("per_seed")


def test_config_is_checked_and_quick_shrinks_the_run() -> None:
    with pytest.raises(ValueError, match="bc_mse policy head must be deterministic"):
        DiffusionMultimodalConfig(bc_mse=LearnerConfig(BCConfig(head="gmm")))
    with pytest.raises(ValueError, match="ddim_steps and fast_steps: expected"):
        DiffusionMultimodalConfig(ddim_steps=500)
    quick = DiffusionMultimodalConfig(quick=True).effective()
    assert quick.training_seeds == 1 and quick.evaluation_episodes == 10
    assert quick.diffusion.trainer.steps == 300
