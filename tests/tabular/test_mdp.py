"""TabularMDP: construction, checked invariants, read-only views and error messages."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from mimetic.tabular.mdp import TabularMDP


def _dense_chain() -> np.ndarray:
    """(S, A, S) = (3, 2, 3) deterministic chain, action 0 left, action 1 right."""
    dense = np.zeros((3, 2, 3))
    for s in range(3):
        dense[s, 0, max(s - 1, 0)] = 1.0
        dense[s, 1, min(s + 1, 2)] = 1.0
    return dense


def _build(dense: np.ndarray | None = None, **fields: object) -> TabularMDP:
    options: dict[str, object] = {"initial_distribution": np.array([1.0, 0.0, 0.0]),
                                  "features": np.eye(3), "horizon": 3}
    options.update(fields)
    return TabularMDP.from_dense(_dense_chain() if dense is None else dense, **options)


def test_from_dense_exposes_sizes_and_sparse_rows_per_state_action() -> None:
    mdp = _build()
    assert (mdp.num_states, mdp.num_actions, mdp.num_features) == (3, 2, 3)
    assert mdp.transitions.shape == (6, 3)
    assert mdp.nnz == 6
    # row s * A + a is P(.|s, a): state 1, action 1 (right) goes to state 2
    np.testing.assert_array_equal(mdp.transitions.toarray()[1 * 2 + 1], [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(mdp.transitions_transposed.toarray(),
                                  mdp.transitions.toarray().T)


def test_deterministic_mdp_reports_its_successors() -> None:
    mdp = _build()
    assert mdp.is_deterministic
    np.testing.assert_array_equal(mdp.successors, [[0, 1], [0, 2], [1, 2]])


def test_successors_of_a_stochastic_mdp_raise() -> None:
    dense = _dense_chain()
    dense[1, 1] = [0.0, 0.5, 0.5]
    mdp = _build(dense)
    assert not mdp.is_deterministic
    with pytest.raises(ValueError, match="stochastic"):
        _ = mdp.successors


def test_duplicate_sparse_entries_are_summed_and_explicit_zeros_dropped() -> None:
    rows = np.array([0, 0, 0, 1, 2, 3, 4, 5])
    cols = np.array([0, 0, 1, 2, 0, 2, 1, 2])
    data = np.array([0.25, 0.75, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    mdp = TabularMDP(transitions=sp.coo_array((data, (rows, cols)), shape=(6, 3)),
                     num_actions=2, initial_distribution=np.full(3, 1 / 3), features=np.eye(3),
                     horizon=2)
    assert mdp.nnz == 6
    np.testing.assert_allclose(mdp.transitions.toarray()[0], [1.0, 0.0, 0.0])


def test_terminal_mask_defaults_to_no_terminal_states() -> None:
    assert not _build().terminal_mask.any()
    mask = np.array([False, False, True])
    np.testing.assert_array_equal(_build(terminal=mask).terminal_mask, mask)


def test_arrays_of_an_mdp_are_read_only() -> None:
    mdp = _build(reward=np.array([0.0, 0.0, 1.0]), terminal=np.array([False, False, True]))
    for array in (mdp.features, mdp.initial_distribution, mdp.reward, mdp.terminal,
                  mdp.transitions.data, mdp.transitions.indices, mdp.successors):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0  # type: ignore[index]


def test_inputs_are_copied_so_later_edits_do_not_leak_into_the_mdp() -> None:
    features = np.eye(3)
    initial = np.array([1.0, 0.0, 0.0])
    mdp = _build(features=features, initial_distribution=initial)
    features[0, 0] = 5.0
    initial[0] = 7.0
    assert mdp.features[0, 0] == 1.0
    assert mdp.initial_distribution[0] == 1.0


def test_a_callers_sparse_matrix_is_not_aliased_by_the_mdp() -> None:
    matrix = sp.csr_array(_dense_chain().reshape(6, 3))
    mdp = TabularMDP(transitions=matrix, num_actions=2,
                     initial_distribution=np.array([1.0, 0.0, 0.0]), features=np.eye(3),
                     horizon=3)
    assert matrix.data.flags.writeable  # the caller's matrix is left as it was
    matrix.data[0] = 7.0
    np.testing.assert_array_equal(mdp.transitions.toarray(), _dense_chain().reshape(6, 3))


def test_with_changes_replaces_fields_and_checks_them_again() -> None:
    mdp = _build()
    longer = mdp.with_changes(horizon=7)
    assert longer.horizon == 7
    np.testing.assert_array_equal(longer.transitions.toarray(), mdp.transitions.toarray())
    with pytest.raises(ValueError, match="horizon=None"):
        mdp.with_changes(horizon=None)


# ------------------------------------------------------------------------------ bad input
def test_transition_row_not_summing_to_one_is_rejected_naming_the_row() -> None:
    dense = _dense_chain()
    dense[1, 1] = [0.0, 0.0, 0.9]  # row 1 * 2 + 1 = 3
    with pytest.raises(ValueError, match=r"row 3 \(state 1, action 1\) sums to 0\.9"):
        _build(dense)


def test_all_zero_transition_row_is_rejected_naming_the_row() -> None:
    dense = _dense_chain()
    dense[2, 0] = 0.0  # row 4
    with pytest.raises(ValueError, match=r"row 4 \(state 2, action 0\) sums to 0"):
        _build(dense)


def test_negative_transition_probability_is_rejected_naming_row_and_next_state() -> None:
    dense = _dense_chain()
    dense[1, 0] = [1.5, -0.5, 0.0]  # sums to 1, but row 2 has a negative entry
    with pytest.raises(ValueError, match=r"row 2 \(state 1, action 0\) has probability -0\.5 "
                       r"for next state 1"):
        _build(dense)


def test_nan_transition_probability_is_rejected_naming_the_row() -> None:
    dense = _dense_chain()
    dense[0, 1] = [np.nan, 1.0, 0.0]
    with pytest.raises(ValueError, match=r"row 1 \(state 0, action 1\) has probability nan"):
        _build(dense)


def test_transition_matrix_of_wrong_shape_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"expected shape \(S \* A, S\) = \(9, 3\)"):
        TabularMDP(transitions=np.eye(3)[[0, 1, 2, 0, 1, 2]], num_actions=3,
                   initial_distribution=np.full(3, 1 / 3), features=np.eye(3), horizon=1)
    with pytest.raises(ValueError, match=r"dense \(S, A, S\) array"):
        TabularMDP.from_dense(np.ones((3, 2, 4)) / 4, initial_distribution=np.full(3, 1 / 3),
                              features=np.eye(3), horizon=1)


@pytest.mark.parametrize("features", [np.eye(2), np.ones(3), np.ones((4, 2))],
                         ids=["too-few-rows", "1-d", "too-many-rows"])
def test_features_of_the_wrong_shape_are_rejected(features: np.ndarray) -> None:
    with pytest.raises(ValueError, match=r"features: expected shape \(S, k\) = \(3, k\), "
                       rf"got \({features.shape[0]}"):
        _build(features=features)


def test_nonfinite_feature_is_rejected_naming_state_and_feature() -> None:
    features = np.eye(3)
    features[2, 1] = np.inf
    with pytest.raises(ValueError, match=r"got inf for state 2, feature 1"):
        _build(features=features)


def test_initial_distribution_not_summing_to_one_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"initial_distribution: expected probabilities "
                       r"summing to 1, got sum 0\.9"):
        _build(initial_distribution=np.array([0.5, 0.4, 0.0]))


def test_negative_initial_probability_is_rejected_naming_the_state() -> None:
    with pytest.raises(ValueError, match=r"got -0\.1 for state 1"):
        _build(initial_distribution=np.array([0.6, -0.1, 0.5]))


def test_initial_distribution_of_wrong_shape_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"initial_distribution: expected shape \(3,\)"):
        _build(initial_distribution=np.array([0.5, 0.5]))


def test_infinite_horizon_without_discount_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"horizon=None.*discount < 1, got discount=1\.0"):
        _build(horizon=None, discount=1.0)
    assert _build(horizon=None, discount=0.9).horizon is None


@pytest.mark.parametrize("discount", [0.0, -0.5, 1.5])
def test_discount_outside_unit_interval_is_rejected(discount: float) -> None:
    with pytest.raises(ValueError, match=r"discount: expected a value in \(0, 1\]"):
        _build(discount=discount)


@pytest.mark.parametrize("horizon", [0, -3, 2.5])
def test_horizon_must_be_a_positive_integer(horizon: object) -> None:
    with pytest.raises(ValueError, match="horizon: expected a positive integer"):
        _build(horizon=horizon)


def test_terminal_mask_must_be_boolean_of_length_s() -> None:
    with pytest.raises(ValueError, match=r"terminal: expected a boolean mask of shape \(3,\)"):
        _build(terminal=np.array([0, 0, 1]))
    with pytest.raises(ValueError, match=r"terminal: expected a boolean mask of shape \(3,\)"):
        _build(terminal=np.array([False, True]))


def test_reward_of_wrong_shape_or_nonfinite_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"reward: expected shape \(3,\)"):
        _build(reward=np.zeros(4))
    with pytest.raises(ValueError, match="reward: expected finite values"):
        _build(reward=np.array([0.0, np.nan, 1.0]))


def test_layout_must_cover_every_state() -> None:
    with pytest.raises(ValueError, match=r"layout: expected rows \* cols = S = 3"):
        _build(layout=(2, 2))
    assert _build(layout=(1, 3)).layout == (1, 3)


def test_number_of_actions_must_be_positive() -> None:
    with pytest.raises(ValueError, match="num_actions: expected a positive integer"):
        TabularMDP(transitions=np.eye(3), num_actions=0, initial_distribution=np.full(3, 1 / 3),
                   features=np.eye(3), horizon=1)


# ------------------------------------------------------------- layouts of the log-space passes
def _random_mdp(kind: str, seed: int = 0, num_states: int = 25, num_actions: int = 4
                ) -> TabularMDP:
    """'deterministic', 'slip' (epsilon-random actions), 'shared' (every action of a state
    over the same successors with its own probabilities), 'disjoint' (each action its own
    successors: the union is A times a row) or 'reset' ('shared' with one action of one
    state that reaches every state: padding to it would make the layout dense)."""
    rng = np.random.default_rng(seed)
    dense = np.zeros((num_states, num_actions, num_states))
    for s in range(num_states):
        neighbours = rng.choice(num_states, size=num_actions, replace=False)
        for a in range(num_actions):
            if kind == "deterministic":
                dense[s, a, neighbours[a]] = 1.0
            elif kind == "slip":
                dense[s, a, neighbours] += 0.3 / num_actions
                dense[s, a, neighbours[a]] += 0.7
            elif kind == "shared" or (kind == "reset" and (s, a) != (0, 0)):
                dense[s, a, neighbours[:3]] = rng.dirichlet(np.ones(3))
            elif kind == "reset":
                dense[s, a] = rng.dirichlet(np.ones(num_states))
            else:
                dense[s, a, rng.choice(num_states, size=3, replace=False)] = rng.dirichlet(
                    np.ones(3))
    return TabularMDP.from_dense(dense, features=np.eye(num_states),
                                 initial_distribution=np.full(num_states, 1 / num_states),
                                 horizon=5)


@pytest.mark.parametrize(("kind", "by", "slip"), [
    ("deterministic", "state", False), ("slip", "state", True), ("shared", "state", False),
    ("disjoint", "row", False), ("reset", "ragged", False)])
def test_successor_groups_rebuild_the_transition_matrix_exactly(kind: str, by: str,
                                                                slip: bool) -> None:
    mdp = _random_mdp(kind, num_states=60)
    groups = mdp.successor_groups
    assert groups.by == by and (groups.common is not None) == slip
    num_states, num_actions = mdp.num_states, mdp.num_actions
    padded = groups.states.size if groups.weights is None else groups.weights.size
    assert padded <= 2 * mdp.nnz  # never much larger than the sparse matrix
    if by == "ragged":
        assert groups.starts is not None and groups.weights is not None
        rows = np.repeat(np.arange(mdp.transitions.shape[0]),
                         np.diff(groups.starts, append=groups.states.size))
        rebuilt = np.zeros((mdp.transitions.shape[0], num_states))
        np.add.at(rebuilt, (rows, groups.states), groups.weights)
        np.testing.assert_array_equal(rebuilt, mdp.transitions.toarray())
        return
    width, num_groups = groups.states.shape
    rebuilt = np.zeros((mdp.transitions.shape[0], num_states))
    weights = (np.eye(width)[:, :, None].repeat(num_groups, axis=2) if groups.weights is None
               else groups.weights)
    if slip:  # the common part plus one deviation per row is the same matrix, exactly
        assert groups.common is not None and groups.deviation is not None
        assert groups.slot is not None
        again = np.repeat(groups.common[:, None, :], num_actions, axis=1)
        k, s = np.divmod(groups.slot, num_states)
        again[k, np.arange(num_actions)[:, None], s] += groups.deviation
        np.testing.assert_array_equal(again, weights)
    for k in range(width):
        for b in range(weights.shape[1]):
            rows = (np.arange(num_groups) * num_actions + b if by == "state"
                    else np.arange(num_groups))
            np.add.at(rebuilt, (rows, groups.states[k]), weights[k, b])
    np.testing.assert_allclose(rebuilt, mdp.transitions.toarray(), rtol=0, atol=1e-15)


@pytest.mark.parametrize("kind", ["deterministic", "slip", "shared", "disjoint", "reset"])
def test_passes_over_each_layout_equal_the_sparse_matrix(kind: str) -> None:
    from scipy.special import logsumexp

    from mimetic.tabular.planning import (
        expected_next_values_by_action,
        forward_visitation,
        log_expected_exp,
    )

    mdp = _random_mdp(kind, seed=3)
    rng = np.random.default_rng(5)
    num_states, num_actions = mdp.num_states, mdp.num_actions
    values = rng.normal(scale=400.0, size=num_states)  # spread far beyond one float64 shift
    dense = mdp.transitions.toarray().reshape(num_states, num_actions, num_states)
    np.testing.assert_allclose(expected_next_values_by_action(mdp, values),
                               (dense @ values).T, rtol=1e-12)
    shift, scaled = log_expected_exp(mdp.successor_groups, values)
    with np.errstate(divide="ignore"):
        expected = logsumexp(np.log(dense) + values, axis=2)  # (S, A)
        got = shift + np.log(scaled)
    got = got.reshape(num_states, num_actions) if mdp.successor_groups.by != "state" else got.T
    best = expected.max(axis=1, keepdims=True)
    kept = expected > best - 600.0  # rows far below their state's best may underflow to -inf
    np.testing.assert_allclose(got[kept], expected[kept], rtol=1e-12)
    assert np.all(got[~kept] <= best.repeat(num_actions, axis=1)[~kept] - 600.0)
    policy = rng.random((3, num_states, num_actions))  # the formula, even for rows not summing to 1
    start = rng.dirichlet(np.ones(num_states))
    expected_visits = [start]
    for t in range(2):
        expected_visits.append(np.einsum("s,sa,sat->t", expected_visits[-1], policy[t], dense))
    np.testing.assert_allclose(forward_visitation(mdp, policy, start, 3),
                               np.array(expected_visits), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("kind", ["deterministic", "slip", "shared", "disjoint", "reset"])
@pytest.mark.parametrize("temperature", [None, 1.0, 0.5])
def test_backups_over_each_layout_equal_a_dense_backward_induction(kind: str,
                                                                   temperature: float | None
                                                                   ) -> None:
    """Soft and hard finite-horizon backups (discount, terminal states, kept Q-values) on each
    layout -- the slip layout adds its common part after the maximum -- equal the textbook
    recursion on the dense model."""
    from scipy.special import logsumexp

    from mimetic.tabular.planning import forward_visitation, soft_value_iteration, value_iteration

    terminal = np.zeros(25, dtype=bool)
    terminal[[3, 17]] = True
    initial = np.where(terminal, 0.0, 1.0) / (~terminal).sum()
    mdp = _random_mdp(kind, seed=4).with_changes(terminal=terminal, discount=0.9, horizon=6,
                                                 initial_distribution=initial)
    rng = np.random.default_rng(8)
    rewards = rng.normal(scale=3.0, size=(6, mdp.num_states))
    dense = mdp.transitions.toarray().reshape(mdp.num_states, mdp.num_actions, mdp.num_states)
    values = np.zeros(mdp.num_states)
    q_expected, policy_expected = [], []
    for t in range(5, -1, -1):
        q = rewards[t][:, None] + 0.9 * dense @ values
        if temperature is None:
            policy = np.eye(mdp.num_actions)[q.argmax(axis=1)]
            values = q.max(axis=1)
        else:
            values = temperature * logsumexp(q / temperature, axis=1)
            policy = np.exp(q / temperature - values[:, None] / temperature)
        values[terminal] = rewards[t][terminal]
        q_expected.insert(0, q)
        policy_expected.insert(0, policy)
    plan = (value_iteration(mdp, rewards) if temperature is None
            else soft_value_iteration(mdp, rewards, temperature=temperature))
    np.testing.assert_allclose(plan.values[0], values, rtol=1e-12, atol=1e-12)
    assert plan.q_values is not None
    np.testing.assert_allclose(plan.q_values, np.array(q_expected), rtol=1e-12, atol=1e-12)
    live = ~terminal
    np.testing.assert_allclose(plan.policy[:, live], np.array(policy_expected)[:, live],
                               rtol=1e-10, atol=1e-14)
    start = rng.dirichlet(np.ones(mdp.num_states))
    expected_visits = [start]
    for t in range(5):
        flowing = expected_visits[-1] * live
        expected_visits.append(np.einsum("s,sa,sat->t", flowing, plan.policy[t], dense))
    np.testing.assert_allclose(forward_visitation(mdp, plan.policy, start, 6),
                               np.array(expected_visits), rtol=1e-12, atol=1e-15)
