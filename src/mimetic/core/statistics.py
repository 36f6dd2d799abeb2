"""Intervals for the figures mimetic reports."""

from __future__ import annotations

import numpy as np
from scipy import stats as scipy_stats


def confidence_interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """``(mean, half-width)`` of a Student-t interval (half-width 0 for one value)."""
    values = np.asarray(values, dtype=np.float64)
    mean = float(values.mean())
    if values.size < 2:
        return mean, 0.0
    half = float(scipy_stats.t.ppf(0.5 + level / 2, values.size - 1)
                 * values.std(ddof=1) / np.sqrt(values.size))
    return mean, half


def crossed_bootstrap_interval(values: np.ndarray, generator: np.random.Generator,
                               level: float = 0.95, resamples: int = 4000
                               ) -> tuple[float, float, float]:
    """``(mean, low, high)`` of the grand mean of ``values`` ``(S, E)``: ``S`` training seeds
    each scored on the same ``E`` paired episodes. Seeds and episodes are resampled
    independently (a two-way bootstrap), so the interval covers both sources of variation;
    pass paired differences to compare two methods."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.size == 0:
        raise ValueError(f"values: expected a non-empty (seeds, episodes) array, got shape "
                         f"{values.shape}")
    seeds, episodes = values.shape
    rows = generator.integers(0, seeds, size=(resamples, seeds))
    columns = generator.integers(0, episodes, size=(resamples, episodes))
    means = values[rows[:, :, None], columns[:, None, :]].mean(axis=(1, 2))
    low, high = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(values.mean()), float(low), float(high)


def crossed_bootstrap_summary(values: np.ndarray, generator: np.random.Generator
                              ) -> dict[str, float]:
    """:func:`crossed_bootstrap_interval` as ``{"mean", "low", "high"}`` (what summaries
    store)."""
    mean, low, high = crossed_bootstrap_interval(values, generator)
    return {"mean": mean, "low": low, "high": high}


def difference_sentence(name_a: str, name_b: str, mean: float, low: float, high: float,
                        what: str = "cost", level: float = 0.95) -> str:
    """One sentence on whether ``a - b`` (with its interval) differs from 0."""
    verdict = ("significant" if low > 0 or high < 0 else "not significant")
    return (f"{name_a} minus {name_b} ({what}): {mean:+.2f}, {level:.0%} interval "
            f"[{low:+.2f}, {high:+.2f}]: {verdict} at the {1 - level:.0%} level"
            f"{'' if verdict == 'significant' else ' (the interval contains 0)'}.")
