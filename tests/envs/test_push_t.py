"""Push-T on pymunk 7: the Gymnasium contract, coverage, reward and success, the pusher's
PD law, the frictionless push twist, pixels, checks, and the scripted two-sided expert."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mimetic.envs  # noqa: F401  (registers the environments)
from mimetic.envs.push_t import (
    TEE_COG,
    PushTConfig,
    PushTEnv,
    PushTExpert,
    boundary_samples,
    coverage,
    push_twist,
    rotation,
    tee_world,
)


def _state_with_block_at(pose: np.ndarray, agent: tuple[float, float] = (60.0, 60.0)
                         ) -> np.ndarray:
    """The state vector that puts the T's body origin at ``pose`` (set_state turns the
    block about its centre of gravity after placing it, as the reference does)."""
    x, y, theta = pose
    position = np.array([x, y]) - TEE_COG + rotation(theta) @ TEE_COG
    return np.array([*agent, *position, theta])


@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space")
@pytest.mark.parametrize("obs_type", ["state", "pixels_agent_pos"])
def test_the_environment_passes_gymnasiums_checker(obs_type: str) -> None:
    env = gymnasium.make("mimetic/PushT-v0", obs_type=obs_type, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    observation, info = env.reset(seed=0)
    assert env.observation_space.contains(observation) and 0 <= info["coverage"] <= 1


def test_coverage_is_the_covered_fraction_of_the_target() -> None:
    goal = tee_world(np.array([256.0, 256.0, 0.3]))
    assert coverage(goal, goal) == pytest.approx(1.0)
    assert coverage(tee_world(np.array([256.0, 500.0, 0.3])), goal) == 0.0
    # shifted 15 px along the bar: the bar keeps 105/120, the stem 15/30 of its area
    shifted = tee_world(np.array([256.0 + 15 * np.cos(0.3), 256.0 + 15 * np.sin(0.3), 0.3]))
    expected = (105 * 30 + 15 * 90) / (120 * 30 + 30 * 90)
    assert coverage(shifted, goal) == pytest.approx(expected, abs=1e-9)


def test_reward_and_success_follow_the_coverage() -> None:
    env = PushTEnv()
    goal = np.array(env.config.goal_pose)
    env.reset(options={"reset_to_state": _state_with_block_at(goal)})
    assert env.coverage() == pytest.approx(1.0, abs=1e-6)
    _, reward, terminated, truncated, info = env.step(np.array([60.0, 60.0]))
    assert reward == 1.0 and terminated and not truncated and info["success"]
    # a block 10 px off: coverage below the threshold, reward coverage / 0.95
    off = goal + np.array([10.0, 0.0, 0.0])
    env.reset(options={"reset_to_state": _state_with_block_at(off)})
    _, reward, terminated, _, info = env.step(np.array([60.0, 60.0]))
    assert not terminated and not info["success"] and info["coverage"] < 0.95
    assert reward == pytest.approx(info["coverage"] / 0.95)


def test_the_pusher_follows_its_pd_law_and_the_block_moves_only_when_pushed() -> None:
    env = PushTEnv()
    state = np.array([100.0, 100.0, 350.0, 350.0, 0.0])
    env.reset(options={"reset_to_state": state})
    position, velocity = np.array([100.0, 100.0]), np.zeros(2)
    target = np.array([150.0, 120.0])
    config = PushTConfig()
    for _ in range(config.substeps):  # the same law, integrated by hand
        velocity = velocity + (config.k_p * (target - position) - config.k_v * velocity) \
            * config.dt
        position = position + velocity * config.dt
    observation, *_ = env.step(target)
    np.testing.assert_allclose(observation[:2], position, atol=1e-6)
    np.testing.assert_allclose(observation[2:4], env.get_state()[2:4])
    block_before = observation[2:].copy()
    observation, *_ = env.step(target)
    np.testing.assert_allclose(observation[2:], block_before)  # untouched: at rest


def test_a_frictionless_push_through_the_centre_only_translates() -> None:
    direction = np.array([[1.0, 0.0], [0.0, 1.0]])
    velocity, spin = push_twist(np.array([[-10.0, 0.0], [-30.0, 0.0]]), direction)
    np.testing.assert_allclose(velocity[0], [1.0, 0.0])
    assert spin[0] == pytest.approx(0.0)
    assert spin[1] < 0 and 0 < velocity[1, 1] < 1  # off-centre: it turns, and moves slower


def test_outline_normals_point_out_of_the_t() -> None:
    from shapely.geometry import Point, Polygon
    from shapely.ops import unary_union

    pose = np.array([200.0, 230.0, 1.1])
    block = unary_union([Polygon(p).buffer(1e-6) for p in tee_world(pose)])
    points, normals = boundary_samples(pose)
    assert len(points) > 50
    for point, normal in zip(points, normals, strict=True):
        assert not block.contains(Point(*(point + 2.0 * normal)))
        assert block.contains(Point(*(point - 2.0 * normal)))


def test_pixel_observations_draw_the_target_the_block_and_the_pusher() -> None:
    env = PushTEnv(obs_type="pixels_agent_pos")
    observation, _ = env.reset(options={"reset_to_state": [60.0, 60.0, 400.0, 420.0, 0.0]})
    image = observation["pixels"]
    assert image.shape == (96, 96, 3) and image.dtype == np.uint8
    scale = 96 / 512
    row, column = int(60 * scale), int(60 * scale)  # rows are world y
    assert tuple(image[row, column]) == (65, 105, 225)  # the blue pusher
    gy, gx = int(256 * scale), int(256 * scale)
    assert tuple(image[gy + 2, gx]) == (144, 238, 144)  # the green target's bar
    np.testing.assert_allclose(observation["agent_pos"], [60.0, 60.0])


def test_bad_actions_and_states_are_refused() -> None:
    env = PushTEnv(max_episode_steps=1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected the pusher's 2 finite"):
        env.step(np.array([np.nan, 1.0]))
    env.step(np.array([10.0, 10.0]))
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(np.array([10.0, 10.0]))
    with pytest.raises(ValueError, match="state: expected 5 finite values"):
        env.set_state(np.zeros(4))
    with pytest.raises(ValueError, match="obs_type"):
        PushTEnv(obs_type="pixels")  # type: ignore[arg-type]


@pytest.mark.slow
def test_the_scripted_expert_succeeds_from_either_side() -> None:
    env = PushTEnv()
    successes, sides, covered = [], [], []
    for seed in range(20):
        expert = PushTExpert(seed=seed)
        observation, _ = env.reset(seed=500 + seed)
        for _ in range(300):
            observation, _, terminated, truncated, info = env.step(expert(observation))
            if terminated or truncated:
                break
        successes.append(info["success"])
        covered.append(info["coverage"])
        sides.append(expert.side)
    assert np.mean(successes) >= 0.8  # 0.95 on 100 held-out seeds (docs/diffusion.md)
    assert 0.2 < np.mean(np.array(sides) > 0) < 0.8
    assert np.mean(covered) > 0.85


def test_keypoint_observations_give_the_pose_back() -> None:
    from mimetic.envs.push_t import state_of

    env = PushTEnv(obs_type="environment_state_agent_pos")
    observation, _ = env.reset(seed=4)
    assert observation["environment_state"].shape == (16,)
    state = env.get_state()
    recovered = state_of(observation)
    np.testing.assert_allclose(recovered[:4], state[:4], atol=1e-9)
    assert np.cos(recovered[4] - state[4]) == pytest.approx(1.0)
    with pytest.raises(KeyError, match="environment_state"):
        state_of({"agent_pos": np.zeros(2)})
    # the expert acts the same from either observation
    first, second = PushTExpert(seed=1, noise=0.0), PushTExpert(seed=1, noise=0.0)
    np.testing.assert_allclose(first(observation), second(np.r_[state[:4], state[4] % 6.2832]),
                               atol=1e-3)
