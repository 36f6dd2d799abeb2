"""Crash-safe writes: whole files, and the mode the user's umask gives (not mkstemp's 0600)."""

from __future__ import annotations

import os
import stat
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from mimetic.core.fileio import atomic_write_bytes, atomic_write_text
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore
from mimetic.evaluation.video import write_video


@pytest.fixture(params=[0o022, 0o077])
def umask(request: pytest.FixtureRequest) -> Iterator[int]:
    previous = os.umask(request.param)
    yield request.param
    os.umask(previous)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_written_files_follow_the_umask(tmp_path: Path, umask: int) -> None:
    expected = 0o666 & ~umask
    atomic_write_text(tmp_path / "summary.json", "{}")
    atomic_write_bytes(tmp_path / "weights.bin", b"\x00")
    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "x")
    assert _mode(tmp_path / "demos.hdf5") == expected
    store.append([Trajectory(np.zeros((3, 2)), np.zeros((2, 1)))])
    write_video([np.zeros((16, 16, 3), np.uint8)] * 2, tmp_path / "clip.mp4")
    for name in ("summary.json", "weights.bin", "demos.hdf5", "clip.mp4"):
        assert _mode(tmp_path / name) == expected, name
    assert (tmp_path / "summary.json").read_text() == "{}"
