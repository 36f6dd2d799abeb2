"""Observation encoders (torch): an MLP for vectors, a small CNN with spatial-softmax keypoints
per camera, and their fusion for dict observations ``s = (third-person view, wrist view,
proprio)`` as in HYDRA (Belkhale et al. 2023) and robomimic.

The CNN follows the keypoint encoders of Levine, Finn, Darrell & Abbeel (2016, "End-to-end
training of deep visuomotor policies"): convolutions, then a spatial softmax per channel that
returns the expected image coordinates ``(x, y)`` of each feature map. It is kept small (well
under 1M parameters) so image training runs on a laptop CPU; torchvision is not used.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn

ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU,
                                           "softplus": nn.Softplus}
"""Hidden activations by the names configs use."""


class MLP(nn.Sequential):
    """``in_dim -> hidden... -> out_dim`` with ``activation`` (ReLU) between layers."""

    def __init__(self, in_dim: int, hidden: Sequence[int], out_dim: int,
                 activation: type[nn.Module] = nn.ReLU) -> None:
        layers: list[nn.Module] = []
        width = in_dim
        for size in hidden:
            layers += [nn.Linear(width, size), activation()]
            width = size
        layers.append(nn.Linear(width, out_dim))
        super().__init__(*layers)
        self.out_dim = out_dim


class SpatialSoftmax(nn.Module):
    """``(B, C, H, W)`` feature maps -> ``(B, 2C)`` expected keypoint coordinates in [-1, 1]."""

    grid_x: torch.Tensor
    grid_y: torch.Tensor

    def __init__(self, height: int, width: int) -> None:
        super().__init__()
        ys, xs = torch.meshgrid(torch.linspace(-1.0, 1.0, height),
                                torch.linspace(-1.0, 1.0, width), indexing="ij")
        self.register_buffer("grid_x", xs.reshape(-1), persistent=False)
        self.register_buffer("grid_y", ys.reshape(-1), persistent=False)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        batch, channels = features.shape[:2]
        attention = torch.softmax(features.reshape(batch, channels, -1), dim=-1)
        x = (attention * self.grid_x).sum(-1)
        y = (attention * self.grid_y).sum(-1)
        return torch.cat([x, y], dim=-1)


class KeypointEncoder(nn.Module):
    """A small CNN + spatial softmax for ``(B, H, W, 3)`` uint8 images -> ``(B, 2K)``.

    ``strides`` of the three convolutions: ``(2, 1, 1)`` keeps keypoint maps at half the
    image size; ``(2, 2, 1)`` quarters them and costs about 4x less (large images, CPU).
    """

    def __init__(self, image_shape: Sequence[int], keypoints: int = 32,
                 strides: Sequence[int] = (2, 1, 1)) -> None:
        super().__init__()
        height, width, channels = image_shape
        if len(strides) != 3 or min(strides) < 1:
            raise ValueError(f"strides: expected three positive strides, got {tuple(strides)}")
        self.conv = nn.Sequential(
            nn.Conv2d(channels, 32, 5, stride=strides[0], padding=2), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=strides[1], padding=1), nn.ReLU(),
            nn.Conv2d(32, keypoints, 3, stride=strides[2], padding=1))
        with torch.no_grad():
            out = self.conv(torch.zeros(1, channels, height, width))
        self.softmax = SpatialSoftmax(out.shape[2], out.shape[3])
        self.out_dim = 2 * keypoints

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        x = images.permute(0, 3, 1, 2).float() / 255.0
        return self.softmax(self.conv(x))


class ObservationEncoder(nn.Module):
    """Encode dict observations: each image key by its own :class:`KeypointEncoder`, vectors
    concatenated, then fused by an MLP.

    Args:
        shapes: key -> per-sample shape; ``(H, W, 3)`` keys are images, 1-D keys vectors.
        hidden: fusion MLP widths; out_dim: feature size.
        extra_inputs: scalars appended before fusion (e.g. 1 for a time input).
        strides: convolution strides of every camera's :class:`KeypointEncoder`.
    """

    def __init__(self, shapes: Mapping[str, Sequence[int]], hidden: Sequence[int] = (256,),
                 out_dim: int = 256, keypoints: int = 32, extra_inputs: int = 0,
                 strides: Sequence[int] = (2, 1, 1)) -> None:
        super().__init__()
        self.image_keys = sorted(k for k, s in shapes.items() if len(s) == 3)
        self.vector_keys = sorted(k for k, s in shapes.items() if len(s) == 1)
        unknown = sorted(set(shapes) - set(self.image_keys) - set(self.vector_keys))
        if unknown:
            raise ValueError(f"shapes: key {unknown[0]!r} has shape {tuple(shapes[unknown[0]])}; "
                             "expected (H, W, C) images or 1-D vectors")
        self.cameras = nn.ModuleDict({k: KeypointEncoder(shapes[k], keypoints, strides)
                                      for k in self.image_keys})
        width = sum(int(shapes[k][0]) for k in self.vector_keys) + extra_inputs + sum(
            e.out_dim for e in self.cameras.values())  # type: ignore[misc]
        self.fusion = MLP(width, hidden, out_dim)
        self.out_dim = out_dim

    def forward(self, observations: Mapping[str, torch.Tensor],
                extra: torch.Tensor | None = None) -> torch.Tensor:
        parts = [self.cameras[k](observations[k]) for k in self.image_keys]
        parts += [observations[k].float() for k in self.vector_keys]
        if extra is not None:
            parts.append(extra)
        return self.fusion(torch.cat(parts, dim=-1))
