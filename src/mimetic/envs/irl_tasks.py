"""Continuous-control tasks of the inverse-RL study and benchmark, with their experts.

* :func:`cost_map_task` -- :class:`mimetic.envs.cost_map.CostMapEnv` with the trajectory-
  optimising :class:`mimetic.envs.cost_map_expert.CostMapExpert`;
* :func:`reacher_task` -- Reacher-v5 (extra ``mujoco``) with
  :class:`mimetic.envs.experts.ReacherExpert`;
* :func:`double_pendulum_task` -- InvertedDoublePendulum-v5 (extra ``mujoco``), an unstable
  system whose episodes end when it falls, with the LQR expert of
  :class:`mimetic.envs.double_pendulum_expert.DoublePendulumLQR`.

Each names how imitation 1.0.1 (in its own venv, gymnasium 0.29) builds the same task, for
side-by-side runs: the cost map from this package's file, the MuJoCo tasks as their ``-v4``
versions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import gymnasium as gym
import numpy as np


@dataclass
class ContinuousIrlTask:
    """What inverse-RL studies and benchmarks need of a continuous-control task."""

    name: str
    horizon: int
    make: Callable[..., Any]
    expert: Callable[[], Any]
    """A fresh expert with label(obs) and reset()."""
    peer_env: dict[str, Any] | None
    cost_map: Any = None
    noisy_expert: Callable[[], Any] | None = None
    """The expert whose actions are perturbed in the reward pool (default: expert); the
    cost-map expert follows its first plan there instead of replanning at every step."""
    peer_observations: Callable[[np.ndarray], np.ndarray] | None = None
    """Our observations as the peer's environment has them (the -v4 tasks have more)."""
    terminates: bool = False
    """Episodes can end before the horizon (imitation must be told to allow it)."""
    control_cost: bool = False
    """The true reward charges for the action (Reacher-v5's ``-|a|^2``): where GCL's
    ``w_u |u|^2`` term belongs."""


class Stateless:
    """A stateless labelling function as an expert with ``reset``."""

    def __init__(self, label: Callable[[Any], Any]) -> None:
        self.label = label

    def reset(self) -> None:
        pass


def cost_map_task(horizon: int = 60) -> ContinuousIrlTask:
    """The cost-map point mass, demonstrated by trajectory optimisation on the hidden cost."""
    from mimetic.envs.cost_map import CostMapConfig, CostMapEnv
    from mimetic.envs.cost_map_expert import CostMapExpert

    config = CostMapConfig()

    def make(render_mode: str | None = None) -> Any:
        return CostMapEnv(config, horizon, render_mode=render_mode)

    source = Path(__file__).resolve().parent / "cost_map.py"
    return ContinuousIrlTask(
        "cost-map", horizon, make, lambda: CostMapExpert(config, horizon),
        {"kind": "file", "path": str(source), "class": "CostMapEnv",
         "kwargs": {"max_episode_steps": horizon}}, cost_map=config,
        noisy_expert=lambda: CostMapExpert(config, horizon, replan_tolerance=np.inf))


def reacher_task(horizon: int = 50) -> ContinuousIrlTask:
    """Reacher-v5 with the IK + PD expert (raises naming the extra 'mujoco' without it)."""
    from mimetic.envs.experts import ReacherExpert
    from mimetic.envs.tasks import _reacher_env

    def make(render_mode: str | None = None) -> Any:
        return _reacher_env(horizon, render_mode=render_mode)

    make().close()  # fails early, naming the extra
    return ContinuousIrlTask(
        "reacher", horizon, make, lambda: Stateless(ReacherExpert().label),
        {"kind": "gymnasium", "id": "Reacher-v4", "kwargs": {}},
        peer_observations=reacher_v4_observations, control_cost=True)


def reacher_v4_observations(observations: np.ndarray) -> np.ndarray:
    """Reacher-v5's 10-D observation as Reacher-v4's 11-D one: v4 also carries the (always
    zero) z component of the fingertip-to-target vector."""
    return np.concatenate([observations, np.zeros((len(observations), 1), np.float32)], 1)


class BalancedToTheEnd(gym.Wrapper):
    """``info["success"]`` is True on the last step of an episode that reached its time
    limit without terminating (the pendulum never fell)."""

    def step(self, action: Any) -> Any:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if truncated and not terminated:
            info = {**info, "success": True}
        return observation, reward, terminated, truncated, info


