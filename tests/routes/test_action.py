"""The action-based route model: cost-to-go, the turn likelihood's gradient, fitting."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from mimetic.routes.action import (
    MIN_COST,
    ActionRouteConfig,
    cost_to_go,
    edge_features,
    fit_action_model,
    most_probable_routes,
    turn_log_likelihood,
)
from mimetic.routes.features import route_features, time_based_theta
from mimetic.routes.network import SEGMENT_FEATURES, synthetic_city
from mimetic.routes.trips import HURRIED, TripConfig, cheapest_routes, generate_trips, segment_graph


def city():  # type: ignore[no-untyped-def]
    return synthetic_city(rows=6, cols=6, seed=3).largest_strong_component()


def graph_for(network, w):  # type: ignore[no-untyped-def]
    return segment_graph(network, network.segment_features() @ w[:SEGMENT_FEATURES],
                         network.turn_features() @ w[SEGMENT_FEATURES:])


def test_cost_to_go_and_its_features_follow_the_cheapest_route() -> None:
    network = city()
    w = np.asarray(HURRIED.costs) + 0.01
    features = edge_features(network)
    destination = 7
    values, to_go = cost_to_go(network, features @ w, destination, features)
    graph = graph_for(network, w)
    np.testing.assert_allclose(values, dijkstra(graph, indices=np.arange(
        network.num_segments))[:, destination])
    assert values[destination] == 0 and not to_go[destination].any()
    for origin in (0, 11, 30):
        (route,) = cheapest_routes(graph, np.array([origin]), np.array([destination]))
        assert route is not None
        np.testing.assert_allclose(to_go[origin], route_features(network, route), atol=1e-12)
        assert to_go[origin] @ w == pytest.approx(values[origin])


def test_the_gradient_matches_finite_differences() -> None:
    network = city()
    trips = generate_trips(network, TripConfig(trips=8, min_segments=5, seed=1))
    rng = np.random.default_rng(0)
    w = np.asarray(HURRIED.costs) + rng.uniform(0.05, 0.3, 22)  # no ties
    result = turn_log_likelihood(network, w, list(trips.routes))
    assert result.log_likelihood == pytest.approx(result.per_trip.mean())
    step = 1e-6
    for k in (2, 8, 11, 15, 18, 20):
        bump = np.eye(22)[k] * step
        up = turn_log_likelihood(network, w + bump, list(trips.routes)).log_likelihood
        down = turn_log_likelihood(network, w - bump, list(trips.routes)).log_likelihood
        assert (up - down) / (2 * step) == pytest.approx(result.gradient[k], rel=1e-4,
                                                         abs=1e-6)


def test_fitting_raises_held_out_likelihood_and_predicts_valid_routes() -> None:
    network = city()
    trips = generate_trips(network, TripConfig(trips=160, min_segments=5, noise=0.3,
                                               styles=(HURRIED,), style_shares=(1.0,),
                                               train_share=0.5, seed=2))
    train, test = trips.split(True), trips.split(False)
    result = fit_action_model(network, train, ActionRouteConfig(iterations=30,
                                                               batch_trips=40))
    assert np.all(result.w > 0)
    start = turn_log_likelihood(network, np.maximum(-time_based_theta(1.0), MIN_COST),
                                test).log_likelihood  # where the fit starts
    learned = turn_log_likelihood(network, result.w, test)
    assert learned.log_likelihood > start
    origins = np.array([r[0] for r in test])
    destinations = np.array([r[-1] for r in test])
    predicted = most_probable_routes(network, result.w, origins, destinations)
    scored = turn_log_likelihood(network, result.w, [p for p in predicted if p is not None])
    assert all(p is not None and p[0] == o and p[-1] == d
               for p, o, d in zip(predicted, origins, destinations, strict=True))
    # the most probable route is at least as likely as the demonstrated one
    assert np.all(scored.per_trip >= learned.per_trip - 1e-9)
    with pytest.raises(ValueError, match="iterations, batch_trips, learning_rate"):
        ActionRouteConfig(learning_rate=0)
