"""One way to train any registered policy: :func:`train_policy`.

The policy class (looked up by name in :data:`mimetic.policies.table.POLICIES`) says which
windows it trains on and builds itself from the data
(:class:`~mimetic.policies.base.BuiltFromData`); :func:`mimetic.training.trainer.train` runs
the loop. BC, Diffusion Policy and HYDRA train through here, as do the store job
(``mimetic train NAME --data FILE.hdf5``), DAgger and the experiments.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

from mimetic.core.seeding import SeedLike, derive
from mimetic.core.types import Trajectory
from mimetic.data.windows import WindowDataset
from mimetic.policies.table import policy_class
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import TrainerConfig
from mimetic.training.trainer import Evaluator, TrainingResult, initial_generator, train


def build_policy(name: str, data: Sequence[Trajectory] | WindowDataset,
                 policy_config: Any = None, seed: SeedLike = 0) -> tuple[Any, WindowDataset]:
    """A freshly initialised policy ``name`` for ``data`` and the windows it trains on (its
    spec and statistics from the data, its weights from ``seed``'s init stream)."""
    cls = policy_class(name)
    config = cls.config_type() if policy_config is None else policy_config
    if not isinstance(config, cls.config_type):
        raise TypeError(f"policy_config: {name} takes a {cls.config_type.__name__}, got "
                        f"{type(config).__name__}")
    windows = cls.windows_of(data, config)
    return cls.from_data(windows, config, initial_generator(seed)), windows


def train_policy(name: str, data: Sequence[Trajectory] | WindowDataset,
                 policy_config: Any = None, trainer_config: TrainerConfig | None = None, *,
                 run_dir: RunDirectory | None = None,
                 resume: str | os.PathLike[str] | None = None, seed: SeedLike | None = None,
                 evaluator: Evaluator | None = None, series: str | None = None,
                 checkpoint_dir: str = "checkpoints", progress: bool = True,
                 context: Any = None) -> TrainingResult:
    """Train the registered policy ``name`` (``"bc"``, ``"diffusion"``, ``"hydra"``) on
    demonstrations or a window dataset (e.g. :class:`mimetic.data.store.StoreWindows`).

    Args:
        policy_config: the policy's model settings (its ``config_type``; default settings
            when None).
        trainer_config: optimisation, steps, batch, seed and cadence (defaults when None).
        seed: an outer loop's stream (DAgger's round, an experiment's cell): the run's root
            is its child ``trainer_config.seed``.
        series: the metrics series (default: the policy's name).
        run_dir, resume, evaluator, checkpoint_dir, progress, context: as
            :func:`mimetic.training.trainer.train`.

    Returns:
        The trainer's :class:`~mimetic.training.trainer.TrainingResult` (``.policy`` is the
        trained policy, the EMA weights where the trainer keeps them).
    """
    trainer_config = trainer_config or TrainerConfig()
    policy, windows = build_policy(name, data, policy_config,
                                   derive(seed, trainer_config.seed))
    return train(policy, windows, trainer_config, run_dir=run_dir, seed=seed,
                 evaluator=evaluator, resume=resume, series=series or name,
                 checkpoint_dir=checkpoint_dir, progress=progress, context=context)
