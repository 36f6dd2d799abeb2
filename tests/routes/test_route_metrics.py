"""The route table's metrics on hand-made routes."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.routes.metrics import matched_share, score_routes, wilson_interval

LENGTH = np.array([100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0])


def test_matching_counts_the_shared_distance_between_the_endpoints() -> None:
    demo = [0, 1, 2, 3, 6]  # inner segments 1, 2, 3: 900 m
    assert matched_share(LENGTH, demo, demo) == 1.0
    assert matched_share(LENGTH, demo, [0, 1, 4, 5, 6]) == pytest.approx(200 / 900)
    assert matched_share(LENGTH, demo, [0, 3, 2, 6]) == pytest.approx(700 / 900)
    assert matched_share(LENGTH, demo, [0, 6]) == 0.0  # endpoints are not counted
    with pytest.raises(ValueError, match="predicted: expected a route from segment 0 to 6"):
        matched_share(LENGTH, demo, [1, 2, 6])
    with pytest.raises(ValueError, match="demonstrated: expected a route of >= 3"):
        matched_share(LENGTH, [0, 6], [0, 6])


def test_the_table_row_and_its_intervals() -> None:
    demos = [np.array([0, 1, 2, 3, 6])] * 4
    predicted = [np.array([0, 1, 2, 3, 6]), np.array([0, 1, 4, 5, 6]),
                 np.array([0, 3, 2, 6]), np.array([0, 1, 2, 5, 6])]
    scores = score_routes(LENGTH, demos, predicted, log_probs=np.array([-1.0, -2, -3, -4]))
    shares = 100 * np.array([1.0, 200 / 900, 700 / 900, 500 / 900])
    assert scores.matching == pytest.approx(shares.mean())
    assert scores.above_90 == 25.0 and scores.trips == 4
    low, high = scores.above_90_interval
    assert 0 < low < 25 < high < 100
    assert scores.log_prob == -2.5 and scores.log_prob_ci95 == pytest.approx(
        3.182446 * np.std([1, 2, 3, 4], ddof=1) / 2, rel=1e-5)
    assert score_routes(LENGTH, demos[:1], predicted[:1]).log_prob is None
    with pytest.raises(ValueError, match="expected one route per demonstrated trip"):
        score_routes(LENGTH, demos, predicted[:2])


def test_wilson_interval_matches_its_formula_and_one_trip_has_no_spread() -> None:
    low, high = wilson_interval(8, 10)
    assert (low, high) == pytest.approx((0.4902, 0.9433), abs=1e-4)
    one = score_routes(LENGTH, [np.array([0, 1, 2, 3, 6])], [np.array([0, 1, 4, 5, 6])],
                       log_probs=np.array([-3.0]))
    assert (one.matching, one.matching_ci95) == (pytest.approx(100 * 200 / 900), 0.0)
    assert (one.log_prob, one.log_prob_ci95) == (-3.0, 0.0)
