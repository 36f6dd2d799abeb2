import numpy as np
import pytest

from mimetic.tabular.gridworld import grid_successors
from mimetic.tabular.objectworld import (
    ObjectPlacement,
    ObjectWorldConfig,
    continuous_features,
    discrete_features,
    objectworld,
    objectworld_reward,
    place_objects,
)


def cell(row: int, col: int, size: int) -> int:
    return row * size + col


def hand_placed(size: int, objects: list[tuple[int, int, int, int]]) -> ObjectPlacement:
    """Objects as ``(row, col, outer, inner)``."""
    table = np.array(objects, dtype=np.int64)
    return ObjectPlacement(positions=table[:, 0] * size + table[:, 1], outer=table[:, 2],
                           inner=table[:, 3])


@pytest.mark.parametrize(("features", "num_colours", "num_features"), [
    ("discrete", 2, 2 * 2 * 8), ("continuous", 2, 2 * 2), ("discrete", 3, 2 * 3 * 8),
    ("continuous", 3, 2 * 3)])
def test_objectworld_has_grid_states_five_actions_and_2c_or_2cn_features(
        features: str, num_colours: int, num_features: int) -> None:
    mdp = objectworld(size=8, num_objects=10, num_colours=num_colours, features=features)
    assert (mdp.num_states, mdp.num_actions, mdp.num_features) == (64, 5, num_features)
    assert mdp.layout == (8, 8)
    assert mdp.horizon == 32
    assert mdp.name == "objectworld-8x8"
    assert mdp.reward is not None and mdp.reward.shape == (64,)
    np.testing.assert_allclose(mdp.initial_distribution, np.full(64, 1 / 64))


def test_transitions_slip_to_a_uniformly_random_move() -> None:
    mdp = objectworld(size=5, num_objects=3, slip=0.3)
    dense = mdp.transitions.toarray().reshape(25, 5, 25)
    successors = grid_successors(5)
    centre = cell(2, 2, 5)
    for action in range(5):
        assert dense[centre, action, successors[centre, action]] == pytest.approx(0.7 + 0.06)
    np.testing.assert_allclose(dense.sum(axis=2), 1.0)


def test_reward_is_minus_one_zero_or_one_and_follows_the_placed_objects() -> None:
    config = ObjectWorldConfig(size=12, num_objects=14, seed=3)
    mdp = objectworld(config)
    assert mdp.reward is not None
    assert set(np.unique(mdp.reward)) <= {-1.0, 0.0, 1.0}
    np.testing.assert_array_equal(mdp.reward, objectworld_reward(12, place_objects(config)))


def test_reward_rule_on_hand_placed_objects_uses_euclidean_distance() -> None:
    size = 10
    # outer colour 0 at (2, 2), outer colour 1 at (2, 5), a distractor (outer colour 2) at (8, 8)
    objects = hand_placed(size, [(2, 2, 0, 1), (2, 5, 1, 0), (8, 8, 2, 0)])
    reward = objectworld_reward(size, objects)
    expected = {
        (2, 2): -1.0,  # d0 = 0, d1 = 3 > 2
        (2, 3): 1.0,   # d0 = 1, d1 = 2
        (2, 4): 1.0,   # d0 = 2, d1 = 1
        (2, 5): 1.0,   # d0 = 3 (inclusive), d1 = 0
        (2, 6): 0.0,   # d0 = 4 > 3, however near colour 1
        (4, 4): -1.0,  # d0 = sqrt(8) ~ 2.83 (Manhattan would say 4), d1 = sqrt(5) > 2
        (5, 2): -1.0,  # d0 = 3
        (5, 3): 0.0,   # d0 = sqrt(10) ~ 3.16 (Chebyshev would say 3)
        (8, 8): 0.0,   # outer colour 2 and inner colours are distractors
    }
    for (row, col), value in expected.items():
        assert reward[cell(row, col, size)] == value, (row, col)


def test_continuous_features_are_nearest_distances_outer_then_inner() -> None:
    size = 3
    objects = hand_placed(size, [(0, 0, 0, 1), (2, 2, 1, 1)])  # no object has inner colour 0
    features = continuous_features(size, objects, num_colours=2)
    absent = 3 * np.sqrt(2)
    np.testing.assert_allclose(features[cell(0, 0, size)], [0, np.sqrt(8), absent, 0])
    np.testing.assert_allclose(features[cell(0, 2, size)], [2, 2, absent, 2])
    np.testing.assert_allclose(features[cell(1, 1, size)],
                               [np.sqrt(2), np.sqrt(2), absent, np.sqrt(2)])


def test_discrete_features_indicate_distance_below_each_threshold() -> None:
    size = 3
    objects = hand_placed(size, [(0, 0, 0, 1), (2, 2, 1, 1)])
    features = discrete_features(size, objects, num_colours=2)
    assert features.shape == (9, 2 * 2 * 3)
    # blocks of N = 3 thresholds d = 1, 2, 3: outer 0, outer 1, inner 0, inner 1
    np.testing.assert_array_equal(features[cell(0, 0, size)],
                                  [1, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(features[cell(1, 1, size)],
                                  [0, 1, 1, 0, 1, 1, 0, 0, 0, 0, 1, 1])
    np.testing.assert_array_equal(features[cell(0, 2, size)],
                                  [0, 0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 1])


@pytest.mark.parametrize("features", ["discrete", "continuous"])
def test_true_reward_is_not_linear_in_the_features(features: str) -> None:
    mdp = objectworld(size=10, num_objects=12, features=features)
    assert mdp.reward is not None
    design = np.column_stack([mdp.features, np.ones(mdp.num_states)])
    weights, *_ = np.linalg.lstsq(design, mdp.reward, rcond=None)
    assert np.max(np.abs(design @ weights - mdp.reward)) > 0.1


def test_placement_is_determined_by_the_seed() -> None:
    first = place_objects(ObjectWorldConfig(size=10, num_objects=20, seed=7))
    again = place_objects(ObjectWorldConfig(size=10, num_objects=20, seed=7))
    other = place_objects(ObjectWorldConfig(size=10, num_objects=20, seed=8))
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first.positions, other.positions)
    np.testing.assert_array_equal(objectworld(size=10, num_objects=20, seed=7).features,
                                  objectworld(size=10, num_objects=20, seed=7).features)


def test_objects_sit_on_distinct_cells_with_colours_in_range() -> None:
    objects = place_objects(ObjectWorldConfig(size=4, num_objects=16, num_colours=3))
    assert sorted(objects.positions.tolist()) == list(range(16))
    for colours in (objects.outer, objects.inner):
        assert colours.shape == (16,) and colours.min() >= 0 and colours.max() < 3


@pytest.mark.parametrize(("field", "value"), [
    ("size", 0), ("num_objects", 0), ("num_objects", 17), ("num_colours", 1), ("slip", 1.5),
    ("features", "binary"), ("horizon", 0), ("discount", 0.0), ("discount", 1.5)])
def test_bad_config_values_raise_value_error_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"^{field}:"):
        ObjectWorldConfig(**{"size": 4, field: value})  # type: ignore[arg-type]


def test_infinite_horizon_needs_a_discount_below_one() -> None:
    with pytest.raises(ValueError, match=r"^discount:"):
        ObjectWorldConfig(horizon=None)
    assert objectworld(size=4, num_objects=2, horizon=None, discount=0.9).horizon is None


def test_builder_takes_a_config_or_overrides_not_both() -> None:
    with pytest.raises(TypeError):
        objectworld(ObjectWorldConfig(), size=4)
