"""The study shell every experiment runs in: run options, the run directory, cells that are
saved as they finish and skipped on resume, seed streams, the executor, and the closing
summary.

An experiment's config nests a :class:`RunOptions` under ``run`` (the command line shows its
flags flat: ``--seed``, ``--quick``, ``--workers``, ``--out-root``, ``--progress``,
``--resume``), and its ``run(config)`` reads as::

    study = Study.start("compounding-errors", config)          # run dir, config, provenance
    outcomes = study.cells(train_and_score, jobs, keys, "training seeds")
    ...                                                          # the experiment's question
    return study.finish(summary, markdown_lines)                 # summary.json, summary.md

**Cells.** A cell is one unit of a study's work that can be redone alone (one method x
training seed x setting). :meth:`Study.cells` runs the jobs whose results are not yet saved
on the executor and writes each result to ``cells/<key>.pkl`` (a temporary, then a rename)
the moment it finishes, so a study killed after an hour loses only the cells in flight.
``mimetic run NAME --resume RUN_DIR`` reopens the run directory with its stored
configuration (options that do not change results -- ``--workers``, ``--progress`` -- may
differ), loads the saved cells and runs the rest. Cells are pickles: resume a run with the
mimetic that started it (each cell records the configuration it was computed for, and a
cell of another configuration is refused).
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, TypeVar

import numpy as np
import tyro

from mimetic.core.executor import Executor, LocalExecutor, StartMethod
from mimetic.core.fileio import atomic_write_bytes, atomic_write_text
from mimetic.core.seeding import stream
from mimetic.reporting.runs import RunDirectory, register_created, to_jsonable

Job = TypeVar("Job")
Result = TypeVar("Result")

RESULT_NEUTRAL = ("workers", "progress", "resume", "out_root")
"""Run options that do not change a study's figures (they may differ on resume)."""


@dataclass(frozen=True)
class RunOptions:
    """How a study runs: its root seed, budget, processes, output folder and resumption."""

    seed: int = 0
    """Root seed: every random quantity of the run is a stream of it."""
    quick: bool = False
    """A smoke run on tiny budgets (each experiment says what it shrinks); no conclusions."""
    workers: int = 1
    """Worker processes for the study's independent cells (0: one per core)."""
    out_root: str | None = None
    """Folder that receives the run directory (default: $MIMETIC_RUNS or ./runs)."""
    progress: bool = True
    """Show progress bars."""
    resume: str | None = None
    """A run directory of this experiment to finish: its stored configuration is used and
    the cells it saved are skipped."""

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed}")
        if self.workers < 0:
            raise ValueError(f"workers: expected >= 0 (0: one per core), got {self.workers}")


RunField = Annotated[RunOptions, tyro.conf.OmitArgPrefixes]
"""The annotation of a config's ``run`` field: its flags are shown without a prefix."""

_KEY = re.compile(r"^[A-Za-z0-9][\w.=+-]*(/[A-Za-z0-9][\w.=+-]*)*$", re.ASCII)


def plain_text(line: str) -> str:
    """A markdown line as a terminal shows it: markdown's backslash escapes and ``&lt;``
    undone (what :func:`mimetic.reporting.tables.escape` added for the report)."""
    return re.sub(r"\\([\\`*_|\[\]])", r"\1", line).replace("&lt;", "<")


def _comparable(config: Any) -> dict[str, Any]:
    """The JSON form of ``config`` without the result-neutral run options."""
    data = to_jsonable(config)
    options = data.get("run")
    if isinstance(options, dict):
        data["run"] = {k: v for k, v in options.items() if k not in RESULT_NEUTRAL}
    return data


def config_digest(config: Any) -> str:
    """SHA-256 of the configuration's result-relevant part (what a cell was computed for)."""
    text = json.dumps(_comparable(config), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _differences(stored: Any, current: Any, prefix: str = "") -> list[str]:
    if isinstance(stored, dict) and isinstance(current, dict):
        out = []
        for key in sorted(set(stored) | set(current)):
            out += _differences(stored.get(key), current.get(key), f"{prefix}{key}.")
        return out
    return [] if stored == current else [prefix.rstrip(".")]


def stored_config(kind: type, run_dir: str | os.PathLike[str]) -> Any:
    """The configuration a run directory was started with, as a ``kind`` instance (what
    ``--resume RUN_DIR`` continues); errors name the file and the fix."""
    from mimetic.core.configs import from_dict

    path = Path(run_dir) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"--resume {run_dir}: no config.json there; pass a run "
                                "directory that `mimetic run` created")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ValueError(f"{path}: unreadable ({error}); this run cannot be resumed") from None
    try:
        return from_dict(kind, data)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{path}: not a configuration of this experiment ({error})") from None


