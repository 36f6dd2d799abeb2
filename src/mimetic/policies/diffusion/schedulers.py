"""Noise schedules and denoising steps for Diffusion Policy (Chi et al. 2023), as pure
functions on tensors.

Symbols (Ho et al. 2020, "Denoising diffusion probabilistic models"; Song et al. 2021,
"Denoising diffusion implicit models"), with ``K`` training steps indexed ``k = 0 .. K-1``:

* ``beta_k`` -- the noise added at step ``k`` (:func:`squared_cosine_betas`: the schedule of
  Nichol & Dhariwal 2021 that Diffusion Policy uses);
* ``alpha_bar_k = prod_{j <= k} (1 - beta_j)`` (:func:`cumulative_alphas`);
* forward process: ``x_k = sqrt(alpha_bar_k) x_0 + sqrt(1 - alpha_bar_k) eps``
  (:func:`add_noise`);
* the network predicts ``eps``; ``x_0_hat = (x_k - sqrt(1 - alpha_bar_k) eps_hat) /
  sqrt(alpha_bar_k)``, clipped to ``[-1, 1]`` (actions are normalised to that range);
* DDPM step (Ho et al. eq. 6-7): ``x_{k-1} = c_0 x_0_hat + c_k x_k + sigma_k z`` with
  ``c_0 = sqrt(alpha_bar_{k-1}) beta_k / (1 - alpha_bar_k)``,
  ``c_k = sqrt(alpha_k) (1 - alpha_bar_{k-1}) / (1 - alpha_bar_k)`` and
  ``sigma_k^2 = beta_k (1 - alpha_bar_{k-1}) / (1 - alpha_bar_k)`` (:func:`ddpm_step`);
* DDIM step, deterministic (Song et al. eq. 12 with ``eta = 0``): ``x_prev =
  sqrt(alpha_bar_prev) x_0_hat + sqrt(1 - alpha_bar_prev) eps_hat`` (:func:`ddim_step`),
  on the timesteps of :func:`ddim_timesteps`;
* DPM-Solver++(2M) (Lu et al. 2022, "DPM-Solver++: fast solver for guided sampling of
  diffusion probabilistic models", Alg. 2), a second-order multistep solver in the
  half-log-SNR ``lambda_k = log(alpha_k / sigma_k)`` with ``alpha_k = sqrt(alpha_bar_k)`` and
  ``sigma_k = sqrt(1 - alpha_bar_k)``: with ``h = lambda_next - lambda_k``,
  ``x_next = (sigma_next / sigma_k) x_k - alpha_next (e^{-h} - 1) D`` where ``D = x_0_hat``
  (first order) or ``D = x_0_hat + (x_0_hat - x_0_hat_prev) / (2 r)``, ``r = h_prev / h``
  (second order); :func:`dpm_solver_step` on the timesteps of :func:`dpm_solver_timesteps`,
  first order at the first and the last step (which lands on the clean sample).

:func:`denoise` runs a whole chain with any of the three samplers for a noise-prediction
function. Tested against diffusers 0.43.0's ``DDPMScheduler``, ``DDIMScheduler`` and
``DPMSolverMultistepScheduler`` (``tests/policies/test_diffusion_schedulers.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal

import numpy as np
import torch

from mimetic.nn.random import Generators, normal

Sampler = Literal["ddpm", "ddim", "dpm-solver++"]


def squared_cosine_betas(steps: int, max_beta: float = 0.999) -> torch.Tensor:
    """``(K,)`` betas with ``alpha_bar(t) = cos^2((t + s) / (1 + s) * pi / 2)``, ``s = 0.008``
    (Nichol & Dhariwal 2021), each capped at ``max_beta``; float32."""
    if steps < 1:
        raise ValueError(f"steps: expected >= 1, got {steps}")

    def alpha_bar(fraction: float) -> float:
        return math.cos((fraction + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = [min(1 - alpha_bar((k + 1) / steps) / alpha_bar(k / steps), max_beta)
             for k in range(steps)]
    return torch.tensor(betas, dtype=torch.float32)


def cumulative_alphas(betas: torch.Tensor) -> torch.Tensor:
    """``alpha_bar_k = prod_{j <= k} (1 - beta_j)``."""
    return torch.cumprod(1.0 - betas, dim=0)


def add_noise(x0: torch.Tensor, noise: torch.Tensor, steps: torch.Tensor,
              alpha_bar: torch.Tensor) -> torch.Tensor:
    """``x_k`` for clean samples ``x0`` ``(B, ...)``, noise of the same shape and one step
    index per sample ``(B,)``."""
    scale = alpha_bar.to(x0.device)[steps].to(x0.dtype)
    shape = (-1,) + (1,) * (x0.dim() - 1)
    return scale.sqrt().reshape(shape) * x0 + (1 - scale).sqrt().reshape(shape) * noise


def predicted_x0(sample: torch.Tensor, epsilon: torch.Tensor, alpha_bar_k: torch.Tensor,
                 clip: float | None = 1.0) -> torch.Tensor:
    """``x_0_hat`` from ``x_k`` and the predicted noise, clipped to ``[-clip, clip]``."""
    x0 = (sample - (1 - alpha_bar_k).sqrt() * epsilon) / alpha_bar_k.sqrt()
    return x0.clamp(-clip, clip) if clip is not None else x0


def ddpm_step(epsilon: torch.Tensor, step: int, sample: torch.Tensor, alpha_bar: torch.Tensor,
              noise: torch.Tensor | None, previous: int | None = None,
              clip: float | None = 1.0) -> torch.Tensor:
    """One ancestral DDPM step from ``x_k`` (``k = step``) to ``x_{previous}`` (default
    ``k - 1``); ``noise`` is ``z`` (ignored, and may be None, at ``k = 0``)."""
    previous = step - 1 if previous is None else previous
    alpha_bar_k = alpha_bar[step]
    alpha_bar_prev = alpha_bar[previous] if previous >= 0 else torch.ones((), dtype=alpha_bar.dtype)
    alpha_k = alpha_bar_k / alpha_bar_prev
    beta_k = 1 - alpha_k
    x0 = predicted_x0(sample, epsilon, alpha_bar_k, clip)
    mean = ((alpha_bar_prev.sqrt() * beta_k / (1 - alpha_bar_k)) * x0
            + (alpha_k.sqrt() * (1 - alpha_bar_prev) / (1 - alpha_bar_k)) * sample)
    if step == 0:
        return mean
    if noise is None:
        raise ValueError("noise: DDPM steps above 0 need the noise z")
    variance = torch.clamp(beta_k * (1 - alpha_bar_prev) / (1 - alpha_bar_k), min=1e-20)
    return mean + variance.sqrt() * noise


def ddim_timesteps(train_steps: int, inference_steps: int) -> list[int]:
    """Descending steps ``k`` visited by DDIM with ``inference_steps`` steps, evenly spaced
    from 0 (the "leading" spacing): ``[(n - 1) r, ..., r, 0]`` with ``r = K // n``."""
    if not 1 <= inference_steps <= train_steps:
        raise ValueError(f"inference_steps: expected 1 .. {train_steps}, got {inference_steps}")
    ratio = train_steps // inference_steps
    return [index * ratio for index in reversed(range(inference_steps))]


