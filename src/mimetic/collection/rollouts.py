"""Collecting demonstrations and DAgger rollouts, one episode at a time.

``rollout`` runs one episode with an optional expert in the loop: every visited state is
labelled by the expert, and each executed action is the expert's with probability ``beta``,
else the learner's (DAgger's ``pi_i = beta_i pi* + (1 - beta_i) pi_hat_i``).

Scoring a policy is not done here: :func:`mimetic.evaluation.episodes.evaluate_policy` runs
evaluation episodes in lockstep batches.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimetic.core.types import Trajectory, stack_observations
from mimetic.envs.experts import Expert

ActionFunction = Callable[[Any], Any]


@dataclass(frozen=True)
class Episode:
    """One rollout: the trajectory actually executed, and the expert's labels (or None)."""

    trajectory: Trajectory
    expert_actions: np.ndarray | None
    episode_return: float
    success: bool
    probes: np.ndarray | None = None
    """probe(env) after each step, when a probe was given."""


def rollout(env: Any, act: ActionFunction, horizon: int, seed: int, *,
            expert: Expert | None = None, beta: float = 0.0,
            rng: np.random.Generator | None = None,
            probe: Callable[[Any], float] | None = None) -> Episode:
    """Run one episode of at most ``horizon`` steps from ``env.reset(seed=seed)``.

    ``probe(env)``, if given, is read after every step (e.g. a task's cost of the state
    reached) and returned as ``Episode.probes``."""
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta: expected a probability in [0, 1], got {beta}")
    if beta > 0 and expert is None:
        raise ValueError("beta > 0 needs an expert")
    rng = rng or np.random.default_rng(seed)
    observation, _ = env.reset(seed=seed)
    observations, actions, rewards, labels, probes = [observation], [], [], [], []
    success = False
    terminated = False
    for _ in range(horizon):
        label = expert.label(observation, env) if expert is not None else None
        use_expert = label is not None and rng.random() < beta
        action = label if use_expert else act(observation)
        observation, reward, terminated, truncated, info = env.step(action)
        observations.append(observation)
        actions.append(np.asarray(action))
        rewards.append(float(reward))
        if label is not None:
            labels.append(np.asarray(label))
        if probe is not None:
            probes.append(float(probe(env)))
        success = success or bool(info.get("success", False))
        if terminated or truncated:
            break
    trajectory = Trajectory(observations=stack_observations(observations),
                            actions=np.asarray(actions), rewards=np.asarray(rewards),
                            terminated=bool(terminated))
    return Episode(trajectory=trajectory,
                   expert_actions=np.asarray(labels) if expert is not None else None,
                   episode_return=float(np.sum(rewards)), success=success,
                   probes=np.asarray(probes) if probe is not None else None)
