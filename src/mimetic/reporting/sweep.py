"""Sweeps: one experiment over a grid of settings (``mimetic sweep``), one run directory per
cell, one combined table and report, resumable.

A grid is ``KEY=JSON_LIST`` per swept key: ``learner.trainer.steps=[500, 1000]``,
``horizons=[[25, 50], [25, 100]]`` (a tuple field takes a list per value), ``seed=[0, 1, 2]``
(a run option: ``run.seed`` may be written ``seed``). Every cell's configuration is built and
validated before the first cell runs, so an unknown key or an invalid value costs nothing.
``--random N`` runs N cells drawn without replacement from the full grid (seeded).

Layout::

    <out_root>/sweep-<experiment>-<stamp>/
        config.json   the sweep: experiment, grid, the base configuration, the cells
        study.json    {"experiment": "sweep <experiment>"} (what --resume checks)
        cells/<i>/<experiment>-<stamp>/   cell i's run directory, as `mimetic run` writes it
        summary.json  every cell's settings, status, run directory and headline figures
        summary.md    the combined table
        report.html   the combined table (written by the command, as for any run)
        cells.html    the cells side by side (``mimetic report`` of their run directories)

Cells run one after another on the executor (each experiment parallelises inside with its
own ``--workers``); a finished cell is never run again on ``--resume SWEEP_DIR``, and a cell
that was interrupted resumes its own run directory (its saved cells are kept).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import time
import typing
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.configs import value_from_json
from mimetic.core.executor import LocalExecutor
from mimetic.core.fileio import atomic_write_text
from mimetic.reporting.runs import RunDirectory, register_created, to_jsonable
from mimetic.reporting.study import RunOptions
from mimetic.reporting.tables import escape, markdown_table

MAX_RESULT_COLUMNS = 8
"""Headline figures in the combined table: the numeric summary values that differ between
cells, the shallowest first."""


@dataclass(frozen=True)
class SweepCell:
    """One point of the grid."""

    index: int
    settings: dict[str, Any]
    """Dotted key -> value (as given on the command line)."""
    config: Any


def parse_grid(specs: Sequence[str]) -> dict[str, list[Any]]:
    """``["KEY=JSON_LIST", ...]`` -> key -> values; errors name the spec and the fix."""
    grid: dict[str, list[Any]] = {}
    for spec in specs:
        key, sep, text = spec.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--grid {spec!r}: expected KEY=JSON_LIST, e.g. "
                             "--grid learner.trainer.steps='[500, 1000]'")
        try:
            values = json.loads(text)
        except json.JSONDecodeError as error:
            raise ValueError(f"--grid {spec!r}: the values are not JSON ({error.msg}); quote "
                             "the list, e.g. --grid 'horizons=[[25, 50], [25, 100]]'") from None
        if not isinstance(values, list) or not values:
            raise ValueError(f"--grid {spec!r}: expected a non-empty JSON list of values")
        if key in grid:
            raise ValueError(f"--grid {key}: given twice")
        grid[key] = values
    if not grid:
        raise ValueError("mimetic sweep: give at least one --grid KEY=JSON_LIST")
    return grid


def with_setting(config: Any, key: str, value: Any) -> Any:
    """``config`` with the dotted field ``key`` set to the JSON ``value`` (converted by the
    field's type: lists become tuples, objects nested configs); a run option may be named
    without ``run.``. An unknown key names the options at that level."""
    parts = key.split(".")
    names = {f.name for f in dataclasses.fields(config)}
    if parts[0] not in names and "run" in names and \
            parts[0] in {f.name for f in dataclasses.fields(RunOptions)}:
        parts = ["run", *parts]
    return _set(config, parts, value, key)


def _set(config: Any, parts: list[str], value: Any, key: str) -> Any:
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        raise ValueError(f"--grid {key}: {'.'.join(parts)} is inside a value, not a config")
    fields = {f.name: f for f in dataclasses.fields(config)}
    head = parts[0]
    if head not in fields:
        raise ValueError(f"--grid {key}: unknown option {head!r}; options here: "
                         f"{', '.join(sorted(fields))}")
    if len(parts) > 1:
        return dataclasses.replace(config, **{head: _set(getattr(config, head), parts[1:],
                                                         value, key)})
    hints = typing.get_type_hints(type(config))
    if head == "resume" and isinstance(config, RunOptions):
        raise ValueError(f"--grid {key}: a sweep resumes with mimetic sweep --resume SWEEP_DIR")
    converted = value_from_json(hints[head], value)
    if not fits(hints[head], converted):
        raise ValueError(f"--grid {key}: expected {_type_name(hints[head])}, got "
                         f"{json.dumps(value)}")
    return dataclasses.replace(config, **{head: converted})


def _type_name(annotation: Any) -> str:
    if isinstance(annotation, type):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def fits(annotation: Any, value: Any) -> bool:
    """Whether ``value`` is of the (config field) type ``annotation``: ints, floats (ints
    allowed), bools, strings, None, Literals, unions, tuples and nested dataclasses."""
    origin = typing.get_origin(annotation)
    if annotation is Any:
        return True
    if annotation is type(None):
        return value is None
    if origin is typing.Literal:
        return value in typing.get_args(annotation)
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        return any(fits(member, value) for member in typing.get_args(annotation))
    if origin is tuple:
        args = typing.get_args(annotation)
        if not isinstance(value, tuple):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(fits(args[0], v) for v in value)
        return len(args) == len(value) and all(fits(a, v) for a, v in zip(args, value,
                                                                            strict=True))
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if annotation is str:
        return isinstance(value, str)
    if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
        return isinstance(value, annotation)
    return True  # a type this check does not know: the config's own validation decides


def grid_cells(base: Any, grid: Mapping[str, Sequence[Any]], random: int = 0,
               seed: int = 0) -> list[SweepCell]:
    """Every point of the grid (keys in order, the last fastest), or ``random`` of them
    drawn without replacement; each config built and validated now (errors name the
    cell)."""
    points = list(itertools.product(*grid.values()))
    chosen = list(range(len(points)))
    if random:
        if random < 1:
            raise ValueError(f"--random: expected >= 1 cells, got {random}")
        generator = np.random.default_rng(np.random.SeedSequence(seed))
        count = min(random, len(points))
        chosen = sorted(generator.choice(len(points), size=count, replace=False).tolist())
    cells = []
    for number, index in enumerate(chosen):
        settings = dict(zip(grid, points[index], strict=True))
        config = base
        try:
            for key, value in settings.items():
                config = with_setting(config, key, value)
        except (TypeError, ValueError) as error:
            where = ", ".join(f"{k}={json.dumps(v)}" for k, v in settings.items())
            raise ValueError(f"sweep cell {where}: {error}") from None
        cells.append(SweepCell(number, settings, config))
    return cells


def _run_cell(job: tuple[Callable[[Any], Any], Any]) -> str:
    run, config = job
    return str(run(config))


def _cell_state(folder: Path) -> tuple[str, Path | None]:
    """``("done" | "interrupted" | "new", run directory)`` of a cell folder."""
    runs = sorted(p for p in folder.glob("*") if p.is_dir()) if folder.is_dir() else []
    if not runs:
        return "new", None
    run_dir = runs[-1]
    summary = run_dir / "summary.json"
    if summary.is_file():
        try:
            status = json.loads(summary.read_text()).get("status", "ok")
        except (OSError, json.JSONDecodeError):
            status = "failed"
        if status != "failed":
            return "done", run_dir
    return "interrupted", run_dir


def run_sweep(experiment: str, run: Callable[[Any], Any], base: Any,
              grid: Mapping[str, Sequence[Any]], random: int = 0, seed: int = 0,
              resume: str | os.PathLike[str] | None = None) -> Path:
    """Run ``experiment``'s ``run`` on every cell (module docstring); returns the sweep
    directory."""
    cells = grid_cells(base, grid, random, seed)
    options: RunOptions = base.run
    spec = {"experiment": experiment, "grid": dict(grid), "random": random,
            "sweep_seed": seed, "base": to_jsonable(base),
            "cells": [c.settings for c in cells]}
    if resume is None:
        folder = RunDirectory.create(f"sweep-{experiment}", options.out_root).path
        atomic_write_text(folder / "config.json", json.dumps(to_jsonable(spec), indent=2) + "\n")
        atomic_write_text(folder / "study.json", json.dumps(
            {"experiment": f"sweep {experiment}",
             "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}, indent=2) + "\n")
    else:
        folder = Path(resume)
        stored_path = folder / "config.json"
        if not stored_path.is_file():
            raise FileNotFoundError(f"--resume {folder}: no config.json there; pass the "
                                    "folder a `mimetic sweep` printed")
        stored = json.loads(stored_path.read_text())
        if stored.get("experiment") != experiment:
            raise ValueError(f"--resume {folder}: a sweep of {stored.get('experiment')!r}, "
                             f"not {experiment!r}")
        if stored.get("cells") != to_jsonable(spec["cells"]) or \
                stored.get("base") != spec["base"]:
            raise ValueError(f"--resume {folder}: the grid or the base options differ from "
                             "the stored sweep; resume with the same --grid and options")
        register_created(folder)
        (folder / "summary.json").unlink(missing_ok=True)
    jobs = []
    waiting = []
    for cell in cells:
        state, run_dir = _cell_state(folder / "cells" / f"{cell.index:03d}")
        if state == "done":
            continue
        cell_options = dataclasses.replace(
            cell.config.run, out_root=str(folder / "cells" / f"{cell.index:03d}"),
            resume=str(run_dir) if state == "interrupted" else None)
        jobs.append((run, dataclasses.replace(cell.config, run=cell_options)))
        waiting.append(cell.index)
    if jobs:
        print(f"sweep {experiment}: {len(jobs)} of {len(cells)} cells to run "
              f"({len(cells) - len(jobs)} finished) in {folder}")
        LocalExecutor(1).map(_run_cell, jobs, desc=f"sweep {experiment}",
                             progress=options.progress)
    return write_sweep_summary(folder, experiment, cells)


def _numeric_leaves(value: Any, prefix: str = "") -> dict[str, float]:
    out: dict[str, float] = {}
    if isinstance(value, Mapping):
        for key, item in value.items():
            out |= _numeric_leaves(item, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        out[prefix] = float(value)
    return out


def write_sweep_summary(folder: Path, experiment: str, cells: Sequence[SweepCell]) -> Path:
    """The combined table and report of a sweep's cells."""
    from mimetic.reporting.html import comparison_report

    rows: list[dict[str, Any]] = []
    leaves = []
    for cell in cells:
        state, run_dir = _cell_state(folder / "cells" / f"{cell.index:03d}")
        summary: dict[str, Any] = {}
        if run_dir is not None and (run_dir / "summary.json").is_file():
            summary = json.loads((run_dir / "summary.json").read_text())
        found = {k: v for k, v in _numeric_leaves(summary).items() if not k.startswith("cells.")}
        leaves.append(found)
        rows.append({"index": cell.index, "settings": cell.settings,
                     "status": summary.get("status", "ok") if state == "done" else state,
                     "run": str(run_dir.relative_to(folder)) if run_dir else None})
    swept = {key.split(".")[-1] for cell in cells for key in cell.settings}
    keys = sorted({k for found in leaves for k in found if k not in swept},
                  key=lambda k: (k.count("."), k))
    differing = [k for k in keys
                 if len({json.dumps(found.get(k)) for found in leaves}) > 1][:MAX_RESULT_COLUMNS]
    for row, found in zip(rows, leaves, strict=True):
        row["results"] = {k: found.get(k) for k in differing}
    setting_keys = list(cells[0].settings) if cells else []
    table = markdown_table(
        ["cell", *setting_keys, "status", *differing, "run"],
        [[r["index"], *[json.dumps(r["settings"][k]) for k in setting_keys], r["status"],
          *[("" if r["results"][k] is None else f"{r['results'][k]:.4g}") for k in differing],
          r["run"] or ""] for r in rows])
    done = sum(r["status"] == "ok" for r in rows)
    markdown = [f"# sweep {escape(experiment)}", "",
                f"{done} of {len(rows)} cells finished. Columns after the status: the "
                "numeric results that differ between cells (summary.json paths); every "
                "cell's report is in its run directory, and cells.html puts them side by "
                "side.", "", *table]
    summary = {"experiment": f"sweep {experiment}", "cells": rows,
               "status": "ok" if done == len(rows) else "incomplete"}
    atomic_write_text(folder / "summary.json", json.dumps(to_jsonable(summary), indent=2) + "\n")
    atomic_write_text(folder / "summary.md", "\n".join(markdown) + "\n")
    runs = [folder / r["run"] for r in rows if r["run"]]
    if runs:
        atomic_write_text(folder / "cells.html", comparison_report(runs))
    print("\n".join(markdown))
    return folder
