"""Policy checkpoints: one safetensors file opens as any registered policy.

Format ``mimetic.policy`` version 2. Metadata (JSON strings): ``policy`` (the registered
name, see :data:`mimetic.policies.table.POLICIES`), ``config`` (its model settings), ``spec``
(:class:`~mimetic.policies.base.PolicySpec`), ``mimetic_version``; with training state also
``step``, ``trainer`` (the :class:`~mimetic.training.config.TrainerConfig`), ``windows`` and
``world_size``, ``param_groups`` and ``numpy_rng`` (one per rank); and two checksums,
``tensors_sha256`` (:func:`tensors_sha256`, over every tensor) and ``metadata_sha256``
(:func:`metadata_sha256`, over the other metadata), which :func:`read_checkpoint` checks, so a
damaged file is refused by name instead of loading wrong weights (checkpoints written before
the checksums load unchecked). Tensors::

    model/<name>                    the weights being optimised
    ema/<name>                      their exponential moving average (when the run keeps one)
    normalization/<key>/<stat>      the training data's statistics (mean, std, min, max)
    optimizer/<param>/<name>        the optimiser's state          (training state only)
    rng/torch/<rank>                each rank's torch generator     (training state only)

:func:`load_policy` returns the policy with the EMA weights when present (the ones to
evaluate), in evaluation mode. Checkpoints of mimetic 0.1.0 (format ``mimetic.bc`` version 1,
BC only) still load.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from mimetic import __version__
from mimetic.core.configs import from_dict
from mimetic.core.fileio import atomic_write_bytes
from mimetic.data.normalization import NormalizationStats
from mimetic.policies.base import PolicySpec
from mimetic.policies.table import policy_class
from mimetic.reporting.runs import to_jsonable

FORMAT = "mimetic.policy"
VERSION = 2
TENSORS_SHA256 = "tensors_sha256"
"""Metadata key of the tensors' checksum (:func:`tensors_sha256`)."""
METADATA_SHA256 = "metadata_sha256"
"""Metadata key of the other metadata's checksum (:func:`metadata_sha256`)."""


def tensors_sha256(tensors: Mapping[str, torch.Tensor]) -> str:
    """SHA-256 (hex) of ``tensors`` in sorted-name order: for each, one JSON line
    ``["<name>", "<dtype>", [<shape>]]`` then its raw bytes (C order, as safetensors stores
    them on a little-endian machine)."""
    digest = hashlib.sha256()
    for name in sorted(tensors):
        tensor = tensors[name].detach().cpu().contiguous()
        line = json.dumps([name, str(tensor.dtype).removeprefix("torch."), list(tensor.shape)])
        digest.update(line.encode() + b"\n")
        digest.update(tensor.reshape(-1).view(torch.uint8).numpy().data)
    return digest.hexdigest()


def metadata_sha256(metadata: Mapping[str, str]) -> str:
    """SHA-256 (hex) of the metadata other than ``metadata_sha256`` itself, as JSON with
    sorted keys."""
    kept = {k: v for k, v in metadata.items() if k != METADATA_SHA256}
    return hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()


@dataclass
class TrainingState:
    """What a trainer needs besides the policy to continue exactly where it stopped."""

    step: int
    optimizer: dict[str, Any]
    trainer: dict[str, Any]
    windows: int
    world_size: int = 1
    ema: dict[str, torch.Tensor] | None = None
    torch_rng: list[torch.Tensor] = field(default_factory=list)
    numpy_rng: list[dict[str, Any]] = field(default_factory=list)


