"""Continuous-control tasks of the inverse-RL study and benchmark, with their experts.

* :func:`cost_map_task` -- :class:`mimetic.envs.cost_map.CostMapEnv` with the trajectory-
  optimising :class:`mimetic.envs.cost_map_expert.CostMapExpert`;
* :func:`reacher_task` -- Reacher-v5 (extra ``mujoco``) with
  :class:`mimetic.envs.experts.ReacherExpert`.

Each names how imitation 1.0.1 (in its own venv, gymnasium 0.29) builds the same task, for
side-by-side runs: the cost map from this package's file, Reacher as Reacher-v4.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class ContinuousIrlTask:
    """What inverse-RL studies and benchmarks need of a continuous-control task."""

    name: str
    horizon: int
    make: Callable[..., Any]
    expert: Callable[[], Any]
    """A fresh expert with ``label(obs)`` and ``reset()``."""
    peer_env: dict[str, Any] | None
    cost_map: Any = None
    noisy_expert: Callable[[], Any] | None = None
    """The expert whose actions are perturbed in the reward pool (default: ``expert``); the
    cost-map expert follows its first plan there instead of replanning at every step."""
    peer_observations: Callable[[np.ndarray], np.ndarray] | None = None
    """Our observations as the peer's environment has them (Reacher-v4 has one more)."""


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
        peer_observations=reacher_v4_observations)


def reacher_v4_observations(observations: np.ndarray) -> np.ndarray:
    """Reacher-v5's 10-D observation as Reacher-v4's 11-D one: v4 also carries the (always
    zero) z component of the fingertip-to-target vector."""
    return np.concatenate([observations, np.zeros((len(observations), 1), np.float32)], 1)
