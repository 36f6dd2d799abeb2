"""The diffusion schedules and steps equal diffusers 0.43.0's DDPM and DDIM schedulers."""

from __future__ import annotations

import pytest
import torch

from mimetic.policies.diffusion.schedulers import (
    add_noise,
    cumulative_alphas,
    ddim_step,
    ddim_timesteps,
    ddpm_step,
    squared_cosine_betas,
)

diffusers = pytest.importorskip("diffusers")

STEPS = 100


def reference(kind: str):  # type: ignore[no-untyped-def]
    cls = diffusers.DDPMScheduler if kind == "ddpm" else diffusers.DDIMScheduler
    return cls(num_train_timesteps=STEPS, beta_schedule="squaredcos_cap_v2",
               clip_sample=True, prediction_type="epsilon")


def test_squared_cosine_schedule_matches() -> None:
    ours = squared_cosine_betas(STEPS)
    torch.testing.assert_close(ours, reference("ddpm").betas)
    torch.testing.assert_close(cumulative_alphas(ours), reference("ddpm").alphas_cumprod)
    with pytest.raises(ValueError, match="steps"):
        squared_cosine_betas(0)


def test_forward_noising_matches() -> None:
    generator = torch.Generator().manual_seed(0)
    x0 = torch.rand(4, 16, 2, generator=generator) * 2 - 1
    noise = torch.randn(4, 16, 2, generator=generator)
    steps = torch.tensor([0, 10, 55, 99])
    alpha_bar = cumulative_alphas(squared_cosine_betas(STEPS))
    torch.testing.assert_close(add_noise(x0, noise, steps, alpha_bar),
                               reference("ddpm").add_noise(x0, noise, steps))


@pytest.mark.parametrize("step", [99, 50, 1, 0])
def test_ddpm_step_matches(step: int) -> None:
    generator = torch.Generator().manual_seed(step)
    sample = torch.randn(3, 16, 2, generator=generator)
    epsilon = torch.randn(3, 16, 2, generator=generator)
    scheduler = reference("ddpm")
    scheduler.set_timesteps(STEPS)
    expected = scheduler.step(epsilon, step, sample,
                              generator=torch.Generator().manual_seed(7)).prev_sample
    noise = torch.randn(3, 16, 2, generator=torch.Generator().manual_seed(7))
    alpha_bar = cumulative_alphas(squared_cosine_betas(STEPS))
    torch.testing.assert_close(ddpm_step(epsilon, step, sample, alpha_bar, noise), expected)


def test_ddim_timesteps_and_steps_match_a_whole_10_step_chain() -> None:
    scheduler = reference("ddim")
    scheduler.set_timesteps(10)
    ours = ddim_timesteps(STEPS, 10)
    assert ours == scheduler.timesteps.tolist()
    alpha_bar = cumulative_alphas(squared_cosine_betas(STEPS))
    generator = torch.Generator().manual_seed(3)
    ours_sample = theirs = torch.randn(2, 16, 2, generator=generator)
    for index, step in enumerate(ours):
        epsilon = torch.sin(3 * ours_sample) * 0.5  # any deterministic "network"
        previous = ours[index + 1] if index + 1 < len(ours) else -1
        ours_sample = ddim_step(epsilon, step, previous, ours_sample, alpha_bar)
        theirs = scheduler.step(torch.sin(3 * theirs) * 0.5, step, theirs).prev_sample
    torch.testing.assert_close(ours_sample, theirs)
    with pytest.raises(ValueError, match="inference_steps"):
        ddim_timesteps(STEPS, 0)
