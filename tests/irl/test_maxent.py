"""MaxEnt IRL (Ziebart 2008, trajectory variant) and maximum causal entropy IRL (Ziebart 2010).

Kernels against hand computations and brute-force enumeration, gradients against central
finite differences of the reported log-likelihood, the zero of the expected gradient at the
demonstrator's reward, and seconds-long learning runs on an 8 x 8 gridworld.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable
from fractions import Fraction
from math import lcm

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.special import logsumexp

from mimetic.core.types import Trajectory, TrajectorySet
from mimetic.irl.maxent import (
    MaxEntConfig,
    backward_pass,
    demonstration_statistics,
    log_partition,
    maxent_irl,
    maxent_reward_step,
    maxent_step,
)
from mimetic.irl.metrics import expected_value_difference
from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import (
    discounted_time_rewards,
    feature_expectations,
    soft_value_iteration,
)
from mimetic.tabular.sampling import DemonstratorConfig, demonstrations, sample_trajectories

Chain = Callable[..., TabularMDP]
Grid = Callable[..., TabularMDP]
R = np.array([0.0, 0.0, 1.0])
LOG2 = np.log(2.0)


def _numeric_gradient(mdp: TabularMDP, theta: np.ndarray, statistics: object, variant: str,
                      l2: float = 0.0, step: float = 1e-5) -> np.ndarray:
    """Central finite differences of ``maxent_step(...).objective``."""
    gradient = np.zeros_like(theta)
    for j in range(theta.size):
        shift = np.zeros_like(theta)
        shift[j] = step
        up = maxent_step(mdp, theta + shift, statistics, variant, l2).objective  # type: ignore[arg-type]
        down = maxent_step(mdp, theta - shift, statistics, variant, l2).objective  # type: ignore[arg-type]
        gradient[j] = (up - down) / (2 * step)
    return gradient


def _soft_demonstrations(mdp: TabularMDP, theta: np.ndarray, count: int,
                         seed: int) -> TrajectorySet:
    """Demonstrations of the soft-optimal (MaxEnt) policy at ``theta`` (discount 1), started
    uniformly in the non-terminal states."""
    policy = soft_value_iteration(mdp, mdp.features @ theta).policy
    start = (~mdp.terminal_mask) / np.sum(~mdp.terminal_mask)
    return sample_trajectories(mdp, policy, count, np.random.default_rng(seed), initial=start)


def _balanced_demonstrations(mdp: TabularMDP, starts: list[int],
                             actions: np.ndarray) -> TrajectorySet:
    """Every outcome path of the action rule ``actions[t, s]`` from each start, repeated in
    proportion to its probability: the demonstrations' next-state frequencies then equal
    ``P(s'|s, a)`` exactly (the probabilities must be dyadic)."""
    dense = mdp.transitions.toarray()
    paths: list[tuple[list[int], list[int], Fraction]] = []

    def extend(states: list[int], taken: list[int], weight: Fraction) -> None:
        t, state = len(taken), states[-1]
        if t == mdp.horizon or mdp.terminal_mask[state]:
            paths.append((states, taken, weight))
            return
        action = int(actions[t, state])
        row = dense[state * mdp.num_actions + action]
        for successor in np.flatnonzero(row):
            extend([*states, int(successor)], [*taken, action],
                   weight * Fraction(row[successor]))

    for start in starts:
        extend([start], [], Fraction(1))
    scale = lcm(*(weight.denominator for *_, weight in paths))
    assert scale <= 4096
    trajectories = []
    for states, taken, weight in paths:
        trajectory = Trajectory(observations=np.array(states), actions=np.array(taken, np.int64),
                                terminated=bool(mdp.terminal_mask[states[-1]]))
        trajectories.extend([trajectory] * int(weight * scale))
    return TrajectorySet(tuple(trajectories))


def _reference_backward_pass(mdp: TabularMDP, reward: np.ndarray) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """Dense log-space backward pass with scipy's logsumexp: ``(log_z_state, policy)``."""
    dense = mdp.transitions.toarray().reshape(mdp.num_states, mdp.num_actions, mdp.num_states)
    horizon = mdp.horizon
    assert horizon is not None
    log_z_state = np.zeros((horizon + 1, mdp.num_states))
    policy = np.zeros((horizon, mdp.num_states, mdp.num_actions))
    for t in range(horizon - 1, -1, -1):
        r = mdp.discount**t * reward
        log_z_action = np.array([[r[s] + logsumexp(log_z_state[t + 1], b=dense[s, a])
                                  for a in range(mdp.num_actions)]
                                 for s in range(mdp.num_states)])
        log_z_state[t] = logsumexp(log_z_action, axis=1)
        policy[t] = np.exp(log_z_action - log_z_state[t][:, None])
        log_z_state[t][mdp.terminal_mask] = r[mdp.terminal_mask]
    return log_z_state, policy


# ------------------------------------------------------------------- backward pass by hand
def test_backward_pass_matches_hand_partition_functions_on_deterministic_chain(
        chain: Chain) -> None:
    # T = 2: Z_s[2] = 1; Z_a[1](s, a) = e^{R(s)}; Z_a[0](s, a) = e^{R(s)} Z_s[1](next(s, a)).
    passes = backward_pass(chain(horizon=2), R)
    np.testing.assert_allclose(passes.log_z_state[2], 0.0)
    np.testing.assert_allclose(passes.log_z_state[1], R + LOG2)
    np.testing.assert_allclose(passes.log_z_action[1], np.tile(R[:, None], (1, 2)), atol=1e-12)
    np.testing.assert_allclose(passes.log_z_action[0], [[LOG2, LOG2],
                                                        [LOG2, 1 + LOG2],
                                                        [1 + LOG2, 2 + LOG2]], atol=1e-12)
    np.testing.assert_allclose(passes.log_z_state[0], [2 * LOG2, LOG2 + np.log1p(np.e),
                                                       1 + LOG2 + np.log1p(np.e)])


def test_backward_pass_averages_successor_partition_functions_under_slip(chain: Chain) -> None:
    # Slip 0.2, T = 2: Z_a[0](1, right) = e^0 (0.8 Z_s[1](2) + 0.2 Z_s[1](0)) = 1.6 e + 0.4.
    passes = backward_pass(chain(slip=0.2, horizon=2), R)
    assert passes.log_z_action[0, 1, 1] == pytest.approx(np.log(1.6 * np.e + 0.4))
    assert passes.log_z_action[0, 1, 0] == pytest.approx(np.log(0.4 * np.e + 1.6))
    assert passes.log_z_state[0, 1] == pytest.approx(np.log(2 * np.e + 2))


def test_terminal_states_stop_the_path_with_the_discounted_reward(chain: Chain) -> None:
    # Terminal 2, gamma = 0.5, T = 3: Z_s[t](2) = e^{0.5^t}; Z_s[2](1) = 2 (two actions, R = 0);
    # Z_s[1](1) = Z_s[2](0) + Z_s[2](2) = 2 + e^{0.25}.
    mdp = chain(terminal=(2,), horizon=3, discount=0.5)
    passes = backward_pass(mdp, R)
    np.testing.assert_allclose(passes.log_z_state[:3, 2], [1.0, 0.5, 0.25])
    np.testing.assert_allclose(passes.log_z_state[2, :2], [LOG2, LOG2])
    assert passes.log_z_state[1, 1] == pytest.approx(np.log(2 + np.exp(0.25)))
    np.testing.assert_allclose(discounted_time_rewards(mdp, R), [R, 0.5 * R, 0.25 * R])


def test_local_action_probabilities_are_ratios_of_partition_functions(chain: Chain) -> None:
    mdp = chain(terminal=(2,), horizon=3, discount=0.5)
    passes = backward_pass(mdp, R)
    policy = passes.policy  # step 3 of Ziebart et al. 2008's Algorithm 1
    # at t = 1 in state 1: Z_a(left) = Z_s[2](0) = 2, Z_a(right) = Z_s[2](2) = e^{0.25}
    right = np.exp(0.25) / (2 + np.exp(0.25))
    np.testing.assert_allclose(policy[1, 1], [1 - right, right])
    np.testing.assert_allclose(policy.sum(axis=2), 1.0, atol=1e-12)
    np.testing.assert_allclose(policy[:, 2], 0.5)  # uniform where no action is taken
    np.testing.assert_allclose(policy[:, :2], np.exp(passes.log_z_action[:, :2]
                                                     - passes.log_z_state[:-1, :2, None]))


def test_maxent_needs_a_finite_horizon(chain: Chain) -> None:
    with pytest.raises(ValueError, match="MaxEnt IRL needs a finite horizon"):
        backward_pass(chain(horizon=None, discount=0.9), R)


# -------------------------------------------------------------- log-space numerical range
@pytest.mark.parametrize(("slip", "terminal"), [(0.0, ()), (0.3, ()), (0.3, (5, 10))])
def test_backward_pass_with_huge_rewards_matches_dense_reference(small_grid: Grid, slip: float,
                                                                 terminal: tuple[int, ...]
                                                                 ) -> None:
    mdp = small_grid(slip=slip, horizon=6, discount=0.9, terminal=terminal)
    reward = np.random.default_rng(21).normal(scale=500.0, size=mdp.num_states)
    assert np.ptp(reward) > 1000.0
    expected_log_z, expected_policy = _reference_backward_pass(mdp, reward)
    passes = backward_pass(mdp, reward)
    assert np.all(np.isfinite(passes.log_z_state))
    np.testing.assert_allclose(passes.log_z_state, expected_log_z, rtol=1e-12, atol=1e-9)
    live = ~mdp.terminal_mask
    np.testing.assert_allclose(passes.policy[:, live], expected_policy[:, live], atol=1e-12)


# ---------------------------------------------------------------- brute-force enumeration
def test_trajectory_model_matches_enumeration_of_all_paths_on_deterministic_mdp() -> None:
    # P(zeta | s0) ~ exp(theta^T f_zeta), paths stop at the terminal state or after T actions.
    rng = np.random.default_rng(22)
    num_states, num_actions, horizon, gamma = 4, 2, 4, 0.9
    successors = rng.integers(0, num_states, size=(num_states, num_actions))
    dense = np.zeros((num_states, num_actions, num_states))
    dense[np.arange(num_states)[:, None], np.arange(num_actions), successors] = 1.0
    terminal = np.array([False, False, False, True])
    features = rng.normal(size=(num_states, 2))
    mdp = TabularMDP.from_dense(dense, initial_distribution=np.array([1, 1, 1, 0]) / 3,
                                features=features, terminal=terminal, horizon=horizon,
                                discount=gamma)
    theta = np.array([0.8, -0.5])

    def paths(start: int) -> list[tuple[list[int], list[int]]]:
        found = []
        for plan in itertools.product(range(num_actions), repeat=horizon):
            states, taken = [start], []
            for action in plan:
                if terminal[states[-1]]:
                    break
                taken.append(action)
                states.append(int(successors[states[-1], action]))
            found.append((states, taken))
        unique = {(tuple(s), tuple(a)) for s, a in found}  # actions after the end collapse
        return [(list(s), list(a)) for s, a in sorted(unique)]

    def counts(states: list[int], taken: list[int]) -> np.ndarray:
        counted = states if terminal[states[-1]] and len(taken) < horizon else states[:-1]
        return (gamma ** np.arange(len(counted))) @ features[counted]

    passes = backward_pass(mdp, features @ theta)
    for start in range(num_states):
        found = paths(start)
        f = np.array([counts(s, a) for s, a in found])
        log_weights = f @ theta
        log_z = logsumexp(log_weights)
        assert passes.log_z_state[0, start] == pytest.approx(log_z, abs=1e-12)
        assert log_partition(passes, np.array([start]))[0] == pytest.approx(log_z, abs=1e-12)
        probabilities = np.exp(log_weights - log_z)
        if terminal[start]:
            continue
        # expected features from the forward pass started in `start`
        states0, taken0 = found[0]
        demo = Trajectory(observations=np.array(states0), actions=np.array(taken0, np.int64),
                          terminated=bool(terminal[states0[-1]]))
        statistics = demonstration_statistics(mdp, TrajectorySet((demo,)))
        step = maxent_step(mdp, theta, statistics, "trajectory")
        np.testing.assert_allclose(statistics.expert_features - step.gradient,
                                   probabilities @ f, atol=1e-12)
        # and the log-likelihood of that demonstration is theta^T f_zeta - log Z(s0)
        assert step.log_likelihood == pytest.approx(log_weights[0] - log_z, abs=1e-12)


# ---------------------------------------------------------------- gradient exactness
@pytest.mark.parametrize(("discount", "terminal", "l2"), [
    (1.0, (), 0.0), (0.8, (), 0.0), (0.8, (5,), 0.0), (1.0, (0, 10), 0.3)],
    ids=["plain", "discounted", "discounted-terminal", "terminal-l2"])
def test_trajectory_gradient_matches_finite_differences_of_the_objective_on_deterministic_mdp(
        small_grid: Grid, discount: float, terminal: tuple[int, ...], l2: float) -> None:
    mdp = small_grid(slip=0.0, horizon=5, discount=discount, terminal=terminal)
    demos = _soft_demonstrations(mdp, np.array([0.0, 1.0, -1.0, 2.0]), 40, seed=23)
    assert not terminal or any(t.terminated for t in demos)
    statistics = demonstration_statistics(mdp, demos)
    theta = np.array([0.3, -0.7, 0.5, 0.1])
    analytic = maxent_step(mdp, theta, statistics, "trajectory", l2).gradient
    np.testing.assert_allclose(analytic, _numeric_gradient(mdp, theta, statistics, "trajectory",
                                                           l2), atol=1e-7)


@pytest.mark.parametrize(("discount", "terminal"), [(1.0, None), (0.8, None), (0.8, (2,))],
                         ids=["plain", "discounted", "discounted-terminal"])
def test_causal_gradient_matches_finite_differences_of_the_objective_on_stochastic_mdp(
        chain: Chain, discount: float, terminal: tuple[int, ...] | None) -> None:
    # Demonstrations whose next-state frequencies equal P, so the causal log-likelihood's
    # gradient has no sampling term: sum_t (E_P[mu_{t+1}(s')] - mu_{t+1}(s_{t+1})) = 0.
    features = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, -1.0]])
    mdp = chain(slip=0.25, horizon=3, discount=discount, terminal=terminal, features=features,
                start=np.array([0.5, 0.5, 0.0]))
    assert not mdp.is_deterministic
    rule = np.random.default_rng(24).integers(0, 2, size=(3, 3))
    demos = _balanced_demonstrations(mdp, [0, 1, 0], rule)
    statistics = demonstration_statistics(mdp, demos)
    theta = np.array([0.7, -0.4])
    analytic = maxent_step(mdp, theta, statistics, "causal").gradient
    np.testing.assert_allclose(analytic, _numeric_gradient(mdp, theta, statistics, "causal"),
                               atol=1e-7)


