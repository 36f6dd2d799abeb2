"""Planning kernels on hand-solvable chains, plus invariants on random and grid MDPs.

The chain (see conftest): states 0 - 1 - 2, action 0 = left, 1 = right, reward R = [0, 0, 1].
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from mimetic.core.types import Trajectory, TrajectorySet
from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import (
    check_policy,
    empirical_feature_expectations,
    feature_expectations,
    greedy_policy,
    policy_evaluation,
    policy_transition_matrix,
    policy_value,
    soft_value_iteration,
    state_visitation_frequencies,
    trajectory_states,
    value_iteration,
)

Chain = Callable[..., TabularMDP]
UNIFORM = np.full((3, 2), 0.5)
ALWAYS_RIGHT = np.array([[0.0, 1.0]] * 3)
R = np.array([0.0, 0.0, 1.0])


def _dense_policy_matrix(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    dense = mdp.transitions.toarray().reshape(mdp.num_states, mdp.num_actions, -1)
    matrix = np.einsum("sa,sat->st", policy, dense)
    matrix[mdp.terminal_mask] = 0.0
    return matrix


# ---------------------------------------------------------------- visitation frequencies
def test_visitation_frequencies_per_step_match_hand_computation(chain: Chain) -> None:
    # Uniform policy from state 0: D0 = [1, 0, 0]; D1 = [.5, .5, 0];
    # D2 = from 0 (.25 -> 0, .25 -> 1) + from 1 (.25 -> 0, .25 -> 2) = [.5, .25, .25].
    per_step, total = state_visitation_frequencies(chain(horizon=3), UNIFORM)
    np.testing.assert_allclose(per_step, [[1, 0, 0], [0.5, 0.5, 0], [0.5, 0.25, 0.25]])
    np.testing.assert_allclose(total, [2.0, 0.75, 0.25])


def test_discounted_visitation_weights_step_t_by_gamma_to_the_t(chain: Chain) -> None:
    per_step, total = state_visitation_frequencies(chain(horizon=3, discount=0.5), UNIFORM)
    np.testing.assert_allclose(total, [1 + 0.25 + 0.125, 0.25 + 0.0625, 0.0625])
    np.testing.assert_allclose(total, np.array([1, 0.5, 0.25]) @ per_step)


def test_visitation_frequencies_take_an_explicit_start_distribution(chain: Chain) -> None:
    _, total = state_visitation_frequencies(chain(horizon=2), UNIFORM,
                                            initial=np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(total, [0.0, 0.5, 1.5])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_visitation_frequencies_sum_to_horizon(random_mdp: Callable[..., TabularMDP],
                                               seed: int) -> None:
    mdp = random_mdp(seed, horizon=7)
    rng = np.random.default_rng(seed)
    policy = rng.dirichlet(np.ones(mdp.num_actions), size=(7, mdp.num_states))
    per_step, total = state_visitation_frequencies(mdp, policy)
    np.testing.assert_allclose(per_step.sum(axis=1), 1.0, atol=1e-12)
    assert total.sum() == pytest.approx(7.0, abs=1e-12)


def test_visitation_frequencies_on_stochastic_grid_sum_to_horizon() -> None:
    mdp = gridworld(size=6, macrocells=3, slip=0.3, horizon=9)
    policy = soft_value_iteration(mdp, mdp.reward).policy
    _, total = state_visitation_frequencies(mdp, policy)
    assert total.sum() == pytest.approx(9.0, abs=1e-10)


def test_terminal_state_is_counted_once_on_entry_and_its_mass_leaves(chain: Chain) -> None:
    # State 2 terminal, uniform policy from 0, T = 4: D0..D2 as in the first test, then
    # D3 = from 0 (.25 -> 0, .25 -> 1) + from 1 (.125 -> 0, .125 -> 2), nothing from 2.
    mdp = chain(terminal=(2,), horizon=4)
    per_step, total = state_visitation_frequencies(mdp, UNIFORM)
    np.testing.assert_allclose(per_step[3], [0.375, 0.25, 0.125])
    np.testing.assert_allclose(total, [2.375, 1.0, 0.375])
    assert total.sum() == pytest.approx(3.75)  # < T: mass that ended the episode is gone
    # Reward 1 collected once per entry into the terminal state: value = D_total[2].
    assert policy_value(mdp, R, UNIFORM) == pytest.approx(0.375)


# ------------------------------------------------------------------------ value iteration
@pytest.mark.parametrize(("discount", "expected"), [(1.0, [1.0, 2.0, 3.0]),
                                                    (0.5, [0.25, 0.75, 1.75])])
def test_value_iteration_on_chain_matches_hand_values(chain: Chain, discount: float,
                                                      expected: list[float]) -> None:
    # Best plan from every state: go right and stay at 2 (three decisions, T = 3).
    plan = value_iteration(chain(horizon=3, discount=discount), R)
    np.testing.assert_allclose(plan.values[0], expected)
    np.testing.assert_array_equal(plan.values[3], 0.0)
    assert plan.values.shape == (4, 3) and plan.policy.shape == (3, 3, 2)
    np.testing.assert_array_equal(plan.policy[0], ALWAYS_RIGHT)
    assert plan.q_values[0, 1, 1] == pytest.approx(expected[1])
    # Left from 1 reaches 2 only at t = T (no reward); left from 2 costs one step there.
    assert plan.q_values[0, 1, 0] == pytest.approx(0.0)
    assert plan.q_values[0, 2, 0] == pytest.approx(1.0 + discount**2)


def test_terminal_reward_is_collected_once_and_only_before_the_horizon(chain: Chain) -> None:
    # With 2 terminal, staying there earns nothing more: V0 = [1, 1, 1] for T = 3.
    np.testing.assert_allclose(value_iteration(chain(terminal=(2,), horizon=3), R).values[0],
                               [1.0, 1.0, 1.0])
    # For T = 2, state 0 reaches 2 only at t = T, when no reward is collected any more.
    np.testing.assert_allclose(value_iteration(chain(terminal=(2,), horizon=2), R).values[0],
                               [0.0, 1.0, 1.0])


def test_value_iteration_accepts_a_time_dependent_reward(chain: Chain) -> None:
    mdp = chain(horizon=3)
    rewards = np.zeros((3, 3))
    rewards[2] = R  # only the last decision step pays: be in state 2 at t = 2
    np.testing.assert_allclose(value_iteration(mdp, rewards).values[0], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(value_iteration(mdp, np.tile(R, (3, 1))).values,
                               value_iteration(mdp, R).values)
    with pytest.raises(ValueError, match=r"reward: expected shape \(S,\) = \(3,\) or \(T, S\)"):
        value_iteration(mdp, np.zeros((2, 3)))


@pytest.mark.parametrize("terminal", [None, (2,)])
def test_infinite_horizon_value_iteration_is_within_tolerance_of_closed_form(
        chain: Chain, terminal: tuple[int, ...] | None) -> None:
    gamma = 0.9
    mdp = chain(horizon=None, discount=gamma, terminal=terminal)
    plan = value_iteration(mdp, R, tolerance=1e-9)
    # Go right forever: V(2) = 1 / (1 - gamma) without a terminal state, 1 with one.
    v2 = 1.0 if terminal else 1.0 / (1.0 - gamma)
    np.testing.assert_allclose(plan.values, [gamma**2 * v2, gamma * v2, v2], atol=1e-9)
    np.testing.assert_array_equal(plan.policy[:2], ALWAYS_RIGHT[:2])
    assert plan.values.shape == (3,) and plan.policy.shape == (3, 2)


def test_value_iteration_that_cannot_converge_raises(chain: Chain) -> None:
    with pytest.raises(RuntimeError, match="did not converge in 3 iterations"):
        value_iteration(chain(horizon=None, discount=0.99), R, max_iterations=3)


@pytest.mark.parametrize("horizon", [
    pytest.param(3, id="finite"),
    pytest.param(None, id="infinite")])
def test_value_iteration_rejects_nonfinite_rewards(chain: Chain, horizon: int | None) -> None:
    with pytest.raises(ValueError, match="reward: expected finite values"):
        value_iteration(chain(horizon=horizon, discount=0.9), np.array([0.0, np.nan, 1.0]))


def test_greedy_policy_breaks_ties_towards_the_lowest_action() -> None:
    np.testing.assert_array_equal(greedy_policy(np.array([[1.0, 1.0, 0.0], [0.0, 2.0, 2.0]])),
                                  [[1, 0, 0], [0, 1, 0]])


# ------------------------------------------------------------------- soft value iteration
def test_soft_value_iteration_on_chain_matches_hand_log_sum_exp(chain: Chain) -> None:
    # T = 2, tau = 1: V1(s) = R(s) + log 2; Q0(s, a) = R(s) + V1(next(s, a)).
    plan = soft_value_iteration(chain(horizon=2), R)
    log2 = np.log(2.0)
    np.testing.assert_allclose(plan.values[1], R + log2)
    np.testing.assert_allclose(plan.values[0], [2 * log2,                      # 0 -> 0 or 1
                                                log2 + np.log1p(np.e),         # 1 -> 0 or 2
                                                1 + log2 + np.log1p(np.e)])    # 2 -> 1 or 2
    np.testing.assert_allclose(plan.policy[0, 1], [1 / (1 + np.e), np.e / (1 + np.e)])
    np.testing.assert_allclose(plan.policy[1], UNIFORM)  # last step: all actions equal


def test_soft_value_iteration_temperature_scales_the_log_sum_exp(chain: Chain) -> None:
    tau = 0.5
    plan = soft_value_iteration(chain(horizon=1), R, temperature=tau)
    np.testing.assert_allclose(plan.values[0], R + tau * np.log(2.0))


def test_soft_values_approach_hard_values_as_temperature_vanishes(random_mdp: Callable[
        ..., TabularMDP]) -> None:
    mdp = random_mdp(3, horizon=5)
    hard = value_iteration(mdp, mdp.reward).values[0]
    for tau in (1.0, 0.1, 0.01):
        soft = soft_value_iteration(mdp, mdp.reward, temperature=tau).values[0]
        # 0 <= V_soft - V_hard <= tau * T * log A (each log-sum-exp adds at most tau log A)
        assert np.all(soft >= hard - 1e-12)
        assert np.all(soft - hard <= tau * 5 * np.log(mdp.num_actions) + 1e-12)


def test_soft_value_iteration_rejects_non_positive_temperature(chain: Chain) -> None:
    with pytest.raises(ValueError, match="temperature: expected > 0, got 0"):
        soft_value_iteration(chain(), R, temperature=0.0)


@pytest.mark.parametrize("horizon", [6, None], ids=["finite", "infinite"])
def test_plan_policies_have_rows_summing_to_one(horizon: int | None) -> None:
    mdp = gridworld(size=5, macrocells=5, slip=0.3, horizon=horizon, discount=0.9)
    for plan in (value_iteration(mdp, mdp.reward), soft_value_iteration(mdp, mdp.reward)):
        assert np.all(plan.policy >= 0)
        np.testing.assert_allclose(plan.policy.sum(axis=-1), 1.0, atol=1e-12)


# ------------------------------------------------------------------------ policy evaluation
def test_policy_evaluation_of_uniform_policy_matches_hand_values(chain: Chain) -> None:
    # T = 2: V1 = R; V0(s) = R(s) + mean_a R(next(s, a)).
    values = policy_evaluation(chain(horizon=2), R, UNIFORM)
    np.testing.assert_allclose(values, [[0.0, 0.5, 1.5], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])


def test_policy_evaluation_with_terminal_state_matches_hand_values(chain: Chain) -> None:
    # Terminal 2 is worth R(2) = 1 at every step; V3 = R, V2 = [0, .5, 1], V1 = [.25, .5, 1].
    values = policy_evaluation(chain(terminal=(2,), horizon=4), R, UNIFORM)
    np.testing.assert_allclose(values[:4], [[0.375, 0.625, 1.0], [0.25, 0.5, 1.0],
                                            [0.0, 0.5, 1.0], [0.0, 0.0, 1.0]])


def test_policy_evaluation_of_optimal_policy_equals_optimal_values(random_mdp: Callable[
        ..., TabularMDP]) -> None:
    mdp = random_mdp(4, horizon=6, discount=0.8)
    plan = value_iteration(mdp, mdp.reward)
    np.testing.assert_allclose(policy_evaluation(mdp, mdp.reward, plan.policy), plan.values,
                               atol=1e-12)


@pytest.mark.parametrize("terminal", [None, (2,)])
def test_infinite_horizon_policy_evaluation_matches_closed_form(
        chain: Chain, terminal: tuple[int, ...] | None) -> None:
    gamma = 0.9
    mdp = chain(horizon=None, discount=gamma, terminal=terminal)
    v2 = 1.0 if terminal else 1.0 / (1.0 - gamma)
    np.testing.assert_allclose(policy_evaluation(mdp, R, ALWAYS_RIGHT),
                               [gamma**2 * v2, gamma * v2, v2], atol=1e-12)


def test_infinite_horizon_policy_evaluation_solves_the_bellman_system(random_mdp: Callable[
        ..., TabularMDP]) -> None:
    terminal = np.zeros(6, dtype=bool)
    terminal[[1, 4]] = True
    mdp = random_mdp(5, horizon=None, discount=0.95, terminal=terminal)
    policy = np.random.default_rng(5).dirichlet(np.ones(3), size=6)
    expected = np.linalg.solve(np.eye(6) - 0.95 * _dense_policy_matrix(mdp, policy),
                               mdp.reward)
    np.testing.assert_allclose(policy_evaluation(mdp, mdp.reward, policy), expected, atol=1e-10)
    np.testing.assert_allclose(policy_transition_matrix(mdp, policy).toarray(),
                               _dense_policy_matrix(mdp, policy), atol=1e-15)


@pytest.mark.parametrize("terminal", [None, (2,)])
def test_infinite_horizon_discounted_visitation_matches_closed_form(
        chain: Chain, terminal: tuple[int, ...] | None) -> None:
    # Always right from 0: s_0 = 0, s_1 = 1, then 2 forever (or once, if terminal).
    gamma = 0.9
    per_step, total = state_visitation_frequencies(
        chain(horizon=None, discount=gamma, terminal=terminal), ALWAYS_RIGHT)
    assert per_step is None
    d2 = gamma**2 if terminal else gamma**2 / (1.0 - gamma)
    np.testing.assert_allclose(total, [1.0, gamma, d2], atol=1e-12)


def test_infinite_horizon_visitation_solves_the_flow_system_and_sums_to_effective_horizon(
        random_mdp: Callable[..., TabularMDP]) -> None:
    mdp = random_mdp(6, horizon=None, discount=0.9)
    policy = np.random.default_rng(6).dirichlet(np.ones(3), size=6)
    _, total = state_visitation_frequencies(mdp, policy)
    expected = np.linalg.solve(np.eye(6) - 0.9 * _dense_policy_matrix(mdp, policy).T,
                               mdp.initial_distribution)
    np.testing.assert_allclose(total, expected, atol=1e-10)
    assert total.sum() == pytest.approx(1.0 / (1.0 - 0.9))


@pytest.mark.parametrize(("horizon", "discount"), [(6, 1.0), (6, 0.7), (None, 0.85)])
def test_policy_value_equals_visitation_weighted_reward(random_mdp: Callable[..., TabularMDP],
                                                        horizon: int | None,
                                                        discount: float) -> None:
    # E_p0[V(s0)] = sum_s D_s R(s): the backward and forward passes agree, terminals included.
    terminal = np.zeros(6, dtype=bool)
    terminal[2] = True
    mdp = random_mdp(7, horizon=horizon, discount=discount, terminal=terminal)
    policy = np.random.default_rng(7).dirichlet(np.ones(3), size=6)
    _, total = state_visitation_frequencies(mdp, policy)
    assert policy_value(mdp, mdp.reward, policy) == pytest.approx(total @ mdp.reward, abs=1e-10)
    np.testing.assert_allclose(feature_expectations(mdp, policy), total @ mdp.features,
                               atol=1e-12)


def test_stationary_policy_on_infinite_horizon_is_required(chain: Chain) -> None:
    with pytest.raises(ValueError, match=r"stationary \(S, A\) policy"):
        policy_evaluation(chain(horizon=None, discount=0.9), R, np.full((3, 3, 2), 0.5))


# ------------------------------------------------------------------------------- checks
def test_check_policy_rejects_rows_that_do_not_sum_to_one_naming_the_row(chain: Chain) -> None:
    policy = np.full((3, 3, 2), 0.5)
    policy[1, 2] = [0.5, 0.6]
    with pytest.raises(ValueError,
                       match=r"policy: row \(1, 2\) is not a probability distribution "
                             r"\(sum 1\.1\)"):
        check_policy(chain(), policy)


def test_check_policy_rejects_wrong_shapes_and_negative_entries(chain: Chain) -> None:
    with pytest.raises(ValueError, match=r"expected shape \(S, A\) = \(3, 2\)"):
        check_policy(chain(), np.full((3, 3), 1 / 3))
    with pytest.raises(ValueError, match="expected 3 time steps, got 2"):
        check_policy(chain(), np.full((2, 3, 2), 0.5), horizon=3)
    with pytest.raises(ValueError, match="non-negative"):
        check_policy(chain(), np.array([[1.5, -0.5]] * 3))


# ------------------------------------------------------------- demonstrations' features
def test_empirical_features_count_a_terminal_state_once_and_not_the_state_at_the_horizon(
        chain: Chain) -> None:
    mdp = chain(terminal=(2,), horizon=4, discount=0.5)
    ended = Trajectory(observations=np.array([0, 1, 2]), actions=np.array([1, 1]),
                       terminated=True)
    np.testing.assert_allclose(empirical_feature_expectations(mdp, TrajectorySet((ended,))),
                               [1.0, 0.5, 0.25])
    full = chain(horizon=3, discount=0.5)
    cut = Trajectory(observations=np.array([0, 1, 1, 2]), actions=np.array([1, 0, 1]))
    np.testing.assert_allclose(empirical_feature_expectations(full, TrajectorySet((cut,))),
                               [1.0, 0.75, 0.0])
    stay = Trajectory(observations=np.array([2, 2, 2, 2]), actions=np.array([1, 1, 1]))
    np.testing.assert_allclose(empirical_feature_expectations(full, TrajectorySet((cut, stay))),
                               [0.5, 0.375, 0.875])


def test_trajectory_states_rejects_out_of_range_states_naming_trajectory_and_step(
        chain: Chain) -> None:
    good = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, 1, 1]))
    bad = Trajectory(observations=np.array([0, 1, 5, 2]), actions=np.array([1, 1, 1]))
    with pytest.raises(ValueError, match=r"trajectory 1, step 2: state 5 is out of range "
                       r"\[0, 3\)"):
        trajectory_states(chain(), TrajectorySet((good, bad)))


def test_trajectory_states_rejects_out_of_range_actions_naming_trajectory_and_step(
        chain: Chain) -> None:
    bad = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, -1, 1]))
    with pytest.raises(ValueError, match=r"trajectory 0, step 1: action -1 is out of range "
                       r"\[0, 2\)"):
        trajectory_states(chain(), TrajectorySet((bad,)))


def test_trajectory_states_rejects_trajectories_longer_than_the_horizon(chain: Chain) -> None:
    long = Trajectory(observations=np.zeros(5, dtype=np.int64), actions=np.zeros(4, np.int64))
    with pytest.raises(ValueError, match="trajectory 0: 4 actions exceed the horizon T = 3"):
        trajectory_states(chain(horizon=3), TrajectorySet((long,)))


def test_trajectory_states_rejects_non_integer_observations(chain: Chain) -> None:
    floats = Trajectory(observations=np.array([0.0, 1.0]), actions=np.array([1]))
    with pytest.raises(ValueError, match="trajectory 0: expected integer state indices"):
        trajectory_states(chain(), TrajectorySet((floats,)))


def test_trajectory_that_continues_past_a_terminal_state_is_rejected(chain: Chain) -> None:
    mdp = chain(terminal=(2,), horizon=4)
    demo = Trajectory(observations=np.array([0, 1, 2, 2, 2]), actions=np.array([1, 1, 1, 1]))
    with pytest.raises(ValueError, match="trajectory 0, step 2: terminal state 2 is not the last"):
        trajectory_states(mdp, TrajectorySet((demo,)))


def test_visitation_rejects_an_initial_distribution_that_is_not_one(chain: Chain) -> None:
    uniform = np.full((3, 2), 0.5)
    with pytest.raises(ValueError, match=r"initial: row .* is not a probability distribution"):
        state_visitation_frequencies(chain(), uniform, initial=np.array([0.5, 0.6, -0.1]))
    with pytest.raises(ValueError, match=r"initial: expected shape \(3,\)"):
        state_visitation_frequencies(chain(), uniform, initial=np.array([0.5, 0.5]))
