"""``mimetic run hydra-robosuite`` end to end on a tiny budget, and ``hydra-demos``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="the HYDRA study needs the robosuite extra")

from mimetic.cli import main
from mimetic.data.store import DemonstrationStore
from mimetic.experiments.hydra_robosuite import (
    METHODS,
    HydraRobosuiteConfig,
    run,
)

pytestmark = pytest.mark.slow


def test_a_tiny_study_reports_every_method_with_intervals(tmp_path: Path) -> None:
    path = run(HydraRobosuiteConfig(tasks=("Lift",), demonstrations=(1, 2), training_seeds=2,
                                    evaluation_episodes=2, steps=20, workers=2,
                                    progress=False, out_root=str(tmp_path)))
    summary = json.loads((path / "summary.json").read_text())
    lift = summary["tasks"]["Lift"]
    assert lift["demonstrator_success"] == 1.0 and lift["demonstrator_attempts"] == 4
    assert 0.1 < lift["demonstration_dense_share"] < 0.5
    for count in (1, 2):
        for method in METHODS:
            cell = lift["cells"][f"{count}/{method}"]
            success = cell["success"]
            assert 0.0 <= success["low"] <= success["mean"] <= success["high"] <= 1.0
            assert len(cell["per_seed"]) == 2
            if method.startswith("hydra"):
                assert 0.0 <= cell["dense_fraction"] <= 1.0
    assert len(lift["differences"]) == 2 * len(METHODS)  # HYDRA vs 4, relabelled BC vs BC
    assert np.array(lift["cells"]["2/hydra"]["episodes"]).shape == (2, 2)
    assert all("significant" in d["sentence"] for d in lift["differences"])
    for name in ("lift-success.png", "lift-modes.png", "lift-hydra.mp4", "lift-bc-gmm.mp4"):
        assert (path / name).stat().st_size > 1000
    store = DemonstrationStore(path / "lift-demonstrations.hdf5")
    assert len(store) == 2
    episode = store.episode(0)
    assert episode.labels is not None and set(np.unique(episode.labels["modes"])) == {0, 1}
    text = (path / "summary.md").read_text()
    assert "| HYDRA |" in text and "HYDRA minus BC (Gaussian)" in text


def test_hydra_demos_writes_a_store_that_train_hydra_reads(tmp_path: Path) -> None:
    out = tmp_path / "demos.hdf5"
    assert main(["run", "hydra-demos", "--episodes", "2", "--out", str(out)]) == 0
    assert main(["run", "hydra-demos", "--episodes", "1", "--seed", "5", "--out",
                 str(out)]) == 0  # appends
    store = DemonstrationStore(out)
    assert len(store) == 3 and store.env_args["env_name"] == "robosuite/Lift"
    assert main(["train", "hydra", "--data", str(out), "--trainer.steps", "5",
                 "--trainer.batch-size", "8", "--no-progress", "--out-root",
                 str(tmp_path / "runs")]) == 0
    (summary,) = (tmp_path / "runs").glob("train-hydra-*/summary.json")
    assert json.loads(summary.read_text())["windows"] == sum(store.info()["lengths"])


def test_bad_options_are_named() -> None:
    with pytest.raises(ValueError, match="methods"):
        HydraRobosuiteConfig(methods=("dagger",))
    with pytest.raises(ValueError, match="demonstrations"):
        HydraRobosuiteConfig(demonstrations=(0,))