def save_checkpoint(path: str | os.PathLike[str], policy: Any,
                    state: TrainingState | None = None) -> Path:
    """Write ``policy`` (and, for resuming, ``state``) to ``path`` atomically."""
    from safetensors.torch import save

    def cpu(values: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
        return {f"{prefix}/{k}": v.detach().cpu().clone().contiguous() for k, v in values.items()}

    tensors = cpu(policy.state_dict(), "model")
    for name, value in policy.stats.tensors().items():
        tensors[name] = torch.as_tensor(value)
    metadata = {"format": FORMAT, "version": str(VERSION), "policy": policy.name,
                "config": json.dumps(to_jsonable(policy.config)),
                "spec": json.dumps(policy.spec.to_json()),
                "mimetic_version": __version__}
    if state is not None:
        if state.ema is not None:
            tensors.update(cpu(state.ema, "ema"))
        for index, values in state.optimizer["state"].items():
            for name, value in values.items():
                tensors[f"optimizer/{index}/{name}"] = torch.as_tensor(value).detach().cpu(
                    ).clone().contiguous()
        for rank, generator_state in enumerate(state.torch_rng):
            tensors[f"rng/torch/{rank}"] = generator_state.clone()
        metadata.update({"step": str(state.step), "trainer": json.dumps(state.trainer),
                         "windows": str(state.windows), "world_size": str(state.world_size),
                         "param_groups": json.dumps(state.optimizer["param_groups"]),
                         "numpy_rng": json.dumps(state.numpy_rng)})
    metadata[TENSORS_SHA256] = tensors_sha256(tensors)
    metadata[METADATA_SHA256] = metadata_sha256(metadata)
    path = Path(path)
    atomic_write_bytes(path, save(tensors, metadata=metadata))
    return path


def read_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, str],
                                                             dict[str, torch.Tensor]]:
    """``(metadata, tensors)`` of a checkpoint, with errors that name the file.

    Raises:
        FileNotFoundError: there is no such file.
        ValueError: the file is no mimetic checkpoint, is of a newer format than this mimetic
            reads, or is damaged (truncated, unparsable, or its checksums do not match).
    """
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        with safe_open(str(path), framework="pt") as handle:
            metadata = handle.metadata() or {}
            tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    except Exception as error:  # safetensors raises its own error types
        raise ValueError(f"{path}: not a readable safetensors checkpoint (truncated or "
                         f"damaged?): {error}") from error
    # the metadata's checksum first: a damaged format or version must not read as a foreign
    # or newer file (later format versions keep this key and its definition); a writer that
    # records one checksum records both, so a damaged key name cannot switch the check off
    if (METADATA_SHA256 in metadata) != (TENSORS_SHA256 in metadata):
        missing = METADATA_SHA256 if TENSORS_SHA256 in metadata else TENSORS_SHA256
        raise ValueError(f"{path}: damaged checkpoint: its metadata has no {missing!r} beside "
                         "the other checksum; use an earlier checkpoint (another step_* file "
                         "of the run) or retrain")
    _check_sum(path, metadata, METADATA_SHA256, "metadata", lambda: metadata_sha256(metadata))
    if metadata.get("format") == "mimetic.bc" and metadata.get("version") == "1":
        return _upgrade_v1(metadata, tensors)
    if metadata.get("format") != FORMAT:
        raise ValueError(f"{path}: not a mimetic policy checkpoint (format "
                         f"{metadata.get('format')!r})")
    version = metadata.get("version", "0")
    if not version.isdigit():
        raise ValueError(f"{path}: damaged checkpoint (format version {version!r} is not a "
                         "number); use an earlier checkpoint")
    if int(version) > VERSION:
        raise ValueError(f"{path}: checkpoint version {version} is newer than this "
                         f"mimetic ({__version__}) reads (<= {VERSION}); upgrade mimetic")
    _check_sum(path, metadata, TENSORS_SHA256, "tensors", lambda: tensors_sha256(tensors))
    return metadata, tensors


def _check_sum(path: Path, metadata: dict[str, str], key: str, what: str,
               compute: Callable[[], str]) -> None:
    """Compare the checksum recorded under ``key`` (where the writer recorded one) with the
    file's."""
    recorded = metadata.get(key)
    if recorded is None:
        return  # written before the checksums (or by hand): nothing to check against
    actual = compute()
    if actual != recorded:
        raise ValueError(f"{path}: damaged checkpoint: the SHA-256 of its {what} is "
                         f"{actual[:16]}..., not the recorded {recorded[:16]}...; use an "
                         "earlier checkpoint (another step_* file of the run) or retrain")


