"""Maximum margin planning: loss-augmented routes, the hinge objective, fitting."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.routes.features import time_based_theta
from mimetic.routes.max_margin import (
    MaxMarginConfig,
    fit_max_margin,
    hinge_objective,
    loss_augmented_route,
)
from mimetic.routes.metrics import matched_share, score_routes
from mimetic.routes.network import SEGMENT_FEATURES, synthetic_city
from mimetic.routes.trips import LOCAL, TripConfig, cheapest_routes, generate_trips, segment_graph


def predict(network, w, routes):  # type: ignore[no-untyped-def]
    graph = segment_graph(network, network.segment_features() @ w[:SEGMENT_FEATURES],
                          network.turn_features() @ w[SEGMENT_FEATURES:])
    return cheapest_routes(graph, np.array([r[0] for r in routes]),
                           np.array([r[-1] for r in routes]))


def test_the_margin_pushes_the_loss_augmented_route_off_the_demonstration() -> None:
    network = synthetic_city(rows=6, cols=6, seed=0).largest_strong_component()
    w = np.asarray(LOCAL.costs) + 0.01
    (route,) = generate_trips(network, TripConfig(trips=1, min_segments=8, noise=0.0))\
        .routes
    assert np.array_equal(loss_augmented_route(network, w, route, 0.0), route)
    far = loss_augmented_route(network, w, route, 100.0)
    assert far[0] == route[0] and far[-1] == route[-1]
    assert matched_share(network.length_m, route, far) < 0.5


def test_the_hinge_is_nonnegative_and_learning_lowers_it_and_raises_matching() -> None:
    network = synthetic_city(rows=7, cols=7, seed=1).largest_strong_component()
    trips = generate_trips(network, TripConfig(trips=200, min_segments=5, styles=(LOCAL,),
                                               style_shares=(1.0,), noise=0.2,
                                               train_share=0.5, seed=2))
    train, test = trips.split(True), trips.split(False)
    config = MaxMarginConfig(iterations=40, batch_trips=50)
    start = np.maximum(-time_based_theta(1.0), 1e-3)
    value, _ = hinge_objective(network, start, train, config)
    assert value >= 0
    result = fit_max_margin(network, train, config)
    assert hinge_objective(network, result.w, train, config)[0] < value
    before = score_routes(network.length_m, test, predict(network, start, test)).matching
    after = score_routes(network.length_m, test, predict(network, result.w, test)).matching
    assert after > before + 10  # percentage points
    with pytest.raises(ValueError, match="step_size, regularisation, margin"):
        MaxMarginConfig(margin=-1.0)
