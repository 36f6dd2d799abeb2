"""Checkpoints: one `load_policy` opens any registered policy, EMA weights are the ones
evaluated, mimetic 0.1.0's BC checkpoints still load, and damaged files are named."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from mimetic.algorithms.bc import LearnerConfig
from mimetic.core.types import Trajectory
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.policies.checkpoint import load_policy, read_checkpoint
from mimetic.registry import POLICIES, load_entry
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import OptimizerConfig, TrainerConfig
from mimetic.training.policy import train_policy
from mimetic.training.trainer import TrainingResult

DATA = Path(__file__).parent / "data"


def _train(data: Any, learner: LearnerConfig, **options: Any) -> TrainingResult:
    """BC through the one training entry point, with the result's details."""
    return train_policy("bc", data, learner.policy, learner.trainer, **options)

def _demos(count: int = 6, length: int = 9, seed: int = 0) -> list[Trajectory]:
    rng = np.random.default_rng(seed)
    weights = np.array([[1.0, -2.0, 0.5], [0.0, 1.0, 1.0]])
    out = []
    for _ in range(count):
        states = rng.normal(size=(length + 1, 3))
        out.append(Trajectory(observations={"proprio": states,
                                            "camera": rng.integers(0, 255, (length + 1, 8, 8, 3),
                                                                   dtype=np.uint8)},
                              actions=states[:length] @ weights.T))
    return out


def _learner(steps: int = 6, ema: float = 0.0, head: str = "gmm") -> LearnerConfig:
    return LearnerConfig(BCConfig(head=head, hidden=(8,), features=8, keypoints=2,  # type: ignore[arg-type]
                                  conv_strides=(2, 2, 1), gmm_modes=2, time_input=True),
                         TrainerConfig(steps=steps, batch_size=8, checkpoint_every=0,
                                       optim=OptimizerConfig(ema_decay=ema)))


def _observations(demo: Trajectory, count: int = 3) -> list[dict[str, np.ndarray]]:
    obs = demo.observations
    assert isinstance(obs, dict)
    return [{"proprio": obs["proprio"][k], "camera": obs["camera"][k]} for k in range(count)]


def test_every_registered_policy_class_has_what_loading_needs() -> None:
    for name, target in POLICIES.items():
        cls = load_entry(target)
        assert cls.name == name
        assert hasattr(cls, "config_type") and hasattr(cls, "window")


def test_round_trip_gives_identical_actions(tmp_path: Path) -> None:
    demos = _demos()
    run = RunDirectory(tmp_path, tensorboard=False)
    policy = _train(demos, _learner(), run_dir=run, progress=False).policy
    loaded = load_policy(tmp_path / "checkpoints" / "final.safetensors")
    assert isinstance(loaded, BCPolicy) and not loaded.training
    policy.reset()
    loaded.reset()
    for observation in _observations(demos[0]):
        np.testing.assert_array_equal(loaded.act(observation), policy.act(observation))
    metadata, _ = read_checkpoint(tmp_path / "checkpoints" / "final.safetensors")
    assert metadata["policy"] == "bc" and metadata["format"] == "mimetic.policy"


def test_ema_weights_are_saved_and_evaluated(tmp_path: Path) -> None:
    demos = _demos()
    result = _train(demos, _learner(steps=20, ema=0.9),
                             run_dir=RunDirectory(tmp_path, tensorboard=False), progress=False)
    averaged, raw = result.policy, result.raw_policy
    differs = [not torch.equal(a, b) for a, b in zip(averaged.parameters(), raw.parameters(),
                                                      strict=True)]
    assert any(differs)  # the average lags the raw weights
    path = tmp_path / "checkpoints" / "final.safetensors"
    for loaded, reference in ((load_policy(path), averaged), (load_policy(path, ema=False), raw)):
        for a, b in zip(loaded.parameters(), reference.parameters(), strict=True):
            assert torch.equal(a, b)


def test_checkpoints_of_mimetic_0_1_0_still_load() -> None:
    # written by mimetic 0.1.0's train_bc (format mimetic.bc, version 1) before this release
    policy = load_policy(DATA / "bc_v1_mimetic_0.1.0.safetensors")
    expected = np.load(DATA / "bc_v1_expected_actions.npz")
    assert policy.config == BCConfig(head="gmm", hidden=(8,), features=8, keypoints=2,
                                     conv_strides=(2, 2, 1), gmm_modes=2, time_input=True)
    policy.reset()
    for k in range(3):
        action = policy.act({"proprio": expected["proprio"][k], "camera": expected["camera"][k]})
        np.testing.assert_allclose(action, expected["actions"][k], rtol=1e-5, atol=1e-6)


def test_damaged_or_foreign_files_are_named(tmp_path: Path) -> None:
    run = RunDirectory(tmp_path, tensorboard=False)
    _train(_demos(), _learner(steps=2), run_dir=run, progress=False)
    good = (tmp_path / "checkpoints" / "final.safetensors").read_bytes()
    truncated = tmp_path / "truncated.safetensors"
    truncated.write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match=r"truncated\.safetensors: not a readable"):
        load_policy(truncated)
    with pytest.raises(FileNotFoundError, match=r"missing\.safetensors"):
        load_policy(tmp_path / "missing.safetensors")
    from safetensors.torch import save_file

    save_file({"x": torch.zeros(1)}, str(tmp_path / "foreign.safetensors"),
              metadata={"format": "other"})
    with pytest.raises(ValueError, match="not a mimetic policy checkpoint"):
        load_policy(tmp_path / "foreign.safetensors")
