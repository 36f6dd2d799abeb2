"""The action-based route model (Ramachandran & Amir 2007, "Bayesian inverse reinforcement
learning", IJCAI), as Ziebart et al. 2008 adapted it for their route table.

Each turn is chosen locally: ``P(a | s, d) ~ exp(Q*(s, a))``, where ``Q*(s, a) = -(c(a) +
V*(s'))`` is minus the cost of taking turn ``a`` into ``s'`` and then the cheapest route from
``s'`` to the destination ``d`` (``V*``: cheapest cost-to-go). Costs are linear in the 22
features, ``c = w . f`` with ``w >= 0`` (so cheapest routes are well defined). ``w`` is fitted
by maximising the demonstrated turns' log-likelihood ``sum_t log P(a_t | s_t, d)``; its
(sub)gradient uses ``dQ*(s, a)/dw = -(f(a) + F*(s'))``, with ``F*`` the feature count of the
cheapest route from ``s'`` (fixed where ties are broken).

Two rows of the table come from one fit:

* **Action**: routes predicted as the most probable turn sequence (the cheapest route under
  costs ``-log P(a | s, d)``), and the demonstrated routes' log-probability;
* **Action (Cost)**: the cheapest route under the learned costs ``w``.

Per destination, one Dijkstra on the reversed graph gives ``V*`` and the cheapest-route tree;
``F*`` is accumulated along the tree by pointer doubling.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from mimetic.routes.features import MIN_COST, route_turns
from mimetic.routes.network import RoadNetwork
from mimetic.routes.trips import cheapest_routes


def edge_features(network: RoadNetwork) -> np.ndarray:
    """``(A, 22)``: features of turn ``s -> s'``: ``s'``'s segment features and the turn's."""
    return np.concatenate([network.segment_features()[network.turn_to],
                           network.turn_features()], axis=1)


def cost_to_go(network: RoadNetwork, edge_cost: np.ndarray, destination: int,
               features: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """``V*`` ``(S,)`` (cheapest cost from each segment to ``destination``) and ``F*``
    ``(S, 22)`` (the features of that cheapest route; 0 at the destination; None when
    ``features`` is None)."""
    count = network.num_segments
    reverse = sp.csr_array((edge_cost, (network.turn_to, network.turn_from)),
                           shape=(count, count))
    values, predecessors = dijkstra(reverse, directed=True, indices=destination,
                                    return_predecessors=True)
    if features is None:
        return values, None
    # next hop of s towards d is predecessors[s] in the reversed search
    nxt = predecessors.astype(np.int64)
    reachable = (nxt >= 0)
    step_features = np.zeros((count, features.shape[1]))
    if reachable.any():
        # the turn used by each s -> nxt[s]: look it up in the sorted turn lists
        sources = np.flatnonzero(reachable)
        keys, order = network.sorted_turn_keys()
        hits = order[np.searchsorted(keys, sources * count + nxt[sources])]
        step_features[sources] = features[hits]
    # F*[s] = f(s -> nxt[s]) + F*[nxt[s]], level by level of the cheapest-route tree (a
    # segment's depth is its number of turns to d, found by pointer doubling)
    depth = reachable.astype(np.int64)
    jump = np.where(reachable, nxt, -1)
    while np.any(jump >= 0):
        live = np.flatnonzero(jump >= 0)
        depth[live] += depth[jump[live]]
        jump[live] = jump[jump[live]]
    by_depth = np.argsort(depth, kind="stable")
    starts = np.searchsorted(depth[by_depth], np.arange(int(depth.max()) + 2))
    total = step_features
    for level in range(2, int(depth.max()) + 1):
        nodes = by_depth[starts[level]:starts[level + 1]]
        total[nodes] += total[nxt[nodes]]
    return values, total


def turn_log_probabilities(network: RoadNetwork, edge_cost: np.ndarray, values: np.ndarray
                           ) -> np.ndarray:
    """``(A,)`` ``log P(a | s, d)`` of every turn, given the cost-to-go ``values`` to ``d``
    (:func:`cost_to_go`); ``-inf`` for turns into segments that cannot reach ``d``.

    ``P(a | s, d) ~ exp(-(c(a) + V*(s')))`` over the turns leaving ``s`` (a log-sum-exp per
    segment, over the turn lists sorted by their first segment)."""
    ahead = values[network.turn_to]
    usable = np.isfinite(ahead)
    q = np.where(usable, -(edge_cost + np.where(usable, ahead, 0.0)), -np.inf)
    starts = network.offsets[:-1]
    leaving = np.diff(network.offsets) > 0
    top = np.full(network.num_segments, -np.inf)
    top[leaving] = np.maximum.reduceat(q, starts[leaving])
    base = top[network.turn_from]
    finite = np.isfinite(base)
    shifted = np.where(usable & finite, q - np.where(finite, base, 0.0), -np.inf)
    normaliser = np.ones(network.num_segments)
    normaliser[leaving] = np.add.reduceat(np.exp(shifted), starts[leaving])
    return shifted - np.log(np.maximum(normaliser, 1e-300))[network.turn_from]


@dataclass(frozen=True)
class ActionRouteConfig:
    """How fit_action_model trains w."""

    iterations: int = 40
    """Adam steps on the turns' mean log-likelihood."""
    batch_trips: int = 128
    """Training trips per step."""
    learning_rate: float = 0.2
    """Adam's step size."""
    seed: int = 0
    """Seed of the mini-batches."""

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.batch_trips < 1 or not self.learning_rate > 0:
            raise ValueError(f"iterations, batch_trips, learning_rate: expected >= 0, >= 1, "
                             f"> 0; got {self.iterations}, {self.batch_trips}, "
                             f"{self.learning_rate}")


@dataclass(frozen=True)
class TurnLogLikelihood:
    """Mean per-trip log-likelihood of the demonstrated turns, its gradient in w, and
    each trip's log-probability."""

    log_likelihood: float
    gradient: np.ndarray
    per_trip: np.ndarray


def turn_log_likelihood(network: RoadNetwork, w: np.ndarray, routes: Sequence[np.ndarray],
                        features: np.ndarray | None = None) -> TurnLogLikelihood:
    """``log P(route) = sum_t log P(a_t | s_t, d)`` per trip, and the mean's gradient.

    Per destination, one :func:`cost_to_go`; the steps of all its trips are then done at
    once (each step's options are the turns leaving its segment)."""
    features = edge_features(network) if features is None else features
    cost = features @ w
    taken, offsets = route_turns(network, routes)
    destinations = np.array([r[-1] for r in routes], dtype=np.int64)
    per_trip = np.zeros(len(routes))
    gradient = np.zeros(len(w))
    for destination in np.unique(destinations):
        values, to_go = cost_to_go(network, cost, int(destination), features)
        assert to_go is not None
        members = np.flatnonzero(destinations == destination)
        steps = np.concatenate([taken[offsets[k]:offsets[k + 1]] for k in members])
        if not steps.size:
            continue
        here = network.turn_from[steps]
        counts = network.offsets[here + 1] - network.offsets[here]
        firsts = np.cumsum(counts) - counts
        options = np.repeat(network.offsets[here] - firsts, counts) + np.arange(counts.sum())
        ahead = values[network.turn_to[options]]
        usable = np.isfinite(ahead)
        q = np.where(usable, -(cost[options] + np.where(usable, ahead, 0.0)), -np.inf)
        top = np.maximum.reduceat(q, firsts)
        p = np.exp(q - np.repeat(top, counts))
        normaliser = np.add.reduceat(p, firsts)
        chosen = -(cost[steps] + values[network.turn_to[steps]])
        step_log_p = chosen - top - np.log(normaliser)
        lengths = offsets[members + 1] - offsets[members]
        per_trip[members] = np.bincount(np.repeat(np.arange(len(members)), lengths),
                                        weights=step_log_p, minlength=len(members))
        dq = -(features[options] + np.where(usable[:, None], to_go[network.turn_to[options]],
                                            0.0))
        expected = np.add.reduceat(p[:, None] * dq, firsts) / normaliser[:, None]
        chosen_dq = -(features[steps] + to_go[network.turn_to[steps]])
        gradient += (chosen_dq - expected).sum(axis=0)
    return TurnLogLikelihood(log_likelihood=float(per_trip.mean()),
                             gradient=gradient / len(routes), per_trip=per_trip)


@dataclass
class ActionRouteResult:
    """Learned costs w and the mini-batch log-likelihood per step."""

    w: np.ndarray
    log_likelihood: list[float]


def fit_action_model(network: RoadNetwork, routes: Sequence[np.ndarray],
                     config: ActionRouteConfig | None = None, *, initial: np.ndarray | None = None,
                     progress: bool = False) -> ActionRouteResult:
    """Maximise the demonstrated turns' log-likelihood over ``w >= MIN_COST`` (projected
    Adam on mini-batches), from ``initial`` (default: travel time)."""
    from tqdm.auto import tqdm

    from mimetic.core.ascent import Adam
    from mimetic.routes.features import time_based_theta

    config = config or ActionRouteConfig()
    if not routes:
        raise ValueError("routes: expected at least one training trip")
    features = edge_features(network)
    w = np.maximum(-time_based_theta(1.0) if initial is None else np.asarray(initial, float),
                   MIN_COST)
    rng = np.random.default_rng(config.seed)
    optimiser = Adam(learning_rate=config.learning_rate)
    history: list[float] = []
    bar = tqdm(range(config.iterations), desc="Action", disable=not progress, leave=False)
    for _ in bar:
        batch = (np.arange(len(routes)) if len(routes) <= config.batch_trips else
                 rng.choice(len(routes), size=config.batch_trips, replace=False))
        step = turn_log_likelihood(network, w, [routes[k] for k in batch], features)
        history.append(step.log_likelihood)
        w = np.maximum(optimiser.step(w, step.gradient), MIN_COST)
        bar.set_postfix(log_likelihood=f"{step.log_likelihood:.3f}", refresh=False)
    return ActionRouteResult(w=w, log_likelihood=history)


def most_probable_routes(network: RoadNetwork, w: np.ndarray, origins: np.ndarray,
                         destinations: np.ndarray) -> list[np.ndarray | None]:
    """Per trip, the turn sequence maximising ``prod P(a | s, d)``: the cheapest route under
    turn costs ``-log P(a | s, d)`` (one cost-to-go per destination)."""
    return score_action_routes(network, w, origins, destinations)[0]


def score_action_routes(network: RoadNetwork, w: np.ndarray, origins: np.ndarray,
                        destinations: np.ndarray, routes: Sequence[np.ndarray] | None = None,
                        predict: bool = True
                        ) -> tuple[list[np.ndarray | None], np.ndarray | None]:
    """The Action row's two figures from one cost-to-go per destination: each trip's most
    probable route (see :func:`most_probable_routes`; all None when not ``predict``) and,
    when the demonstrated ``routes`` are given, their log-probabilities
    ``sum_t log P(a_t | s_t, d)`` (None otherwise). A demonstrated route's cost under
    ``-log P`` bounds the most probable route's, so each search stops there
    (:func:`~mimetic.routes.trips.cheapest_routes`)."""
    features = edge_features(network)
    cost = features @ w
    origins = np.asarray(origins, dtype=np.int64)
    destinations = np.asarray(destinations, dtype=np.int64)
    if origins.shape != destinations.shape or origins.ndim != 1:
        raise ValueError(f"origins, destinations: expected two (n,) arrays, got shapes "
                         f"{origins.shape} and {destinations.shape}")
    if routes is not None:
        if len(routes) != len(origins):
            raise ValueError(f"routes: {len(routes)} routes for {len(origins)} trips")
        for index, given in enumerate(routes):
            if (len(given) == 0 or given[0] != origins[index]
                    or given[-1] != destinations[index]):
                ends = (int(given[0]), int(given[-1])) if len(given) else "empty"
                raise ValueError(f"routes[{index}]: runs {ends}, the trip is "
                                 f"({int(origins[index])}, {int(destinations[index])}); pass "
                                 "each trip's own route")
        taken, offsets = route_turns(network, routes)
        lengths = np.diff(offsets)
    found: list[np.ndarray | None] = [None] * len(origins)
    log_probs = None if routes is None else np.zeros(len(origins))
    for destination in np.unique(destinations):
        values, _ = cost_to_go(network, cost, int(destination), None)
        log_p = turn_log_probabilities(network, cost, values)
        keep = np.isfinite(log_p)
        members = np.flatnonzero(destinations == destination)
        bounds = None
        if routes is not None and log_probs is not None:
            steps = np.concatenate([taken[offsets[k]:offsets[k + 1]] for k in members])
            owner = np.repeat(np.arange(len(members)), lengths[members])
            log_probs[members] = np.bincount(owner, weights=log_p[steps],
                                             minlength=len(members))
            bounds = -log_probs[members] + 1e-12 * lengths[members]
        if not predict:
            continue
        graph = sp.csr_array((1e-12 - log_p[keep], (network.turn_from[keep],
                                                    network.turn_to[keep])),
                             shape=(network.num_segments, network.num_segments))
        for k, route in zip(members, cheapest_routes(graph, origins[members],
                                                     np.full(len(members), destination),
                                                     bounds=bounds), strict=True):
            found[k] = route
    return found, log_probs
