"""Markdown for summaries: one table helper, escaping, and how intervals are written.

``summary.md`` is read as text and rendered into ``report.html``; text that holds markdown's
own characters (``epsilon*T``, ``a|b``, ``bc_mse``) must reach the reader as written, so
cells are escaped by :func:`markdown_table` and prose passes through :func:`escape` where it
quotes symbols.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

_SPECIAL = re.compile(r"([\\`*_|\[\]])")
_TAG = re.compile(r"<(?=[A-Za-z/!?])")


def escape(text: Any) -> str:
    """``text`` with markdown's emphasis, code, table, link and HTML characters escaped."""
    return _TAG.sub("&lt;", _SPECIAL.sub(r"\\\1", str(text)))


def number(value: Any, digits: int = 2, signed: bool = False) -> str:
    """A float to ``digits`` decimals (``+`` with ``signed``); None and NaN as an en dash."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "\u2013"
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{value:{'+' if signed else ''}.{digits}f}"
    return str(value)


def interval(entry: Mapping[str, Any], digits: int = 2, signed: bool = False) -> str:
    """``mean [low, high]`` of a summary interval (``{"mean", "low", "high"}``); the mean
    alone where there are no bounds."""
    mean = number(entry.get("mean"), digits, signed)
    if "low" not in entry or "high" not in entry:
        return mean
    return (f"{mean} [{number(entry['low'], digits, signed)}, "
            f"{number(entry['high'], digits, signed)}]")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]],
                   raw: bool = False) -> list[str]:
    """A markdown table: ``header`` and ``rows`` of cells (strings, or numbers written with
    :func:`number`), every cell escaped unless ``raw``; a row of the wrong length is an
    error naming it."""
    def cell(value: Any) -> str:
        text = number(value) if isinstance(value, float) else str(value)
        return (text if raw else escape(text)).replace("\n", " ")

    lines = ["| " + " | ".join(cell(h) for h in header) + " |",
             "|" + "---|" * len(header)]
    for index, row in enumerate(rows):
        if len(row) != len(header):
            raise ValueError(f"rows[{index}]: expected {len(header)} cells, got {len(row)}")
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return lines
