"""The training core: schedules, clipping, EMA, seeding, cadence and exact resume."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from mimetic.algorithms.bc import LearnerConfig
from mimetic.core.types import Trajectory
from mimetic.data.windows import SequenceWindows, WindowSpec
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.runs import RunDirectory, created_count, created_since
from mimetic.training.config import OptimizerConfig, TrainerConfig
from mimetic.training.policy import build_policy, train_policy
from mimetic.training.trainer import (
    TrainingResult,
    learning_rate_factor,
    newest_resumable,
    prune_checkpoints,
    train,
)


def _train(data: Any, learner: LearnerConfig, **options: Any) -> TrainingResult:
    """BC through the one training entry point, with the result's details."""
    return train_policy("bc", data, learner.policy, learner.trainer, **options)

def _demos(count: int = 8, length: int = 12, seed: int = 0) -> list[Trajectory]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        states = rng.normal(size=(length + 1, 3))
        out.append(Trajectory(observations={"proprio": states},
                              actions=np.tanh(states[:length, :2] * 2.0)))
    return out


def _learner(steps: int = 30, **optim: object) -> LearnerConfig:
    return LearnerConfig(BCConfig(hidden=(16,), features=16),
                         TrainerConfig(steps=steps, batch_size=16, checkpoint_every=10,
                                       log_every=5,
                                       optim=OptimizerConfig(**optim)))  # type: ignore[arg-type]


def test_learning_rate_schedules() -> None:
    warm = OptimizerConfig(warmup_steps=4, schedule="cosine")
    assert [learning_rate_factor(s, warm, 12) for s in range(4)] == [0.25, 0.5, 0.75, 1.0]
    assert learning_rate_factor(4, warm, 12) == pytest.approx(1.0)
    assert learning_rate_factor(8, warm, 12) == pytest.approx(0.5)
    assert learning_rate_factor(12, warm, 12) == pytest.approx(0.0, abs=1e-12)
    linear = OptimizerConfig(schedule="linear")
    assert learning_rate_factor(5, linear, 10) == pytest.approx(0.5)
    assert learning_rate_factor(7, OptimizerConfig(), 10) == 1.0
    with pytest.raises(ValueError, match="schedule: expected one of"):
        OptimizerConfig(schedule="step")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ema_decay: expected a value in"):
        OptimizerConfig(ema_decay=1.0)


def test_the_learning_rate_reaching_the_optimiser_follows_the_schedule(tmp_path: Path) -> None:
    run = RunDirectory(tmp_path, tensorboard=False)
    _train(_demos(), _learner(steps=20, learning_rate=0.01, warmup_steps=5,
                                       schedule="linear"), run_dir=run, progress=False)
    rows = [line.split(",") for line in (tmp_path / "metrics.csv").read_text().splitlines()]
    column = rows[0].index("learning_rate")
    logged = {int(r[1]): float(r[column]) for r in rows[1:] if r[0] == "bc"}
    assert logged[0] == pytest.approx(0.002)
    assert logged[10] == pytest.approx(0.01 * (1 - 5 / 15))


def test_gradient_clipping_takes_effect_and_is_logged(tmp_path: Path) -> None:
    clipped = _train(_demos(), _learner(steps=5, grad_clip_norm=1e-4),
                              run_dir=RunDirectory(tmp_path / "a", tensorboard=False),
                              progress=False)
    free = _train(_demos(), _learner(steps=5), progress=False)
    assert "grad_norm" in (tmp_path / "a" / "metrics.csv").read_text()
    moved = [float((a - b).detach().abs().max()) for a, b in zip(clipped.policy.parameters(),
                                                         free.policy.parameters(), strict=True)]
    assert max(moved) > 1e-4
    assert clipped.final_metrics["grad_norm"] > 1e-4  # the norm before clipping


