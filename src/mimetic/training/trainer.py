"""The one training loop of every neural policy.

A policy supplies ``loss(batch, generator) -> (loss, metrics)`` on a
:class:`~mimetic.data.windows.WindowBatch` of tensors; :func:`train` owns everything else:

* the optimiser (Adam/AdamW), the learning-rate schedule (:func:`learning_rate_factor`),
  gradient clipping, and an optional EMA of the weights (``torch.optim.swa_utils``);
* its own generators: the batch order (:class:`~mimetic.training.sampler.WindowSampler`),
  a ``torch.Generator`` for the loss's noise and a NumPy generator, all descending from
  ``TrainerConfig.seed`` (or a caller's ``SeedSequence``) -- no global seeding;
* the cadence: metric rows (``metrics.csv`` and TensorBoard, series ``<series>``),
  evaluations by a caller's ``evaluator(policy) -> metrics`` (series ``<series>_eval``, with
  the EMA weights when kept), checkpoints under ``run_dir/<checkpoint_dir>/`` (the newest
  ``keep_last`` of them, :func:`prune_checkpoints`);
* a progress bar, and exact resume from any checkpoint it wrote (same data, same config),
  e.g. the newest one that loads (:func:`newest_resumable`);
* several processes under ``torchrun``: ``DistributedDataParallel`` averages gradients,
  each rank draws its ``B / W`` windows, only rank 0 writes.

Seeds: the root ``s`` (``derive(outer, TrainerConfig.seed)``) gives ``stream(s, 0)`` for the
initial weights, ``stream(s, 1)`` for the batch order, ``stream(s, 2, rank)`` for each
rank's torch generator and ``stream(s, 3, rank)`` for its NumPy generator.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from mimetic.core.configs import from_dict
from mimetic.core.fileio import sync_directory
from mimetic.core.seeding import SeedLike, derive, numpy_generator, stream, torch_seed
from mimetic.data.windows import WindowDataset
from mimetic.policies.checkpoint import (
    TrainingState,
    build_policy,
    read_checkpoint,
    save_checkpoint,
    training_state,
)
from mimetic.reporting.runs import RunDirectory, to_jsonable
from mimetic.training.config import OptimizerConfig, TrainerConfig
from mimetic.training.distributed import (
    DistributedContext,
    gather_objects,
    mean_over_ranks,
    resolve_device,
)
from mimetic.training.sampler import WindowSampler

INIT, ORDER, TORCH_NOISE, NUMPY_NOISE = 0, 1, 2, 3
"""Children of the trainer's root seed."""

Evaluator = Callable[[nn.Module], dict[str, float]]


def learning_rate_factor(step: int, config: OptimizerConfig, total_steps: int) -> float:
    """Multiplier of the peak learning rate at ``step`` (0-based): linear warm-up over
    ``warmup_steps``, then constant, cosine or linear decay to 0 at ``total_steps``."""
    if config.warmup_steps and step < config.warmup_steps:
        return (step + 1) / config.warmup_steps
    if config.schedule == "constant":
        return 1.0
    span = max(total_steps - config.warmup_steps, 1)
    progress = min(max(step - config.warmup_steps, 0) / span, 1.0)
    if config.schedule == "cosine":
        return 0.5 * (1.0 + math.cos(math.pi * progress))
    return 1.0 - progress


FINAL = "final"
"""Name of the checkpoint written when training ends (:func:`checkpoint_path`)."""


def checkpoint_path(name: str = FINAL, checkpoint_dir: str = "checkpoints") -> str:
    """Where in a run directory :func:`train` writes checkpoint ``name`` (``final`` or
    ``step_0000100``): ``<checkpoint_dir>/<name>.safetensors``."""
    return f"{checkpoint_dir}/{name}.safetensors"


_STEP_FILE = re.compile(r"step_(\d+)\.safetensors")


def _step_files(folder: Path) -> list[tuple[int, Path]]:
    """The ``step_*`` checkpoints in ``folder`` as ``(step, path)``, oldest first."""
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), entry) for entry in folder.iterdir()
             if (m := _STEP_FILE.fullmatch(entry.name))]
    return sorted(found)


