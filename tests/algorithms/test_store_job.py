"""The one store job: every policy in the table trains as ``mimetic train NAME --data FILE``,
a policy with no job config of its own through the generic one."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from mimetic.algorithms import store_job
from mimetic.algorithms.bc import TrainBCConfig
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore
from mimetic.policies import table
from mimetic.policies.bc import BCConfig
from mimetic.policies.checkpoint import load_policy
from mimetic.registry import _EXPLICIT_TRAINERS, TRAINERS, Entry, with_policy_jobs


def _store(tmp: Path) -> str:
    rng = np.random.default_rng(0)
    store = DemonstrationStore.create(tmp / "demos.hdf5", "synthetic")
    store.append([Trajectory(observations={"proprio": rng.normal(size=(7, 3))},
                             actions=rng.normal(size=(6, 2))) for _ in range(3)])
    return str(store.path)


def test_a_policy_only_in_the_table_gets_the_generic_job(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    monkeypatch.setitem(table.POLICIES, "my-bc", "mimetic.policies.bc:BCPolicy")
    jobs = with_policy_jobs(_EXPLICIT_TRAINERS, table.POLICIES)
    assert set(jobs) == set(TRAINERS) | {"my-bc"}
    assert jobs["bc"] is TRAINERS["bc"]  # an explicit job stays
    entry: Entry = jobs["my-bc"]
    config = entry.load_config()
    assert type(config).__name__ == "TrainMyBcConfig" and config.name == "my-bc"
    shared = {f.name for f in dataclasses.fields(store_job.StoreJobConfig)}
    assert {f.name for f in dataclasses.fields(config)} == shared | {"policy"}
    assert isinstance(config.policy, BCConfig)
    config = dataclasses.replace(config, data=_store(tmp_path), out_root=str(tmp_path / "runs"),
                                 progress=False, policy=BCConfig(hidden=(8,), features=8),
                                 trainer=dataclasses.replace(config.trainer, steps=2,
                                                             batch_size=4))
    run_dir = entry.load_run()(config)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["algorithm"] == "my-bc" and summary["steps"] == 2
    assert load_policy(run_dir / summary["checkpoint"]).name == "bc"


def test_the_explicit_jobs_share_the_store_job_fields() -> None:
    shared = {f.name for f in dataclasses.fields(store_job.StoreJobConfig)}
    for name in ("bc", "diffusion", "hydra"):
        fields = {f.name for f in dataclasses.fields(TRAINERS[name].load_config())}
        assert shared | {"policy"} <= fields, name
    assert TrainBCConfig.name == "bc"
    with pytest.raises(ValueError, match="data: expected a demonstration store"):
        store_job.run(TrainBCConfig())
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        store_job.nothing  # noqa: B018
