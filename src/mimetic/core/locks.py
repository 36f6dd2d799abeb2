"""Locks between processes that share a file: ``flock(2)`` with a timeout.

Two kinds, both released by the kernel when their holder exits, however it exits (a writer
killed while holding a lock never blocks the next one):

* :func:`writer_lock`: an exclusive lock on a lock file beside the protected file
  (``.<name>.lock``), held by one writer at a time. The holder writes its host, pid, start
  time and command line into the lock file, so a writer that times out can say who holds it.
* :func:`file_lock`: a shared (readers) or exclusive (a writer changing the file in place)
  lock on the protected file itself. HDF5 takes the same kind of lock on the files it opens
  (unless ``HDF5_USE_FILE_LOCKING=FALSE``), so readers outside mimetic (h5py, robomimic) are
  seen too.

``flock`` locks belong to an open file description: two opens in one process exclude each
other like two processes do. On network file systems without ``flock`` support the locks
may not exclude; keep stores that several machines write on a local disk.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

POLL_SECONDS = 0.02
DEFAULT_TIMEOUT = 600.0
"""Seconds a writer waits for another writer's lock before giving up (``timeout=``)."""


class LockTimeout(TimeoutError):
    """Another process held the lock for longer than the timeout."""


def lock_path(path: str | os.PathLike[str]) -> Path:
    """The writers' lock file of ``path``: ``.<name>.lock`` beside it."""
    path = Path(path)
    return path.with_name(f".{path.name}.lock")


def holder(lock: str | os.PathLike[str]) -> str:
    """Who last took ``lock`` (host, pid, since when, command), as one phrase."""
    try:
        record = json.loads(Path(lock).read_text() or "{}")
    except (OSError, ValueError):
        record = {}
    if not record:
        return "an unknown process"
    since = time.strftime("%H:%M:%S", time.localtime(float(record.get("since", 0))))
    return (f"pid {record.get('pid')} on host {record.get('host')} (since {since}: "
            f"{record.get('command', '?')})")


def acquire(fd: int, *, exclusive: bool, timeout: float) -> bool:
    """Take a shared or exclusive lock on the open file ``fd`` within ``timeout`` seconds
    (0: one try); False if a conflicting holder kept it."""
    operation = fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH
    deadline = time.monotonic() + timeout
    while True:
        try:
            fcntl.flock(fd, operation | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            if time.monotonic() >= deadline:
                return False
            time.sleep(POLL_SECONDS)


@contextmanager
def writer_lock(path: str | os.PathLike[str], timeout: float = DEFAULT_TIMEOUT
                ) -> Iterator[None]:
    """Hold the exclusive writers' lock of ``path`` (:func:`lock_path`) for the block.

    Raises:
        LockTimeout: another writer held it for ``timeout`` seconds; the message names it.
    """
    lock = lock_path(path)
    mask = os.umask(0)
    os.umask(mask)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666 & ~mask)
    try:
        if not acquire(fd, exclusive=True, timeout=timeout):
            raise LockTimeout(
                f"{path}: another writer has held its lock {lock} for over {timeout:g} s: "
                f"{holder(lock)}; wait for it to finish, or stop it (a killed writer releases "
                "the lock at once)")
        record = {"host": socket.gethostname(), "pid": os.getpid(), "since": time.time(),
                  "command": " ".join(sys.argv)[:200]}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record).encode(), 0)
        yield
    finally:
        os.close(fd)


@contextmanager
def file_lock(path: str | os.PathLike[str], *, exclusive: bool = False,
              timeout: float = DEFAULT_TIMEOUT) -> Iterator[int]:
    """Hold a shared (or exclusive) lock on ``path`` itself for the block; yields the
    descriptor that holds it.

    Raises:
        LockTimeout: a conflicting holder kept it for ``timeout`` seconds.
        FileNotFoundError: ``path`` does not exist.
    """
    fd = os.open(path, os.O_RDONLY)
    try:
        if not acquire(fd, exclusive=exclusive, timeout=timeout):
            kind = "a reader" if exclusive else "a writer changing it in place"
            raise LockTimeout(f"{path}: {kind} kept it locked for over {timeout:g} s")
        yield fd
    finally:
        os.close(fd)
