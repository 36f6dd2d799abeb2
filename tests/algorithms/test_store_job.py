"""The one store job: every policy in the table trains as ``mimetic train NAME --data FILE``,
a policy with no job config of its own through the generic one."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from mimetic.algorithms import store_job
from mimetic.algorithms.bc import TrainBCConfig
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore
from mimetic.policies import table
from mimetic.policies.bc import BCConfig
from mimetic.policies.checkpoint import load_policy
from mimetic.registry import _EXPLICIT_TRAINERS, TRAINERS, Entry, with_policy_jobs
from mimetic.reporting.runs import created_count, created_since
from mimetic.training.config import TrainerConfig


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


def _job(data: str, steps: int, **changes: Any) -> TrainBCConfig:
    return TrainBCConfig(data=data, progress=False, policy=BCConfig(hidden=(8,), features=8),
                         trainer=TrainerConfig(steps=steps, batch_size=4, checkpoint_every=2,
                                               log_every=1, keep_last=1), **changes)


def test_resume_auto_needs_a_fixed_run_directory(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"resume: 'auto' .* add --run-dir DIR"):
        TrainBCConfig(resume="auto")
    with pytest.raises(ValueError, match=r"run_dir .* and out_root .*: expected one of them"):
        TrainBCConfig(run_dir=str(tmp_path), out_root=str(tmp_path))


def test_a_fixed_run_directory_resumes_from_its_newest_loadable_checkpoint(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = _store(tmp_path)
    straight = store_job.run(_job(data, 8, out_root=str(tmp_path / "straight")))
    assert straight is not None
    folder = tmp_path / "fixed"
    before = created_count()
    first = store_job.run(_job(data, 5, run_dir=str(folder), resume="auto"))  # from scratch
    assert first == folder and created_since(before) == [folder]  # reports reach it
    assert "no checkpoint to resume" in capsys.readouterr().err
    assert json.loads((folder / "summary.json").read_text())["resumed_step"] is None
    checkpoints = folder / "checkpoints"
    assert sorted(p.name for p in checkpoints.iterdir()) == [
        "final.safetensors", "step_0000004.safetensors"]  # keep_last 1
    damaged = bytearray((checkpoints / "final.safetensors").read_bytes())
    damaged[len(damaged) // 2] ^= 1
    (checkpoints / "final.safetensors").write_bytes(bytes(damaged))
    store_job.run(_job(data, 8, run_dir=str(folder), resume="auto"))  # longer, same folder
    err = capsys.readouterr().err
    assert "final.safetensors: damaged checkpoint" in err and "skipped" in err
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["resumed_step"] == 4 and summary["steps"] == 8
    assert summary["resumed_from"].endswith("step_0000004.safetensors")
    rows = (folder / "metrics.csv").read_text().splitlines()
    assert [int(r.split(",")[1]) for r in rows[1:]] == list(range(8))  # each step once
    assert rows == (straight / "metrics.csv").read_text().splitlines()
    reference = load_policy(straight / "checkpoints" / "final.safetensors")
    for a, b in zip(load_policy(checkpoints / "final.safetensors").parameters(),
                    reference.parameters(), strict=True):
        assert torch.equal(a, b)


def test_a_failed_attempt_in_a_fixed_run_directory_is_marked_failed(tmp_path: Path) -> None:
    from mimetic.cli import main

    data, folder = _store(tmp_path), tmp_path / "fixed"
    common = ["train", "bc", "--data", data, "--trainer.steps", "4", "--trainer.batch-size",
              "4", "--trainer.checkpoint-every", "2", "--policy.features", "8", "--no-progress",
              "--run-dir", str(folder), "--resume", "auto"]
    assert main([*common, "--policy.hidden", "8"]) == 0
    # a restart with other policy settings cannot resume the run's checkpoints
    assert main([*common, "--policy.hidden", "16"]) == 2
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "failed" and "same policy settings" in summary["error"]
    assert (folder / "report.html").is_file()
