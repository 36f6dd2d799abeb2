"""RMSE and DTW on paths whose distances are known."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.dmp.metrics import dtw_distance, rmse


def _reference_dtw(a: np.ndarray, b: np.ndarray) -> float:
    n, m = len(a), len(b)
    total = np.full((n + 1, m + 1), np.inf)
    total[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            total[i, j] = np.linalg.norm(a[i - 1] - b[j - 1]) + min(
                total[i - 1, j], total[i, j - 1], total[i - 1, j - 1])
    return float(total[n, m])


def test_dtw_matches_the_textbook_recursion() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(13, 2)), rng.normal(size=(9, 2))
    assert dtw_distance(a, b, normalise=False) == pytest.approx(_reference_dtw(a, b))


def test_dtw_ignores_timing_but_rmse_does_not() -> None:
    t = np.linspace(0.0, 1.0, 200)
    path = np.stack([np.cos(np.pi * t), np.sin(np.pi * t)], axis=1)
    warped = np.stack([np.cos(np.pi * t**2), np.sin(np.pi * t**2)], axis=1)
    assert dtw_distance(path, warped) < 0.01
    assert rmse(path, warped) > 0.2
    assert dtw_distance(path, path) == 0.0 and rmse(path, path) == 0.0


def test_shape_mismatches_are_rejected() -> None:
    with pytest.raises(ValueError, match="expected equal shapes"):
        rmse(np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"expected \(n, D\) and \(m, D\)"):
        dtw_distance(np.zeros((3, 2)), np.zeros((3, 3)))
