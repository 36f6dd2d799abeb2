"""Every run an experiment test makes gets its report checked: each figure embedded and
summary.md's text rendered as written (tests/reporting/report_check.py)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "reporting"))

from report_check import report_problems


@pytest.fixture(autouse=True)
def faithful_reports(tmp_path: Path) -> Iterator[None]:
    yield
    problems = []
    for summary in sorted(tmp_path.rglob("summary.json")):
        if "cells" in summary.parts:
            continue
        problems += [f"{summary.parent.name}: {p}" for p in report_problems(summary.parent)]
    assert not problems, "\n".join(problems)
