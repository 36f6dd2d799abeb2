"""``mimetic bench train``: throughput of the training core.

1. The trainer (:func:`mimetic.training.trainer.train`) against a bare PyTorch loop on the
   same network (a deep copy of the same initial weights), the same data and batch size and
   the same optimiser, for vector inputs and for camera inputs, one torch thread each, timed
   side by side in one process. The bare loop is the minimum: pre-normalised tensors,
   ``randint`` indices, forward, loss, step. Target: the trainer reaches >= 0.9 of it.
2. ``torchrun`` with 2 processes against 1 process (gloo, one torch thread per process) on the
   same store through ``mimetic train bc``: samples per second of the training loop, for
   vector inputs and for camera inputs (frames read from the store on demand).

The machine's load average is printed beside the figures (this machine is shared).
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mimetic.core.configs import check_ranges
from mimetic.core.types import Trajectory
from mimetic.data.windows import SequenceWindows, window_indices
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import TrainerConfig
from mimetic.training.policy import build_policy
from mimetic.training.trainer import make_optimizer, train


@dataclass(frozen=True)
class TrainBenchConfig:
    """Settings of the training-core benchmark."""

    episodes: int = 100
    """Synthetic episodes."""
    length: int = 100
    """Steps per episode."""
    state_dim: int = 32
    """Size of the proprio vector."""
    action_dim: int = 7
    """Size of the action."""
    image: int = 64
    """Side of the synthetic camera image of the camera case."""
    steps: int = 300
    """Gradient steps timed for each loop (vector case; the camera case runs a tenth)."""
    repeats: int = 3
    """Alternating timed repeats of each loop (the fastest is reported)."""
    policy: BCConfig = field(default_factory=lambda: BCConfig(
        head="gaussian", hidden=(256, 256), features=256, keypoints=16))
    """The network both loops train."""
    trainer: TrainerConfig = field(default_factory=lambda: TrainerConfig(
        batch_size=256, checkpoint_every=0, device="cpu"))
    """Batch size and optimiser shared by both loops (steps come from steps)."""
    processes: tuple[int, ...] = (1, 2)
    """torchrun process counts to compare (empty: skip part 2)."""
    distributed_steps: int = 200
    """Steps of each torchrun run (vector case; the camera case runs a tenth)."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        check_ranges(self, counts=("episodes", "length", "state_dim", "action_dim", "image",
                                   "steps", "repeats", "processes", "distributed_steps"))


def _data(config: TrainBenchConfig, image: bool, seed: int = 0) -> list[Trajectory]:
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(config.episodes):
        observations: dict[str, np.ndarray] = {
            "proprio": rng.normal(size=(config.length + 1, config.state_dim))}
        if image:
            observations["camera"] = rng.integers(
                0, 255, (config.length + 1, config.image, config.image, 3), dtype=np.uint8)
        episodes.append(Trajectory(observations=observations,
                                   actions=rng.normal(size=(config.length, config.action_dim))))
    return episodes


def bare_loop(policy: BCPolicy, windows: SequenceWindows, steps: int,
              trainer: TrainerConfig) -> float:
    """Seconds for ``steps`` steps of the minimal loop on pre-normalised tensors."""
    encoder, head = policy.encoder, policy.head
    optimizer = make_optimizer(list(encoder.parameters()) + list(head.parameters()),
                               trainer.optim)
    stats = policy.stats
    inputs = {k: torch.as_tensor(stats.standardize(k, v.astype(np.float64)),
                                 dtype=torch.float32) if v.ndim == 2 else torch.from_numpy(v)
              for k, v in windows.observations.items()}
    target = torch.as_tensor(stats.standardize("actions", windows.actions), dtype=torch.float32)
    observation_rows, _, _ = window_indices(windows.lengths, windows.spec,
                                            windows.episode_index, windows.step_index)
    rows = torch.as_tensor(observation_rows[:, -1])  # o_t of window t (a_t is row t)
    generator = torch.Generator().manual_seed(0)
    start = time.perf_counter()
    for _ in range(steps):
        index = torch.randint(0, len(rows), (trainer.batch_size,), generator=generator)
        features = encoder({k: v[rows[index]] for k, v in inputs.items()})
        loss = head.loss(features, target[index])  # type: ignore[operator]
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return time.perf_counter() - start