def ddim_step(epsilon: torch.Tensor, step: int, previous: int, sample: torch.Tensor,
              alpha_bar: torch.Tensor, clip: float | None = 1.0) -> torch.Tensor:
    """One deterministic DDIM step from ``x_step`` to ``x_previous`` (``previous < 0``: to
    the clean sample, ``alpha_bar = 1``)."""
    alpha_bar_k = alpha_bar[step]
    alpha_bar_prev = alpha_bar[previous] if previous >= 0 else torch.ones((), dtype=alpha_bar.dtype)
    x0 = predicted_x0(sample, epsilon, alpha_bar_k, clip)
    return alpha_bar_prev.sqrt() * x0 + (1 - alpha_bar_prev).sqrt() * epsilon


def dpm_solver_timesteps(train_steps: int, inference_steps: int) -> list[int]:
    """Descending steps ``k`` visited by DPM-Solver++ with ``inference_steps`` steps, the
    "linspace" spacing from ``K - 1``: ``round(linspace(0, K - 1, n + 1))`` reversed, without
    the 0 (the last step goes to the clean sample)."""
    if not 1 <= inference_steps <= train_steps:
        raise ValueError(f"inference_steps: expected 1 .. {train_steps}, got {inference_steps}")
    spaced = np.linspace(0, train_steps - 1, inference_steps + 1).round().astype(int)
    return [int(k) for k in spaced[::-1][:-1]]


