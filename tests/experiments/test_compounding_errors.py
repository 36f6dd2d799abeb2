"""The compounding-errors study end to end on a tiny budget, and its exponent fit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mimetic.algorithms.bc import LearnerConfig
from mimetic.experiments.compounding_errors import CompoundingErrorsConfig, growth_exponent, run
from mimetic.policies.bc import BCConfig
from mimetic.training.config import TrainerConfig


def tiny(steps: int, batch_size: int = 8, keypoints: int = 4, **policy: object) -> LearnerConfig:
    """A tiny learner: a small network, a few steps."""
    return LearnerConfig(BCConfig(head="deterministic", hidden=(8,), features=8,
                                  keypoints=keypoints, conv_strides=(2, 2, 1),
                                  **policy),  # type: ignore[arg-type]
                         TrainerConfig(steps=steps, batch_size=batch_size, checkpoint_every=0))


def test_growth_exponent_recovers_power_laws() -> None:
    horizons = np.array([10.0, 20.0, 40.0, 80.0])
    assert growth_exponent(horizons, 3.0 * horizons**2) == pytest.approx(2.0)
    assert growth_exponent(horizons, 0.5 * horizons) == pytest.approx(1.0)


def test_run_gives_both_learners_equal_labels_and_reports_exponents(tmp_path: Path) -> None:
    config = CompoundingErrorsConfig(
        horizons=(5, 10), episodes=2, dagger_rounds=2, evaluation_episodes=2,
        learner=LearnerConfig(BCConfig(head="deterministic", hidden=(16,), features=16),
                              TrainerConfig(steps=30, checkpoint_every=0)),
        out_root=str(tmp_path), progress=False)
    summary = json.loads((run(config) / "summary.json").read_text())
    assert [r["horizon"] for r in summary["rows"]] == [5, 10]
    for row in summary["rows"]:
        assert row["labels_bc"] == row["labels_dagger"] == 2 * row["horizon"]
        assert row["bc_cost"] >= 0 and row["dagger_cost"] >= 0
    assert np.isfinite(summary["bc_exponent"]) and np.isfinite(summary["dagger_exponent"])


def test_label_budgets_must_split_evenly() -> None:
    with pytest.raises(ValueError, match="dagger_rounds: expected >= 2 and dividing"):
        CompoundingErrorsConfig(episodes=5, dagger_rounds=2)


def test_carracing_from_pixels_runs_with_the_privileged_expert(tmp_path: Path) -> None:
    pytest.importorskip("Box2D", reason="CarRacing needs the box2d extra")
    config = CompoundingErrorsConfig(
        env="carracing", horizons=(4, 8), episodes=2, dagger_rounds=2, evaluation_episodes=1,
        pixel_learner=tiny(2, 4, keypoints=2),
        steps_per_label=0.25, out_root=str(tmp_path), progress=False)
    path = run(config)
    summary = json.loads((path / "summary.json").read_text())
    assert summary["env"] == "CarRacing-v3"
    assert [r["labels_dagger"] for r in summary["rows"]] == [8, 16]
    assert "CarRacing-v3" in (path / "summary.md").read_text()
    with pytest.raises(ValueError, match="env"):
        CompoundingErrorsConfig(env="pong")  # type: ignore[arg-type]
