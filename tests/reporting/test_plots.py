"""Figures: each helper writes a PNG with something drawn on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.image import imread

from mimetic.reporting.plots import interval_plot


def test_interval_plot_draws_a_band_per_series(tmp_path: Path) -> None:
    path = interval_plot(tmp_path / "bands.png", {
        "a": ([2, 4, 8], [3.0, 2.0, 1.0], [2.5, 1.0, 0.5], [3.5, 3.0, 1.5]),
        "b": ([2, 4, 8], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0])},
        xlabel="demonstrations", ylabel="value difference", logx=True, title="t", note="n")
    image = imread(path)
    assert image.shape[0] > 100 and image.shape[1] > 100
    assert np.unique(image.reshape(-1, image.shape[-1]), axis=0).shape[0] > 10
