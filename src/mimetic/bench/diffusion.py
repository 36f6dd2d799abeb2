"""``mimetic bench diffusion``: Diffusion Policy's serving latency and training throughput,
beside LeRobot's U-Net in the same run.

For each U-Net size, on one torch thread, batch 1, ``T_p = 16`` two-dimensional actions and
Push-T's low-dimensional observation (pusher and 8 T corners, ``T_o = 2``): milliseconds per
network evaluation and to one action chunk with DDPM-100, DDIM-10 and DPM-Solver++ (default
5 steps; the whole :meth:`~mimetic.policies.diffusion.DiffusionPolicy.sample_chunks`, with
the observation scaling), and training samples per second (loss, backward, AdamW step;
batch 64). The reference is ``DiffusionConditionalUnet1d`` of lerobot 0.3.2 with diffusers
0.43.0's DDIM and DDPM schedulers, run by ``mimetic/peers/diffusion_reference.py`` under
``--reference-python`` (lerobot does not install beside mimetic). Speed-ups are medians'
ratios; whether fewer solver steps keep the success rate is measured by
``mimetic run diffusion-multimodal`` (``docs/diffusion.md``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mimetic import peers
from mimetic.reporting.runs import RunDirectory


@dataclass(frozen=True)
class DiffusionBenchConfig:
    """Settings of the Diffusion Policy benchmark."""

    sizes: tuple[tuple[int, int, int], ...] = ((64, 128, 256), (256, 512, 1024))
    """U-Net widths to time (4.6M and 66M parameters: a small one and the paper's)."""
    step_embedding: int = 128
    """Diffusion-step embedding size (both implementations)."""
    fast_steps: int = 5
    """DPM-Solver++ steps."""
    repeats: int = 20
    """Timed repetitions per figure (the median is reported)."""
    train_batch: int = 64
    """Batch of the training-throughput figure."""
    reference_python: str | None = None
    """Python of a venv with lerobot 0.3.2 (--no-deps), diffusers 0.43.0 and einops (see
    mimetic/peers/diffusion_reference.py); None: only mimetic's figures."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        if not self.sizes or any(len(s) < 1 or min(s) < 8 for s in self.sizes):
            raise ValueError(f"sizes: expected U-Net widths >= 8, got {self.sizes}")
        for name in ("fast_steps", "repeats", "train_batch"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")


ACTION_DIM, HORIZON, OBSERVATION_HORIZON = 2, 16, 2
SHAPES = {"agent_pos": 2, "environment_state": 16}


def _median_ms(function: Callable[[], Any], repeats: int) -> float:
    function()
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        function()
        times.append(time.perf_counter() - began)
    return 1e3 * float(np.median(times))


def _policy(widths: tuple[int, ...], config: DiffusionBenchConfig) -> Any:
    from mimetic.data.normalization import NormalizationStats
    from mimetic.policies.base import PolicySpec
    from mimetic.policies.diffusion import DiffusionConfig, DiffusionPolicy
    from mimetic.training.trainer import initial_generator

    stats = NormalizationStats({key: {"mean": np.zeros(n), "std": np.ones(n),
                                      "min": -np.ones(n), "max": np.ones(n)}
                                for key, n in {**SHAPES, "actions": ACTION_DIM}.items()})
    spec = PolicySpec({k: (n,) for k, n in SHAPES.items()}, (ACTION_DIM,), horizon=300)
    policy_config = DiffusionConfig(observation_horizon=OBSERVATION_HORIZON,
                                    prediction_horizon=HORIZON, down_dims=widths,
                                    step_embedding=config.step_embedding)
    return DiffusionPolicy(policy_config, spec, stats).initialize(initial_generator(0))


def _ours(config: DiffusionBenchConfig) -> list[dict[str, Any]]:
    from mimetic.data.windows import WindowBatch

    rows = []
    for widths in config.sizes:
        policy = _policy(widths, config).eval()
        generator = torch.Generator().manual_seed(0)
        observations = {k: torch.randn(1, OBSERVATION_HORIZON, n, generator=generator)
                        for k, n in SHAPES.items()}
        condition = policy.condition(observations)
        sample = torch.randn(1, HORIZON, ACTION_DIM, generator=generator)

        def forward(p: Any = policy, c: torch.Tensor = condition,
                    x: torch.Tensor = sample) -> None:
            with torch.inference_mode():
                p.denoiser(x, torch.full((1,), 50, dtype=torch.long), c)

        row: dict[str, Any] = {"down_dims": list(widths),
                               "parameters": sum(p.numel() for p in policy.parameters()),
                               "forward_ms": _median_ms(forward, config.repeats)}
        for name, sampler, steps in (("ddim10", "ddim", 10), ("ddpm100", "ddpm", 100),
                                     ("dpm_solver", "dpm-solver++", config.fast_steps)):
            policy.set_sampler(sampler, steps)

            def chunk(p: Any = policy, o: Any = observations, g: Any = generator) -> None:
                with torch.inference_mode():
                    p.sample_chunks(o, g)

            repeats = max(3, config.repeats // (4 if steps > 10 else 1))
            row[f"{name}_ms"] = _median_ms(chunk, repeats)
        policy.train()
        optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-4)
        batch = config.train_batch
        windows = WindowBatch(
            observations={k: torch.randn(batch, OBSERVATION_HORIZON, n) for k, n in
                          SHAPES.items()},
            actions=torch.rand(batch, HORIZON, ACTION_DIM) * 2 - 1,
            action_mask=torch.ones(batch, HORIZON, dtype=torch.bool),
            episodes=torch.zeros(batch, dtype=torch.long),
            steps=torch.zeros(batch, dtype=torch.long))

        def train_step(p: Any = policy, o: Any = optimizer, w: Any = windows,
                       g: Any = generator) -> None:
            loss, _ = p.loss(w, g)
            o.zero_grad()
            loss.backward()
            o.step()

        row["train_samples_per_second"] = batch / (
            _median_ms(train_step, max(3, config.repeats // 4)) / 1e3)
        rows.append(row)
    return rows


def _reference(config: DiffusionBenchConfig) -> dict[str, Any] | None:
    if config.reference_python is None:
        return None
    condition = OBSERVATION_HORIZON * sum(SHAPES.values())
    return peers.run(config.reference_python, "diffusion", request={
        "sizes": [{"down_dims": list(s), "step_embed": config.step_embedding}
                  for s in config.sizes],
        "action_dim": ACTION_DIM, "condition_dim": condition, "horizon": HORIZON,
        "train_batch": config.train_batch, "repeats": config.repeats})


def run(config: DiffusionBenchConfig) -> Path:
    """Time both; returns the run directory."""
    if config.reference_python is not None:  # before anything is timed or written
        peers.require(config.reference_python, "diffusion")
    run_dir = RunDirectory.create("bench-diffusion", config.out_root)
    run_dir.write_config(config)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    load = os.getloadavg()
    try:
        ours = _ours(config)
        reference = _reference(config)
    finally:
        torch.set_num_threads(threads)
    summary: dict[str, Any] = {"mimetic": ours, "lerobot": reference["results"] if reference
                               else None, "load_average": list(load),
                               "torch": torch.__version__}
    lines = ["# bench diffusion: one action chunk (batch 1, T_p = 16) and training throughput",
             "", f"One torch thread each; load average before the run {load[0]:.2f} "
             f"{load[1]:.2f} {load[2]:.2f} (2 cores: figures above ~1 are slowed by other "
             "work).", "",
             "| implementation | U-Net widths | parameters | forward ms | DDPM-100 ms | "
             "DDIM-10 ms | DPM-Solver++ ms | train samples/s |",
             "|---|---|---|---|---|---|---|---|"]
    for index, row in enumerate(ours):
        lines.append(f"| mimetic | {tuple(row['down_dims'])} | {row['parameters'] / 1e6:.2f}M "
                     f"| {row['forward_ms']:.2f} | {row['ddpm100_ms']:.1f} | "
                     f"{row['ddim10_ms']:.1f} | {row['dpm_solver_ms']:.1f} "
                     f"({config.fast_steps} steps) | {row['train_samples_per_second']:,.0f} |")
        if reference:
            theirs = reference["results"][index]
            lines.append(f"| lerobot 0.3.2 + diffusers | {tuple(theirs['down_dims'])} | "
                         f"{theirs['parameters'] / 1e6:.2f}M | {theirs['forward_ms']:.2f} | "
                         f"{theirs['ddpm100_ms']:.1f} | {theirs['ddim10_ms']:.1f} | - | "
                         f"{theirs['train_samples_per_second']:,.0f} |")
            ratios = {"ddim10": theirs["ddim10_ms"] / row["ddim10_ms"],
                      "dpm_solver_vs_their_ddim10": theirs["ddim10_ms"] / row["dpm_solver_ms"],
                      "forward": theirs["forward_ms"] / row["forward_ms"],
                      "training": row["train_samples_per_second"]
                      / theirs["train_samples_per_second"]}
            row["speedup"] = ratios
    if reference:
        lines.append("")
        for row in ours:
            ratio = row["speedup"]
            lines.append(f"{tuple(row['down_dims'])}: DDIM-10 {ratio['ddim10']:.2f}x, "
                         f"DPM-Solver++ ({config.fast_steps} steps) vs their DDIM-10 "
                         f"{ratio['dpm_solver_vs_their_ddim10']:.2f}x lower latency; training "
                         f"{ratio['training']:.2f}x the samples per second.")
    else:
        lines += ["", "No reference run (pass --reference-python, see "
                      "mimetic/peers/diffusion_reference.py)."]
    run_dir.write_summary(summary)
    run_dir.write_markdown("\n".join(lines) + "\n")
    print("\n".join(lines))
    run_dir.close()
    return run_dir.path
