"""Diffusion Policy (Chi et al. 2023): so far its noise schedules and denoising steps
(:mod:`mimetic.policies.diffusion.schedulers`); the policy itself is issue 12's work."""