def prune_checkpoints(folder: str | os.PathLike[str], keep_last: int) -> list[Path]:
    """Delete all but the newest ``keep_last`` ``step_*`` checkpoints in ``folder`` (the
    ``final`` one is never touched; 0 keeps every one); returns the deleted paths. Call it
    only after the newest checkpoint is written: the folder's entry is first flushed to disk,
    so a crash never leaves fewer checkpoints than ``keep_last``."""
    if keep_last == 0:
        return []
    folder = Path(folder)
    older = [path for _, path in _step_files(folder)[:-keep_last]]
    if older:
        sync_directory(folder)
    for path in older:
        path.unlink(missing_ok=True)
    return older


def newest_resumable(folder: str | os.PathLike[str]) -> tuple[Path | None, list[str]]:
    """The newest checkpoint in ``folder`` that loads and holds training state (``final``
    or a ``step_*`` one, by recorded step; its checksums are checked), or None when there is
    none; and one line for each newer checkpoint skipped as damaged."""
    folder = Path(folder)
    candidates = [(step, 1, path) for step, path in _step_files(folder)]
    final = folder / f"{FINAL}.safetensors"
    if final.is_file():
        candidates.append((_recorded_step(final), 2, final))  # preferred at the same step
    skipped = []
    for _, _, path in sorted(candidates, reverse=True):
        try:
            training_state(*read_checkpoint(path))
        except (OSError, KeyError, ValueError) as error:
            skipped.append(f"{error}; skipped")
            continue
        return path, skipped
    return None, skipped


def _recorded_step(path: Path) -> int:
    """The ``step`` in a checkpoint's header (a large number when unreadable, so that the
    full read reports the damage first)."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt") as handle:
            return int((handle.metadata() or {})["step"])
    except Exception:  # any damage: let read_checkpoint name it
        return 1 << 62


def initial_generator(seed: SeedLike) -> torch.Generator:
    """The generator a policy's initial weights are drawn from (``stream(seed, INIT)``)."""
    return torch.Generator().manual_seed(torch_seed(stream(seed, INIT)))


def make_optimizer(parameters: Any, config: OptimizerConfig) -> torch.optim.Optimizer:
    kind = torch.optim.AdamW if config.name == "adamw" else torch.optim.Adam
    return kind(parameters, lr=config.learning_rate, betas=config.betas,
                weight_decay=config.weight_decay)


class _LossModule(nn.Module):
    """``forward(batch) = policy.loss(batch)``, so DistributedDataParallel can wrap it."""

    def __init__(self, policy: nn.Module) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, batch: Any, generator: torch.Generator | None) -> Any:
        return self.policy.loss(batch, generator)  # type: ignore[operator]


@dataclass
class TrainingResult:
    """The trained policy (EMA weights when kept), the raw one, and throughput."""

    policy: nn.Module
    raw_policy: nn.Module
    steps: int
    seconds: float
    samples_per_second: float
    final_metrics: dict[str, float]
    first_step: int = 0
    """The step this call began at: a resumed checkpoint's step, else 0."""


def _ema_model(policy: nn.Module, decay: float) -> Any:
    from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

    return AveragedModel(policy, multi_avg_fn=get_ema_multi_avg_fn(decay))