def test_causal_gradient_matches_finite_differences_of_the_objective_for_sampled_demos(
        small_grid: Grid) -> None:
    mdp = small_grid(slip=0.3, horizon=5)
    demos = _soft_demonstrations(mdp, np.array([0.0, 1.0, -1.0, 2.0]), 50, seed=25)
    statistics = demonstration_statistics(mdp, demos)
    theta = np.array([0.3, -0.7, 0.5, 0.1])
    analytic = maxent_step(mdp, theta, statistics, "causal").gradient
    np.testing.assert_allclose(analytic, _numeric_gradient(mdp, theta, statistics, "causal"),
                               atol=1e-7)


# ------------------------------------------------------------------ the reward-model seam
@pytest.mark.parametrize(("discount", "terminal"), [(1.0, ()), (0.8, (5,))],
                         ids=["plain", "discounted-terminal"])
def test_expert_visitation_maps_to_the_expert_features(small_grid: Grid, discount: float,
                                                       terminal: tuple[int, ...]) -> None:
    mdp = small_grid(slip=0.3, horizon=5, discount=discount, terminal=terminal)
    demos = _soft_demonstrations(mdp, np.array([0.0, 1.0, -1.0, 2.0]), 40, seed=31)
    statistics = demonstration_statistics(mdp, demos)
    assert statistics.expert_visitation.shape == (mdp.num_states,)
    np.testing.assert_allclose(mdp.features.T @ statistics.expert_visitation,
                               statistics.expert_features, atol=1e-12)


