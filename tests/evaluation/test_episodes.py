"""Evaluation in lockstep batches: the same per-episode results as one episode at a time
(deterministic and sampling policies), episodes that end leave the batch, probes, labels,
frames, workers, and inputs that are refused."""

from __future__ import annotations

from functools import partial
from typing import Any

import gymnasium
import numpy as np
import pytest

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.collection.rollouts import rollout
from mimetic.core.seeding import env_seeds, stream
from mimetic.envs.lane_keeping import LaneKeepingEnv, LaneKeepingExpert
from mimetic.envs.point_mass import PointMassEnv, TwoWayExpert
from mimetic.evaluation.episodes import (
    EachEpisode,
    Sampled,
    evaluate_policy,
    expert_actor,
)
from mimetic.policies.bc import BCConfig
from mimetic.training.config import TrainerConfig


class Countdown(gymnasium.Env):  # type: ignore[type-arg]
    """Terminates after ``seed % 5 + 1`` steps; observation = steps left; reward = action."""

    observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (1,), np.float64)
    action_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), np.float64)

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        super().reset(seed=seed)
        self.left = int(seed or 0) % 5 + 1
        return np.array([float(self.left)]), {}

    def step(self, action: Any) -> Any:
        self.left -= 1
        return (np.array([float(self.left)]), float(np.asarray(action)[0]), self.left == 0,
                False, {"success": self.left == 0})


class Recording:
    """A batch policy that records the batches it is asked for."""

    def __init__(self) -> None:
        self.calls: list[list[int]] = []

    def reset(self, n: int = 1, generators: Any = None) -> None:
        self.n = n

    def act_batch(self, observations: np.ndarray, episodes: Any = None) -> np.ndarray:
        self.calls.append(list(episodes))
        return np.ones((len(observations), 1)) * 0.5


def _lane_policy() -> Any:
    env = LaneKeepingEnv(max_episode_steps=60)
    expert = LaneKeepingExpert()
    demos = [rollout(env, lambda o: expert.label(o, env), 60, seed).trajectory
             for seed in env_seeds(stream(0, 1), 4)]
    return train_bc(demos, LearnerConfig(BCConfig(head="gmm", hidden=(16,), features=16),
                                         TrainerConfig(steps=30, batch_size=32,
                                                       checkpoint_every=0)),
                    seed=0, progress=False)


def test_an_episode_that_ends_leaves_the_batch() -> None:
    policy = Recording()
    seeds = [0, 1, 2, 3, 4]  # 1 .. 5 steps
    result = evaluate_policy(Countdown, policy, seeds, horizon=10)
    assert result.lengths.tolist() == [1, 2, 3, 4, 5]
    assert result.success.all() and result.returns.tolist() == [0.5, 1.0, 1.5, 2.0, 2.5]
    assert policy.calls == [[0, 1, 2, 3, 4], [1, 2, 3, 4], [2, 3, 4], [3, 4], [4]]
    assert result.policy_calls == 5
    capped = evaluate_policy(Countdown, Recording(), seeds, horizon=3)
    assert capped.lengths.tolist() == [1, 2, 3, 3, 3]
    assert [e.terminated for e in capped.episodes] == [True, True, True, False, False]


def test_a_deterministic_policy_gives_the_same_episodes_in_any_batch() -> None:
    policy = _lane_policy()
    seeds = env_seeds(stream(0, 2), 6)
    make = partial(LaneKeepingEnv, max_episode_steps=80)
    batched = evaluate_policy(make, policy, seeds, horizon=80, keep_trajectories=True)
    for size in (1, 4):
        other = evaluate_policy(make, policy, seeds, horizon=80, batch_size=size,
                                keep_trajectories=True)
        np.testing.assert_array_equal(other.returns, batched.returns)
    alone = []
    env = make()
    for seed in seeds:  # one at a time, through the single-episode interface
        policy.reset()
        alone.append(rollout(env, policy.act, 80, seed).trajectory)
    for episode, trajectory in zip(batched.episodes, alone, strict=True):
        assert episode.trajectory is not None
        np.testing.assert_allclose(episode.trajectory.actions, trajectory.actions, atol=1e-6)
        assert episode.episode_return == pytest.approx(float(np.sum(trajectory.rewards)),
                                                       abs=1e-9)


def test_a_sampling_policy_draws_each_episode_from_its_own_stream() -> None:
    policy = _lane_policy()
    seeds = env_seeds(stream(0, 3), 5)
    make = partial(LaneKeepingEnv, max_episode_steps=40)
    sampled = Sampled(policy)
    whole = evaluate_policy(make, sampled, seeds, horizon=40, keep_trajectories=True)
    pairs = evaluate_policy(make, sampled, seeds, horizon=40, batch_size=2,
                            keep_trajectories=True)
    np.testing.assert_array_equal(whole.returns, pairs.returns)
    env = make()
    for seed, episode in zip(seeds, whole.episodes, strict=True):  # = reset(seed=) alone
        policy.reset(seed=seed)
        alone = rollout(env, lambda o: policy.act(o, False), 40, seed).trajectory
        assert episode.trajectory is not None
        np.testing.assert_allclose(episode.trajectory.actions, alone.actions, atol=1e-6)
    other = evaluate_policy(make, sampled, seeds, horizon=40, policy_seeds=[s + 1 for s in
                                                                            seeds])
    assert not np.array_equal(other.returns, whole.returns)


