"""Lane keeping: paired episodes, the kinematics, the absorbing road edge, the expert."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mimetic.envs  # noqa: F401  (registers mimetic/LaneKeeping-v0)
from mimetic.envs.lane_keeping import (
    LaneKeepingConfig,
    LaneKeepingEnv,
    LaneKeepingExpert,
)
from mimetic.envs.tasks import episode_costs


def drive(env: LaneKeepingEnv, act, seed: int) -> tuple[np.ndarray, bool]:  # type: ignore[no-untyped-def]
    observation, _ = env.reset(seed=seed)
    rewards, terminated = [], False
    for _ in range(env.horizon):
        observation, reward, terminated, truncated, _ = env.step(act(observation))
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(rewards), terminated


def test_passes_gymnasiums_checker_and_is_registered() -> None:
    check_env(LaneKeepingEnv(max_episode_steps=50), skip_render_check=False)
    env = gymnasium.make("mimetic/LaneKeeping-v0", max_episode_steps=20, gust_rate=0.0)
    assert env.unwrapped.config.gust_rate == 0.0
    assert env.reset(seed=0)[0].shape == (5,)


def test_road_and_wind_are_drawn_at_reset_so_policies_meet_the_same_episode() -> None:
    env = LaneKeepingEnv(max_episode_steps=100)
    first, _ = env.reset(seed=4)
    road, wind = env._curvature.copy(), env._wind.copy()
    for _ in range(30):
        env.step(np.array([1.0], np.float32))
    again, _ = env.reset(seed=4)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(road, env._curvature)
    np.testing.assert_array_equal(wind, env._wind)
    env.reset(seed=5)
    assert not np.array_equal(road, env._curvature)


def test_kinematics_follow_the_model() -> None:
    config = LaneKeepingConfig(road_curvature_std=0.0, breeze_std=0.0, gust_rate=0.0)
    env = LaneKeepingEnv(config, max_episode_steps=10)
    env.reset(seed=0)
    env.set_state((0.5, 0.1, 0))
    observation, reward, *_ = env.step(np.array([0.5], np.float32))
    assert observation[0] == pytest.approx(0.5 + config.dt * config.speed * np.sin(0.1))
    assert observation[1] == pytest.approx(0.1 + config.dt * config.speed
                                           * config.max_curvature * 0.5)
    assert reward == 0.0
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan], np.float32))


def test_leaving_the_road_is_absorbing_and_costs_every_step_left() -> None:
    env = LaneKeepingEnv(max_episode_steps=200)
    rewards, terminated = drive(env, lambda o: np.array([1.0], np.float32), seed=0)
    assert terminated and len(rewards) < 200
    costs = episode_costs((rewards < 0).astype(float), terminated, 1.0, 200)
    assert costs.sum() == pytest.approx(-rewards.sum())
    assert costs[len(rewards):].min() == 1.0
    with pytest.raises(ValueError, match="cannot be scored"):
        episode_costs(np.zeros(5), False, 1.0, 10)


def test_expert_keeps_its_lane_where_a_random_policy_does_not() -> None:
    env = LaneKeepingEnv(max_episode_steps=400)
    expert = LaneKeepingExpert()
    expert_costs = [-drive(env, expert, seed)[0].sum() for seed in range(5)]
    generator = np.random.default_rng(0)
    random_costs = [-drive(env, lambda o: generator.uniform(-1, 1, 1).astype(np.float32),
                           seed)[0].sum() for seed in range(5)]
    assert np.mean(expert_costs) < 5
    assert np.mean(random_costs) > 100
    with pytest.raises(ValueError, match="5,"):
        expert.label(np.zeros(3))
