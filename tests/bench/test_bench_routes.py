"""The route benchmark on a small synthetic city (figures not checked: they are timings)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mimetic.bench.routes import RoutesBenchConfig, growth_exponent, run


def test_growth_exponent_recovers_power_laws() -> None:
    sizes = np.array([100.0, 1000.0, 10000.0])
    assert growth_exponent(sizes, 2e-4 * sizes) == pytest.approx(1.0)
    assert growth_exponent(sizes, 1e-6 * sizes**1.5) == pytest.approx(1.5)


def test_bench_times_growing_sub_networks(tmp_path: Path) -> None:
    path = run(RoutesBenchConfig(network="synthetic", synthetic_size=12, fractions=(0.5, 1.0),
                                 trips=16, min_segments=4, repeats=1, out_root=str(tmp_path)))
    summary = json.loads((path / "summary.json").read_text())
    sizes = [row["segments"] for row in summary["rows"]]
    assert len(sizes) == 2 and sizes[0] < sizes[1]
    assert all(row["seconds_per_iteration"] > 0 for row in summary["rows"])
    assert np.isfinite(summary["growth_exponent"])
    with pytest.raises(ValueError, match="fractions: expected values in"):
        RoutesBenchConfig(fractions=(0.0, 1.0))
