"""Behaviour cloning: supervised learning of ``pi(a|s)`` by maximum likelihood,
``L(theta) = -E_(s,a)~D [log pi_theta(a|s)]`` (Pomerleau 1989), on the training core.

The network is :class:`mimetic.policies.bc.BCPolicy`; :func:`train_bc` builds one for a
dataset (its spec and normalisation statistics come from the data) and trains it with
:func:`mimetic.training.trainer.train`. :class:`LearnerConfig` is "a BC policy and how it is
trained", the unit that DAgger and the experiments nest. :func:`run` is the
``mimetic train bc --data FILE.hdf5`` job, on one process or under ``torchrun``.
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
from mimetic.data.windows import SequenceWindows, WindowDataset
from mimetic.policies.base import observation_dtypes, spec_from_data
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import TrainerConfig
from mimetic.training.trainer import TrainingResult, initial_generator, train


@dataclass(frozen=True)
class LearnerConfig:
    """A BC policy's network and how it is trained."""

    policy: BCConfig = field(default_factory=BCConfig)
    """The network: encoder, fusion MLP, head."""
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    """Optimisation, steps, batch, seed and cadence."""


def build_bc_policy(data: WindowDataset, config: BCConfig, seed: SeedLike = 0) -> BCPolicy:
    """A freshly initialised policy for ``data`` (``SequenceWindows`` or ``StoreWindows``):
    its spec and statistics from the data, its weights from ``seed``'s init stream."""
    shapes = data.observation_shapes()  # type: ignore[attr-defined]
    spec = spec_from_data(shapes, data.action_array(),  # type: ignore[attr-defined]
                          data.episode_lengths(),  # type: ignore[attr-defined]
                          discrete=config.head == "categorical",
                          observation_dtypes=observation_dtypes(data))
    stats = NormalizationStats.from_arrays(
        data.vector_arrays(skip=spec.image_keys()))  # type: ignore[attr-defined]
    return BCPolicy(config, spec, stats).initialize(initial_generator(seed))


def windows_of(data: Sequence[Trajectory] | WindowDataset) -> WindowDataset:
    """Trajectories as BC's windows (one observation, one action); datasets pass through."""
    if isinstance(data, WindowDataset):
        if data.spec != BCPolicy.window:
            raise ValueError(f"data: BC trains on windows {BCPolicy.window}, got {data.spec}")
        return data
    if not data:
        raise ValueError("trajectories: expected at least one demonstration")
    return SequenceWindows(list(data), BCPolicy.window)


def train_bc_result(data: Sequence[Trajectory] | WindowDataset,
                    config: LearnerConfig | None = None, *, run_dir: RunDirectory | None = None,
                    resume: str | os.PathLike[str] | None = None, seed: SeedLike | None = None,
                    evaluator: Callable[[Any], dict[str, float]] | None = None,
                    series: str = "bc", checkpoint_dir: str = "checkpoints",
                    progress: bool = True, context: Any = None) -> TrainingResult:
    """:func:`train_bc` returning the trainer's full :class:`TrainingResult`."""
    config = config or LearnerConfig()
    windows = windows_of(data)
    policy = build_bc_policy(windows, config.policy, derive(seed, config.trainer.seed))
    return train(policy, windows, config.trainer, run_dir=run_dir, seed=seed,
                 evaluator=evaluator, resume=resume, series=series,
                 checkpoint_dir=checkpoint_dir, progress=progress, context=context)


def train_bc(data: Sequence[Trajectory] | WindowDataset, config: LearnerConfig | None = None,
             **options: Any) -> BCPolicy:
    """Train a :class:`BCPolicy` on demonstrations (or a window dataset such as
    :class:`mimetic.data.store.StoreWindows`); checkpoints go to ``run_dir/checkpoints``.

    Options are those of :func:`mimetic.training.trainer.train`: ``run_dir``, ``resume``,
    ``seed`` (an outer loop's stream, whose child ``config.trainer.seed`` is the root),
    ``evaluator`` (e.g. rollouts; series ``bc_eval``), ``series``, ``progress``.
    """
    return train_bc_result(data, config, **options).policy  # type: ignore[return-value]


# ------------------------------------------------------------------- mimetic train bc
@dataclass(frozen=True)
class TrainBCConfig:
    """Behaviour cloning from a demonstration store (HDF5, robomimic layout)."""

    data: str = ""
    """The demonstration store to train on (see `mimetic data info FILE`)."""
    keys: tuple[str, ...] = ()
    """Observation keys the policy sees (default: every key of the store)."""
    policy: BCConfig = field(default_factory=BCConfig)
    """The network."""
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    """Optimisation, steps, batch, seed and cadence."""
    resume: str | None = None
    """Continue from a checkpoint of an earlier run (same data and settings; under torchrun
    too); the new run directory holds the rest of the run."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show a progress bar."""



def run(config: TrainBCConfig) -> Path | None:
    """Train on the store; returns the run directory (on rank 0; None on other ranks)."""
    from mimetic.algorithms.store_job import train_from_store

    def trainer(windows: WindowDataset, run_dir: RunDirectory | None, context: Any
                ) -> TrainingResult:
        return train_bc_result(windows, LearnerConfig(config.policy, config.trainer),
                               run_dir=run_dir, resume=config.resume,
                               progress=config.progress, context=context)

    return train_from_store("bc", config, BCPolicy.window, trainer)
