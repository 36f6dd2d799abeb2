"""``mimetic bench dmp``: fitting and rolling out DMPs on all 210 LASA demonstrations.

CPU time of the fit + reproduction of every demonstration (50 basis functions per dimension,
1,000 samples, starting at rest: the same protocol for every library) and of one DMP rolled
out to many new goals at once; in the same run, movement_primitives and pydmps through
``mimetic/peers/dmp_reference.py`` run by ``--reference-python`` (a virtual environment where
they are installed; they are not mimetic dependencies). Every library runs in its own process
with one BLAS thread (``OMP_NUM_THREADS=1`` and friends) and is timed by CPU time, so the
machine's load (printed beside the figures) does not enter the ratio. mimetic runs twice:
the linear hold of the forcing term with one step per sample (the default), and the constant
hold with ``--substeps`` steps per sample (mimetic 0.6's setting). Needs the ``lasa`` extra.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimetic import peers
from mimetic.core.configs import check_ranges
from mimetic.data.lasa import load_lasa
from mimetic.dmp.discrete import DMPConfig, RegressionCache, fit, integrate, rollout_many
from mimetic.reporting.runs import RunDirectory

ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}


@dataclass(frozen=True)
class DmpBenchConfig:
    """Settings of the DMP benchmark."""

    num_basis: int = 50
    """Basis functions per dimension."""
    goals: int = 10000
    """New goals for the one-DMP generalisation timing (one batch)."""
    reference_goals: int = 100
    """New goals for the references (one rollout each; they have no batch)."""
    repeats: int = 7
    """Timed repetitions of ours (the minimum CPU time is reported; one run is 0.1 s, so
    page faults of the first runs' fresh arrays would otherwise dominate)."""
    substeps: int = 2
    """Steps per output sample of the constant-hold run (the linear hold takes one)."""
    reference_python: str | None = None
    """Python of a venv with movement_primitives and pydmps; None: this interpreter."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        check_ranges(self, counts=("num_basis", "goals", "reference_goals", "repeats",
                                   "substeps"))


def _errors(paths: np.ndarray, demos: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, float]:
    """Mean per-sample Euclidean error, mean RMSE, worst demonstration, end error."""
    distances = [np.linalg.norm(paths[i] - p, axis=1) for i, (p, _) in enumerate(demos)]
    return {"mean_error": float(np.mean([d.mean() for d in distances])),
            "mean_rmse": float(np.mean([np.sqrt(np.mean(d**2)) for d in distances])),
            "worst_demo_error": float(np.max([d.mean() for d in distances])),
            "mean_end_error": float(np.mean([d[-1] for d in distances]))}


def measure_ours(config: DmpBenchConfig, hold: str, substeps: int) -> dict[str, Any]:
    """CPU seconds and errors of mimetic's fit + rollout of every LASA demonstration, and of
    one DMP to ``config.goals`` goals (run in a one-thread process by :func:`run`)."""
    demos = [(p, t) for shape in load_lasa().values()
             for p, t in zip(shape.positions, shape.times, strict=True)]
    dmp_config = DMPConfig(num_basis=config.num_basis, formulation="hoffmann2009")
    best = np.inf
    dmps: list = []
    reproduced = np.empty(0)
    for _ in range(config.repeats):
        start = time.process_time()
        cache = RegressionCache()  # LASA shares one time grid: one regression operator
        dmps = [fit(p, t, dmp_config, cache) for p, t in demos]
        reproduced = rollout_many(dmps, num_steps=1000, substeps=substeps,
                                  hold=hold).positions  # type: ignore[arg-type]
        best = min(best, time.process_time() - start)
    velocities = np.stack([np.gradient(p, t, axis=0, edge_order=2)[0] for p, t in demos])
    moving = rollout_many(dmps, num_steps=1000, start_velocity=velocities, substeps=substeps,
                          hold=hold).positions  # type: ignore[arg-type]
    goals = dmps[0].goal + np.random.default_rng(0).normal(scale=5.0, size=(config.goals, 2))
    start = time.process_time()
    integrate(dmps[0], start=dmps[0].start, goal=goals, duration=dmps[0].duration,
              num_steps=1000, substeps=substeps, hold=hold)  # type: ignore[arg-type]
    goal_seconds = time.process_time() - start
    return {"fit_and_rollout_seconds": best, **_errors(reproduced, demos),
            "demo_start_velocity": _errors(moving, demos),
            "goals_seconds": goal_seconds, "goals": config.goals,
            "demonstrations": len(demos), "hold": hold, "substeps": substeps}


def _ours(config: DmpBenchConfig, hold: str, substeps: int) -> dict[str, Any]:
    """:func:`measure_ours` in a fresh process with one BLAS thread."""
    code = ("import json, sys; from mimetic.bench.dmp import DmpBenchConfig, measure_ours; "
            "c = DmpBenchConfig(**json.loads(sys.argv[1])); "
            "print(json.dumps(measure_ours(c, sys.argv[2], int(sys.argv[3]))))")
    result = subprocess.run([sys.executable, "-c", code, json.dumps(asdict(config)), hold,
                             str(substeps)], capture_output=True, text=True, check=False,
                            env={**os.environ, **ONE_THREAD}, timeout=1800)
    if result.returncode != 0:
        return {"error": (result.stderr or result.stdout).strip()[-400:]}
    return dict(json.loads(result.stdout.strip().splitlines()[-1]))


def _references(config: DmpBenchConfig) -> dict[str, Any]:
    python = config.reference_python or sys.executable
    if config.reference_python is None and (why := peers.problem(python, "dmp")) is not None:
        return {"error": f"not run: {python} {why} (give --reference-python)"}
    try:
        return peers.run(python, "dmp", args=[str(config.reference_goals)], timeout=1800,
                         env={**os.environ, **ONE_THREAD})
    except peers.PeerFailed as error:
        return {"error": str(error)[-400:]}


def run(config: DmpBenchConfig) -> Path:
    """Run the benchmark, print the comparison and write the run directory."""
    if config.reference_python is not None:  # before anything is timed or written
        peers.require(config.reference_python, "dmp")
    run_dir = RunDirectory.create("bench-dmp", config.out_root)
    run_dir.write_config(config)
    load_before = os.getloadavg()
    rows: dict[str, Any] = {
        "mimetic (linear hold, 1 step)": _ours(config, "linear", 1),
        f"mimetic (constant hold, {config.substeps} steps)": _ours(config, "constant",
                                                                   config.substeps)}
    references = _references(config)
    for name in ("movement_primitives", "pydmps"):
        rows[name] = references.get(name, {"error": references.get("error", "not run")})
    load_after = os.getloadavg()
    header = (f"{'library (1 BLAS thread, CPU time)':<36}{'fit+rollout 210 [s]':>20}"
              f"{'mean error':>11}{'RMSE':>8}{'worst':>8}{'end':>8}{'goals':>7}"
              f"{'ms/goal':>9}")
    lines = [header]
    for name, row in rows.items():
        if "error" in row:
            lines.append(f"{name:<36}  {row['error']}")
            continue
        lines.append(f"{name:<36}{row['fit_and_rollout_seconds']:>20.3f}"
                     f"{row['mean_error']:>11.3f}{row['mean_rmse']:>8.3f}"
                     f"{row.get('worst_demo_error', float('nan')):>8.2f}"
                     f"{row['mean_end_error']:>8.3f}{row['goals']:>7}"
                     f"{1000 * row['goals_seconds'] / row['goals']:>9.3f}")
    ours = {n: r for n, r in rows.items() if n.startswith("mimetic") and "error" not in r}
    for name, row in ours.items():
        moving = row["demo_start_velocity"]
        lines.append(f"{name + ', demo v0':<36}{'':>20}{moving['mean_error']:>11.3f}"
                     f"{moving['mean_rmse']:>8.3f}{moving['worst_demo_error']:>8.2f}"
                     f"{moving['mean_end_error']:>8.3f}")
    others = {n: r for n, r in rows.items() if not n.startswith("mimetic") and "error" not in r}
    summary: dict[str, Any] = {"benchmark": "dmp", "rows": rows,
                               "load_average": {"before": load_before, "after": load_after}}
    if others:
        fastest = min(others, key=lambda n: others[n]["fit_and_rollout_seconds"])
        best_error = min(r["mean_error"] for r in others.values())
        summary["faster_reference"] = fastest
        summary["speedups"] = {}
        for name, row in ours.items():
            ratio = others[fastest]["fit_and_rollout_seconds"] / row["fit_and_rollout_seconds"]
            summary["speedups"][name] = ratio
            verdict = ("lower" if row["mean_error"] < best_error else "not lower")
            lines.append(f"{name}: {ratio:.1f}x faster (CPU time) than the faster reference "
                         f"({fastest}); mean error {row['mean_error']:.3f}, {verdict} than "
                         f"both references' (best {best_error:.3f})")
    lines.append(f"load average (1, 5, 15 min): before {_load(load_before)}, after "
                 f"{_load(load_after)} on {os.cpu_count()} cores")
    text = "\n".join(lines)
    print(text)
    run_dir.write_summary(summary)
    run_dir.write_markdown(f"# bench dmp\n\n```\n{text}\n```\n")
    return run_dir.path


def _load(values: tuple[float, float, float]) -> str:
    return " ".join(f"{v:.2f}" for v in values)
