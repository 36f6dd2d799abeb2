"""Maximum Entropy IRL on a road network: exact per-destination passes on the sparse graph.

Ziebart, Maas, Bagnell & Dey 2008 ("Maximum entropy inverse reinforcement learning", AAAI;
Algorithm 1 and the route-prediction experiment): a route ``zeta`` from origin segment ``o``
to destination segment ``d`` has probability ``P(zeta | o, d) = exp(theta^T f_zeta) / Z_o^d``,
where ``f_zeta`` sums the 22 features of :mod:`mimetic.routes.network` over the route's
segments after the origin and over its turns. The gradient of the mean log-likelihood is
``f_bar - sum_s D_s f_s`` (the paper's ``f_bar - sum D f``).

Notation (``S`` segments, ``A`` turns, one destination ``d``)::

    r_seg(s) = theta[:17] . phi(s)        r_turn(a) = theta[17:] . psi(a)     (rewards < 0)
    M[s, s'] = exp(r_turn(s -> s') + r_seg(s'))        (S, S) sparse, one entry per turn
    Z_s      = x_d[s]: the sum over routes s -> d of exp(reward after s)  (Algorithm 1's Z_{s_i})

The backward pass of Algorithm 1, run to convergence with ``d`` absorbing (``Z_d = 1``, the
route stops), is the linear system ``(I - M_d) Z = e_d`` where ``M_d`` is ``M`` with row ``d``
removed. Removing a row is a rank-one change, so with one sparse LU of ``A = I - M`` (shared
by all destinations) Sherman-Morrison gives every destination's partition functions::

    x = A^{-1} e_d          Z = x / (1 + M[d] . x)

The local action probabilities are ``P(s -> s') = M[s, s'] Z_{s'} / Z_s`` (step 3 of
Algorithm 1) and the forward pass (steps 4-6, with the initial condition at the first step and
the predecessor sum written correctly -- a common mis-statement of step 5 sums over successors
instead: it starts at the origins and sums over predecessors) is ``D = e_o + P_d^T D``, whose
solution, again through the one factorisation and a rank-one correction, is
``D = Z * y / Z_o`` with ``(I - M_d)^T y = e_o``. Trips that share a destination share all
solves; their origins enter as one right-hand side.

Convergence needs the spectral radius of ``M`` below one (routes cannot gain by looping);
otherwise ``Z`` is infinite. ``I - M`` is a Z-matrix, and its spectral condition holds
exactly when ``(I - M)^{-1} 1`` is positive, which :meth:`RouteModel.build` checks with one
solve; it raises :class:`DivergentPartitionError` otherwise, which an optimiser treats as a
step too far.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from mimetic.routes.features import MIN_COST, route_features, time_based_theta
from mimetic.routes.network import SEGMENT_FEATURES, RoadNetwork


class DivergentPartitionError(ValueError):
    """``theta`` lets routes gain by looping: the partition function is infinite."""


class PartitionUnderflowError(DivergentPartitionError):
    """A trip's partition function is below float64's range (its routes' rewards are below
    about -700): ``theta``'s costs are too large for exact linear-space passes."""


TINY = 1e-290
"""Partition values below this count as underflowed (float64's smallest normal is 2e-308)."""


