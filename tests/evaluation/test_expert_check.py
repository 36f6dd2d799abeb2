"""The expert check: recovery after forced mistakes, u, label predictability, the verdict."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from mimetic.envs.lane_keeping import LaneKeepingExpert
from mimetic.envs.tasks import lane_keeping_task
from mimetic.evaluation.expert_check import (
    ExpertCheckConfig,
    check_expert,
    label_disagreement,
    run,
)
from mimetic.reporting.study import RunOptions

sys.path.insert(0, str(Path(__file__).parents[1] / "reporting"))
from report_check import report_problems


def test_labels_that_are_a_function_of_the_features_agree_with_their_neighbours() -> None:
    generator = np.random.default_rng(0)
    features = generator.uniform(-1, 1, (2000, 2))
    groups = np.arange(2000) % 10
    smooth = np.sin(3 * features[:, :1])
    noise = generator.uniform(-1, 1, (2000, 1))
    queries = np.arange(0, 2000, 4)
    assert label_disagreement(features, smooth, groups, queries, generator)[0] < 0.1
    assert label_disagreement(features, noise, groups, queries, generator)[0] > 0.8


def test_the_lane_keeper_recovers_and_is_a_teacher() -> None:
    report = check_expert(lane_keeping_task(), ExpertCheckConfig(
        episodes=3, horizon=400, perturbation_steps=(1, 3, 5), run=RunOptions(progress=False)))
    assert report.is_teacher and report.teacher_recovery >= 0.9
    assert report.u >= 0 and "can teach" in report.verdict()
    assert {p.steps for p in report.perturbations} == {1, 3, 5}
    assert len(report.perturbations) == 3 * 3 * 2  # episodes x lengths x kinds
    assert report.expert_cost[0] < report.horizon / 10
    assert report.random_return[0] < report.expert_return[0]
    assert set(report.disagreement) == {"expert_states", "recovery_states"}


def test_an_expert_that_cannot_recover_is_not_a_teacher() -> None:
    # a sluggish lane keeper: it barely steers back after being pushed
    weak = dataclasses.replace(lane_keeping_task(),
                               expert=LaneKeepingExpert(heading_gain=0.01, max_approach=0.05))
    report = check_expert(weak, ExpertCheckConfig(
        episodes=3, horizon=300, perturbation_steps=(4, 5), kinds=("lock",),
        run=RunOptions(progress=False)))
    assert not report.is_teacher
    assert "NOT a DAgger teacher" in report.verdict()
    assert report.extra_cost["lock"][5] > 10


def test_a_horizon_too_short_to_recover_in_says_so() -> None:
    report = check_expert(lane_keeping_task(), ExpertCheckConfig(
        episodes=2, horizon=20, perturbation_steps=(1,), run=RunOptions(progress=False)))
    assert not report.perturbations and not report.is_teacher
    assert "not measured" in report.verdict()


def test_run_writes_a_summary_and_a_plot(tmp_path: Path) -> None:
    path = run(ExpertCheckConfig(horizon=150, run=RunOptions(
        quick=True, out_root=str(tmp_path), progress=False)))
    summary = json.loads((path / "summary.json").read_text())
    assert summary["is_teacher"] in (True, False)
    assert set(summary["recovery"]["lock"]) == {"1", "5", "10"}
    assert (path / summary["plots"][0]).exists()
    assert "recover" in (path / "summary.md").read_text()
    assert report_problems(path) == []  # the report shows the plot and the text as written


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="perturbation_steps"):
        ExpertCheckConfig(perturbation_steps=(0,))
    with pytest.raises(ValueError, match="settle_steps"):
        ExpertCheckConfig(recovery_steps=5, settle_steps=10)
    with pytest.raises(ValueError, match="env"):
        ExpertCheckConfig(env="pong")  # type: ignore[arg-type]
