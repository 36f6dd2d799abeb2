"""Noise-prediction networks ``epsilon_theta(x_k, k, c)`` of Diffusion Policy (Chi et al.
2023): the 1-D temporal convolutional U-Net with FiLM conditioning, and an MLP.

Shapes: ``x_k`` is a noisy action chunk ``(B, T_p, A)``, ``k`` the diffusion step ``(B,)``
(integers), ``c`` the observation features ``(B, C)`` (the "global condition"); the output has
``x_k``'s shape.

:class:`ConditionalUnet1D` follows the paper's Sec. III-B and its Fig. 3: the step ``k`` is
embedded (sinusoidal features, then ``Linear-Mish-Linear``) and concatenated with ``c``; every
residual block applies FiLM (Perez et al. 2018), ``h <- gamma(c, k) * h + beta(c, k)``, to its
first convolution's output; the temporal axis is halved by strided convolutions on the way
down and doubled by transposed ones on the way up, with skip connections. Each convolution
block is ``Conv1d -> GroupNorm -> Mish``. Widths ``down_dims = (256, 512, 1024)`` give the
paper's ~65M-parameter network; ``(64, 128, 256)`` about 4M.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from torch import nn


class StepEmbedding(nn.Module):
    """``k -> Linear(Mish(Linear(sinusoid(k))))``, ``(B,) -> (B, dim)``."""

    frequencies: torch.Tensor

    def __init__(self, dim: int) -> None:
        super().__init__()
        if dim < 2 or dim % 2:
            raise ValueError(f"step embedding size: expected an even number >= 2, got {dim}")
        half = dim // 2
        scale = math.log(10000) / max(half - 1, 1)
        self.register_buffer("frequencies", torch.exp(-scale * torch.arange(half)),
                             persistent=False)
        self.mlp = nn.Sequential(nn.Linear(dim, 4 * dim), nn.Mish(), nn.Linear(4 * dim, dim))

    def forward(self, steps: torch.Tensor) -> torch.Tensor:
        angles = steps.float()[:, None] * self.frequencies[None, :]
        return self.mlp(torch.cat([angles.sin(), angles.cos()], dim=-1))


class ConvBlock(nn.Sequential):
    """``Conv1d(kernel, same padding) -> GroupNorm(groups) -> Mish`` on ``(B, C, T)``."""

    def __init__(self, in_channels: int, out_channels: int, kernel: int, groups: int) -> None:
        super().__init__(nn.Conv1d(in_channels, out_channels, kernel, padding=kernel // 2),
                         nn.GroupNorm(groups, out_channels), nn.Mish())


class FiLMResidualBlock(nn.Module):
    """Two conv blocks, FiLM on the first one's output, and a residual connection (a 1x1
    convolution where the width changes)."""

    def __init__(self, in_channels: int, out_channels: int, condition: int, kernel: int,
                 groups: int) -> None:
        super().__init__()
        self.first = ConvBlock(in_channels, out_channels, kernel, groups)
        self.second = ConvBlock(out_channels, out_channels, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(condition, 2 * out_channels))
        self.residual = (nn.Conv1d(in_channels, out_channels, 1) if in_channels != out_channels
                         else nn.Identity())

    def forward(self, x: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        gamma, beta = self.film(condition)[:, :, None].chunk(2, dim=1)
        hidden = torch.addcmul(beta, gamma, self.first(x))
        return self.second(hidden) + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """The temporal U-Net (see the module docstring).

    Args:
        action_dim: ``A``. condition_dim: ``C``, the observation features.
        down_dims: channel widths of the levels (the chunk length ``T_p`` must be divisible
            by ``2 ** (len(down_dims) - 1)``).
        kernel: temporal kernel size. groups: GroupNorm groups (must divide every width).
        step_dim: size of the step embedding.
    """

    def __init__(self, action_dim: int, condition_dim: int,
                 down_dims: Sequence[int] = (64, 128, 256), kernel: int = 5, groups: int = 8,
                 step_dim: int = 128) -> None:
        super().__init__()
        if any(width % groups for width in down_dims):
            raise ValueError(f"down_dims: every width must be divisible by groups={groups}, "
                             f"got {tuple(down_dims)}")
        self.levels = len(down_dims)
        self.step_embedding = StepEmbedding(step_dim)
        cond = step_dim + condition_dim
        widths = [action_dim, *down_dims]
        self.down = nn.ModuleList()
        for level, (width_in, width_out) in enumerate(itertools.pairwise(widths)):
            last = level == len(down_dims) - 1
            self.down.append(nn.ModuleList([
                FiLMResidualBlock(width_in, width_out, cond, kernel, groups),
                FiLMResidualBlock(width_out, width_out, cond, kernel, groups),
                nn.Identity() if last else nn.Conv1d(width_out, width_out, 3, 2, 1)]))
        middle = down_dims[-1]
        self.middle = nn.ModuleList([FiLMResidualBlock(middle, middle, cond, kernel, groups)
                                     for _ in range(2)])
        self.up = nn.ModuleList()
        for width_in, width_out in reversed(list(itertools.pairwise(widths[1:]))):
            # every level on the way up doubles the length again; the skip of the first
            # (full-length) level is left unused, as in the paper's network
            self.up.append(nn.ModuleList([
                FiLMResidualBlock(2 * width_out, width_in, cond, kernel, groups),
                FiLMResidualBlock(width_in, width_in, cond, kernel, groups),
                nn.ConvTranspose1d(width_in, width_in, 4, 2, 1)]))
        self.final = nn.Sequential(ConvBlock(down_dims[0], down_dims[0], kernel, groups),
                                   nn.Conv1d(down_dims[0], action_dim, 1))

    def forward(self, sample: torch.Tensor, steps: torch.Tensor,
                condition: torch.Tensor) -> torch.Tensor:
        """``(B, T_p, A), (B,), (B, C) -> (B, T_p, A)``."""
        if sample.shape[1] % (2 ** (self.levels - 1)):
            raise ValueError(f"sample: the chunk length {sample.shape[1]} must be divisible by "
                             f"{2 ** (self.levels - 1)} for {self.levels} U-Net levels")
        cond = torch.cat([self.step_embedding(steps), condition], dim=-1)
        x = sample.transpose(1, 2)
        skips = []
        for level in self.down:
            first, second, downsample = level[0], level[1], level[2]  # type: ignore[index]
            x = second(first(x, cond), cond)
            skips.append(x)
            x = downsample(x)
        for block in self.middle:
            x = block(x, cond)
        for level in self.up:
            first, second, upsample = level[0], level[1], level[2]  # type: ignore[index]
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(second(first(x, cond), cond))
        return self.final(x).transpose(1, 2)


class MLPDenoiser(nn.Module):
    """The cheap option: ``[x_k (flattened), embed(k), c] -> MLP (Mish) -> epsilon``."""

    def __init__(self, action_dim: int, chunk: int, condition_dim: int,
                 hidden: Sequence[int] = (512, 512, 512), step_dim: int = 64) -> None:
        super().__init__()
        self.step_embedding = StepEmbedding(step_dim)
        layers: list[nn.Module] = []
        width = action_dim * chunk + step_dim + condition_dim
        for size in hidden:
            layers += [nn.Linear(width, size), nn.Mish()]
            width = size
        layers.append(nn.Linear(width, action_dim * chunk))
        self.mlp = nn.Sequential(*layers)

    def forward(self, sample: torch.Tensor, steps: torch.Tensor,
                condition: torch.Tensor) -> torch.Tensor:
        """``(B, T_p, A), (B,), (B, C) -> (B, T_p, A)``."""
        inputs = torch.cat([sample.flatten(1), self.step_embedding(steps), condition], dim=-1)
        return self.mlp(inputs).reshape(sample.shape)