def build_policy(metadata: dict[str, str], tensors: dict[str, torch.Tensor]) -> nn.Module:
    """A policy of the recorded class, config, spec and statistics, with the ``model/``
    weights (not yet the EMA ones)."""
    cls = policy_class(metadata["policy"])
    config = from_dict(cls.config_type, cls.saved_config(json.loads(metadata["config"])))
    spec = PolicySpec.from_json(json.loads(metadata["spec"]))
    stats = NormalizationStats.from_tensors({k: v.numpy() for k, v in tensors.items()})
    policy = cls(config, spec, stats)
    policy.load_state_dict(_prefixed(tensors, "model"))
    return policy


def training_state(metadata: dict[str, str], tensors: dict[str, torch.Tensor]
                   ) -> TrainingState:
    """The training state saved beside the policy; a ValueError if there is none."""
    if "step" not in metadata:
        raise ValueError("the checkpoint holds a policy only (no optimiser state); it cannot "
                         "resume training")
    optimizer_state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in tensors.items():
        if name.startswith("optimizer/"):
            _, index, key = name.split("/")
            optimizer_state.setdefault(int(index), {})[key] = value
    world = int(metadata.get("world_size", "1"))
    ema = _prefixed(tensors, "ema") or None
    return TrainingState(
        step=int(metadata["step"]),
        optimizer={"state": optimizer_state,
                   "param_groups": json.loads(metadata["param_groups"])},
        trainer=json.loads(metadata.get("trainer", "{}")), windows=int(metadata["windows"]),
        world_size=world, ema=ema,
        torch_rng=[tensors[f"rng/torch/{r}"] for r in range(world) if f"rng/torch/{r}" in
                   tensors],
        numpy_rng=json.loads(metadata.get("numpy_rng", "[]")))


def load_policy(path: str | os.PathLike[str], *, ema: bool = True) -> Any:
    """Any registered policy from its checkpoint, in evaluation mode; with ``ema`` (default)
    the averaged weights are used where the run kept them."""
    metadata, tensors = read_checkpoint(path)
    try:
        policy = build_policy(metadata, tensors)
        averaged = _prefixed(tensors, "ema")
        if ema and averaged:
            policy.load_state_dict(averaged)
    except (KeyError, RuntimeError, TypeError, ValueError) as error:
        raise ValueError(f"{path}: the checkpoint does not match its recorded policy "
                         f"{metadata.get('policy')!r}: {error}") from error
    policy.eval()
    return policy


def _prefixed(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    cut = len(prefix) + 1
    return {k[cut:]: v for k, v in tensors.items() if k.startswith(prefix + "/")}


# ----------------------------------------------------------------- format 1 (mimetic 0.1.0)
_V1_MODEL_FIELDS = ("head", "hidden", "features", "keypoints", "conv_strides", "gmm_modes",
                    "time_input")


def _upgrade_v1(metadata: dict[str, str], tensors: dict[str, torch.Tensor]
                ) -> tuple[dict[str, str], dict[str, torch.Tensor]]:
    """A 0.1.0 BC checkpoint in today's form: its flat config keeps the model fields (the
    optimiser and cadence fields it also held now belong to the trainer); its optimiser
    state is dropped, so it loads as a policy but does not resume."""
    old = json.loads(metadata["config"])
    shapes = json.loads(metadata["shapes"])
    action_shape = json.loads(metadata["action_shape"])
    categorical = old.get("head") == "categorical"
    spec = PolicySpec({k: tuple(v) for k, v in shapes.items()},
                      () if categorical else tuple(action_shape),
                      "discrete" if categorical else "continuous",
                      int(action_shape[0]) if categorical else 0, int(metadata["horizon"]))
    upgraded = {"format": FORMAT, "version": str(VERSION), "policy": "bc",
                "config": json.dumps({k: old[k] for k in _V1_MODEL_FIELDS if k in old}),
                "spec": json.dumps(spec.to_json()),
                "mimetic_version": "0.1.0"}
    kept = {k: v for k, v in tensors.items() if not k.startswith(("optimizer/", "sampler/"))}
    return upgraded, kept
