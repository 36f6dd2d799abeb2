"""Changing a file in place with a rollback journal, so a writer that dies mid-way (killed,
out of space, crashed inside a C library) leaves nothing that cannot be undone.

:class:`GuardedFile` is a binary file object whose first failed write is latched (later
writes are discarded), so HDF5 can close after a full disk instead of crashing in its
caches; :class:`JournaledFile` is one (what h5py's ``fileobj`` driver writes
through). Before the first write over each page of the file's original extent, it copies
that page's original bytes to the journal beside the file (``.<name>.journal``) and flushes
the journal to disk; writes past the original end need no copy. :func:`changed_in_place`
commits (file flushed to disk, then the journal deleted) or, on any error, rolls back; a
writer that dies leaves the journal, and :func:`roll_back` (run by the next writer or reader
under the file's locks) writes the saved pages back and truncates the file to its original
length, which restores it byte for byte. Only the changed pages are copied, so appending a
few megabytes to a gigabyte file costs a few megabytes, not a copy of the file.

Journal layout: ``MAGIC``, the original length (``<Q``) and its CRC-32 (``<I``), then
records ``offset <Q, length <I, bytes, CRC-32 <I``; a torn last record (the writer died
while saving it, before overwriting its page) is ignored.
"""

from __future__ import annotations

import errno
import io
import os
import struct
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from mimetic.core.fileio import file_size_limit, sync_directory

PAGE = 4096
MAGIC = b"MIMETIC-JOURNAL-1\n"
_HEADER = struct.Struct("<QI")
_RECORD = struct.Struct("<QI")
_CRC = struct.Struct("<I")


def journal_path(path: str | os.PathLike[str]) -> Path:
    """The journal of ``path``: ``.<name>.journal`` beside it."""
    path = Path(path)
    return path.with_name(f".{path.name}.journal")


class GuardedFile(io.RawIOBase):
    """A file opened for reading and writing (what h5py's ``fileobj`` driver writes
    through) whose first failed write is latched instead of raised: :attr:`failure` keeps
    the error (a write past ``RLIMIT_FSIZE`` is refused before the kernel sees it, naming the
    file and the limit), and that write and every later one are discarded. HDF5, which can
    crash when a write fails inside its caches (h5py 3.16, HDF5 2.0: a segmentation fault
    while an object is freed), never sees a failure and closes cleanly; the caller must
    then raise :attr:`failure` and discard or roll back the file (:func:`changed_in_place`
    does both).

    Args:
        path: an existing file.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        super().__init__()
        self.path = Path(path)
        self._file = open(self.path, "r+b", buffering=0)
        self._limit = file_size_limit()
        self.failure: OSError | None = None

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        return self._file.readinto(buffer) or 0

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        return self._file.seek(offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def write(self, data: Any) -> int:
        view = memoryview(data).cast("B")
        if self.failure is not None:
            return len(view)  # discarded: the file is rolled back or thrown away
        start = self._file.tell()
        try:
            if self._limit is not None and start + len(view) > self._limit:
                raise OSError(errno.EFBIG, f"{self.path}: writing {len(view)} bytes at "
                              f"offset {start} passes this process's file-size limit "
                              f"(RLIMIT_FSIZE, ulimit -f) of {self._limit} bytes")
            self._before_write(start, start + len(view))
            written = 0
            while written < len(view):
                written += self._file.write(view[written:]) or 0
        except OSError as error:  # latched, not raised: HDF5 may crash on a failed write
            self.failure = error
            return len(view)
        return written

    def truncate(self, size: int | None = None) -> int:
        size = self._file.tell() if size is None else size
        if self.failure is not None:
            return size
        self._before_write(size, size + (1 << 62))
        return self._file.truncate(size)

    def flush(self) -> None:
        if not self._file.closed and self.failure is None:
            self._file.flush()

    def sync(self) -> None:
        """The file's changes to disk."""
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self.closed:
            self._file.close()
        super().close()

    def _before_write(self, start: int, stop: int) -> None:
        """Called before bytes ``[start, stop)`` change (a subclass journals them)."""


