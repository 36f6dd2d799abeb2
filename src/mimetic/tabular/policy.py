"""A tabular policy: a thin shell around an action-probability array.

``probabilities`` is ``(S, A)`` (stationary) or ``(T, S, A)`` (time-indexed, as planners return
for finite horizons). The step counter that picks ``t`` lives inside the policy and restarts on
:meth:`TabularPolicy.reset`.
"""

from __future__ import annotations

import numpy as np

from mimetic.tabular.planning import check_probability_rows


class TabularPolicy:
    """Sample actions from ``pi_t(a | s)``.

    Args:
        probabilities: ``(S, A)`` or ``(T, S, A)``; rows must sum to 1.
        seed: seed of the policy's own generator (actions are sampled, not argmaxed).
    """

    def __init__(self, probabilities: np.ndarray, seed: int | None = None) -> None:
        probabilities = np.array(probabilities, dtype=np.float64)
        if probabilities.ndim not in (2, 3):
            raise ValueError(f"probabilities: expected shape (S, A) or (T, S, A), "
                             f"got {probabilities.shape}")
        check_probability_rows(probabilities, "probabilities")
        probabilities.setflags(write=False)
        self.probabilities = probabilities
        self._rng = np.random.default_rng(seed)
        self._t = 0

    @property
    def time_indexed(self) -> bool:
        return self.probabilities.ndim == 3

    def action_probabilities(self, state: int, t: int | None = None) -> np.ndarray:
        """``(A,)`` probabilities at state ``state`` and step ``t`` (default: current step)."""
        if self.time_indexed:
            step = self._t if t is None else t
            step = min(step, self.probabilities.shape[0] - 1)
            return self.probabilities[step, state]
        return self.probabilities[state]

    def act(self, observation: int) -> int:
        state = int(observation)
        if not 0 <= state < self.probabilities.shape[-2]:
            raise ValueError(f"observation: state {state} out of range "
                             f"[0, {self.probabilities.shape[-2]})")
        probs = self.action_probabilities(state)
        self._t += 1
        return int(self._rng.choice(probs.size, p=probs))

    def reset(self, *, seed: int | None = None) -> None:
        self._t = 0
        if seed is not None:
            self._rng = np.random.default_rng(seed)
