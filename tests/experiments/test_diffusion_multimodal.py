"""The multimodal comparison: paired test episodes disjoint from the demonstrations, the
modes of each task, end-to-end runs on tiny budgets, and resuming a run."""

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
    DiffusionMultimodalStudyConfig,
    MethodsConfig,
    PointMassStudy,
    PushTStudy,
    demonstrations,
    passing_side,
    pusht_coverages,
    run,
    sweep_side,
)
from mimetic.policies.bc import BCConfig
from mimetic.policies.diffusion import DiffusionConfig
from mimetic.reporting.study import RunOptions
from mimetic.training.config import TrainerConfig

TINY = MethodsConfig(
    bc_mse=LearnerConfig(BCConfig(head="deterministic", hidden=(8,), features=8),
                         TrainerConfig(steps=5, batch_size=16, checkpoint_every=0)),
    bc_gmm=LearnerConfig(BCConfig(head="gmm", hidden=(8,), features=8, gmm_modes=2),
                         TrainerConfig(steps=5, batch_size=16, checkpoint_every=0)),
    diffusion=DiffusionLearnerConfig(DiffusionConfig(
        prediction_horizon=8, action_horizon=4, down_dims=(8, 16), step_embedding=8),
        TrainerConfig(steps=5, batch_size=16, checkpoint_every=0)),
    ddim_steps=3, fast_steps=2)


def _tiny(workers: int = 1, tasks: tuple[str, ...] = ("point-mass",),
          out_root: Path | None = None) -> DiffusionMultimodalStudyConfig:
    return DiffusionMultimodalStudyConfig(
        tasks=tasks,  # type: ignore[arg-type]
        point_mass=PointMassStudy(demonstrations=4, horizon=50, methods=TINY),
        push_t=PushTStudy(demonstrations=2, horizon=250, methods=TINY),
        training_seeds=2, evaluation_episodes=3, videos=1,
        run=RunOptions(workers=workers, progress=False,
                       out_root=None if out_root is None else str(out_root)))


def test_passing_side_is_the_sign_of_x_when_level_with_the_obstacle() -> None:
    path = np.array([[0.0, -0.8], [-0.2, -0.3], [-0.4, 0.01], [0.3, 0.5]])
    trajectory = Trajectory(observations=path, actions=np.zeros((3, 2)))
    assert passing_side(trajectory) == -1
    assert passing_side(Trajectory(observations=path[:2], actions=np.zeros((1, 2)))) == 0


def test_sweep_side_follows_the_pusher_around_the_block() -> None:
    from mimetic.envs.push_t import centre_of_gravity, tee_world

    pose = np.array([256.0, 256.0, 0.0])
    centre = centre_of_gravity(pose)
    corners = np.concatenate(tee_world(pose)).reshape(-1)
    angles = np.linspace(0.0, 1.5, 6)  # increasing atan2 angle in image coordinates
    agent = centre + 120.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    observations = {"environment_state": np.tile(corners, (6, 1)), "agent_pos": agent}
    trajectory = Trajectory(observations=observations, actions=np.zeros((5, 2)))
    assert sweep_side(trajectory, np.array([0, 0, 0, 0, 1])) == 1
    reverse = Trajectory(observations={**observations, "agent_pos": agent[::-1]},
                         actions=np.zeros((5, 2)))
    assert sweep_side(reverse, np.array([0, 0, 0, 0, 1])) == -1
    assert sweep_side(trajectory, np.array([1, 0, 0, 0, 0])) == 0  # touched at once
    assert sweep_side(trajectory, np.zeros(5)) == 0  # never touched
    covered = pusht_coverages(observations, PushTStudy().world)
    assert covered.shape == (6,) and np.all(covered < 1.0)


def test_demonstrations_hold_both_modes_and_differ_between_training_seeds() -> None:
    config = replace(_tiny(), point_mass=replace(_tiny().point_mass, demonstrations=40))
    first, seeds, failed = demonstrations(config, "point-mass", 0)
    second, other, _ = demonstrations(config, "point-mass", 1)
    sides = np.array([passing_side(t) for t in first])
    assert 0.25 < np.mean(sides > 0) < 0.75 and np.all(sides != 0) and failed == 0
    assert not set(seeds) & set(other)
    assert not np.array_equal(first[0].actions, second[0].actions)


