"""Per-step labels in the store (HYDRA's waypoints w and modes m): round trip, the robomimic
layout, checks, and the windows that carry them to a policy."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore, StoreWindows, check_store
from mimetic.data.windows import SequenceWindows, WindowSpec


def labelled(length: int, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    return Trajectory(
        observations={"proprio": rng.normal(size=(length + 1, 9)),
                      "agentview": rng.integers(0, 255, (length + 1, 8, 8, 3), dtype=np.uint8)},
        actions=rng.uniform(-1, 1, (length, 7)),
        labels={"waypoints": rng.normal(size=(length, 7)),
                "modes": rng.integers(0, 2, length)})


def test_labels_round_trip_beside_the_actions(tmp_path: Path) -> None:
    store = DemonstrationStore.create(tmp_path / "d.hdf5", "robosuite/Lift")
    episodes = [labelled(6, 0), labelled(4, 1)]
    store.append(episodes)
    for original, loaded in zip(episodes, store, strict=True):
        assert loaded.labels is not None and sorted(loaded.labels) == ["modes", "waypoints"]
        for key in ("waypoints", "modes"):
            np.testing.assert_array_equal(loaded.labels[key], original.labels[key])  # type: ignore[index]
    assert store.info()["labels"] == {"modes": {"shape": [], "dtype": "int64"},
                                      "waypoints": {"shape": [7], "dtype": "float64"}}
    assert check_store(store.path) == []
    # robomimic's layout: per-step datasets of a demo group beside "actions" (its
    # SequenceDataset loads them with dataset_keys=("actions", "waypoints", "modes"))
    with h5py.File(store.path, "r") as handle:
        demo = handle["data/demo_1"]
        assert demo["waypoints"].shape == (4, 7) and demo["modes"].shape == (4,)
        assert json.loads(demo.attrs["mimetic_labels"]) == ["modes", "waypoints"]


def test_a_store_refuses_mixed_labels_and_reserved_names(tmp_path: Path) -> None:
    store = DemonstrationStore.create(tmp_path / "d.hdf5", "robosuite/Lift")
    store.append([labelled(3, 0)])
    before = (tmp_path / "d.hdf5").read_bytes()
    plain = labelled(3, 1)
    with pytest.raises(ValueError, match="has labels"):
        store.append([Trajectory(plain.observations, plain.actions)])
    bad = Trajectory(plain.observations, plain.actions,
                     labels={"actions": np.zeros(3), **plain.labels})  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="label name 'actions' clashes"):
        store.append([bad])
    fresh = DemonstrationStore.create(tmp_path / "e.hdf5", "x")
    with pytest.raises(ValueError, match="clashes with the store's own datasets"):
        fresh.append([bad])
    assert (tmp_path / "d.hdf5").read_bytes() == before and len(fresh) == 0
    with pytest.raises(ValueError, match=r"labels\['modes'\]: expected leading length T = 3"):
        Trajectory(plain.observations, plain.actions, labels={"modes": np.zeros(4)})
    with pytest.raises(ValueError, match=r"labels\['waypoints'\]: expected finite"):
        Trajectory(plain.observations, plain.actions, labels={"waypoints": np.full((3, 7),
                                                                                   np.nan)})


def test_check_store_names_a_damaged_label(tmp_path: Path) -> None:
    store = DemonstrationStore.create(tmp_path / "d.hdf5", "robosuite/Lift")
    store.append([labelled(5, 0), labelled(5, 1)])
    with h5py.File(store.path, "r+") as handle:
        del handle["data/demo_1/modes"]
        handle["data/demo_1"].create_dataset("modes", data=np.zeros(3))
        handle["data/demo_0/waypoints"][2, 0] = np.nan
    problems = check_store(store.path)
    assert any("episode 1, key modes: 3 samples, expected num_samples = 5" in p
               for p in problems)
    assert any("episode 0, key waypoints: contains NaN" in p for p in problems)
    with pytest.raises(ValueError, match="episode 0, label 'waypoints': contains NaN"):
        StoreWindows(store.path)


def test_windows_from_memory_and_from_the_store_carry_the_labels(tmp_path: Path) -> None:
    episodes = [labelled(6, 0), labelled(4, 1)]
    store = DemonstrationStore.create(tmp_path / "d.hdf5", "robosuite/Lift")
    store.append(episodes)
    spec = WindowSpec(observation_horizon=2, action_horizon=3)
    memory = SequenceWindows(episodes, spec)
    disk = StoreWindows(store.path, spec)
    indices = np.arange(len(memory))
    a, b = memory.batch(indices), disk.batch(indices)
    for key in ("waypoints", "modes"):
        np.testing.assert_array_equal(a.labels[key], b.labels[key])
    assert a.labels["waypoints"].shape == (10, 3, 7) and a.labels["modes"].shape == (10, 3)
    # window 7 is episode 1, step 1: labels of steps 1, 2, 3 of that episode
    np.testing.assert_allclose(a.labels["waypoints"][7], episodes[1].labels["waypoints"][1:4],  # type: ignore[index]
                               rtol=1e-6)
    torch_batch = a.to_torch()
    assert torch_batch.labels["modes"].dtype.is_floating_point is False
    disk.close()
