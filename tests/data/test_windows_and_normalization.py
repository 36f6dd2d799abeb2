"""Sequence windows (observation history, action chunks) and normalisation statistics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mimetic.core.types import Trajectory
from mimetic.data.normalization import NormalizationStats
from mimetic.data.windows import SequenceWindows, WindowSpec


def _episode(length: int, offset: float) -> Trajectory:
    steps = np.arange(length + 1, dtype=np.float64)
    return Trajectory(observations={"pos": steps[:, None] + offset},
                      actions=steps[:length, None] * 10 + offset)


def test_windows_cover_every_step_and_pad_at_both_ends() -> None:
    windows = SequenceWindows([_episode(4, 0.0), _episode(2, 100.0)],
                              WindowSpec(observation_horizon=2, action_horizon=3))
    assert len(windows) == 6
    batch = windows.batch(np.array([0, 3, 5]))
    # first step: the observation history repeats o_0
    np.testing.assert_array_equal(batch.observations["pos"][0, :, 0], [0.0, 0.0])
    np.testing.assert_array_equal(batch.actions[0, :, 0], [0.0, 10.0, 20.0])
    # step 3 of 4: the chunk runs past the end and repeats the last action, masked
    np.testing.assert_array_equal(batch.observations["pos"][1, :, 0], [2.0, 3.0])
    np.testing.assert_array_equal(batch.actions[1, :, 0], [30.0, 30.0, 30.0])
    np.testing.assert_array_equal(batch.action_mask[1], [True, False, False])
    assert batch.episodes.tolist() == [0, 0, 1] and batch.steps.tolist() == [0, 3, 1]


def test_sampling_is_seeded_and_index_errors_are_clear() -> None:
    windows = SequenceWindows([_episode(5, 0.0)], WindowSpec(2, 2))
    a = windows.sample(8, np.random.default_rng(0))
    b = windows.sample(8, np.random.default_rng(0))
    np.testing.assert_array_equal(a.actions, b.actions)
    with pytest.raises(IndexError, match=r"out of range \[0, 5\)"):
        windows.batch(np.array([5]))
    with pytest.raises(ValueError, match="observation_horizon and action_horizon"):
        WindowSpec(0, 1)


def test_statistics_round_trip_and_transform_back(tmp_path: Path) -> None:
    stats = NormalizationStats.from_trajectories([_episode(4, 0.0), _episode(2, 100.0)])
    actions = np.array([[0.0], [110.0]])  # the smallest and largest demonstrated actions
    np.testing.assert_allclose(stats.unstandardize("actions",
                                                   stats.standardize("actions", actions)),
                               actions)
    unit = stats.to_unit_range("actions", actions)
    assert unit.min() >= -1.0 and unit.max() <= 1.0
    np.testing.assert_allclose(stats.from_unit_range("actions", unit), actions)
    loaded = NormalizationStats.load(stats.save(tmp_path / "stats.safetensors"))
    np.testing.assert_allclose(loaded.stats["pos"]["mean"], stats.stats["pos"]["mean"])


def test_missing_statistics_are_an_error_never_identity() -> None:
    stats = NormalizationStats.from_trajectories([_episode(3, 0.0)], skip=["pos"])
    with pytest.raises(KeyError, match="no key 'pos'"):
        stats.standardize("pos", np.zeros(1))
    with pytest.raises(KeyError, match="no normalisation statistics"):
        NormalizationStats.from_tensors({"policy/weight": np.zeros(2)})
