"""Intervals: the Student-t interval over seed means covers, Holm's adjustment, the two-way
bootstrap as a secondary figure, and no significance from fewer than 3 seeds."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.core.statistics import (
    MIN_SEEDS,
    compare,
    confidence_interval,
    crossed_bootstrap_interval,
    holm,
    interval_summary,
    paired_p_value,
    seed_interval,
)

STUDIES = 2000
EPISODES = 50


def _simulated(kind: str, seeds: int, generator: np.random.Generator
               ) -> tuple[np.ndarray, float]:
    """``STUDIES`` simulated (seeds, episodes) score arrays and the true mean."""
    shape = (STUDIES, seeds, 1)
    if kind == "seed-dominated":
        return 1.0 + generator.normal(0, 1.0, shape) + generator.normal(
            0, 0.3, (STUDIES, seeds, EPISODES)), 1.0
    if kind == "episode-dominated":
        return 1.0 + generator.normal(0, 0.05, shape) + generator.normal(
            0, 1.0, (STUDIES, seeds, EPISODES)), 1.0
    # Bernoulli success: each seed's success probability varies around 0.6
    rates = np.clip(0.6 + generator.normal(0, 0.1, shape), 0.0, 1.0)
    truth = float(np.clip(0.6 + generator.normal(0, 0.1, 2_000_000), 0, 1).mean())
    return (generator.random((STUDIES, seeds, EPISODES)) < rates).astype(float), truth


def _coverage(values: np.ndarray, truth: float) -> float:
    covered = 0
    for study in values:
        interval = seed_interval(study)
        covered += interval.low <= truth <= interval.high
    return covered / len(values)


@pytest.mark.parametrize("kind", ["seed-dominated", "episode-dominated", "bernoulli"])
@pytest.mark.parametrize("seeds", [3, 5, 10])
def test_the_seed_interval_covers_at_least_93_percent(kind: str, seeds: int) -> None:
    generator = np.random.default_rng(12345 + seeds)
    values, truth = _simulated(kind, seeds, generator)
    assert _coverage(values, truth) >= 0.93


def test_the_two_way_bootstrap_under_covers_when_seeds_dominate() -> None:
    """Why it is no longer what decides significance (a check that the simulation above can
    tell a covering interval from one that is not)."""
    generator = np.random.default_rng(7)
    values, truth = _simulated("seed-dominated", 3, generator)
    covered = 0
    for study in values[:400]:
        _, low, high = crossed_bootstrap_interval(study, generator, resamples=400)
        covered += low <= truth <= high
    assert covered / 400 < 0.85


def test_the_seed_interval_is_the_t_interval_of_the_seed_means() -> None:
    scores = np.array([[1.0, 3.0], [2.0, 4.0], [6.0, 8.0]])  # seed means 2, 3, 7
    interval = seed_interval(scores)
    mean, half = confidence_interval(np.array([2.0, 3.0, 7.0]))
    assert (interval.mean, interval.low, interval.high) == pytest.approx(
        (mean, mean - half, mean + half))
    assert interval.seeds == 3 and interval.episodes == 2
    with pytest.raises(ValueError, match="seed 1"):
        seed_interval(np.array([[1.0], [np.nan]]))


def test_t_interval_of_one_value_is_a_point() -> None:
    assert confidence_interval(np.array([3.0])) == (3.0, 0.0)
    mean, half = confidence_interval(np.array([1.0, 2.0, 3.0]))
    assert mean == 2.0 and half == pytest.approx(2.484, abs=1e-3)


def test_holm_matches_the_step_down_procedure() -> None:
    # sorted p: 0.01, 0.02, 0.03, 0.5 -> 0.04, 0.06, 0.06 (monotone), 0.5
    adjusted = holm([0.03, 0.5, 0.01, 0.02])
    assert adjusted == pytest.approx([0.06, 0.5, 0.04, 0.06])
    assert holm([0.9, 0.8]) == pytest.approx([1.0, 1.0])
    with pytest.raises(ValueError):
        holm([0.1, 1.5])


def test_holm_withdraws_a_claim_that_one_test_alone_would_make() -> None:
    generator = np.random.default_rng(3)
    strong = 0.5 + generator.normal(0, 0.05, (5, 20))
    weak = 0.04 + generator.normal(0, 0.05, (5, 1)) + generator.normal(0, 0.01, (5, 20))
    alone = compare({("A", "B"): weak})[0]
    assert alone.family == 1
    together = compare({("A", "B"): weak, **{(f"C{k}", "D"): strong for k in range(9)}})
    assert together[0].family == 10
    assert together[0].p_adjusted >= alone.p_adjusted
    assert all(c.significant for c in together[1:])


def test_no_significance_from_fewer_than_three_seeds() -> None:
    huge = np.full((2, 50), 10.0) + np.arange(2)[:, None]
    (comparison,) = compare({("A", "B"): huge}, what="return")
    assert not comparison.significant
    assert "fewer than 3 seeds" in comparison.sentence()
    (three,) = compare({("A", "B"): np.vstack([huge, huge[:1] + 0.5])}, what="return")
    assert MIN_SEEDS == 3 and three.significant
    assert "significant at the 5% level" in three.sentence()
    assert "not" not in three.verdict


def test_the_paired_test_is_two_sided_and_centred() -> None:
    generator = np.random.default_rng(0)
    null = [paired_p_value(generator.normal(0, 1, (5, 10))) for _ in range(2000)]
    assert 0.03 <= np.mean(np.array(null) < 0.05) <= 0.07
    assert paired_p_value(np.ones((3, 4))) == 0.0
    assert paired_p_value(np.zeros((3, 4))) == 1.0


def test_the_summary_keeps_the_bootstrap_as_a_secondary_column() -> None:
    generator = np.random.default_rng(1)
    summary = interval_summary(generator.normal(0, 1, (3, 50)), generator)
    assert {"mean", "low", "high", "seeds", "bootstrap_low", "bootstrap_high"} <= set(summary)
    assert summary["seeds"] == 3
