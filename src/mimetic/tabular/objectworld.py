"""The ObjectWorld of Levine, Popovic & Koltun (2011), "Nonlinear inverse reinforcement
learning with Gaussian processes", NIPS: the "objectworld" benchmark of its experiments.

An N x N grid with five actions (up, down, left, right, stay, as in
:mod:`mimetic.tabular.gridworld`), each replaced by a uniformly random action with probability
``slip`` (the paper: 30%). ``K`` objects sit on distinct random cells; each has an *outer* and an
*inner* colour drawn uniformly from ``C`` colours.

True reward (the paper's rule, colours 0-indexed here; the paper says colours 1 and 2)::

    R(s) = +1   if dist(s, outer 0) <= 3 and dist(s, outer 1) <= 2
    R(s) = -1   if dist(s, outer 0) <= 3 only
    R(s) =  0   otherwise

where ``dist(s, outer c)`` is the Euclidean distance between cell centres, in cells, from ``s``
to the nearest object whose outer colour is ``c`` (infinite when there is none). Inner colours
and outer colours ``>= 2`` are distractors.

Features (``config.features``), as in the paper:

* ``"continuous"`` -- ``2C`` features: the distance to the nearest object of each outer colour
  ``0..C-1``, then of each inner colour ``0..C-1``. A colour that no object has gets the
  distance ``N * sqrt(2)``, more than any distance on the grid, so features stay finite.
* ``"discrete"`` -- ``2CN`` binary indicators ``[dist(s, colour) < d]`` for ``d = 1..N``;
  feature ``((kind * C) + c) * N + (d - 1)`` with ``kind`` 0 for outer, 1 for inner colours.

The true reward is **not** linear in either feature set (it is an AND of two thresholds), which
is the point of the benchmark: linear-reward IRL (Abbeel & Ng, MaxEnt) can only approximate it.

State ``s = row * N + col``; an object's position is its cell index.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from mimetic.tabular.gridworld import MOVES, grid_successors, slippery_transitions
from mimetic.tabular.mdp import TabularMDP

POSITIVE_RADIUS_OUTER_0 = 3.0
"""Cells within this distance of outer colour 0 get a non-zero reward."""
POSITIVE_RADIUS_OUTER_1 = 2.0
"""... and +1 rather than -1 when also within this distance of outer colour 1."""


@dataclass(frozen=True)
class ObjectWorldConfig:
    """Settings of a Levine et al. ObjectWorld."""

    size: int = 16
    """Cells per side N (S = N^2 states); the paper used 32."""
    num_objects: int = 16
    """Number of objects K, placed on distinct random cells."""
    num_colours: int = 2
    """Number of colours C for both outer and inner colours; the reward needs C >= 2."""
    slip: float = 0.3
    """Probability that the intended move is replaced by a uniformly random one."""
    features: Literal["continuous", "discrete"] = "discrete"
    """Feature set: nearest-object distances (2C), or distance-threshold indicators (2CN)."""
    horizon: int | None = 32
    """Finite horizon T (number of actions); None for an infinite, discounted horizon."""
    discount: float = 1.0
    """Discount gamma; must be < 1 when the horizon is None."""
    seed: int = 0
    """Seed of the object placement and colours (and hence of the hidden true reward)."""

    def __post_init__(self) -> None:
        if self.size < 1:
            raise ValueError(f"size: expected >= 1, got {self.size}")
        if not 1 <= self.num_objects <= self.size * self.size:
            raise ValueError(f"num_objects: expected 1 <= num_objects <= size^2 = "
                             f"{self.size * self.size}, got {self.num_objects}")
        if self.num_colours < 2:
            raise ValueError(f"num_colours: expected >= 2 (the reward uses outer colours 0 "
                             f"and 1), got {self.num_colours}")
        if not 0.0 <= self.slip <= 1.0:
            raise ValueError(f"slip: expected a probability in [0, 1], got {self.slip}")
        if self.features not in ("continuous", "discrete"):
            raise ValueError(f"features: expected 'continuous' or 'discrete', "
                             f"got {self.features!r}")
        if self.horizon is not None and self.horizon < 1:
            raise ValueError(f"horizon: expected a positive integer or None, got {self.horizon}")
        if not 0.0 < self.discount <= 1.0:
            raise ValueError(f"discount: expected a value in (0, 1], got {self.discount}")
        if self.horizon is None and self.discount >= 1.0:
            raise ValueError(f"discount: an infinite horizon (horizon=None) needs discount < 1, "
                             f"got {self.discount}")


class ObjectPlacement(NamedTuple):
    """The ``K`` objects of an ObjectWorld; each field is a ``(K,)`` int64 array."""

    positions: np.ndarray
    """Cell index ``row * N + col`` of each object (distinct)."""
    outer: np.ndarray
    """Outer colour of each object, in ``[0, C)``."""
    inner: np.ndarray
    """Inner colour of each object, in ``[0, C)``."""


def place_objects(config: ObjectWorldConfig) -> ObjectPlacement:
    """The objects of ``config``'s world: distinct uniform cells, uniform colours (by seed)."""
    rng = np.random.default_rng(config.seed)
    positions = rng.choice(config.size * config.size, size=config.num_objects, replace=False)
    outer = rng.integers(config.num_colours, size=config.num_objects)
    inner = rng.integers(config.num_colours, size=config.num_objects)
    return ObjectPlacement(positions.astype(np.int64), outer.astype(np.int64),
                           inner.astype(np.int64))


