"""What a faithful report of a run directory shows: every figure of the run embedded, and
summary.md's text as written (markdown syntax aside), so an ``epsilon*T`` never turns into
italics and a table cell never loses a ``|``. Used on every run the experiment tests make
(tests/experiments/conftest.py) and by tests/reporting/test_html_report.py."""

from __future__ import annotations

import base64
import html
import html.parser
import re
from pathlib import Path

from mimetic.reporting.html import run_report


class _Text(html.parser.HTMLParser):
    """The text a reader sees (scripts and styles left out)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.parts: list[str] = []
        self._skip = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in ("style", "script"):
            self._skip += 1
        elif tag in ("td", "th", "p", "li", "br", "h1", "h2", "h3", "h4", "tr"):
            self.parts.append("\n")

    def handle_endtag(self, tag: str) -> None:
        if tag in ("style", "script"):
            self._skip -= 1
        elif tag in ("td", "th", "p", "li", "h1", "h2", "h3", "h4", "tr"):
            self.parts.append("\n")

    def handle_data(self, data: str) -> None:
        if not self._skip:
            self.parts.append(data)


def _squeeze(text: str) -> str:
    return " ".join(text.split())


def _unescape(text: str) -> str:
    """Markdown's backslash escapes and HTML character references, as a reader sees them."""
    return html.unescape(re.sub(r"\\(.)", r"\1", text))


def expected_segments(markdown: str) -> list[str]:
    """summary.md's visible text, one segment per paragraph line or table cell."""
    segments: list[str] = []
    for raw in markdown.splitlines():
        line = raw.strip()
        if not line or re.fullmatch(r"\|?[\s:|-]+\|?", line):
            continue
        line = re.sub(r"!\[[^\]]*\]\([^)]*\)", "", line)          # images
        line = re.sub(r"(?<!\\)\[([^\]]*)\]\([^)]*\)", r"\1", line)  # links
        line = re.sub(r"^#{1,6}\s+", "", line)                     # headings
        line = re.sub(r"^([-*+]|\d+\.)\s+", "", line)              # list items
        line = re.sub(r"(?<!\\)\*\*(.+?)(?<!\\)\*\*", r"\1", line)  # bold meant as bold
        line = re.sub(r"(?<!\\)`([^`]*)`", r"\1", line)             # code spans
        if line.startswith("|"):
            cells = re.split(r"(?<!\\)\|", line.strip("|"))
            segments += [_squeeze(_unescape(c)) for c in cells if c.strip()]
        elif line:
            segments.append(_squeeze(_unescape(line)))
    return [s for s in segments if s]


def report_problems(run_dir: Path) -> list[str]:
    """What the run's report fails to show; empty when it is faithful. (The report's own
    drawings of metrics.csv are left out here: they are not the run's figures, they cost
    seconds per run, and tests/reporting/test_html_report.py checks them.)"""
    from unittest import mock

    with mock.patch("mimetic.reporting.html._metric_figures", return_value=""):
        page = run_report(run_dir)
    problems = []
    for picture in sorted(run_dir.rglob("*.png")):
        parts = picture.relative_to(run_dir).parts
        if any(p.startswith(".") or p == "cells" for p in parts):
            continue
        if base64.b64encode(picture.read_bytes()).decode("ascii") not in page:
            problems.append(f"{picture.relative_to(run_dir)} is not embedded")
    summary = run_dir / "summary.md"
    if summary.is_file():
        parser = _Text()
        parser.feed(page)
        shown = _squeeze("".join(parser.parts))
        for segment in expected_segments(summary.read_text()):
            if segment not in shown:
                problems.append(f"summary.md text not rendered as written: {segment!r}")
    return problems
