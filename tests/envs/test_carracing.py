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
    action = pursuit_action(circle(), np.array([50.0, 0.0]), 0.0, 10.0, 0.0,
                            CarRacingExpert())
    assert action.shape == (3,) and action.dtype == np.float32
    assert action[0] < 0
    mirrored = pursuit_action(circle() * [1, -1], np.array([50.0, 0.0]), np.pi, 10.0, 0.0,
                              CarRacingExpert())
    assert mirrored[0] > 0


def test_speed_control_brakes_above_the_curvature_limit() -> None:
    expert = CarRacingExpert()
    tight = circle(radius=10.0, count=20)
    slow = pursuit_action(tight, tight[0], 0.0, 1.0, 0.0, expert)
    fast = pursuit_action(tight, tight[0], 0.0, 200.0, 0.0, expert)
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


def test_yaw_damping_opposes_the_rotation_and_the_old_expert_has_none() -> None:
    track = circle()
    still = pursuit_action(track, np.array([50.0, 0.0]), 0.0, 10.0, 0.0, CarRacingExpert())
    turning_left = pursuit_action(track, np.array([50.0, 0.0]), 0.0, 10.0, 2.0,
                                  CarRacingExpert())
    assert turning_left[0] > still[0]  # steer right against a counter-clockwise yaw
    old = CarRacingExpert.v0_2()
    assert pursuit_action(track, np.array([50.0, 0.0]), 0.0, 10.0, 2.0, old)[0] == \
        pursuit_action(track, np.array([50.0, 0.0]), 0.0, 10.0, 0.0, old)[0]


def test_the_expert_slows_down_off_the_road() -> None:
    track = circle()
    on_road = pursuit_action(track, np.array([50.0, 0.0]), 0.0, 60.0, 0.0, CarRacingExpert())
    off_road = pursuit_action(track, np.array([70.0, 0.0]), 0.0, 60.0, 0.0, CarRacingExpert())
    assert off_road[2] > 0 and off_road[1] == 0 and on_road[2] == 0


def test_dashboard_observations_and_course_checks() -> None:
    pytest.importorskip("Box2D")
    from mimetic.envs.carracing import (
        learner_features,
        make_dashboard_carracing,
        on_course,
    )

    env = make_dashboard_carracing(max_episode_steps=30)
    expert = CarRacingExpert()
    observation, _ = env.reset(seed=1)
    assert set(observation) == {"pixels", "dashboard"}
    for _ in range(30):
        observation, *_ = env.step(expert.label(observation, env))
    assert observation["dashboard"].shape == (3,) and observation["dashboard"][0] > 5
    assert on_course(env)
    assert learner_features(observation).shape == (24 * 24 + 3,)
    env.close()
