"""``mimetic bench routes``: seconds per MaxEnt gradient iteration on the road network.

For the full network and for sub-networks of increasing size (the largest strongly connected
part of the segments within a radius of the city centre) it times one MaxEnt gradient
iteration -- building ``M`` and the sparse LU of ``I - M``, then the per-destination backward
and forward passes batched over destinations -- for the same number of trips, and reports the
seconds per iteration, per destination, and the growth exponent of the time in the number of
segments (1 = linear). The trips are drawn on each sub-network with the same generator.
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.core.configs import check_choices
from mimetic.core.statistics import growth_exponent
from mimetic.reporting.plots import line_plot
from mimetic.reporting.runs import RunDirectory
from mimetic.routes.features import time_based_theta
from mimetic.routes.maxent import RouteModel, maxent_gradient


@dataclass(frozen=True)
class RoutesBenchConfig:
    """Settings of the route MaxEnt speed benchmark."""

    network: Literal["coquimbo", "synthetic"] = "coquimbo"
    """The real network (fetched on first use) or a synthetic grid city."""
    synthetic_size: int = 100
    """Rows and columns of the synthetic city."""
    fractions: tuple[float, ...] = (0.125, 0.25, 0.5, 1.0)
    """Sub-network radii as fractions of the full network's (1.0 = the whole network)."""
    trips: int = 256
    """Trips (distinct destinations, mostly) in each timed gradient."""
    min_segments: int = 10
    """Shortest trip drawn."""
    repeats: int = 3
    """Timed iterations per network (the minimum is reported)."""
    seed: int = 0
    """Seed of the trips."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.fractions or min(self.fractions) <= 0 or max(self.fractions) > 1:
            raise ValueError(f"fractions: expected values in (0, 1], got {self.fractions}")
        if self.trips < 1 or self.repeats < 1:
            raise ValueError("trips, repeats: expected >= 1")


def run(config: RoutesBenchConfig) -> Path:
    """Run the benchmark, print the table and write the run directory."""
    from mimetic.routes.source import load_network
    from mimetic.routes.trips import TripConfig, generate_trips

    run_dir = RunDirectory.create("bench-routes", config.out_root)
    run_dir.write_config(config)
    full = load_network(config.network, config.synthetic_size, config.seed)
    centre = np.median(full.node_xy[full.tail], axis=0)
    distance = np.linalg.norm(full.node_xy[full.tail] - centre, axis=1)
    radius = float(distance.max())
    print(f"MaxEnt route gradient, {config.trips} trips per iteration "
          f"({platform.processor() or platform.machine()}, numpy {np.__version__})")
    print(f"{'segments':>9} {'turns':>7} {'destinations':>12} {'s/iteration':>12} "
          f"{'ms/destination':>15} {'LU s':>6}")
    rows: list[dict[str, Any]] = []
    theta = None
    for fraction in sorted(config.fractions):
        network = (full if fraction >= 1.0 else
                   full.subnetwork(distance <= fraction * radius).largest_strong_component())
        trips = generate_trips(network, TripConfig(trips=config.trips,
                                                   min_segments=config.min_segments,
                                                   trips_per_draw=64, seed=config.seed))
        routes = list(trips.routes)
        if theta is None:
            theta = time_based_theta(5.0)
        seconds, factor_seconds = [], []
        for _ in range(config.repeats):
            start = time.perf_counter()
            model = RouteModel.build(network, theta)
            built = time.perf_counter()
            maxent_gradient(model, routes)
            seconds.append(time.perf_counter() - start)
            factor_seconds.append(built - start)
        destinations = len(np.unique([r[-1] for r in routes]))
        best = min(seconds)
        row = {"fraction": fraction, "segments": network.num_segments,
               "turns": network.num_turns, "destinations": destinations,
               "seconds_per_iteration": best,
               "ms_per_destination": 1000.0 * best / destinations,
               "factor_seconds": min(factor_seconds)}
        rows.append(row)
        run_dir.log("bench", network.num_segments, **{k: float(v) for k, v in row.items()})
        print(f"{row['segments']:>9} {row['turns']:>7} {destinations:>12} {best:>12.3f} "
              f"{row['ms_per_destination']:>15.2f} {row['factor_seconds']:>6.3f}")
    run_dir.flush_metrics()
    sizes = np.array([r["segments"] for r in rows], dtype=np.float64)
    times = np.array([r["seconds_per_iteration"] for r in rows])
    exponent = growth_exponent(sizes, times) if len(rows) > 1 else float("nan")
    print(f"growth exponent of the time in the number of segments: {exponent:.2f} "
          "(1 = linear)")
    plot = line_plot(run_dir.plot_path("seconds_vs_segments"), {
        "MaxEnt gradient": (sizes.tolist(), times.tolist()),
        "linear (from the smallest)": (sizes.tolist(), (times[0] * sizes / sizes[0]).tolist())},
        xlabel="segments", ylabel=f"seconds per iteration ({config.trips} trips)",
        logx=True, logy=True, title=f"MaxEnt route gradient: exponent {exponent:.2f}")
    run_dir.write_summary({"benchmark": "routes", "rows": rows, "growth_exponent": exponent,
                           "plots": [str(plot.relative_to(run_dir.path))]})
    run_dir.close()
    print(f"  run directory: {run_dir.path}")
    return run_dir.path