def test_resume_reproduces_an_uninterrupted_run_exactly(tmp_path: Path) -> None:
    demos = _demos()
    config = _learner(steps=30, ema_decay=0.8, warmup_steps=3, schedule="cosine",
                      grad_clip_norm=1.0, name="adamw", weight_decay=0.01)
    straight = _train(demos, config, run_dir=RunDirectory(tmp_path / "a"),
                               progress=False)
    resumed = _train(demos, config, run_dir=RunDirectory(tmp_path / "b"),
                              resume=tmp_path / "a" / "checkpoints" / "step_0000010.safetensors",
                              progress=False)
    for which in ("policy", "raw_policy"):
        for (name, a), (_, b) in zip(getattr(straight, which).state_dict().items(),
                                     getattr(resumed, which).state_dict().items(), strict=True):
            assert torch.equal(a, b), f"{which}.{name}"


def test_resume_refuses_other_settings_or_data(tmp_path: Path) -> None:
    demos = _demos()
    _train(demos, _learner(steps=10), run_dir=RunDirectory(tmp_path, tensorboard=False),
                    progress=False)
    checkpoint = tmp_path / "checkpoints" / "step_0000010.safetensors"
    assert not checkpoint.exists()  # the last step writes final, not step_N
    checkpoint = tmp_path / "checkpoints" / "final.safetensors"
    other_policy = replace(_learner(steps=20), policy=BCConfig(hidden=(8,), features=16))
    with pytest.raises(ValueError, match="resume with the same policy settings"):
        _train(demos, other_policy, resume=checkpoint, progress=False)
    with pytest.raises(ValueError, match="dataset of 96 windows"):
        _train(demos[:4], _learner(steps=20), resume=checkpoint, progress=False)
    with pytest.raises(ValueError, match="only steps and the cadence may change"):
        _train(demos, _learner(steps=20, learning_rate=0.5), resume=checkpoint,
                        progress=False)
    longer = _train(demos, _learner(steps=20), resume=checkpoint, progress=False)
    assert longer.steps == 20


def test_windows_of_other_horizons_train_through_the_same_loop() -> None:
    # a policy that reads only the last observation and first action of longer windows
    demos = _demos()
    windows = SequenceWindows(demos, WindowSpec(1, 1))
    policy, _ = build_policy("bc", windows, BCConfig(hidden=(8,), features=8))
    result = train(policy, windows, TrainerConfig(steps=3, batch_size=8, checkpoint_every=0),
                   progress=False)
    assert result.samples_per_second > 0 and np.isfinite(result.final_metrics["loss"])
    with pytest.raises(ValueError, match="trains on windows"):
        _train(SequenceWindows(demos, WindowSpec(2, 4)), _learner(steps=2),
                        progress=False)
    assert len(BCPolicy.windows_of(demos, BCConfig())) == 8 * 12


def test_asking_for_a_missing_gpu_is_a_clear_error() -> None:
    from mimetic.training.distributed import DistributedContext, resolve_device

    assert resolve_device("cpu", DistributedContext()).type == "cpu"
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    assert resolve_device("auto", DistributedContext()).type == "cpu"
    with pytest.raises(ValueError, match="torch sees no GPU"):
        resolve_device("cuda", DistributedContext())


def _step_names(folder: Path) -> list[str]:
    return sorted(path.name for path in folder.glob("*.safetensors"))


def test_keep_last_keeps_the_newest_step_checkpoints_and_the_final(tmp_path: Path) -> None:
    learner = _learner(steps=12)
    for keep, expected in ((2, ["final", "step_0000006", "step_0000009"]),
                           (0, ["final", "step_0000003", "step_0000006", "step_0000009"])):
        trainer = replace(learner.trainer, checkpoint_every=3, keep_last=keep)
        folder = tmp_path / f"keep{keep}"
        _train(_demos(), replace(learner, trainer=trainer),
               run_dir=RunDirectory(folder, tensorboard=False), progress=False)
        assert _step_names(folder / "checkpoints") == [f"{n}.safetensors" for n in expected]
    with pytest.raises(ValueError, match="keep_last: expected >= 0, got -1"):
        TrainerConfig(keep_last=-1)


