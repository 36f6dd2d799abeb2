"""robosuite tasks for HYDRA: observations, seeding, the waypoint controller on the real arm,
and the scripted demonstrators' success rates and labels (extra ``robosuite``)."""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="the robosuite tasks need the robosuite extra")

from mimetic.algorithms.hydra import relabel
from mimetic.control.waypoints import (
    WaypointControllerConfig,
    pose_to_waypoint,
    waypoint_action,
    waypoint_reached,
)
from mimetic.core.rotations import quaternion_multiply, rotvec_to_quaternion
from mimetic.envs import robosuite
from mimetic.envs.robosuite import RobosuiteEnv
from mimetic.envs.robosuite_experts import (
    HORIZONS,
    DemonstratorNoise,
    ExpertConfig,
    scripted_demonstration,
    settled,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lift() -> Iterator[RobosuiteEnv]:
    env = RobosuiteEnv("Lift", "state", max_episode_steps=HORIZONS["Lift"])
    yield env
    env.close()


def test_state_observations_and_seeded_resets(lift: RobosuiteEnv) -> None:
    np.random.seed(123)  # noqa: NPY002 - the global state robosuite uses must be left alone
    outside = np.random.get_state()[1].copy()  # noqa: NPY002
    first, info = lift.reset(seed=7)
    assert lift.observation_space.contains(first) and info == {"success": False}
    assert first["proprio"].shape == (9,) and first["object"].shape == (lift.object_size,)
    np.testing.assert_allclose(np.linalg.norm(first["proprio"][3:7]), 1.0, atol=1e-6)
    np.testing.assert_array_equal(np.random.get_state()[1], outside)  # noqa: NPY002
    lift.reset(seed=8)
    again, _ = lift.reset(seed=7)
    np.testing.assert_allclose(again["object"], first["object"])
    other, _ = lift.reset(seed=8)
    assert not np.allclose(other["object"][:3], first["object"][:3])


def test_bad_actions_and_arguments_are_named(lift: RobosuiteEnv) -> None:
    lift.reset(seed=0)
    with pytest.raises(ValueError, match=r"action: expected 7 values"):
        lift.step(np.zeros(6))
    with pytest.raises(ValueError, match="NaN"):
        lift.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match="task: expected one of"):
        RobosuiteEnv("Door")


def test_the_extra_is_named_when_robosuite_is_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "robosuite" else real(name, *a))
    with pytest.raises(ModuleNotFoundError, match=r"mimetic\[robosuite\]"):
        robosuite.require_robosuite()


def test_camera_frames_are_flipped_upright() -> None:
    env = RobosuiteEnv("Lift", "pixels", image_size=32, max_episode_steps=5)
    try:
        observation, _ = env.reset(seed=0)
        raw = env.raw_observation()
        for key, camera in robosuite.CAMERAS.items():
            assert observation[key].shape == (32, 32, 3) and observation[key].dtype == np.uint8
            np.testing.assert_array_equal(observation[key], raw[f"{camera}_image"][::-1])
        # agentview looks at the robot from the front: the robot (dark) is in the top rows
        image = observation["agentview"].astype(float)
        assert image[:6].mean() < image[-6:].mean()
    finally:
        env.close()


def test_the_waypoint_controller_reaches_a_waypoint_on_the_arm(lift: RobosuiteEnv) -> None:
    lift.reset(seed=3)
    position, quaternion = lift.eef_pose()
    turned = quaternion_multiply(rotvec_to_quaternion(np.array([0.0, 0.0, 0.4])), quaternion)
    target = pose_to_waypoint(position + np.array([0.1, -0.08, -0.06]), turned, -1.0)
    config = WaypointControllerConfig()
    steps = 0
    while not waypoint_reached(*lift.eef_pose(), target, config):
        lift.step(waypoint_action(*lift.eef_pose(), target, config))
        steps += 1
        assert steps < 100, "the arm did not reach the waypoint in 100 steps"
    assert steps > 3


@pytest.mark.parametrize(("task", "episodes"), [("Lift", 5), ("Stack", 3),
                                                ("PickPlaceCan", 5)])
