"""Sampling trajectories from tabular policies, and the expert demonstrators of the IRL
experiments.

Sampling is vectorised over trajectories: all ``m`` walkers advance one step at a time, and
next states are drawn from the CSR rows by inverse-CDF search over one global cumulative sum.

Demonstrators (demonstrations may be suboptimal: Ziebart et al. 2008 model demonstration data
that are "inherently noisy and imperfect"):

* ``optimal`` -- the deterministic optimal policy of the hidden true reward;
* ``boltzmann`` -- the soft-optimal (maximum causal entropy) policy at a temperature; at
  temperature 1 on a finite horizon it follows exactly the model of causal MaxEnt IRL
  (including its ``gamma^t`` reward scaling);
* ``noisy`` -- the optimal policy with an ``epsilon`` chance of a uniformly random action at
  each step, and, for a ``suboptimal_fraction`` of the episodes, the optimal policy of a
  *different* (perturbed) reward: sometimes acting optimally for another goal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mimetic.core.configs import check_choices
from mimetic.core.types import Trajectory, TrajectorySet
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import (
    check_distribution,
    check_policy,
    discounted_time_rewards,
    empirical_feature_expectations,
    soft_value_iteration,
    value_iteration,
)


def sample_from_rows(probabilities: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One index per row of ``probabilities`` ``(N, K)``; ``(N,)`` int64."""
    cumulative = np.cumsum(probabilities, axis=1)
    draws = rng.random(len(probabilities)) * cumulative[:, -1]
    choice = (cumulative <= draws[:, None]).sum(axis=1)
    return np.minimum(choice, probabilities.shape[1] - 1).astype(np.int64)


def sample_next_states(mdp: TabularMDP, states: np.ndarray, actions: np.ndarray,
                       rng: np.random.Generator) -> np.ndarray:
    """Draw ``s' ~ P(. | s, a)`` for each pair; ``(N,)`` int64."""
    matrix = mdp.transitions
    rows = states * mdp.num_actions + actions
    if mdp.is_deterministic:
        return matrix.indices[rows].astype(np.int64)
    cumulative = mdp.cumulative_transitions
    begin, end = matrix.indptr[rows], matrix.indptr[rows + 1]
    offset = np.where(begin > 0, cumulative[np.maximum(begin - 1, 0)], 0.0)
    targets = offset + rng.random(rows.size) * (cumulative[end - 1] - offset)
    positions = np.searchsorted(cumulative, targets, side="right")
    positions = np.clip(positions, begin, end - 1)
    return matrix.indices[positions].astype(np.int64)


def sample_trajectories(mdp: TabularMDP, policy: np.ndarray, num_trajectories: int,
                        rng: np.random.Generator, *, horizon: int | None = None,
                        initial: np.ndarray | None = None) -> TrajectorySet:
    """Roll out ``policy`` from ``s_0 ~ initial`` for ``horizon`` steps (default ``mdp.horizon``).

    Trajectories stop early on entering a terminal state (``terminated=True``). Rewards are
    recorded when the MDP has a true reward; a terminal state's reward is added to the step
    that enters it, so undiscounted returns match
    :func:`~mimetic.tabular.planning.policy_value` (the planners discount it by one more
    step, ``gamma^{t+1}``).

    Args:
        policy: ``(S, A)`` or ``(T, S, A)``.
        horizon: required for infinite-horizon MDPs (a truncation length).
    """
    steps = mdp.horizon if horizon is None else horizon
    if steps is None or steps < 1:
        raise ValueError("horizon: an infinite-horizon MDP needs a positive sampling horizon")
    if num_trajectories < 1:
        raise ValueError(f"num_trajectories: expected >= 1, got {num_trajectories}")
    policy = check_policy(mdp, policy)
    if policy.ndim == 3 and policy.shape[0] < steps:
        raise ValueError(f"policy: has {policy.shape[0]} steps, fewer than horizon {steps}")
    start = check_distribution(mdp, initial)
    if np.any(mdp.terminal_mask & (start > 0)):
        raise ValueError("initial: puts probability on a terminal state; episodes start in "
                         "non-terminal states")
    states = np.empty((num_trajectories, steps + 1), dtype=np.int64)
    actions = np.zeros((num_trajectories, steps), dtype=np.int64)
    states[:, 0] = sample_from_rows(np.broadcast_to(start, (num_trajectories, start.size)), rng)
    lengths = np.full(num_trajectories, steps)
    alive = ~mdp.terminal_mask[states[:, 0]]
    lengths[~alive] = 0
    for t in range(steps):
        step_policy = policy[t] if policy.ndim == 3 else policy
        actions[:, t] = sample_from_rows(step_policy[states[:, t]], rng)
        states[:, t + 1] = sample_next_states(mdp, states[:, t], actions[:, t], rng)
        ended = alive & mdp.terminal_mask[states[:, t + 1]]
        lengths[ended] = t + 1
        alive &= ~ended
        states[~alive, t + 1] = np.where(ended[~alive], states[~alive, t + 1],
                                         states[~alive, t])
    reward = mdp.reward
    trajectories = []
    for i in range(num_trajectories):
        length = int(lengths[i])
        terminated = bool(mdp.terminal_mask[states[i, length]])
        rewards = None
        if reward is not None:
            rewards = reward[states[i, :length]].copy()
            if terminated and length > 0 and length < steps:
                rewards[-1] += reward[states[i, length]]
        trajectories.append(Trajectory(observations=states[i, : length + 1],
                                       actions=actions[i, :length], rewards=rewards,
                                       terminated=terminated))
    return TrajectorySet(tuple(trajectories))


