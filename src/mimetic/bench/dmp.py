"""``mimetic bench dmp``: fitting and rolling out DMPs on all 210 LASA demonstrations.

Times mimetic's fit + reproduction of every demonstration (50 basis functions per dimension,
1,000 steps) and one DMP rolled out to many new goals at once, and, in the same run,
movement_primitives and pydmps through ``benchmarks/dmp_reference.py`` run by
``--reference-python`` (a virtual environment where they are installed; they are not mimetic
dependencies). Needs the ``lasa`` extra.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.data.lasa import load_lasa
from mimetic.dmp.discrete import DMPConfig, RegressionCache, fit, integrate, rollout_many
from mimetic.reporting.runs import RunDirectory

REFERENCE_SCRIPT = Path(__file__).resolve().parents[3] / "benchmarks" / "dmp_reference.py"


@dataclass(frozen=True)
class DmpBenchConfig:
    """Settings of the DMP benchmark."""

    num_basis: int = 50
    """Basis functions per dimension."""
    goals: int = 1000
    """New goals for the one-DMP generalisation timing."""
    repeats: int = 3
    """Timed repetitions of ours (the minimum is reported)."""
    substeps: int = 2
    """Integration steps per output sample of the 1,000 (2 halves the forcing-term hold)."""
    reference_python: str | None = None
    """Python of a venv with movement_primitives and pydmps; None: this interpreter."""
    out_root: str | None = None
    """Folder that receives the run directory."""


def _ours(config: DmpBenchConfig) -> dict[str, Any]:
    demos = [(p, t) for shape in load_lasa().values()
             for p, t in zip(shape.positions, shape.times, strict=True)]
    dmp_config = DMPConfig(num_basis=config.num_basis, formulation="hoffmann2009")
    best = np.inf
    dmps: list = []
    for _ in range(config.repeats):
        start = time.perf_counter()
        cache = RegressionCache()  # LASA shares one time grid: one regression operator
        dmps = [fit(p, t, dmp_config, cache) for p, t in demos]
        reproduced = rollout_many(dmps, num_steps=1000, substeps=config.substeps).positions
        best = min(best, time.perf_counter() - start)
    velocities = np.stack([np.gradient(p, t, axis=0, edge_order=2)[0] for p, t in demos])
    moving = rollout_many(dmps, num_steps=1000, start_velocity=velocities,
                          substeps=config.substeps).positions

    def errors(paths: np.ndarray) -> tuple[float, float]:
        rmse = [np.sqrt(np.mean(np.sum((paths[i] - p) ** 2, axis=1)))
                for i, (p, _) in enumerate(demos)]
        ends = [np.linalg.norm(paths[i, -1] - p[-1]) for i, (p, _) in enumerate(demos)]
        return float(np.mean(rmse)), float(np.mean(ends))

    rest_rmse, rest_end = errors(reproduced)
    moving_rmse, moving_end = errors(moving)
    goals = dmps[0].goal + np.random.default_rng(0).normal(scale=5.0, size=(config.goals, 2))
    start = time.perf_counter()
    integrate(dmps[0], start=dmps[0].start, goal=goals, duration=dmps[0].duration,
              num_steps=1000, substeps=config.substeps)
    return {"fit_and_rollout_seconds": best, "mean_rmse": rest_rmse,
            "mean_end_error": rest_end, "mean_rmse_demo_start_velocity": moving_rmse,
            "mean_end_error_demo_start_velocity": moving_end,
            "goals_seconds": time.perf_counter() - start, "goals": config.goals,
            "demonstrations": len(demos)}


def _references(config: DmpBenchConfig) -> dict[str, Any]:
    python = config.reference_python or sys.executable
    if not REFERENCE_SCRIPT.is_file():
        return {"error": f"{REFERENCE_SCRIPT} not found (run from a source checkout)"}
    result = subprocess.run([python, str(REFERENCE_SCRIPT)], capture_output=True, text=True,
                            check=False, timeout=1800)
    if result.returncode != 0:
        return {"error": f"{python} {REFERENCE_SCRIPT.name} failed: "
                         f"{(result.stderr or result.stdout).strip()[-400:]}"}
    return json.loads(result.stdout.strip().splitlines()[-1])


def run(config: DmpBenchConfig) -> Path:
    """Run the benchmark, print the comparison and write the run directory."""
    run_dir = RunDirectory.create("bench-dmp", config.out_root)
    run_dir.write_config(config)
    rows: dict[str, Any] = {"mimetic": _ours(config)}
    references = _references(config)
    for name in ("movement_primitives", "pydmps"):
        rows[name] = references.get(name, {"error": references.get("error", "not run")})
    header = (f"{'library':<22}{'fit+rollout 210 [s]':>21}{'mean RMSE':>11}"
              f"{'end error':>11}{'goals':>7}{'goals [s]':>11}{'ms/goal':>9}")
    lines = [header]
    for name, row in rows.items():
        if "error" in row:
            lines.append(f"{name:<22}  {row['error']}")
            continue
        lines.append(f"{name:<22}{row['fit_and_rollout_seconds']:>21.3f}"
                     f"{row['mean_rmse']:>11.3f}{row['mean_end_error']:>11.3f}"
                     f"{row['goals']:>7}{row['goals_seconds']:>11.3f}"
                     f"{1000 * row['goals_seconds'] / row['goals']:>9.2f}")
    ours = rows["mimetic"]
    lines.append(f"{'mimetic (demo v0)':<22}{'':>21}{ours['mean_rmse_demo_start_velocity']:>11.3f}"
                 f"{ours['mean_end_error_demo_start_velocity']:>11.3f}")
    measured = [r["fit_and_rollout_seconds"] for n, r in rows.items()
                if n != "mimetic" and "error" not in r]
    if measured:
        rows["speedup_vs_fastest_reference"] = min(measured) / ours["fit_and_rollout_seconds"]
        lines.append(f"speed-up of mimetic over the faster reference: "
                     f"{rows['speedup_vs_fastest_reference']:.1f}x")
    text = "\n".join(lines)
    print(text)
    run_dir.write_summary({"benchmark": "dmp", "rows": rows})
    run_dir.write_markdown(f"# bench dmp\n\n```\n{text}\n```\n")
    return run_dir.path
