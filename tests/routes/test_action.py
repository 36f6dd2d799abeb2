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


def test_route_turns_match_turn_indices_and_name_a_broken_route() -> None:
    from mimetic.routes.features import route_turns, turn_indices

    network = city()
    trips = list(generate_trips(network, TripConfig(trips=15, min_segments=4, seed=8)).routes)
    turns, offsets = route_turns(network, trips)
    for k, route in enumerate(trips):
        np.testing.assert_array_equal(turns[offsets[k]:offsets[k + 1]],
                                      turn_indices(network, route))
    broken = [trips[0], np.array([trips[1][0], trips[1][0]])]  # no turn from a segment to itself
    with pytest.raises(ValueError, match=r"route 1, step 0: no turn from segment"):
        route_turns(network, broken)


def test_turn_log_probabilities_are_distributions_over_each_segments_turns() -> None:
    from mimetic.routes.action import turn_log_probabilities

    network = city()
    w = np.asarray(HURRIED.costs) + 0.01
    cost = edge_features(network) @ w
    values, _ = cost_to_go(network, cost, 9, None)
    log_p = turn_log_probabilities(network, cost, values)
    totals = np.bincount(network.turn_from, weights=np.exp(log_p),
                         minlength=network.num_segments)
    reaches = np.isfinite(values)
    np.testing.assert_allclose(totals[reaches & (np.arange(network.num_segments) != 9)], 1.0)


def test_scoring_in_one_pass_equals_the_separate_functions() -> None:
    from mimetic.routes.action import score_action_routes

    network = city()
    w = np.asarray(HURRIED.costs) + 0.05
    trips = list(generate_trips(network, TripConfig(trips=40, min_segments=4, seed=9)).routes)
    origins = np.array([r[0] for r in trips])
    destinations = np.array([r[-1] for r in trips])
    routes, log_probs = score_action_routes(network, w, origins, destinations, trips)
    assert log_probs is not None
    np.testing.assert_allclose(log_probs, turn_log_likelihood(network, w, trips).per_trip,
                               rtol=1e-12)
    for got, expected in zip(routes, most_probable_routes(network, w, origins, destinations),
                             strict=True):
        np.testing.assert_array_equal(got, expected)  # type: ignore[arg-type]
    skipped, again = score_action_routes(network, w, origins, destinations, trips,
                                         predict=False)
    assert all(r is None for r in skipped)
    np.testing.assert_array_equal(again, log_probs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"routes\[1\]: runs .*, the trip is"):
        score_action_routes(network, w, origins, destinations, [trips[0], *trips[2:], trips[2]])
    with pytest.raises(ValueError, match="routes: 39 routes for 40 trips"):
        score_action_routes(network, w, origins, destinations, trips[1:])