def test_expert_visitation_counts_discounted_visits_per_demonstration(chain: Chain) -> None:
    mdp = chain(horizon=3, discount=0.5)
    demos = TrajectorySet((Trajectory(observations=np.array([0, 1, 2, 2]),
                                      actions=np.array([1, 1, 1])),
                           Trajectory(observations=np.array([0, 0, 1, 2]),
                                      actions=np.array([0, 1, 1]))))
    # visits (t: state) 0:0 1:1 2:2 and 0:0 1:0 2:1; weights 1, 0.5, 0.25; mean over 2
    np.testing.assert_allclose(demonstration_statistics(mdp, demos).expert_visitation,
                               [(1 + 1 + 0.5) / 2, (0.5 + 0.25) / 2, 0.25 / 2])


@pytest.mark.parametrize("variant", ["trajectory", "causal"])
@pytest.mark.parametrize("l2", [0.0, 0.3])
def test_linear_gradient_is_the_features_times_the_reward_gradient(
        small_grid: Grid, variant: str, l2: float) -> None:
    mdp = small_grid(slip=0.3, horizon=5, discount=0.9, terminal=(6,))
    statistics = demonstration_statistics(
        mdp, _soft_demonstrations(mdp, np.array([0.0, 1.0, -1.0, 2.0]), 40, seed=32))
    theta = np.array([0.3, -0.7, 0.5, 0.1])
    linear = maxent_step(mdp, theta, statistics, variant, l2)  # type: ignore[arg-type]
    step = maxent_reward_step(mdp, mdp.features @ theta, statistics, variant)  # type: ignore[arg-type]
    np.testing.assert_allclose(linear.gradient,
                               mdp.features.T @ step.reward_gradient - l2 * theta, atol=1e-12)
    assert linear.objective == pytest.approx(step.objective - 0.5 * l2 * theta @ theta,
                                             abs=1e-10)
    assert linear.log_likelihood == step.log_likelihood
    np.testing.assert_array_equal(linear.visitation, step.visitation)


