"""The ``mimetic train <policy> --data FILE.hdf5`` job shared by every neural policy: open
the store's windows, set up the processes (torchrun), train, and on rank 0 write the run
directory's summary."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mimetic.data.windows import WindowDataset, WindowSpec
from mimetic.reporting.runs import RunDirectory
from mimetic.training.trainer import TrainingResult

Trainer = Callable[[WindowDataset, RunDirectory | None, Any], TrainingResult]
"""``(windows, run_dir, context) -> result``: one policy's training on the windows."""
Report = Callable[[TrainingResult, WindowDataset], tuple[dict[str, Any], str]]
"""``(result, windows) -> (extra summary fields, extra sentence for summary.md)``."""


def train_from_store(algorithm: str, config: Any, window: WindowSpec, trainer: Trainer,
                     report: Report | None = None, loaded: str = "") -> Path | None:
    """Run the job for ``config`` (fields ``data``, ``keys``, ``trainer``, ``out_root``);
    returns the run directory on rank 0, None on other ranks."""
    from mimetic.data.store import StoreWindows
    from mimetic.training import distributed

    if not config.data:
        raise ValueError("data: expected a demonstration store, e.g. --data demos.hdf5")
    windows = StoreWindows(config.data, window, config.keys or None)
    context = distributed.setup(config.trainer.device)
    try:
        run_dir = None
        if context.is_main:
            run_dir = RunDirectory.create(f"train-{algorithm}", config.out_root)
            run_dir.write_config(config)
        result = trainer(windows, run_dir, context)
        if run_dir is None:
            return None
        extra, sentence = report(result, windows) if report is not None else ({}, "")
        summary = {"algorithm": algorithm, "data": config.data, "windows": len(windows),
                   "world_size": context.world_size, "backend": context.backend,
                   "steps": result.steps, "seconds": result.seconds,
                   "samples_per_second": result.samples_per_second,
                   "final_loss": result.final_metrics.get("loss"), **extra,
                   "checkpoint": "checkpoints/final.safetensors",
                   "command": " ".join(sys.argv)}
        run_dir.write_summary(summary)
        run_dir.write_markdown(
            f"# train {algorithm}\n\n{len(windows)} windows from `{config.data}`, "
            f"{result.steps} steps on {context.world_size} process(es): final loss "
            f"{summary['final_loss']:.4f}, {result.samples_per_second:,.0f} samples/s"
            f"{sentence}.\n\nLoad the policy{loaded} with "
            "`mimetic.policies.checkpoint.load_policy('checkpoints/final.safetensors')`.\n")
        run_dir.close()
        print(json.dumps({k: summary[k] for k in ("windows", "world_size", "final_loss",
                                                  "samples_per_second")}))
        return run_dir.path
    finally:
        windows.close()
        distributed.teardown(context)