def test_the_noisy_demonstrators_succeed(task: str, episodes: int) -> None:
    env = RobosuiteEnv(task, "state", max_episode_steps=HORIZONS[task])
    try:
        outcomes = [scripted_demonstration(env, seed) for seed in range(episodes)]
    finally:
        env.close()
    assert [ok for _, ok in outcomes] == [True] * episodes
    trajectory = outcomes[0][0]
    labels = trajectory.labels
    assert labels is not None and set(np.unique(labels["modes"])) == {0, 1}
    assert labels["waypoints"].shape == (len(trajectory), 7)
    # relabelling replaces exactly the waypoint steps' (noisy) actions
    clean = relabel(trajectory)
    dense = labels["modes"] == 1
    np.testing.assert_array_equal(clean.actions[dense], trajectory.actions[dense])
    assert np.abs(clean.actions[~dense] - trajectory.actions[~dense]).mean() > 0.05


def test_minimum_jerk_demonstrators_are_not_the_relabelling_controller(lift: RobosuiteEnv
                                                                       ) -> None:
    """Without noise, relabelling a controller demonstrator's episode changes nothing (its
    actions are the relabelling controller's), while the minimum-jerk demonstrator's
    waypoint steps are relabelled into different actions: relabelling is not an oracle
    denoiser of the demonstrator here."""
    moved = {}
    for motion in ("controller", "minimum-jerk"):
        trajectory, ok = scripted_demonstration(lift, 4, replace(ExpertConfig(), motion=motion),
                                                noisy=False)
        assert ok
        waypoint = (trajectory.labels or {})["modes"] == 0
        moved[motion] = float(np.abs(relabel(trajectory).actions[waypoint]
                                     - trajectory.actions[waypoint]).mean())
    assert moved["controller"] < 1e-9
    assert moved["minimum-jerk"] > 0.05
    with pytest.raises(ValueError, match="motion"):
        ExpertConfig(motion="straight")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="path_speed"):
        ExpertConfig(path_speed=(0.03, 0.01))


def test_a_segment_settles_once_its_hand_stops_closing_on_the_waypoint() -> None:
    config = ExpertConfig(settle_steps=3, settle_progress=0.002, settle_radius=0.05)
    closing = [0.2, 0.1, 0.06, 0.04, 0.03, 0.02]
    stalled = [0.2, 0.1, 0.031, 0.0305, 0.030, 0.0295]
    assert not settled(closing, True, config)  # still closing: 2 cm in 3 steps
    assert settled(stalled, True, config)  # 1.5 mm in 3 steps, 3 cm away
    assert not settled(stalled, False, config)  # the path is not travelled yet
    assert not settled(stalled[:3], True, config)  # too few steps to tell
    assert not settled([0.2, 0.1, 0.09, 0.09, 0.09, 0.09], True, config)  # a pause far away
    with pytest.raises(ValueError, match="settle_steps"):
        ExpertConfig(settle_steps=0)


def test_a_noise_pause_does_not_end_a_segment_as_a_stall(lift: RobosuiteEnv) -> None:
    """Long, frequent pauses near the waypoint would look like a stall: each waypoint segment
    still ends at its waypoint (within the controller's tolerance), not where a pause began."""
    pauses = DemonstratorNoise(jitter=0.0, pause_probability=0.15, pause_steps=(6, 6),
                               detour_probability=0.0)
    config = replace(ExpertConfig(), noise=pauses, settle_steps=3)
    for seed in (1, 2):
        trajectory, ok = scripted_demonstration(lift, seed, config)
        assert ok
        labels = trajectory.labels or {}
        modes, waypoints = labels["modes"], labels["waypoints"]
        position = np.asarray(trajectory.observations["proprio"])[:, :3]  # type: ignore[index]
        for t in np.flatnonzero((modes[1:] == 1) & (modes[:-1] == 0)) + 1:
            assert np.linalg.norm(position[t] - waypoints[t - 1, :3]) < 0.012, (seed, t)