@dataclass(frozen=True)
class RouteModel:
    """The network's features and one theta: rewards, M and the LU of I - M."""

    network: RoadNetwork
    theta: np.ndarray
    segment_reward: np.ndarray
    turn_reward: np.ndarray
    turn_weight: np.ndarray
    weights: sp.csr_array
    factor: object

    @classmethod
    def build(cls, network: RoadNetwork, theta: np.ndarray,
              segment_features: np.ndarray | None = None,
              turn_features: np.ndarray | None = None) -> RouteModel:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.shape != (22,) or not np.all(np.isfinite(theta)):
            raise ValueError(f"theta: expected 22 finite weights, got shape {theta.shape}")
        phi = network.segment_features() if segment_features is None else segment_features
        psi = network.turn_features() if turn_features is None else turn_features
        segment_reward = phi @ theta[:SEGMENT_FEATURES]
        turn_reward = psi @ theta[SEGMENT_FEATURES:]
        count = network.num_segments
        turn_weight = np.exp(turn_reward + segment_reward[network.turn_to])
        weights = sp.csr_array((turn_weight, (network.turn_from, network.turn_to)),
                               shape=(count, count))
        system = (sp.identity(count, format="csc") - weights.tocsc()).tocsc()
        try:
            factor = splu(system)
        except RuntimeError as error:  # exactly singular
            raise DivergentPartitionError(f"theta: I - M is singular ({error})") from error
        # I - M is a Z-matrix: it is a nonsingular M-matrix (spectral radius of M < 1, every
        # partition function finite) iff some x > 0 has (I - M) x > 0; x = (I - M)^{-1} 1
        # is positive exactly then
        probe = factor.solve(np.ones(count))
        if not (np.all(np.isfinite(probe)) and probe.min() > 0):
            raise DivergentPartitionError(
                "theta: routes gain by looping (spectral radius of M >= 1), so the partition "
                "functions are infinite; make the costs larger")
        return cls(network, theta, segment_reward, turn_reward, turn_weight, weights, factor)

    def solve(self, rhs: np.ndarray, transpose: bool = False, block: int = 16) -> np.ndarray:
        """``(I - M)^{-1} rhs`` (or the transposed system) for ``(S,)`` or ``(S, k)`` rhs.

        SuperLU's multi-column solves slow down past a few dozen columns (measured here:
        about 1 ms per column in blocks of 8-32, 17 ms per column in one block of 256), so
        the columns go in blocks of ``block``."""
        trans = "T" if transpose else "N"
        if rhs.ndim == 1 or rhs.shape[1] <= block:
            return self.factor.solve(np.asfortranarray(rhs), trans=trans)  # type: ignore[attr-defined]
        out = np.empty(rhs.shape)
        for start in range(0, rhs.shape[1], block):
            out[:, start:start + block] = self.factor.solve(  # type: ignore[attr-defined]
                np.asfortranarray(rhs[:, start:start + block]), trans=trans)
        return out


def _checked(values: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(values)) or values.min() < -1e-12 * max(1.0, np.abs(values).max()):
        raise DivergentPartitionError(f"{what}: negative or non-finite partition values; "
                                      "theta lets routes gain by looping (spectral radius of "
                                      "M >= 1)")
    return np.maximum(values, 0.0)


def partition_functions(model: RouteModel, destinations: np.ndarray) -> np.ndarray:
    """``(S, k)``: ``Z[:, j]`` sums ``exp(reward after s)`` over routes from ``s`` that stop
    at ``destinations[j]`` (so ``Z[d, j] = 1``)."""
    destinations = np.asarray(destinations, dtype=np.int64)
    count = model.network.num_segments
    rhs = np.zeros((count, len(destinations)))
    rhs[destinations, np.arange(len(destinations))] = 1.0
    x = model.solve(rhs)
    leaving = np.asarray(model.weights[destinations].multiply(x.T).sum(axis=1)).ravel()
    return _checked(x / (1.0 + leaving)[None, :], "partition functions")


