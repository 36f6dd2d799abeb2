"""Seeds as streams: every random quantity of a run descends from one seed by
:meth:`numpy.random.SeedSequence.spawn`, never by arithmetic on integers.

A run's seed ``s`` is the root ``SeedSequence(s)``; a consumer takes the child at a fixed
position of a fixed path (``stream(s, ROUNDS, i, EPISODES, k)``), so adding a consumer never
shifts the seeds of another, and two streams never share a seed the way ``s + 1000 * i`` and
``s' + 1000 * i'`` can. ``stream(s, i, j)`` is exactly ``SeedSequence(s).spawn(i + 1)[i]
.spawn(j + 1)[j]``, computed without spawning the siblings (tested).

Gymnasium's ``env.reset(seed=...)`` takes an integer: :func:`env_seed` draws one 32-bit value
from a stream, and :func:`env_seeds` draws many, checked to be distinct.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SeedLike = int | np.random.SeedSequence


def seed_sequence(seed: SeedLike) -> np.random.SeedSequence:
    """The root sequence of ``seed`` (a SeedSequence is returned as it is)."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed: expected an int or a numpy SeedSequence, got {seed!r}")
    if seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed}")
    return np.random.SeedSequence(int(seed))


def stream(seed: SeedLike, *path: int) -> np.random.SeedSequence:
    """The descendant of ``seed`` at ``path``: child ``path[0]``, its child ``path[1]``, ...

    Identical to chaining ``spawn`` (``SeedSequence.spawn(n)[i]`` has spawn key ``(i,)``), but
    stateless: the parent's spawn counter is not advanced.
    """
    root = seed_sequence(seed)
    for index in path:
        if index < 0:
            raise ValueError(f"path: expected non-negative child indices, got {path}")
    return np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, *map(int, path)),
                                  pool_size=root.pool_size)


def env_seed(sequence: np.random.SeedSequence) -> int:
    """One 32-bit integer for ``env.reset(seed=...)`` from ``sequence``."""
    return int(sequence.generate_state(1, np.uint32)[0])


def env_seeds(sequence: np.random.SeedSequence, count: int,
              exclude: Sequence[int] = ()) -> list[int]:
    """``count`` distinct environment seeds from the children of ``sequence``.

    Args:
        exclude: seeds another split already uses (e.g. the test seeds when drawing
            validation seeds); a collision raises, so validation and test never overlap.
    """
    seeds = [env_seed(stream(sequence, k)) for k in range(count)]
    clash = set(seeds) & set(exclude)
    if len(set(seeds)) != len(seeds) or clash:
        raise RuntimeError(f"environment seeds collide ({sorted(clash)[:3]}); choose another "
                           "seed")
    return seeds


def numpy_generator(sequence: SeedLike) -> np.random.Generator:
    """A NumPy generator on ``sequence`` (PCG64)."""
    return np.random.default_rng(seed_sequence(sequence))


def torch_seed(sequence: SeedLike) -> int:
    """A 63-bit seed for ``torch.Generator.manual_seed`` from ``sequence``."""
    words = seed_sequence(sequence).generate_state(2, np.uint32)
    return int((int(words[0]) << 31) ^ int(words[1]))


def derive(outer: SeedLike | None, seed: int) -> np.random.SeedSequence:
    """The root of a component with its own ``seed`` field inside an outer loop: the
    outer stream's child ``seed`` (or ``SeedSequence(seed)`` when there is no outer loop), so
    the component's seed takes effect in both cases."""
    return seed_sequence(seed) if outer is None else stream(outer, seed)
