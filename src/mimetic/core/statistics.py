"""Intervals and significance for the figures mimetic reports.

Every "significant" in a mimetic report is decided here, the same way:

* :func:`seed_interval` of a ``(seeds, episodes)`` array of scores (each training seed scored
  on the same paired test episodes) is a Student-t interval over the per-seed means, with
  ``seeds - 1`` degrees of freedom. Training seeds are the unit that is replicated: episodes
  of one seed share its weights, so they are not independent draws of the method's score,
  and an interval that resamples them as if they were (the two-way bootstrap,
  :func:`crossed_bootstrap_interval`) covers a nominal 95% only ~77% of the time at 3 seeds
  when seeds differ more than episodes do. The t interval over seed means is exact for
  normal seed means whatever the split of variance (tested: coverage >= 0.93 at 3, 5 and 10
  seeds, seed- or episode-dominated, Bernoulli success).
* :func:`compare` turns paired differences ``a - b`` (same seeds, same episodes) into
  :class:`Comparison` s: the interval above, a two-sided paired t-test over the seeds, and
  Holm's step-down adjustment (Holm 1979) over the family of pairs a table's order rests
  on, so a table of many pairs does not claim orders by chance.
* No significance is claimed from fewer than :data:`MIN_SEEDS` seeds: with two, a t
  interval has one degree of freedom and is wide; with one it does not exist.

The bootstrap stays as a secondary column where a report wants one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as scipy_stats

MIN_SEEDS = 3
"""Fewest training seeds from which a difference may be called significant."""


def confidence_interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """``(mean, half-width)`` of a Student-t interval (half-width 0 for one value)."""
    values = np.asarray(values, dtype=np.float64)
    mean = float(values.mean())
    if values.size < 2:
        return mean, 0.0
    half = float(scipy_stats.t.ppf(0.5 + level / 2, values.size - 1)
                 * values.std(ddof=1) / np.sqrt(values.size))
    return mean, half


def seed_means(scores: np.ndarray) -> np.ndarray:
    """Per-seed means ``(S,)`` of ``(S, E)`` scores (a ``(S,)`` array is taken as the means
    already); NaN anywhere is an error naming the seed."""
    values = np.asarray(scores, dtype=np.float64)
    if values.ndim not in (1, 2) or values.size == 0:
        raise ValueError(f"scores: expected a non-empty (seeds, episodes) or (seeds,) array, "
                         f"got shape {values.shape}")
    bad = np.flatnonzero(~np.isfinite(values.reshape(len(values), -1)).all(axis=1))
    if bad.size:
        raise ValueError(f"scores: seed {int(bad[0])} holds NaN or infinite values")
    return values if values.ndim == 1 else values.mean(axis=1)


@dataclass(frozen=True)
class SeedInterval:
    """A mean over training seeds with its Student-t interval over the per-seed means."""

    mean: float
    low: float
    high: float
    seeds: int
    """Training seeds the interval is over (``seeds - 1`` degrees of freedom)."""
    episodes: int
    """Episodes per seed the per-seed means are over (1 for per-seed values)."""
    level: float = 0.95

    @property
    def claimable(self) -> bool:
        """Enough seeds for a significance claim (:data:`MIN_SEEDS`)."""
        return self.seeds >= MIN_SEEDS

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0

    def to_json(self) -> dict[str, float]:
        """``{"mean", "low", "high", "seeds", "episodes"}`` (what summaries store)."""
        return {"mean": self.mean, "low": self.low, "high": self.high,
                "seeds": self.seeds, "episodes": self.episodes}


def seed_interval(scores: np.ndarray, level: float = 0.95) -> SeedInterval:
    """Student-t interval over the per-seed means of ``scores`` ``(S, E)`` (or ``(S,)``
    per-seed values), ``S - 1`` degrees of freedom; with one seed the interval is the point
    itself (and :attr:`SeedInterval.claimable` is false)."""
    values = np.asarray(scores, dtype=np.float64)
    means = seed_means(values)
    mean, half = confidence_interval(means, level)
    return SeedInterval(mean, mean - half, mean + half, int(means.size),
                        int(values.shape[1]) if values.ndim == 2 else 1, level)


def paired_p_value(differences: np.ndarray) -> float:
    """Two-sided p-value of a one-sample t-test that the per-seed means of ``differences``
    ``(S, E)`` (or ``(S,)``) are centred on 0; 1 for fewer than two seeds. Seeds that all
    differ by the same non-zero amount give 0."""
    means = seed_means(differences)
    if means.size < 2:
        return 1.0
    spread = float(means.std(ddof=1))
    centre = float(means.mean())
    if spread == 0.0:
        return 1.0 if centre == 0.0 else 0.0
    t = centre / (spread / np.sqrt(means.size))
    return float(2.0 * scipy_stats.t.sf(abs(t), means.size - 1))


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's (1979) step-down adjusted p-values: sorted ascending, the ``i``-th (0-based)
    of ``m`` is multiplied by ``m - i``, made monotone, capped at 1. Rejecting where the
    adjusted value is below ``alpha`` controls the family-wise error rate at ``alpha``."""
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1 or np.any((p < 0) | (p > 1)) or np.any(np.isnan(p)):
        raise ValueError(f"p_values: expected a list of probabilities, got {p_values}")
    order = np.argsort(p, kind="stable")
    scaled = p[order] * (p.size - np.arange(p.size))
    adjusted = np.minimum(np.maximum.accumulate(scaled), 1.0)
    out = np.empty_like(p)
    out[order] = adjusted
    return out