def test_scripted_experts_act_per_episode_with_their_seed_on_workers() -> None:
    seeds = env_seeds(stream(0, 4), 6)
    make = partial(PointMassEnv, max_episode_steps=60)
    factory = EachEpisode(partial(_two_way))
    one = evaluate_policy(make, factory, seeds, horizon=60, keep_trajectories=True)
    two = evaluate_policy(make, factory, seeds, horizon=60, workers=2, keep_trajectories=True)
    np.testing.assert_array_equal(one.returns, two.returns)
    env = make()
    for seed, episode in zip(seeds, one.episodes, strict=True):
        alone = rollout(env, TwoWayExpert(seed=seed), 60, seed)
        assert episode.episode_return == alone.episode_return
        assert episode.success == alone.success


def _two_way(env: Any, seed: int) -> Any:
    return TwoWayExpert(seed=seed)


def test_probes_labels_and_frames_are_recorded_per_episode() -> None:
    expert = LaneKeepingExpert()
    make = partial(LaneKeepingEnv, max_episode_steps=30, render_mode="rgb_array")
    result = evaluate_policy(make, EachEpisode(partial(expert_actor, expert)), [3, 4, 5],
                             horizon=30, probes={"outside": lambda e: float(e.unwrapped.outside)},
                             final_probes={"x": lambda e: 1.0}, expert=expert, render=2,
                             keep_trajectories=True)
    for index, episode in enumerate(result.episodes):
        assert episode.probes["outside"].shape == (episode.length,)
        assert episode.final == {"x": 1.0}
        assert episode.expert_actions is not None and episode.trajectory is not None
        np.testing.assert_allclose(episode.expert_actions, episode.trajectory.actions)
        assert (episode.frames is not None) == (index < 2)
    first = result.episodes[0].frames
    assert first is not None and len(first) == result.episodes[0].length + 1
    assert first[0].dtype == np.uint8 and first[0].ndim == 3


def test_bad_inputs_are_refused_before_an_episode_runs() -> None:
    with pytest.raises(TypeError, match="single integer"):
        evaluate_policy(Countdown, Recording(), 3, horizon=5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="policy_seeds"):
        evaluate_policy(Countdown, Recording(), [1, 2], horizon=5, policy_seeds=[1])
    with pytest.raises(ValueError, match="make_env or envs"):
        evaluate_policy(None, Recording(), [1], horizon=5)
    with pytest.raises(TypeError, match="act_batch or act"):
        evaluate_policy(Countdown, object(), [1], horizon=5)
    with pytest.raises(TypeError, match="does not pickle"):
        evaluate_policy(Countdown, lambda o: np.zeros(1), [1, 2], horizon=5, workers=2)
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        evaluate_policy(partial(LaneKeepingEnv, max_episode_steps=5), Recording(), [1],
                        horizon=5, render=1)


def test_diffusion_policy_episodes_match_one_at_a_time_on_the_point_mass() -> None:
    """DDIM is deterministic given its initial noise, and each episode's noise comes from its
    own stream: batched returns equal the one-at-a-time ones."""
    from mimetic.algorithms.diffusion import DiffusionLearnerConfig, train_diffusion
    from mimetic.policies.diffusion import DiffusionConfig

    env = PointMassEnv(max_episode_steps=40)
    demos = [rollout(env, TwoWayExpert(seed=s), 40, s).trajectory for s in range(4)]
    policy = train_diffusion(demos, DiffusionLearnerConfig(
        DiffusionConfig(prediction_horizon=4, action_horizon=2, down_dims=(8, 16), groups=4,
                        step_embedding=8, inference_steps=2),
        TrainerConfig(steps=20, batch_size=16, checkpoint_every=0)), seed=0, progress=False)
    policy.set_sampler("ddim", 2)
    seeds = env_seeds(stream(0, 5), 5)
    make = partial(PointMassEnv, max_episode_steps=40)
    batched = evaluate_policy(make, policy, seeds, horizon=40, keep_trajectories=True)
    for seed, episode in zip(seeds, batched.episodes, strict=True):
        policy.reset(seed=seed)
        alone = rollout(env, policy.act, 40, seed).trajectory
        assert episode.trajectory is not None
        np.testing.assert_allclose(episode.trajectory.actions, alone.actions, atol=1e-6)
        assert episode.episode_return == pytest.approx(float(np.sum(alone.rewards)), abs=1e-9)