def test_pruning_touches_only_older_step_checkpoints(tmp_path: Path) -> None:
    names = ["step_0000010.safetensors", "step_0000002.safetensors", "step_0000030.safetensors",
             "final.safetensors", ".step_0000040.safetensors.abc.tmp", "step_x.safetensors",
             "notes.txt"]
    for name in names:
        (tmp_path / name).write_bytes(b"")
    assert prune_checkpoints(tmp_path, 0) == []
    deleted = prune_checkpoints(tmp_path, 2)
    assert [p.name for p in deleted] == ["step_0000002.safetensors"]  # by step, not by name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(set(names) - {
        "step_0000002.safetensors"})
    assert prune_checkpoints(tmp_path / "missing", 1) == []


def test_the_newest_resumable_checkpoint_skips_damaged_ones(tmp_path: Path) -> None:
    assert newest_resumable(tmp_path / "none") == (None, [])
    _train(_demos(), _learner(steps=30), run_dir=RunDirectory(tmp_path, tensorboard=False),
           progress=False)
    folder = tmp_path / "checkpoints"
    assert newest_resumable(folder) == (folder / "final.safetensors", [])
    data = bytearray((folder / "final.safetensors").read_bytes())
    data[-1] ^= 1
    (folder / "final.safetensors").write_bytes(bytes(data))
    (folder / "step_0000020.safetensors").write_bytes(b"\0" * 12)  # truncated
    found, skipped = newest_resumable(folder)
    assert found == folder / "step_0000010.safetensors"
    assert len(skipped) == 2 and "final.safetensors: damaged checkpoint" in skipped[0]
    assert "step_0000020.safetensors: not a readable" in skipped[1]


def test_a_resumed_run_in_a_reopened_directory_keeps_its_earlier_metric_rows(
        tmp_path: Path) -> None:
    demos = _demos()
    config = _learner(steps=30, ema_decay=0.8)
    straight = _train(demos, config, run_dir=RunDirectory(tmp_path / "a", tensorboard=False),
                      progress=False)
    _train(demos, config, run_dir=RunDirectory(tmp_path / "b", tensorboard=False),
           progress=False)
    # as if killed just after the step-20 checkpoint was written: the final checkpoint and
    # the last rows are missing, and rows past the checkpoint were flushed already
    (tmp_path / "b" / "checkpoints" / "final.safetensors").unlink()
    lines = (tmp_path / "b" / "metrics.csv").read_text().splitlines()
    (tmp_path / "b" / "metrics.csv").write_text("\n".join(lines[:-1]) + "\n")
    (tmp_path / "b" / "summary.json").write_text('{"status": "failed"}')
    reopened = RunDirectory.reopen(tmp_path / "b")
    assert not (tmp_path / "b" / "summary.json").exists()
    assert tmp_path / "b" in created_since(created_count() - 1)  # failure marking reaches it
    found, _ = newest_resumable(tmp_path / "b" / "checkpoints")
    assert found is not None and found.name == "step_0000020.safetensors"
    resumed = _train(demos, config, run_dir=reopened, resume=found, progress=False)
    reopened.close()
    assert resumed.first_step == 20 and straight.first_step == 0
    assert (tmp_path / "b" / "metrics.csv").read_text().splitlines()[0] == \
        (tmp_path / "a" / "metrics.csv").read_text().splitlines()[0]
    steps = [int(line.split(",")[1]) for line in
             (tmp_path / "b" / "metrics.csv").read_text().splitlines()[1:]]
    assert steps == [0, 5, 10, 15, 20, 25, 29]  # each row once, in order
    for (name, a), (_, b) in zip(straight.policy.state_dict().items(),
                                 resumed.policy.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
