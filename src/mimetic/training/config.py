"""Settings of the trainer: optimisation (:class:`OptimizerConfig`) and the run around it
(:class:`TrainerConfig`: steps, batch, seed, cadence, device). A policy's model settings live
in its own config (e.g. :class:`mimetic.policies.bc.BCConfig`); an algorithm that trains
policies nests a ``TrainerConfig`` instead of copying its fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from mimetic.core.configs import check_choices


@dataclass(frozen=True)
class OptimizerConfig:
    """The optimiser, its learning-rate schedule, gradient clipping and the weights' EMA."""

    name: Literal["adam", "adamw"] = "adam"
    """Adam (Kingma & Ba 2015) or AdamW (decoupled weight decay, Loshchilov & Hutter 2019)."""
    learning_rate: float = 1e-3
    """Peak step size."""
    betas: tuple[float, float] = (0.9, 0.999)
    """Adam's moment decay rates."""
    weight_decay: float = 0.0
    """Weight decay (L2 for adam, decoupled for adamw)."""
    schedule: Literal["constant", "cosine", "linear"] = "constant"
    """Learning rate after warm-up: constant, cosine decay to 0, or linear decay to 0."""
    warmup_steps: int = 0
    """Steps of linear warm-up from 0 to the peak."""
    grad_clip_norm: float = 0.0
    """Clip the global gradient norm to this value (0: no clipping)."""
    ema_decay: float = 0.0
    """Decay of an exponential moving average of the weights, evaluated and saved beside
    them (Diffusion Policy uses 0.999 or more; 0: no EMA)."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate}")
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise ValueError(f"betas: expected two values in [0, 1), got {self.betas}")
        if self.weight_decay < 0 or self.grad_clip_norm < 0 or self.warmup_steps < 0:
            raise ValueError("weight_decay, grad_clip_norm, warmup_steps: expected >= 0, got "
                             f"{self.weight_decay}, {self.grad_clip_norm}, {self.warmup_steps}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay: expected a value in [0, 1), got {self.ema_decay}")


@dataclass(frozen=True)
class TrainerConfig:
    """How long and how a policy is trained, and how often the run reports."""

    steps: int = 2000
    """Gradient steps."""
    batch_size: int = 256
    """Windows per gradient step, over all processes (each of N ranks takes batch_size / N)."""
    seed: int = 0
    """Root seed of the initialisation, the batch order and the loss's noise."""
    log_every: int = 50
    """Steps between metric rows (metrics.csv and TensorBoard)."""
    eval_every: int = 0
    """Steps between evaluations by the caller's evaluator, and at the end (0: none; callers
    without an environment, such as `mimetic train bc`, reject values above 0)."""
    checkpoint_every: int = 500
    """Steps between checkpoints in the run directory (0: only the final one)."""
    keep_last: int = 0
    """Keep only the newest N step checkpoints, deleting older ones once a new one is written
    (the final checkpoint is always kept; 0: keep every one)."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """Where to train: auto takes CUDA when present (under torchrun, each rank's own GPU)."""
    optim: OptimizerConfig = field(default_factory=OptimizerConfig)
    """The optimiser."""

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("steps", "batch_size", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        for name in ("eval_every", "checkpoint_every", "keep_last", "seed"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
