"""Diffusion Policy training (Chi et al. 2023) on the training core, and
``mimetic train diffusion --data FILE.hdf5``.

:func:`train_diffusion` builds a :class:`~mimetic.policies.diffusion.DiffusionPolicy` for a
dataset (its spec and ``[-1, 1]`` statistics come from the data), cuts the windows it needs
(``T_o`` observations, ``T_p`` actions) and trains it with
:func:`mimetic.training.trainer.train`, which also keeps the EMA of the weights
(``trainer.optim.ema_decay``) that the policy is evaluated and saved with.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mimetic.core.seeding import SeedLike, derive
from mimetic.core.types import Trajectory
from mimetic.data.normalization import NormalizationStats
from mimetic.data.windows import SequenceWindows, WindowDataset, WindowSpec
from mimetic.policies.base import observation_dtypes, spec_from_data
from mimetic.policies.diffusion import DiffusionConfig, DiffusionPolicy
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import OptimizerConfig, TrainerConfig
from mimetic.training.trainer import TrainingResult, initial_generator, train


def diffusion_trainer() -> TrainerConfig:
    """The paper's optimisation, shortened for a CPU: AdamW (lr 1e-4, weight decay 1e-6),
    500 warm-up steps, cosine decay, EMA of the weights."""
    return TrainerConfig(steps=5000, batch_size=256, checkpoint_every=0, optim=OptimizerConfig(
        name="adamw", learning_rate=1e-4, weight_decay=1e-6, schedule="cosine",
        warmup_steps=500, ema_decay=0.995))


@dataclass(frozen=True)
class DiffusionLearnerConfig:
    """A Diffusion Policy's network and how it is trained."""

    policy: DiffusionConfig = field(default_factory=DiffusionConfig)
    """Horizons, network, schedule and sampler."""
    trainer: TrainerConfig = field(default_factory=diffusion_trainer)
    """Optimisation, steps, batch, seed and cadence."""


def window_spec(config: DiffusionConfig) -> WindowSpec:
    """``T_o`` observations and ``T_p`` actions per window."""
    return WindowSpec(config.observation_horizon, config.prediction_horizon)


def build_diffusion_policy(data: WindowDataset, config: DiffusionConfig,
                           seed: SeedLike = 0) -> DiffusionPolicy:
    """A freshly initialised policy for ``data``: spec and statistics from the data, weights
    from ``seed``'s init stream."""
    shapes = data.observation_shapes()  # type: ignore[attr-defined]
    spec = spec_from_data(shapes, data.action_array(),  # type: ignore[attr-defined]
                          data.episode_lengths(),  # type: ignore[attr-defined]
                          discrete=False, observation_dtypes=observation_dtypes(data))
    stats = NormalizationStats.from_arrays(
        data.vector_arrays(skip=spec.image_keys()))  # type: ignore[attr-defined]
    return DiffusionPolicy(config, spec, stats).initialize(initial_generator(seed))


def windows_of(data: Sequence[Trajectory] | WindowDataset, config: DiffusionConfig
               ) -> WindowDataset:
    """Trajectories as the policy's windows; datasets pass through (with the right spec)."""
    spec = window_spec(config)
    if isinstance(data, WindowDataset):
        if data.spec != spec:
            raise ValueError(f"data: this policy trains on windows {spec}, got {data.spec}")
        return data
    if not data:
        raise ValueError("trajectories: expected at least one demonstration")
    return SequenceWindows(list(data), spec)


def train_diffusion_result(data: Sequence[Trajectory] | WindowDataset,
                           config: DiffusionLearnerConfig | None = None, *,
                           run_dir: RunDirectory | None = None,
                           resume: str | os.PathLike[str] | None = None,
                           seed: SeedLike | None = None,
                           evaluator: Callable[[Any], dict[str, float]] | None = None,
                           series: str = "diffusion", checkpoint_dir: str = "checkpoints",
                           progress: bool = True, context: Any = None) -> TrainingResult:
    """:func:`train_diffusion` returning the trainer's full :class:`TrainingResult`."""
    config = config or DiffusionLearnerConfig()
    windows = windows_of(data, config.policy)
    policy = build_diffusion_policy(windows, config.policy, derive(seed, config.trainer.seed))
    return train(policy, windows, config.trainer, run_dir=run_dir, seed=seed,
                 evaluator=evaluator, resume=resume, series=series,
                 checkpoint_dir=checkpoint_dir, progress=progress, context=context)


def train_diffusion(data: Sequence[Trajectory] | WindowDataset,
                    config: DiffusionLearnerConfig | None = None,
                    **options: Any) -> DiffusionPolicy:
    """Train a :class:`DiffusionPolicy` on demonstrations (or a window dataset with the
    policy's windows); returns the EMA weights when the trainer keeps them. Options are
    those of :func:`mimetic.training.trainer.train`."""
    return train_diffusion_result(data, config, **options).policy  # type: ignore[return-value]


# ------------------------------------------------------------ mimetic train diffusion
def _first_action_error(policy: Any, windows: WindowDataset) -> float:
    """A check of the trained policy as it will be used: its first action (``act``, the
    configured sampler, seed 0) on the first demonstration's first observation, minus the
    demonstrated action (largest absolute difference, in data units)."""
    import numpy as np

    batch = windows.batch(np.zeros(1, dtype=np.int64))
    observation = {key: np.asarray(values)[0, -1] for key, values in
                   batch.observations.items()}
    policy.reset(seed=0)
    action = policy.act(observation)
    return float(np.max(np.abs(action - np.asarray(batch.actions)[0, 0])))



@dataclass(frozen=True)
class TrainDiffusionConfig:
    """Diffusion Policy from a demonstration store (HDF5, robomimic layout)."""

    data: str = ""
    """The demonstration store to train on (see `mimetic data info FILE`)."""
    keys: tuple[str, ...] = ()
    """Observation keys the policy sees (default: every key of the store)."""
    policy: DiffusionConfig = field(default_factory=DiffusionConfig)
    """Horizons, network, schedule and sampler."""
    trainer: TrainerConfig = field(default_factory=diffusion_trainer)
    """Optimisation, steps, batch, seed and cadence."""
    resume: str | None = None
    """Continue from a checkpoint of an earlier run (same data and settings)."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show a progress bar."""


def run(config: TrainDiffusionConfig) -> Path | None:
    """Train on the store; returns the run directory (on rank 0; None on other ranks)."""
    from mimetic.algorithms.store_job import train_from_store

    def trainer(windows: WindowDataset, run_dir: RunDirectory | None, context: Any
                ) -> TrainingResult:
        return train_diffusion_result(
            windows, DiffusionLearnerConfig(config.policy, config.trainer), run_dir=run_dir,
            resume=config.resume, progress=config.progress, context=context)

    def report(result: TrainingResult, windows: WindowDataset) -> tuple[dict[str, Any], str]:
        error = _first_action_error(result.policy, windows)
        return ({"parameters": sum(p.numel() for p in result.policy.parameters()),
                 "first_action_error": error},
                f"; its first action on the first demonstration is {error:.4g} from the "
                "demonstrated one (largest component)")

    return train_from_store("diffusion", config, window_spec(config.policy), trainer, report,
                            loaded=" (EMA weights)")
