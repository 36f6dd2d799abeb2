"""Sampling from tabular policies and dynamics, demonstrators, and the TabularPolicy shell.

Statistical checks use a 5-sigma tolerance: for an estimate from ``m`` i.i.d. samples with
sample standard deviation ``sd`` the standard error is ``sd / sqrt(m)``; with fixed seeds the
tests are deterministic, and a correct sampler fails such a bound with probability < 1e-6.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from mimetic.core.types import TrajectorySet
from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import (
    feature_expectations,
    policy_value,
    soft_value_iteration,
    value_iteration,
)
from mimetic.tabular.policy import TabularPolicy
from mimetic.tabular.sampling import (
    DemonstratorConfig,
    demonstrations,
    monte_carlo_feature_expectations,
    sample_from_rows,
    sample_next_states,
    sample_trajectories,
)

Chain = Callable[..., TabularMDP]
UNIFORM = np.full((3, 2), 0.5)
SIGMAS = 5.0


def _feature_counts(mdp: TabularMDP, trajectories: TrajectorySet) -> np.ndarray:
    """``(m, k)`` per-trajectory ``sum_t gamma^t phi(s_t)``, written out independently: every
    state where an action was taken, plus a terminal last state entered before the horizon."""
    counts = []
    for trajectory in trajectories:
        states = np.asarray(trajectory.observations)
        counted = list(states[:len(trajectory)])
        ends_early = mdp.horizon is None or len(trajectory) < mdp.horizon
        if trajectory.terminated and ends_early:
            counted.append(states[-1])
        weights = mdp.discount ** np.arange(len(counted))
        counts.append(weights @ mdp.features[counted] if counted else np.zeros(mdp.num_features))
    return np.array(counts)


# ------------------------------------------------------------------------ primitive draws
def test_sample_from_rows_never_picks_zero_probability_entries() -> None:
    rows = np.array([[0.0, 1.0, 0.0], [0.5, 0.0, 0.5], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    draws = sample_from_rows(np.repeat(rows, 2000, axis=0), np.random.default_rng(0))
    picked = draws.reshape(4, 2000)
    assert set(picked[0]) == {1}
    assert set(picked[1]) <= {0, 2}
    assert set(picked[2]) == {2}
    assert set(picked[3]) == {0}
    share = np.mean(picked[1] == 0)
    assert abs(share - 0.5) < SIGMAS * 0.5 / np.sqrt(2000)


def test_sampled_next_states_follow_the_transition_probabilities() -> None:
    mdp = gridworld(size=4, macrocells=2, slip=0.3)
    n = 20_000
    states = np.full(n, 6)  # interior cell (1, 2)
    actions = np.full(n, 3)  # right
    draws = sample_next_states(mdp, states, actions, np.random.default_rng(1))
    expected = mdp.transitions.toarray()[6 * 5 + 3]
    observed = np.bincount(draws, minlength=16) / n
    assert set(np.flatnonzero(observed)) <= set(np.flatnonzero(expected))
    tolerance = SIGMAS * np.sqrt(expected * (1 - expected) / n) + 1e-12
    assert np.all(np.abs(observed - expected) <= tolerance)


def test_next_states_of_a_deterministic_mdp_are_its_successors() -> None:
    mdp = gridworld(size=4, macrocells=2, slip=0.0)
    states = np.repeat(np.arange(16), 5)
    actions = np.tile(np.arange(5), 16)
    draws = sample_next_states(mdp, states, actions, np.random.default_rng(2))
    np.testing.assert_array_equal(draws, mdp.successors.ravel())


# ------------------------------------------------------------------------- trajectories
def test_trajectories_have_horizon_actions_and_one_more_observation_without_terminals() -> None:
    mdp = gridworld(size=4, macrocells=2, slip=0.3, horizon=6)
    trajectories = sample_trajectories(mdp, np.full((16, 5), 0.2), 50, np.random.default_rng(3))
    assert len(trajectories) == 50
    for trajectory in trajectories:
        assert len(trajectory) == 6
        assert np.asarray(trajectory.observations).shape == (7,)
        assert not trajectory.terminated
        assert trajectory.rewards is not None
        np.testing.assert_array_equal(trajectory.rewards,
                                      mdp.reward[np.asarray(trajectory.observations)[:6]])


def test_deterministic_policy_on_deterministic_mdp_follows_the_one_path(chain: Chain) -> None:
    trajectory = sample_trajectories(chain(horizon=4), np.array([[0.0, 1.0]] * 3), 1,
                                     np.random.default_rng(4))[0]
    np.testing.assert_array_equal(trajectory.observations, [0, 1, 2, 2, 2])
    np.testing.assert_array_equal(trajectory.actions, [1, 1, 1, 1])
    np.testing.assert_array_equal(trajectory.rewards, [0.0, 0.0, 1.0, 1.0])


def test_trajectories_stop_on_entering_a_terminal_state(chain: Chain) -> None:
    mdp = chain(terminal=(2,), horizon=6)
    trajectories = sample_trajectories(mdp, UNIFORM, 300, np.random.default_rng(5))
    ended = [t for t in trajectories if t.terminated]
    assert 0 < len(ended) < 300
    for trajectory in trajectories:
        states = np.asarray(trajectory.observations)
        assert 2 not in states[:-1]  # the terminal state can only be the last observation
        assert trajectory.terminated == (states[-1] == 2)
        assert len(trajectory) == 6 or trajectory.terminated
        if trajectory.terminated and len(trajectory) < 6:  # terminal reward on the entering step
            assert trajectory.rewards[-1] == pytest.approx(1.0)  # type: ignore[index]


def test_sampling_is_reproducible_from_the_seed() -> None:
    mdp = gridworld(size=4, macrocells=2, slip=0.3, horizon=5)
    policy = np.full((16, 5), 0.2)
    first = sample_trajectories(mdp, policy, 20, np.random.default_rng(6))
    again = sample_trajectories(mdp, policy, 20, np.random.default_rng(6))
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.actions, b.actions)


def test_time_indexed_policy_is_used_step_by_step(chain: Chain) -> None:
    policy = np.zeros((3, 3, 2))
    policy[:, :, 1] = 1.0  # right ...
    policy[2] = [[1.0, 0.0]] * 3  # ... except left at the last step
    trajectory = sample_trajectories(chain(horizon=3), policy, 1, np.random.default_rng(7))[0]
    np.testing.assert_array_equal(trajectory.observations, [0, 1, 2, 1])


def test_sampling_rejects_missing_horizon_and_short_policies(chain: Chain) -> None:
    rng = np.random.default_rng(8)
    with pytest.raises(ValueError, match="infinite-horizon MDP needs a positive sampling"):
        sample_trajectories(chain(horizon=None, discount=0.9), UNIFORM, 5, rng)
    with pytest.raises(ValueError, match="policy: has 2 steps, fewer than horizon 3"):
        sample_trajectories(chain(horizon=3), np.full((2, 3, 2), 0.5), 5, rng)
    with pytest.raises(ValueError, match="num_trajectories: expected >= 1, got 0"):
        sample_trajectories(chain(horizon=3), UNIFORM, 0, rng)


# ---------------------------------------------------------- Monte Carlo vs exact answers
@pytest.mark.parametrize(("slip", "discount"), [(0.3, 1.0), (0.3, 0.9), (0.0, 1.0)])
def test_monte_carlo_feature_expectations_agree_with_exact_ones(slip: float,
                                                                discount: float) -> None:
    mdp = gridworld(size=5, macrocells=5, slip=slip, horizon=8, discount=discount)
    policy = soft_value_iteration(mdp, 3.0 * mdp.reward).policy
    m = 4000
    estimate = monte_carlo_feature_expectations(mdp, policy, m, np.random.default_rng(9))
    counts = _feature_counts(mdp, sample_trajectories(mdp, policy, m, np.random.default_rng(9)))
    np.testing.assert_allclose(estimate, counts.mean(axis=0), atol=1e-12)
    standard_error = counts.std(axis=0, ddof=1) / np.sqrt(m)
    exact = feature_expectations(mdp, policy)
    assert np.all(np.abs(estimate - exact) <= SIGMAS * standard_error + 1e-12)


@pytest.mark.parametrize("discount", [1.0, 0.8])
def test_monte_carlo_feature_expectations_with_terminal_state_agree_with_exact_ones(
        chain: Chain, discount: float) -> None:
    mdp = chain(slip=0.2, terminal=(2,), horizon=6, discount=discount,
                start=np.array([0.6, 0.4, 0.0]))
    policy = np.array([[0.3, 0.7], [0.6, 0.4], [0.5, 0.5]])
    m = 6000
    counts = _feature_counts(mdp, sample_trajectories(mdp, policy, m, np.random.default_rng(10)))
    estimate = monte_carlo_feature_expectations(mdp, policy, m, np.random.default_rng(10))
    np.testing.assert_allclose(estimate, counts.mean(axis=0), atol=1e-12)
    standard_error = counts.std(axis=0, ddof=1) / np.sqrt(m)
    exact = feature_expectations(mdp, policy)
    assert np.all(np.abs(estimate - exact) <= SIGMAS * standard_error)


def test_truncated_rollouts_estimate_infinite_horizon_feature_expectations(chain: Chain) -> None:
    # Truncating after H = 200 steps drops at most gamma^H / (1 - gamma) < 1e-8 per feature.
    mdp = chain(slip=0.1, horizon=None, discount=0.9, start=np.full(3, 1 / 3))
    policy = np.array([[0.3, 0.7], [0.6, 0.4], [0.5, 0.5]])
    m = 2000
    counts = _feature_counts(mdp, sample_trajectories(mdp, policy, m, np.random.default_rng(11),
                                                      horizon=200))
    estimate = monte_carlo_feature_expectations(mdp, policy, m, np.random.default_rng(11),
                                                horizon=200)
    np.testing.assert_allclose(estimate, counts.mean(axis=0), atol=1e-12)
    standard_error = counts.std(axis=0, ddof=1) / np.sqrt(m)
    assert np.all(np.abs(estimate - feature_expectations(mdp, policy))
                  <= SIGMAS * standard_error + 1e-8)


def test_undiscounted_sampled_returns_match_policy_value_with_terminal_state(
        chain: Chain) -> None:
    mdp = chain(slip=0.2, terminal=(2,), horizon=6, reward=np.array([0.0, 0.5, 1.0]),
                start=np.array([0.6, 0.4, 0.0]))
    policy = np.array([[0.3, 0.7], [0.6, 0.4], [0.5, 0.5]])
    m = 8000
    trajectories = sample_trajectories(mdp, policy, m, np.random.default_rng(12))
    returns = np.array([float(np.sum(t.rewards)) for t in trajectories])
    exact = policy_value(mdp, mdp.reward, policy)  # type: ignore[arg-type]
    assert abs(returns.mean() - exact) <= SIGMAS * returns.std(ddof=1) / np.sqrt(m)


def test_an_mdp_cannot_start_episodes_in_a_terminal_state(chain: Chain) -> None:
    # Every episode has at least one decision, so sampled returns always match policy_value.
    with pytest.raises(ValueError, match=r"probability 0\.5 on terminal state 2"):
        chain(terminal=(2,), horizon=4, start=np.array([0.5, 0.0, 0.5]))


# --------------------------------------------------------------------------- demonstrators
def test_optimal_demonstrations_on_deterministic_grid_earn_the_optimal_value() -> None:
    mdp = gridworld(size=5, macrocells=5, slip=0.0, horizon=7)
    values = value_iteration(mdp, mdp.reward).values[0]  # type: ignore[arg-type]
    for trajectory in demonstrations(mdp, 40, seed=14):
        start = int(np.asarray(trajectory.observations)[0])
        assert float(np.sum(trajectory.rewards)) == pytest.approx(values[start])


def test_demonstrations_are_reproducible_from_the_seed_for_every_kind() -> None:
    mdp = gridworld(size=4, macrocells=2, slip=0.3, horizon=5)
    for kind in ("optimal", "boltzmann", "noisy"):
        config = DemonstratorConfig(kind=kind, suboptimal_fraction=0.5)  # type: ignore[arg-type]
        first = demonstrations(mdp, 30, seed=15, config=config)
        again = demonstrations(mdp, 30, seed=15, config=config)
        assert len(first) == 30
        for a, b in zip(first, again, strict=True):
            np.testing.assert_array_equal(a.observations, b.observations)


def test_noisy_demonstrations_are_worse_than_optimal_ones() -> None:
    mdp = gridworld(size=5, macrocells=5, slip=0.0, horizon=7)
    config = DemonstratorConfig(kind="noisy", epsilon=0.5, suboptimal_fraction=0.5)
    noisy = np.mean([np.sum(t.rewards) for t in demonstrations(mdp, 400, 16, config)])
    optimal = np.mean([np.sum(t.rewards) for t in demonstrations(mdp, 400, 16)])
    assert noisy < optimal


def test_demonstrations_need_the_true_reward(chain: Chain) -> None:
    with pytest.raises(ValueError, match=r"mdp\.reward"):
        demonstrations(chain(reward=None), 5, seed=0)


@pytest.mark.parametrize(("fields", "message"), [
    ({"temperature": 0.0}, "temperature: expected > 0"),
    ({"epsilon": 1.5}, r"epsilon: expected a probability in \[0, 1\]"),
    ({"suboptimal_fraction": -0.1}, r"suboptimal_fraction: expected a probability"),
])
def test_demonstrator_config_rejects_invalid_settings(fields: dict[str, float],
                                                      message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DemonstratorConfig(**fields)  # type: ignore[arg-type]


# ----------------------------------------------------------------------- TabularPolicy
def test_tabular_policy_rejects_rows_that_are_not_distributions_naming_the_row() -> None:
    probabilities = np.full((3, 2), 0.5)
    probabilities[2] = [0.7, 0.7]
    with pytest.raises(ValueError,
                       match=r"row \(2,\) is not a probability distribution \(sum 1\.4\)"):
        TabularPolicy(probabilities)
    with pytest.raises(ValueError, match="not a probability distribution"):
        TabularPolicy(np.array([[1.5, -0.5]]))


def test_tabular_policy_steps_through_a_time_indexed_policy_and_restarts_on_reset() -> None:
    probabilities = np.zeros((2, 3, 2))
    probabilities[0, :, 0] = 1.0
    probabilities[1, :, 1] = 1.0
    policy = TabularPolicy(probabilities, seed=0)
    assert policy.time_indexed
    assert [policy.act(0), policy.act(0), policy.act(0)] == [0, 1, 1]  # last step is reused
    policy.reset()
    assert policy.act(1) == 0


def test_tabular_policy_samples_reproducibly_and_checks_the_state() -> None:
    policy = TabularPolicy(np.full((3, 4), 0.25), seed=1)
    first = [policy.act(0) for _ in range(20)]
    policy.reset(seed=1)
    assert [policy.act(0) for _ in range(20)] == first
    assert len(set(first)) > 1
    with pytest.raises(ValueError, match=r"state 3 out of range \[0, 3\)"):
        policy.act(3)
    with pytest.raises(ValueError, match="read-only"):
        policy.probabilities[0, 0] = 1.0
