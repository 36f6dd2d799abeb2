"""Distances between trajectories: RMSE on a common time grid and dynamic time warping.

DTW (Sakoe & Chiba 1978) aligns two paths monotonically and sums the Euclidean distances of
aligned points; it measures shape regardless of timing. It is computed here by anti-diagonals,
so each of the ``n + m - 1`` sweeps is one vectorised NumPy step.
"""

from __future__ import annotations

import numpy as np


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """``sqrt(mean_t ||a_t - b_t||^2)`` of two ``(T, D)`` paths on the same grid."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paths: expected equal shapes, got {a.shape} and {b.shape}")
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


def dtw_distance(a: np.ndarray, b: np.ndarray, normalise: bool = True) -> float:
    """Dynamic-time-warping distance of ``(n, D)`` and ``(m, D)`` paths.

    Args:
        normalise: divide by ``n + m`` (the longest warping path), so paths sampled more
            densely do not score worse.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"paths: expected (n, D) and (m, D), got {a.shape} and {b.shape}")
    n, m = a.shape[0], b.shape[0]
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=-1))
    total = np.full((n + 1, m + 1), np.inf)
    total[0, 0] = 0.0
    for k in range(2, n + m + 1):  # cells (i, j), 1-based, with i + j = k
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        j = k - i
        best = np.minimum(np.minimum(total[i - 1, j], total[i, j - 1]), total[i - 1, j - 1])
        total[i, j] = cost[i - 1, j - 1] + best
    distance = float(total[n, m])
    return distance / (n + m) if normalise else distance
