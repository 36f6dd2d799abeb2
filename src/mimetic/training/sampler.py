"""The order in which a trainer visits windows: epochs of seeded permutations, sharded over
ranks.

The windows are visited as one endless stream, the concatenation of a fresh permutation of
``range(N)`` per epoch (epoch ``e``'s permutation comes from ``stream(seed, e)``). Global step
``k`` takes stream positions ``[kB, (k+1)B)``; rank ``r`` of ``W`` takes the positions
``kB + r, kB + r + W, ...`` of those, ``B / W`` of them::

    stream      p_0[0] p_0[1] p_0[2] p_0[3] | p_0[4] ... p_0[N-1] p_1[0] ...
    step 0      r0     r1     r0     r1       (B = 4, W = 2)

so the union of the ranks' batches at step ``k`` is exactly the single-process batch, and each
rank reads its own shard of every epoch (``DistributedSampler``'s strided split). The sampler
has no state besides the step: resuming at step ``k`` gives the batches an uninterrupted run
would have drawn.
"""

from __future__ import annotations

import numpy as np

from mimetic.core.seeding import SeedLike, numpy_generator, seed_sequence, stream


class WindowSampler:
    """Window indices for each global step and rank.

    Args:
        num_windows: ``N``, windows in the dataset.
        batch_size: ``B``, windows per global step over all ranks (divisible by ``W``).
        seed: root of the per-epoch permutations.
        rank, world_size: this process and how many train together.
    """

    def __init__(self, num_windows: int, batch_size: int, seed: SeedLike, rank: int = 0,
                 world_size: int = 1) -> None:
        if num_windows < 1:
            raise ValueError(f"num_windows: expected >= 1, got {num_windows}")
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"rank: expected 0 <= rank < world_size = {world_size}, got {rank}")
        if batch_size < 1 or batch_size % world_size:
            raise ValueError(f"batch_size: expected a multiple of the {world_size} processes, "
                             f"got {batch_size}")
        self.num_windows, self.batch_size = int(num_windows), int(batch_size)
        self.rank, self.world_size = rank, world_size
        self._root = seed_sequence(seed)
        self._permutations: dict[int, np.ndarray] = {}

    def permutation(self, epoch: int) -> np.ndarray:
        """The visiting order of epoch ``epoch``."""
        if epoch not in self._permutations:
            if len(self._permutations) > 2:  # steps only move forward: keep a few epochs
                self._permutations.pop(min(self._permutations))
            self._permutations[epoch] = numpy_generator(stream(self._root, epoch)).permutation(
                self.num_windows)
        return self._permutations[epoch]

    def indices(self, step: int) -> np.ndarray:
        """This rank's ``B / W`` window indices at global step ``step``."""
        first = step * self.batch_size + self.rank
        last = (step + 1) * self.batch_size - self.world_size + self.rank
        epoch = first // self.num_windows
        if epoch == last // self.num_windows:  # the usual case: inside one epoch, a slice
            start = first - epoch * self.num_windows
            return self.permutation(epoch)[start:start + last - first + 1:self.world_size].copy()
        positions = np.arange(first, last + 1, self.world_size, dtype=np.int64)
        epochs, offsets = np.divmod(positions, self.num_windows)
        out = np.empty(positions.size, dtype=np.int64)
        for epoch in np.unique(epochs):
            where = epochs == epoch
            out[where] = self.permutation(int(epoch))[offsets[where]]
        return out

    def epoch(self, step: int) -> float:
        """Passes over the data completed before ``step`` (fractional)."""
        return step * self.batch_size / self.num_windows
