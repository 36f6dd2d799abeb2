"""Model settings of Diffusion Policy (training settings live in
:class:`mimetic.training.config.TrainerConfig`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mimetic.core.configs import check_choices
from mimetic.policies.diffusion.schedulers import Sampler


@dataclass(frozen=True)
class DiffusionConfig:
    """Horizons, the noise-prediction network, the noise schedule and the sampler."""

    observation_horizon: int = 2
    """T_o: observations the chunk is conditioned on (the current one and T_o - 1 before)."""
    prediction_horizon: int = 16
    """T_p: actions per predicted chunk, from the current step on."""
    action_horizon: int = 8
    """T_a: actions of each chunk executed open-loop before the policy replans."""
    denoiser: Literal["unet", "mlp"] = "unet"
    """Noise-prediction network: the FiLM-conditioned temporal U-Net, or an MLP (cheap)."""
    down_dims: tuple[int, ...] = (64, 128, 256)
    """U-Net widths per level ((256, 512, 1024) is the paper's ~65M-parameter network)."""
    kernel_size: int = 5
    """U-Net temporal kernel size."""
    groups: int = 8
    """U-Net GroupNorm groups (divide every width)."""
    step_embedding: int = 128
    """Size of the diffusion-step embedding."""
    mlp_hidden: tuple[int, ...] = (512, 512, 512)
    """Widths of the MLP denoiser."""
    train_steps: int = 100
    """K, diffusion steps of the training schedule (squared cosine)."""
    sampler: Sampler = "ddim"
    """How act() samples a chunk: ddpm (ancestral), ddim, or dpm-solver++."""
    inference_steps: int = 10
    """Denoising steps of the sampler (ddpm with train_steps is the full ancestral chain;
    with fewer it strides over them, as diffusers' DDPMScheduler does)."""
    clip_sample: float = 1.0
    """x_0_hat is clipped to [-clip, clip] at every denoising step (actions live in
    [-1, 1]; 0: no clipping)."""
    trace_sampling: bool = True
    """Sample chunks with a TorchScript trace of the denoiser (the same numbers; about 1.5x
    faster at batch 1 on a CPU, where Python's per-layer overhead dominates)."""
    keypoints: int = 32
    """Spatial-softmax keypoints per camera."""
    conv_strides: tuple[int, int, int] = (2, 1, 1)
    """Strides of each camera's three convolutions ((2, 2, 1) is ~4x cheaper)."""

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("observation_horizon", "prediction_horizon", "action_horizon",
                     "kernel_size", "groups", "train_steps", "inference_steps", "keypoints"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.action_horizon > self.prediction_horizon:
            raise ValueError(f"action_horizon: expected <= prediction_horizon "
                             f"({self.prediction_horizon}), got {self.action_horizon}")
        if self.step_embedding < 2 or self.step_embedding % 2:
            raise ValueError(f"step_embedding: expected an even number >= 2, got "
                             f"{self.step_embedding}")
        if self.inference_steps > self.train_steps:
            raise ValueError(f"inference_steps: expected <= train_steps ({self.train_steps}), "
                             f"got {self.inference_steps}")
        if self.clip_sample < 0:
            raise ValueError(f"clip_sample: expected >= 0, got {self.clip_sample}")
        if self.denoiser == "unet":
            if not self.down_dims or any(w < 1 or w % self.groups for w in self.down_dims):
                raise ValueError(f"down_dims: expected positive widths divisible by groups="
                                 f"{self.groups}, got {self.down_dims}")
            factor = 2 ** (len(self.down_dims) - 1)
            if self.prediction_horizon % factor:
                raise ValueError(f"prediction_horizon: a U-Net with {len(self.down_dims)} "
                                 f"levels needs a multiple of {factor}, got "
                                 f"{self.prediction_horizon}")
        if any(width < 1 for width in self.mlp_hidden):
            raise ValueError(f"mlp_hidden: expected positive widths, got {self.mlp_hidden}")
        if len(self.conv_strides) != 3 or min(self.conv_strides) < 1:
            raise ValueError(f"conv_strides: expected three positive strides, got "
                             f"{self.conv_strides}")