def test_reward_gradient_matches_finite_differences_of_the_objective_in_each_state(
        random_mdp: Callable[..., TabularMDP]) -> None:
    # The causal gradient is exact on any dynamics (see MaxEntStep), per state as well.
    mdp = random_mdp(33, horizon=4)
    policy = soft_value_iteration(mdp, mdp.reward).policy
    demos = sample_trajectories(mdp, policy, 30, np.random.default_rng(34))
    statistics = demonstration_statistics(mdp, demos)
    reward = np.random.default_rng(35).normal(size=mdp.num_states)
    analytic = maxent_reward_step(mdp, reward, statistics, "causal").reward_gradient
    numeric = np.zeros(mdp.num_states)
    for s in range(mdp.num_states):
        shift = np.zeros(mdp.num_states)
        shift[s] = 1e-5
        numeric[s] = (maxent_reward_step(mdp, reward + shift, statistics, "causal").objective
                      - maxent_reward_step(mdp, reward - shift, statistics, "causal").objective
                      ) / 2e-5
    np.testing.assert_allclose(analytic, numeric, atol=1e-7)


@pytest.mark.parametrize("variant", ["trajectory", "causal"])
def test_reward_gradient_sums_to_zero_when_every_path_runs_the_horizon(
        small_grid: Grid, variant: str) -> None:
    # Expert and model each put sum_t gamma^t of mass on the states: dL/dr moves reward
    # between states, never adds it overall.
    mdp = small_grid(slip=0.3, horizon=5, discount=0.9)
    statistics = demonstration_statistics(
        mdp, _soft_demonstrations(mdp, np.array([0.0, 1.0, -1.0, 2.0]), 20, seed=36))
    step = maxent_reward_step(mdp, np.random.default_rng(37).normal(size=mdp.num_states),
                              statistics, variant)  # type: ignore[arg-type]
    total = float(np.sum(0.9 ** np.arange(5)))
    assert statistics.expert_visitation.sum() == pytest.approx(total)
    assert step.state_visitation.sum() == pytest.approx(total)
    assert abs(step.reward_gradient.sum()) < 1e-12
    assert np.max(np.abs(step.reward_gradient)) > 0.01


def test_reward_gradient_need_not_sum_to_zero_when_paths_end_in_terminal_states(
        chain: Chain) -> None:
    # The demonstration enters the terminal state 2 after 2 steps: 3 counted states. The
    # model, punished in 2, mostly takes all 4 steps: about 4 counted states. The totals
    # differ, so dL/dr does not sum to 0.
    mdp = chain(horizon=4, terminal=(2,))
    demo = Trajectory(observations=np.array([0, 1, 2]), actions=np.array([1, 1]),
                      terminated=True)
    statistics = demonstration_statistics(mdp, TrajectorySet((demo,)))
    assert statistics.expert_visitation.sum() == pytest.approx(3.0)
    step = maxent_reward_step(mdp, np.array([1.0, 1.0, -5.0]), statistics, "causal")
    assert step.state_visitation.sum() > 3.5  # most model paths take all 4 steps
    assert step.reward_gradient.sum() < -0.5


def test_reward_step_rejects_a_reward_of_the_wrong_shape_or_not_finite(chain: Chain) -> None:
    mdp = chain(horizon=3)
    demo = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, 1, 1]))
    statistics = demonstration_statistics(mdp, TrajectorySet((demo,)))
    with pytest.raises(ValueError, match=r"reward: expected shape \(S,\) = \(3,\), got \(2,\)"):
        maxent_reward_step(mdp, np.zeros(2), statistics)
    with pytest.raises(ValueError, match="reward: expected finite values"):
        maxent_reward_step(mdp, np.array([0.0, np.nan, 1.0]), statistics)
    with pytest.raises(ValueError, match="local_policy: expected 'time-indexed' or"):
        maxent_reward_step(mdp, np.zeros(3), statistics, "causal", "static")  # type: ignore[arg-type]


def test_objective_is_the_log_likelihood_on_deterministic_mdp(small_grid: Grid) -> None:
    mdp = small_grid(slip=0.0, horizon=5)
    statistics = demonstration_statistics(
        mdp, _soft_demonstrations(mdp, np.array([0.0, 1.0, -1.0, 2.0]), 30, seed=28))
    for variant in ("trajectory", "causal"):
        step = maxent_step(mdp, np.array([0.3, -0.7, 0.5, 0.1]), statistics, variant)
        assert step.objective == pytest.approx(step.log_likelihood, abs=1e-10)


def test_causal_log_likelihood_differs_from_objective_by_a_dynamics_noise_term(
        small_grid: Grid) -> None:
    # On stochastic dynamics the sampled log-likelihood is not the objective (see MaxEntStep).
    mdp = small_grid(slip=0.3, horizon=5)
    statistics = demonstration_statistics(
        mdp, _soft_demonstrations(mdp, np.array([0.0, 1.0, -1.0, 2.0]), 50, seed=25))
    step = maxent_step(mdp, np.array([0.3, -0.7, 0.5, 0.1]), statistics, "causal")
    assert abs(step.objective - step.log_likelihood) > 1e-3


@pytest.mark.parametrize(("discount", "terminal"), [(1.0, ()), (0.8, (5,))])
def test_variants_coincide_on_deterministic_mdp(small_grid: Grid, discount: float,
                                                terminal: tuple[int, ...]) -> None:
    mdp = small_grid(slip=0.0, horizon=5, discount=discount, terminal=terminal)
    statistics = demonstration_statistics(
        mdp, _soft_demonstrations(mdp, np.array([1.0, 0.0, -1.0, 0.5]), 30, seed=26))
    theta = np.array([0.4, -0.2, 0.9, -1.1])
    trajectory = maxent_step(mdp, theta, statistics, "trajectory")
    causal = maxent_step(mdp, theta, statistics, "causal")
    np.testing.assert_allclose(trajectory.gradient, causal.gradient, atol=1e-12)
    assert trajectory.log_likelihood == pytest.approx(causal.log_likelihood, abs=1e-12)
    live = ~mdp.terminal_mask
    np.testing.assert_allclose(trajectory.policy[:, live], causal.policy[:, live], atol=1e-12)
    np.testing.assert_allclose(trajectory.visitation, causal.visitation, atol=1e-12)


