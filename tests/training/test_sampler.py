"""The window sampler: epochs are permutations, ranks split each global batch, no state."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.training.sampler import WindowSampler


def test_every_epoch_visits_each_window_once() -> None:
    sampler = WindowSampler(10, 5, seed=0)
    first = np.concatenate([sampler.indices(0), sampler.indices(1)])
    second = np.concatenate([sampler.indices(2), sampler.indices(3)])
    assert sorted(first) == sorted(second) == list(range(10))
    assert not np.array_equal(first, second)  # a fresh permutation per epoch


def test_ranks_split_the_single_process_batch_exactly() -> None:
    one = WindowSampler(37, 8, seed=3)
    ranks = [WindowSampler(37, 8, seed=3, rank=r, world_size=2) for r in range(2)]
    for step in (0, 1, 4, 9):  # steps 4 and 9 cross epoch boundaries (37 windows)
        merged = np.empty(8, dtype=np.int64)
        merged[0::2], merged[1::2] = ranks[0].indices(step), ranks[1].indices(step)
        np.testing.assert_array_equal(merged, one.indices(step))


def test_the_order_depends_only_on_seed_and_step() -> None:
    a, b = WindowSampler(50, 7, seed=1), WindowSampler(50, 7, seed=1)
    later = [b.indices(s) for s in (30, 3)]  # any order of asking
    np.testing.assert_array_equal(later[0], a.indices(30))
    np.testing.assert_array_equal(later[1], a.indices(3))
    assert not np.array_equal(WindowSampler(50, 7, seed=2).indices(3), a.indices(3))


def test_bad_settings_are_named() -> None:
    with pytest.raises(ValueError, match="batch_size: expected a multiple of the 2"):
        WindowSampler(10, 5, seed=0, rank=0, world_size=2)
    with pytest.raises(ValueError, match="rank"):
        WindowSampler(10, 4, seed=0, rank=2, world_size=2)
    with pytest.raises(ValueError, match="num_windows"):
        WindowSampler(0, 4, seed=0)
