"""Intervals: Student t, the two-way bootstrap over seeds x episodes, significance."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.core.statistics import (
    confidence_interval,
    crossed_bootstrap_interval,
    difference_sentence,
)


def test_t_interval_of_one_value_is_a_point() -> None:
    assert confidence_interval(np.array([3.0])) == (3.0, 0.0)
    mean, half = confidence_interval(np.array([1.0, 2.0, 3.0]))
    assert mean == 2.0 and half == pytest.approx(2.484, abs=1e-3)


def test_crossed_bootstrap_covers_the_true_mean_about_95_percent_of_the_time() -> None:
    generator = np.random.default_rng(0)
    covered = 0
    for _ in range(200):
        seed_effects = generator.normal(0, 1.0, (5, 1))
        values = 2.0 + seed_effects + generator.normal(0, 1.0, (5, 40))
        _, low, high = crossed_bootstrap_interval(values, generator, resamples=500)
        covered += low <= 2.0 <= high
    # a bootstrap over 5 seeds is a little narrow; it must still cover most of the time
    assert 0.8 <= covered / 200 <= 1.0


def test_the_interval_widens_with_the_spread_between_seeds() -> None:
    generator = np.random.default_rng(1)
    noise = generator.normal(0, 1.0, (3, 50))
    _, low, high = crossed_bootstrap_interval(noise, generator)
    spread = noise + np.array([[-5.0], [0.0], [5.0]])
    _, wide_low, wide_high = crossed_bootstrap_interval(spread, generator)
    assert wide_high - wide_low > 3 * (high - low)
    with pytest.raises(ValueError, match="seeds, episodes"):
        crossed_bootstrap_interval(np.zeros(4), generator)


def test_the_sentence_says_whether_the_interval_excludes_zero() -> None:
    assert "significant at the 5% level." in difference_sentence("A", "B", 2.0, 1.0, 3.0)
    assert "not significant" in difference_sentence("A", "B", 0.5, -1.0, 2.0)
