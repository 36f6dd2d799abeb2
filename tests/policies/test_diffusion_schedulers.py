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
    denoise,
    dpm_solver_timesteps,
    squared_cosine_betas,
)

diffusers = pytest.importorskip("diffusers")
# diffusers' own use of numpy 2 warns
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:diffusers")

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


def _network(sample: torch.Tensor, step: int) -> torch.Tensor:
    """Any deterministic "noise prediction" that depends on the sample and the step."""
    return torch.sin(3 * sample) * 0.5 + 0.01 * step


def test_dpm_solver_matches_a_whole_chain() -> None:
    scheduler = diffusers.DPMSolverMultistepScheduler(
        num_train_timesteps=STEPS, beta_schedule="squaredcos_cap_v2",
        prediction_type="epsilon", algorithm_type="dpmsolver++", solver_order=2)
    for count in (10, 5, 2):
        scheduler.set_timesteps(count)
        assert dpm_solver_timesteps(STEPS, count) == scheduler.timesteps.tolist()
        theirs = torch.randn(2, 16, 2, generator=torch.Generator().manual_seed(count))
        start = theirs.clone()
        for step in scheduler.timesteps:
            theirs = scheduler.step(_network(theirs, int(step)), step, theirs).prev_sample
        alpha_bar = cumulative_alphas(squared_cosine_betas(STEPS))
        ours = denoise(_network, start, alpha_bar, "dpm-solver++", count, clip=None)
        torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-4)


def test_denoise_runs_ddpm_and_ddim_chains_like_diffusers() -> None:
    alpha_bar = cumulative_alphas(squared_cosine_betas(STEPS))
    start = torch.randn(2, 16, 2, generator=torch.Generator().manual_seed(11))
    scheduler = reference("ddim")
    scheduler.set_timesteps(10)
    theirs = start.clone()
    for step in scheduler.timesteps:
        theirs = scheduler.step(_network(theirs, int(step)), step, theirs).prev_sample
    torch.testing.assert_close(denoise(_network, start, alpha_bar, "ddim", 10), theirs)
    # DDPM: the same z draws in the same order give the same chain
    ddpm = reference("ddpm")
    ddpm.set_timesteps(STEPS)
    theirs, generator = start.clone(), torch.Generator().manual_seed(5)
    for step in ddpm.timesteps:
        theirs = ddpm.step(_network(theirs, int(step)), step, theirs,
                           generator=generator).prev_sample
    ours = denoise(_network, start, alpha_bar, "ddpm", STEPS,
                   torch.Generator().manual_seed(5))
    torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-4)
    # DDPM strided over 10 of the 100 steps, as DDPMScheduler.set_timesteps(10)
    ddpm.set_timesteps(10)
    theirs, generator = start.clone(), torch.Generator().manual_seed(6)
    for step in ddpm.timesteps:
        theirs = ddpm.step(_network(theirs, int(step)), step, theirs,
                           generator=generator).prev_sample
    ours = denoise(_network, start, alpha_bar, "ddpm", 10, torch.Generator().manual_seed(6))
    torch.testing.assert_close(ours, theirs, rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="sampler"):
        denoise(_network, start, alpha_bar, "euler", 10)  # type: ignore[arg-type]
