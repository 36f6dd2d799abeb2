"""The rollback journal: a half-done change in place is undone byte for byte."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mimetic.core.journal import (
    PAGE,
    GuardedFile,
    JournaledFile,
    changed_in_place,
    journal_path,
    roll_back,
)

ORIGINAL = bytes(range(256)) * 40  # 10240 bytes: two and a half pages


def _file(tmp_path: Path) -> Path:
    path = tmp_path / "data.bin"
    path.write_bytes(ORIGINAL)
    return path


def _change(handle: JournaledFile, operations: list[tuple[str, int, int]]) -> None:
    for kind, offset, length in operations:
        if kind == "write":
            handle.seek(offset)
            handle.write(bytes([offset % 251 + 1]) * length)
        else:
            handle.truncate(offset)


operations = st.lists(st.tuples(st.sampled_from(["write", "write", "truncate"]),
                                st.integers(0, 3 * PAGE), st.integers(1, 2 * PAGE)),
                      min_size=1, max_size=12)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(operations)
def test_a_dead_writers_changes_are_rolled_back_byte_for_byte(
        tmp_path_factory: pytest.TempPathFactory, changes: list[tuple[str, int, int]]) -> None:
    path = _file(tmp_path_factory.mktemp("journal"))
    handle = JournaledFile(path, journal_path(path))
    _change(handle, changes)
    handle.close()  # the writer dies here: no commit, the journal stays
    assert journal_path(path).exists()
    assert roll_back(path)
    assert path.read_bytes() == ORIGINAL and not journal_path(path).exists()


def test_only_the_overwritten_pages_are_journaled(tmp_path: Path) -> None:
    path = _file(tmp_path)
    with changed_in_place(path) as handle:
        handle.seek(len(ORIGINAL))
        handle.write(b"x" * 100_000)  # past the end: nothing to save
        handle.seek(10)
        handle.write(b"y" * 5)  # one page
        size = journal_path(path).stat().st_size
        assert PAGE < size < 2 * PAGE
    assert not journal_path(path).exists()  # committed
    data = path.read_bytes()
    assert data[10:15] == b"yyyyy" and len(data) == len(ORIGINAL) + 100_000


def test_an_error_inside_the_block_rolls_back(tmp_path: Path) -> None:
    path = _file(tmp_path)
    with pytest.raises(RuntimeError, match="boom"), changed_in_place(path) as handle:
        handle.seek(0)
        handle.write(b"z" * 9000)
        raise RuntimeError("boom")
    assert path.read_bytes() == ORIGINAL and not journal_path(path).exists()


def test_a_torn_last_record_and_a_torn_header_are_ignored(tmp_path: Path) -> None:
    path = _file(tmp_path)
    handle = JournaledFile(path, journal_path(path))
    handle.seek(0)
    handle.write(b"a" * 10)
    handle.seek(len(ORIGINAL))
    handle.write(b"tail")
    handle.close()
    journal = journal_path(path)
    whole = journal.read_bytes()
    journal.write_bytes(whole + whole[-50:])  # a record cut short after the real ones
    assert roll_back(path) and path.read_bytes() == ORIGINAL
    journal.write_bytes(b"MIMETIC-JOUR")  # died while writing the header: nothing changed
    assert roll_back(path) and path.read_bytes() == ORIGINAL and not journal.exists()
    assert not roll_back(path)  # no journal, nothing to do


def test_a_failed_write_is_latched_and_later_writes_are_discarded(tmp_path: Path) -> None:
    path = _file(tmp_path)
    with GuardedFile(path) as handle:
        handle._limit = len(ORIGINAL) + 10  # as RLIMIT_FSIZE would be
        handle.seek(len(ORIGINAL))
        assert handle.write(b"b" * 100) == 100  # refused, but not raised at the caller
        assert handle.failure is not None and "file-size limit" in str(handle.failure)
        assert str(path) in str(handle.failure)
        handle.seek(0)
        handle.write(b"c" * 10)  # discarded
    assert path.read_bytes() == ORIGINAL


def test_changed_in_place_raises_a_latched_failure_and_restores(tmp_path: Path) -> None:
    path = _file(tmp_path)
    with pytest.raises(OSError, match="file-size limit"), changed_in_place(path) as handle:
        handle._limit = len(ORIGINAL) + 10
        handle.seek(0)
        handle.write(b"d" * 100)  # lands (journaled)
        handle.seek(len(ORIGINAL))
        handle.write(b"e" * 100)  # refused and latched
    assert path.read_bytes() == ORIGINAL and not journal_path(path).exists()
    assert os.listdir(tmp_path) == ["data.bin"]
