"""The Abbeel & Ng gridworld: moves, slips, macrocell features and the hidden sparse reward."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.tabular.gridworld import (
    MOVES,
    GridWorldConfig,
    grid_successors,
    gridworld,
    macrocell_features,
    slippery_transitions,
)

UP, DOWN, LEFT, RIGHT, STAY = range(5)


def test_docstring_example_sizes() -> None:
    mdp = gridworld(size=8, slip=0.3, macrocells=4)
    assert (mdp.num_states, mdp.num_actions, mdp.num_features) == (64, 5, 16)
    assert mdp.layout == (8, 8)
    assert len(MOVES) == 5


def test_moves_go_to_the_neighbouring_cell_and_walls_leave_the_agent_in_place() -> None:
    size = 4
    successors = grid_successors(size)
    # interior cell (1, 2) = state 6
    assert successors[6].tolist() == [2, 10, 5, 7, 6]
    # top-left corner: up and left hit walls
    assert successors[0].tolist() == [0, 4, 0, 1, 0]
    # bottom-right corner (3, 3) = state 15: down and right hit walls
    assert successors[15].tolist() == [11, 15, 14, 15, 15]


def test_without_slip_the_gridworld_is_deterministic() -> None:
    mdp = gridworld(size=5, slip=0.0, macrocells=5)
    assert mdp.is_deterministic
    np.testing.assert_array_equal(mdp.successors, grid_successors(5))


@pytest.mark.parametrize("slip", [0.0, 0.3, 1.0])
def test_transition_rows_are_distributions(slip: float) -> None:
    matrix = slippery_transitions(grid_successors(6), slip)
    sums = np.asarray(matrix.sum(axis=1)).ravel()
    np.testing.assert_allclose(sums, 1.0, atol=1e-12)
    assert np.all(matrix.data >= 0)


def test_slip_replaces_the_intended_move_by_a_uniformly_random_one() -> None:
    slip = 0.3
    mdp = gridworld(size=4, slip=slip, macrocells=2)
    dense = mdp.transitions.toarray().reshape(16, 5, 16)
    # interior state 6, action right: intended 7 with 1 - slip + slip / 5, each other move slip/5
    expected = np.zeros(16)
    expected[[2, 10, 5, 7, 6]] = slip / 5
    expected[7] += 1 - slip
    np.testing.assert_allclose(dense[6, RIGHT], expected, atol=1e-12)
    # corner 0, action up: up, left and stay all leave the agent at 0 (3 of 5 random moves)
    expected = np.zeros(16)
    expected[0] = 1 - slip + 3 * slip / 5
    expected[4] = expected[1] = slip / 5
    np.testing.assert_allclose(dense[0, UP], expected, atol=1e-12)


def test_macrocell_features_are_one_hot_square_blocks() -> None:
    features = macrocell_features(8, 4)
    assert features.shape == (64, 16)
    np.testing.assert_array_equal(features.sum(axis=1), 1.0)
    np.testing.assert_array_equal(features.sum(axis=0), 4.0)  # 2 x 2 cells per macrocell
    rows, cols = np.divmod(np.arange(64), 8)
    np.testing.assert_array_equal(features.argmax(axis=1), (rows // 2) * 4 + cols // 2)


def test_true_reward_is_linear_in_the_features_non_negative_with_maximum_one() -> None:
    mdp = gridworld(size=8, macrocells=4, reward_density=0.2)
    assert mdp.reward is not None
    weights = np.linalg.lstsq(mdp.features, mdp.reward, rcond=None)[0]
    np.testing.assert_allclose(mdp.features @ weights, mdp.reward, atol=1e-12)
    assert weights.min() >= -1e-12
    assert weights.max() == pytest.approx(1.0)


def test_reward_is_a_function_of_the_reward_seed() -> None:
    first = gridworld(size=8, macrocells=4, reward_density=0.5, reward_seed=3).reward
    again = gridworld(size=8, macrocells=4, reward_density=0.5, reward_seed=3).reward
    other = gridworld(size=8, macrocells=4, reward_density=0.5, reward_seed=4).reward
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


def test_initial_distribution_is_uniform_or_the_top_left_corner() -> None:
    np.testing.assert_allclose(gridworld(size=4, macrocells=2).initial_distribution, 1 / 16)
    corner = gridworld(size=4, macrocells=2, initial="corner").initial_distribution
    np.testing.assert_array_equal(corner, np.eye(16)[0])


def test_horizon_and_discount_are_passed_to_the_mdp() -> None:
    assert gridworld(size=4, macrocells=2, horizon=7).horizon == 7
    infinite = gridworld(size=4, macrocells=2, horizon=None, discount=0.9)
    assert infinite.horizon is None and infinite.discount == 0.9
    with pytest.raises(ValueError, match="horizon=None"):
        gridworld(size=4, macrocells=2, horizon=None)


@pytest.mark.parametrize(("overrides", "message"), [
    ({"size": 0}, "size: expected >= 1"),
    ({"slip": 1.5}, r"slip: expected a probability in \[0, 1\], got 1.5"),
    ({"size": 4, "macrocells": 5}, r"macrocells: expected 1 <= macrocells <= size = 4"),
    ({"reward_density": 0.0}, r"reward_density: expected a value in \(0, 1\]"),
])
def test_config_rejects_invalid_settings(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GridWorldConfig(**overrides)  # type: ignore[arg-type]


def test_config_and_keyword_overrides_are_exclusive() -> None:
    with pytest.raises(TypeError, match="not both"):
        gridworld(GridWorldConfig(size=4, macrocells=2), slip=0.1)
    mdp = gridworld(GridWorldConfig(size=4, macrocells=2))
    assert mdp.num_states == 16
