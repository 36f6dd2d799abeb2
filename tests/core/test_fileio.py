"""Crash-safe writes: whole files, and the mode the user's umask gives (not mkstemp's 0600)."""

from __future__ import annotations

import errno
import os
import resource
import stat
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from mimetic.core.fileio import NoSpaceError, atomic_write_bytes, atomic_write_text, check_space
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


# ---------------------------------------------------------------- full disks and size limits
def _run_capped(code: str, limit: int, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``code`` in a fresh interpreter whose files may not pass ``limit`` bytes."""
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))

    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd,
                          preexec_fn=cap, capture_output=True, text=True, timeout=120)


WRITES = {
    "checkpoint": ("checkpoint.safetensors", """
        import numpy as np, torch
        from mimetic.core.types import Trajectory
        from mimetic.data.windows import SequenceWindows
        from mimetic.policies.bc import BCConfig, BCPolicy
        from mimetic.policies.checkpoint import save_checkpoint
        data = SequenceWindows([Trajectory(np.zeros((5, 3)), np.zeros((4, 2)))])
        policy = BCPolicy.from_data(data, BCConfig(hidden=({width}, {width})),
                                    torch.Generator().manual_seed(0))
        save_checkpoint("checkpoint.safetensors", policy)
    """),
    "report": ("summary.json", """
        from mimetic.reporting.runs import RunDirectory
        RunDirectory(".").write_summary({{"values": list(range({width} * 50))}})
    """),
    "plot": ("curve.png", """
        from pathlib import Path
        from mimetic.reporting.plots import line_plot
        import numpy as np
        x = np.arange({width} * 10.0)
        noise = np.random.default_rng(0).normal(size=(2, x.size))
        line_plot(Path("curve.png"), {{"a": (x, noise[0]), "b": (x, noise[1])}},
                  xlabel="x", ylabel="y")
    """),
    "video": ("clip.mp4", """
        import numpy as np
        from mimetic.evaluation.video import write_video
        frames = np.random.default_rng(0).integers(0, 256, ({width}, 48, 48, 3), dtype=np.uint8)
        write_video(frames, "clip.mp4")
    """),
}


@pytest.mark.parametrize("kind", sorted(WRITES))
def test_a_write_past_the_size_limit_names_the_file_and_keeps_the_earlier_one(
        tmp_path: Path, kind: str) -> None:
    if kind == "checkpoint":
        pytest.importorskip("torch")
    if kind == "video":
        pytest.importorskip("imageio_ffmpeg")
    name, code = WRITES[kind]
    first = subprocess.run([sys.executable, "-c", textwrap.dedent(code.format(width=8))],
                           cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stderr[-2000:]
    earlier = (tmp_path / name).read_bytes()
    listing = sorted(p.name for p in tmp_path.iterdir())
    limit = len(earlier) // 2  # the same file written again cannot fit
    result = _run_capped(code.format(width=8), limit, tmp_path)
    assert result.returncode == 1, result.stderr[-2000:]  # an exception, not a crash
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("mimetic.core.fileio.NoSpaceError: ") and name in last
    assert f"{limit} bytes" in last
    assert (tmp_path / name).read_bytes() == earlier
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # no temporary left


def test_a_full_disk_during_a_write_is_named_and_leaves_the_earlier_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "summary.json"
    atomic_write_text(path, "earlier")
    real = os.fsync

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(NoSpaceError, match=rf"{path}: write failed \(No space left on "
                                           r"device\): .* free there"):
        atomic_write_text(path, "later")
    monkeypatch.setattr(os, "fsync", real)
    assert path.read_text() == "earlier" and [p.name for p in tmp_path.iterdir()] == [
        "summary.json"]


def test_space_is_checked_before_writing(tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import mimetic.core.fileio as fileio

    monkeypatch.setattr(fileio, "free_bytes", lambda path: 1000)
    with pytest.raises(NoSpaceError, match=r"needs up to 2.0 KiB, but only 1000 bytes are "
                                           r"free on its disk"):
        check_space(tmp_path / "x", 2000)
    check_space(tmp_path / "x", 900)
    with pytest.raises(NoSpaceError, match="statvfs"):
        atomic_write_bytes(tmp_path / "y", b"z" * 2000)
    assert list(tmp_path.iterdir()) == []