def signed(value: float) -> str:
    """A signed figure with as many decimals as its size asks (``+9281.6``, ``-0.75``,
    ``+0.0123``), never in exponent notation above 1e-4."""
    size = abs(value)
    if size >= 100:
        return f"{value:+.1f}"
    if size >= 1:
        return f"{value:+.2f}"
    if size >= 1e-4 or size == 0:
        return f"{value:+.3g}" if size else "+0"
    return f"{value:+.2e}"


@dataclass(frozen=True)
class Comparison:
    """``a - b`` paired over seeds (and episodes), within a family of comparisons."""

    a: str
    b: str
    interval: SeedInterval
    """The mean difference and its Student-t interval over seeds."""
    p_value: float
    """Two-sided paired t-test over the seeds."""
    p_adjusted: float
    """Holm-adjusted over the ``family`` comparisons the table's claims rest on."""
    family: int
    what: str = "score"
    alpha: float = 0.05

    @property
    def significant(self) -> bool:
        """Holm-adjusted p below alpha, from at least :data:`MIN_SEEDS` seeds."""
        return self.interval.claimable and self.p_adjusted < self.alpha

    @property
    def verdict(self) -> str:
        if not self.interval.claimable:
            return f"not claimed (fewer than {MIN_SEEDS} seeds)"
        return "significant" if self.significant else "not significant"

    def sentence(self) -> str:
        """One sentence: the difference, its interval, the test and the verdict."""
        i = self.interval
        text = (f"{self.a} minus {self.b} ({self.what}): {signed(i.mean)}, {i.level:.0%} "
                f"interval [{signed(i.low)}, {signed(i.high)}] over {i.seeds} seed"
                f"{'s' if i.seeds != 1 else ''} (Student t)")
        if not i.claimable:
            return f"{text}: no significance claimed from fewer than {MIN_SEEDS} seeds."
        adjust = (f"Holm-adjusted p = {self.p_adjusted:.3g} over {self.family} comparisons"
                  if self.family > 1 else f"p = {self.p_value:.3g}")
        return f"{text}; {adjust}: {self.verdict} at the {self.alpha:.0%} level."

    def to_json(self) -> dict[str, Any]:
        return {"a": self.a, "b": self.b, **self.interval.to_json(),
                "p_value": self.p_value, "p_holm": self.p_adjusted, "family": self.family,
                "significant": self.significant, "verdict": self.verdict,
                "sentence": self.sentence()}


def compare(differences: Mapping[tuple[str, str], np.ndarray], what: str = "score",
            level: float = 0.95, alpha: float = 0.05) -> list[Comparison]:
    """One :class:`Comparison` per ``(a, b) -> a - b`` array ``(S, E)`` (or ``(S,)``), the
    p-values Holm-adjusted over all of them (one family: the pairs one table's order rests
    on)."""
    if not differences:
        return []
    intervals = {pair: seed_interval(values, level) for pair, values in differences.items()}
    p_values = [paired_p_value(values) for values in differences.values()]
    adjusted = holm(p_values)
    return [Comparison(a, b, intervals[(a, b)], p, float(q), len(differences), what, alpha)
            for (a, b), p, q in zip(differences, p_values, adjusted, strict=True)]


def crossed_bootstrap_interval(values: np.ndarray, generator: np.random.Generator,
                               level: float = 0.95, resamples: int = 4000
                               ) -> tuple[float, float, float]:
    """``(mean, low, high)`` of the grand mean of ``values`` ``(S, E)``: ``S`` training seeds
    each scored on the same ``E`` paired episodes. Seeds and episodes are resampled
    independently (a two-way bootstrap). A secondary figure only: with few seeds it
    under-covers (see the module docstring); :func:`seed_interval` decides significance."""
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


def interval_summary(values: np.ndarray, generator: np.random.Generator | None = None
                     ) -> dict[str, float]:
    """What a summary stores for a ``(S, E)`` score: the seed interval (``mean``, ``low``,
    ``high``, ``seeds``, ``episodes``) and, given a generator, the two-way bootstrap as a
    secondary ``bootstrap_low`` / ``bootstrap_high``."""
    out = seed_interval(values).to_json()
    if generator is not None and np.asarray(values).ndim == 2:
        _, low, high = crossed_bootstrap_interval(values, generator)
        out |= {"bootstrap_low": low, "bootstrap_high": high}
    return out


def growth_exponent(sizes: Any, values: Any) -> float:
    """The exponent ``k`` of a power law ``values ~ sizes^k``: the least-squares slope of
    ``log values`` on ``log sizes`` (both must be positive)."""
    return float(np.polyfit(np.log(np.asarray(sizes, dtype=np.float64)),
                            np.log(np.asarray(values, dtype=np.float64)), 1)[0])
