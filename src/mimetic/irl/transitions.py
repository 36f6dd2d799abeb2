"""Demonstrations as flat transitions ``(s, a, s', terminated)`` with their episodes'
boundaries: what the continuous inverse-RL methods (:mod:`mimetic.irl.continuous`) read."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mimetic.core.types import Trajectory


@dataclass(frozen=True)
class Transitions:
    """Flat transitions (s, a, s', terminated) and their episodes' boundaries."""

    observations: np.ndarray
    actions: np.ndarray
    next_observations: np.ndarray
    terminated: np.ndarray
    episode_starts: np.ndarray
    """Index of each episode's first transition (ascending; episodes are contiguous)."""

    def __len__(self) -> int:
        return len(self.actions)

    def episodes(self) -> list[slice]:
        ends = [*self.episode_starts[1:].tolist(), len(self)]
        return [slice(int(a), int(b)) for a, b in zip(self.episode_starts, ends, strict=True)]


def transitions_of(trajectories: Sequence[Trajectory]) -> Transitions:
    """Demonstrations (vector observations, continuous actions) as :class:`Transitions`.

    Raises:
        ValueError: no trajectories, an empty one, dict observations or non-finite values,
            naming the trajectory.
    """
    if not trajectories:
        raise ValueError("demonstrations: expected at least one trajectory")
    obs, acts, nxt, term, starts = [], [], [], [], []
    count = 0
    for index, trajectory in enumerate(trajectories):
        observations = trajectory.observations
        if isinstance(observations, dict) or not isinstance(observations, np.ndarray):
            raise ValueError(f"demonstrations[{index}]: expected vector observations (an "
                             "array (T + 1, d)); inverse RL here takes state observations")
        length = len(trajectory)
        if length == 0:
            raise ValueError(f"demonstrations[{index}]: an empty trajectory")
        actions = np.asarray(trajectory.actions, np.float32).reshape(length, -1)
        states = np.asarray(observations, np.float32).reshape(length + 1, -1)
        if not (np.all(np.isfinite(actions)) and np.all(np.isfinite(states))):
            raise ValueError(f"demonstrations[{index}]: non-finite observations or actions")
        starts.append(count)
        count += length
        obs.append(states[:-1])
        nxt.append(states[1:])
        acts.append(actions)
        done = np.zeros(length, bool)
        done[-1] = bool(trajectory.terminated)
        term.append(done)
    shapes = {o.shape[1] for o in obs}, {a.shape[1] for a in acts}
    if len(shapes[0]) != 1 or len(shapes[1]) != 1:
        raise ValueError(f"demonstrations: observation / action sizes differ between "
                         f"trajectories ({sorted(shapes[0])} / {sorted(shapes[1])})")
    return Transitions(np.concatenate(obs), np.concatenate(acts), np.concatenate(nxt),
                       np.concatenate(term), np.array(starts))
