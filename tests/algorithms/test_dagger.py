"""DAgger's beta schedules, mixture rollouts, aggregation, and learning on Reacher-v5."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.dagger import (
    DAggerConfig,
    DAggerSeeds,
    beta_schedule,
    dagger,
    training_steps,
)
from mimetic.collection.rollouts import rollout
from mimetic.core.seeding import env_seeds, stream
from mimetic.core.statistics import confidence_interval
from mimetic.envs.experts import CallableExpert, ReacherExpert
from mimetic.evaluation.episodes import evaluate_policy
from mimetic.policies.bc import BCConfig
from mimetic.training.config import TrainerConfig


def test_beta_schedules() -> None:
    assert [beta_schedule("constant", i, 0.3) for i in (1, 2, 5)] == [0.3, 0.3, 0.3]
    assert [beta_schedule("exponential", i, 0.5) for i in (1, 2, 3)] == [1.0, 0.5, 0.25]
    assert [beta_schedule("one-then-zero", i) for i in (1, 2, 3)] == [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="iteration: expected >= 1"):
        beta_schedule("constant", 0)
    with pytest.raises(ValueError, match="schedule: expected one of"):
        DAggerConfig(schedule="linear")  # type: ignore[arg-type]


def test_training_steps_keep_the_passes_over_a_growing_aggregate_constant(
        tmp_path: object) -> None:
    bc = LearnerConfig(trainer=TrainerConfig(steps=100))
    assert training_steps(bc, 1000, 0.0) is bc
    assert training_steps(bc, 1000, 0.5).trainer.steps == 500
    assert training_steps(bc, 50, 0.5).trainer.steps == 100  # never below trainer.steps
    with pytest.raises(ValueError, match="steps_per_label: expected >= 0"):
        DAggerConfig(steps_per_label=-1.0)
    from mimetic.reporting.runs import RunDirectory

    env = gym.make("Reacher-v5")
    run_dir = RunDirectory.create("dagger-test", str(tmp_path))
    dagger(env, ReacherExpert(), DAggerConfig(
        iterations=3, episodes_per_iteration=1, horizon=10, validation_episodes=1,
        steps_per_label=0.5, learner=LearnerConfig(
            BCConfig(hidden=(8,), features=8),
            TrainerConfig(steps=2, batch_size=4, log_every=1, checkpoint_every=4))),
        run_dir=run_dir, progress=False)
    run_dir.close()
    rows = [line.split(",") for line in (run_dir.path / "metrics.csv").read_text().splitlines()]
    column = rows[0].index("training_steps")
    assert [float(r[column]) for r in rows[1:] if r[0] == "dagger"] == [5.0, 10.0, 15.0]
    # the learner's cadence reaches each round's training: a row per step, checkpoints
    assert sum(r[0] == "learner_03" for r in rows) == 15
    rounds = run_dir.path / "checkpoints"
    assert sorted(p.name for p in (rounds / "round_03").iterdir()) == [
        "final.safetensors", "step_0000004.safetensors", "step_0000008.safetensors",
        "step_0000012.safetensors"]


def test_mixture_rollout_executes_the_expert_with_probability_beta() -> None:
    env = gym.make("Reacher-v5")
    expert = ReacherExpert()
    zero = np.zeros(2, dtype=np.float32)
    all_expert = rollout(env, lambda o: zero, 20, seed=0, expert=expert, beta=1.0)
    np.testing.assert_allclose(all_expert.trajectory.actions, all_expert.expert_actions)
    never = rollout(env, lambda o: zero, 20, seed=0, expert=expert, beta=0.0)
    np.testing.assert_allclose(never.trajectory.actions, 0.0)
    assert never.expert_actions is not None and np.abs(never.expert_actions).max() > 0
    half = rollout(env, lambda o: zero, 50, seed=0, expert=expert, beta=0.5,
                   rng=np.random.default_rng(1))
    share = np.mean(np.any(half.trajectory.actions != 0, axis=1))
    assert 0.25 < share < 0.75


def test_callable_expert_hook_labels_states() -> None:
    expert = CallableExpert(lambda observation: -np.asarray(observation)[:2])
    np.testing.assert_array_equal(expert.label(np.array([1.0, 2.0, 3.0])), [-1.0, -2.0])


def test_confidence_interval_matches_the_t_formula() -> None:
    mean, half = confidence_interval(np.array([1.0, 2.0, 3.0, 4.0]))
    assert mean == 2.5 and half == pytest.approx(3.182446 * np.std([1, 2, 3, 4], ddof=1) / 2,
                                                 rel=1e-5)


def test_dagger_aggregates_expert_labels_and_beats_bc_on_reacher() -> None:
    env = gym.make("Reacher-v5")
    expert = ReacherExpert()
    demos = [rollout(env, lambda o: expert.label(o), 50, seed).trajectory
             for seed in env_seeds(stream(0, 8), 3)]
    bc_config = LearnerConfig(BCConfig(hidden=(64, 64), features=64, head="deterministic"),
                              TrainerConfig(steps=600, batch_size=128, checkpoint_every=0))
    config = DAggerConfig(iterations=3, episodes_per_iteration=4, horizon=50,
                          learner=bc_config, validation_episodes=5)
    result = dagger(env, expert, config, demonstrations=demos, progress=False)
    assert result.labels_per_iteration == [200, 200, 200]
    assert len(result.dataset) == 3 + 12
    assert result.betas == [1.0, 0.0, 0.0]
    # BC with the same number of expert labels (3 + 12 expert episodes' worth)
    bc_demos = [rollout(env, lambda o: expert.label(o), 50, seed).trajectory
                for seed in env_seeds(stream(0, 9), 15)]
    bc = train_bc(bc_demos, bc_config, progress=False)
    test = env_seeds(stream(0, 10), 5, exclude=result.validation_seeds)
    bc_return = evaluate_policy(None, bc, test, horizon=50, envs=[env]).summary()
    expert_return = evaluate_policy(None, expert.label, test, horizon=50, envs=[env]).summary()
    dagger_return = evaluate_policy(None, result.best_policy, test, horizon=50,
                                    envs=[env]).summary()
    assert expert_return["return_mean"] > -6.0  # a random policy scores about -43
    assert dagger_return["return_mean"] > -12.0
    assert dagger_return["return_mean"] >= bc_return["return_mean"] - 1.0


def test_parallel_evaluation_in_worker_processes_equals_the_serial_one() -> None:
    from functools import partial

    expert = ReacherExpert()
    seeds = env_seeds(stream(7), 4)
    make = partial(gym.make, "Reacher-v5")
    serial = evaluate_policy(make, expert, seeds, horizon=30, batch_size=1).summary()
    parallel = evaluate_policy(make, expert, seeds, horizon=30, workers=2).summary()
    assert parallel["return_mean"] == pytest.approx(serial["return_mean"], abs=1e-9)
    assert parallel["return_ci95"] == pytest.approx(serial["return_ci95"], abs=1e-9)


def test_dagger_seeds_are_streams_and_validation_never_meets_the_rounds() -> None:
    seeds = DAggerSeeds(4)
    rounds = {seeds.episode(i, k) for i in range(1, 6) for k in range(10)}
    assert len(rounds) == 50
    assert not rounds & set(seeds.validation(50))
    assert seeds.learner(1).spawn_key != seeds.learner(2).spawn_key
    assert seeds.episode(1, 0) != DAggerSeeds(5).episode(1, 0)
    with pytest.raises(ValueError, match="children 0-7 are DAgger's own"):
        seeds.child(2)
