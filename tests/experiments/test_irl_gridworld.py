"""The irl-gridworld experiment end to end on a tiny world."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from mimetic.core.types import TrajectorySet
from mimetic.experiments.irl_gridworld import IrlGridworldStudyConfig, quickstart_config, run
from mimetic.irl.maxent import MaxEntConfig
from mimetic.reporting.study import RunOptions
from mimetic.reporting.tables import escape
from mimetic.tabular.gridworld import GridWorldConfig


def _tiny(tmp_path: Path, **options: object) -> IrlGridworldStudyConfig:
    return IrlGridworldStudyConfig(world=GridWorldConfig(size=6, macrocells=3, horizon=10),
                              num_demos=10, demo_counts=(2, 10), repetitions=2,
                              maxent=MaxEntConfig(max_iterations=40),
                              run=RunOptions(out_root=str(tmp_path), progress=False,
                                             **options))  # type: ignore[arg-type]


def test_run_writes_the_summary_each_method_and_the_sweep(tmp_path: Path) -> None:
    path = run(_tiny(tmp_path))
    summary = json.loads((path / "summary.json").read_text())
    assert set(summary["methods"]) == {"maxent-trajectory", "maxent-causal", "apprenticeship"}
    for method in summary["methods"]:
        metrics = summary["methods"][method]
        assert metrics["value_difference"] >= -1e-9
        assert metrics["feature_expectation_distance"] >= 0
        assert set(summary["sweep"][method]) == {"2", "10"}
        entry = summary["sweep"][method]["10"]
        assert len(entry["values"]) == 2 and entry["seeds"] == 2
        assert entry["low"] <= entry["mean"] <= entry["high"]
    for plot in summary["plots"]:
        assert (path / plot).stat().st_size > 1000
    assert {Path(p).stem for p in summary["plots"]} == {
        "rewards", "maxent_log_likelihood", "maxent_objective", "apprenticeship_margin",
        "value_difference_vs_demos"}
    markdown = (path / "summary.md").read_text()
    assert "| maxent-causal |" in markdown and "| demonstrations |" in markdown
    assert summary["cells"] == {"loaded": 0, "computed": 5}
    demos = TrajectorySet.load(path / "artifacts" / "demonstrations.npz")
    assert len(demos) == 10


def test_both_methods_beat_the_random_policy_by_far(tmp_path: Path) -> None:
    summary = json.loads((run(_tiny(tmp_path)) / "summary.json").read_text())
    random_gap = summary["random_policy_value_difference"]
    assert random_gap > 0
    for method in summary["methods"]:
        assert summary["methods"][method]["value_difference"] < 0.1 * random_gap


def test_runs_are_reproducible_for_a_seed(tmp_path: Path) -> None:
    first = json.loads((run(_tiny(tmp_path / "a")) / "summary.json").read_text())
    second = json.loads((run(_tiny(tmp_path / "b")) / "summary.json").read_text())
    for method in first["methods"]:
        assert (first["methods"][method]["value_difference"]
                == second["methods"][method]["value_difference"])


def test_parallel_cells_give_the_same_figures(tmp_path: Path) -> None:
    one = json.loads((run(_tiny(tmp_path / "a")) / "summary.json").read_text())
    two = json.loads((run(_tiny(tmp_path / "b", workers=2)) / "summary.json").read_text())
    for method in one["methods"]:
        assert (one["methods"][method]["value_difference"]
                == two["methods"][method]["value_difference"])
        assert one["sweep"][method] == two["sweep"][method]


def test_a_resumed_run_computes_only_the_missing_cell(tmp_path: Path) -> None:
    path = run(_tiny(tmp_path))
    first = json.loads((path / "summary.json").read_text())
    (path / "summary.json").unlink()
    (path / "cells" / "sweep" / "pool-1" / "demos-2.pkl").unlink()
    resumed = json.loads((run(replace(_tiny(tmp_path), run=RunOptions(
        resume=str(path), progress=False))) / "summary.json").read_text())
    assert resumed["cells"] == {"loaded": 4, "computed": 1}
    assert resumed["sweep"] == first["sweep"]
    assert resumed["methods"] == first["methods"]


def test_quickstart_defaults_are_small_and_quick_shrinks_them() -> None:
    config = quickstart_config()
    assert config.world.size <= 8 and max(config.demo_counts) <= 50
    quick = replace(config, run=RunOptions(quick=True)).effective()
    assert quick.run.quick and quick.repetitions == 1 and max(quick.demo_counts) <= 20
    assert quick.maxent.max_iterations == 100 and quick.apprenticeship.max_iterations == 20
    assert quick.effective() == quick


def test_the_quickstart_does_not_import_torch() -> None:
    """`mimetic run quickstart` is the README's first command on the base install."""
    import subprocess
    import sys

    found = subprocess.run([sys.executable, "-c", "import sys, mimetic.experiments."
                            "irl_gridworld; print('torch' in sys.modules)"],
                           capture_output=True, text=True, check=True)
    assert found.stdout.strip() == "False"


def test_console_and_summary_say_whether_each_method_converged_and_why(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    stopped = replace(_tiny(tmp_path), demo_counts=(), maxent=MaxEntConfig(max_iterations=3),
                      maxent_variants=("causal",))
    path = run(stopped)
    out = capsys.readouterr().out
    markdown = (path / "summary.md").read_text()
    summary = json.loads((path / "summary.json").read_text())
    line = summary["methods"]["maxent-causal"]["convergence"]
    assert line.startswith("not converged: scaled gradient") and "max_iterations = 3" in line
    assert f"maxent-causal: {line}" in out and f"- maxent-causal: {escape(line)}." in markdown
    assert "max\\_iterations = 3" in markdown  # escaped: renders as written, not in italics
    loose = replace(stopped, maxent=MaxEntConfig(max_iterations=300, tolerance=10.0),
                    run=RunOptions(out_root=str(tmp_path / "loose"), progress=False))
    summary = json.loads((run(loose) / "summary.json").read_text())
    assert summary["methods"]["maxent-causal"]["converged"]
    assert "<= tolerance 10 at iteration 1" in summary["methods"]["maxent-causal"]["convergence"]
    assert "maxent-causal:" not in capsys.readouterr().out.split("seconds")[-1]