def _alpha_sigma_lambda(alpha_bar_k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor,
                                                            torch.Tensor]:
    alpha, sigma = alpha_bar_k.sqrt(), (1 - alpha_bar_k).sqrt()
    return alpha, sigma, torch.log(alpha) - torch.log(sigma)


def dpm_solver_step(x0: torch.Tensor, step: int, following: int, sample: torch.Tensor,
                    alpha_bar: torch.Tensor, previous_x0: torch.Tensor | None = None,
                    previous: int | None = None) -> torch.Tensor:
    """One DPM-Solver++ step from ``x_step`` to ``x_following`` (``following < 0``: the clean
    sample) given the data prediction ``x0`` at ``step``. With ``previous_x0`` (the data
    prediction at the step before, ``previous > step``) the step is second order (2M),
    otherwise first order (DDIM's step in the data-prediction form)."""
    _alpha_s, sigma_s, lambda_s = _alpha_sigma_lambda(alpha_bar[step])
    if following < 0:
        return x0  # sigma = 0: the first-order step lands on x_0_hat exactly
    alpha_t, sigma_t, lambda_t = _alpha_sigma_lambda(alpha_bar[following])
    h = lambda_t - lambda_s
    data = x0
    if previous_x0 is not None:
        if previous is None or previous <= step:
            raise ValueError(f"previous: expected the step before {step} (larger), got "
                             f"{previous}")
        _, _, lambda_prev = _alpha_sigma_lambda(alpha_bar[previous])
        ratio = (lambda_s - lambda_prev) / h
        data = x0 + (x0 - previous_x0) / (2 * ratio)
    return (sigma_t / sigma_s) * sample - alpha_t * torch.expm1(-h) * data


NoisePredictor = Callable[[torch.Tensor, int], torch.Tensor]
"""``epsilon_theta(x_k, k)``: the network's noise prediction for a batch at step ``k``."""


def denoise(predict: NoisePredictor, noise: torch.Tensor, alpha_bar: torch.Tensor,
            sampler: Sampler, steps: int, generator: Generators = None,
            clip: float | None = 1.0) -> torch.Tensor:
    """``x_0`` from ``x_K = noise`` by ``steps`` steps of ``sampler``.

    Args:
        predict: the noise prediction ``epsilon_theta(x_k, k)``.
        noise: ``x_K``, ``(B, ...)``, drawn by the caller.
        alpha_bar: ``(K,)`` the training schedule's cumulative alphas.
        sampler: ``"ddpm"`` (ancestral; with ``steps < K`` strided over the "leading"
            steps, as diffusers' ``DDPMScheduler.set_timesteps`` does), ``"ddim"`` or
            ``"dpm-solver++"``.
        generator: draws DDPM's noise ``z`` (the other samplers are deterministic); one
            generator per row keeps each row's draws independent of the batch.
        clip: ``x_0_hat`` is clipped to ``[-clip, clip]`` at every step (None: no clipping).
    """
    train_steps = int(alpha_bar.shape[0])
    sample = noise
    if sampler == "ddpm":  # with steps < K, the ancestral chain strided over ddim_timesteps
        visited = ddim_timesteps(train_steps, steps)
        for index, step in enumerate(visited):
            following = visited[index + 1] if index + 1 < len(visited) else -1
            z = (normal(sample.shape, generator, sample.device, sample.dtype)
                 if step > 0 else None)
            sample = ddpm_step(predict(sample, step), step, sample, alpha_bar, z,
                               previous=following, clip=clip)
        return sample
    if sampler == "ddim":
        visited = ddim_timesteps(train_steps, steps)
        for index, step in enumerate(visited):
            following = visited[index + 1] if index + 1 < len(visited) else -1
            sample = ddim_step(predict(sample, step), step, following, sample, alpha_bar, clip)
        return sample
    if sampler == "dpm-solver++":
        visited = dpm_solver_timesteps(train_steps, steps)
        previous_x0: torch.Tensor | None = None
        for index, step in enumerate(visited):
            following = visited[index + 1] if index + 1 < len(visited) else -1
            x0 = predicted_x0(sample, predict(sample, step), alpha_bar[step], clip)
            second = previous_x0 is not None and following >= 0
            sample = dpm_solver_step(x0, step, following, sample, alpha_bar,
                                     previous_x0 if second else None,
                                     visited[index - 1] if second else None)
            previous_x0 = x0
        return sample
    raise ValueError(f"sampler: expected 'ddpm', 'ddim' or 'dpm-solver++', got {sampler!r}")
