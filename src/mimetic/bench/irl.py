"""``mimetic bench irl``: seconds and peak memory per MaxEnt IRL gradient iteration.

For gridworlds of ``N^2`` states (5 actions, 0% and 30% slip, horizon 100) it times one full
gradient iteration -- backward pass, local action probabilities, forward pass, gradient -- of
mimetic's sparse implementation, and, in the same run, of a dense ``S x A x S`` reference
(:mod:`mimetic.bench.dense_reference`) wherever the dense model fits in memory (by default 60%
of this machine's; ``--dense-max-gb`` sets the limit).
Both gradients are compared, so a speed-up can never come from computing something else.

Peak memory is the transition model's bytes plus the peak that ``tracemalloc`` (NumPy reports
its buffers to it) sees during one iteration. Building the dense model is not timed.

With ``--reference-python`` (a virtual environment with imitation 1.0.1) the same MDPs of
``--reference-sizes`` go to ``mimetic/peers/mce_reference.py``, which times imitation's MCE IRL
passes (``mce_partition_fh`` and ``mce_occupancy_measures``, on its dense model) in a process
with one BLAS thread; ours is timed by CPU time too, with BLAS held to one thread
(``threadpoolctl``: with two, OpenBLAS's idle threads spin and add CPU time that buys no wall
time), and the table gives the ratio to our causal variant, the same maximum causal entropy
model.
"""

from __future__ import annotations

import gc
import os
import platform
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from mimetic import peers
from mimetic.bench.dense_reference import dense_maxent_gradient, dense_transitions
from mimetic.core.configs import check_choices, check_ranges
from mimetic.irl.maxent import (
    MaxEntStatistics,
    Variant,
    demonstration_statistics,
    maxent_step,
)
from mimetic.reporting.plots import line_plot
from mimetic.reporting.runs import RunDirectory
from mimetic.tabular.gridworld import GridWorldConfig, gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.sampling import demonstrations

MIB = 1024.0**2


