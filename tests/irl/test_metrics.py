"""IRL evaluation measures: expected value difference, feature distance, reward correlation."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.irl.metrics import (
    expected_value_difference,
    feature_expectation_distance,
    mixture_value_difference,
    optimal_value,
    reward_correlation,
)
from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import policy_value, value_iteration


@pytest.fixture(scope="module", params=[0.0, 0.3], ids=["slip0", "slip0.3"])
def mdp(request: pytest.FixtureRequest) -> TabularMDP:
    return gridworld(size=6, macrocells=3, horizon=10, slip=request.param, reward_density=0.5)


def _true(mdp: TabularMDP) -> np.ndarray:
    assert mdp.reward is not None
    return np.asarray(mdp.reward)


def test_expected_value_difference_of_the_true_reward_is_zero(mdp: TabularMDP) -> None:
    assert expected_value_difference(mdp, _true(mdp), _true(mdp)) == pytest.approx(0.0,
                                                                                  abs=1e-12)


def test_expected_value_difference_is_positive_for_a_bad_reward(mdp: TabularMDP) -> None:
    evd = expected_value_difference(mdp, _true(mdp), -_true(mdp))
    assert evd > 0.5
    uniform = np.full((mdp.num_states, mdp.num_actions), 1 / mdp.num_actions)
    random_evd = expected_value_difference(mdp, _true(mdp), policy=uniform)
    assert random_evd == pytest.approx(optimal_value(mdp, _true(mdp))
                                       - policy_value(mdp, _true(mdp), uniform))
    assert 0 < random_evd < evd


@pytest.mark.parametrize("scale", [0.5, 3.7, 1000.0])
def test_expected_value_difference_is_invariant_to_positive_scaling(mdp: TabularMDP,
                                                                    scale: float) -> None:
    learned = np.random.default_rng(0).normal(size=mdp.num_states)
    reference = expected_value_difference(mdp, _true(mdp), learned)
    assert reference > 0
    assert expected_value_difference(mdp, _true(mdp), scale * learned) == pytest.approx(
        reference, abs=1e-12)


def test_expected_value_difference_is_never_negative(mdp: TabularMDP) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        assert expected_value_difference(mdp, _true(mdp),
                                         rng.normal(size=mdp.num_states)) >= -1e-12


def test_expected_value_difference_takes_exactly_one_of_reward_and_policy(
        mdp: TabularMDP) -> None:
    with pytest.raises(ValueError, match="exactly one of learned_reward and policy"):
        expected_value_difference(mdp, _true(mdp))
    policy = value_iteration(mdp, _true(mdp)).policy
    with pytest.raises(ValueError, match="exactly one"):
        expected_value_difference(mdp, _true(mdp), _true(mdp), policy=policy)
    assert expected_value_difference(mdp, _true(mdp), policy=policy) == pytest.approx(0.0,
                                                                                      abs=1e-12)


def test_optimal_value_is_the_start_weighted_optimal_value(mdp: TabularMDP) -> None:
    values = value_iteration(mdp, _true(mdp)).values[0]  # type: ignore[index]
    assert optimal_value(mdp, _true(mdp)) == pytest.approx(mdp.initial_distribution @ values)


def test_mixture_value_difference_averages_the_component_values(mdp: TabularMDP) -> None:
    optimal = value_iteration(mdp, _true(mdp)).policy
    uniform = np.full((mdp.num_states, mdp.num_actions), 1 / mdp.num_actions)
    random_evd = expected_value_difference(mdp, _true(mdp), policy=uniform)
    mixed = mixture_value_difference(mdp, _true(mdp), (optimal, uniform), np.array([0.75, 0.25]))
    assert mixed == pytest.approx(0.25 * random_evd)
    assert mixture_value_difference(mdp, _true(mdp), (optimal, uniform),
                                    np.array([1.0, 0.0])) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="weights: expected 2 entries, got 1"):
        mixture_value_difference(mdp, _true(mdp), (optimal, uniform), np.array([1.0]))


def test_feature_expectation_distance_is_the_euclidean_norm() -> None:
    assert feature_expectation_distance(np.array([1.0, 2.0]), np.array([4.0, 6.0])) == 5.0
    with pytest.raises(ValueError, match=r"shapes differ, \(2,\) vs \(3,\)"):
        feature_expectation_distance(np.zeros(2), np.zeros(3))


def test_reward_correlation_of_a_reward_with_itself_is_one() -> None:
    reward = np.random.default_rng(2).normal(size=30)
    assert reward_correlation(reward, reward) == pytest.approx(1.0)


def test_reward_correlation_ignores_positive_scale_and_shift_and_flips_with_sign() -> None:
    reward = np.random.default_rng(3).normal(size=30)
    assert reward_correlation(reward, 4.0 * reward - 2.0) == pytest.approx(1.0)
    assert reward_correlation(reward, -reward) == pytest.approx(-1.0)


def test_reward_correlation_with_a_constant_reward_is_zero() -> None:
    assert reward_correlation(np.arange(5.0), np.full(5, 3.0)) == 0.0


def test_reward_correlation_matches_pearson() -> None:
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=(2, 40))
    assert reward_correlation(a, b) == pytest.approx(np.corrcoef(a, b)[0, 1])
