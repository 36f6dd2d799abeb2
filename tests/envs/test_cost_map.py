"""The cost-map point mass and its trajectory-optimising expert."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import mimetic.envs  # noqa: F401 (registers the environments)
from mimetic.collection.rollouts import rollout
from mimetic.envs.cost_map import (
    CostMapConfig,
    CostMapEnv,
    cost_grid,
    position_cost,
    position_cost_gradient,
    rollout_positions,
)
from mimetic.envs.cost_map_expert import CostMapExpert, plan_cost


def test_cost_gradients_match_finite_differences() -> None:
    config = CostMapConfig()
    generator = np.random.default_rng(0)
    points = generator.uniform(-1, 1, (20, 2))
    step = 1e-6
    numeric = np.stack([(position_cost(config, points + step * e)
                         - position_cost(config, points - step * e)) / (2 * step)
                        for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(position_cost_gradient(config, points), numeric, atol=1e-6)
    start, actions = np.array([-0.7, -0.7]), generator.uniform(-1, 1, (12, 2))
    value, gradient = plan_cost(config, start, actions)
    numeric_plan = np.zeros_like(actions)
    for index in np.ndindex(actions.shape):
        shifted = actions.copy()
        shifted[index] += step
        numeric_plan[index] = (plan_cost(config, start, shifted)[0] - value) / step
    np.testing.assert_allclose(gradient, numeric_plan, atol=1e-4)


def test_dynamics_reward_truncation_and_success() -> None:
    env = gymnasium.make("mimetic/CostMap-v0", max_episode_steps=5, start_spread=0.0)
    observation, _ = env.reset(seed=0)
    np.testing.assert_allclose(observation, [-0.7, -0.7])
    observation, reward, terminated, truncated, info = env.step(np.array([2.0, -1.0]))
    np.testing.assert_allclose(observation, [-0.65, -0.75], atol=1e-6)  # clipped to the box
    assert reward == pytest.approx(-position_cost(CostMapConfig(), observation))
    assert info["cost"] == pytest.approx(-reward)
    assert not terminated and not truncated and not info["success"]
    for _ in range(4):
        *_, truncated, info = env.step(np.zeros(2))
    assert truncated and not info["success"]
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0]))
    positions = rollout_positions(CostMapConfig(), np.array([0.99, 0.0]), np.ones((3, 2)))
    assert positions.max() <= 1.0


def test_expert_beats_the_straight_line_and_recovers_from_a_push() -> None:
    config = CostMapConfig()
    env = CostMapEnv(config, 60)
    expert = CostMapExpert(config, 60)
    episode = rollout(env, expert.label, 60, seed=3)
    straight = rollout(env, lambda o: np.clip((np.array(config.goal) - o) / 0.05, -1, 1), 60,
                       seed=3)
    assert episode.success
    assert episode.episode_return > straight.episode_return + 3.0
    # push the mass off its plan halfway: the expert replans and still reaches the goal
    expert.reset()
    observation, _ = env.reset(seed=3)
    for t in range(60):
        if t == 20:
            env.unwrapped._position = env.unwrapped._position + np.array([0.3, -0.3])
            observation = env.unwrapped.position.astype(np.float32)
        observation, *_, info = env.step(expert.label(observation))
    assert expert.replans >= 1
    assert info["success"]


def test_render_and_grid_and_config_errors() -> None:
    env = CostMapEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame is not None and frame.shape == (128, 128, 3) and frame.dtype == np.uint8
    positions, cost = cost_grid(CostMapConfig(), 8)
    assert positions.shape == (64, 2) and cost.shape == (64,)
    with pytest.raises(ValueError, match="goal"):
        CostMapConfig(goal=(2.0, 0.0))
    with pytest.raises(ValueError, match="hills"):
        CostMapConfig(hills=((0.0, 0.0, 1.0, 0.0),))
    with pytest.raises(ValueError, match="render_mode"):
        CostMapEnv(render_mode="human")
