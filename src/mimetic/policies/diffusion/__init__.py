"""Diffusion Policy (Chi et al. 2023): action chunks denoised from Gaussian noise,
conditioned on a history of observations. ``configuration`` holds its model settings,
``networks`` the noise-prediction networks, ``schedulers`` the schedules and samplers as pure
functions, ``modeling`` the policy."""

from mimetic.policies.diffusion.configuration import DiffusionConfig
from mimetic.policies.diffusion.modeling import DiffusionPolicy

__all__ = ["DiffusionConfig", "DiffusionPolicy"]
