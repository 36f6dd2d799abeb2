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