def test_variants_differ_on_stochastic_mdp(small_grid: Grid) -> None:
    # The trajectory model's optimistic log E[Z] backup is not soft value iteration.
    mdp = small_grid(slip=0.3, horizon=5)
    statistics = demonstration_statistics(
        mdp, _soft_demonstrations(mdp, np.array([1.0, 0.0, -1.0, 0.5]), 30, seed=27))
    theta = np.array([2.0, -1.0, 0.0, 1.5])
    difference = (maxent_step(mdp, theta, statistics, "trajectory").policy
                  - maxent_step(mdp, theta, statistics, "causal").policy)
    assert np.abs(difference).max() > 1e-3


# ------------------------------------------------- the demonstrator's reward is stationary
@pytest.mark.parametrize(("variant", "slip", "discount"), [
    ("causal", 0.3, 1.0), ("causal", 0.3, 0.8), ("trajectory", 0.0, 1.0),
    ("trajectory", 0.3, 0.8)])
def test_expected_gradient_is_exactly_zero_at_the_true_reward(small_grid: Grid, variant: str,
                                                              slip: float,
                                                              discount: float) -> None:
    mdp = small_grid(slip=slip, horizon=6, discount=discount)
    theta_star = np.array([-1.0, 0.5, 0.0, 1.5])
    statistics = demonstration_statistics(mdp, _soft_demonstrations(mdp, theta_star, 20, 28))
    reward = mdp.features @ theta_star
    if variant == "causal":
        policy = soft_value_iteration(mdp, discounted_time_rewards(mdp, reward),
                                      discount=1.0).policy
    else:
        policy = backward_pass(mdp, reward).policy
    # "expert" features = the model's own expectations at theta*, from the planning module
    model = feature_expectations(mdp, policy, initial=statistics.start)
    exact = dataclasses.replace(statistics, expert_features=model)
    gradient = maxent_step(mdp, theta_star, exact, variant).gradient  # type: ignore[arg-type]
    np.testing.assert_allclose(gradient, 0.0, atol=1e-12)
    assert np.abs(maxent_step(mdp, np.zeros(4), exact, variant).gradient).max() > 0.1  # type: ignore[arg-type]


@pytest.mark.parametrize(("variant", "slip"), [("causal", 0.3), ("trajectory", 0.0)])
def test_gradient_at_true_reward_is_within_sampling_noise_of_zero(small_grid: Grid,
                                                                  variant: str,
                                                                  slip: float) -> None:
    # The gradient is the mean of m i.i.d. residuals f_zeta_i - E[f | s0_i], each of mean 0
    # at theta*; 5 standard errors of that mean bound it per feature (fixed seed).
    mdp = small_grid(slip=slip, horizon=6)
    theta_star = np.array([-1.0, 0.5, 0.0, 1.5])
    m = 3000
    statistics = demonstration_statistics(mdp, _soft_demonstrations(mdp, theta_star, m, 29))
    at_truth = maxent_step(mdp, theta_star, statistics, variant).gradient  # type: ignore[arg-type]
    at_zero = maxent_step(mdp, np.zeros(4), statistics, variant).gradient  # type: ignore[arg-type]
    expected_given_start = np.array([
        statistics.expert_features - maxent_step(
            mdp, theta_star, dataclasses.replace(statistics, start=np.eye(16)[s]),
            variant).gradient  # type: ignore[arg-type]
        for s in range(16)])
    residuals = statistics.feature_counts - expected_given_start[statistics.start_states]
    np.testing.assert_allclose(residuals.mean(axis=0), at_truth, atol=1e-12)
    standard_error = residuals.std(axis=0, ddof=1) / np.sqrt(m)
    assert np.all(np.abs(at_truth) <= 5.0 * standard_error)
    assert np.linalg.norm(at_truth) < 0.1 * np.linalg.norm(at_zero)


# -------------------------------------------------------------------------- bad input
def test_demonstrations_for_an_infinite_horizon_are_rejected(chain: Chain) -> None:
    demo = Trajectory(observations=np.array([0, 1]), actions=np.array([1]))
    with pytest.raises(ValueError, match="MaxEnt IRL needs a finite horizon"):
        demonstration_statistics(chain(horizon=None, discount=0.9), TrajectorySet((demo,)))


def test_short_demonstration_without_terminal_state_is_rejected_naming_it(chain: Chain) -> None:
    full = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, 1, 1]))
    short = Trajectory(observations=np.array([0, 1, 2]), actions=np.array([1, 1]))
    with pytest.raises(ValueError, match=r"trajectory 1: 2 actions and no terminal state at the "
                       r"end; the MaxEnt model of horizon T = 3"):
        demonstration_statistics(chain(horizon=3), TrajectorySet((full, short)))


def test_short_demonstration_ending_in_a_terminal_state_is_accepted(chain: Chain) -> None:
    ended = Trajectory(observations=np.array([0, 1, 2]), actions=np.array([1, 1]),
                       terminated=True)
    statistics = demonstration_statistics(chain(horizon=3, terminal=(2,)),
                                          TrajectorySet((ended,)))
    np.testing.assert_allclose(statistics.expert_features, [1.0, 1.0, 1.0])


def test_demonstration_with_out_of_range_state_is_rejected_naming_it(chain: Chain) -> None:
    bad = Trajectory(observations=np.array([0, 1, 7, 2]), actions=np.array([1, 1, 1]))
    with pytest.raises(ValueError, match=r"trajectory 0, step 2: state 7 is out of range"):
        demonstration_statistics(chain(horizon=3), TrajectorySet((bad,)))


def test_demonstration_with_out_of_range_action_is_rejected_naming_it(chain: Chain) -> None:
    good = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, 1, 1]))
    bad = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, 2, 1]))
    with pytest.raises(ValueError, match=r"trajectory 1, step 1: action 2 is out of range"):
        demonstration_statistics(chain(horizon=3), TrajectorySet((good, bad)))


def test_demonstration_with_impossible_transition_is_rejected_naming_it(chain: Chain) -> None:
    jump = Trajectory(observations=np.array([0, 2, 2, 2]), actions=np.array([1, 1, 1]))
    with pytest.raises(ValueError, match=r"trajectory 0, step 0: transition 0 --1--> 2 has "
                       r"probability 0"):
        demonstration_statistics(chain(horizon=3), TrajectorySet((jump,)))


