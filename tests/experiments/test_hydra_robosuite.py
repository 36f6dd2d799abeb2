"""``mimetic run hydra-robosuite`` end to end on a tiny budget (and resumed)."""

from __future__ import annotations

import json
import shlex
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="the HYDRA study needs the robosuite extra")

from mimetic.cli import parse_command
from mimetic.data.store import DemonstrationStore
from mimetic.experiments.hydra_robosuite import (
    HydraRobosuiteStudyConfig,
    rows_of,
    run,
)
from mimetic.policies.hydra import HydraConfig
from mimetic.reporting.study import RunOptions

pytestmark = pytest.mark.slow


def test_a_tiny_study_reports_every_method_with_intervals(tmp_path: Path) -> None:
    methods = ("bc-gmm", "bc-gmm-relabelled", "bc-rnn", "hydra-no-history", "hydra")
    config = HydraRobosuiteStudyConfig(tasks=("Lift",), demonstrations=(1, 2), methods=methods,
                                       training_seeds=2, evaluation_episodes=2, steps=20,
                                       batch_size=16,
                                       run=RunOptions(workers=2, progress=False,
                                                      out_root=str(tmp_path)))
    rows = [row for row, _, _ in rows_of(config)]
    assert len(rows) == len(methods) + 2  # each HYDRA learner executed two ways
    path = run(config)
    summary = json.loads((path / "summary.json").read_text())
    lift = summary["tasks"]["Lift"]
    assert lift["demonstrator_success"] == 1.0 and lift["demonstrator_attempts"] == 4
    assert 0.1 < lift["demonstration_dense_share"] < 0.5
    for count in (1, 2):
        for row in rows:
            cell = lift["cells"][f"{count}/{row}"]
            success = cell["success"]
            assert success["low"] <= success["mean"] <= success["high"]  # t: may pass 0, 1
            assert 0.0 <= success["bootstrap_low"] <= success["bootstrap_high"] <= 1.0
            assert success["seeds"] == 2
            assert len(cell["per_seed"]) == 2
            if row.startswith("hydra"):
                assert 0.0 <= cell["dense_fraction"] <= 1.0
        for method in methods:  # each learner's training time, measured
            budget = lift["budget"][f"{count}/{method}"]
            assert budget["train_cpu_seconds"] > 0 and budget["evaluation_wall_seconds"] > 0
    # HYDRA (track) against every other row, and relabelled BC against BC, per count
    assert len(lift["differences"]) == 2 * len(rows)
    assert np.array(lift["cells"]["2/hydra"]["episodes"]).shape == (2, 2)
    for difference in lift["differences"]:  # 2 seeds: an interval, but no claim
        assert difference["family"] == 2 * len(rows) and not difference["significant"]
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
    assert "| HYDRA (track) |" in text and "BC (GMM), relabelled minus BC (GMM)" in text
    assert "| HYDRA (track) |" in text and "| HYDRA (servo) |" in text
    assert "HYDRA (track) minus BC-RNN at 2 demonstrations" in text
    assert "HYDRA (track) minus HYDRA, no history (track)" in text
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
    with pytest.raises(ValueError, match="executions"):
        HydraRobosuiteStudyConfig(executions=("track", "track"))
    with pytest.raises(ValueError, match=r"hydra\.execution"):
        HydraRobosuiteStudyConfig(executions=("servo", "track"))
    with pytest.raises(ValueError, match=r"hydra\.history"):
        HydraRobosuiteStudyConfig(hydra=HydraConfig(history=1))


def test_the_gpu_scripts_commands_parse_to_the_full_grid() -> None:
    script = Path(__file__).parents[2] / "scripts" / "hydra-full-grid.sh"
    printed = subprocess.run(["bash", str(script), "--print"], check=True, capture_output=True,
                             text=True).stdout.splitlines()
    assert len(printed) == 2
    for line, observation in zip(printed, ("state", "pixels"), strict=True):
        words = shlex.split(line)
        assert words[:3] == ["mimetic", "run", "hydra-robosuite"]
        config, code = parse_command("run", "hydra-robosuite", words[3:])
        assert code == 0 and isinstance(config, HydraRobosuiteStudyConfig)
        assert config.observation == observation
        assert config.tasks == ("Lift", "Stack", "PickPlaceCan")
        assert config.demonstrations == (25, 50, 100, 200)
        assert (config.training_seeds, config.evaluation_episodes, config.steps) == (5, 50,
                                                                                     30_000)
        assert (config.hydra.history, config.hydra.rnn_hidden, config.hydra.rnn_layers) == (
            10, 400, 2)
