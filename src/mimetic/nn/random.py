"""Draws from one generator, or one generator per row.

A batch of episodes evaluated in lockstep keeps one random stream per episode, so an
episode's samples do not depend on which other episodes share its batch: ``generators`` is a
``torch.Generator`` for the whole batch or a sequence of them, one per row. Draws are made on
the CPU (where generators live) and moved to ``device``, so CPU and GPU policies sample the
same numbers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

Generators = torch.Generator | Sequence[torch.Generator] | None
"""One generator for the batch (or torch's default with None), or one per row."""


def _rows(generators: Generators, rows: int) -> list[torch.Generator] | None:
    if generators is None or isinstance(generators, torch.Generator):
        return None
    listed = list(generators)
    if len(listed) != rows:
        raise ValueError(f"generators: expected one per row ({rows}), got {len(listed)}")
    return listed


def normal(shape: Sequence[int], generators: Generators, device: torch.device | str = "cpu",
           dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Standard normal ``(B, ...)``: row ``i`` from ``generators[i]`` (or all from one)."""
    shape = tuple(int(s) for s in shape)
    rows = _rows(generators, shape[0])
    if rows is None:
        single = generators if isinstance(generators, torch.Generator) else None
        return torch.randn(shape, generator=single, dtype=dtype).to(device)
    return torch.stack([torch.randn(shape[1:], generator=g, dtype=dtype) for g in rows]
                       ).to(device) if rows else torch.empty(shape, dtype=dtype, device=device)


def categorical(probabilities: torch.Tensor, generators: Generators) -> torch.Tensor:
    """One index per row of ``probabilities`` ``(B, K)`` (row ``i`` from ``generators[i]``)."""
    rows = _rows(generators, int(probabilities.shape[0]))
    cpu = probabilities.detach().cpu()
    if rows is None:
        single = generators if isinstance(generators, torch.Generator) else None
        drawn = torch.multinomial(cpu, 1, generator=single)[:, 0]
    else:
        drawn = torch.tensor([int(torch.multinomial(cpu[i:i + 1], 1, generator=g)[0, 0])
                              for i, g in enumerate(rows)], dtype=torch.long)
    return drawn.to(probabilities.device)


def episode_generators(n: int, seeds: Sequence[int | object] | None,
                       shared: torch.Generator) -> list[torch.Generator]:
    """``n`` generators for ``n`` episodes: one per entry of ``seeds`` (an int is used as
    ``manual_seed``; a ``numpy.random.SeedSequence`` through
    :func:`mimetic.core.seeding.torch_seed`), or ``shared`` for every episode when ``seeds`` is
    None (the rows then draw from one stream, in row order)."""
    from mimetic.core.seeding import torch_seed

    if n < 1:
        raise ValueError(f"n: expected >= 1 episodes, got {n}")
    if seeds is None:
        return [shared] * n
    listed = list(seeds)
    if len(listed) != n:
        raise ValueError(f"generators: expected one per episode ({n}), got {len(listed)}")
    out = []
    for seed in listed:
        value = (int(seed) if isinstance(seed, (int, np.integer))
                 else torch_seed(seed))  # type: ignore[arg-type]
        out.append(torch.Generator().manual_seed(value))
    return out
