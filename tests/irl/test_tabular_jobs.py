"""The tabular train jobs (mimetic train maxent-irl / apprenticeship): demonstration files
that rebuild their world, id checks, a run directory."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from mimetic.irl.maxent import MaxEntConfig
from mimetic.irl.tabular_jobs import (
    TrainMaxEntConfig,
    check_demonstrations,
    demonstration_record,
    train,
    world_of_demos,
)
from mimetic.tabular.gridworld import GridWorldConfig, gridworld
from mimetic.tabular.sampling import DemonstratorConfig, demonstrations


def test_a_demonstrations_file_rebuilds_its_world(tmp_path: Path) -> None:

    world = GridWorldConfig(size=6, macrocells=2, horizon=8)
    demos = demonstrations(gridworld(world), 5, 0, DemonstratorConfig())
    path = str(demos.save(tmp_path / "demos.npz",
                          metadata=demonstration_record(world, DemonstratorConfig(), 0)))
    assert world_of_demos(path, GridWorldConfig()) == world  # no world options: the file's
    assert world_of_demos(path, world) == world
    with pytest.raises(ValueError, match=r"--size 6 \(not 9\).*drop the world options"):
        world_of_demos(path, replace(world, size=9))
    run_dir = train(TrainMaxEntConfig(demos=path, out_root=str(tmp_path / "runs"),
                                      algorithm=MaxEntConfig(max_iterations=5), progress=False))
    assert json.loads((run_dir / "config.json").read_text())["world"]["size"] == 6
    legacy = str(demos.save(tmp_path / "legacy.npz"))  # no record: the options' world
    assert world_of_demos(legacy, GridWorldConfig(size=7)) == GridWorldConfig(size=7)
    with pytest.raises(ValueError, match=r"legacy.npz: trajectory 0, step \d+: observation id "
                                         r"\d+ outside \[0, 4\)"):
        check_demonstrations(gridworld(GridWorldConfig(size=2, macrocells=1)), demos, legacy)
    other = str(demos.save(tmp_path / "ow.npz", metadata={"world": {"kind": "objectworld"}}))
    with pytest.raises(ValueError, match="'objectworld' world"):
        world_of_demos(other, GridWorldConfig())