def test_run_scores_every_method_on_the_same_episodes(tmp_path: Path) -> None:
    path = run(_tiny(out_root=tmp_path))
    summary = json.loads((path / "summary.json").read_text())
    result = summary["tasks"]["point-mass"]
    methods = [row["method"] for row in result["rows"]]
    assert methods == ["expert", "bc-mse", "bc-gmm", "diffusion-ddpm", "diffusion-ddim",
                       "diffusion-dpm-solver++"]
    expert = result["rows"][0]
    assert expert["success"]["mean"] == 1.0
    assert expert["mode_minus"] + expert["mode_plus"] == 1.0
    for row in result["rows"][1:]:
        assert row["success"]["low"] <= row["success"]["mean"] <= row["success"]["high"]
        assert len(row["per_seed_success"]) == 2 and row["seconds_per_chunk"] >= 0
    seconds = {r["method"]: r["seconds_per_chunk"] for r in result["rows"][1:]}
    assert seconds["diffusion-ddpm"] > seconds["diffusion-ddim"]  # 100 steps vs 3
    assert len(result["differences"]) == 8
    for difference in result["differences"]:  # 2 seeds: an interval, but no claim
        assert difference["low"] <= difference["mean"] <= difference["high"]
        assert difference["seeds"] == 2 and difference["family"] == 8
        assert not difference["significant"]
        assert "no significance claimed from fewer than 3 seeds" in difference["sentence"]
    for name in result["plots"] + result["videos"]:
        assert (path / name).stat().st_size > 0
    assert all(name.startswith("plots/") for name in result["plots"])
    assert len(result["videos"]) == 3
    text = (path / "summary.md").read_text()
    assert "| BC (MSE) |" in text
    assert all(f"]({name})" in text for name in result["plots"] + result["videos"])


def test_push_t_runs_from_keypoints_with_coverage_and_modes(tmp_path: Path) -> None:
    config = replace(_tiny(tasks=("push-t",), out_root=tmp_path), training_seeds=1,
                     evaluation_episodes=2)
    path = run(config)
    result = json.loads((path / "summary.json").read_text())["tasks"]["push-t"]
    expert = result["rows"][0]
    assert expert["final_coverage"]["mean"] > 0.5
    for row in result["rows"][1:]:
        assert 0.0 <= row["final_coverage"]["mean"] <= row["max_coverage"]["mean"] <= 1.0
        assert row["mode_minus"] + row["mode_plus"] + row["mode_none"] == pytest.approx(1.0)
    assert "clockwise / anticlockwise / direct" in (path / "summary.md").read_text()
    for name in result["plots"] + result["videos"]:
        assert (path / name).stat().st_size > 0


def test_parallel_training_seeds_give_the_same_figures(tmp_path: Path) -> None:
    one = json.loads((run(replace(_tiny(1, out_root=tmp_path / "a"), videos=0))
                      / "summary.json").read_text())["tasks"]["point-mass"]
    two = json.loads((run(replace(_tiny(2, out_root=tmp_path / "b"), videos=0))
                      / "summary.json").read_text())["tasks"]["point-mass"]
    for a, b in zip(one["rows"], two["rows"], strict=True):
        assert a["success"] == b["success"] and a.get("per_seed_success") == b.get(
            "per_seed_success")


def test_config_is_checked_and_quick_shrinks_the_run() -> None:
    with pytest.raises(ValueError, match="bc_mse policy head must be deterministic"):
        MethodsConfig(bc_mse=LearnerConfig(BCConfig(head="gmm")))
    with pytest.raises(ValueError, match="ddim_steps and fast_steps: expected 1"):
        MethodsConfig(ddim_steps=500)
    with pytest.raises(ValueError, match="tasks: expected distinct"):
        DiffusionMultimodalStudyConfig(tasks=("push-t", "push-t"))
    quick = DiffusionMultimodalStudyConfig(run=RunOptions(quick=True)).effective()
    assert quick.training_seeds == 1 and quick.evaluation_episodes == 10
    assert quick.push_t.methods.diffusion.trainer.steps == 300
    assert quick.point_mass.methods.bc_mse.trainer.steps == 300
    assert quick.run.quick and quick.effective() == quick


def test_a_resumed_run_recomputes_only_the_missing_cell(tmp_path: Path) -> None:
    short = replace(TINY, diffusion=replace(TINY.diffusion, policy=replace(
        TINY.diffusion.policy, train_steps=10)))  # DDPM in 10 steps: a quicker cell
    tiny = _tiny(out_root=tmp_path)
    config = replace(tiny, videos=0, evaluation_episodes=2,
                     point_mass=replace(tiny.point_mass, methods=short))
    path = run(config)
    first = json.loads((path / "summary.json").read_text())
    assert first["cells"] == {"loaded": 0, "computed": 3}  # the expert and 2 training seeds
    (path / "summary.json").unlink()
    (path / "cells" / "point-mass" / "seed-1.pkl").unlink()
    again = run(replace(config, run=replace(config.run, resume=str(path))))
    assert again == path
    second = json.loads((path / "summary.json").read_text())
    assert second["cells"] == {"loaded": 2, "computed": 1}
    for a, b in zip(first["tasks"]["point-mass"]["rows"],
                    second["tasks"]["point-mass"]["rows"], strict=True):
        assert a["success"] == b["success"] and a["mode_plus"] == b["mode_plus"]
        assert a.get("per_seed_success") == b.get("per_seed_success")