class AbsorbAfterTermination(gym.Wrapper):
    """Episodes that go on after the wrapped env terminates, in an absorbing state, to a
    fixed ``horizon``: the last observation is held, the reward is 0, ``terminated`` is never
    raised and ``truncated`` comes at ``horizon`` steps (``info["absorbing"]`` marks those
    steps).

    With early termination an inverse-RL learner's reward decides alone whether ending the
    episode pays: a positive one (GAIL's ``-log(1 - D)``) rewards surviving whatever is done,
    a negative one (GCL's cost, often AIRL's ``f``) rewards falling at once. In an absorbing
    state the learned reward is also paid after the fall, so the discriminator or cost judges
    the fallen state against the demonstrations, which never reach it (Kostrikov et al.
    2019, "Discriminator-Actor-Critic", ICLR; seals' ``AbsorbAfterDoneWrapper`` does the
    same for imitation's fixed-horizon tasks). Wrap only the envs a learner trains on; score
    on the plain env (the true return is the same: 0 after the fall)."""

    def __init__(self, env: Any, horizon: int) -> None:
        super().__init__(env)
        if horizon < 1:
            raise ValueError(f"horizon: expected >= 1, got {horizon}")
        self.horizon = horizon
        self._steps = 0
        self._absorbed: Any = None

    def reset(self, **kwargs: Any) -> Any:
        self._steps, self._absorbed = 0, None
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> Any:
        self._steps += 1
        truncated = self._steps >= self.horizon
        if self._absorbed is not None:
            return self._absorbed, 0.0, False, truncated, {"absorbing": True}
        observation, reward, terminated, inner_truncated, info = self.env.step(action)
        if terminated:
            self._absorbed = observation
        return observation, reward, False, truncated or bool(inner_truncated), info


def double_pendulum_task(horizon: int = 1000) -> ContinuousIrlTask:
    """InvertedDoublePendulum-v5 balanced by LQR (raises naming the extra 'mujoco' without
    it); success: still upright at the time limit."""
    from mimetic.envs.double_pendulum_expert import DoublePendulumLQR
    from mimetic.envs.tasks import headless_gl

    def make(render_mode: str | None = None) -> Any:
        headless_gl()
        try:
            env = gym.make("InvertedDoublePendulum-v5", max_episode_steps=horizon,
                           render_mode=render_mode)
        except Exception as error:  # gymnasium raises DependencyNotInstalled and friends
            raise ModuleNotFoundError(
                "InvertedDoublePendulum-v5 needs the optional extra 'mujoco' (pip install "
                f"'mimetic[mujoco]'): {error}") from error
        return BalancedToTheEnd(env)

    probe = make()
    expert = DoublePendulumLQR(probe)
    probe.close()
    return ContinuousIrlTask(
        "double-pendulum", horizon, make, lambda: expert,
        {"kind": "gymnasium", "id": "InvertedDoublePendulum-v4", "kwargs": {}},
        peer_observations=double_pendulum_v4_observations, terminates=True)


def double_pendulum_v4_observations(observations: np.ndarray) -> np.ndarray:
    """InvertedDoublePendulum-v5's 9-D observation as v4's 11-D one: v4 also carries the
    (always zero) constraint forces of the two hinges."""
    return np.concatenate([observations, np.zeros((len(observations), 2), np.float32)], 1)


TaskName = Literal["cost-map", "reacher", "double-pendulum"]
TASK_NAMES: tuple[TaskName, ...] = ("cost-map", "reacher", "double-pendulum")


def continuous_irl_task(name: str, horizon: int | None = None) -> ContinuousIrlTask:
    """The task called ``name`` (one of :data:`TASK_NAMES`), at ``horizon`` steps (default:
    the task's own: 60, 50 and 1000)."""
    builders: dict[str, Callable[..., ContinuousIrlTask]] = {
        "cost-map": cost_map_task, "reacher": reacher_task,
        "double-pendulum": double_pendulum_task}
    if name not in builders:
        raise ValueError(f"task: expected one of {TASK_NAMES}, got {name!r}")
    return builders[name]() if horizon is None else builders[name](horizon)