def expected_counts(model: RouteModel, destinations: np.ndarray, origins: np.ndarray,
                    partitions: np.ndarray, weights: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Expected visits of every segment ``(S,)`` and uses of every turn ``(A,)``, summed
    over trips ``(origins[i], destinations[i])`` (times ``weights[i]``), under the MaxEnt
    route distribution. ``partitions``: :func:`partition_functions` for ``destinations``,
    one column per trip."""
    network = model.network
    origins = np.asarray(origins, dtype=np.int64)
    destinations = np.asarray(destinations, dtype=np.int64)
    trips = np.arange(len(origins))
    weights = np.ones(len(origins)) if weights is None else np.asarray(weights, np.float64)
    z_origin = partitions[origins, trips]
    if np.any(z_origin < TINY):
        bad = int(np.flatnonzero(z_origin < TINY)[0])
        raise PartitionUnderflowError(
            f"trip {bad}: the partition function from segment {origins[bad]} to segment "
            f"{destinations[bad]} is {z_origin[bad]:.3g}: no route, or the costs of theta "
            "push it below float64's range")
    count = network.num_segments
    rhs = np.zeros((count, len(origins)))
    rhs[origins, trips] = 1.0
    q = model.solve(rhs, transpose=True)  # A^{-T} e_o
    row_d = model.weights[destinations].toarray().T  # (S, k): M[d]^T
    g = model.solve(row_d, transpose=True)  # A^{-T} M[d]^T
    y = q - g * (q[destinations, trips] / (1.0 + g[destinations, trips]))[None, :]
    visits = _checked(partitions * y, "visitation") * (weights / z_origin)[None, :]
    # expected turn uses: D_s P(s -> s') for s != d
    through = visits.copy()
    through[destinations, trips] = 0.0
    ratio = np.divide(through, partitions, out=np.zeros_like(through),
                      where=partitions > 0)
    turns = model.turn_weight * np.einsum("ak,ak->a", ratio[network.turn_from],
                                          partitions[network.turn_to])
    return visits.sum(axis=1), turns


@dataclass(frozen=True)
class RouteGradient:
    """Mean log-likelihood of the trips and its gradient f_bar - E[f] (both per trip)."""

    log_likelihood: float
    gradient: np.ndarray
    expected_features: np.ndarray
    empirical_features: np.ndarray


def maxent_gradient(model: RouteModel, routes: Sequence[np.ndarray],
                    empirical: np.ndarray | None = None, chunk: int = 256) -> RouteGradient:
    """The MaxEnt log-likelihood and gradient over ``routes`` (segment index arrays),
    batched over destinations in chunks of ``chunk`` right-hand sides."""
    network = model.network
    phi, psi = network.segment_features(), network.turn_features()
    if empirical is None:
        empirical = np.mean([route_features(network, r, phi, psi) for r in routes], axis=0)
    origins = np.array([r[0] for r in routes], dtype=np.int64)
    destinations = np.array([r[-1] for r in routes], dtype=np.int64)
    unique, inverse = np.unique(destinations, return_inverse=True)
    expected = np.zeros(22)
    log_z = 0.0
    for start in range(0, len(unique), chunk):
        block = unique[start:start + chunk]
        partitions = partition_functions(model, block)
        members = np.flatnonzero((inverse >= start) & (inverse < start + len(block)))
        columns = inverse[members] - start
        # one right-hand side per trip, using its destination's partition column
        trip_partitions = partitions[:, columns]
        visits, turns = expected_counts(model, destinations[members], origins[members],
                                        trip_partitions)
        # the origin's own segment is not part of f_zeta
        origin_visits = np.bincount(origins[members], minlength=network.num_segments)
        expected[:SEGMENT_FEATURES] += (visits - origin_visits) @ phi
        expected[SEGMENT_FEATURES:] += turns @ psi
        log_z += float(np.log(trip_partitions[origins[members], np.arange(len(members))]).sum())
    expected /= len(routes)
    theta = model.theta
    log_likelihood = float(empirical @ theta - log_z / len(routes))
    return RouteGradient(log_likelihood=log_likelihood, gradient=empirical - expected,
                         expected_features=expected, empirical_features=empirical)


# ------------------------------------------------------------------------------- training
@dataclass(frozen=True)
class MaxEntRouteConfig:
    """How fit_maxent trains theta."""

    iterations: int = 60
    """Adam steps on the mean log-likelihood."""
    batch_trips: int = 256
    """Training trips per step (sampled without replacement each step; all if fewer)."""
    learning_rate: float = 0.1
    """Adam's step size, on weights of order 1-10."""
    initial_scale: float = 5.0
    """theta_0 = -scale * (minutes per km at each speed bin, 0.5 per turn): travel time;
    doubled until the partition functions are finite."""
    seed: int = 0
    """Seed of the mini-batches."""

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.batch_trips < 1:
            raise ValueError(f"iterations, batch_trips: expected >= 0 and >= 1, got "
                             f"{self.iterations}, {self.batch_trips}")
        if not (self.learning_rate > 0 and self.initial_scale > 0):
            raise ValueError("learning_rate, initial_scale: expected > 0")


@dataclass
class MaxEntRouteResult:
    """Learned theta and the mini-batch log-likelihood per step."""

    theta: np.ndarray
    log_likelihood: list[float]
    rejected_steps: int


def fit_maxent(network: RoadNetwork, routes: Sequence[np.ndarray],
               config: MaxEntRouteConfig | None = None, *, progress: bool = False
               ) -> MaxEntRouteResult:
    """Maximise the MaxEnt log-likelihood of ``routes`` by Adam on mini-batches of trips.

    The weights are kept costs, ``theta <= -MIN_COST`` (projected after each step), as in
    the other route models; the most likely route is then a cheapest route under
    ``-theta``. A step into the region where routes gain by looping (infinite partition
    functions) is halved until it is feasible (rejected after 20 halvings). When the costs
    grow so large that a trip's partition function underflows float64
    (:class:`PartitionUnderflowError`), the previous ``theta`` is restored and the step size
    halved."""
    from tqdm.auto import tqdm

    from mimetic.core.ascent import Adam

    config = config or MaxEntRouteConfig()
    if not routes:
        raise ValueError("routes: expected at least one training trip")
    phi, psi = network.segment_features(), network.turn_features()
    features = np.array([route_features(network, r, phi, psi) for r in routes])
    scale = config.initial_scale
    for _ in range(30):
        theta = np.minimum(time_based_theta(scale), -MIN_COST)
        try:
            RouteModel.build(network, theta, phi, psi)
            break
        except DivergentPartitionError:
            scale *= 2.0
    else:
        raise DivergentPartitionError("theta: no feasible travel-time start found")
    rng = np.random.default_rng(config.seed)
    optimiser = Adam(learning_rate=config.learning_rate)
    history: list[float] = []
    rejected = 0
    previous = theta
    bar = tqdm(range(config.iterations), desc="MaxEnt", disable=not progress, leave=False)
    for _ in bar:
        batch = (np.arange(len(routes)) if len(routes) <= config.batch_trips else
                 rng.choice(len(routes), size=config.batch_trips, replace=False))
        model = RouteModel.build(network, theta, phi, psi)
        try:
            step = maxent_gradient(model, [routes[k] for k in batch],
                                   empirical=features[batch].mean(axis=0))
        except PartitionUnderflowError:
            # theta's costs grew past float64's range for some trip: step back, slow down
            theta = previous
            optimiser.learning_rate *= 0.5
            rejected += 1
            continue
        previous = theta
        history.append(step.log_likelihood)
        proposal = np.minimum(optimiser.step(theta, step.gradient), -MIN_COST)
        for _ in range(20):
            try:
                RouteModel.build(network, proposal, phi, psi)
                break
            except DivergentPartitionError:
                proposal = theta + 0.5 * (proposal - theta)
        else:
            rejected += 1
            continue
        theta = proposal
        bar.set_postfix(log_likelihood=f"{step.log_likelihood:.3f}", refresh=False)
    return MaxEntRouteResult(theta=theta, log_likelihood=history, rejected_steps=rejected)


def route_log_probabilities(model: RouteModel, routes: Sequence[np.ndarray],
                            chunk: int = 256) -> np.ndarray:
    """``(N,)``: ``log P(route | origin, destination) = theta . f(route) - log Z_o^d``."""
    network = model.network
    phi, psi = network.segment_features(), network.turn_features()
    scores = np.array([route_features(network, r, phi, psi) @ model.theta for r in routes])
    destinations = np.array([r[-1] for r in routes], dtype=np.int64)
    origins = np.array([r[0] for r in routes], dtype=np.int64)
    unique, inverse = np.unique(destinations, return_inverse=True)
    log_z = np.empty(len(routes))
    for start in range(0, len(unique), chunk):
        partitions = partition_functions(model, unique[start:start + chunk])
        members = np.flatnonzero((inverse >= start) & (inverse < start + chunk))
        values = partitions[origins[members], inverse[members] - start]
        if np.any(values < TINY):
            bad = int(members[np.flatnonzero(values < TINY)[0]])
            raise PartitionUnderflowError(f"trip {bad}: partition function {values.min():.3g} "
                                          "is below float64's range")
        log_z[members] = np.log(values)
    return scores - log_z


def sample_routes(model: RouteModel, origins: np.ndarray, destinations: np.ndarray,
                  rng: np.random.Generator, max_steps: int = 10_000,
                  block: int = 256) -> list[np.ndarray | None]:
    """Routes drawn from the MaxEnt distribution ``P(zeta | o, d) = exp(theta^T f_zeta) /
    Z_o^d`` by walking the local action probabilities ``P(s -> s') = M[s, s'] Z_{s'} / Z_s``
    (Algorithm 1's step 3) from each origin until its destination; None where a walk has not
    arrived within ``max_steps`` segments. Destinations go ``block`` at a time through
    :func:`partition_functions`."""
    origins = np.asarray(origins, dtype=np.int64)
    destinations = np.asarray(destinations, dtype=np.int64)
    if origins.shape != destinations.shape:
        raise ValueError(f"origins, destinations: expected the same shape, got "
                         f"{origins.shape} and {destinations.shape}")
    weights = model.weights
    indptr, indices, data = weights.indptr, weights.indices, weights.data
    routes: list[np.ndarray | None] = [None] * len(origins)
    for start in range(0, len(origins), block):
        chunk = np.arange(start, min(start + block, len(origins)))
        partitions = partition_functions(model, destinations[chunk])
        for column, trip in enumerate(chunk):
            z = partitions[:, column]
            here, goal = int(origins[trip]), int(destinations[trip])
            route = [here]
            while here != goal and len(route) < max_steps:
                successors = indices[indptr[here]:indptr[here + 1]]
                mass = data[indptr[here]:indptr[here + 1]] * z[successors]
                total = mass.sum()
                if not total > 0:
                    break
                here = int(successors[np.searchsorted(np.cumsum(mass), rng.random() * total,
                                                      side="right").clip(0, mass.size - 1)])
                route.append(here)
            if here == goal:
                routes[trip] = np.array(route, dtype=np.int64)
    return routes
