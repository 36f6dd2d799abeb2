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
from mimetic.policies.checkpoint import (
    VERSION,
    load_policy,
    metadata_sha256,
    read_checkpoint,
    tensors_sha256,
)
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


def _saved(tmp_path: Path) -> Path:
    """A small trained BC checkpoint with its checksums."""
    run = RunDirectory(tmp_path / "run", tensorboard=False)
    _train(_demos(count=2, length=3), _learner(steps=2, head="deterministic"), run_dir=run,
           progress=False)
    return tmp_path / "run" / "checkpoints" / "final.safetensors"


def _rewritten(source: Path, target: Path, **changes: str | None) -> Path:
    """``source`` saved again as ``target`` with metadata keys changed (None: removed), its
    metadata checksum brought up to date (as a writer of that format would)."""
    from safetensors import safe_open
    from safetensors.torch import save_file

    with safe_open(str(source), framework="pt") as handle:
        metadata = dict(handle.metadata())
        tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    for key, value in changes.items():
        if value is None:
            metadata.pop(key, None)
        else:
            metadata[key] = value
    if "metadata_sha256" in metadata:
        metadata["metadata_sha256"] = metadata_sha256(metadata)
    save_file(tensors, str(target), metadata=metadata)
    return target


def _header_length(data: bytes) -> int:
    """safetensors: 8 bytes of little-endian header length, then the JSON header."""
    return int.from_bytes(data[:8], "little")


def test_a_checkpoint_of_a_newer_or_unknown_format_is_refused_by_name(tmp_path: Path) -> None:
    good = _saved(tmp_path)
    newer = _rewritten(good, tmp_path / "newer.safetensors", version=str(VERSION + 1))
    with pytest.raises(ValueError, match=rf"newer\.safetensors: checkpoint version {VERSION + 1}"
                       r" is newer than this mimetic .* upgrade mimetic"):
        load_policy(newer)
    unknown = _rewritten(good, tmp_path / "unknown.safetensors", format="mimetic.policy-next")
    with pytest.raises(ValueError, match=r"unknown\.safetensors: not a mimetic policy "
                                         r"checkpoint \(format 'mimetic.policy-next'\)"):
        load_policy(unknown)


def test_the_tensors_checksum_covers_names_dtypes_shapes_and_bytes() -> None:
    base = {"a": torch.arange(6, dtype=torch.float32), "b": torch.ones(2, dtype=torch.int64)}
    digest = tensors_sha256(base)
    assert digest == tensors_sha256(dict(reversed(base.items())))  # sorted-name order
    assert len(digest) == 64
    changed = [{**base, "a": base["a"].reshape(2, 3)},
               {**base, "a": base["a"].view(torch.int32)},
               {"c": base["a"], "b": base["b"]},
               {**base, "b": torch.tensor([1, 2])},
               {"a": base["a"]}]
    assert all(tensors_sha256(other) != digest for other in changed)
    assert tensors_sha256({"s": torch.tensor(1.5), "e": torch.zeros(0)})  # 0-d and empty


def test_a_flipped_bit_in_the_tensor_data_is_refused_as_damage(tmp_path: Path) -> None:
    good = _saved(tmp_path)
    data = good.read_bytes()
    metadata, _ = read_checkpoint(good)
    assert len(metadata["tensors_sha256"]) == 64 and len(metadata["metadata_sha256"]) == 64
    start = 8 + _header_length(data)
    for offset in (start, (start + len(data)) // 2, len(data) - 1):
        for bit in (0, 7):
            damaged = bytearray(data)
            damaged[offset] ^= 1 << bit
            path = tmp_path / f"flip_{offset}_{bit}.safetensors"
            path.write_bytes(bytes(damaged))
            with pytest.raises(ValueError, match=rf"flip_{offset}_{bit}\.safetensors: damaged "
                               r"checkpoint: the SHA-256 of its tensors .* use an earlier "
                               r"checkpoint"):
                load_policy(path)


def test_damage_in_the_header_or_a_truncation_is_refused_by_name(tmp_path: Path) -> None:
    good = _saved(tmp_path)
    data = good.read_bytes()
    end = 8 + _header_length(data)
    path = tmp_path / "damaged.safetensors"
    named = r"damaged\.safetensors: (damaged checkpoint|not a readable|not a mimetic)"
    # one flipped bit in each byte of the length prefix and of the checksums' key names (a
    # damaged key must not switch its check off), and in every 11th byte of the JSON header
    keys = [range(start, start + len(key)) for key in (b'"tensors_sha256"',
                                                       b'"metadata_sha256"')
            if (start := data.find(key, 0, end)) > 0]
    assert len(keys) == 2
    for offset in sorted({*range(8), *keys[0], *keys[1], *range(8, end, 11)}):
        damaged = bytearray(data)
        damaged[offset] ^= 1 << (offset % 8)
        path.write_bytes(bytes(damaged))
        with pytest.raises(ValueError, match=named):
            read_checkpoint(path)
    for length in (0, 4, 8, end // 2, end, (end + len(data)) // 2, len(data) - 1):
        path.write_bytes(data[:length])
        with pytest.raises(ValueError, match=named):
            read_checkpoint(path)


def test_checkpoints_written_before_the_checksums_still_load(tmp_path: Path) -> None:
    good = _saved(tmp_path)
    old = _rewritten(good, tmp_path / "old.safetensors", tensors_sha256=None,
                     metadata_sha256=None)
    metadata, _ = read_checkpoint(old)
    assert "tensors_sha256" not in metadata
    for a, b in zip(load_policy(old).parameters(), load_policy(good).parameters(),
                    strict=True):
        assert torch.equal(a, b)
