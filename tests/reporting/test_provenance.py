"""Every run directory says where it came from: version, commit, command, packages, seeds."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import mimetic
from mimetic.reporting.provenance import git_state, seeds_of
from mimetic.reporting.runs import RunDirectory


@dataclass(frozen=True)
class _Inner:
    seed: int = 5
    steps: int = 3


@dataclass(frozen=True)
class _Config:
    seed: int = 3
    test_seeds: tuple[int, ...] = (7, 8)
    inner: _Inner = field(default_factory=_Inner)


def test_a_run_records_its_provenance(tmp_path: Path) -> None:
    run = RunDirectory.create("probe", tmp_path)
    run.write_config(_Config())
    record = json.loads((run.path / "provenance.json").read_text())
    assert record["mimetic"] == mimetic.__version__
    assert record["python"] == sys.version.split()[0]
    assert record["packages"]["numpy"] == np.__version__
    assert record["command_line"] == sys.argv
    assert record["seeds"] == {"seed": 3, "test_seeds": [7, 8], "inner.seed": 5}
    source = Path(mimetic.__file__).resolve().parent
    done = subprocess.run(["git", "-C", str(source), "rev-parse", "HEAD"],
                          capture_output=True, text=True, check=False)
    if done.returncode == 0:  # running from a checkout (as CI does)
        assert record["git"]["commit"] == done.stdout.strip()
        assert isinstance(record["git"]["dirty"], bool)
    else:
        assert record["git"] is None


def test_seeds_are_found_by_name_and_outside_a_checkout_git_is_none(tmp_path: Path) -> None:
    @dataclass(frozen=True)
    class Seeds:
        seeds: tuple[int, ...] = (1, 2)
        demo_seed: int = 4
        rate: float = 0.1

    assert seeds_of(Seeds()) == {"seeds": [1, 2], "demo_seed": 4}
    assert seeds_of(None) == {}
    assert git_state(tmp_path) is None
