"""The route table's metrics (Ziebart, Maas, Bagnell & Dey 2008, Table 1).

* **% matching**: the share of the demonstrated route's distance that the predicted route
  also drives, averaged over test trips. Both routes start on the trip's origin segment and
  end on its destination segment, which are given, so those two segments are left out of
  both the matched and the total distance.
* **% > 90% match**: the share of test trips whose matching is above 90%.
* **log prob**: the mean log-probability of the demonstrated routes under a probabilistic
  model (Action, MaxEnt).

Each is reported with a 95% interval: Student-t for means
(:func:`mimetic.core.statistics.confidence_interval`), Wilson for the share of trips.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from mimetic.core.statistics import confidence_interval


def matched_share(length_m: np.ndarray, demonstrated: Sequence[int] | np.ndarray,
                  predicted: Sequence[int] | np.ndarray) -> float:
    """Share of ``demonstrated``'s distance (between its endpoints) driven by ``predicted``."""
    demo = np.asarray(demonstrated, dtype=np.int64)
    pred = np.asarray(predicted, dtype=np.int64)
    if len(demo) < 3:
        raise ValueError(f"demonstrated: expected a route of >= 3 segments, got {len(demo)}")
    if len(pred) < 2 or pred[0] != demo[0] or pred[-1] != demo[-1]:
        raise ValueError(f"predicted: expected a route from segment {demo[0]} to {demo[-1]}, "
                         f"got {pred[:1].tolist()} ... {pred[-1:].tolist()}")
    inner = demo[1:-1]
    total = float(length_m[inner].sum())
    shared = float(length_m[inner[np.isin(inner, pred[1:-1])]].sum())
    return shared / total if total > 0 else 1.0


def wilson_interval(successes: int, trials: int, level: float = 0.95) -> tuple[float, float]:
    """``(low, high)`` Wilson score interval of a proportion."""
    if trials < 1:
        raise ValueError("trials: expected >= 1")
    z = stats.norm.ppf(0.5 + level / 2)
    p = successes / trials
    centre = (p + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials**2)) / (1 + z * z / trials)
    return float(centre - half), float(centre + half)


@dataclass(frozen=True)
class RouteScores:
    """One row of the table (percentages), with 95% intervals."""

    matching: float
    matching_ci95: float
    above_90: float
    above_90_interval: tuple[float, float]
    log_prob: float | None
    log_prob_ci95: float | None
    trips: int


def score_routes(length_m: np.ndarray, demonstrated: Sequence[np.ndarray],
                 predicted: Sequence[np.ndarray],
                 log_probs: np.ndarray | None = None) -> RouteScores:
    """The table's metrics over test trips (``log_probs``: per-trip, or None)."""
    if len(demonstrated) != len(predicted) or not demonstrated:
        raise ValueError(f"predicted: expected one route per demonstrated trip "
                         f"({len(demonstrated)}), got {len(predicted)}")
    shares = np.array([matched_share(length_m, d, p)
                       for d, p in zip(demonstrated, predicted, strict=True)])
    mean, half = confidence_interval(100.0 * shares)
    above = int(np.sum(shares > 0.9))
    low, high = wilson_interval(above, len(shares))
    log_mean = log_half = None
    if log_probs is not None:
        log_probs = np.asarray(log_probs, dtype=np.float64)
        if log_probs.shape != (len(demonstrated),):
            raise ValueError(f"log_probs: expected ({len(demonstrated)},), got "
                             f"{log_probs.shape}")
        log_mean, log_half = confidence_interval(log_probs)
    return RouteScores(matching=mean, matching_ci95=half, above_90=100.0 * above / len(shares),
                       above_90_interval=(100.0 * low, 100.0 * high), log_prob=log_mean,
                       log_prob_ci95=log_half, trips=len(shares))
