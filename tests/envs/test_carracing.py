"""The privileged CarRacing expert: its geometry, and that it drives (needs box2d)."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.envs.carracing import CarRacingExpert, make_carracing, pursuit_action


def circle(count: int = 200, radius: float = 50.0) -> np.ndarray:
    angles = np.linspace(0, 2 * np.pi, count, endpoint=False)
    return radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)


def test_pursuit_steers_towards_a_point_on_the_left_with_negative_steer() -> None:
    # counter-clockwise circle; the car sits on it at angle 0 facing +y (hull angle 0),
    # so the track bends left: CarRacing's steer < 0 turns left
    action = pursuit_action(circle(), np.array([50.0, 0.0]), 0.0, 10.0, CarRacingExpert())
    assert action.shape == (3,) and action.dtype == np.float32
    assert action[0] < 0
    mirrored = pursuit_action(circle() * [1, -1], np.array([50.0, 0.0]), np.pi, 10.0,
                              CarRacingExpert())
    assert mirrored[0] > 0


def test_speed_control_brakes_above_the_curvature_limit() -> None:
    expert = CarRacingExpert()
    tight = circle(radius=10.0, count=20)
    slow = pursuit_action(tight, tight[0], 0.0, 1.0, expert)
    fast = pursuit_action(tight, tight[0], 0.0, 200.0, expert)
    assert slow[1] > 0 and slow[2] == 0
    assert fast[1] == 0 and fast[2] > 0


def test_expert_needs_the_simulator() -> None:
    with pytest.raises(ValueError, match="privileged"):
        CarRacingExpert().label(np.zeros((96, 96, 3), np.uint8))


def test_expert_drives_along_the_track() -> None:
    pytest.importorskip("Box2D")
    env = make_carracing()
    expert = CarRacingExpert()
    observation, _ = env.reset(seed=3)
    total = 0.0
    for _ in range(150):
        observation, reward, terminated, _truncated, _ = env.step(expert.label(observation, env))
        total += float(reward)
        assert not terminated
    env.close()
    assert observation.shape == (96, 96, 3) and observation.dtype == np.uint8
    # a random policy loses ~0.1 per step; the expert collects tiles (~3 points each)
    assert total > 60.0
