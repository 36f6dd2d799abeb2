"""The GCL / GAIL / AIRL loop around PPO: demonstrations in, learning on the point mass,
the caller's random state untouched."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from mimetic.collection.rollouts import rollout
from mimetic.core.types import Trajectory
from mimetic.envs.cost_map import CostMapConfig, CostMapEnv, position_cost
from mimetic.envs.cost_map_expert import CostMapExpert
from mimetic.irl.continuous import IrlLearnerConfig, learn_reward, reoptimise
from mimetic.irl.imitation_peer import imitation_reference
from mimetic.irl.metrics import transition_reward_correlation
from mimetic.irl.ppo import PPOConfig, ReturnScale
from mimetic.irl.transitions import transitions_of
from mimetic.peers import PeerUnavailable

CONFIG = CostMapConfig()


@pytest.fixture(scope="module")
def demonstrations() -> list[Trajectory]:
    env, expert = CostMapEnv(CONFIG, 60), CostMapExpert(CONFIG, 60)
    out = []
    for seed in range(10):
        expert.reset()
        out.append(rollout(env, expert.label, 60, seed=100 + seed).trajectory)
    return out


def _make() -> CostMapEnv:
    return CostMapEnv(CONFIG, 60)


def _mean_return(act: object, seeds: range) -> float:
    env = _make()
    return float(np.mean([rollout(env, act, 60, seed).episode_return  # type: ignore[arg-type]
                          for seed in seeds]))


def test_transitions_of(demonstrations: list[Trajectory]) -> None:
    transitions = transitions_of(demonstrations[:2])
    assert len(transitions) == 120
    assert transitions.episodes() == [slice(0, 60), slice(60, 120)]
    np.testing.assert_allclose(transitions.next_observations[0], transitions.observations[1])
    assert not transitions.terminated.any()
    with pytest.raises(ValueError, match="at least one"):
        transitions_of([])
    with pytest.raises(ValueError, match=r"demonstrations\[0\]: expected vector"):
        transitions_of([Trajectory({"a": np.zeros((2, 2))}, np.zeros((1, 2)))])
    with pytest.raises(ValueError, match="sizes differ"):
        transitions_of([demonstrations[0], Trajectory(np.zeros((3, 3)), np.zeros((2, 2)))])


def test_return_scale_divides_by_the_return_std() -> None:
    rewards = np.random.default_rng(0).normal(2.0, 3.0, (500, 4))
    scaled = ReturnScale(4, gamma=0.0)(rewards, np.zeros((500, 4), bool))
    np.testing.assert_allclose(scaled, rewards / rewards.std(), rtol=1e-9)


def test_bad_config_and_mismatched_demonstrations(demonstrations: list[Trajectory]) -> None:
    with pytest.raises(ValueError, match="method"):
        IrlLearnerConfig(method="irl")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_steps"):
        PPOConfig(n_steps=0)
    wrong = [Trajectory(np.zeros((4, 3), np.float32), np.zeros((3, 2), np.float32))]
    with pytest.raises(ValueError, match="observations of size 3"):
        learn_reward(_make, wrong, IrlLearnerConfig(steps=10), progress=False)


@pytest.mark.parametrize("method", ["gcl", "gail"])
def test_learning_on_the_point_mass(method: str, demonstrations: list[Trajectory]) -> None:
    """A few seconds of GCL or GAIL: the policy moves toward the goal (a policy that stays
    put scores about -115 here, the expert about -45) and the learned reward correlates
    with the true one on the demonstrations and a random policy's transitions."""
    torch_state = torch.random.get_rng_state()
    numpy_state = np.random.get_state()  # noqa: NPY002
    config = IrlLearnerConfig(method=method, steps=30_000,  # type: ignore[arg-type]
                              ppo=PPOConfig(n_envs=8, n_steps=240))
    result = learn_reward(_make, demonstrations, config, progress=False)
    assert torch.equal(torch.random.get_rng_state(), torch_state)
    assert np.array_equal(np.random.get_state()[1], numpy_state[1])  # noqa: NPY002
    assert result.env_steps == 30_720 and len(result.rounds) == 16
    assert result.curve[0][0] == 60 * 8  # the first episodes end together
    stay = _mean_return(lambda o: np.zeros(2), range(1000, 1010))
    learned = _mean_return(result.act, range(1000, 1010))
    assert learned > stay + 15.0, (learned, stay)
    generator = np.random.default_rng(0)
    env = _make()
    randoms = [rollout(env, lambda _: generator.uniform(-1, 1, 2), 60, s).trajectory
               for s in range(5)]
    pool = transitions_of(demonstrations + randoms)
    truth = -position_cost(CONFIG, pool.next_observations)
    assert transition_reward_correlation(truth, result.reward, pool) > 0.5


