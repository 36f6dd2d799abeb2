"""The irl-objectworld experiment end to end on a tiny world."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mimetic.core.types import TrajectorySet
from mimetic.experiments.irl_objectworld import (
    METHODS,
    IrlObjectWorldStudyConfig,
    run,
    seed_world,
)
from mimetic.irl.deep_maxent import DeepMaxEntConfig
from mimetic.irl.maxent import MaxEntConfig
from mimetic.reporting.study import RunOptions
from mimetic.tabular.objectworld import ObjectWorldConfig


def _tiny(tmp_path: Path, **changes: object) -> IrlObjectWorldStudyConfig:
    options: dict[str, object] = {
        "world": ObjectWorldConfig(size=6, num_objects=6, features="continuous", horizon=8),
        "demo_counts": (2, 6), "seeds": (0, 1, 2),
        "maxent": MaxEntConfig(variant="causal", max_iterations=20),
        "deep": DeepMaxEntConfig(hidden=(8,), max_iterations=20),
        "run": RunOptions(out_root=str(tmp_path), progress=False)}
    options.update(changes)
    return IrlObjectWorldStudyConfig(**options)  # type: ignore[arg-type]


def test_quick_run_writes_the_summary_table_and_plots(tmp_path: Path) -> None:
    path = run(IrlObjectWorldStudyConfig(run=RunOptions(quick=True, out_root=str(tmp_path),
                                                   progress=False)))
    summary = json.loads((path / "summary.json").read_text())
    assert summary["quick"] is True
    assert summary["cells"] == {"loaded": 0, "computed": 2 * 2 * 3}
    assert summary["world"]["size"] == 8 and summary["demo_counts"] == [2, 8]
    assert set(summary["value_difference"]) == set(METHODS)
    for method in METHODS:
        for count in ("2", "8"):
            entry = summary["value_difference"][method][count]
            assert len(entry["values"]) == 2
            assert all(math.isfinite(v) and v >= -1e-9 for v in entry["values"])
            assert entry["low"] <= entry["mean"] <= entry["high"]
            assert math.isfinite(entry["reward_correlation"])
    assert set(summary["deep_minus_linear"]) == {"2", "8"}
    for entry in summary["deep_minus_linear"].values():
        assert entry["significant"] is False  # two seeds: no significance claimed
        assert entry["family"] == 2 and entry["seeds"] == 2
        assert entry["sentence"].startswith("deep-maxent minus maxent")
        assert "no significance claimed from fewer than 3 seeds" in entry["sentence"]
    assert {Path(p).stem for p in summary["plots"]} == {
        "value_difference_vs_demos", "rewards", "log_likelihood"}
    for plot in summary["plots"]:
        assert (path / plot).stat().st_size > 1000
    markdown = (path / "summary.md").read_text()
    assert "| 8 |" in markdown and "A --quick smoke run" in markdown
    assert len(TrajectorySet.load(path / "artifacts" / "demonstrations.npz")) == 8
    with np.load(path / "artifacts" / "rewards.npz") as rewards:
        assert set(rewards.files) == {"true", "maxent", "deep_maxent", "apprenticeship"}


def test_the_same_seeds_give_the_same_numbers(tmp_path: Path) -> None:
    first = json.loads((run(_tiny(tmp_path / "a")) / "summary.json").read_text())
    second = json.loads((run(_tiny(tmp_path / "b")) / "summary.json").read_text())
    assert first["deep_minus_linear"] == second["deep_minus_linear"]
    for method in METHODS:
        for count in ("2", "6"):
            assert (first["value_difference"][method][count]["values"]
                    == second["value_difference"][method][count]["values"])


def test_three_seeds_decide_significance_by_holm_over_the_counts(tmp_path: Path) -> None:
    summary = json.loads((run(_tiny(tmp_path)) / "summary.json").read_text())
    entries = summary["deep_minus_linear"]
    assert set(entries) == {"2", "6"}
    for entry in entries.values():
        assert entry["seeds"] == 3 and entry["family"] == 2
        assert entry["p_holm"] >= entry["p_value"]
        assert entry["significant"] == (entry["p_holm"] < 0.05)
        assert entry["low"] <= entry["mean"] <= entry["high"]
        assert entry["mean"] == pytest.approx(np.mean(entry["values"]))


def test_a_resumed_run_computes_only_the_missing_cell(tmp_path: Path) -> None:
    config = _tiny(tmp_path, seeds=(0, 1), demo_counts=(2,), methods=("maxent", "deep-maxent"))
    path = run(config)
    first = json.loads((path / "summary.json").read_text())
    (path / "summary.json").unlink()
    (path / "cells" / "seed-1" / "demos-2" / "deep-maxent.pkl").unlink()
    resumed = json.loads((run(_tiny(
        tmp_path, seeds=(0, 1), demo_counts=(2,), methods=("maxent", "deep-maxent"),
        run=RunOptions(resume=str(path), progress=False))) / "summary.json").read_text())
    assert resumed["cells"] == {"loaded": 3, "computed": 1}
    for method in ("maxent", "deep-maxent"):  # the recomputed cell's seconds differ
        for key in ("mean", "low", "high", "values", "reward_correlation"):
            assert resumed["value_difference"][method]["2"][key] == \
                first["value_difference"][method]["2"][key]
    assert resumed["deep_minus_linear"] == first["deep_minus_linear"]


def test_parallel_cells_give_the_same_figures(tmp_path: Path) -> None:
    small = {"seeds": (0, 1), "demo_counts": (2,)}
    one = json.loads((run(_tiny(tmp_path / "a", **small)) / "summary.json").read_text())
    two = json.loads((run(_tiny(tmp_path / "b", **small, run=RunOptions(
        workers=2, out_root=str(tmp_path / "b"), progress=False)))
                      / "summary.json").read_text())
    for method in METHODS:
        assert one["value_difference"][method]["2"]["values"] == \
            two["value_difference"][method]["2"]["values"]


def test_per_seed_worlds_differ_and_a_fixed_world_does_not(tmp_path: Path) -> None:
    config = _tiny(tmp_path)
    assert not np.array_equal(seed_world(config, 0).reward, seed_world(config, 1).reward)
    fixed = _tiny(tmp_path, worlds="fixed")
    np.testing.assert_array_equal(seed_world(fixed, 0).reward, seed_world(fixed, 1).reward)
    # the run seed places the objects
    moved = _tiny(tmp_path, worlds="fixed", run=RunOptions(seed=1, progress=False))
    assert not np.array_equal(seed_world(fixed, 0).reward, seed_world(moved, 0).reward)


def test_a_subset_of_methods_skips_the_comparison(tmp_path: Path) -> None:
    summary = json.loads((run(_tiny(tmp_path, methods=("apprenticeship",)))
                          / "summary.json").read_text())
    assert set(summary["value_difference"]) == {"apprenticeship"}
    assert summary["deep_minus_linear"] == {}


@pytest.mark.parametrize(("changes", "message"), [
    ({"seeds": (3,)}, "seeds: expected at least 2 distinct"),
    ({"world": ObjectWorldConfig(seed=4, horizon=8)}, "world.seed: irl-objectworld places"),
    ({"demo_counts": (0, 4)}, "demo_counts: expected positive counts"),
    ({"methods": ()}, "methods: expected distinct entries"),
    ({"methods": ("maxent", "maxent")}, "methods: expected distinct entries"),
    ({"methods": ("gail",)}, "methods: expected each entry in"),
    ({"world": ObjectWorldConfig(horizon=None, discount=0.9)}, "horizon: MaxEnt IRL needs"),
    ({"maxent": MaxEntConfig(variant="trajectory")},
     "maxent.variant and deep.variant: expected the same")])
def test_config_rejects_bad_values_naming_the_field(tmp_path: Path, changes: dict[str, object],
                                                    message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _tiny(tmp_path, **changes)
