"""Windows read from a demonstration store equal the in-memory ones; bad stores are named;
streaming statistics equal those of the whole data."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from mimetic.core.types import Trajectory
from mimetic.data.normalization import NormalizationStats
from mimetic.data.store import DemonstrationStore, StoreWindows
from mimetic.data.windows import SequenceWindows, WindowSpec


def _episodes(count: int = 4, seed: int = 0) -> list[Trajectory]:
    rng = np.random.default_rng(seed)
    out = []
    for index in range(count):
        length = 5 + index
        out.append(Trajectory(observations={
            "proprio": rng.normal(size=(length + 1, 3)),
            "camera": rng.integers(0, 255, (length + 1, 6, 6, 3), dtype=np.uint8)},
            actions=rng.normal(size=(length, 2))))
    return out


@pytest.mark.parametrize("cache_bytes", [0, 10**9])
def test_store_windows_equal_the_in_memory_windows(tmp_path: Path, cache_bytes: int) -> None:
    episodes = _episodes()
    store = DemonstrationStore.create(tmp_path / "d.hdf5", "synthetic")
    store.append(episodes)
    spec = WindowSpec(observation_horizon=2, action_horizon=3)
    from_store = StoreWindows(store.path, spec, cache_bytes=cache_bytes)
    in_memory = SequenceWindows(episodes, spec)
    assert len(from_store) == len(in_memory) == 5 + 6 + 7 + 8
    rng = np.random.default_rng(1)
    for indices in (np.arange(len(in_memory)), rng.integers(0, len(in_memory), 40)):
        for _ in range(2):  # the second pass reads the cache where there is one
            a, b = from_store.batch(indices), in_memory.batch(indices)
            for key in ("proprio", "camera"):
                np.testing.assert_array_equal(a.observations[key], b.observations[key])
            np.testing.assert_array_equal(a.actions, b.actions)
            np.testing.assert_array_equal(a.action_mask, b.action_mask)
            np.testing.assert_array_equal(a.steps, b.steps)
    assert (from_store._cached_bytes > 0) == (cache_bytes > 0)
    only = StoreWindows(store.path, spec, keys=["proprio"])
    assert set(only.batch(np.arange(3)).observations) == {"proprio"}


def test_bad_stores_are_named(tmp_path: Path) -> None:
    episodes = _episodes(2)
    path = tmp_path / "d.hdf5"
    DemonstrationStore.create(path, "synthetic").append(episodes)
    with pytest.raises(KeyError, match=r"\['wrist'\] not in the store"):
        StoreWindows(path, keys=["wrist"])
    with h5py.File(path, "r+") as handle:
        handle["data/demo_1/obs/proprio"][2, 1] = np.nan
    with pytest.raises(ValueError, match=r"episode 1, key obs/proprio: contains NaN"):
        StoreWindows(path)
    floats = tmp_path / "floats.hdf5"
    DemonstrationStore.create(floats, "synthetic")
    with h5py.File(floats, "r+") as handle:  # a store written by another tool
        group = handle["data"].create_group("demo_0")
        group.attrs["num_samples"] = 2
        group.create_dataset("obs/camera", data=np.zeros((2, 4, 4, 3), np.float32))
        group.create_dataset("final_obs/camera", data=np.zeros((1, 4, 4, 3), np.float32))
        group.create_dataset("actions", data=np.zeros((2, 1)))
        handle["data"].attrs["total"] = 1
    with pytest.raises(ValueError, match="camera images must be uint8, got float32"):
        StoreWindows(floats)
    with pytest.raises(ValueError, match="no such file"):
        StoreWindows(tmp_path / "missing.hdf5")


def test_streaming_statistics_equal_those_of_the_whole_data() -> None:
    rng = np.random.default_rng(2)
    chunks = [{"x": rng.normal(3.0, 2.0, size=(n, 2))} for n in (1, 5, 40, 7)]
    whole = np.concatenate([c["x"] for c in chunks])
    stats = NormalizationStats.from_arrays(chunks).stats["x"]
    np.testing.assert_allclose(stats["mean"], whole.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(stats["std"], whole.std(axis=0), rtol=1e-12)
    np.testing.assert_array_equal(stats["min"], whole.min(axis=0))
    np.testing.assert_array_equal(stats["max"], whole.max(axis=0))
