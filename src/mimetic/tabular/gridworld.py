"""The N x N gridworld of Abbeel & Ng (2004), "Apprenticeship learning via inverse
reinforcement learning", ICML, Section 5.1.

The paper's world is 128 x 128 with 64 "macrocell" features (an 8 x 8 grid of 16 x 16 blocks),
four compass moves of which 30% are replaced by a random move, and a true reward that is sparse
in the macrocell features. Here the size, the number of macrocells per side and the slip
probability are parameters, and a fifth "stay" action is added (the benchmark in the issue
uses five actions). Moving into a wall leaves the agent where it is.

State ``s = row * N + col``; actions ``0..4`` = up, down, left, right, stay.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp

from mimetic.core.configs import check_choices
from mimetic.tabular.mdp import TabularMDP

ACTION_NAMES = ("up", "down", "left", "right", "stay")
MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)], dtype=np.int64)


@dataclass(frozen=True)
class GridWorldConfig:
    """Settings of an Abbeel & Ng gridworld."""

    size: int = 16
    """Cells per side N (S = N^2 states)."""
    slip: float = 0.3
    """Probability that the intended move is replaced by a uniformly random one."""
    macrocells: int = 4
    """Macrocells per side (features = macrocells^2); Abbeel & Ng used 8 on a 128 grid."""
    reward_density: float = 0.2
    """Share of macrocells with a non-zero true reward weight (the paper's reward is sparse)."""
    horizon: int | None = 32
    """Finite horizon T (number of actions); None for an infinite, discounted horizon."""
    discount: float = 1.0
    """Discount gamma; must be < 1 when the horizon is None."""
    initial: Literal["uniform", "corner"] = "uniform"
    """Initial-state distribution: uniform over cells, or the top-left corner."""
    reward_seed: int = 0
    """Seed of the hidden true reward."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.size < 1:
            raise ValueError(f"size: expected >= 1, got {self.size}")
        if not 0.0 <= self.slip <= 1.0:
            raise ValueError(f"slip: expected a probability in [0, 1], got {self.slip}")
        if not 1 <= self.macrocells <= self.size:
            raise ValueError(f"macrocells: expected 1 <= macrocells <= size = {self.size}, "
                             f"got {self.macrocells}")
        if not 0.0 < self.reward_density <= 1.0:
            raise ValueError(f"reward_density: expected a value in (0, 1], "
                             f"got {self.reward_density}")


def grid_successors(size: int) -> np.ndarray:
    """``(S, 5)`` deterministic successor of each (cell, move), walls leave the agent in place."""
    rows, cols = np.divmod(np.arange(size * size), size)
    next_rows = np.clip(rows[:, None] + MOVES[None, :, 0], 0, size - 1)
    next_cols = np.clip(cols[:, None] + MOVES[None, :, 1], 0, size - 1)
    return next_rows * size + next_cols


def slippery_transitions(successors: np.ndarray, slip: float) -> sp.csr_array:
    """``(S * A, S)`` CSR: the intended successor with prob. ``1 - slip``, else a random move.

    Args:
        successors: ``(S, A)`` deterministic successor per (state, action).
        slip: probability of replacing the chosen action with a uniformly random one.
    """
    num_states, num_actions = successors.shape
    rows = np.arange(num_states * num_actions)
    intended = successors.reshape(-1)
    if slip == 0.0:
        return sp.csr_array((np.ones(rows.size), (rows, intended)),
                            shape=(rows.size, num_states))
    random_cols = np.repeat(successors, num_actions, axis=0).reshape(-1)
    random_rows = np.repeat(rows, num_actions)
    all_rows = np.concatenate([rows, random_rows])
    all_cols = np.concatenate([intended, random_cols])
    data = np.concatenate([np.full(rows.size, 1.0 - slip),
                           np.full(random_rows.size, slip / num_actions)])
    matrix = sp.coo_array((data, (all_rows, all_cols)), shape=(rows.size, num_states))
    return sp.csr_array(matrix)  # duplicates (e.g. walls) are summed


def macrocell_features(size: int, macrocells: int) -> np.ndarray:
    """``(S, macrocells^2)`` one-hot features: which macrocell each cell lies in."""
    rows, cols = np.divmod(np.arange(size * size), size)
    block = (rows * macrocells // size) * macrocells + cols * macrocells // size
    features = np.zeros((size * size, macrocells * macrocells))
    features[np.arange(size * size), block] = 1.0
    return features


def sparse_reward_weights(num_features: int, density: float,
                          rng: np.random.Generator) -> np.ndarray:
    """Random non-negative weights, most zero, scaled to max 1 (Abbeel & Ng, Sec. 5.1)."""
    weights = np.where(rng.random(num_features) < density, rng.random(num_features), 0.0)
    if not np.any(weights > 0):
        weights[rng.integers(num_features)] = 1.0
    return weights / weights.max()


def gridworld(config: GridWorldConfig | None = None, **overrides: object) -> TabularMDP:
    """Build the gridworld MDP, with its hidden true reward ``R = phi w*`` in ``mdp.reward``.

    Example:
        >>> mdp = gridworld(size=8, slip=0.3, macrocells=4)
        >>> mdp.num_states, mdp.num_actions, mdp.num_features
        (64, 5, 16)
    """
    if config is None:
        config = GridWorldConfig(**overrides)  # type: ignore[arg-type]
    elif overrides:
        raise TypeError("pass either a GridWorldConfig or keyword overrides, not both")
    size = config.size
    rng = np.random.default_rng(config.reward_seed)
    features = macrocell_features(size, config.macrocells)
    weights = sparse_reward_weights(features.shape[1], config.reward_density, rng)
    initial = np.full(size * size, 1.0 / (size * size))
    if config.initial == "corner":
        initial = np.zeros(size * size)
        initial[0] = 1.0
    return TabularMDP(
        transitions=slippery_transitions(grid_successors(size), config.slip),
        num_actions=len(MOVES),
        initial_distribution=initial,
        features=features,
        horizon=config.horizon,
        discount=config.discount,
        reward=features @ weights,
        layout=(size, size),
        name=f"gridworld-{size}x{size}-slip{config.slip:g}",
    )
