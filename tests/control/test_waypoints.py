"""The waypoint controller and HYDRA's action relabelling, as pure functions."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.control.waypoints import (
    WaypointControllerConfig,
    minimum_jerk,
    minimum_jerk_path,
    pose_to_waypoint,
    relabel_actions,
    segment_waypoints,
    waypoint_action,
    waypoint_errors,
    waypoint_reached,
)
from mimetic.core.rotations import quaternion_multiply, rotvec_to_quaternion

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # a gripper pointing down: 180 degrees about x


def integrate(position: np.ndarray, quaternion: np.ndarray, action: np.ndarray,
              config: WaypointControllerConfig) -> tuple[np.ndarray, np.ndarray]:
    """An ideal delta-pose controller: the pose moves by exactly the commanded step."""
    position = position + action[:3] * config.max_translation
    turn = rotvec_to_quaternion(action[3:6] * config.max_rotation)
    return position, quaternion_multiply(turn, quaternion)


def test_the_action_is_a_clipped_proportional_step_with_the_waypoints_gripper() -> None:
    config = WaypointControllerConfig(speed=0.6, rotation_speed=0.4, gain=1.0)
    w = pose_to_waypoint(np.array([0.01, -0.2, 0.0]), DOWN, 1.0)
    action = waypoint_action(np.zeros(3), DOWN, w, config)
    # 0.01 m / 0.05 m = 0.2 (inside the limit); -0.2 / 0.05 = -4 -> clipped to -0.6
    np.testing.assert_allclose(action, [0.2, -0.6, 0.0, 0.0, 0.0, 0.0, 1.0], atol=1e-9)
    turned = quaternion_multiply(rotvec_to_quaternion(np.array([0.0, 0.0, 0.1])), DOWN)
    w = pose_to_waypoint(np.zeros(3), turned, -1.0)
    action = waypoint_action(np.zeros(3), DOWN, w, config)
    np.testing.assert_allclose(action, [0, 0, 0, 0, 0, 0.1 / 0.5, -1.0], atol=1e-9)


def test_the_controller_reaches_a_waypoint_and_reports_it() -> None:
    config = WaypointControllerConfig()
    target_quaternion = quaternion_multiply(rotvec_to_quaternion(np.array([0.2, -0.3, 0.9])),
                                            DOWN)
    w = pose_to_waypoint(np.array([0.3, -0.2, 0.15]), target_quaternion, 1.0)
    position, quaternion = np.zeros(3), DOWN
    assert not waypoint_reached(position, quaternion, w, config)
    step = 0
    while not waypoint_reached(position, quaternion, w, config):
        position, quaternion = integrate(position, quaternion,
                                         waypoint_action(position, quaternion, w, config),
                                         config)
        step += 1
        assert step < 200, "the waypoint was not reached in 200 steps"
    translation, rotation = waypoint_errors(position, quaternion, w)
    assert np.linalg.norm(translation) <= config.position_tolerance
    assert np.linalg.norm(rotation) <= config.rotation_tolerance
    assert 5 < step < 60  # 0.4 m at 0.03 m per step, then the proportional tail


def test_relabelling_keeps_dense_steps_and_makes_waypoint_steps_the_controllers() -> None:
    rng = np.random.default_rng(0)
    config = WaypointControllerConfig()
    length = 12
    positions = rng.normal(scale=0.1, size=(length + 1, 3))
    quaternions = np.tile(DOWN, (length + 1, 1))
    waypoints = np.tile(pose_to_waypoint(np.array([0.2, 0.0, 0.1]), DOWN, -1.0), (length, 1))
    modes = np.array([0, 0, 0, 0, 1, 1, 1, 0, 0, 0, 1, 1])
    noisy = rng.uniform(-1, 1, size=(length, 7))
    relabelled = relabel_actions(noisy, positions, quaternions, waypoints, modes, config)
    dense = modes == 1
    np.testing.assert_array_equal(relabelled[dense], noisy[dense])
    expected = waypoint_action(positions[:length], quaternions[:length], waypoints, config)
    np.testing.assert_allclose(relabelled[~dense], expected[~dense])
    assert not np.allclose(relabelled[~dense], noisy[~dense])
    # consistent with reaching w: every relabelled step lowers the distance to it
    for t in np.flatnonzero(~dense):
        after, _ = integrate(positions[t], quaternions[t], relabelled[t], config)
        assert np.linalg.norm(waypoints[t, :3] - after) < np.linalg.norm(
            waypoints[t, :3] - positions[t])


def test_segment_waypoints_are_the_poses_where_segments_end() -> None:
    positions = np.arange(7 * 3, dtype=float).reshape(7, 3)
    quaternions = np.tile(DOWN, (7, 1))
    gripper = np.array([-1, -1, 1, 1, 1, -1.0])
    modes = np.array([0, 0, 1, 1, 0, 0])
    w = segment_waypoints(positions, quaternions, gripper, modes)
    np.testing.assert_allclose(w[:2, :3], np.tile(positions[2], (2, 1)))
    np.testing.assert_allclose(w[2:4, :3], np.tile(positions[4], (2, 1)))
    np.testing.assert_allclose(w[4:, :3], np.tile(positions[6], (2, 1)))
    np.testing.assert_allclose(w[:, 6], [-1, -1, 1, 1, -1, -1])


def test_bad_input_is_named() -> None:
    w = pose_to_waypoint(np.zeros(3), DOWN, 1.0)
    with pytest.raises(ValueError, match=r"waypoints: expected shape \(\.\.\., 7\)"):
        waypoint_action(np.zeros(3), DOWN, w[:6])
    with pytest.raises(ValueError, match="waypoints: contains NaN"):
        waypoint_action(np.zeros(3), DOWN, np.full(7, np.nan))
    with pytest.raises(ValueError, match="modes: entry 1 is 2"):
        relabel_actions(np.zeros((2, 7)), np.zeros((2, 3)), np.tile(DOWN, (2, 1)),
                        np.tile(w, (2, 1)), np.array([0, 2]))
    with pytest.raises(ValueError, match=r"actions: expected \(T, 7\)"):
        relabel_actions(np.zeros((2, 6)), np.zeros((2, 3)), np.tile(DOWN, (2, 1)),
                        np.tile(w, (2, 1)), np.array([0, 1]))
    with pytest.raises(ValueError, match="speed"):
        WaypointControllerConfig(speed=1.5)


def test_the_minimum_jerk_path_starts_still_ends_at_w_and_bows_at_its_middle() -> None:
    s = minimum_jerk(np.linspace(0, 1, 201))
    assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) >= 0)
    velocity = np.gradient(s, 1 / 200)
    assert velocity[0] < 1e-3 and velocity[-1] < 1e-3
    assert velocity.max() == pytest.approx(1.875, rel=1e-3)  # the peak: 15/8 of the mean
    start = np.array([0.1, 0.0, 1.0])
    turned = quaternion_multiply(rotvec_to_quaternion(np.array([0.0, 0.0, 0.6])), DOWN)
    w = pose_to_waypoint(np.array([0.3, 0.0, 1.0]), turned, 1.0)
    bow = np.array([0.0, 0.05, 0.0])
    path = minimum_jerk_path(start, DOWN, w, 20, bow)
    assert path.shape == (20, 7)
    np.testing.assert_allclose(path[-1], w)
    np.testing.assert_allclose(path[9, 1], 0.05 * np.sin(np.pi * minimum_jerk(0.5)), atol=1e-12)
    np.testing.assert_allclose(path[:, 0], 0.1 + 0.2 * minimum_jerk(np.arange(1, 21) / 20))
    assert np.all(path[:, 6] == 1.0)
    # the orientation turns by s_k of the whole turn
    _, rotation = waypoint_errors(start, DOWN, path[9])
    np.testing.assert_allclose(np.linalg.norm(rotation), 0.6 * minimum_jerk(0.5), atol=1e-9)
    # an ideal arm tracking it moves like neither the straight controller nor in one step
    config = WaypointControllerConfig()
    straight = waypoint_action(start, DOWN, w, config)
    first = (path[0, :3] - start) / config.max_translation
    assert np.linalg.norm(first) < 0.1 < np.linalg.norm(straight[:3])
    with pytest.raises(ValueError, match="steps"):
        minimum_jerk_path(start, DOWN, w, 0)
    with pytest.raises(ValueError, match="bow"):
        minimum_jerk_path(start, DOWN, w, 5, np.array([np.nan, 0, 0]))
