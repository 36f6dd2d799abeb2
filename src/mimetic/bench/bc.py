"""``mimetic bench bc``: training throughput of mimetic's BC trainer vs a bare PyTorch loop.

Both train the same network (a deep copy of the same initial weights) on the same data with
the same batch size and optimiser; the bare loop is the minimal ``index -> forward -> loss ->
step`` over pre-normalised tensors. The issue's target: ours reaches at least 0.8 of the
bare loop's samples per second. Data are synthetic (vectors, optionally one camera).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from mimetic.algorithms.bc import (
    BCConfig,
    BCPolicy,
    flatten_trajectories,
    make_policy,
    train_bc,
)
from mimetic.runs import RunDirectory
from mimetic.types import Trajectory


@dataclass(frozen=True)
class BcBenchConfig:
    """Settings of the BC throughput benchmark."""

    episodes: int = 100
    """Synthetic episodes."""
    length: int = 100
    """Steps per episode."""
    state_dim: int = 32
    """Size of the proprio vector."""
    action_dim: int = 7
    """Size of the action."""
    image: int = 0
    """Side of one synthetic camera image (0: vectors only)."""
    steps: int = 300
    """Gradient steps timed for each trainer."""
    bc: BCConfig = field(default_factory=lambda: BCConfig(
        head="gaussian", batch_size=256, hidden=(256, 256), features=256, keypoints=16))
    """Network and batch settings shared by both."""
    out_root: str | None = None
    """Folder that receives the run directory."""


def _data(config: BcBenchConfig) -> list[Trajectory]:
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(config.episodes):
        observations: dict[str, np.ndarray] = {
            "proprio": rng.normal(size=(config.length + 1, config.state_dim))}
        if config.image:
            observations["camera"] = rng.integers(
                0, 255, (config.length + 1, config.image, config.image, 3), dtype=np.uint8)
        episodes.append(Trajectory(observations=observations,
                                   actions=rng.normal(size=(config.length,
                                                            config.action_dim))))
    return episodes


def _bare_loop(policy: BCPolicy, prepared: dict, steps: int, batch_size: int,
               learning_rate: float) -> float:
    encoder, head = policy.encoder, policy.head
    optimizer = torch.optim.Adam(list(encoder.parameters()) + list(head.parameters()),
                                 lr=learning_rate)
    inputs, target = prepared["inputs"], prepared["target"]
    count = len(target)
    generator = torch.Generator().manual_seed(0)
    start = time.perf_counter()
    for _ in range(steps):
        index = torch.randint(0, count, (batch_size,), generator=generator)
        features = encoder({k: v[index] for k, v in inputs.items()})
        loss = head.loss(features, target[index])  # type: ignore[operator]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return time.perf_counter() - start


def run(config: BcBenchConfig) -> Path:
    """Time both trainers and print samples per second side by side."""
    run_dir = RunDirectory.create("bench-bc", config.out_root)
    run_dir.write_config(config)
    data = _data(config)
    bc = replace(config.bc, steps=config.steps, checkpoint_every=0)
    torch.set_num_threads(torch.get_num_threads())
    reference = make_policy(data, bc)
    bare_policy = copy.deepcopy(reference)
    prepared = bare_policy.prepare(flatten_trajectories(data))
    _bare_loop(bare_policy, prepared, 10, bc.batch_size, bc.learning_rate)  # warm-up
    bare_seconds = _bare_loop(bare_policy, prepared, config.steps, bc.batch_size,
                              bc.learning_rate)
    train_bc(data, replace(bc, steps=10), progress=False)  # warm-up
    start = time.perf_counter()
    train_bc(data, bc, progress=False)
    ours_seconds = time.perf_counter() - start
    samples = config.steps * bc.batch_size
    ours_rate, bare_rate = samples / ours_seconds, samples / bare_seconds
    parameters = sum(p.numel() for p in reference.parameters())
    camera = f" with a {config.image}px camera" if config.image else ""
    text = (f"BC throughput, {parameters:,} parameters, batch {bc.batch_size}, "
            f"{config.steps} steps{camera}\n"
            f"  bare PyTorch loop   {bare_rate:>12,.0f} samples/s\n"
            f"  mimetic train_bc    {ours_rate:>12,.0f} samples/s   "
            f"({ours_rate / bare_rate:.2f} of the bare loop, including data preparation)")
    print(text)
    run_dir.write_summary({"benchmark": "bc", "parameters": parameters,
                           "bare_samples_per_second": bare_rate,
                           "mimetic_samples_per_second": ours_rate,
                           "ratio": ours_rate / bare_rate})
    run_dir.write_markdown(f"# bench bc\n\n```\n{text}\n```\n")
    return run_dir.path