def nearest_colour_distances(size: int, positions: np.ndarray, colours: np.ndarray,
                             num_colours: int) -> np.ndarray:
    """``(S, num_colours)`` Euclidean distance from each cell to the nearest object of each
    colour (``inf`` for a colour no object has). Objects of colours ``>= num_colours`` are
    ignored."""
    rows, cols = np.divmod(np.arange(size * size), size)
    object_rows, object_cols = np.divmod(np.asarray(positions, dtype=np.int64), size)
    colours = np.asarray(colours)
    distances = np.full((size * size, num_colours), np.inf)
    for colour in range(num_colours):
        mine = colours == colour
        if np.any(mine):
            to_objects = np.hypot(rows[:, None] - object_rows[None, mine],
                                  cols[:, None] - object_cols[None, mine])
            distances[:, colour] = to_objects.min(axis=1)
    return distances


def objectworld_reward(size: int, objects: ObjectPlacement) -> np.ndarray:
    """``(S,)`` true reward in ``{-1, 0, 1}`` (the rule in the module docstring)."""
    outer = nearest_colour_distances(size, objects.positions, objects.outer, 2)
    near_first = outer[:, 0] <= POSITIVE_RADIUS_OUTER_0
    near_second = outer[:, 1] <= POSITIVE_RADIUS_OUTER_1
    return np.where(near_first & near_second, 1.0, np.where(near_first, -1.0, 0.0))


def colour_distances(size: int, objects: ObjectPlacement, num_colours: int) -> np.ndarray:
    """``(S, 2C)`` nearest distances: outer colours ``0..C-1``, then inner colours."""
    return np.concatenate([
        nearest_colour_distances(size, objects.positions, objects.outer, num_colours),
        nearest_colour_distances(size, objects.positions, objects.inner, num_colours)], axis=1)


def continuous_features(size: int, objects: ObjectPlacement, num_colours: int) -> np.ndarray:
    """``(S, 2C)`` nearest-object distances, an absent colour's capped at ``N * sqrt(2)``."""
    return np.minimum(colour_distances(size, objects, num_colours), size * np.sqrt(2.0))


def discrete_features(size: int, objects: ObjectPlacement, num_colours: int) -> np.ndarray:
    """``(S, 2CN)`` indicators ``[dist(s, colour) < d]``, ``d = 1..N`` fastest-varying."""
    distances = colour_distances(size, objects, num_colours)
    thresholds = np.arange(1, size + 1)
    indicators = distances[:, :, None] < thresholds[None, None, :]
    return indicators.reshape(size * size, -1).astype(np.float64)


def objectworld(config: ObjectWorldConfig | None = None, **overrides: object) -> TabularMDP:
    """Build the ObjectWorld MDP, with its hidden true reward in ``mdp.reward``.

    The objects are ``place_objects(config)``; call it to draw or inspect them.

    Example:
        >>> mdp = objectworld(size=8, num_objects=6, features="continuous")
        >>> mdp.num_states, mdp.num_actions, mdp.num_features
        (64, 5, 4)
    """
    if config is None:
        config = ObjectWorldConfig(**overrides)  # type: ignore[arg-type]
    elif overrides:
        raise TypeError("pass either an ObjectWorldConfig or keyword overrides, not both")
    size = config.size
    objects = place_objects(config)
    if config.features == "continuous":
        features = continuous_features(size, objects, config.num_colours)
    else:
        features = discrete_features(size, objects, config.num_colours)
    return TabularMDP(
        transitions=slippery_transitions(grid_successors(size), config.slip),
        num_actions=len(MOVES),
        initial_distribution=np.full(size * size, 1.0 / (size * size)),
        features=features,
        horizon=config.horizon,
        discount=config.discount,
        reward=objectworld_reward(size, objects),
        layout=(size, size),
        name=f"objectworld-{size}x{size}",
    )