@dataclass(frozen=True)
class IrlBenchConfig:
    """Settings of the MaxEnt IRL speed benchmark."""

    sizes: tuple[int, ...] = (16, 32, 64, 128, 256)
    """Gridworld side lengths N (N^2 states)."""
    slips: tuple[float, ...] = (0.0, 0.3)
    """Slip probabilities (0 = deterministic transitions)."""
    horizon: int = 100
    """Horizon T of the MaxEnt model."""
    variants: tuple[Variant, ...] = ("trajectory", "causal")
    """MaxEnt variants to time."""
    repeats: int = 5
    """Timed iterations of the sparse implementation (the minimum is reported)."""
    dense_max_gb: float | None = None
    """Run the dense reference where its S x A x S model fits in this many GB; None: where it
    fits in 60% of this machine's memory."""
    num_demos: int = 20
    """Demonstrations behind the gradient (does not affect the iteration cost)."""
    seed: int = 0
    """Seed of theta and the demonstrations."""
    reference_python: str | None = None
    """Python of a venv with imitation 1.0.1 (mimetic/peers/mce_reference.py times its MCE IRL
    passes on the same MDPs); None: no reference."""
    reference_sizes: tuple[int, ...] = (16, 32, 64)
    """Side lengths the reference runs on (its dense model needs 8 S^2 A bytes)."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        check_choices(self)
        check_ranges(self, counts=("sizes", "horizon", "repeats", "num_demos",
                                   "reference_sizes"), non_negative=("dense_max_gb", "seed"),
                     fractions=("slips",))


ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _measure(function: Callable[[], Any], repeats: int) -> tuple[float, float, Any]:
    """``(min CPU seconds, peak MiB, result)``: timed ``repeats`` times, then once under
    tracemalloc."""
    seconds = []
    result = None
    for _ in range(repeats):
        gc.collect()
        start = time.process_time()
        result = function()
        seconds.append(time.process_time() - start)
    gc.collect()
    tracemalloc.start()
    function()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return min(seconds), peak / MIB, result


def _physical_memory_gb() -> float:
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 1e9


def _sparse_gradient(mdp: TabularMDP, theta: np.ndarray, statistics: MaxEntStatistics,
                     variant: Variant) -> np.ndarray:
    return maxent_step(mdp, theta, statistics, variant).gradient


def run(config: IrlBenchConfig) -> Path:
    """Run the benchmark, print the table and write the run directory."""
    if config.reference_python is not None and set(config.sizes) & set(config.reference_sizes):
        peers.require(config.reference_python, "mce")  # before anything is timed or written
    with threadpool_limits(limits=1):  # one BLAS thread, as the reference gets
        return _run(config)


def _run(config: IrlBenchConfig) -> Path:
    run_dir = RunDirectory.create("bench-irl", config.out_root)
    run_dir.write_config(config)
    rows: list[dict[str, Any]] = []
    dense_limit = (config.dense_max_gb if config.dense_max_gb is not None
                   else 0.6 * _physical_memory_gb())
    load_before = os.getloadavg()
    print(f"MaxEnt IRL gradient iteration, horizon {config.horizon}, 5 actions, CPU seconds, "
          f"one BLAS thread ({platform.processor() or platform.machine()}, "
          f"numpy {np.__version__})")
    cases: list[tuple[int, float, Path]] = []
    scratch = Path(tempfile.mkdtemp(prefix="bench-irl-"))
    header = (f"{'states':>8} {'slip':>5} {'nnz':>9} {'variant':>10} {'sparse s/it':>12} "
              f"{'peak MiB':>9} {'dense s/it':>11} {'dense MiB':>10} {'speed-up':>9} "
              f"{'max |grad diff|':>16}")
    print(header)
    for size in config.sizes:
        for slip in config.slips:
            mdp = gridworld(GridWorldConfig(size=size, slip=slip, macrocells=min(8, size),
                                            horizon=config.horizon))
            demos = demonstrations(mdp, config.num_demos, config.seed)
            statistics = demonstration_statistics(mdp, demos)
            theta = np.random.default_rng(config.seed).normal(size=mdp.num_features)
            sparse_mib = (mdp.transitions.data.nbytes + mdp.transitions.indices.nbytes +
                          mdp.transitions.indptr.nbytes) / MIB
            if config.reference_python is not None and size in config.reference_sizes:
                case = scratch / f"gridworld-{size}-slip{slip:g}.npz"
                matrix = mdp.transitions
                np.savez(case, data=matrix.data, indices=matrix.indices, indptr=matrix.indptr,
                         shape=np.array(matrix.shape), reward=mdp.features @ theta,
                         features=mdp.features,
                         initial=mdp.initial_distribution, horizon=config.horizon,
                         actions=mdp.num_actions)
                cases.append((mdp.num_states, slip, case))
            dense_gb = 8.0 * mdp.num_states**2 * mdp.num_actions / 1e9
            for variant in config.variants:
                ours = partial(_sparse_gradient, mdp, theta, statistics, variant)
                seconds, peak, gradient = _measure(ours, config.repeats)
                row: dict[str, Any] = {
                    "states": mdp.num_states, "slip": slip, "nnz": mdp.nnz,
                    "variant": variant, "sparse_seconds": seconds,
                    "sparse_peak_mib": peak + sparse_mib,
                    "sparse_model_mib": sparse_mib, "dense_model_gb": dense_gb,
                    "dense_seconds": None, "dense_peak_mib": None, "speedup": None,
                    "max_gradient_difference": None}
                if dense_gb <= dense_limit:
                    dense = dense_transitions(mdp)
                    reference = partial(dense_maxent_gradient, mdp, dense, theta, statistics,
                                        variant)
                    dense_seconds, dense_peak, dense_gradient = _measure(reference, 1)
                    row.update(dense_seconds=dense_seconds,
                               dense_peak_mib=dense_peak + dense.nbytes / MIB,
                               speedup=dense_seconds / seconds,
                               max_gradient_difference=float(
                                   np.max(np.abs(dense_gradient - gradient))))
                    del dense
                rows.append(row)
                print(_format(row), flush=True)
    imitation = _reference(config, cases, rows) if cases else None
    load_after = os.getloadavg()
    print(f"load average (1, 5, 15 min): before {' '.join(f'{v:.2f}' for v in load_before)}, "
          f"after {' '.join(f'{v:.2f}' for v in load_after)} on {os.cpu_count()} cores")
    run_dir.log_series("bench", **{key: [r[key] if r[key] is not None else float("nan")
                                         for r in rows]
                                   for key in ("states", "slip", "sparse_seconds",
                                               "sparse_peak_mib", "dense_seconds",
                                               "dense_peak_mib")})
    run_dir.flush_metrics()
    series = {}
    for variant in config.variants:
        for slip in config.slips:
            picked = [r for r in rows if r["variant"] == variant and r["slip"] == slip]
            series[f"sparse {variant}, slip {slip:g}"] = (
                [r["states"] for r in picked], [r["sparse_seconds"] for r in picked])
            measured = [r for r in picked if r["dense_seconds"] is not None]
            if measured:
                series[f"dense {variant}, slip {slip:g}"] = (
                    [r["states"] for r in measured], [r["dense_seconds"] for r in measured])
    plot = line_plot(run_dir.plot_path("seconds_per_iteration"), series,
                     xlabel="states", ylabel="seconds per gradient iteration", logx=True,
                     logy=True, title=f"MaxEnt IRL, horizon {config.horizon}")
    run_dir.write_summary({"benchmark": "irl", "rows": rows, "imitation": imitation,
                           "load_average": {"before": load_before, "after": load_after},
                           "plots": [str(plot.relative_to(run_dir.path))]})
    run_dir.write_markdown("# bench irl\n\n```\n" + header + "\n" +
                           "\n".join(_format(r) for r in rows) +
                           "\n```\n\n![seconds](plots/seconds_per_iteration.png)\n")
    return run_dir.path


def _format(row: dict[str, Any]) -> str:
    def number(value: float | None, spec: str) -> str:
        return "-" if value is None else format(value, spec)

    dense = number(row["dense_seconds"], ".3f") if row["dense_seconds"] is not None else \
        f"({row['dense_model_gb']:.0f} GB)"
    return (f"{row['states']:>8} {row['slip']:>5.2f} {row['nnz']:>9} {row['variant']:>10} "
            f"{row['sparse_seconds']:>12.4f} {row['sparse_peak_mib']:>9.1f} {dense:>11} "
            f"{number(row['dense_peak_mib'], '.0f'):>10} {number(row['speedup'], '.0f'):>9} "
            f"{number(row['max_gradient_difference'], '.2e'):>16}")


def _reference(config: IrlBenchConfig, cases: list[tuple[int, float, Path]],
               rows: list[dict[str, Any]]) -> dict[str, Any]:
    """imitation's MCE IRL passes on the saved MDPs, beside our causal variant."""
    assert config.reference_python is not None
    try:
        result = peers.run(config.reference_python, "mce",
                           args=[str(path) for _, _, path in cases], timeout=3600,
                           env={**os.environ, **ONE_THREAD})
    except peers.PeerFailed as error:
        print(f"imitation reference failed: {error}")
        return {"error": str(error)}
    print(f"\nbeside imitation {result['imitation']}'s MCE IRL (dense passes, 1 BLAS thread, "
          "CPU seconds):")
    print(f"{'states':>8} {'slip':>5} {'imitation passes':>17} {'imitation train':>16} "
          f"{'ours causal':>12} {'ours trajectory':>16} {'speed-up (train)':>17}")
    for (states, slip, _), measured in zip(cases, result["cases"], strict=True):
        ours = {r["variant"]: r["sparse_seconds"] for r in rows
                if r["states"] == states and r["slip"] == slip}
        measured["slip"] = slip
        for variant in ("causal", "trajectory"):
            if variant in ours:
                measured[f"speedup_passes_{variant}"] = measured["seconds"] / ours[variant]
                measured[f"speedup_train_{variant}"] = (measured["full_iteration_seconds"]
                                                       / ours[variant])
        print(f"{states:>8} {slip:>5.2f} {measured['seconds']:>17.4f} "
              f"{measured['full_iteration_seconds']:>16.4f} "
              f"{ours.get('causal', float('nan')):>12.4f} "
              f"{ours.get('trajectory', float('nan')):>16.4f} "
              f"{measured.get('speedup_train_causal', float('nan')):>16.0f}x")
    return result
