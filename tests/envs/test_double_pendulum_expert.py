"""The LQR expert of InvertedDoublePendulum-v5: the Riccati gain against a closed form, the
linearisation against a known linear map, and the expert itself checked before it teaches
(return, success, recovery from a push) against the zero action, which falls."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.collection.rollouts import rollout
from mimetic.envs.double_pendulum_expert import (
    DoublePendulumLQR,
    linearise,
    lqr_gain,
    observation_state,
)
from mimetic.envs.irl_tasks import double_pendulum_task, double_pendulum_v4_observations


def test_lqr_gain_of_a_scalar_integrator_is_the_golden_ratio_solution() -> None:
    # s' = s + u, cost s^2 + u^2: P = 1 + P - P^2 / (1 + P)  =>  P^2 - P - 1 = 0
    golden = (1 + np.sqrt(5)) / 2
    gain = lqr_gain(np.eye(1), np.eye(1), np.eye(1), np.eye(1))
    assert gain[0, 0] == pytest.approx(golden / (1 + golden), rel=1e-9)


def test_linearise_recovers_a_linear_map() -> None:
    a = np.array([[1.0, 0.1], [-0.3, 0.9]])
    b = np.array([[0.0], [0.5]])
    got_a, got_b = linearise(lambda s, u: a @ s + b @ u, np.array([0.2, -0.1]), np.zeros(1))
    np.testing.assert_allclose(got_a, a, atol=1e-8)
    np.testing.assert_allclose(got_b, b, atol=1e-8)


def test_observation_state_reads_angles_back_and_rejects_bad_input() -> None:
    theta = np.array([0.3, -0.2])
    obs = np.concatenate([[0.5], np.sin(theta), np.cos(theta), [1.0, 2.0, 3.0], [0.0]])
    np.testing.assert_allclose(observation_state(obs), [0.5, 0.3, -0.2, 1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"\(9,\)"):
        observation_state(np.zeros(11))
    with pytest.raises(ValueError, match="not finite"):
        observation_state(np.full(9, np.nan))


def _run(env: object, act: object, seed: int, push_at: int | None = None,
         push: tuple[float, float, float] = (0.0, 2.0, -2.0)) -> tuple[float, int, bool]:
    observation, _ = env.reset(seed=seed)  # type: ignore[attr-defined]
    total, success = 0.0, False
    for t in range(1000):
        if t == push_at:
            env.unwrapped.data.qvel[:] += np.array(push)  # type: ignore[attr-defined]
        observation, reward, terminated, truncated, info = env.step(  # type: ignore[attr-defined]
            act(observation))  # type: ignore[operator]
        total += float(reward)
        success = bool(info.get("success", False))
        if terminated or truncated:
            return total, t + 1, success
    return total, 1000, success


def test_expert_balances_to_the_time_limit_and_recovers_from_a_push() -> None:
    task = double_pendulum_task()
    env = task.make()
    expert = task.expert()
    assert task.terminates and task.horizon == 1000
    for seed in range(3):
        total, length, success = _run(env, expert.label, seed)
        assert length == 1000 and success and total > 9300, (seed, total, length)
        pushed, length, success = _run(env, expert.label, seed, push_at=300)
        assert length == 1000 and success and pushed > 9300, (seed, pushed, length)
    # the task is unstable: doing nothing falls within a few dozen steps, without success
    total, length, success = _run(env, lambda _: np.zeros(1), 0)
    assert length < 60 and not success and total < 600
    env.close()


def test_the_rollout_helper_reports_success_and_the_peer_layout() -> None:
    task = double_pendulum_task(horizon=40)
    env = task.make()
    episode = rollout(env, task.expert().label, task.horizon, 5)
    assert episode.success and len(episode.trajectory.actions) == 40
    assert not episode.trajectory.terminated
    peer = double_pendulum_v4_observations(episode.trajectory.observations.astype(np.float32))
    assert peer.shape == (41, 11) and np.all(peer[:, 9:] == 0)
    env.close()


def test_expert_rejects_bad_weights() -> None:
    env = double_pendulum_task(horizon=10).make()
    with pytest.raises(ValueError, match="state_weights"):
        DoublePendulumLQR(env, state_weights=(1.0, 1.0))
    with pytest.raises(ValueError, match="action_weight"):
        DoublePendulumLQR(env, action_weight=0.0)
    env.close()


def test_tasks_are_found_by_name() -> None:
    from mimetic.envs.irl_tasks import TASK_NAMES, continuous_irl_task

    assert continuous_irl_task("double-pendulum", 20).horizon == 20
    assert continuous_irl_task("cost-map").horizon == 60
    assert "double-pendulum" in TASK_NAMES
    with pytest.raises(ValueError, match="hopper"):
        continuous_irl_task("hopper")


def test_absorbing_episodes_run_to_the_horizon_with_zero_reward_after_the_fall() -> None:
    from mimetic.envs.irl_tasks import AbsorbAfterTermination

    task = double_pendulum_task(horizon=100)
    plain = task.make()
    _, fell_at, _ = _run(plain, lambda _: np.zeros(1), 3)
    env = AbsorbAfterTermination(task.make(), task.horizon)
    env.reset(seed=3)
    rewards, flags = [], []
    for step in range(1, 101):
        observation, reward, terminated, truncated, info = env.step(np.zeros(1))
        rewards.append(reward)
        flags.append(bool(info.get("absorbing", False)))
        assert not terminated and truncated == (step == 100)
        if step == fell_at:
            last = observation
        if step > fell_at:
            np.testing.assert_array_equal(observation, last)
    assert fell_at < 60 and not any(flags[:fell_at]) and all(flags[fell_at:])
    # v5 pays no alive bonus on the step that falls
    assert all(r == 0.0 for r in rewards[fell_at:]) and all(r > 0 for r in rewards[:fell_at - 1])
    with pytest.raises(ValueError, match="horizon"):
        AbsorbAfterTermination(task.make(), 0)
