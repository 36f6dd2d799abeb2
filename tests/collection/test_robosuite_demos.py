"""``mimetic record robosuite``: HYDRA-labelled demonstrations appended to a store."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("robosuite", reason="recording needs the robosuite extra")

from mimetic.cli import main
from mimetic.collection.robosuite_demos import RobosuiteDemosConfig
from mimetic.data.store import DemonstrationStore

pytestmark = pytest.mark.slow


def test_record_robosuite_writes_a_store_that_train_hydra_reads(tmp_path: Path) -> None:
    out = tmp_path / "demos.hdf5"
    assert main(["record", "robosuite", "--episodes", "2", "--out", str(out)]) == 0
    assert main(["record", "robosuite", "--episodes", "1", "--seed", "5", "--out",
                 str(out)]) == 0  # appends
    store = DemonstrationStore(out)
    assert len(store) == 3 and store.env_args["env_name"] == "robosuite/Lift"
    assert main(["train", "hydra", "--data", str(out), "--trainer.steps", "5",
                 "--trainer.batch-size", "8", "--no-progress", "--out-root",
                 str(tmp_path / "runs")]) == 0
    (summary,) = (tmp_path / "runs").glob("train-hydra-*/summary.json")
    assert json.loads(summary.read_text())["windows"] == sum(store.info()["lengths"])


def test_bad_options_are_named() -> None:
    with pytest.raises(ValueError, match="episodes"):
        RobosuiteDemosConfig(episodes=0)
    with pytest.raises(ValueError, match="out: expected a file name"):
        RobosuiteDemosConfig(out="")
