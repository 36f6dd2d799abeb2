"""Sequence windows over episodes: the one batch type of every neural policy.

A policy that looks at ``T_o`` past observations and predicts ``T_a`` future actions (HYDRA's
hybrid actions, Diffusion Policy's action chunks) trains on windows cut from every step of
every episode; behaviour cloning is the window ``T_o = T_a = 1``. With ``t`` the current step
of a window::

    observations  o_{t-T_o+1} ... o_t                 (T_o of them; "observation horizon")
    actions                     a_t ... a_{t+T_a-1}   (T_a of them; "action horizon")

    episode:   o_0  o_1  o_2  ...  o_{T-1}  o_T
               a_0  a_1  a_2  ...  a_{T-1}

Windows that reach past either end of an episode are padded by repeating the first
observation and the last action (as Diffusion Policy does), and ``action_mask`` marks the
padded actions so a loss can ignore them.

A :class:`WindowDataset` is anything with ``len`` and ``batch(indices)``:
:class:`SequenceWindows` holds episodes in memory (gathering a batch is one vectorised
index per key), :class:`mimetic.data.store.StoreWindows` reads a demonstration store
episode by episode without loading it whole.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from mimetic.core.types import Trajectory


class WindowBatch(NamedTuple):
    """A batch of ``B`` windows (NumPy arrays, or torch tensors after :meth:`to_torch`).

    Attributes:
        observations: key -> ``(B, T_o, ...)`` (key ``"obs"`` for array observations).
        actions: ``(B, T_a, ...)``.
        action_mask: ``(B, T_a)`` bool, False where the action is padding.
        episodes: ``(B,)`` episode index; steps: ``(B,)`` the current step ``t``.
        labels: name -> ``(B, T_a, ...)``: the per-step labels of the window's actions (HYDRA's
            waypoints and modes; empty when the episodes have none).
    """

    observations: Mapping[str, Any]
    actions: Any
    action_mask: Any
    episodes: Any
    steps: Any
    labels: Mapping[str, Any] = MappingProxyType({})

    @property
    def size(self) -> int:
        """``B``, the number of windows (``len`` is the tuple's, 6)."""
        return int(self.actions.shape[0])

    def to_torch(self, device: Any = "cpu") -> WindowBatch:
        """Tensors on ``device``: floats become float32, integer actions int64, images stay
        uint8 (encoders scale them)."""
        import torch

        def tensor(value: Any) -> Any:
            array = np.asarray(value)
            if array.dtype == np.float32 or array.dtype == np.uint8 or array.dtype == np.bool_:
                out = torch.from_numpy(np.ascontiguousarray(array))
            elif np.issubdtype(array.dtype, np.integer):
                out = torch.from_numpy(array.astype(np.int64, copy=False))
            else:
                out = torch.from_numpy(array.astype(np.float32, copy=False))
            return out.to(device, non_blocking=True) if str(device) != "cpu" else out

        return WindowBatch({k: tensor(v) for k, v in self.observations.items()},
                           tensor(self.actions), tensor(self.action_mask),
                           tensor(self.episodes), tensor(self.steps),
                           {k: tensor(v) for k, v in self.labels.items()})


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


@runtime_checkable
class WindowDataset(Protocol):
    """Windows a trainer can draw batches from."""

    spec: WindowSpec

    def __len__(self) -> int: ...

    def batch(self, indices: np.ndarray) -> WindowBatch:
        """The windows at ``indices`` (into ``range(len(self))``)."""
        ...


def _observation_map(trajectory: Trajectory) -> Mapping[str, np.ndarray]:
    if isinstance(trajectory.observations, Mapping):
        return trajectory.observations
    return {"obs": np.asarray(trajectory.observations)}


def window_indices(lengths: np.ndarray, spec: WindowSpec, episodes: np.ndarray,
                   steps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat positions of each window's observations and actions in episode-concatenated
    arrays, and the action mask (a pure function of the episode lengths).

    Args:
        lengths: ``(E,)`` actions per episode (``T``; episodes hold ``T + 1`` observations).
        episodes, steps: ``(B,)`` each window's episode and current step ``t``.

    Returns:
        ``(B, T_o)`` observation rows (into arrays of ``sum(T + 1)`` rows), ``(B, T_a)``
        action rows (into ``sum(T)`` rows), ``(B, T_a)`` bool mask.
    """
    action_start = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    observation_start = action_start + np.arange(lengths.size)  # T + 1 rows per episode
    history = np.arange(-spec.observation_horizon + 1, 1)
    future = np.arange(spec.action_horizon)
    obs_steps = np.maximum(steps[:, None] + history[None, :], 0)
    act_steps = steps[:, None] + future[None, :]
    length = lengths[episodes][:, None]
    mask = act_steps < length
    act_steps = np.minimum(act_steps, length - 1)
    return (observation_start[episodes][:, None] + obs_steps,
            action_start[episodes][:, None] + act_steps, mask)


def compact(array: np.ndarray) -> np.ndarray:
    """Floating-point arrays as float32 (what the networks read); others unchanged."""
    return array.astype(np.float32) if np.issubdtype(array.dtype, np.floating) else array


class SequenceWindows:
    """All windows of a list of trajectories held in memory, one per (episode, step ``t < T``).

    The episodes are concatenated once per key (floats as float32) and every window's rows
    are computed once, so a batch is one fancy index per key.

    Args:
        trajectories: the episodes (all with the same observation keys and shapes).
        spec: the horizons.
    """

    def __init__(self, trajectories: Sequence[Trajectory], spec: WindowSpec | None = None
                 ) -> None:
        self.trajectories = list(trajectories)
        self.spec = spec or WindowSpec()
        if not self.trajectories:
            raise ValueError("trajectories: expected at least one episode")
        self.lengths = np.array([len(t) for t in self.trajectories], dtype=np.int64)
        if np.any(self.lengths == 0):
            raise ValueError(f"trajectories: episode {int(np.flatnonzero(self.lengths == 0)[0])}"
                             " has no actions")
        keys = sorted(_observation_map(self.trajectories[0]))
        for index, trajectory in enumerate(self.trajectories):
            found = sorted(_observation_map(trajectory))
            if found != keys:
                raise ValueError(f"{trajectory.name(index)}: observation keys {found}, "
                                 f"expected {self.trajectories[0].name(0)}'s {keys}")
        self.observations = {key: compact(np.concatenate([
            np.asarray(_observation_map(t)[key]) for t in self.trajectories])) for key in keys}
        self.actions = compact(np.concatenate([np.asarray(t.actions)
                                               for t in self.trajectories]))
        label_keys = sorted(self.trajectories[0].labels or {})
        for index, trajectory in enumerate(self.trajectories):
            if sorted(trajectory.labels or {}) != label_keys:
                raise ValueError(f"{trajectory.name(index)}: labels "
                                 f"{sorted(trajectory.labels or {})}, expected "
                                 f"{self.trajectories[0].name(0)}'s {label_keys}")
        self.labels = {key: compact(np.concatenate([np.asarray(t.labels[key])  # type: ignore[index]
                                                    for t in self.trajectories]))
                       for key in label_keys}
        self.episode_index = np.repeat(np.arange(self.lengths.size), self.lengths)
        self.step_index = np.concatenate([np.arange(n) for n in self.lengths])
        self._rows = window_indices(self.lengths, self.spec, self.episode_index,
                                    self.step_index)

    def __len__(self) -> int:
        return int(self.episode_index.size)

    def batch(self, indices: np.ndarray) -> WindowBatch:
        """The windows at ``indices`` (into ``range(len(self))``)."""
        indices = np.asarray(indices, dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= len(self)):
            raise IndexError(f"window index out of range [0, {len(self)})")
        obs_rows, act_rows, mask = (rows[indices] for rows in self._rows)
        return WindowBatch(observations={k: v[obs_rows] for k, v in self.observations.items()},
                           actions=self.actions[act_rows], action_mask=mask,
                           episodes=self.episode_index[indices], steps=self.step_index[indices],
                           labels={k: v[act_rows] for k, v in self.labels.items()})

    def sample(self, batch_size: int, rng: np.random.Generator) -> WindowBatch:
        """``batch_size`` windows drawn uniformly with replacement."""
        return self.batch(rng.integers(0, len(self), size=batch_size))

    # ------------------------------------------------------------- what a policy needs
    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        """Per-sample shape of each observation key."""
        return {k: tuple(v.shape[1:]) for k, v in self.observations.items()}

    def observation_dtypes(self) -> dict[str, np.dtype]:
        return {k: v.dtype for k, v in self.observations.items()}

    def action_array(self) -> np.ndarray:
        """Every action, ``(N, ...)``."""
        return self.actions

    def episode_lengths(self) -> np.ndarray:
        return self.lengths

    def vector_arrays(self, skip: Iterable[str] = ()) -> Iterable[dict[str, np.ndarray]]:
        """Per episode, the arrays statistics are computed from (observation keys not in
        ``skip``, and ``"actions"``)."""
        skipped = set(skip)
        for trajectory in self.trajectories:
            source = dict(_observation_map(trajectory))
            yield {**{k: np.asarray(v) for k, v in source.items() if k not in skipped},
                   "actions": np.asarray(trajectory.actions)}
