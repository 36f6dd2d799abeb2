"""Diffusion Policy training (Chi et al. 2023) on the training core, and
``mimetic train diffusion --data FILE.hdf5``.

:func:`train_diffusion` trains a :class:`~mimetic.policies.diffusion.DiffusionPolicy` through
:func:`mimetic.training.policy.train_policy` (``"diffusion"``: the policy cuts the windows it
needs, ``T_o`` observations and ``T_p`` actions, and takes its ``[-1, 1]`` statistics from
the data); the trainer also keeps the EMA of the weights (``trainer.optim.ema_decay``) that
the policy is evaluated and saved with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

from mimetic.algorithms.store_job import StoreJobConfig
from mimetic.core.types import Trajectory
from mimetic.data.windows import WindowDataset
from mimetic.policies.diffusion import DiffusionConfig, DiffusionPolicy
from mimetic.training.config import OptimizerConfig, TrainerConfig
from mimetic.training.policy import train_policy
from mimetic.training.trainer import TrainingResult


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


def train_diffusion(data: Sequence[Trajectory] | WindowDataset,
                    config: DiffusionLearnerConfig | None = None,
                    **options: Any) -> DiffusionPolicy:
    """Train a :class:`DiffusionPolicy` on demonstrations (or a window dataset with the
    policy's windows); returns the EMA weights when the trainer keeps them. Options are
    those of :func:`mimetic.training.policy.train_policy`."""
    config = config or DiffusionLearnerConfig()
    return train_policy("diffusion", data, config.policy,  # type: ignore[return-value]
                        config.trainer, **options).policy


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
class TrainDiffusionConfig(StoreJobConfig):
    """Diffusion Policy from a demonstration store (HDF5, robomimic layout)."""

    name: ClassVar[str] = "diffusion"
    loaded: ClassVar[str] = " (EMA weights)"
    trainer: TrainerConfig = field(default_factory=diffusion_trainer)
    """Optimisation, steps, batch, seed and cadence (the paper's, shortened for a CPU)."""
    policy: DiffusionConfig = field(default_factory=DiffusionConfig)
    """Horizons, network, schedule and sampler."""

    def report(self, result: TrainingResult, windows: WindowDataset
               ) -> tuple[dict[str, Any], str]:
        error = _first_action_error(result.policy, windows)
        return ({"parameters": sum(p.numel() for p in result.policy.parameters()),
                 "first_action_error": error},
                f"; its first action on the first demonstration is {error:.4g} from the "
                "demonstrated one (largest component)")
