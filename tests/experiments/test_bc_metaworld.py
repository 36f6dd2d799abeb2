"""bc-metaworld end to end on a tiny budget (needs the metaworld extra), and resuming it."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import pytest

from mimetic.algorithms.bc import LearnerConfig
from mimetic.data.store import DemonstrationStore, check_store
from mimetic.experiments.bc_metaworld import BcMetaWorldStudyConfig, run
from mimetic.policies.bc import BCConfig
from mimetic.reporting.study import RunOptions
from mimetic.training.config import TrainerConfig

pytest.importorskip("metaworld")


def tiny(steps: int, batch_size: int = 8, keypoints: int = 4, **policy: object) -> LearnerConfig:
    """A tiny learner: a small network, a few steps."""
    return LearnerConfig(BCConfig(head="deterministic", hidden=(8,), features=8,
                                  keypoints=keypoints, conv_strides=(2, 2, 1),
                                  **policy),  # type: ignore[arg-type]
                         TrainerConfig(steps=steps, batch_size=batch_size, checkpoint_every=0))


def _config(tmp_path: Path, **changes: object) -> BcMetaWorldStudyConfig:
    config = BcMetaWorldStudyConfig(tasks=("reach-v3",), demonstrations=2, horizon=15,
                               evaluation_episodes=1, image_size=16, state_learner=tiny(3),
                               pixel_learner=tiny(3),
                               run=RunOptions(out_root=str(tmp_path), progress=False))
    return replace(config, **changes)  # type: ignore[arg-type]


def test_run_reports_success_from_state_and_pixels(tmp_path: Path) -> None:
    path = run(_config(tmp_path))
    summary = json.loads((path / "summary.json").read_text())
    (row,) = summary["rows"]
    assert row["task"] == "reach-v3"
    for key in ("expert_success", "state_success", "pixels_success"):
        assert 0.0 <= row[key] <= 1.0
    store_path = path / "artifacts" / "demos_reach-v3.hdf5"
    assert check_store(store_path) == []
    store = DemonstrationStore(store_path)
    assert len(store) == 2
    episode = store.episode(0)
    assert set(episode.observation_keys or ()) == {"corner", "gripperPOV", "proprio", "state"}
    assert store.env_args["env_name"] == "mimetic/MetaWorld-v0"
    assert len(summary["videos"]) == 3
    assert summary["plots"] == ["plots/success.png"]
    for relative in summary["plots"] + summary["videos"]:
        assert (path / relative).stat().st_size > 0
    with (path / "metrics.csv").open() as handle:  # the cell's training curves reach it
        series = {r["series"] for r in csv.DictReader(handle)}
    assert {"reach-v3_state", "reach-v3_pixels", "tasks"} <= series


def test_a_resumed_run_recomputes_only_the_missing_cell(tmp_path: Path) -> None:
    config = _config(tmp_path, tasks=("reach-v3", "drawer-open-v3"), videos=False)
    path = run(config)
    first = json.loads((path / "summary.json").read_text())
    assert first["cells"] == {"loaded": 0, "computed": 2}
    (path / "summary.json").unlink()
    (path / "cells" / "drawer-open-v3.pkl").unlink()
    run(replace(config, run=replace(config.run, resume=str(path))))
    second = json.loads((path / "summary.json").read_text())
    assert second["cells"] == {"loaded": 1, "computed": 1}
    assert second["rows"] == first["rows"]


def test_quick_shrinks_the_run_once() -> None:
    quick = BcMetaWorldStudyConfig(run=RunOptions(quick=True)).effective()
    assert quick.tasks == ("reach-v3",) and quick.demonstrations == 5
    assert quick.evaluation_episodes == 3 and quick.pixel_learner.trainer.steps == 200
    assert quick.effective() == quick
