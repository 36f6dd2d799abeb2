"""Behaviour cloning: supervised learning of ``pi(a|s)`` by maximum likelihood, as in the
lecture notes, ``L(theta) = -E_(s,a)~D [log pi_theta(a|s)]`` (Pomerleau 1989; the notes'
"Behavioral Cloning" slides).

The policy is an :class:`~mimetic.nn.encoders.ObservationEncoder` (vectors, and cameras with
spatial-softmax keypoints) followed by one of the heads of :mod:`mimetic.nn.heads`. Vector
observations and continuous actions are standardised with statistics of the training data,
which travel inside every checkpoint. ``time_input`` adds the normalised step ``t / T`` as an
input: the notes' time-indexed rather than state-based policy.

Training is seeded (model initialisation and batch sampling use their own generators),
checkpoints are safetensors files holding the weights, the optimiser state, the sampler's
state and the step, so resuming reproduces an uninterrupted run exactly.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from mimetic.configs import check_choices
from mimetic.data.normalization import NormalizationStats
from mimetic.fileio import atomic_write_bytes
from mimetic.nn.encoders import ObservationEncoder
from mimetic.nn.heads import CategoricalHead, DeterministicHead, GaussianHead, GMMHead
from mimetic.runs import RunDirectory
from mimetic.types import Trajectory

Head = Literal["deterministic", "gaussian", "gmm", "categorical"]


@dataclass(frozen=True)
class BCConfig:
    """Settings of behaviour cloning."""

    head: Head = "gaussian"
    """Action distribution: deterministic (MSE), gaussian or gmm (NLL), categorical."""
    hidden: tuple[int, ...] = (256, 256)
    """Widths of the fusion MLP."""
    features: int = 256
    """Feature size between encoder and head."""
    keypoints: int = 32
    """Spatial-softmax keypoints per camera."""
    conv_strides: tuple[int, int, int] = (2, 1, 1)
    """Strides of each camera's three convolutions ((2, 2, 1) is ~4x cheaper)."""
    gmm_modes: int = 5
    """Mixture components of the gmm head."""
    time_input: bool = False
    """Feed the normalised step t / T as an input (a time-indexed policy)."""
    learning_rate: float = 1e-3
    """Adam step size."""
    batch_size: int = 256
    """Transitions per gradient step."""
    steps: int = 2000
    """Gradient steps."""
    seed: int = 0
    """Seed of the initialisation and of the batch sampler."""
    checkpoint_every: int = 500
    """Steps between checkpoints (0: only at the end)."""
    log_every: int = 50
    """Steps between metric rows (metrics.csv and TensorBoard)."""
    eval_every: int = 0
    """Steps between evaluation rollouts by the trainer's evaluator (0: none)."""

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("features", "keypoints", "gmm_modes", "batch_size", "steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.learning_rate <= 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate}")


def observation_shapes(trajectory: Trajectory) -> dict[str, tuple[int, ...]]:
    """Per-sample shape of each observation key (``obs`` for array observations)."""
    source = (trajectory.observations if isinstance(trajectory.observations, dict)
              else {"obs": trajectory.observations})
    return {k: tuple(np.asarray(v).shape[1:]) for k, v in source.items()}


