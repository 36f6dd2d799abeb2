"""The waypoint controller and HYDRA's action relabelling, as pure functions."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.control.waypoints import (
    WaypointControllerConfig,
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
