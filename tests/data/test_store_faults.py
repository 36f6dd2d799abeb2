"""The store under faults: concurrent writers, readers during appends, full disks."""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import resource
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mimetic.core.locks import LockTimeout, writer_lock
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore, check_store

WRITERS, APPENDS = 4, 10


def _tagged(writer: int, index: int) -> Trajectory:
    """An episode whose every number says who wrote it and when."""
    tag = 100.0 * writer + index
    return Trajectory(observations=np.full((4, 3), tag) + np.arange(4)[:, None],
                      actions=np.full((3, 2), tag))


def _writer(path: str, writer: int) -> None:
    store = DemonstrationStore(path)
    for index in range(APPENDS):
        store.append([_tagged(writer, index)])


def _reader(path: str, stop: str, seen: str) -> None:
    """Open the store again and again while others append; every opening must show a whole
    file (an episode count, and every episode readable and finite)."""
    counts = []
    while not Path(stop).exists():
        store = DemonstrationStore(path)
        count = len(store)
        for index in range(count):
            episode = store.episode(index)
            assert np.all(episode.actions == episode.actions[0, 0])
        counts.append(count)
    Path(seen).write_text(" ".join(map(str, counts)))


def test_concurrent_appends_all_land_intact_and_readers_see_whole_files(
        tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "PointMass")
    context = multiprocessing.get_context("fork")
    stop, seen = tmp_path / "stop", tmp_path / "seen"
    reader = context.Process(target=_reader, args=(str(path), str(stop), str(seen)))
    reader.start()
    writers = [context.Process(target=_writer, args=(str(path), w)) for w in range(WRITERS)]
    for process in writers:
        process.start()
    for process in writers:
        process.join(120)
    stop.touch()
    reader.join(60)
    assert [p.exitcode for p in writers] == [0] * WRITERS and reader.exitcode == 0
    store = DemonstrationStore(path)
    assert len(store) == WRITERS * APPENDS and check_store(path) == []
    from mimetic.cli import main

    assert main(["data", "check", str(path)]) == 0
    found = sorted(float(episode.actions[0, 0]) for episode in store)
    assert found == sorted(100.0 * w + i for w in range(WRITERS) for i in range(APPENDS))
    for episode in store:  # each intact: exactly the episode its writer made
        tag = float(episode.actions[0, 0])
        expected = _tagged(int(tag // 100), int(tag % 100))
        assert np.array_equal(episode.observations, expected.observations)
    counts = [int(c) for c in seen.read_text().split()]
    assert counts and counts == sorted(counts)  # never a step back
    assert not list(tmp_path.glob(".demos.hdf5*.tmp"))
    assert not (tmp_path / ".demos.hdf5.journal").exists()


def _hold_lock(path: str, ready: str) -> None:
    with writer_lock(path):
        Path(ready).touch()
        time.sleep(60)


def test_an_append_waits_for_the_lock_then_names_its_holder(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    store = DemonstrationStore.create(path, "PointMass")
    ready = tmp_path / "ready"
    holder = multiprocessing.get_context("fork").Process(target=_hold_lock,
                                                         args=(str(path), str(ready)))
    holder.start()
    try:
        while not ready.exists():
            time.sleep(0.01)
        blocked = DemonstrationStore(path, lock_timeout=0.3)
        with pytest.raises(LockTimeout, match=rf"pid {holder.pid} on host "
                                              rf"{socket.gethostname()}"):
            blocked.append([_tagged(0, 0)])
    finally:
        os.kill(holder.pid, signal.SIGKILL)  # type: ignore[arg-type]
        holder.join()
    assert len(store) == 0
    assert DemonstrationStore(path, lock_timeout=2).append([_tagged(0, 0)]) == [0]


# ------------------------------------------------------------ full disks and size limits
def _sha256(path: Path) -> str:
    if path.is_dir():
        digest = hashlib.sha256()
        for item in sorted(path.rglob("*")):
            if item.is_file():
                digest.update(str(item.relative_to(path)).encode() + item.read_bytes())
        return digest.hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _limited(code: str, limit: int, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a fresh interpreter whose files may not pass ``limit`` bytes."""
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))

    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd,
                          preexec_fn=cap, capture_output=True, text=True, timeout=120)


def _camera_store(path: Path, episodes: int = 3) -> DemonstrationStore:
    generator = np.random.default_rng(0)
    store = DemonstrationStore.create(path, "Lift", overwrite=True)
    store.append([Trajectory(
        observations={"agentview_image": generator.integers(0, 256, (21, 16, 16, 3),
                                                            dtype=np.uint8),
                      "state": generator.normal(size=(21, 3))},
        actions=generator.normal(size=(20, 2))) for _ in range(episodes)])
    return store


@pytest.mark.parametrize("reader_open", [False, True], ids=["in-place", "copy"])
@pytest.mark.parametrize("precheck", [True, False], ids=["checked-before", "caught"])
def test_an_append_past_the_size_limit_names_the_file_and_changes_nothing(
        tmp_path: Path, reader_open: bool, precheck: bool) -> None:
    path = tmp_path / "demos.hdf5"
    _camera_store(path)
    before = _sha256(path)
    code = f"""
        import contextlib, numpy as np
        import mimetic.data.store as module
        from mimetic.core.types import Trajectory
        if not {precheck}:  # the check before writing is skipped: the write itself fails
            module.check_space = lambda *args, **kwargs: None
        store = module.DemonstrationStore({str(path)!r})
        generator = np.random.default_rng(1)
        big = Trajectory(observations={{
            "agentview_image": generator.integers(0, 256, (301, 16, 16, 3), dtype=np.uint8),
            "state": generator.normal(size=(301, 3))}}, actions=generator.normal(size=(300, 2)))
        with module.reading(store.path) if {reader_open} else contextlib.nullcontext():
            store.append([big])
    """
    result = _limited(code, path.stat().st_size + 40_000, tmp_path)
    assert result.returncode == 1, result.stderr[-2000:]  # an exception, not a crash
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("mimetic.core.fileio.NoSpaceError: ") and str(path) in last
    assert "file-size limit" in last
    assert _sha256(path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [".demos.hdf5.lock", "demos.hdf5"]
    assert check_store(path) == [] and len(DemonstrationStore(path)) == 3


@pytest.mark.parametrize("fmt,target", [("robomimic", "out.hdf5"), ("zarr", "out.zarr"),
                                        ("minari", "out-v0"), ("lerobot", "out-lerobot")])
def test_an_export_past_the_size_limit_keeps_the_earlier_export(
        tmp_path: Path, fmt: str, target: str) -> None:
    pytest.importorskip({"robomimic": "h5py", "zarr": "zarr", "minari": "minari",
                         "lerobot": "pyarrow"}[fmt])
    from mimetic.cli import main

    path = tmp_path / "demos.hdf5"
    _camera_store(path, episodes=1)
    assert main(["data", "export", str(path), str(tmp_path / target), "--format", fmt]) == 0
    _camera_store(path, episodes=4)  # a larger store now: its export is larger too
    before = {p.name: _sha256(p) for p in tmp_path.iterdir()}
    code = f"""
        import sys
        from mimetic.cli import main
        sys.exit(main(["data", "export", {str(path)!r}, {str(tmp_path / target)!r},
                       "--format", {fmt!r}, "--overwrite"]))
    """
    result = _limited(code, 2048, tmp_path)  # each format writes a larger file than that
    assert result.returncode == 1, result.stderr[-2000:]
    assert result.stderr.startswith(f"mimetic data export: {tmp_path / target}: ")
    assert "file-size limit" in result.stderr and "Traceback" not in result.stderr
    assert {p.name: _sha256(p) for p in tmp_path.iterdir()} == before  # no temporary left


def test_episodes_with_other_keys_are_named_by_file_and_episode(tmp_path: Path) -> None:
    from mimetic.core.types import TrajectorySet
    from mimetic.data.windows import SequenceWindows

    first, second = tmp_path / "a.hdf5", tmp_path / "b.hdf5"
    DemonstrationStore.create(first, "Lift").append([Trajectory(
        {"state": np.zeros((4, 3))}, np.zeros((3, 2)))] * 2)
    DemonstrationStore.create(second, "Lift").append([Trajectory(
        {"state": np.zeros((4, 3)), "image": np.zeros((4, 8, 8, 3), np.uint8)},
        np.zeros((3, 2)))])
    episodes = [*DemonstrationStore(first), DemonstrationStore(second).episode(0)]
    with pytest.raises(ValueError, match=rf"^{second}: episode 0: observation keys "
                                         rf"\['image', 'state'\], expected {first}: "
                                         r"episode 0's \['state'\]"):
        SequenceWindows(episodes)
    with pytest.raises(ValueError, match=rf"^{second}: episode 0: observation keys "
                                         rf".* differ from {first}: episode 0's"):
        TrajectorySet(episodes)
    plain = [Trajectory(np.zeros((4, 3)), np.zeros((3, 2))), Trajectory(
        {"state": np.zeros((4, 3))}, np.zeros((3, 2)))]  # not from a store: by position
    with pytest.raises(ValueError, match=r"^trajectories\[1\]: observation keys"):
        SequenceWindows(plain)
