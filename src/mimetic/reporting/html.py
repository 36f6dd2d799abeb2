"""Self-contained HTML reports: one run (``report.html`` in its directory) or several side by
side (``mimetic report RUN...``).

A report is one file with nothing to fetch: figures are PNGs and videos are mp4s embedded as
``data:`` URIs, so it can be mailed, attached to an issue or opened from a laptop without the
run directory. It shows

* the run's status (``summary.json``'s ``status`` when a run failed) and provenance;
* ``summary.md`` (the experiment's own prose and tables) and every scalar of
  ``summary.json`` in a table whose cells carry the JSON path in ``data-key``;
* a line plot per logged series of ``metrics.csv`` (one panel per metric);
* every figure (PNG) and every mp4 video in the run directory that ``summary.md`` did not
  already show;
* the configuration and the provenance record (``config.json``, ``provenance.json``).

A comparison puts runs in columns: the summary scalars, the configuration values that differ,
the provenance, and each metric of ``metrics.csv`` drawn for all runs in one panel.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mimetic import __version__
from mimetic.core.fileio import atomic_write_text

MAX_EMBEDDED_BYTES = 64 * 2**20
"""Videos beyond this total size are linked (relative path) instead of embedded."""

MAX_LIST_ITEMS = 12
"""Lists of scalars up to this length are shown in full; longer ones are summarised."""

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 70em; color: #222;
       line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th { background: #f3f3f3; } td.number { text-align: right; font-variant-numeric: tabular-nums; }
tr.differs td { background: #fff6dc; }
.status-failed { color: #b00020; font-weight: bold; } .status-ok { color: #1b7f3b; }
img { max-width: 100%; } video { max-width: 100%; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
.note { color: #666; font-size: 0.9em; }
div.wide { overflow-x: auto; } td { max-width: 36em; overflow-wrap: anywhere; }
"""


class ReportError(ValueError):
    """A path that is not a run directory; the message names it and the fix."""


@dataclass(frozen=True)
class RunRecord:
    """What a report reads from one run directory (each part empty when its file is
    missing or unreadable; problems says which)."""

    path: Path
    summary: Mapping[str, Any] = field(default_factory=dict)
    config: Mapping[str, Any] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    metrics: Mapping[str, Mapping[str, tuple[list[float], list[float]]]] = field(
        default_factory=dict)
    summary_markdown: str = ""
    problems: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def status(self) -> str:
        if not self.summary:
            return "incomplete"
        return str(self.summary.get("status", "ok"))


def _read_json(path: Path, problems: list[str]) -> dict[str, Any]:
    if not path.is_file():
        problems.append(f"{path.name} is missing")
        return {}
    try:
        value = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        problems.append(f"{path.name} is unreadable: {error}")
        return {}
    if not isinstance(value, dict):
        problems.append(f"{path.name} holds {type(value).__name__}, expected an object")
        return {}
    return value


def read_metrics(path: Path) -> dict[str, dict[str, tuple[list[float], list[float]]]]:
    """``metrics.csv`` as series -> metric -> (steps, values), skipping empty cells."""
    out: dict[str, dict[str, tuple[list[float], list[float]]]] = {}
    with path.open(newline="") as handle:
        for row in csv.DictReader(handle):
            series, step = row.pop("series", ""), row.pop("step", "")
            for metric, text in row.items():
                if text in ("", None):
                    continue
                try:
                    x, y = float(step), float(text)
                except ValueError:
                    continue
                steps, values = out.setdefault(series, {}).setdefault(metric, ([], []))
                steps.append(x)
                values.append(y)
    return out


def read_run(path: str | os.PathLike[str]) -> RunRecord:
    """The parts of the run directory at ``path`` that a report shows."""
    path = Path(path)
    if not path.is_dir():
        raise ReportError(f"{path}: not a run directory (expected a folder holding "
                          "summary.json and config.json, as `mimetic run` writes)")
    problems: list[str] = []
    summary = _read_json(path / "summary.json", problems)
    config = _read_json(path / "config.json", problems)
    provenance = _read_json(path / "provenance.json", problems)
    if not summary and not config:
        raise ReportError(f"{path}: neither summary.json nor config.json is readable; not a "
                          "run directory (pass the folder a `mimetic run` printed)")
    metrics: dict[str, dict[str, tuple[list[float], list[float]]]] = {}
    if (path / "metrics.csv").is_file():
        try:
            metrics = read_metrics(path / "metrics.csv")
        except (OSError, UnicodeDecodeError, csv.Error) as error:
            problems.append(f"metrics.csv is unreadable: {error}")
    markdown_text = ""
    if (path / "summary.md").is_file():
        try:
            markdown_text = (path / "summary.md").read_text()
        except (OSError, UnicodeDecodeError) as error:
            problems.append(f"summary.md is unreadable: {error}")
    return RunRecord(path, summary, config, provenance, metrics, markdown_text, tuple(problems))


