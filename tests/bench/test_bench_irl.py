"""The IRL benchmark runs, and the dense reference computes the same gradient as ours."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mimetic.bench.dense_reference import dense_maxent_gradient, dense_transitions
from mimetic.bench.irl import IrlBenchConfig, run
from mimetic.irl.maxent import demonstration_statistics, maxent_step
from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.sampling import demonstrations


@pytest.mark.parametrize("slip", [0.0, 0.3])
@pytest.mark.parametrize("variant", ["trajectory", "causal"])
def test_dense_reference_gradient_equals_sparse_gradient(slip: float, variant: str) -> None:
    mdp = gridworld(size=5, slip=slip, macrocells=5, horizon=12, discount=0.95)
    statistics = demonstration_statistics(mdp, demonstrations(mdp, 6, seed=1))
    theta = np.random.default_rng(0).normal(size=mdp.num_features)
    ours = maxent_step(mdp, theta, statistics, variant).gradient  # type: ignore[arg-type]
    dense = dense_maxent_gradient(mdp, dense_transitions(mdp), theta, statistics,
                                  variant)  # type: ignore[arg-type]
    np.testing.assert_allclose(ours, dense, atol=1e-10)


def test_bench_prints_and_saves_every_case(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = run(IrlBenchConfig(sizes=(4, 8), horizon=10, repeats=1, num_demos=3,
                              out_root=str(tmp_path)))
    rows = json.loads((path / "summary.json").read_text())["rows"]
    assert len(rows) == 2 * 2 * 2  # sizes x slips x variants
    for row in rows:
        assert row["sparse_seconds"] > 0 and row["dense_seconds"] > 0
        assert row["max_gradient_difference"] < 1e-9
    out = capsys.readouterr().out
    assert "sparse s/it" in out and "dense s/it" in out
    assert (path / "plots" / "seconds_per_iteration.png").is_file()


def test_bench_skips_the_dense_reference_when_it_would_not_fit(tmp_path: Path) -> None:
    path = run(IrlBenchConfig(sizes=(6,), slips=(0.0,), variants=("causal",), horizon=5,
                              repeats=1, num_demos=2, dense_max_gb=1e-9,
                              out_root=str(tmp_path)))
    (row,) = json.loads((path / "summary.json").read_text())["rows"]
    assert row["dense_seconds"] is None and row["sparse_seconds"] > 0