MetricRow = tuple[str, int, dict[str, float]]
"""``(series, step, {metric: value})``: one row of ``metrics.csv``."""


class CellRunDirectory(RunDirectory):
    """The run directory as a cell sees it, possibly on a worker: files (checkpoints, stores,
    videos) are written into it where they belong, while metric rows are kept in ``rows``
    and returned with the cell for :meth:`Study.log_rows`, so one process writes
    ``metrics.csv`` and the TensorBoard events on any number of workers."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        super().__init__(path, tensorboard=False)
        self.rows: list[MetricRow] = []

    def log(self, series: str, step: int, **metrics: float) -> None:
        self.rows.append((series, int(step), {k: float(v) for k, v in metrics.items()}))

    def flush_metrics(self) -> Path:
        return self.path / "metrics.csv"  # the study writes it


class Study:
    """A running study: its run directory, options, seeds, executor and cells."""

    def __init__(self, name: str, config: Any, run_dir: RunDirectory, resumed: bool) -> None:
        self.name = name
        self.config = config
        self.options: RunOptions = config.run
        self.run_dir = run_dir
        self.resumed = resumed
        self.digest = config_digest(config)
        self.cells_loaded = 0
        self.cells_computed = 0

    # ------------------------------------------------------------------ start and finish
    @classmethod
    def start(cls, name: str, config: Any) -> Study:
        """Create the run directory (or reopen ``config.run.resume``) and write the config
        and provenance; a resumed directory must hold this experiment's run of the same
        result-relevant configuration."""
        options = getattr(config, "run", None)
        if not isinstance(options, RunOptions):
            raise TypeError(f"{type(config).__name__}: expected a `run: RunOptions` field")
        if options.resume is None:
            run_dir = RunDirectory.create(name, options.out_root)
            run_dir.write_config(config)
            atomic_write_text(run_dir.path / "study.json", json.dumps(
                {"experiment": name, "config_digest": config_digest(config),
                 "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "resumed": []},
                indent=2) + "\n")
            return cls(name, config, run_dir, resumed=False)
        path = Path(options.resume)
        record_path = path / "study.json"
        if not record_path.is_file():
            raise FileNotFoundError(f"--resume {path}: no study.json there; pass a run "
                                    "directory that a `mimetic run` of a study created")
        record = json.loads(record_path.read_text())
        if record.get("experiment") != name:
            raise ValueError(f"--resume {path}: a run of {record.get('experiment')!r}, not "
                             f"{name!r}; run `mimetic run {record.get('experiment')} "
                             f"--resume {path}`")
        stored = json.loads((path / "config.json").read_text())
        changed = _differences(_comparable(stored), _comparable(config))
        if changed:
            raise ValueError(f"--resume {path}: the configuration differs from the stored one "
                             f"in {', '.join(changed[:5])}; resume with the stored options "
                             "(only --workers and --progress may change) or start a new run")
        run_dir = RunDirectory(path)
        register_created(path)
        summary = path / "summary.json"
        if summary.is_file():  # a finished or failed earlier attempt: this one rewrites it
            summary.unlink()
        record["resumed"] = [*record.get("resumed", []), time.strftime("%Y-%m-%dT%H:%M:%S%z")]
        atomic_write_text(record_path, json.dumps(record, indent=2) + "\n")
        return cls(name, config, run_dir, resumed=True)

    @property
    def path(self) -> Path:
        return self.run_dir.path

    def finish(self, summary: Mapping[str, Any], markdown: Sequence[str],
               console: Sequence[str] | None = None) -> Path:
        """Write ``summary.json`` (with the cell counts) and ``summary.md``, flush the
        metrics, print ``console`` (default: the markdown as plain text), and return the
        run directory."""
        record = {**summary, "cells": {"loaded": self.cells_loaded,
                                       "computed": self.cells_computed}}
        self.run_dir.write_summary(record)
        self.run_dir.write_markdown("\n".join(markdown).rstrip("\n") + "\n")
        self.run_dir.close()
        print("\n".join(console if console is not None else
                        (plain_text(line) for line in markdown)))
        return self.path

    # ------------------------------------------------------------------------- pieces
    def stream(self, *path: int) -> np.random.SeedSequence:
        """The run seed's descendant at ``path`` (:func:`mimetic.core.seeding.stream`)."""
        return stream(self.options.seed, *path)

    def executor(self, start_method: StartMethod = "fork", threads: int = 1) -> Executor:
        """The executor the run options ask for (local processes; ``workers`` of them)."""
        return LocalExecutor(self.options.workers, start_method, threads)

    def log_rows(self, rows: Sequence[MetricRow]) -> None:
        """Log the metric rows a cell's :class:`CellRunDirectory` collected."""
        for series, step, metrics in rows:
            self.run_dir.log(series, step, **metrics)

    def plot_path(self, name: str) -> Path:
        """``plots/<name>.png`` (where reports look for figures)."""
        return self.run_dir.plot_path(name)

    def relative(self, path: str | os.PathLike[str]) -> str:
        """``path`` relative to the run directory (what summaries record)."""
        return Path(path).resolve().relative_to(self.path.resolve()).as_posix()

    # -------------------------------------------------------------------------- cells
    def cell_path(self, key: str) -> Path:
        if not _KEY.match(key):
            raise ValueError(f"cell key {key!r}: expected letters, digits and ._=+-_ in "
                             "'/'-separated parts")
        return self.path / "cells" / f"{key}.pkl"

    def load_cell(self, key: str) -> tuple[bool, Any]:
        """``(True, result)`` for a cell saved for this configuration, else ``(False,
        None)``; a cell of another configuration is an error naming its file."""
        path = self.cell_path(key)
        if not path.is_file():
            return False, None
        try:
            record = pickle.loads(path.read_bytes())
        except Exception as error:
            print(f"mimetic: {path} is unreadable ({error}); computing the cell again",
                  file=sys.stderr)
            return False, None
        if not isinstance(record, dict) or record.get("config_digest") != self.digest:
            raise ValueError(f"{path}: saved for another configuration; delete it (or the "
                             "cells/ folder) to compute it again")
        return True, record["result"]

    def save_cell(self, key: str, result: Any) -> None:
        atomic_write_bytes(self.cell_path(key), pickle.dumps(
            {"key": key, "config_digest": self.digest, "result": result,
             "saved": time.strftime("%Y-%m-%dT%H:%M:%S%z")}))

    def cells(self, function: Callable[[Job], Result], jobs: Sequence[Job],
              keys: Sequence[str], desc: str, executor: Executor | None = None
              ) -> list[Result]:
        """``[function(job) for job in jobs]`` where cell ``keys[i]`` is not saved yet (on
        ``executor``, default :meth:`executor`), each result saved as it finishes; saved
        cells are loaded instead. ``function`` and the jobs must pickle."""
        if len(keys) != len(jobs) or len(set(keys)) != len(keys):
            raise ValueError(f"keys: expected {len(jobs)} distinct cell keys, got {list(keys)}")
        results: dict[int, Any] = {}
        missing = []
        for index, key in enumerate(keys):
            found, value = self.load_cell(key)
            if found:
                results[index] = value
                self.cells_loaded += 1
            else:
                missing.append(index)

        def saved(position: int, result: Any) -> None:
            self.save_cell(keys[missing[position]], result)
            self.cells_computed += 1

        if missing:
            runner = executor or self.executor()
            computed = runner.map(function, [jobs[i] for i in missing],
                                  desc=f"{desc} ({len(results)} saved)" if results else desc,
                                  progress=self.options.progress, on_result=saved)
            results.update(zip(missing, computed, strict=True))
        return [results[i] for i in range(len(jobs))]

    def cell(self, key: str, function: Callable[[Job], Result], job: Job) -> Result:
        """One cell computed in this process (or loaded)."""
        found, value = self.load_cell(key)
        if found:
            self.cells_loaded += 1
            return value
        result = function(job)
        self.save_cell(key, result)
        self.cells_computed += 1
        return result