def _compare(config: TrainBenchConfig, image: bool) -> dict[str, Any]:
    windows = SequenceWindows(_data(config, image), BCPolicy.window)
    steps = max(config.steps // (10 if image else 1), 5)
    trainer = replace(config.trainer, steps=steps)
    reference, _ = build_policy("bc", windows, config.policy, trainer.seed)
    bare, ours = [], []
    bare_loop(copy.deepcopy(reference), windows, 3, trainer)  # warm-up
    train(copy.deepcopy(reference), windows, replace(trainer, steps=3), progress=False)
    for _ in range(config.repeats):
        bare.append(bare_loop(copy.deepcopy(reference), windows, steps, trainer))
        start = time.perf_counter()
        train(copy.deepcopy(reference), windows, trainer, progress=False)
        ours.append(time.perf_counter() - start)
    samples = steps * trainer.batch_size
    return {"inputs": "camera + vector" if image else "vector",
            "parameters": sum(p.numel() for p in reference.parameters()),
            "steps": steps, "bare_samples_per_second": samples / min(bare),
            "trainer_samples_per_second": samples / min(ours),
            "ratio": min(bare) / min(ours)}


def _torchrun(processes: int, store: Path, config: TrainBenchConfig, root: Path, steps: int
              ) -> dict[str, Any]:
    out = root / f"{store.stem}-np{processes}"
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               f"--nproc_per_node={processes}", "-m", "mimetic", "train", "bc",
               "--data", str(store), "--trainer.steps", str(steps),
               "--trainer.batch-size", str(config.trainer.batch_size),
               "--trainer.checkpoint-every", "0", "--trainer.device", "cpu",
               "--policy.hidden", *map(str, config.policy.hidden),
               "--policy.features", str(config.policy.features),
               "--policy.keypoints", str(config.policy.keypoints),
               "--policy.head", config.policy.head, "--no-progress", "--out-root", str(out)]
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run(command, capture_output=True, text=True, env=environment,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"torchrun with {processes} process(es) failed:\n"
                           f"{done.stderr[-3000:]}")
    (summary,) = out.glob("*/summary.json")
    return dict(json.loads(summary.read_text()))


def run(config: TrainBenchConfig) -> Path:
    """Time the loops and print samples per second side by side."""
    from mimetic.data.store import DemonstrationStore

    run_dir = RunDirectory.create("bench-train", config.out_root)
    run_dir.write_config(config)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        load = os.getloadavg()
        print(f"training core vs a bare PyTorch loop, batch {config.trainer.batch_size}, one "
              f"torch thread, best of {config.repeats} (load average {load[0]:.2f} on "
              f"{os.cpu_count()} cores)")
        print(f"  {'inputs':<16} {'parameters':>10} {'bare loop':>12} {'trainer':>12} "
              f"{'ratio':>6}")
        rows = []
        for image in (False, True):
            row = _compare(config, image)
            rows.append(row)
            print(f"  {row['inputs']:<16} {row['parameters']:>10,} "
                  f"{row['bare_samples_per_second']:>10,.0f}/s "
                  f"{row['trainer_samples_per_second']:>10,.0f}/s {row['ratio']:>6.2f}")
    finally:
        torch.set_num_threads(threads)
    distributed = []
    if config.processes:
        folder = Path(tempfile.mkdtemp(prefix="mimetic-bench-train-"))
        try:
            load = os.getloadavg()
            print(f"torchrun (gloo, one torch thread per process), batch "
                  f"{config.trainer.batch_size} over all processes (load average "
                  f"{load[0]:.2f})")
            for image in (False, True):
                name = "camera" if image else "vector"
                store = DemonstrationStore.create(folder / f"{name}.hdf5", "synthetic")
                store.append(_data(config, image=image))
                steps = max(config.distributed_steps // (10 if image else 1), 5)
                cases = []
                for processes in config.processes:
                    summary = _torchrun(processes, store.path, config, folder, steps)
                    cases.append({"inputs": "camera + vector" if image else "vector",
                                  "processes": processes, "steps": steps,
                                  "samples_per_second": summary["samples_per_second"],
                                  "final_loss": summary["final_loss"]})
                for row in cases:
                    row["speed_up"] = row["samples_per_second"] / cases[0]["samples_per_second"]
                    print(f"  {row['inputs']:<16} {row['processes']} process(es) "
                          f"{row['samples_per_second']:>10,.0f} samples/s  "
                          f"({row['speed_up']:.2f}x)")
                distributed += cases
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    run_dir.write_summary({"benchmark": "train", "loops": rows, "distributed": distributed,
                           "load_average": list(os.getloadavg())})
    run_dir.write_markdown("# bench train\n\n" + "\n".join(
        f"- {r['inputs']}: trainer {r['trainer_samples_per_second']:,.0f} samples/s, bare loop "
        f"{r['bare_samples_per_second']:,.0f} ({r['ratio']:.2f})" for r in rows) + "\n" + "\n".join(
        f"- torchrun, {r['inputs']}, {r['processes']} process(es): "
        f"{r['samples_per_second']:,.0f} samples/s "
        f"({r['speed_up']:.2f}x)" for r in distributed) + "\n")
    run_dir.close()
    print(f"  run directory: {run_dir.path}")
    return run_dir.path
