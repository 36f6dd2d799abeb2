"""The compounding-error chain: exact regrets equal the closed forms, and the exponents are
the bounds' 2 (BC) and 1 (DAgger) where epsilon * T is small."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.tabular.compounding import (
    AWAY,
    STAY,
    TOWARD,
    chain_check,
    chain_cost,
    chain_transitions,
    expected_costs,
    state_distributions,
    tabular_learner,
)


@pytest.mark.parametrize("epsilon", [0.0005, 0.001, 0.01])
def test_exact_regrets_equal_the_closed_forms(epsilon: float) -> None:
    check = chain_check(epsilon, (1, 5, 25, 50, 100, 200, 400))
    np.testing.assert_allclose(check.bc, check.bc_closed_form, rtol=1e-9)
    np.testing.assert_allclose(check.dagger, check.dagger_closed_form, rtol=1e-9)
    # the approximations the bounds rest on, while epsilon * T is small
    for horizon, bc, dagger in zip(check.horizons, check.bc, check.dagger, strict=True):
        if epsilon * horizon <= 0.05:
            assert bc == pytest.approx(epsilon * horizon * (horizon + 1) / 2, rel=0.05)
        assert dagger == pytest.approx(epsilon * horizon, rel=1e-9)


def test_the_fitted_exponents_are_two_and_one_where_epsilon_t_is_small() -> None:
    check = chain_check(0.001, (25, 50, 100, 200, 400))
    assert check.fitted_on == (25, 50, 100, 200)  # epsilon * T <= 0.25
    assert abs(check.bc_exponent - 2.0) <= 0.15  # type: ignore[operator]
    assert abs(check.dagger_exponent - 1.0) <= 0.15  # type: ignore[operator]
    assert chain_check(0.01, (50, 100)).bc_exponent is None  # only T = 25 would qualify


def test_one_dagger_round_is_behaviour_cloning() -> None:
    once = chain_check(0.001, (10, 100), rounds=1)
    assert once.dagger == once.bc  # round 1 runs the expert: it sees only the centre


def test_the_learner_and_the_forward_pass() -> None:
    transitions = chain_transitions(3)
    seen = np.array([True, False, False])
    policy = tabular_learner(seen, 0.1)
    assert policy[0, TOWARD] == pytest.approx(0.9) and policy[0, AWAY] == pytest.approx(0.1)
    assert policy[1, STAY] == 1.0  # never seen: it stays
    distributions = state_distributions(policy, transitions, 2)
    np.testing.assert_allclose(distributions, [[1, 0, 0], [0.9, 0.1, 0], [0.81, 0.19, 0]])
    np.testing.assert_allclose(expected_costs(policy, transitions, chain_cost(3),
                                              np.array([1, 2])), [0.1, 0.29])
    with pytest.raises(ValueError, match="epsilon"):
        chain_check(0.0, (10,))
    with pytest.raises(ValueError, match="cells"):
        chain_transitions(1)
