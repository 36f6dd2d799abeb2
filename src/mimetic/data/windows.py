"""Sequence windows over episodes: observation histories and action chunks.

Policies that look at ``T_o`` past observations and predict ``T_a`` future actions (HYDRA's
hybrid actions, Diffusion Policy's action chunks) train on windows cut from every step of
every episode. With ``t`` the current step of a window::

    observations  o_{t-T_o+1} ... o_t                 (T_o of them; "observation horizon")
    actions                     a_t ... a_{t+T_a-1}   (T_a of them; "action horizon")

    episode:   o_0  o_1  o_2  ...  o_{T-1}  o_T
               a_0  a_1  a_2  ...  a_{T-1}

Windows that reach past either end of an episode are padded by repeating the first
observation and the last action (as Diffusion Policy does), and ``action_mask`` marks the
padded actions so a loss can ignore them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mimetic.types import Trajectory


class WindowBatch(NamedTuple):
    """A batch of ``B`` windows.

    Attributes:
        observations: key -> ``(B, T_o, ...)`` (key ``"obs"`` for array observations).
        actions: ``(B, T_a, ...)``.
        action_mask: ``(B, T_a)`` bool, False where the action is padding.
        episodes: ``(B,)`` episode index; steps: ``(B,)`` the current step ``t``.
    """

    observations: dict[str, np.ndarray]
    actions: np.ndarray
    action_mask: np.ndarray
    episodes: np.ndarray
    steps: np.ndarray


@dataclass(frozen=True)
class WindowSpec:
    """Horizons of a windowed dataset."""

    observation_horizon: int = 1
    """T_o, observations per window (current one included)."""
    action_horizon: int = 1
    """T_a, actions per window, starting at the current step."""

    def __post_init__(self) -> None:
        if self.observation_horizon < 1 or self.action_horizon < 1:
            raise ValueError(f"observation_horizon and action_horizon: expected >= 1, got "
                             f"{self.observation_horizon} and {self.action_horizon}")


class SequenceWindows:
    """All windows of a list of trajectories, one per (episode, step ``t < T``).

    Args:
        trajectories: the episodes (held in memory here; the store's reader can stand in).
        spec: the horizons.
    """

    def __init__(self, trajectories: Sequence[Trajectory], spec: WindowSpec | None = None
                 ) -> None:
        self.trajectories = list(trajectories)
        self.spec = spec or WindowSpec()
        lengths = np.array([len(t) for t in self.trajectories], dtype=np.int64)
        if np.any(lengths == 0):
            raise ValueError(f"trajectories: episode {int(np.flatnonzero(lengths == 0)[0])} "
                             "has no actions")
        self.episode_index = np.repeat(np.arange(len(lengths)), lengths)
        self.step_index = np.concatenate([np.arange(n) for n in lengths]) if len(lengths) \
            else np.zeros(0, dtype=np.int64)

    def __len__(self) -> int:
        return int(self.episode_index.size)

    def batch(self, indices: np.ndarray) -> WindowBatch:
        """The windows at ``indices`` (into ``range(len(self))``)."""
        indices = np.asarray(indices, dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= len(self)):
            raise IndexError(f"window index out of range [0, {len(self)})")
        to, ta = self.spec.observation_horizon, self.spec.action_horizon
        observations: dict[str, list[np.ndarray]] = {}
        actions, masks = [], []
        for index in indices:
            trajectory = self.trajectories[int(self.episode_index[index])]
            t = int(self.step_index[index])
            obs_steps = np.clip(np.arange(t - to + 1, t + 1), 0, None)
            act_steps = np.arange(t, t + ta)
            valid = act_steps < len(trajectory)
            act_steps = np.minimum(act_steps, len(trajectory) - 1)
            source = (trajectory.observations if isinstance(trajectory.observations, dict)
                      else {"obs": trajectory.observations})
            for key, values in source.items():
                observations.setdefault(key, []).append(np.asarray(values)[obs_steps])
            actions.append(trajectory.actions[act_steps])
            masks.append(valid)
        return WindowBatch(
            observations={k: np.stack(v) for k, v in observations.items()},
            actions=np.stack(actions) if actions else np.zeros((0, ta)),
            action_mask=np.stack(masks) if masks else np.zeros((0, ta), dtype=bool),
            episodes=self.episode_index[indices], steps=self.step_index[indices])

    def sample(self, batch_size: int, rng: np.random.Generator) -> WindowBatch:
        """``batch_size`` windows drawn uniformly with replacement."""
        return self.batch(rng.integers(0, len(self), size=batch_size))