def test_reoptimising_the_true_reward_matches_plain_rl(demonstrations: list[Trajectory]
                                                       ) -> None:
    def true_reward(obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray,
                    terminated: np.ndarray) -> np.ndarray:
        return -position_cost(CONFIG, next_obs)

    result = reoptimise(_make, true_reward, demonstrations, IrlLearnerConfig(steps=20_000),
                        progress=False)
    assert result.method == "FrozenReward"
    assert result.rounds == []
    stay = _mean_return(lambda o: np.zeros(2), range(1000, 1010))
    assert _mean_return(result.act, range(1000, 1010)) > stay + 10.0


def test_imitation_reference_checks_before_running(tmp_path: Path,
                                                   demonstrations: list[Trajectory]) -> None:
    from mimetic.envs.irl_tasks import ContinuousIrlTask, cost_map_task

    task = cost_map_task()
    no_peer = ContinuousIrlTask("nowhere", 60, task.make, task.expert, None)
    transitions = transitions_of(demonstrations)
    with pytest.raises(ValueError, match="no counterpart"):
        imitation_reference(sys.executable, "gail", no_peer, transitions, IrlLearnerConfig(),
                            0, [1], tmp_path)
    with pytest.raises(PeerUnavailable, match=r"no such interpreter.*irl_reference\.py"):
        imitation_reference(str(tmp_path / "python"), "gail", task, transitions,
                            IrlLearnerConfig(), 0, [1], tmp_path)


def test_the_pool_records_which_round_produced_each_step() -> None:
    from mimetic.irl.continuous import _Episodes

    pool = _Episodes(n_envs=2, retained=2)
    obs, acts = np.zeros((3, 2, 1)), np.zeros((3, 2, 1))
    # env 0 ends at step 1 of round 0; env 1 runs on into round 1 and ends at its step 0
    pool.add_round(obs, acts, obs, np.array([[0, 0], [1, 0], [0, 0]]), {"w": torch.zeros(1)})
    pool.add_round(obs, acts, obs, np.array([[0, 1], [0, 0], [1, 0]]), {"w": torch.ones(1)})
    episodes = pool.episodes()
    schedules = sorted(e.schedule() for e in episodes)
    assert schedules == [((0, 0),), ((0, 0), (1, 1)), ((0, 0), (1, 3))]
    straddler = next(e for e in episodes if e.schedule() == ((0, 0), (1, 3)))
    np.testing.assert_array_equal(straddler.producers, [0, 0, 0, 1])  # 3 + 1 steps
    assert set(pool.snapshots) == {0, 1}
    pool.add_round(obs, acts, obs, np.array([[1, 1], [0, 0], [0, 0]]), {"w": torch.ones(1)})
    assert set(pool.snapshots) == {0, 1, 2}  # round 1's pooled straddlers hold round-0 steps
    assert ((1, 0), (2, 2)) in {e.schedule() for e in pool.episodes()}
    pool.add_round(obs, acts, obs, np.zeros((3, 2)), {"w": torch.ones(1)})
    assert set(pool.snapshots) == {1, 2, 3}  # round 0's last episodes left: its policy too


@pytest.mark.parametrize("importance", ["per-step", "trajectory"])
def test_gcl_logs_each_rounds_effective_sample_size(importance: str,
                                                    demonstrations: list[Trajectory]) -> None:
    """Both estimators of log Z run in the loop and report, per round, the effective sample
    size of their weights and of the whole-trajectory weights (the same for 'trajectory')."""
    from mimetic.irl.gcl import GCLConfig

    config = IrlLearnerConfig(method="gcl", steps=960, ppo=PPOConfig(n_envs=2, n_steps=240),
                              gcl=GCLConfig(importance=importance,  # type: ignore[arg-type]
                                            updates_per_round=2, sample_batch=16))
    result = learn_reward(_make, demonstrations, config, progress=False)
    assert len(result.rounds) == 2
    for log in result.rounds:
        assert 0 < log.effective_sample_size <= 1
        assert 0 < log.trajectory_effective_sample_size <= 1
        if importance == "trajectory":
            assert log.effective_sample_size == log.trajectory_effective_sample_size