def test_empty_demonstrations_and_bad_theta_or_variant_are_rejected(chain: Chain) -> None:
    mdp = chain(horizon=3)
    with pytest.raises(ValueError, match="at least one trajectory"):
        demonstration_statistics(mdp, TrajectorySet())
    demo = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, 1, 1]))
    statistics = demonstration_statistics(mdp, TrajectorySet((demo,)))
    with pytest.raises(ValueError, match=r"theta: expected shape \(3,\), got \(2,\)"):
        maxent_step(mdp, np.zeros(2), statistics)
    with pytest.raises(ValueError, match="variant: expected 'trajectory' or 'causal'"):
        maxent_step(mdp, np.zeros(3), statistics, "other")  # type: ignore[arg-type]


def test_demonstration_starting_in_a_terminal_state_is_rejected(chain: Chain) -> None:
    mdp = chain(horizon=3, terminal=(2,), start=np.array([0.5, 0.5, 0.0]))
    at_end = Trajectory(observations=np.array([2]), actions=np.zeros(0, np.int64),
                        terminated=True)
    ended = Trajectory(observations=np.array([0, 1, 2]), actions=np.array([1, 1]),
                       terminated=True)
    np.testing.assert_allclose(
        demonstration_statistics(mdp, TrajectorySet((ended,))).expert_features, [1, 1, 1])
    with pytest.raises(ValueError, match="trajectory 1: starts in terminal state 2"):
        demonstration_statistics(mdp, TrajectorySet((ended, at_end)))


def test_config_rejects_invalid_settings() -> None:
    with pytest.raises(ValueError, match="learning_rate: expected > 0"):
        MaxEntConfig(learning_rate=0.0)
    with pytest.raises(ValueError, match="max_iterations: expected >= 1"):
        MaxEntConfig(max_iterations=0)
    with pytest.raises(ValueError, match=r"l2: expected >= 0, got -1\.0"):
        MaxEntConfig(l2=-1.0)
    with pytest.raises(ValueError, match="tolerance: expected >= 0"):
        MaxEntConfig(tolerance=-1.0)


@pytest.mark.parametrize(("field", "value"), [
    ("variant", "causl"), ("optimizer", "sdg"), ("start", "p0"), ("local_policy", "static")])
def test_config_rejects_a_misspelt_choice_naming_the_field(field: str, value: str) -> None:
    with pytest.raises(ValueError, match=f"{field}: expected one of .* got '{value}'"):
        MaxEntConfig(**{field: value})  # type: ignore[arg-type]