# ---------------------------------------------------------------------------- values
def flatten(value: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Leaves of a JSON value as (dotted path, leaf); lists of scalars are leaves, lists of
    objects are indexed (``runs.0.seed``)."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            yield from flatten(item, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(value, list) and any(isinstance(v, (Mapping, list)) for v in value):
        for index, item in enumerate(value):
            yield from flatten(item, f"{prefix}.{index}" if prefix else str(index))
    else:
        yield prefix, value


def format_value(value: Any) -> str:
    """How a summary leaf is printed: floats to 6 significant digits, lists of up to
    :data:`MAX_LIST_ITEMS` items in full, longer lists as count, mean and range."""
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    if isinstance(value, list):
        if len(value) <= MAX_LIST_ITEMS:
            return ", ".join(format_value(v) for v in value)
        numbers = [v for v in value if isinstance(v, (int, float)) and not isinstance(v, bool)]
        if len(numbers) == len(value):
            mean = sum(numbers) / len(numbers)
            return (f"{len(value)} values, mean {mean:.6g}, range "
                    f"[{min(numbers):.6g}, {max(numbers):.6g}]")
        return f"{len(value)} values"
    return str(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _cell(key: str, value: Any, *, tag: str = "td") -> str:
    kind = ' class="number"' if _is_number(value) else ""
    return (f'<{tag} data-key="{html.escape(key)}"{kind}>{html.escape(format_value(value))}'
            f"</{tag}>")


def _summary_tables(summary: Mapping[str, Any]) -> str:
    """Scalars as key/value rows; an object whose members are all objects (``methods``) as a
    grid with one row per member."""
    rows: list[str] = []
    grids: list[str] = []
    for key, value in summary.items():
        if (isinstance(value, Mapping) and value
                and all(isinstance(v, Mapping) for v in value.values())):
            fields: list[str] = []
            leaves = {}
            for member, inner in value.items():
                leaves[member] = dict(flatten(inner))
                fields.extend(c for c in leaves[member] if c not in fields)
            head = "".join(f"<th>{html.escape(str(m))}</th>" for m in leaves)
            body = "".join(
                f"<tr><th>{html.escape(name)}</th>"
                + "".join(_cell(f"{key}.{member}.{name}", found[name]) if name in found
                          else "<td></td>" for member, found in leaves.items()) + "</tr>"
                for name in fields)
            grids.append(f'<h3>{html.escape(str(key))}</h3><div class="wide"><table>'
                         f"<tr><th></th>{head}</tr>{body}</table></div>")
        else:
            rows.extend(f"<tr><th>{html.escape(k)}</th>{_cell(k, v)}</tr>"
                        for k, v in flatten(value, str(key)))
    table = (f'<div class="wide"><table class="summary">{"".join(rows)}</table></div>'
             if rows else "")
    return table + "".join(grids)


# --------------------------------------------------------------------------- figures
def _data_uri(data: bytes, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _figure_png(panels: Sequence[tuple[str, Mapping[str, tuple[list[float], list[float]]]]],
                title: str) -> bytes:
    """PNG bytes of one figure: a panel per (metric, {label: (steps, values)})."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    columns = min(3, len(panels))
    rows = math.ceil(len(panels) / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 2.8 * rows),
                                squeeze=False)
    for axis, (metric, lines) in zip(axes.flat, panels, strict=False):
        for label, (steps, values) in lines.items():
            axis.plot(steps, values, label=label, linewidth=1.2,
                      marker="o" if len(values) < 3 else None)
        axis.set_title(metric, fontsize=9)
        axis.set_xlabel("step", fontsize=8)
        axis.tick_params(labelsize=7)
        if len(lines) > 1:
            axis.legend(fontsize=7)
    for axis in list(axes.flat)[len(panels):]:
        axis.set_visible(False)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=80)
    plt.close(figure)
    return buffer.getvalue()


def _img(uri: str, alt: str) -> str:
    return f'<img src="{uri}" alt="{html.escape(alt)}">'


def _metric_figures(record: RunRecord) -> str:
    parts = []
    for series, metrics in record.metrics.items():
        panels = [(metric, {series: line}) for metric, line in metrics.items()]
        if panels:
            uri = _data_uri(_figure_png(panels, series), "image/png")
            parts.append(f"<figure>{_img(uri, f'metrics: {series}')}<figcaption>"
                         f"{html.escape(series)}</figcaption></figure>")
    return "".join(parts)


def _videos(path: Path, budget: list[int]) -> str:
    parts = []
    for video in sorted(p for p in path.rglob("*.mp4") if not p.name.startswith(".")):
        relative = video.relative_to(path).as_posix()
        size = video.stat().st_size
        if size <= budget[0]:
            budget[0] -= size
            source = _data_uri(video.read_bytes(), "video/mp4")
            body = f'<video controls muted preload="auto" src="{source}"></video>'
        else:
            body = (f'<p class="note">{html.escape(relative)} ({size / 2**20:.1f} MiB) is '
                    f'linked, not embedded: <a href="{html.escape(relative)}">open it</a> '
                    "beside the run directory</p>")
        parts.append(f"<figure>{body}<figcaption>{html.escape(relative)}</figcaption>"
                     "</figure>")
    return "".join(parts)


def _pictures(path: Path) -> list[Path]:
    """Every PNG of a run directory (``plots/`` first), outside hidden folders and saved
    cells."""
    found = [p for p in path.rglob("*.png")
             if not any(part.startswith(".") or part == "cells"
                        for part in p.relative_to(path).parts)]
    return sorted(found, key=lambda p: (p.parent.name != "plots", p.relative_to(path).as_posix()))


def _markdown(record: RunRecord) -> tuple[str, set[str]]:
    """summary.md as HTML with its images embedded; also the image paths it showed."""
    import markdown

    shown: set[str] = set()

    def embed(match: re.Match[str]) -> str:
        alt, target = match.group(1), match.group(2)
        image = record.path / target
        if image.suffix.lower() == ".png" and image.is_file():
            shown.add(Path(target).as_posix())
            return f"![{alt}]({_data_uri(image.read_bytes(), 'image/png')})"
        return match.group(0)

    text = re.sub(r"!\[([^\]]*)\]\(([^)\s]+)\)", embed, record.summary_markdown)
    text = re.sub(r"^(#{1,5}) ", r"#\1 ", text, flags=re.MULTILINE)  # under the page's h1
    return markdown.markdown(text, extensions=["tables", "fenced_code"]), shown


def _json_block(title: str, value: Mapping[str, Any], open_: bool = False) -> str:
    return (f"<details{' open' if open_ else ''}><summary>{html.escape(title)}</summary>"
            f"<pre>{html.escape(json.dumps(value, indent=2), quote=False)}</pre></details>")


def _provenance_line(provenance: Mapping[str, Any]) -> str:
    git = provenance.get("git") or {}
    commit = git.get("commit") if isinstance(git, Mapping) else None
    parts = [f"mimetic {provenance.get('mimetic', '?')}"]
    if commit:
        parts.append(f"commit {str(commit)[:10]}{' (dirty)' if git.get('dirty') else ''}")
    for key in ("started", "python", "platform"):
        if provenance.get(key):
            parts.append(f"{key} {provenance[key]}")
    command = provenance.get("command_line")
    if isinstance(command, list) and command:
        parts.append("command: " + " ".join(Path(command[0]).name if i == 0 else str(a)
                                            for i, a in enumerate(command)))
    return " · ".join(html.escape(p) for p in parts)


def _page(title: str, body: str) -> str:
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="generator" content="mimetic {__version__}">'
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head>"
            f"<body>{body}</body></html>\n")


def _status(record: RunRecord) -> str:
    status = record.status
    css = "status-ok" if status == "ok" else "status-failed"
    text = f'<span class="{css}" id="status">{html.escape(status)}</span>'
    if status == "failed" and record.summary.get("error"):
        text += f": {html.escape(str(record.summary['error']))}"
    return text


# ---------------------------------------------------------------------------- reports
def run_report(path: str | os.PathLike[str], *,
               max_embedded_bytes: int = MAX_EMBEDDED_BYTES) -> str:
    """The HTML of one run's report (see the module docstring)."""
    record = read_run(path)
    described, shown = _markdown(record)
    figures = [p for p in _pictures(record.path)
               if p.relative_to(record.path).as_posix() not in shown]
    body = [f"<h1>{html.escape(record.name)}</h1>",
            f"<p>Status: {_status(record)}</p>",
            f'<p class="note">{_provenance_line(record.provenance)}</p>']
    if record.problems:
        body.append('<p class="note">Missing parts: '
                    + "; ".join(html.escape(p) for p in record.problems) + "</p>")
    if described:
        heading = "" if record.summary_markdown.lstrip().startswith("#") else "<h2>Summary</h2>"
        body.append(f'{heading}<div class="described">{described}</div>')
    if record.summary:
        body.append(f"<h2>Results (summary.json)</h2>{_summary_tables(record.summary)}")
    metric_figures = _metric_figures(record)
    if metric_figures:
        body.append(f"<h2>Metrics (metrics.csv)</h2>{metric_figures}")
    if figures:
        body.append("<h2>Figures</h2>" + "".join(
            f"<figure>{_img(_data_uri(p.read_bytes(), 'image/png'), p.stem)}"
            f"<figcaption>{html.escape(p.name)}</figcaption></figure>" for p in figures))
    videos = _videos(record.path, [max_embedded_bytes])
    if videos:
        body.append(f"<h2>Videos</h2>{videos}")
    body.append("<h2>Configuration and provenance</h2>"
                + _json_block("config.json", record.config)
                + _json_block("provenance.json", record.provenance))
    return _page(f"mimetic: {record.name}", "".join(body))


def write_run_report(path: str | os.PathLike[str]) -> Path:
    """Write ``report.html`` into the run directory at ``path`` (atomically); returns it."""
    target = Path(path) / "report.html"
    atomic_write_text(target, run_report(path))
    return target


def _row(label: str, values: Sequence[Any], key: str) -> str:
    present = ["" if v is _MISSING else json.dumps(v, sort_keys=True, default=str)
               for v in values]
    differs = len(set(present)) > 1
    cells = "".join(_cell(f"{index}:{key}", v) if v is not _MISSING else
                    f'<td data-key="{index}:{html.escape(key)}"></td>'
                    for index, v in enumerate(values))
    return (f'<tr{" class=differs" if differs else ""}><th>{html.escape(label)}</th>'
            f"{cells}</tr>")


_MISSING: Any = object()


def comparison_report(paths: Sequence[str | os.PathLike[str]]) -> str:
    """The HTML of a side-by-side report of several runs (runs in columns; rows whose values
    differ are highlighted; ``data-key`` of a cell is ``<run index>:<json path>``)."""
    records = [read_run(p) for p in paths]
    head = "<tr><th></th>" + "".join(f"<th>{i}: {html.escape(r.name)}</th>"
                                     for i, r in enumerate(records)) + "</tr>"

    def grid(title: str, parts: Sequence[Mapping[str, Any]], only_differing: bool) -> str:
        leaves = [dict(flatten(p)) for p in parts]
        keys: list[str] = []
        for found in leaves:
            keys.extend(k for k in found if k not in keys)
        rows = []
        for key in keys:
            values = [found.get(key, _MISSING) for found in leaves]
            if only_differing and len({"" if v is _MISSING else
                                       json.dumps(v, sort_keys=True, default=str)
                                       for v in values}) < 2:
                continue
            rows.append(_row(key, values, key))
        if not rows:
            return f"<h2>{html.escape(title)}</h2><p class=note>identical in every run</p>"
        return (f'<h2>{html.escape(title)}</h2><div class="wide"><table>{head}'
                f"{''.join(rows)}</table></div>")

    status = "".join(f"<td>{_status(r)}</td>" for r in records)
    origin = "".join(f'<td class="note">{_provenance_line(r.provenance)}</td>'
                     for r in records)
    body = [f"<h1>mimetic: {len(records)} runs side by side</h1>",
            f"<table>{head}<tr><th>status</th>{status}</tr>"
            f"<tr><th>provenance</th>{origin}</tr></table>",
            grid("Results (summary.json)", [r.summary for r in records], False),
            grid("Configuration values that differ", [r.config for r in records], True)]
    panels: dict[str, dict[str, dict[str, tuple[list[float], list[float]]]]] = {}
    for index, record in enumerate(records):
        for series, metrics in record.metrics.items():
            for metric, line in metrics.items():
                panels.setdefault(series, {}).setdefault(metric, {})[
                    f"{index}: {record.name}"] = line
    figures = "".join(
        f"<figure>{_img(_data_uri(_figure_png(list(found.items()), series), 'image/png'), series)}"
        f"<figcaption>{html.escape(series)}</figcaption></figure>"
        for series, found in panels.items())
    if figures:
        body.append(f"<h2>Metrics (metrics.csv)</h2>{figures}")
    return _page(f"mimetic: {len(records)} runs", "".join(body))


def write_comparison_report(paths: Sequence[str | os.PathLike[str]],
                            target: str | os.PathLike[str]) -> Path:
    """Write :func:`comparison_report` of ``paths`` to ``target`` (atomically)."""
    html_text = comparison_report(paths)
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(target, html_text)
    return target