class BCPolicy(nn.Module):
    """Encoder + head with its normalisation statistics; the mimetic policy interface.

    Args:
        shapes: observation key -> per-sample shape.
        action_shape: ``(A,)`` for continuous actions, ``(num_actions,)`` for categorical.
        stats: normalisation statistics of the training data (required).
        config: the settings; horizon: ``T`` for the time input.
    """

    def __init__(self, shapes: dict[str, tuple[int, ...]], action_shape: Sequence[int],
                 stats: NormalizationStats, config: BCConfig, horizon: int = 1) -> None:
        super().__init__()
        self.shapes = {k: tuple(v) for k, v in shapes.items()}
        self.action_shape = tuple(action_shape)
        self.config = config
        self.horizon = max(int(horizon), 1)
        self.stats = stats
        self.encoder = ObservationEncoder(self.shapes, config.hidden, config.features,
                                          config.keypoints,
                                          extra_inputs=1 if config.time_input else 0,
                                          strides=config.conv_strides)
        width, size = config.features, int(np.prod(self.action_shape))
        self.head: nn.Module = {
            "deterministic": lambda: DeterministicHead(width, size),
            "gaussian": lambda: GaussianHead(width, size),
            "gmm": lambda: GMMHead(width, size, config.gmm_modes),
            "categorical": lambda: CategoricalHead(width, size),
        }[config.head]()
        self._t = 0

    # ------------------------------------------------------------------ normalisation
    def _inputs(self, observations: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        inputs = {}
        for key, shape in self.shapes.items():
            if key not in observations:
                raise KeyError(f"observation: missing key {key!r}; the policy was trained on "
                               f"{sorted(self.shapes)}")
            value = np.asarray(observations[key])
            if value.shape[1:] != shape:
                raise ValueError(f"observation[{key!r}]: expected per-sample shape {shape}, "
                                 f"got {value.shape[1:]}")
            if len(shape) == 1:
                value = self.stats.standardize(key, value.astype(np.float64))
                inputs[key] = torch.as_tensor(value, dtype=torch.float32)
            else:
                inputs[key] = torch.from_numpy(np.array(value))  # a writable copy
        return inputs

    def _time(self, steps: np.ndarray | None) -> torch.Tensor | None:
        if not self.config.time_input:
            return None
        if steps is None:
            raise ValueError("steps: a time-input policy needs the step of each sample")
        return torch.as_tensor(np.asarray(steps, dtype=np.float32)[:, None] / self.horizon)

    def _features(self, observations: dict[str, np.ndarray],
                  steps: np.ndarray | None) -> torch.Tensor:
        return self.encoder(self._inputs(observations), self._time(steps))

    # ------------------------------------------------------------------------ interface
    def prepare(self, batch: dict[str, Any]) -> dict[str, Any]:
        """Normalised tensors for ``batch`` (``observations``, ``actions``, ``steps``); the
        trainer prepares the whole dataset once and indexes the tensors."""
        actions = np.asarray(batch["actions"])
        if self.config.head == "categorical":
            target = torch.as_tensor(actions.reshape(-1), dtype=torch.long)
        else:
            target = torch.as_tensor(self.stats.standardize(
                "actions", actions.reshape(len(actions), -1)), dtype=torch.float32)
        return {"inputs": self._inputs(batch["observations"]),
                "time": self._time(batch.get("steps")), "target": target}

    def prepared_loss(self, prepared: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        """The loss of a batch from :meth:`prepare`."""
        features = self.encoder(prepared["inputs"], prepared["time"])
        loss = self.head.loss(features, prepared["target"])  # type: ignore[operator]
        return loss, {"loss": float(loss.detach())}

    def loss(self, batch: dict[str, Any]) -> tuple[torch.Tensor, dict[str, float]]:
        """``batch``: ``observations`` (key -> (B, ...)), ``actions`` (B, ...), ``steps`` (B,)."""
        return self.prepared_loss(self.prepare(batch))

    @torch.no_grad()
    def act(self, observation: dict[str, np.ndarray] | np.ndarray,
            deterministic: bool = True) -> np.ndarray:
        """One action for one observation (unbatched); advances the policy's step."""
        obs = observation if isinstance(observation, dict) else {"obs": observation}
        batched = {k: np.asarray(v)[None] for k, v in obs.items()}
        features = self._features(batched, np.array([self._t]))
        self._t += 1
        out = self.head.act(features, deterministic)[0].numpy()  # type: ignore[operator]
        if self.config.head == "categorical":
            return np.asarray(out)
        return self.stats.unstandardize("actions", out.astype(np.float64)).reshape(
            self.action_shape)

    def reset(self, *, seed: int | None = None) -> None:
        self._t = 0
        if seed is not None:
            torch.manual_seed(seed)


# ------------------------------------------------------------------------------- training
def flatten_trajectories(trajectories: Sequence[Trajectory]) -> dict[str, Any]:
    """All transitions: ``observations`` (key -> (N, ...)), ``actions``, ``steps`` (N,)."""
    observations: dict[str, list[np.ndarray]] = {}
    actions, steps = [], []
    for trajectory in trajectories:
        source = (trajectory.observations if isinstance(trajectory.observations, dict)
                  else {"obs": trajectory.observations})
        for key, values in source.items():
            observations.setdefault(key, []).append(np.asarray(values)[: len(trajectory)])
        actions.append(trajectory.actions)
        steps.append(np.arange(len(trajectory)))
    return {"observations": {k: np.concatenate(v) for k, v in observations.items()},
            "actions": np.concatenate(actions), "steps": np.concatenate(steps)}


def make_policy(trajectories: Sequence[Trajectory], config: BCConfig) -> BCPolicy:
    """A freshly initialised (seeded) policy for these demonstrations."""
    if not trajectories:
        raise ValueError("trajectories: expected at least one demonstration")
    image_keys = [k for k, s in observation_shapes(trajectories[0]).items() if len(s) == 3]
    stats = NormalizationStats.from_trajectories(trajectories, skip=image_keys)
    torch.manual_seed(config.seed)
    action_shape = ((int(max(np.max(t.actions) for t in trajectories)) + 1,)
                    if config.head == "categorical" else trajectories[0].actions.shape[1:])
    return BCPolicy(observation_shapes(trajectories[0]), action_shape, stats, config,
                    horizon=max(len(t) for t in trajectories))


def train_bc(trajectories: Sequence[Trajectory], config: BCConfig | None = None, *,
             run_dir: RunDirectory | None = None, resume: str | os.PathLike[str] | None = None,
             progress: bool = True,
             evaluator: Callable[[BCPolicy], dict[str, float]] | None = None) -> BCPolicy:
    """Train a :class:`BCPolicy`; checkpoints go to ``run_dir/checkpoints``.

    ``resume`` continues from a checkpoint written by this function (same data, same config),
    reproducing the uninterrupted run exactly. ``evaluator(policy)`` (e.g. rollouts with
    :func:`mimetic.evaluation.rollouts.evaluate`) runs every ``config.eval_every`` steps and
    at the end; its metrics are logged as the ``bc_eval`` series. It must not draw from
    torch's global generator if the run is to stay reproducible.
    """
    config = config or BCConfig()
    data = flatten_trajectories(trajectories)
    count = len(data["actions"])
    if resume is not None:
        policy, optimizer, generator, start = load_training_state(resume)
    else:
        policy = make_policy(trajectories, config)
        optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
        generator = torch.Generator().manual_seed(config.seed)
        start = 0
    policy.train()
    prepared = policy.prepare(data)  # normalise once; each step indexes tensors
    bar = tqdm(range(start, config.steps), desc="BC", disable=not progress, leave=False)
    for step in bar:
        index = torch.randint(0, count, (config.batch_size,), generator=generator)
        batch = {"inputs": {k: v[index] for k, v in prepared["inputs"].items()},
                 "time": None if prepared["time"] is None else prepared["time"][index],
                 "target": prepared["target"][index]}
        loss, metrics = policy.prepared_loss(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if run_dir is not None and (step % config.log_every == 0 or step == config.steps - 1):
            run_dir.log("bc", step, **metrics)
            bar.set_postfix(loss=f"{metrics['loss']:.4f}", refresh=False)
        done = step + 1
        if evaluator is not None and config.eval_every and (
                done % config.eval_every == 0 or done == config.steps):
            policy.eval()
            scores = evaluator(policy)
            policy.train()
            if run_dir is not None:
                run_dir.log("bc_eval", done, **scores)
            bar.set_postfix(loss=f"{metrics['loss']:.4f}",
                            **{k: f"{v:.3g}" for k, v in list(scores.items())[:2]})
        if run_dir is not None and config.checkpoint_every and done % config.checkpoint_every == 0:
            save_training_state(run_dir.file(f"checkpoints/step_{done:07d}.safetensors"),
                                policy, optimizer, generator, done)
    bar.close()
    policy.eval()
    if run_dir is not None:
        save_training_state(run_dir.file("checkpoints/final.safetensors"), policy, optimizer,
                            generator, config.steps)
        run_dir.flush_metrics()
    return policy


# ---------------------------------------------------------------------------- checkpoints
def save_training_state(path: str | os.PathLike[str], policy: BCPolicy,
                        optimizer: torch.optim.Optimizer, generator: torch.Generator,
                        step: int) -> Path:
    """Weights, optimiser state, sampler state, step and statistics in one safetensors file."""
    from safetensors.torch import save

    tensors: dict[str, torch.Tensor] = {f"model/{k}": v.detach().clone().contiguous()
                                        for k, v in policy.state_dict().items()}
    state = optimizer.state_dict()
    for index, values in state["state"].items():
        for name, value in values.items():
            tensors[f"optimizer/{index}/{name}"] = torch.as_tensor(value).clone().contiguous()
    tensors["sampler/state"] = generator.get_state().clone()
    for name, value in policy.stats.tensors().items():
        tensors[name] = torch.as_tensor(value)
    metadata = {"format": "mimetic.bc", "version": "1", "step": str(step),
                "config": json.dumps(asdict(policy.config)),
                "shapes": json.dumps({k: list(v) for k, v in policy.shapes.items()}),
                "action_shape": json.dumps(list(policy.action_shape)),
                "horizon": str(policy.horizon),
                "param_groups": json.dumps(state["param_groups"])}
    path = Path(path)
    atomic_write_bytes(path, save(tensors, metadata=metadata))
    return path


def load_training_state(path: str | os.PathLike[str]) -> tuple[
        BCPolicy, torch.optim.Optimizer, torch.Generator, int]:
    """Everything :func:`save_training_state` wrote, ready to continue training."""
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as handle:
        metadata = handle.metadata()
        if metadata is None or metadata.get("format") != "mimetic.bc":
            raise ValueError(f"{path}: not a mimetic BC checkpoint")
        tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    stats = NormalizationStats.from_tensors({k: v.numpy() for k, v in tensors.items()})
    config_fields = json.loads(metadata["config"])
    for name in ("hidden", "conv_strides"):
        if name in config_fields:
            config_fields[name] = tuple(config_fields[name])
    config = BCConfig(**config_fields)
    policy = BCPolicy({k: tuple(v) for k, v in json.loads(metadata["shapes"]).items()},
                      json.loads(metadata["action_shape"]), stats, config,
                      horizon=int(metadata["horizon"]))
    policy.load_state_dict({k[len("model/"):]: v for k, v in tensors.items()
                            if k.startswith("model/")})
    optimizer = torch.optim.Adam(policy.parameters(), lr=config.learning_rate)
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in tensors.items():
        if name.startswith("optimizer/"):
            _, index, key = name.split("/")
            state.setdefault(int(index), {})[key] = value
    optimizer.load_state_dict({"state": state,
                               "param_groups": json.loads(metadata["param_groups"])})
    generator = torch.Generator()
    generator.set_state(tensors["sampler/state"])
    return policy, optimizer, generator, int(metadata["step"])


def load_policy(path: str | os.PathLike[str]) -> BCPolicy:
    """A trained policy from a checkpoint, in evaluation mode."""
    policy = load_training_state(path)[0]
    policy.eval()
    return policy
