"""Seeds are streams: paths equal chained spawns, environment seeds are distinct."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.core.seeding import derive, env_seed, env_seeds, stream, torch_seed


def _state(sequence: np.random.SeedSequence) -> list[int]:
    return sequence.generate_state(4).tolist()


def test_a_path_is_the_chain_of_spawns() -> None:
    chained = np.random.SeedSequence(7).spawn(3)[2].spawn(5)[4]
    assert _state(stream(7, 2, 4)) == _state(chained)
    parent = np.random.SeedSequence(7)
    stream(parent, 1)
    assert parent.n_children_spawned == 0  # stateless


def test_streams_are_independent_of_their_siblings() -> None:
    assert _state(stream(0, 1)) != _state(stream(0, 2)) != _state(stream(1, 1))
    assert _state(derive(None, 3)) == _state(np.random.SeedSequence(3))
    assert _state(derive(stream(0, 5), 3)) == _state(stream(0, 5, 3))
    assert 0 <= torch_seed(stream(0, 1)) < 2**63


def test_environment_seeds_are_distinct_and_checked_against_other_splits() -> None:
    seeds = env_seeds(stream(0, 1), 200)
    assert len(set(seeds)) == 200 and all(0 <= s < 2**32 for s in seeds)
    assert env_seed(stream(stream(0, 1), 0)) == seeds[0]
    with pytest.raises(RuntimeError, match="collide"):
        env_seeds(stream(0, 1), 5, exclude=seeds[:1])
    with pytest.raises(TypeError, match="seed: expected an int"):
        stream("0")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="non-negative"):
        stream(-1)
