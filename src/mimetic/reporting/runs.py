"""The run directory every ``mimetic run`` / ``train`` / ``bench`` writes.

Layout (stable; later algorithms add files, never move these)::

    runs/<name>-<YYYYmmdd-HHMMSS>/
        config.json     the resolved configuration (every default filled in)
        provenance.json mimetic version, git commit, command line, Python, platform,
                        package versions, the configuration's seeds
        metrics.csv     one row per logged step; columns: series, step, then metric names
        tensorboard/    the same metrics as TensorBoard scalars, tagged <series>/<metric>
                        (where the torch extra is installed)
        summary.json    machine-readable results (what tests and reports read); a run that
                        failed under the CLI has {"status": "failed", "error": ...} instead
        summary.md      a short human-readable report linking the plots
        report.html     a self-contained HTML report (written by the CLI when the command
                        ends; ``mimetic report RUN...`` rewrites or compares)
        plots/*.png     figures
        artifacts/      learned rewards, policies, demonstrations (npz / safetensors)

Every file is written atomically (temporary file, then rename), so an interrupted run never
leaves a half-written ``summary.json`` behind. A run restarted into the same folder
(:meth:`RunDirectory.reopen`, e.g. ``mimetic train NAME --run-dir DIR --resume auto``) keeps
its metric rows and its checkpoints.
"""

from __future__ import annotations

import csv
import dataclasses
import enum
import io
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.fileio import atomic_write_text


def to_jsonable(value: Any) -> Any:
    """Convert configs and results (dataclasses, arrays, paths, numpy scalars) to JSON types."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (Path, os.PathLike)):
        return str(value)
    if isinstance(value, enum.Enum):
        return value.value
    return value


_CREATED: list[Path] = []
"""Run directories made by :meth:`RunDirectory.create` in this process, in order (what
:func:`mark_failed` marks when a command fails)."""


def created_count() -> int:
    """How many run directories this process has created so far."""
    return len(_CREATED)


def register_created(path: str | os.PathLike[str]) -> None:
    """Count an existing run directory this process reopened (a resumed study) as created,
    so the command's report and failure marking reach it."""
    _CREATED.append(Path(path))


def created_since(since: int) -> list[Path]:
    """The run directories this process created after the first ``since``."""
    return list(_CREATED[since:])


def mark_failed(since: int, error: BaseException) -> list[Path]:
    """Give every run directory created after the first ``since`` that has no
    ``summary.json`` one saying ``{"status": "failed", "error": ...}``; returns them."""
    marked = []
    for path in _CREATED[since:]:
        summary = path / "summary.json"
        if path.is_dir() and not summary.exists():
            atomic_write_text(summary, json.dumps({
                "status": "failed", "error": f"{type(error).__name__}: {error}"},
                indent=2) + "\n")
            marked.append(path)
    return marked


