"""The compounding-error bounds on a chain where their answers are known exactly.

Ross & Bagnell (2010) show behaviour cloning's ``T^2 epsilon`` bound is tight with a chain
of this kind, and Ross, Gordon & Bagnell (2011) that DAgger's is ``u T epsilon``. Here both are
computed, not sampled: state distributions are pushed forward exactly, so the regrets are
expectations to machine precision.

The chain: cells ``0 .. N - 1``, the centre ``0``; actions ``TOWARD`` (one cell towards the
centre, staying there at the centre), ``STAY`` and ``AWAY`` (one cell further out,
stopping at the end); deterministic moves; cost ``C(s) = 1`` off the centre, so the expert
(``TOWARD`` everywhere: it stays at the centre) has cost 0 and every cost is regret.

The learner is tabular and imperfect at a known rate (the bounds' ``epsilon``): on a state
it was trained on it takes the expert's label with probability ``1 - epsilon`` and errs with
probability ``epsilon`` (``AWAY`` at the centre, ``STAY`` off it); on a state it never saw it
takes ``STAY`` (it never learnt to come back).

* **BC** trains on the expert's states (only the centre): one mistake leaves it off the
  centre for good, so ``J_T = sum_{t=1}^T 1 - (1 - epsilon)^t``, about
  ``epsilon T (T + 1) / 2`` while ``epsilon T`` is small: quadratic in ``T``.
* **DAgger** (``beta_1 = 1``, then 0) trains on the states its own policies reach, with the
  expert's labels; from round 2 it has seen the cell a mistake leads to and comes back with
  probability ``1 - epsilon``. Being off the centre at any step then has probability exactly
  ``epsilon`` (from either cell), so ``J_T = epsilon T``: linear, with ``u = 1``.

Symbols: ``d_t`` the state distribution after ``t`` steps, ``P_pi[s, s']`` the policy's
transition matrix, ``c`` the cost per state; ``J_T = sum_{t=1}^T d_t . c``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimetic.core.statistics import growth_exponent

TOWARD, STAY, AWAY = 0, 1, 2
ACTIONS = 3


def chain_transitions(cells: int) -> np.ndarray:
    """``P[s, a, s']`` of the deterministic chain of ``cells`` cells."""
    if cells < 2:
        raise ValueError(f"cells: expected >= 2, got {cells}")
    transitions = np.zeros((cells, ACTIONS, cells))
    for state in range(cells):
        transitions[state, TOWARD, max(state - 1, 0)] = 1.0
        transitions[state, STAY, state] = 1.0
        transitions[state, AWAY, min(state + 1, cells - 1)] = 1.0
    return transitions


def chain_cost(cells: int) -> np.ndarray:
    """``C(s)``: 0 at the centre, 1 elsewhere."""
    cost = np.ones(cells)
    cost[0] = 0.0
    return cost


def expert_policy(cells: int) -> np.ndarray:
    """``pi*(a | s)``: towards the centre everywhere."""
    policy = np.zeros((cells, ACTIONS))
    policy[:, TOWARD] = 1.0
    return policy


def tabular_learner(seen: np.ndarray, epsilon: float) -> np.ndarray:
    """``pi(a | s)`` of a learner trained on the expert's labels at the ``seen`` states
    (boolean per state) that errs at rate ``epsilon`` there, and stays where it never was."""
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon: expected a value in [0, 1], got {epsilon}")
    policy = np.zeros((seen.size, ACTIONS))
    policy[~seen, STAY] = 1.0
    wrong = np.where(np.arange(seen.size) == 0, AWAY, STAY)  # the costly deviation
    for state in np.flatnonzero(seen):
        policy[state, TOWARD] = 1.0 - epsilon
        policy[state, wrong[state]] += epsilon
    return policy


def state_distributions(policy: np.ndarray, transitions: np.ndarray, horizon: int
                        ) -> np.ndarray:
    """``d_t`` for ``t = 0 .. horizon`` from the centre, ``(horizon + 1, S)``, exactly."""
    step = np.einsum("sa,sax->sx", policy, transitions)  # P_pi
    distributions = np.zeros((horizon + 1, policy.shape[0]))
    distributions[0, 0] = 1.0
    for t in range(horizon):
        distributions[t + 1] = distributions[t] @ step
    return distributions


def expected_costs(policy: np.ndarray, transitions: np.ndarray, cost: np.ndarray,
                   horizons: np.ndarray) -> np.ndarray:
    """``J_T = sum_{t=1}^T d_t . c`` at each horizon (from one forward pass)."""
    distributions = state_distributions(policy, transitions, int(np.max(horizons)))
    cumulative = np.cumsum(distributions[1:] @ cost)
    return cumulative[np.asarray(horizons) - 1]


def dagger_learner(epsilon: float, transitions: np.ndarray, horizon: int, rounds: int
                   ) -> np.ndarray:
    """DAgger's last learner: round 1 runs the expert (``beta_1 = 1``), each later round its
    previous learner (``beta_i = 0``); every state a round reaches with positive
    probability joins the aggregate data with the expert's label."""
    cells = transitions.shape[0]
    seen = np.zeros(cells, dtype=bool)
    acting = expert_policy(cells)
    learner = tabular_learner(seen, epsilon)
    for _ in range(rounds):
        seen |= state_distributions(acting, transitions, horizon).max(axis=0) > 0
        learner = tabular_learner(seen, epsilon)
        acting = learner
    return learner


def bc_closed_form(epsilon: float, horizons: np.ndarray) -> np.ndarray:
    """``sum_{t=1}^T 1 - (1 - epsilon)^t`` (Ross & Bagnell 2010's lower-bound chain)."""
    horizons = np.asarray(horizons, dtype=np.float64)
    if epsilon == 0:
        return np.zeros_like(horizons)
    return horizons - (1.0 - epsilon) * (1.0 - (1.0 - epsilon) ** horizons) / epsilon


def dagger_closed_form(epsilon: float, horizons: np.ndarray) -> np.ndarray:
    """``epsilon T``: one step off the centre per mistake (``u = 1``)."""
    return epsilon * np.asarray(horizons, dtype=np.float64)


@dataclass(frozen=True)
class ChainCheck:
    """Exact regrets of BC and DAgger on the chain, their closed forms and exponents."""

    epsilon: float
    horizons: tuple[int, ...]
    bc: tuple[float, ...]
    dagger: tuple[float, ...]
    bc_closed_form: tuple[float, ...]
    dagger_closed_form: tuple[float, ...]
    bc_exponent: float | None
    dagger_exponent: float | None
    fitted_on: tuple[int, ...]
    """The horizons with ``epsilon * T <= limit`` the exponents are fitted on."""


def chain_check(epsilon: float, horizons: tuple[int, ...], *, cells: int = 4,
                rounds: int = 3, limit: float = 0.25) -> ChainCheck:
    """BC and DAgger on the chain at error rate ``epsilon``, computed exactly; growth
    exponents over the horizons with ``epsilon * T <= limit`` (None below two of them)."""
    if not 0.0 < epsilon < 1.0:
        raise ValueError(f"epsilon: expected a value in (0, 1), got {epsilon}")
    if not horizons or min(horizons) < 1:
        raise ValueError(f"horizons: expected positive horizons, got {horizons}")
    transitions = chain_transitions(cells)
    cost = chain_cost(cells)
    steps = np.array(horizons)
    bc = expected_costs(tabular_learner(np.arange(cells) == 0, epsilon), transitions, cost,
                        steps)
    dagger_policy = dagger_learner(epsilon, transitions, int(steps.max()), rounds)
    dagger = expected_costs(dagger_policy, transitions, cost, steps)
    usable = epsilon * steps <= limit
    fit = usable.sum() >= 2
    return ChainCheck(
        epsilon=epsilon, horizons=tuple(int(t) for t in steps),
        bc=tuple(float(v) for v in bc), dagger=tuple(float(v) for v in dagger),
        bc_closed_form=tuple(float(v) for v in bc_closed_form(epsilon, steps)),
        dagger_closed_form=tuple(float(v) for v in dagger_closed_form(epsilon, steps)),
        bc_exponent=growth_exponent(steps[usable], bc[usable]) if fit else None,
        dagger_exponent=growth_exponent(steps[usable], dagger[usable]) if fit else None,
        fitted_on=tuple(int(t) for t in steps[usable]))
