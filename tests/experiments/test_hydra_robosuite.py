"""``mimetic run hydra-robosuite`` end to end on a tiny budget (and resumed)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="the HYDRA study needs the robosuite extra")

from mimetic.data.store import DemonstrationStore
from mimetic.experiments.hydra_robosuite import (
    METHODS,
    HydraRobosuiteStudyConfig,
    run,
)
from mimetic.reporting.study import RunOptions

pytestmark = pytest.mark.slow


def test_a_tiny_study_reports_every_method_with_intervals(tmp_path: Path) -> None:
    path = run(HydraRobosuiteStudyConfig(tasks=("Lift",), demonstrations=(1, 2), training_seeds=2,
                                    evaluation_episodes=2, steps=20,
                                    run=RunOptions(workers=2, progress=False,
                                                   out_root=str(tmp_path))))
    summary = json.loads((path / "summary.json").read_text())
    lift = summary["tasks"]["Lift"]
    assert lift["demonstrator_success"] == 1.0 and lift["demonstrator_attempts"] == 4
    assert 0.1 < lift["demonstration_dense_share"] < 0.5
    for count in (1, 2):
        for method in METHODS:
            cell = lift["cells"][f"{count}/{method}"]
            success = cell["success"]
            assert success["low"] <= success["mean"] <= success["high"]  # t: may pass 0, 1
            assert 0.0 <= success["bootstrap_low"] <= success["bootstrap_high"] <= 1.0
            assert success["seeds"] == 2
            assert len(cell["per_seed"]) == 2
            if method.startswith("hydra"):
                assert 0.0 <= cell["dense_fraction"] <= 1.0
    assert len(lift["differences"]) == 2 * len(METHODS)  # HYDRA vs 4, relabelled BC vs BC
    assert np.array(lift["cells"]["2/hydra"]["episodes"]).shape == (2, 2)
    for difference in lift["differences"]:  # 2 seeds: an interval, but no claim
        assert difference["family"] == 2 * len(METHODS) and not difference["significant"]
        assert "no significance claimed from fewer than 3 seeds" in difference["sentence"]
    assert lift["plots"] == ["plots/lift-success.png", "plots/lift-modes.png"]
    assert lift["videos"] == ["videos/lift-bc-gmm.mp4", "videos/lift-hydra.mp4"]
    for name in lift["plots"] + lift["videos"]:
        assert (path / name).stat().st_size > 1000
    assert not list(path.glob("*.png")) and not list(path.glob("*.mp4"))
    store = DemonstrationStore(path / "lift-demonstrations.hdf5")
    assert len(store) == 2
    episode = store.episode(0)
    assert episode.labels is not None and set(np.unique(episode.labels["modes"])) == {0, 1}
    text = (path / "summary.md").read_text()
    assert "| HYDRA |" in text and "HYDRA minus BC (Gaussian)" in text
    assert all(f"]({name})" in text for name in lift["plots"] + lift["videos"])


def test_a_resumed_study_recomputes_only_the_missing_cell(tmp_path: Path) -> None:
    config = HydraRobosuiteStudyConfig(tasks=("Lift",), demonstrations=(1,),
                                  methods=("bc-gaussian", "hydra"), training_seeds=1,
                                  evaluation_episodes=1, steps=5, videos=False,
                                  save_demonstrations=False,
                                  run=RunOptions(workers=1, progress=False,
                                                 out_root=str(tmp_path)))
    path = run(config)
    first = json.loads((path / "summary.json").read_text())
    assert first["cells"] == {"loaded": 0, "computed": 3}  # demonstrations, 2 learners
    (path / "summary.json").unlink()
    (path / "cells" / "Lift" / "1-demos" / "hydra" / "seed-0.pkl").unlink()
    run(replace(config, run=replace(config.run, resume=str(path))))
    second = json.loads((path / "summary.json").read_text())
    assert second["cells"] == {"loaded": 2, "computed": 1}
    assert second["tasks"]["Lift"]["cells"] == first["tasks"]["Lift"]["cells"]


def test_bad_options_are_named() -> None:
    with pytest.raises(ValueError, match="methods"):
        HydraRobosuiteStudyConfig(methods=("dagger",))
    with pytest.raises(ValueError, match="demonstrations"):
        HydraRobosuiteStudyConfig(demonstrations=(0,))
