"""Crash-safe file writes: readers see the old file or the new one, never half of either."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def umask_mode(path: str | os.PathLike[str]) -> None:
    """Give ``path`` the mode a newly created file gets under the user's umask (``0o666 &
    ~umask``): temporary files from ``tempfile.mkstemp`` are owner-only, and that mode would
    survive the rename into place."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


@contextmanager
def published(tmp: str | os.PathLike[str], target: str | os.PathLike[str]) -> Iterator[None]:
    """Around the code that fills the temporary file ``tmp``: afterwards give it the umask's
    mode (:func:`umask_mode`) and rename it over ``target``; on any error delete it."""
    try:
        yield
        umask_mode(tmp)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old or the new file, whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with published(tmp, path), os.fdopen(fd, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))