def monte_carlo_feature_expectations(mdp: TabularMDP, policy: np.ndarray,
                                     num_trajectories: int, rng: np.random.Generator,
                                     horizon: int | None = None,
                                     initial: np.ndarray | None = None) -> np.ndarray:
    """``mu(pi)`` estimated from sampled trajectories (Abbeel & Ng's Monte Carlo estimate)."""
    return empirical_feature_expectations(mdp, sample_trajectories(
        mdp, policy, num_trajectories, rng, horizon=horizon, initial=initial))


@dataclass(frozen=True)
class DemonstratorConfig:
    """Who produces the demonstrations."""

    kind: Literal["optimal", "boltzmann", "noisy"] = "optimal"
    """Optimal for the true reward, Boltzmann (soft-optimal), or noisy and sometimes
    suboptimal."""
    temperature: float = 1.0
    """Boltzmann temperature (kind='boltzmann')."""
    epsilon: float = 0.1
    """Chance of a uniformly random action at each step (kind='noisy')."""
    suboptimal_fraction: float = 0.2
    """Share of episodes that follow the optimal policy of a perturbed reward (kind='noisy')."""
    perturbation: float = 1.0
    """Scale of the Gaussian perturbation of the reward for those episodes."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.temperature <= 0:
            raise ValueError(f"temperature: expected > 0, got {self.temperature}")
        for name in ("epsilon", "suboptimal_fraction"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {value}")


def _epsilon_greedy(policy: np.ndarray, epsilon: float) -> np.ndarray:
    return (1.0 - epsilon) * policy + epsilon / policy.shape[-1]


def effective_horizon(mdp: TabularMDP, tolerance: float = 1e-3) -> int:
    """``mdp.horizon``, or for a discounted infinite horizon the ``H`` with
    ``gamma^H <= tolerance`` (the truncation used for sampled demonstrations)."""
    if mdp.horizon is not None:
        return mdp.horizon
    return int(np.ceil(np.log(tolerance) / np.log(mdp.discount)))


def demonstrations(mdp: TabularMDP, num_trajectories: int, seed: int,
                   config: DemonstratorConfig | None = None,
                   horizon: int | None = None) -> TrajectorySet:
    """Sample ``num_trajectories`` demonstrations of the MDP's hidden true reward.

    ``horizon`` defaults to :func:`effective_horizon` (the MDP's own, or a truncation where
    ``gamma^H <= 1e-3`` for infinite horizons).
    """
    if mdp.reward is None:
        raise ValueError("mdp.reward: demonstrations need the MDP's true reward; got None")
    horizon = effective_horizon(mdp) if horizon is None else horizon
    config = config or DemonstratorConfig()
    rng = np.random.default_rng(seed)
    if config.kind == "optimal":
        policy = value_iteration(mdp, mdp.reward).policy
        return sample_trajectories(mdp, policy, num_trajectories, rng, horizon=horizon)
    if config.kind == "boltzmann":
        # For a finite horizon, exactly the model MaxEnt IRL fits: gamma^t folded into the
        # reward (see discounted_time_rewards); for an infinite one, discounted soft VI.
        reward = (mdp.reward if mdp.horizon is None
                  else discounted_time_rewards(mdp, mdp.reward))
        policy = soft_value_iteration(mdp, reward, temperature=config.temperature,
                                      discount=1.0 if mdp.horizon else None).policy
        return sample_trajectories(mdp, policy, num_trajectories, rng, horizon=horizon)
    good = _epsilon_greedy(value_iteration(mdp, mdp.reward).policy, config.epsilon)
    num_bad = int(rng.binomial(num_trajectories, config.suboptimal_fraction))
    parts = []
    if num_trajectories - num_bad:
        parts.append(sample_trajectories(mdp, good, num_trajectories - num_bad, rng,
                                         horizon=horizon))
    if num_bad:
        scale = config.perturbation * max(float(np.std(mdp.reward)), 1e-8)
        other = mdp.reward + rng.normal(0.0, scale, size=mdp.num_states)
        bad = _epsilon_greedy(value_iteration(mdp, other).policy, config.epsilon)
        parts.append(sample_trajectories(mdp, bad, num_bad, rng, horizon=horizon))
    merged = TrajectorySet(tuple(t for part in parts for t in part))
    order = rng.permutation(len(merged))
    return TrajectorySet(tuple(merged[int(i)] for i in order))
