"""Planning on sparse tabular MDPs: (soft) value iteration, policy evaluation, visitation
frequencies and feature expectations.

Pure functions on arrays; conventions are those of :mod:`mimetic.tabular.mdp`.

Shapes: a *finite-horizon* MDP (``mdp.horizon = T``) gets time-indexed results -- policies
``pi[t, s, a]`` of shape ``(T, S, A)``, Q-values ``(T, S, A)`` and values ``(T + 1, S)`` with
``values[T] = 0`` (no decisions left). An *infinite-horizon* MDP gets stationary results:
policies and Q-values ``(S, A)``, values ``(S,)``. Every function that takes a policy accepts
either form where it makes sense (a stationary policy is used at every step of a finite
horizon).

Bellman backups (``r = R(s)``, terminal states collect their reward once and stop)::

    Q_t(s, a) = r_t(s) + gamma * sum_s' P(s'|s, a) V_{t+1}(s')
    V_t(s)    = max_a Q_t(s, a)                                    (value iteration)
    V_t(s)    = tau * log sum_a exp(Q_t(s, a) / tau)               (soft value iteration)
    V_t(s)    = r_t(s)                     for terminal s

Soft value iteration is the backward pass of maximum causal entropy IRL (Ziebart, Bagnell &
Dey 2010, "Modeling interaction via the principle of maximum causal entropy", ICML); its policy
is ``pi_t(a|s) = exp((Q_t(s, a) - V_t(s)) / tau)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mimetic.core.types import TrajectorySet
from mimetic.tabular.mdp import SuccessorGroups, TabularMDP


@dataclass(frozen=True)
class Plan:
    """Result of (soft) value iteration.

    Attributes:
        q_values: (T, S, A) or (S, A); None when not requested.
        values: (T + 1, S) or (S,).
        policy: (T, S, A) or (S, A) action probabilities (rows sum to 1).
        iterations: number of backups performed.
    """

    q_values: np.ndarray | None
    values: np.ndarray
    policy: np.ndarray
    iterations: int


# --------------------------------------------------------------------------------- helpers
def _state_reward(mdp: TabularMDP, reward: np.ndarray) -> np.ndarray:
    reward = np.asarray(reward, dtype=np.float64)
    if reward.shape != (mdp.num_states,):
        raise ValueError(f"reward: expected shape (S,) = ({mdp.num_states},), got {reward.shape}")
    if not np.all(np.isfinite(reward)):
        raise ValueError("reward: expected finite values")
    return reward


def _per_step_rewards(mdp: TabularMDP, reward: np.ndarray, horizon: int) -> np.ndarray:
    """``(T, S)`` rewards: a ``(S,)`` reward repeated, or a ``(T, S)`` one checked."""
    reward = np.asarray(reward, dtype=np.float64)
    if reward.shape == (mdp.num_states,):
        return np.broadcast_to(_state_reward(mdp, reward), (horizon, mdp.num_states))
    if reward.shape != (horizon, mdp.num_states):
        raise ValueError(f"reward: expected shape (S,) = ({mdp.num_states},) or (T, S) = "
                         f"({horizon}, {mdp.num_states}), got {reward.shape}")
    if not np.all(np.isfinite(reward)):
        raise ValueError("reward: expected finite values")
    return reward


def discounted_time_rewards(mdp: TabularMDP, reward: np.ndarray) -> np.ndarray:
    """``(T, S)`` rewards ``gamma^t r(s)``: the discount folded into a time-dependent reward.

    Backing these up with no further discount gives the maximum-entropy models of
    :mod:`mimetic.irl.maxent` (and its Boltzmann demonstrator) exact likelihood gradients for
    ``gamma < 1``; note this differs from soft value iteration with discount ``gamma``.
    """
    if mdp.horizon is None:
        raise ValueError("MaxEnt IRL needs a finite horizon; got an MDP with horizon=None. "
                         "Use mdp.with_changes(horizon=T)")
    return (mdp.discount ** np.arange(mdp.horizon))[:, None] * _state_reward(mdp, reward)[None, :]


def expected_next_values(mdp: TabularMDP, values: np.ndarray) -> np.ndarray:
    """``(S, A)`` array of ``sum_s' P(s'|s, a) values[s']``."""
    if mdp.is_deterministic:
        return values[mdp.successors]  # a fresh array (fancy indexing copies)
    return (mdp.transitions @ values).reshape(mdp.num_states, mdp.num_actions)


def log_expected_exp(groups: SuccessorGroups, log_values: np.ndarray,
                     out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``log sum_s' P(s'|row) exp(log_values[s'])`` for every transition row, in log space.

    Returns ``(shift, scaled)``, ``shift`` ``(G,)`` and ``scaled`` ``(B, G)`` over the groups
    of :class:`~mimetic.tabular.mdp.SuccessorGroups`, with the row's log-sum-exp equal to
    ``shift[g] + log scaled[b, g]``. The shift is the group's largest successor value, so no
    term exceeds 1 and the largest is 1: nothing overflows and, whatever the spread of
    ``log_values`` across the state space, each group is exact. Grouped by state, a row of
    ``(s, a)`` can underflow to 0 only when it is more than about 700 nats below the best row
    of ``s``, i.e. when ``exp`` of the difference is 0 in float64 anyway. ``out``, a
    ``(B, G)`` array, receives ``scaled`` (except for deterministic MDPs).

    One gather and one ``exp`` of ``K G`` values and a dense contraction of the weights
    (ragged layouts: of the ``nnz`` entries, reduced per row; ``G = S A`` and ``B = 1``);
    there is no input-dependent slow path.
    """
    values = log_values[groups.states]
    if groups.by == "ragged":  # per row over its own successors, no padding
        assert groups.starts is not None and groups.weights is not None
        shift = np.maximum.reduceat(values, groups.starts)
        values -= np.repeat(shift, np.diff(groups.starts, append=values.size))
        np.exp(values, out=values)
        values *= groups.weights
        return shift, np.add.reduceat(values, groups.starts)[None, :]
    shift = np.maximum.reduce(values, axis=0)
    values -= shift
    np.exp(values, out=values)
    return shift, _contract(groups, values, out)


def _contract(groups: SuccessorGroups, values: np.ndarray,
              out: np.ndarray | None = None) -> np.ndarray:
    """``(B, G)`` ``sum_k weights[k, b, g] values[k, g]`` in the cheapest exact form."""
    if groups.weights is None:
        return values
    if groups.common is not None:  # slip: the common part plus each row's deviation
        assert groups.deviation is not None
        # fancy indexing, not np.take(out=): take buffers its output in mode="raise" (3x slower)
        result = np.multiply(values.ravel()[groups.slot], groups.deviation, out=out)
        result += np.einsum("kg,kg->g", groups.common, values)
        return result
    return np.einsum("kbg,kg->bg", groups.weights, values, out=out)


def row_max(values: np.ndarray) -> np.ndarray:
    """``values.max(axis=-1)`` for a short last axis (actions), as a chain of column maxima.

    NumPy's reduction over a short contiguous axis is an order of magnitude slower than
    ``A - 1`` element-wise maxima of strided columns, and this runs in every backup.
    """
    result = values[..., 0].copy()
    for a in range(1, values.shape[-1]):
        np.maximum(result, values[..., a], out=result)
    return result


def row_sum(values: np.ndarray) -> np.ndarray:
    """``values.sum(axis=-1)`` for a short last axis, as a chain of column additions."""
    result = values[..., 0].copy()
    for a in range(1, values.shape[-1]):
        result += values[..., a]
    return result


def soft_maximum(q_values: np.ndarray, temperature: float,
                 out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(V, pi)`` with ``V = tau log sum_a exp(Q / tau)`` and ``pi = exp((Q - V) / tau)``.

    Args:
        q_values: ``(..., A)``.
        temperature: ``tau > 0``.
        out: optional array of ``q_values``' shape that receives ``pi``.
    """
    scaled = q_values / temperature if temperature != 1.0 else q_values
    top = row_max(scaled)
    weights = np.subtract(scaled, top[..., None], out=out)
    np.exp(weights, out=weights)
    total = row_sum(weights)
    weights /= total[..., None]
    return temperature * (top + np.log(total)), weights


def greedy_policy(q_values: np.ndarray) -> np.ndarray:
    """One-hot policy of the same shape as ``q_values`` (``(..., A)``), ties to the lowest a."""
    policy = np.zeros_like(q_values)
    np.put_along_axis(policy, q_values.argmax(axis=-1)[..., None], 1.0, axis=-1)
    return policy


def check_policy(mdp: TabularMDP, policy: np.ndarray, horizon: int | None = None) -> np.ndarray:
    """Validate a ``(S, A)`` or ``(T, S, A)`` policy and return it as float64."""
    policy = np.asarray(policy, dtype=np.float64)
    shape = (mdp.num_states, mdp.num_actions)
    if policy.shape != shape and not (policy.ndim == 3 and policy.shape[1:] == shape):
        raise ValueError(f"policy: expected shape (S, A) = {shape} or (T, S, A), "
                         f"got {policy.shape}")
    if policy.ndim == 3 and horizon is not None and policy.shape[0] != horizon:
        raise ValueError(f"policy: expected {horizon} time steps, got {policy.shape[0]}")
    check_probability_rows(policy, "policy")
    return policy


def check_probability_rows(probabilities: np.ndarray, name: str) -> None:
    """Raise a ValueError naming the first row of ``probabilities`` (last axis) that is not a
    distribution: negative or non-finite entries, or a sum other than 1."""
    sums = probabilities.sum(axis=-1)
    wrong = (~np.all(np.isfinite(probabilities), axis=-1) | np.any(probabilities < 0, axis=-1)
             | ~(np.abs(sums - 1.0) <= 1e-6))
    if np.any(wrong):
        index = tuple(int(i) for i in np.argwhere(wrong)[0])
        raise ValueError(f"{name}: row {index} is not a probability distribution (sum "
                         f"{sums[index]:.9g}); expected non-negative entries summing to 1")


def check_distribution(mdp: TabularMDP, distribution: np.ndarray | None,
                       name: str = "initial") -> np.ndarray:
    """``distribution`` over states as float64 (default ``mdp.initial_distribution``), checked."""
    if distribution is None:
        return mdp.initial_distribution
    distribution = np.asarray(distribution, dtype=np.float64)
    if distribution.shape != (mdp.num_states,):
        raise ValueError(f"{name}: expected shape ({mdp.num_states},), got {distribution.shape}")
    check_probability_rows(distribution, name)
    return distribution


def _policy_at(policy: np.ndarray, t: int) -> np.ndarray:
    return policy[t] if policy.ndim == 3 else policy


# ------------------------------------------------------------------------- backups (kernel)
def expected_next_values_by_action(mdp: TabularMDP, values: np.ndarray) -> np.ndarray:
    """``(A, S)`` array of ``sum_s' P(s'|s, a) values[s']`` (action-major, so reductions over
    actions run along contiguous memory)."""
    groups = mdp.successor_groups
    if groups.by != "state":
        return (mdp.transitions @ values).reshape(mdp.num_states, mdp.num_actions).T.copy()
    return _contract(groups, values[groups.states])


def _expected_next_parts(mdp: TabularMDP, values: np.ndarray
                         ) -> tuple[np.ndarray | None, np.ndarray]:
    """:func:`expected_next_values_by_action` as ``base[None] + by_action``: ``base`` ``(S,)``
    is the slip layout's part shared by every action of a state (None for other layouts,
    where ``by_action`` is the whole expectation)."""
    groups = mdp.successor_groups
    if groups.common_matrix is None:
        return None, expected_next_values_by_action(mdp, values)
    deviating = values[groups.target]
    deviating *= groups.deviation
    return groups.common_matrix @ values, deviating


def _finite_horizon_backup(mdp: TabularMDP, rewards: np.ndarray, discount: float,
                           temperature: float | None, keep_q_values: bool = True) -> Plan:
    """Backward induction over ``T = rewards.shape[0]`` steps; ``temperature=None`` is hard max.

    Computed action-major; ``q_values`` and ``policy`` are ``(T, S, A)`` views."""
    horizon, num_states = rewards.shape
    num_actions = mdp.num_actions
    terminal = mdp.terminal_mask
    q_values = np.empty((horizon, num_actions, num_states)) if keep_q_values else None
    values = np.zeros((horizon + 1, num_states))
    policy = np.empty((horizon, num_actions, num_states))
    has_terminal = bool(terminal.any())
    for t in range(horizon - 1, -1, -1):
        # The state reward r_t(s) is shared by all actions of s, so it is added to V after the
        # (soft) maximum over actions of the continuation values; the policy does not see it.
        # Likewise the part of E[V'] common to every action of s (slip layouts).
        base, continuation = _expected_next_parts(mdp, values[t + 1])
        if discount != 1.0:
            continuation *= discount
        shared = rewards[t] if base is None else rewards[t] + discount * base
        if q_values is not None:
            np.add(continuation, shared, out=q_values[t])
        top = np.maximum.reduce(continuation, axis=0)
        local = policy[t]
        if temperature is None:
            values[t] = shared + top
            local[:] = 0.0
            np.put_along_axis(local, continuation.argmax(axis=0)[None, :], 1.0, axis=0)
        else:
            np.subtract(continuation, top, out=local)
            if temperature != 1.0:
                local /= temperature
            np.exp(local, out=local)
            total = local.sum(axis=0)
            local /= total
            values[t] = shared + top + temperature * np.log(total)
        if has_terminal:
            values[t][terminal] = rewards[t][terminal]
    return Plan(q_values=None if q_values is None else q_values.transpose(0, 2, 1),
                values=values, policy=policy.transpose(0, 2, 1), iterations=horizon)


def _infinite_horizon_backup(mdp: TabularMDP, reward: np.ndarray, temperature: float | None,
                             tolerance: float, max_iterations: int) -> Plan:
    terminal = mdp.terminal_mask
    gamma = mdp.discount
    values = np.zeros(mdp.num_states)
    # ||V_k - V*|| <= gamma / (1 - gamma) ||V_k - V_{k-1}||: stop when that bound is tolerance.
    threshold = tolerance * (1.0 - gamma) / gamma
    iteration = 0
    while True:
        iteration += 1
        q = reward[:, None] + gamma * expected_next_values(mdp, values)
        if temperature is None:
            new_values = row_max(q)
        else:
            new_values, _ = soft_maximum(q, temperature)
        new_values[terminal] = reward[terminal]
        change = float(np.max(np.abs(new_values - values)))
        values = new_values
        if change <= threshold:
            break
        if iteration >= max_iterations:
            raise RuntimeError(f"value iteration did not converge in {max_iterations} "
                               f"iterations (last change {change:.3g}, needed {threshold:.3g}); "
                               "raise max_iterations or tolerance")
    q = reward[:, None] + gamma * expected_next_values(mdp, values)
    policy = greedy_policy(q) if temperature is None else soft_maximum(q, temperature)[1]
    return Plan(q_values=q, values=values, policy=policy, iterations=iteration)


def value_iteration(mdp: TabularMDP, reward: np.ndarray, *, tolerance: float = 1e-6,
                    max_iterations: int = 100_000) -> Plan:
    """Optimal Q-values, values and a deterministic optimal policy for state reward ``reward``.

    Finite horizon: exact backward induction. Infinite horizon: iterate until the values are
    within ``tolerance`` of the fixed point (sup norm).
    """
    if mdp.horizon is not None:
        return _finite_horizon_backup(mdp, _per_step_rewards(mdp, reward, mdp.horizon),
                                      mdp.discount, None)
    return _infinite_horizon_backup(mdp, _state_reward(mdp, reward), None, tolerance,
                                    max_iterations)


def soft_value_iteration(mdp: TabularMDP, reward: np.ndarray, *, temperature: float = 1.0,
                         discount: float | None = None, tolerance: float = 1e-6,
                         max_iterations: int = 100_000, keep_q_values: bool = True) -> Plan:
    """Soft (maximum-causal-entropy) value iteration; the policy is the Boltzmann policy.

    Args:
        reward: ``(S,)``, or ``(T, S)`` time-dependent for a finite horizon.
        temperature: ``tau``; as ``tau -> 0`` this approaches :func:`value_iteration`.
        discount: overrides ``mdp.discount`` for finite horizons (MaxEnt IRL passes 1 and
            folds ``gamma^t`` into the reward).
        keep_q_values: ``False`` skips storing the ``(T, S, A)`` Q-values of a finite
            horizon (``Plan.q_values`` is then ``None``); MaxEnt IRL needs only the policy.
    """
    if temperature <= 0:
        raise ValueError(f"temperature: expected > 0, got {temperature}")
    if mdp.horizon is not None:
        gamma = mdp.discount if discount is None else discount
        return _finite_horizon_backup(mdp, _per_step_rewards(mdp, reward, mdp.horizon), gamma,
                                      temperature, keep_q_values)
    return _infinite_horizon_backup(mdp, _state_reward(mdp, reward), temperature, tolerance,
                                    max_iterations)


# --------------------------------------------------------------------------- evaluation
def policy_transition_matrix(mdp: TabularMDP, policy: np.ndarray) -> sp.csr_array:
    """``(S, S)`` sparse ``P_pi[s, s'] = sum_a pi(a|s) P(s'|s, a)`` for a stationary policy,
    with the rows of terminal states set to zero (episodes end there)."""
    num_states, num_actions = mdp.num_states, mdp.num_actions
    weights = np.where(mdp.terminal_mask[:, None], 0.0, policy).ravel()
    selector = sp.csr_array((weights, np.arange(num_states * num_actions),
                             np.arange(0, num_states * num_actions + 1, num_actions)),
                            shape=(num_states, num_states * num_actions))
    return sp.csr_array(selector @ mdp.transitions)


def policy_evaluation(mdp: TabularMDP, reward: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """Values of ``policy`` for state reward ``reward``: ``(T + 1, S)`` or ``(S,)``."""
    reward = _state_reward(mdp, reward)
    policy = check_policy(mdp, policy, mdp.horizon)
    terminal = mdp.terminal_mask
    gamma = mdp.discount
    if mdp.horizon is not None:
        values = np.zeros((mdp.horizon + 1, mdp.num_states))
        for t in range(mdp.horizon - 1, -1, -1):
            q = reward[:, None] + gamma * expected_next_values(mdp, values[t + 1])
            values[t] = np.where(terminal, reward, (_policy_at(policy, t) * q).sum(axis=1))
        return values
    if policy.ndim != 2:
        raise ValueError("policy: an infinite-horizon MDP needs a stationary (S, A) policy")
    system = sp.identity(mdp.num_states, format="csc") - gamma * policy_transition_matrix(
        mdp, policy).tocsc()
    return np.asarray(spla.spsolve(system, reward), dtype=np.float64)


def policy_value(mdp: TabularMDP, reward: np.ndarray, policy: np.ndarray) -> float:
    """Expected return ``E_{s_0 ~ p_0}[V^pi(s_0)]``."""
    values = policy_evaluation(mdp, reward, policy)
    start = values[0] if values.ndim == 2 else values
    return float(mdp.initial_distribution @ start)


def state_visitation_frequencies(mdp: TabularMDP, policy: np.ndarray,
                                 initial: np.ndarray | None = None) -> tuple[np.ndarray,
                                                                               np.ndarray]:
    """Expected (discounted) state visitation counts under ``policy``.

    Finite horizon ``T``: ``D[t, s] = P(s_t = s)`` for ``t < T`` (probability mass that entered a
    terminal state is counted there once, then leaves), and ``D_s = sum_t gamma^t D[t, s]``.
    Without terminal states ``D_s`` sums to ``T`` (``gamma = 1``).

    Infinite horizon: ``D_s = sum_t gamma^t P(s_t = s)``, solved as a sparse linear system;
    the per-step array is then ``None``.

    Args:
        policy: ``(S, A)`` or ``(T, S, A)``.
        initial: start distribution, default ``mdp.initial_distribution``.

    Returns:
        ``(per_step, total)``: ``(T, S)`` (or ``None``) and ``(S,)``.
    """
    policy = check_policy(mdp, policy, mdp.horizon)
    start = check_distribution(mdp, initial)
    if mdp.horizon is None:
        if policy.ndim != 2:
            raise ValueError("policy: an infinite-horizon MDP needs a stationary (S, A) policy")
        system = sp.identity(mdp.num_states, format="csc") - mdp.discount * sp.csc_array(
            policy_transition_matrix(mdp, policy).T)
        return None, np.asarray(spla.spsolve(system, start), dtype=np.float64)  # type: ignore[return-value]
    per_step = forward_visitation(mdp, policy, start, mdp.horizon)
    discounts = mdp.discount ** np.arange(mdp.horizon)
    return per_step, discounts @ per_step


def forward_visitation(mdp: TabularMDP, policy: np.ndarray, start: np.ndarray,
                       horizon: int) -> np.ndarray:
    """Forward pass ``D[t+1, s'] = sum_{s, a} D[t, s] pi_t(a|s) P(s'|s, a)``; ``(T, S)``.

    This is the forward pass of Ziebart et al. (2008, Algorithm 1, steps 4-5) with the
    predecessor sum written correctly (a common mis-statement of step 5 sums over successors
    instead): the sum runs over predecessor states ``s`` and their actions, ``D[0] = start``.
    Mass in terminal states is not propagated.
    """
    live = None if not mdp.terminal_mask.any() else ~mdp.terminal_mask
    per_step = np.empty((horizon, mdp.num_states))
    per_step[0] = start
    operator = mdp.forward_operator
    flows = mdp.num_actions * mdp.num_states
    stacked = np.empty(operator.shape[1])  # [f.ravel(), mass] (slip) or f.ravel()
    flow = stacked[:flows].reshape(mdp.num_actions, mdp.num_states)  # action-major
    for t in range(horizon - 1):
        mass = per_step[t] if live is None else per_step[t] * live
        np.multiply(_policy_at(policy, t).T, mass, out=flow)
        if stacked.size > flows:  # the common part moves sum_a f[a] (= mass where pi sums to 1)
            np.add.reduce(flow, axis=0, out=stacked[flows:])
        per_step[t + 1] = operator @ stacked
    return per_step


def feature_expectations(mdp: TabularMDP, policy: np.ndarray,
                         initial: np.ndarray | None = None) -> np.ndarray:
    """Exact ``mu(pi) = E[sum_t gamma^t phi(s_t) | pi] = sum_s D_s phi(s)``; ``(k,)``."""
    _, total = state_visitation_frequencies(mdp, policy, initial)
    return total @ mdp.features


def trajectory_states(mdp: TabularMDP, trajectories: TrajectorySet) -> list[np.ndarray]:
    """Integer state indices of each trajectory, checked against the MDP's ranges.

    Raises:
        ValueError: naming the trajectory and step of an out-of-range state or action.
    """
    states_list = []
    for index, trajectory in enumerate(trajectories):
        states = np.asarray(trajectory.observations)
        actions = trajectory.actions
        if states.ndim != 1 or not np.issubdtype(states.dtype, np.integer):
            raise ValueError(f"trajectory {index}: expected integer state indices of shape "
                             f"(T + 1,), got dtype {states.dtype} and shape {states.shape}")
        if actions.ndim != 1 or not np.issubdtype(actions.dtype, np.integer):
            raise ValueError(f"trajectory {index}: expected integer actions of shape (T,), "
                             f"got dtype {actions.dtype} and shape {actions.shape}")
        bad = np.flatnonzero((states < 0) | (states >= mdp.num_states))
        if bad.size:
            raise ValueError(f"trajectory {index}, step {int(bad[0])}: state "
                             f"{int(states[bad[0]])} is out of range [0, {mdp.num_states})")
        bad = np.flatnonzero((actions < 0) | (actions >= mdp.num_actions))
        if bad.size:
            raise ValueError(f"trajectory {index}, step {int(bad[0])}: action "
                             f"{int(actions[bad[0]])} is out of range [0, {mdp.num_actions})")
        early = np.flatnonzero(mdp.terminal_mask[states[:-1]])
        if early.size:
            raise ValueError(f"trajectory {index}, step {int(early[0])}: terminal state "
                             f"{int(states[early[0]])} is not the last state; episodes end on "
                             "entering a terminal state")
        if mdp.horizon is not None and len(actions) > mdp.horizon:
            raise ValueError(f"trajectory {index}: {len(actions)} actions exceed the horizon "
                             f"T = {mdp.horizon}")
        states_list.append(states)
    return states_list


def counted_states(mdp: TabularMDP, states: np.ndarray, num_actions: int) -> np.ndarray:
    """The states whose features count: those where an action was taken, plus a terminal
    last state reached before the horizon (see :mod:`mimetic.tabular.mdp`)."""
    last = int(states[num_actions])
    if mdp.terminal_mask[last] and (mdp.horizon is None or num_actions < mdp.horizon):
        return states[: num_actions + 1]
    return states[:num_actions]


def empirical_feature_expectations(mdp: TabularMDP, trajectories: TrajectorySet) -> np.ndarray:
    """Monte Carlo ``mu_hat = 1/m sum_i sum_t gamma^t phi(s_t^(i))`` over trajectories; ``(k,)``."""
    if len(trajectories) == 0:
        raise ValueError("trajectories: expected at least one trajectory")
    total = np.zeros(mdp.num_features)
    for states, trajectory in zip(trajectory_states(mdp, trajectories), trajectories,
                                  strict=True):
        counted = counted_states(mdp, states, len(trajectory))
        total += (mdp.discount ** np.arange(counted.size)) @ mdp.features[counted]
    return total / len(trajectories)


def empirical_initial_distribution(mdp: TabularMDP, trajectories: TrajectorySet) -> np.ndarray:
    """Share of trajectories starting in each state; ``(S,)``."""
    starts = np.array([int(np.asarray(t.observations)[0]) for t in trajectories])
    return np.bincount(starts, minlength=mdp.num_states) / len(starts)
