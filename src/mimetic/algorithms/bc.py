"""Behaviour cloning: supervised learning of ``pi(a|s)`` by maximum likelihood,
``L(theta) = -E_(s,a)~D [log pi_theta(a|s)]`` (Pomerleau 1989), on the training core.

The network is :class:`mimetic.policies.bc.BCPolicy`, trained by
:func:`mimetic.training.policy.train_policy` (``"bc"``). :class:`LearnerConfig` is "a BC
policy and how it is trained", the unit that DAgger and the experiments nest;
:class:`TrainBCConfig` is the ``mimetic train bc --data FILE.hdf5`` job
(:mod:`mimetic.algorithms.store_job`), on one process or under ``torchrun``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

from mimetic.algorithms.store_job import StoreJobConfig
from mimetic.core.types import Trajectory
from mimetic.data.windows import WindowDataset
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.training.config import TrainerConfig
from mimetic.training.policy import train_policy


@dataclass(frozen=True)
class LearnerConfig:
    """A BC policy's network and how it is trained."""

    policy: BCConfig = field(default_factory=BCConfig)
    """The network: encoder, fusion MLP, head."""
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    """Optimisation, steps, batch, seed and cadence."""


def train_bc(data: Sequence[Trajectory] | WindowDataset, config: LearnerConfig | None = None,
             **options: Any) -> BCPolicy:
    """Train a :class:`BCPolicy` on demonstrations (or a window dataset such as
    :class:`mimetic.data.store.StoreWindows`); checkpoints go to ``run_dir/checkpoints``.

    Options are those of :func:`mimetic.training.policy.train_policy`: ``run_dir``,
    ``resume``, ``seed`` (an outer loop's stream, whose child ``config.trainer.seed`` is the
    root), ``evaluator`` (e.g. rollouts; series ``bc_eval``), ``series``, ``progress``.
    """
    config = config or LearnerConfig()
    return train_policy("bc", data, config.policy, config.trainer,  # type: ignore[return-value]
                        **options).policy


@dataclass(frozen=True)
class TrainBCConfig(StoreJobConfig):
    """Behaviour cloning from a demonstration store (HDF5, robomimic layout)."""

    name: ClassVar[str] = "bc"
    policy: BCConfig = field(default_factory=BCConfig)
    """The network."""