class JournaledFile(GuardedFile):
    """``path`` changed in place, the original bytes of each page it overwrites saved to
    ``journal`` first (which must not exist: roll an earlier one back, :func:`roll_back`)."""

    def __init__(self, path: str | os.PathLike[str], journal: str | os.PathLike[str]) -> None:
        super().__init__(path)
        self.original_size = os.fstat(self._file.fileno()).st_size
        try:
            self._journal = open(journal, "xb", buffering=0)
        except BaseException:
            self._file.close()
            raise
        size = struct.pack("<Q", self.original_size)
        self._journal.write(MAGIC + _HEADER.pack(self.original_size, zlib.crc32(size)))
        os.fsync(self._journal.fileno())
        self._saved: set[int] = set()

    def close(self) -> None:
        if not self.closed:
            self._journal.close()
        super().close()

    def _before_write(self, start: int, stop: int) -> None:
        self._preserve(start, stop)

    def _preserve(self, start: int, stop: int) -> None:
        """Journal the original bytes of the not yet saved pages in ``[start, stop)``."""
        stop = min(stop, self.original_size)
        if start >= stop:
            return
        records = []
        for page in range(start // PAGE, (stop - 1) // PAGE + 1):
            if page in self._saved:
                continue
            offset = page * PAGE
            original = os.pread(self._file.fileno(), min(PAGE, self.original_size - offset),
                                offset)
            head = _RECORD.pack(offset, len(original))
            records.append(head + original + _CRC.pack(zlib.crc32(head + original)))
            self._saved.add(page)
        if records:
            self._journal.write(b"".join(records))
            os.fsync(self._journal.fileno())


def _records(data: bytes) -> tuple[int | None, list[tuple[int, bytes]]]:
    """The original length and the saved pages of a journal's bytes (None: no usable
    header, so nothing was changed yet)."""
    if not data.startswith(MAGIC) or len(data) < len(MAGIC) + _HEADER.size:
        return None, []
    size, crc = _HEADER.unpack_from(data, len(MAGIC))
    if zlib.crc32(struct.pack("<Q", size)) != crc:
        return None, []
    pages = []
    at = len(MAGIC) + _HEADER.size
    while at + _RECORD.size <= len(data):
        offset, length = _RECORD.unpack_from(data, at)
        end = at + _RECORD.size + length
        if end + _CRC.size > len(data) or length > PAGE:
            break  # torn tail
        if zlib.crc32(data[at:end]) != _CRC.unpack_from(data, end)[0]:
            break
        pages.append((offset, data[at + _RECORD.size:end]))
        at = end + _CRC.size
    return size, pages


def roll_back(path: str | os.PathLike[str], journal: str | os.PathLike[str] | None = None
              ) -> bool:
    """Undo the in-place change a dead writer left half done: restore the pages its journal
    saved, truncate ``path`` to its original length, delete the journal. Returns whether
    there was a journal. Call it holding the writers' lock and no reader's."""
    path = Path(path)
    journal = Path(journal) if journal is not None else journal_path(path)
    try:
        data = journal.read_bytes()
    except FileNotFoundError:
        return False
    size, pages = _records(data)
    if size is not None:
        with open(path, "r+b") as handle:
            for offset, original in pages:
                os.pwrite(handle.fileno(), original, offset)
            handle.truncate(size)
            handle.flush()
            os.fsync(handle.fileno())
    journal.unlink(missing_ok=True)
    sync_directory(path.parent)
    return True


@contextmanager
def changed_in_place(path: str | os.PathLike[str]) -> Iterator[JournaledFile]:
    """Around code that changes ``path`` through the yielded file: commit when it returns,
    roll back when it raises (the file is then byte-identical to before)."""
    path = Path(path)
    journal = journal_path(path)
    handle = JournaledFile(path, journal)
    try:
        yield handle
        if handle.failure is not None:  # a write failed and the writer carried on
            raise handle.failure
        handle.flush()
        handle.sync()
    except BaseException:
        handle.close()
        roll_back(path, journal)
        raise
    handle.close()
    journal.unlink()
    sync_directory(path.parent)
