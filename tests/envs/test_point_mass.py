"""The two-way point mass: the expert succeeds both ways, and averaging its modes crashes."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mimetic.envs  # noqa: F401  (registers mimetic/PointMass-v0)
from mimetic.envs.point_mass import (
    PointMassConfig,
    PointMassEnv,
    TwoWayExpert,
    two_way_command,
)


def drive(env: PointMassEnv, act, seed: int) -> tuple[dict, np.ndarray]:  # type: ignore[no-untyped-def]
    observation, _ = env.reset(seed=seed)
    path = [observation]
    info: dict = {}
    for _ in range(env.horizon):
        observation, _, terminated, truncated, info = env.step(act(observation))
        path.append(observation)
        if terminated or truncated:
            break
    return info, np.array(path)


def test_passes_gymnasiums_checker_and_is_registered() -> None:
    check_env(PointMassEnv(), skip_render_check=False)
    assert gymnasium.make("mimetic/PointMass-v0").reset(seed=0)[0].shape == (2,)


def test_the_expert_succeeds_on_both_sides_about_equally_often() -> None:
    env = PointMassEnv()
    expert = TwoWayExpert(seed=1)
    sides = []
    for seed in range(40):
        expert.reset()
        info, path = drive(env, expert, seed)
        assert info["success"] and not info["collision"]
        sides.append(np.sign(path[:, 0][np.argmin(np.abs(path[:, 1]))]))
    assert 10 <= sides.count(1.0) <= 30 and sides.count(1.0) + sides.count(-1.0) == 40


def test_averaging_the_two_modes_drives_into_the_obstacle() -> None:
    config = PointMassConfig()
    env = PointMassEnv(config)

    def average(observation: np.ndarray) -> np.ndarray:
        left = two_way_command(np.asarray(observation, np.float64), -1.0, config, 0.2)
        right = two_way_command(np.asarray(observation, np.float64), 1.0, config, 0.2)
        return ((left + right) / 2).astype(np.float32)

    info, _ = drive(env, average, seed=0)
    assert info["collision"] and not info["success"]


def test_a_queried_expert_keeps_to_the_side_the_mass_is_on() -> None:
    expert = TwoWayExpert(seed=0)
    expert.side = -1.0
    assert expert.label(np.array([0.4, -0.3]))[0] > 0  # already right of centre: stay right
    assert expert.label(np.array([0.0, -0.6]))[0] < 0  # undecided: the episode's side
    with pytest.raises(ValueError, match="2,"):
        expert.label(np.zeros(3))


def test_bad_settings_and_actions_are_refused() -> None:
    with pytest.raises(ValueError, match="start: expected outside the obstacle"):
        PointMassConfig(start=(0.0, 0.1))
    env = PointMassEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0], np.float32))
    assert env.render() is None
    image = PointMassEnv(render_mode="rgb_array")
    image.reset(seed=0)
    frame = image.render()
    assert frame is not None and frame.shape == (96, 96, 3)
