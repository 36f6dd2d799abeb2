"""Fetching the road network: pinned hash, atomic extraction, clear errors (offline)."""

from __future__ import annotations

import hashlib
import io
import zipfile
from pathlib import Path

import pytest

from mimetic.routes import source as network_source
from mimetic.routes.source import (
    COQUIMBO,
    NetworkSource,
    NetworkSourceError,
    cache_dir,
    extract_archive,
    fetch_network,
)

DATABASE = b"SQLite format 3\x00 pretend database"


def archive_bytes(database: bytes = DATABASE) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        bundle.writestr("project_database.sqlite", database)
        bundle.writestr("parameters.yml", "x: 1\n")
    return buffer.getvalue()


def make_source(payload: bytes) -> NetworkSource:
    return NetworkSource(name="town", package="roads", version="1.0", member="roads/town.zip",
                         sha256=hashlib.sha256(payload).hexdigest())


def make_wheel(folder: Path, payload: bytes) -> Path:
    wheel = folder / "roads-1.0-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as bundle:
        bundle.writestr("roads/town.zip", payload)
        bundle.writestr("roads/__init__.py", "")
    return wheel


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_fetch_extracts_the_checked_archive_and_its_database(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    payload = archive_bytes()
    source = make_source(payload)
    calls = []

    def fake_download(src: NetworkSource, folder: Path) -> Path:
        calls.append(src)
        return make_wheel(folder, payload)

    monkeypatch.setattr(network_source, "download_wheel", fake_download)
    cache = tmp_path / "cache"
    database = fetch_network(source, folder=cache)
    assert database == cache / "town-1.0.sqlite"
    assert database.read_bytes() == DATABASE
    assert (cache / "town-1.0.zip").read_bytes() == payload
    assert fetch_network(source, folder=cache) == database  # cached: no second download
    assert len(calls) == 1 and leftovers(cache) == []


def test_an_archive_whose_hash_does_not_match_is_rejected_and_not_kept(tmp_path: Path) -> None:
    source = make_source(archive_bytes())
    wheel = make_wheel(tmp_path, archive_bytes(b"tampered"))
    target = tmp_path / "cache" / "town-1.0.zip"
    with pytest.raises(NetworkSourceError, match="does not match the pinned") as error:
        extract_archive(wheel, source, target)
    assert "roads/town.zip" in str(error.value) and "roads==1.0" in str(error.value)
    assert not target.exists() and leftovers(target.parent) == []
    # a damaged archive placed by hand is rejected too
    target.write_bytes(archive_bytes(b"tampered"))
    with pytest.raises(NetworkSourceError, match="does not match"):
        fetch_network(source, folder=target.parent, download=False)
    assert not (target.parent / "town-1.0.sqlite").exists()


def test_missing_members_and_broken_wheels_are_named(tmp_path: Path) -> None:
    source = make_source(archive_bytes())
    empty = tmp_path / "empty.whl"
    with zipfile.ZipFile(empty, "w") as bundle:
        bundle.writestr("other.txt", "")
    with pytest.raises(NetworkSourceError, match=r"has no 'roads/town\.zip'"):
        extract_archive(empty, source, tmp_path / "out.zip")
    broken = tmp_path / "broken.whl"
    broken.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(NetworkSourceError, match=r"broken\.whl: not a readable zip"):
        extract_archive(broken, source, tmp_path / "out.zip")


def test_offline_errors_say_how_to_place_the_file_by_hand(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    source = make_source(archive_bytes())
    with pytest.raises(NetworkSourceError, match="download=False") as error:
        fetch_network(source, folder=tmp_path, download=False)
    assert str(tmp_path / "town-1.0.zip") in str(error.value)
    assert "pip download roads==1.0 --no-deps" in str(error.value)

    def offline(src: NetworkSource, folder: Path) -> Path:
        raise NetworkSourceError("'pip download roads==1.0' failed: no network")

    monkeypatch.setattr(network_source, "download_wheel", offline)
    with pytest.raises(NetworkSourceError, match="Without PyPI: get the wheel"):
        fetch_network(source, folder=tmp_path)


def test_the_pin_and_the_cache_location(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    assert COQUIMBO.package == "aequilibrae" and COQUIMBO.version == "1.7.2"
    with pytest.raises(ValueError, match="sha256: expected 64 lowercase hex"):
        NetworkSource(name="x", package="p", version="1", member="m", sha256="abc")
    monkeypatch.setenv("MIMETIC_CACHE", str(tmp_path / "m"))
    assert cache_dir() == tmp_path / "m"
    monkeypatch.delenv("MIMETIC_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "mimetic"