def train(policy: nn.Module, data: WindowDataset, config: TrainerConfig, *,
          run_dir: RunDirectory | None = None, seed: SeedLike | None = None,
          evaluator: Evaluator | None = None, resume: str | os.PathLike[str] | None = None,
          series: str = "train", checkpoint_dir: str = "checkpoints", progress: bool = True,
          context: DistributedContext | None = None) -> TrainingResult:
    """Train ``policy`` on ``data`` for ``config.steps`` steps.

    Args:
        policy: a freshly built policy (weights from :func:`initial_generator`) or, with
            ``resume``, one of the same class, config and data.
        seed: an outer loop's stream (DAgger's round, an experiment's cell); the trainer's
            root is then its child ``config.seed``, else ``SeedSequence(config.seed)``. Build
            the policy with ``initial_generator(derive(seed, config.seed))``.
        resume: a checkpoint written by this function; training continues at its step and
            reproduces the uninterrupted run exactly. Rows of ``run_dir``'s metrics (a
            reopened run, :meth:`~mimetic.reporting.runs.RunDirectory.reopen`) from that step
            on are dropped, since the run logs them again.
        context: this process's rank (from :func:`mimetic.training.distributed.setup`).

    Raises:
        ValueError: the batch does not split over the ranks; ``resume`` was written for
            another policy, config or dataset.
    """
    context = context or DistributedContext()
    if config.eval_every and evaluator is None:
        raise ValueError(f"eval_every: {config.eval_every}, but nothing evaluates this "
                         "policy during training here (no environment to roll it out in); "
                         "set the trainer's eval_every to 0")
    root = derive(seed, config.seed)
    device = resolve_device(config.device, context)
    policy.to(device)
    sampler = WindowSampler(len(data), config.batch_size, stream(root, ORDER), context.rank,
                            context.world_size)
    torch_noise = torch.Generator(device=device).manual_seed(
        torch_seed(stream(root, TORCH_NOISE, context.rank)))
    numpy_noise = numpy_generator(stream(root, NUMPY_NOISE, context.rank))
    optimizer = make_optimizer(policy.parameters(), config.optim)
    ema = _ema_model(policy, config.optim.ema_decay) if config.optim.ema_decay > 0 else None
    start = 0
    if resume is not None:
        start = _restore(resume, policy, data, config, context, optimizer, ema, torch_noise,
                         numpy_noise)
        if run_dir is not None and context.is_main:
            run_dir.discard_rows(series, start)  # logged again from the checkpoint on
            run_dir.discard_rows(f"{series}_eval", start + 1)
    keep_last = config.keep_last
    module: nn.Module = _LossModule(policy)
    if context.enabled:
        from torch.nn.parallel import DistributedDataParallel

        module = DistributedDataParallel(
            module, device_ids=[device.index] if device.type == "cuda" else None)
    writer = run_dir if context.is_main else None

    def checkpoint(name: str, step: int) -> None:
        if writer is None and not context.enabled:
            return  # nothing to write, and no other rank waits for the gathers below
        state = TrainingState(
            step=step, optimizer=optimizer.state_dict(), trainer=to_jsonable(config),
            windows=len(data), world_size=context.world_size,
            ema=None if ema is None else ema.module.state_dict(),
            torch_rng=gather_objects(torch_noise.get_state(), context),
            numpy_rng=gather_objects(numpy_noise.bit_generator.state, context))
        if writer is not None:
            writer.flush_metrics()  # first, so metrics.csv covers every checkpoint on disk
            path = save_checkpoint(writer.file(checkpoint_path(name, checkpoint_dir)), policy,
                                   state)
            if name != FINAL:
                prune_checkpoints(path.parent, keep_last)

    def evaluate(step: int) -> dict[str, float]:
        target = ema.module if ema is not None else policy
        target.eval()
        scores = evaluator(target) if evaluator is not None else {}
        target.train()
        if writer is not None:
            writer.log(f"{series}_eval", step, **scores)
        return scores

    policy.train()
    bar = tqdm(range(start, config.steps), desc=series, disable=not (progress and
                                                                      context.is_main),
               leave=False, initial=start, total=config.steps)
    metrics: dict[str, float] = {}
    began = time.perf_counter()
    for step in bar:
        factor = learning_rate_factor(step, config.optim, config.steps)
        for group in optimizer.param_groups:
            group["lr"] = config.optim.learning_rate * factor
        batch = data.batch(sampler.indices(step)).to_torch(device)
        loss, raw = module(batch, torch_noise)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if config.optim.grad_clip_norm > 0:
            raw = {**raw, "grad_norm": nn.utils.clip_grad_norm_(policy.parameters(),
                                                                config.optim.grad_clip_norm)}
        optimizer.step()
        if ema is not None:
            ema.update_parameters(policy)
        done = step + 1
        if step % config.log_every == 0 or done == config.steps:
            metrics = mean_over_ranks(raw, context)
            if writer is not None:
                writer.log(series, step, **metrics, learning_rate=config.optim.learning_rate
                           * factor, epoch=sampler.epoch(done))
            bar.set_postfix(loss=f"{metrics.get('loss', float('nan')):.4f}", refresh=False)
        if config.eval_every and (done % config.eval_every == 0 or done == config.steps):
            scores = evaluate(done)
            bar.set_postfix(loss=f"{metrics.get('loss', float('nan')):.4f}",
                            **{k: f"{v:.3g}" for k, v in list(scores.items())[:2]})
        if config.checkpoint_every and done % config.checkpoint_every == 0 \
                and done != config.steps:
            checkpoint(f"step_{done:07d}", done)
    seconds = time.perf_counter() - began
    bar.close()
    checkpoint(FINAL, config.steps)
    policy.eval()
    trained = policy
    if ema is not None:
        trained = ema.module
        trained.eval()
    samples = (config.steps - start) * config.batch_size
    return TrainingResult(policy=trained, raw_policy=policy, steps=config.steps,
                          seconds=seconds, samples_per_second=samples / max(seconds, 1e-12),
                          final_metrics=metrics, first_step=start)


