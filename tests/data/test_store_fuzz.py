"""Fuzzed store input: whatever episodes come in, a clear error (the file unchanged) or a
faithful round trip."""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore, check_store

DTYPES = [np.float64, np.float32, np.float16, np.int64, np.int32, np.uint8, np.bool_,
          np.complex64]
KEYS = ["state", "agentview_image", "obs", "actions", "a/b", ""]


@st.composite
def arrays(draw: Any, length: int) -> np.ndarray:
    dtype = np.dtype(draw(st.sampled_from(DTYPES)))
    trailing = tuple(draw(st.lists(st.integers(0, 3), max_size=3)))
    if draw(st.integers(0, 4)) == 0:  # now and then an image-like array
        trailing = (4, 4, 3)
    size = int(np.prod((length, *trailing)))
    generator = np.random.default_rng(draw(st.integers(0, 2**16)))
    values = generator.normal(size=size) * 10
    if dtype.kind == "f" and size and draw(st.booleans()):
        values[generator.integers(size)] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    return values.astype(dtype).reshape((length, *trailing))


@st.composite
def episodes(draw: Any) -> Any:
    length = draw(st.integers(0, 4))
    if draw(st.booleans()):
        observations: Any = draw(arrays(length + 1))
    else:
        keys = draw(st.lists(st.sampled_from(KEYS), min_size=0, max_size=3, unique=True))
        observations = {key: draw(arrays(length + 1)) for key in keys}
    actions = draw(arrays(length))
    labels = None
    if draw(st.booleans()):
        labels = {draw(st.sampled_from(["modes", "waypoints", "obs", "x/y"])):
                  draw(arrays(length))}
    return dict(observations=observations, actions=actions, labels=labels,
                terminated=draw(st.booleans()))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _same(stored: np.ndarray, given_: np.ndarray, first: np.ndarray) -> bool:
    """The stored array is the given one (cast to the file's type, that of ``first``)."""
    if not np.array_equal(np.asarray(stored).shape, given_.shape):
        return False
    expected = given_.astype(first.dtype) if given_.dtype.kind == first.dtype.kind else given_
    return bool(np.array_equal(stored, expected, equal_nan=stored.dtype.kind in "fc"))


@settings(max_examples=120, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(episodes(), min_size=1, max_size=3))
def test_an_append_is_a_clear_error_or_a_faithful_round_trip(batches: list[dict]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "demos.hdf5"
        store = DemonstrationStore.create(path, "Fuzz")
        kept: list[Trajectory] = []
        for fields in batches:
            before = _sha256(path)
            try:
                episode = Trajectory(**fields)
            except (ValueError, TypeError) as error:  # refused before any store is involved
                assert str(error)
                continue
            try:
                store.append([episode])
            except (ValueError, TypeError, KeyError) as error:
                message = str(error)
                assert str(path) in message or message.startswith("trajectories["), message
                assert _sha256(path) == before  # the file is unchanged
                continue
            kept.append(episode)
        assert len(store) == len(kept) and check_store(path) == []
        if not kept:
            return
        first = store.episode(0)
        for index, episode in enumerate(kept):
            loaded = store.episode(index)
            assert len(loaded) == len(episode) and loaded.terminated == episode.terminated
            assert _same(loaded.actions, episode.actions, first.actions)
            if isinstance(episode.observations, dict):
                assert isinstance(loaded.observations, dict)
                assert sorted(loaded.observations) == sorted(episode.observations)
                for key, values in episode.observations.items():
                    assert _same(loaded.observations[key], values,
                                 first.observations[key])  # type: ignore[index]
            else:
                assert _same(loaded.observations, episode.observations,  # type: ignore[arg-type]
                             first.observations)  # type: ignore[arg-type]
            for key, values in (episode.labels or {}).items():
                assert _same(loaded.labels[key], values, first.labels[key])  # type: ignore[index]
