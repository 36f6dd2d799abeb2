"""bc-metaworld end to end on a tiny budget (needs the metaworld extra)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.algorithms.bc import LearnerConfig
from mimetic.data.store import DemonstrationStore, check_store
from mimetic.experiments.bc_metaworld import BcMetaWorldConfig, run
from mimetic.policies.bc import BCConfig
from mimetic.training.config import TrainerConfig

pytest.importorskip("metaworld")


def tiny(steps: int, batch_size: int = 8, keypoints: int = 4, **policy: object) -> LearnerConfig:
    """A tiny learner: a small network, a few steps."""
    return LearnerConfig(BCConfig(head="deterministic", hidden=(8,), features=8,
                                  keypoints=keypoints, conv_strides=(2, 2, 1),
                                  **policy),  # type: ignore[arg-type]
                         TrainerConfig(steps=steps, batch_size=batch_size, checkpoint_every=0))


def test_run_reports_success_from_state_and_pixels(tmp_path: Path) -> None:
    config = BcMetaWorldConfig(tasks=("reach-v3",), demonstrations=2, horizon=15,
                               evaluation_episodes=1, image_size=16, state_learner=tiny(3),
                               pixel_learner=tiny(3), out_root=str(tmp_path), progress=False)
    path = run(config)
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
    for relative in summary["plots"] + summary["videos"]:
        assert (path / relative).stat().st_size > 0