_MAY_CHANGE_ON_RESUME = ("steps", "eval_every", "log_every", "checkpoint_every", "keep_last",
                         "device")


def _fixed_settings(trainer: dict[str, Any]) -> dict[str, Any]:
    """The trainer settings a resume must keep, with defaults filled in (``from_dict``)."""
    kept = {k: v for k, v in trainer.items() if k not in _MAY_CHANGE_ON_RESUME}
    return dict(to_jsonable(from_dict(TrainerConfig, kept)))


def _restore(path: str | os.PathLike[str], policy: nn.Module, data: WindowDataset,
             config: TrainerConfig, context: DistributedContext,
             optimizer: torch.optim.Optimizer, ema: Any, torch_noise: torch.Generator,
             numpy_noise: np.random.Generator) -> int:
    """Load a checkpoint's training state into the live objects; returns its step."""
    metadata, tensors = read_checkpoint(path)
    state = training_state(metadata, tensors)
    saved = build_policy(metadata, tensors)
    where = Path(path)
    if type(saved) is not type(policy) or to_jsonable(saved.config) != to_jsonable(
            policy.config):
        raise ValueError(f"{where}: written for policy {metadata['policy']!r} with "
                         f"{saved.config}, not {policy.config}; resume with the same "
                         "policy settings")
    if state.windows != len(data):
        raise ValueError(f"{where}: written for a dataset of {state.windows} windows, this "
                         f"one has {len(data)}; resume on the same data")
    recorded, current = _fixed_settings(state.trainer), _fixed_settings(to_jsonable(config))
    if recorded != current:
        raise ValueError(f"{where}: written with trainer settings {recorded}, not {current}; "
                         "only steps and the cadence may change on resume")
    if state.step > config.steps:
        raise ValueError(f"{where}: already at step {state.step}, past --trainer.steps "
                         f"{config.steps}")
    device = next(policy.parameters()).device
    policy.load_state_dict({k: v.to(device) for k, v in saved.state_dict().items()})
    optimizer.load_state_dict(state.optimizer)
    if ema is not None:
        if state.ema is None:
            raise ValueError(f"{where}: the run kept no EMA of the weights; resume with "
                             "--trainer.optim.ema-decay 0")
        ema.module.load_state_dict(state.ema)
        ema.n_averaged.fill_(max(state.step, 1))
    if state.world_size == context.world_size and context.rank < len(state.torch_rng):
        torch_noise.set_state(state.torch_rng[context.rank])
        numpy_noise.bit_generator.state = state.numpy_rng[context.rank]
    return state.step
