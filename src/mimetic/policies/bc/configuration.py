"""Model settings of the behaviour-cloning policy (training settings live in
:class:`mimetic.training.config.TrainerConfig`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mimetic.core.configs import check_choices

Head = Literal["deterministic", "gaussian", "gmm", "categorical"]


@dataclass(frozen=True)
class BCConfig:
    """The network of a BC policy: encoder, fusion MLP and action head."""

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

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("features", "keypoints", "gmm_modes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if any(width < 1 for width in self.hidden):
            raise ValueError(f"hidden: expected positive widths, got {self.hidden}")
        if len(self.conv_strides) != 3 or min(self.conv_strides) < 1:
            raise ValueError(f"conv_strides: expected three positive strides, got "
                             f"{self.conv_strides}")