class RunDirectory:
    """A run's output folder; see the module docstring for its layout."""

    def __init__(self, path: str | os.PathLike[str], tensorboard: bool = True) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self._rows: list[dict[str, Any]] = []
        self.tensorboard = tensorboard
        self._writer: Any = None

    @classmethod
    def reopen(cls, path: str | os.PathLike[str]) -> RunDirectory:
        """The run directory ``path``, made if missing, else continued: the rows of its
        ``metrics.csv`` are kept (a resumed trainer drops those it logs again,
        :meth:`discard_rows`), its ``summary.json`` (an earlier attempt's outcome) is removed
        so that this attempt's is the one recorded, and the command's report and failure
        marking reach it (:func:`register_created`)."""
        run = cls(path)
        run._rows = _read_metrics(run.path / "metrics.csv")
        (run.path / "summary.json").unlink(missing_ok=True)
        register_created(run.path)
        return run

    @classmethod
    def create(cls, name: str, root: str | os.PathLike[str] | None = None) -> RunDirectory:
        """A fresh ``<root>/<name>-<timestamp>`` (``root`` defaults to ``$MIMETIC_RUNS`` or
        ``./runs``); a numeric suffix keeps concurrent runs apart."""
        base = Path(root if root is not None else os.environ.get("MIMETIC_RUNS", "runs"))
        stamp = time.strftime("%Y%m%d-%H%M%S")
        for suffix in range(1000):
            candidate = base / (f"{name}-{stamp}" + (f"-{suffix}" if suffix else ""))
            try:
                candidate.mkdir(parents=True, exist_ok=False)
            except FileExistsError:
                continue
            _CREATED.append(candidate)
            return cls(candidate)
        raise RuntimeError(f"could not create a run directory under {base}")

    # ------------------------------------------------------------------------- files
    def file(self, relative: str) -> Path:
        """Path of a file inside the run (parent folders created)."""
        path = self.path / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def plot_path(self, name: str) -> Path:
        return self.file(f"plots/{name}.png")

    def write_json(self, relative: str, value: Any) -> Path:
        path = self.file(relative)
        atomic_write_text(path, json.dumps(to_jsonable(value), indent=2, sort_keys=False) + "\n")
        return path

    def write_config(self, config: Any) -> Path:
        """``config.json``, and ``provenance.json`` beside it."""
        from mimetic.reporting.provenance import provenance

        self.write_json("provenance.json", provenance(config))
        return self.write_json("config.json", config)

    def write_summary(self, summary: Mapping[str, Any]) -> Path:
        return self.write_json("summary.json", summary)

    def write_markdown(self, text: str) -> Path:
        path = self.file("summary.md")
        atomic_write_text(path, text)
        return path

    # ------------------------------------------------------------------------ metrics
    def log(self, series: str, step: int, **metrics: float) -> None:
        """Record one row of ``metrics.csv`` (written by :meth:`flush_metrics`) and the same
        values as TensorBoard scalars ``<series>/<metric>``."""
        row = {k: float(v) for k, v in metrics.items()}
        self._rows.append({"series": series, "step": int(step), **row})
        writer = self._tensorboard_writer() if self.tensorboard else None
        if writer is not None:
            for name, value in row.items():
                writer.add_scalar(f"{series}/{name}", value, int(step))

    def _tensorboard_writer(self) -> Any:
        """The TensorBoard writer; None (and one note on stderr) where torch's TensorBoard
        support is not installed: metrics.csv holds the same numbers."""
        if self._writer is None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError as error:
                self.tensorboard = False
                print(f"mimetic: TensorBoard scalars not written ({error}); metrics.csv has "
                      "them (pip install \"mimetic[torch]\" for TensorBoard)", file=sys.stderr)
                return None
            self._writer = SummaryWriter(log_dir=str(self.file("tensorboard/.keep").parent))
        return self._writer

    def close(self) -> None:
        """Flush the metrics and close the TensorBoard writer."""
        self.flush_metrics()
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def discard_rows(self, series: str, from_step: int) -> int:
        """Forget the rows of ``series`` at ``from_step`` and later (a resumed run logs them
        again); returns how many. ``metrics.csv`` changes at the next :meth:`flush_metrics`."""
        kept = [row for row in self._rows
                if not (row["series"] == series and row["step"] >= from_step)]
        dropped = len(self._rows) - len(kept)
        self._rows = kept
        return dropped

    def log_series(self, series: str, **columns: Any) -> None:
        """Record whole per-step sequences at once: ``log_series('maxent', loss=[...])``."""
        lengths = {len(v) for v in columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"log_series: columns have different lengths {sorted(lengths)}")
        for step in range(lengths.pop() if lengths else 0):
            self.log(series, step, **{k: v[step] for k, v in columns.items()})

    def flush_metrics(self) -> Path:
        """Rewrite ``metrics.csv`` (atomically) with every row logged so far."""
        columns = ["series", "step"]
        for row in self._rows:
            columns.extend(k for k in row if k not in columns)
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(self._rows)
        path = self.file("metrics.csv")
        atomic_write_text(path, buffer.getvalue())
        if self._writer is not None:
            self._writer.flush()
        return path


def _read_metrics(path: Path) -> list[dict[str, Any]]:
    """The rows of an existing ``metrics.csv`` (none when there is no such file)."""
    if not path.is_file():
        return []
    rows = []
    with path.open(newline="", encoding="utf-8") as handle:
        for line, row in enumerate(csv.DictReader(handle), start=2):
            try:
                rows.append({"series": row["series"], "step": int(row["step"]),
                             **{k: float(v) for k, v in row.items()
                                if k not in ("series", "step") and v not in ("", None)}})
            except (KeyError, TypeError, ValueError) as error:
                raise ValueError(f"{path}: line {line} is not a metrics row ({error}); move "
                                 "the file aside to continue the run without its earlier "
                                 "metrics") from error
    return rows