def test_start_option_chooses_the_forward_pass_initial_distribution(chain: Chain) -> None:
    mdp = chain(horizon=3, start=np.array([0.5, 0.5, 0.0]))
    demo = Trajectory(observations=np.array([0, 1, 2, 2]), actions=np.array([1, 1, 1]))
    demos = TrajectorySet((demo,))
    np.testing.assert_array_equal(demonstration_statistics(mdp, demos).start, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(demonstration_statistics(mdp, demos, start="mdp").start,
                                  [0.5, 0.5, 0.0])


# ------------------------------------------------------------------------ learning
@pytest.mark.parametrize("variant", ["trajectory", "causal"])
@pytest.mark.parametrize("slip", [0.0, 0.3])
def test_maxent_irl_recovers_a_reward_with_small_expected_value_difference(variant: str,
                                                                           slip: float) -> None:
    mdp = gridworld(size=8, macrocells=4, horizon=16, slip=slip)
    assert mdp.reward is not None
    demos = demonstrations(mdp, 200, seed=30)
    result = maxent_irl(mdp, demos, MaxEntConfig(variant=variant), progress=False)  # type: ignore[arg-type]
    random_evd = expected_value_difference(mdp, mdp.reward,
                                           policy=np.full((64, 5), 1 / 5))
    learned_evd = expected_value_difference(mdp, mdp.reward, result.reward)
    assert random_evd > 1.0
    assert learned_evd < 0.03 * random_evd
    assert result.log_likelihood[-1] > result.log_likelihood[0]
    np.testing.assert_allclose(result.reward, mdp.features @ result.theta)
    assert result.iterations == len(result.gradient_norm)


def test_maxent_irl_stops_when_the_gradient_is_below_tolerance(small_grid: Grid) -> None:
    mdp = small_grid(slip=0.0, horizon=5)
    demos = _soft_demonstrations(mdp, np.array([-1.0, 0.5, 0.0, 1.5]), 200, seed=31)
    result = maxent_irl(mdp, demos, MaxEntConfig(max_iterations=2000, tolerance=1e-4,
                                                 learning_rate=0.05), progress=False)
    assert result.converged
    assert result.iterations < 2000
    assert result.gradient_norm[-1] / 5 <= 1e-4
    stuck = maxent_irl(mdp, demos, MaxEntConfig(max_iterations=3), progress=False)
    assert not stuck.converged and stuck.iterations == 3


def _goal_chain(horizon: int) -> TabularMDP:
    """A deterministic 5-state line, actions left/right, an absorbing goal at state 4."""
    dense = np.zeros((5, 2, 5))
    for state in range(5):
        dense[state, 0, max(state - 1, 0)] = 1.0
        dense[state, 1, min(state + 1, 4)] = 1.0
    terminal = np.zeros(5, dtype=bool)
    terminal[4] = True
    return TabularMDP.from_dense(dense, initial_distribution=np.array([1.0, 0, 0, 0, 0]),
                                 features=np.eye(5), terminal=terminal, horizon=horizon)


def test_stationary_local_policy_matches_time_indexed_once_z_has_converged() -> None:
    # Step costs make paths that miss the goal within the horizon negligible, so Z_s (and the
    # notes' single P(a|s) after N backward iterations) has converged where the mass is.
    mdp = _goal_chain(horizon=60)
    demo = Trajectory(observations=np.array([0, 1, 2, 3, 4]), actions=np.array([1, 1, 1, 1]),
                      terminated=True)
    statistics = demonstration_statistics(mdp, TrajectorySet((demo,)))
    theta = np.array([-1.0, -1.0, -1.5, -1.0, 0.0])
    indexed = maxent_step(mdp, theta, statistics, "trajectory")
    stationary = maxent_step(mdp, theta, statistics, "trajectory",
                             local_policy="stationary")
    assert stationary.policy.shape == (5, 2)
    np.testing.assert_allclose(stationary.policy, indexed.policy[0])
    np.testing.assert_allclose(stationary.gradient, indexed.gradient, atol=1e-9)
    assert stationary.log_likelihood == pytest.approx(indexed.log_likelihood, abs=1e-9)


def test_stationary_local_policy_differs_when_the_horizon_binds(small_grid: Grid) -> None:
    mdp = small_grid(slip=0.0, horizon=4)
    statistics = demonstration_statistics(
        mdp, _soft_demonstrations(mdp, np.array([1.0, 0.0, -1.0, 0.5]), 20, seed=29))
    theta = np.array([2.0, -1.0, 0.0, 1.5])
    indexed = maxent_step(mdp, theta, statistics, "trajectory")
    stationary = maxent_step(mdp, theta, statistics, "trajectory", local_policy="stationary")
    assert np.abs(stationary.gradient - indexed.gradient).max() > 1e-3
    with pytest.raises(ValueError, match="local_policy: expected"):
        maxent_step(mdp, theta, statistics, local_policy="sometimes")  # type: ignore[arg-type]


def test_boltzmann_demonstrations_have_zero_expected_gradient_at_the_true_reward_with_discount(
        ) -> None:
    # The Boltzmann demonstrator and causal MaxEnt share one model, gamma^t folded into the
    # reward, so at theta* the gradient is sampling noise even for gamma < 1 and slip > 0.
    base = gridworld(size=4, macrocells=2, slip=0.3, horizon=10, discount=0.7)
    theta_star = np.array([2.0, -1.0, 0.0, 3.0])
    mdp = base.with_changes(reward=base.features @ theta_star)
    demos = demonstrations(mdp, 8000, seed=30, config=DemonstratorConfig(kind="boltzmann"))
    statistics = demonstration_statistics(mdp, demos)
    at_truth = maxent_step(mdp, theta_star, statistics, "causal").gradient
    standard_error = statistics.feature_counts.std(axis=0, ddof=1) / np.sqrt(len(demos))
    assert np.all(np.abs(at_truth) <= 5.0 * standard_error)
    # ... whereas a demonstrator planning with plain discounted soft VI (Q = r + gamma E V)
    # follows another model, and the same check rejects it.
    other = soft_value_iteration(mdp, mdp.reward).policy
    other_demos = sample_trajectories(mdp, other, 8000, np.random.default_rng(30))
    other_statistics = demonstration_statistics(mdp, other_demos)
    at_other = maxent_step(mdp, theta_star, other_statistics, "causal").gradient
    assert np.max(np.abs(at_other) / standard_error) > 5.0


def _linear_backward_pass(mdp: TabularMDP, reward: np.ndarray) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """The linear-space pass: ``Z`` shifted by one global maximum per step, one sparse
    mat-vec (what the log-space pass replaced). ``(log_z_state, policy)``; NaN where a row
    underflows."""
    horizon = mdp.horizon
    assert horizon is not None
    log_z = np.zeros((horizon + 1, mdp.num_states))
    policy = np.zeros((horizon, mdp.num_states, mdp.num_actions))
    for t in range(horizon - 1, -1, -1):
        top = log_z[t + 1].max()
        weights = (mdp.transitions @ np.exp(log_z[t + 1] - top)).reshape(mdp.num_states, -1)
        total = weights.sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            policy[t] = weights / total[:, None]
            log_z[t] = mdp.discount**t * reward + top + np.log(total)
    return log_z, policy


@pytest.mark.parametrize("scale", [0.5, 3.0])
def test_the_log_space_pass_equals_the_linear_pass_where_both_are_finite(scale: float) -> None:
    mdp = gridworld(size=6, slip=0.3, macrocells=3, horizon=12)
    reward = mdp.features @ (scale * np.random.default_rng(1).normal(size=mdp.num_features))
    linear_log_z, linear_policy = _linear_backward_pass(mdp, reward)
    assert np.isfinite(linear_log_z).all()
    logspace = backward_pass(mdp, reward)
    np.testing.assert_allclose(logspace.log_z_state, linear_log_z, rtol=1e-12)
    np.testing.assert_allclose(logspace.policy, linear_policy, atol=1e-12)


def test_the_log_space_pass_stays_finite_where_the_linear_pass_underflows() -> None:
    mdp = gridworld(size=8, slip=0.3, macrocells=4, horizon=20)
    reward = np.linspace(0.0, 2000.0, mdp.num_states)  # log Z spreads far beyond ~700
    linear_log_z, _ = _linear_backward_pass(mdp, reward)
    assert not np.isfinite(linear_log_z[0]).all()  # the linear pass loses states...
    passes = backward_pass(mdp, reward)  # ... the log-space one none
    assert np.isfinite(passes.log_z_state).all() and np.isfinite(passes.policy).all()
    expected_log_z, expected_policy = _reference_backward_pass(mdp, reward)
    np.testing.assert_allclose(passes.log_z_state, expected_log_z, rtol=1e-12)
    np.testing.assert_allclose(passes.policy, expected_policy, atol=1e-12)


@pytest.mark.parametrize("by", ["row", "ragged"])
def test_backward_pass_grouped_by_row_matches_dense_reference(by: str) -> None:
    """Actions with disjoint successor sets: each state's union is A times a row's width, so
    the layout groups rows, not states; with one row that reaches every state, rows are kept
    unpadded (ragged). The pass must still equal the dense log-sum-exp."""
    rng = np.random.default_rng(4)
    num_states, num_actions, width = 30, 4, 3
    rows, columns, values = [], [], []
    for row in range(num_states * num_actions):
        reach = num_states if (by == "ragged" and row == 5) else width
        rows += [row] * reach
        columns += list(rng.choice(num_states, size=reach, replace=False))
        values += list(rng.dirichlet(np.ones(reach)))
    transitions = sp.csr_array((values, (rows, columns)),
                               shape=(num_states * num_actions, num_states))
    mdp = TabularMDP(transitions=transitions, num_actions=num_actions,
                     initial_distribution=np.full(num_states, 1.0 / num_states),
                     features=np.eye(num_states), horizon=7)
    assert mdp.successor_groups.by == by
    reward = rng.normal(scale=300.0, size=num_states)
    expected_log_z, expected_policy = _reference_backward_pass(mdp, reward)
    passes = backward_pass(mdp, reward)
    np.testing.assert_allclose(passes.log_z_state, expected_log_z, rtol=1e-12)
    np.testing.assert_allclose(passes.policy, expected_policy, atol=1e-12)


def test_rewards_spread_beyond_the_float_range_stay_finite_and_exact() -> None:
    """log Z differs by more than 5e3 between states: a pass shifted by the global maximum
    underflows almost every row; the result must still equal the per-row log-sum-exp."""
    mdp = gridworld(size=8, slip=0.3, macrocells=4, horizon=20)
    reward = mdp.features @ (500.0 * np.random.default_rng(2).normal(size=mdp.num_features))
    passes = backward_pass(mdp, reward)
    assert np.isfinite(passes.log_z_state).all() and np.isfinite(passes.policy).all()
    assert np.ptp(passes.log_z_state[0]) > 5e3  # far beyond the ~700 of one float64 shift
    np.testing.assert_allclose(passes.policy.sum(axis=2), 1.0)
    # one step by hand: log Z_t(s) = r(s) + logsumexp over actions of log E[Z_{t+1}]
    t, following = 5, passes.log_z_state[6]
    dense = mdp.transitions.toarray().reshape(mdp.num_states, mdp.num_actions, -1)
    with np.errstate(divide="ignore"):
        per_action = logsumexp(np.log(dense) + following, axis=2)
    np.testing.assert_allclose(passes.log_z_state[t], reward + logsumexp(per_action, axis=1),
                               rtol=1e-10)


@pytest.mark.parametrize("variant", ["trajectory", "causal"])
def test_l2_makes_maxent_converge_on_optimal_demonstrations(variant: str) -> None:
    """Optimal demonstrations have no finite maximum-likelihood reward: without a prior theta
    keeps growing; with l2 the fit meets the stopping rule."""
    from mimetic.irl.maxent import MaxEntConfig

    mdp = gridworld(size=8, slip=0.3, macrocells=4, horizon=16)
    demos = demonstrations(mdp, 20, seed=0)
    free = maxent_irl(mdp, demos, MaxEntConfig(variant=variant, max_iterations=400),  # type: ignore[arg-type]
                      progress=False)
    assert not free.converged and np.abs(free.theta).max() > 30
    prior = maxent_irl(mdp, demos, MaxEntConfig(variant=variant, l2=0.1,  # type: ignore[arg-type]
                                                max_iterations=1000), progress=False)
    assert prior.converged and prior.iterations < 1000
    assert np.abs(prior.theta).max() < np.abs(free.theta).max()


def test_an_exact_expert_occupancy_measure_gives_the_exact_gradient() -> None:
    """The causal MaxEnt policy of the true reward, as an exact occupancy measure: at the
    true weights the gradient is zero (no sampling error), and learning from it recovers a
    reward whose model visitation matches it; the (S,) form and sampled trajectories agree."""
    from mimetic.irl.maxent import MaxEntConfig, occupancy_statistics
    from mimetic.tabular.gridworld import sparse_reward_weights
    from mimetic.tabular.planning import discounted_time_rewards, forward_visitation

    mdp = gridworld(size=5, slip=0.2, macrocells=5, horizon=8)
    weights = sparse_reward_weights(mdp.num_features, 0.2,
                                    np.random.default_rng(0))  # gridworld()'s own draw
    np.testing.assert_allclose(mdp.features @ weights, mdp.reward)
    expert = soft_value_iteration(mdp, discounted_time_rewards(mdp, mdp.reward), discount=1.0,
                                  keep_q_values=False).policy
    occupancy = forward_visitation(mdp, expert, mdp.initial_distribution, 8)
    statistics = occupancy_statistics(mdp, occupancy)
    step = maxent_step(mdp, weights, statistics, "causal")
    assert np.abs(step.gradient).max() < 1e-10 and np.isnan(step.log_likelihood)
    summed = occupancy_statistics(mdp, occupancy.sum(axis=0), start=mdp.initial_distribution)
    np.testing.assert_allclose(maxent_step(mdp, weights, summed, "causal").gradient,
                               step.gradient, atol=1e-12)
    learned = maxent_irl(mdp, statistics, MaxEntConfig(variant="causal", max_iterations=3000,
                                                       tolerance=1e-6), progress=False)
    assert learned.converged
    fitted = maxent_step(mdp, learned.theta, statistics, "causal")
    assert np.abs(fitted.gradient).max() < 1e-4
    with pytest.raises(ValueError, match=r"occupancy: step 0 holds mass 2"):
        occupancy_statistics(mdp, 2 * occupancy)
    with pytest.raises(ValueError, match=r"occupancy: expected shape \(T, S\) = \(8, 25\)"):
        occupancy_statistics(mdp, occupancy[:3])
    leaking = occupancy.copy()
    leaking[0] *= 0.5  # the first step is not a distribution: the error names it, not start=
    with pytest.raises(ValueError, match=r"occupancy\[0\]: expected a distribution .*start="):
        occupancy_statistics(mdp, leaking)
    other = gridworld(size=4, slip=0.2, macrocells=4, horizon=8)  # statistics of another MDP
    with pytest.raises(ValueError, match=r"statistics.expert_features has shape \(25,\), the "
                                         r"MDP needs \(16,\)"):
        maxent_irl(other, statistics, progress=False)


def test_the_sgd_optimiser_takes_constant_steps_along_the_gradient() -> None:
    from mimetic.irl.maxent import MaxEntConfig, demonstration_statistics

    mdp = gridworld(size=4, slip=0.1, macrocells=2, horizon=6)
    demos = demonstrations(mdp, 5, seed=0)
    result = maxent_irl(mdp, demos, MaxEntConfig(optimizer="sgd", learning_rate=0.01,
                                                 max_iterations=3, tolerance=0.0),
                        progress=False)
    statistics = demonstration_statistics(mdp, demos)
    theta = np.zeros(mdp.num_features)
    for _ in range(3):  # theta_{i+1} = theta_i + 0.01 grad(theta_i), by hand
        theta = theta + 0.01 * maxent_step(mdp, theta, statistics, "trajectory").gradient
    np.testing.assert_allclose(result.theta, theta, atol=1e-12)
