"""Crash-safe file writes: readers see the old file or the new one, never half of either;
a full disk or a file-size limit is a message naming the file and the limit.
"""

from __future__ import annotations

import errno
import os
import resource
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mimetic.core.locks import lock_path

LIMIT_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})
"""The errors of a write that the disk or a limit stopped (no space, file too large, quota)."""
_LIMIT_WORDS = ("No space left", "File too large", "Disk quota exceeded", "errno = 28",
                "errno = 27", "errno = 122")


class NoSpaceError(OSError):
    """A write stopped (or refused beforehand) by the disk's free space or the process's
    file-size limit; the message names the file, the limit and the fix."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(code, message)

    def __str__(self) -> str:
        return str(self.strerror)


def file_size_limit() -> int | None:
    """This process's file-size limit in bytes (``RLIMIT_FSIZE``, ``ulimit -f``), or None."""
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else int(soft)


def free_bytes(path: str | os.PathLike[str]) -> int:
    """Bytes an unprivileged process may still write on the file system that holds ``path``
    (``statvfs``: available blocks times fragment size); ``path`` need not exist yet."""
    folder = Path(path)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        folder = folder.parent
    stats = os.statvfs(folder)
    return int(stats.f_bavail * stats.f_frsize)


def _size(count: float) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB", "TiB"):
        if abs(count) < 1024 or unit == "TiB":
            return f"{count:.0f} {unit}" if unit == "bytes" else f"{count:.1f} {unit}"
        count /= 1024
    return f"{count} bytes"


def limits(path: str | os.PathLike[str]) -> str:
    """The free space where ``path`` lives and this process's file-size limit, as a phrase."""
    limit = file_size_limit()
    cap = "none" if limit is None else f"{_size(limit)} ({limit} bytes)"
    return f"{_size(free_bytes(path))} free there; file-size limit (RLIMIT_FSIZE) {cap}"


def check_space(path: str | os.PathLike[str], new_bytes: int, *,
                final_size: int | None = None) -> None:
    """Refuse, before anything is written, to write ``new_bytes`` to ``path`` (a file that
    will be ``final_size`` bytes long, default ``new_bytes``) when the disk has less free
    space or the file would pass the process's file-size limit.

    Raises:
        NoSpaceError: naming the file, what it needs and the limit.
    """
    free = free_bytes(path)
    if new_bytes > free:
        raise NoSpaceError(errno.ENOSPC, (
            f"{path}: needs up to {_size(new_bytes)}, but only {_size(free)} are free on "
            "its disk (statvfs); free some space or write elsewhere (nothing was written)"))
    limit = file_size_limit()
    final = new_bytes if final_size is None else final_size
    if limit is not None and final > limit:
        raise NoSpaceError(errno.EFBIG, (
            f"{path}: would grow to {_size(final)} ({final} bytes), past this process's "
            f"file-size limit of {limit} bytes (RLIMIT_FSIZE, `ulimit -f`); raise the limit "
            "or write less (nothing was written)"))


def is_limit_error(error: BaseException) -> bool:
    """Whether ``error`` is a write stopped by the disk's space, a quota or the file-size
    limit (also HDF5's wrapped form of it, which names the errno only in its text)."""
    if isinstance(error, NoSpaceError):
        return True
    if isinstance(error, OSError) and error.errno in LIMIT_ERRNOS:
        return True
    return any(word in str(error) for word in _LIMIT_WORDS)


@contextmanager
def explained_write_errors(path: str | os.PathLike[str]) -> Iterator[None]:
    """Turn a write the disk or a limit stopped inside the block into a
    :class:`NoSpaceError` that names ``path`` and the limits (other errors pass through)."""
    try:
        yield
    except NoSpaceError:
        raise
    except (OSError, RuntimeError) as error:
        if not is_limit_error(error):
            raise
        code = getattr(error, "errno", None) or errno.ENOSPC
        reason = os.strerror(code) if code in LIMIT_ERRNOS else "no space or over a limit"
        raise NoSpaceError(code, f"{path}: write failed ({reason}): {limits(path)}; free "
                                 "space or raise the limit, then run it again (the earlier "
                                 "file is unchanged)") from error


def sync_directory(folder: str | os.PathLike[str]) -> None:
    """Flush a directory's entries (a rename or deletion in it) to disk where the OS can."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return  # e.g. Windows, where a directory cannot be opened; renames are durable there
    try:
        os.fsync(descriptor)
    except OSError:
        pass  # some file systems refuse fsync on directories; nothing more can be done
    finally:
        os.close(descriptor)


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
        with explained_write_errors(target):
            yield
        umask_mode(tmp)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:  # a store written at the temporary name took its own writers' lock
        lock_path(tmp).unlink(missing_ok=True)


@contextmanager
def published_directory(tmp: str | os.PathLike[str], target: str | os.PathLike[str], *,
                        replace: bool = False) -> Iterator[None]:
    """:func:`published` for a directory: around the code that fills the temporary directory
    ``tmp``, then give it the umask's mode (``0o777 & ~umask``) and rename it to ``target``;
    on any error delete it. POSIX cannot rename over a non-empty directory, so with
    ``replace`` an existing ``target`` is first renamed aside and deleted after ``tmp`` took
    its place (put back if that rename fails): readers see the old directory, briefly none,
    or the new one, never a half-written one."""
    tmp, target = Path(tmp), Path(target)
    try:
        with explained_write_errors(target):
            yield
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)
        if not (replace and (target.exists() or target.is_symlink())):
            os.replace(tmp, target)
        else:
            aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
            try:
                os.replace(target, aside / target.name)
                try:
                    os.replace(tmp, target)
                except BaseException:
                    os.replace(aside / target.name, target)
                    raise
            finally:
                shutil.rmtree(aside, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old or the new file, whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    check_space(path, len(data))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with published(tmp, path), os.fdopen(fd, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))
