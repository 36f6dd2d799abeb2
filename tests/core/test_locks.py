"""flock locks between processes: a timeout that names the holder, release on death."""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import time
from pathlib import Path

import pytest

from mimetic.core.locks import LockTimeout, file_lock, lock_path, writer_lock


def _hold(path: str, ready: str) -> None:
    with writer_lock(path):
        Path(ready).touch()
        time.sleep(60)


def _wait_for(path: Path) -> None:
    deadline = time.monotonic() + 30
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert path.exists()


def test_a_waiting_writer_names_the_holder_and_a_killed_holder_frees_the_lock(
        tmp_path: Path) -> None:
    target = tmp_path / "demos.hdf5"
    ready = tmp_path / "ready"
    holder = multiprocessing.get_context("fork").Process(target=_hold,
                                                         args=(str(target), str(ready)))
    holder.start()
    try:
        _wait_for(ready)
        began = time.monotonic()
        with pytest.raises(LockTimeout) as raised, writer_lock(target, timeout=0.3):
            pass
        assert time.monotonic() - began >= 0.3
        message = str(raised.value)
        assert f"pid {holder.pid}" in message and socket.gethostname() in message
        assert str(target) in message and str(lock_path(target)) in message
    finally:
        os.kill(holder.pid, signal.SIGKILL)  # type: ignore[arg-type]
        holder.join()
    began = time.monotonic()
    with writer_lock(target, timeout=5):  # the kernel released the dead holder's lock
        assert time.monotonic() - began < 1
        assert f'"pid": {os.getpid()}' in lock_path(target).read_text()


def test_readers_share_and_exclude_a_writer_in_place(tmp_path: Path) -> None:
    target = tmp_path / "demos.hdf5"
    target.write_bytes(b"data")
    with file_lock(target), file_lock(target):  # two readers at once
        with pytest.raises(LockTimeout, match="a reader"), file_lock(
                target, exclusive=True, timeout=0.05):
            pass
    with file_lock(target, exclusive=True, timeout=0.05):
        with pytest.raises(LockTimeout, match="in place"), file_lock(target, timeout=0.05):
            pass
