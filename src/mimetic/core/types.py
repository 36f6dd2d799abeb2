"""Core data types shared by every algorithm: trajectories and collections of them.

Notation used across mimetic:

* ``T`` -- number of actions in a trajectory. A trajectory holds ``T + 1`` observations
  ``o_0 .. o_T`` and ``T`` actions ``a_0 .. a_{T-1}``; action ``a_t`` is taken in ``o_t`` and
  leads to ``o_{t+1}``::

      o_0 --a_0--> o_1 --a_1--> ... --a_{T-1}--> o_T

* Observations are either one array of shape ``(T + 1, *obs_shape)`` or a mapping from key to
  such arrays (several cameras, proprioception, ...), every key with the same leading length.
* ``rewards`` (optional) has shape ``(T,)``: ``r_t`` is received for step ``t``.
* ``terminated`` says whether ``o_T`` ended the episode (a terminal state) rather than the
  episode being cut by a time limit.

Everything is frozen and the arrays are made read-only, so a trajectory can be shared between
datasets, policies and plots without defensive copies.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, overload

import numpy as np

from mimetic.core.fileio import atomic_write_bytes

Observations = np.ndarray | Mapping[str, np.ndarray]

TRAJECTORY_FORMAT = "mimetic.trajectories"
TRAJECTORY_FORMAT_VERSION = 1


def stack_observations(observations: Sequence[Any]) -> Any:
    """Observations (arrays, or dicts of arrays with the same keys) -> one stacked array or
    dict of stacked arrays (per-step observations of one episode, or one step of many)."""
    if observations and isinstance(observations[0], Mapping):
        return {key: np.stack([np.asarray(o[key]) for o in observations])
                for key in observations[0]}
    return np.stack([np.asarray(o) for o in observations])


def _frozen_array(value: Any, name: str) -> np.ndarray:
    array = np.array(value, copy=True)
    if array.dtype == object:
        raise TypeError(f"{name}: expected a numeric array, got dtype=object")
    array.setflags(write=False)
    return array


def _check_finite(array: np.ndarray, name: str) -> None:
    if np.issubdtype(array.dtype, np.floating) and not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise ValueError(f"{name}: expected finite values, got {array[tuple(bad)]} at index "
                         f"{tuple(int(i) for i in bad)}")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One episode: T + 1 observations, T actions, optional rewards and infos.

    Args:
        observations: array (T + 1, *obs_shape) or mapping key -> array (T + 1, ...).
        actions: array (T, *action_shape).
        rewards: optional array (T,).
        infos: optional sequence of T dicts (one per step).
        terminated: whether the last observation is a terminal state.
        labels: optional per-step annotations, name -> array (T, ...) aligned with the
            actions (HYDRA's waypoints w and modes m).
        source: where the episode was read from (``FILE: episode i``, set by
            :meth:`mimetic.data.store.DemonstrationStore.episode`), named by the errors
            about it; not part of its data.
    """

    observations: Observations
    actions: np.ndarray
    rewards: np.ndarray | None = None
    infos: tuple[dict[str, Any], ...] | None = None
    terminated: bool = False
    labels: Mapping[str, np.ndarray] | None = None
    source: str | None = None

    def name(self, index: int) -> str:
        """How errors name the episode: its :attr:`source`, else ``trajectories[index]``."""
        return self.source or f"trajectories[{index}]"

    def __post_init__(self) -> None:
        actions = _frozen_array(self.actions, "actions")
        if actions.ndim == 0:
            raise ValueError("actions: expected an array of shape (T, ...), got a scalar")
        _check_finite(actions, "actions")
        length = actions.shape[0]
        object.__setattr__(self, "actions", actions)

        if isinstance(self.observations, Mapping):
            if not self.observations:
                raise ValueError("observations: expected at least one key, got an empty mapping")
            obs: dict[str, np.ndarray] = {}
            for key, value in self.observations.items():
                array = _frozen_array(value, f"observations[{key!r}]")
                if array.ndim == 0 or array.shape[0] != length + 1:
                    raise ValueError(
                        f"observations[{key!r}]: expected leading length T + 1 = {length + 1} "
                        f"(T = {length} actions), got shape {array.shape}")
                _check_finite(array, f"observations[{key!r}]")
                obs[key] = array
            object.__setattr__(self, "observations", obs)
        else:
            array = _frozen_array(self.observations, "observations")
            if array.ndim == 0 or array.shape[0] != length + 1:
                raise ValueError(
                    f"observations: expected leading length T + 1 = {length + 1} "
                    f"(T = {length} actions), got shape {array.shape}")
            _check_finite(array, "observations")
            object.__setattr__(self, "observations", array)

        if self.rewards is not None:
            rewards = _frozen_array(self.rewards, "rewards")
            if rewards.shape != (length,):
                raise ValueError(f"rewards: expected shape ({length},), got {rewards.shape}")
            _check_finite(rewards, "rewards")
            object.__setattr__(self, "rewards", rewards)
        if self.infos is not None:
            infos = tuple(self.infos)
            if len(infos) != length:
                raise ValueError(f"infos: expected {length} entries, got {len(infos)}")
            object.__setattr__(self, "infos", infos)
        object.__setattr__(self, "terminated", bool(self.terminated))
        if self.labels is not None:
            labels: dict[str, np.ndarray] = {}
            for key, value in self.labels.items():
                array = _frozen_array(value, f"labels[{key!r}]")
                if array.ndim == 0 or array.shape[0] != length:
                    raise ValueError(f"labels[{key!r}]: expected leading length T = {length} "
                                     f"(one per action), got shape {array.shape}")
                _check_finite(array, f"labels[{key!r}]")
                labels[key] = array
            object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        """Number of actions ``T``."""
        return int(self.actions.shape[0])

    def observation(self, step: int) -> Any:
        """The observation at ``step`` (``0 .. T``): an array, or a dict of arrays."""
        if isinstance(self.observations, Mapping):
            return {key: value[step] for key, value in self.observations.items()}
        return self.observations[step]

    @property
    def observation_keys(self) -> tuple[str, ...] | None:
        """Keys of dict observations, or ``None`` for array observations."""
        if isinstance(self.observations, Mapping):
            return tuple(self.observations)
        return None

    def select(self, keys: Sequence[str]) -> Trajectory:
        """The same episode observing only ``keys`` of its dict observations (e.g. the
        cameras and proprioception of a rollout that also recorded the true state)."""
        if not isinstance(self.observations, Mapping):
            raise TypeError("select: the trajectory has array observations, not a dict")
        missing = [key for key in keys if key not in self.observations]
        if missing or not keys:
            raise KeyError(f"select: key {missing[0] if missing else None!r} not among the "
                           f"observation keys {list(self.observations)}")
        return Trajectory(observations={key: self.observations[key] for key in keys},
                          actions=self.actions, rewards=self.rewards, infos=self.infos,
                          terminated=self.terminated, labels=self.labels, source=self.source)


@dataclass(frozen=True, eq=False)
class TrajectorySet(Sequence[Trajectory]):
    """An immutable, ordered collection of trajectories (demonstrations, rollouts).

    All trajectories must agree on the observation structure (array vs. the same dict keys)
    and on the trailing action shape.
    """

    trajectories: tuple[Trajectory, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        trajectories = tuple(self.trajectories)
        for index, trajectory in enumerate(trajectories):
            if not isinstance(trajectory, Trajectory):
                raise TypeError(f"trajectories[{index}]: expected a Trajectory, "
                                f"got {type(trajectory).__name__}")
        if trajectories:
            first = trajectories[0]
            for index, trajectory in enumerate(trajectories[1:], start=1):
                if trajectory.observation_keys != first.observation_keys:
                    raise ValueError(
                        f"{trajectory.name(index)}: observation keys "
                        f"{trajectory.observation_keys} differ from {first.name(0)}'s "
                        f"{first.observation_keys}")
                if trajectory.actions.shape[1:] != first.actions.shape[1:]:
                    raise ValueError(
                        f"{trajectory.name(index)}: action shape "
                        f"{trajectory.actions.shape[1:]} differs from {first.name(0)}'s "
                        f"{first.actions.shape[1:]}")
        object.__setattr__(self, "trajectories", trajectories)

    def __len__(self) -> int:
        return len(self.trajectories)

    @overload
    def __getitem__(self, index: int) -> Trajectory: ...

    @overload
    def __getitem__(self, index: slice) -> TrajectorySet: ...

    def __getitem__(self, index: int | slice) -> Trajectory | TrajectorySet:
        if isinstance(index, slice):
            return TrajectorySet(self.trajectories[index])
        return self.trajectories[index]

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self.trajectories)

    @property
    def num_transitions(self) -> int:
        """Total number of actions over all trajectories."""
        return sum(len(t) for t in self.trajectories)

    def __add__(self, other: TrajectorySet) -> TrajectorySet:
        return TrajectorySet(self.trajectories + other.trajectories)

    # ----------------------------------------------------------------- storage (npz, versioned)
    def save(self, path: str | os.PathLike[str],
             metadata: Mapping[str, Any] | None = None) -> Path:
        """Write to a versioned ``.npz`` file atomically (temporary file, then rename).

        Infos are not stored; labels are (every episode must have the same label names).
        Dict observations are stored key by key. ``metadata`` (JSON types) records where
        the demonstrations came from, e.g. ``{"world": {...}}``; :meth:`read_metadata`
        returns it.
        """
        path = Path(path)
        if not self.trajectories:
            raise ValueError("cannot save an empty TrajectorySet")
        try:
            recorded = json.loads(json.dumps(dict(metadata or {})))
        except (TypeError, ValueError) as error:
            raise ValueError(f"metadata: expected JSON types (dicts, lists, str, numbers), "
                             f"{error}") from error
        arrays: dict[str, np.ndarray] = {}
        keys = self.trajectories[0].observation_keys
        if keys is None:
            arrays["observations"] = np.concatenate(
                [np.asarray(t.observations) for t in self.trajectories])
        else:
            for key in keys:
                arrays[f"observations/{key}"] = np.concatenate(
                    [t.observations[key] for t in self.trajectories])
        arrays["actions"] = np.concatenate([t.actions for t in self.trajectories])
        arrays["lengths"] = np.array([len(t) for t in self.trajectories], dtype=np.int64)
        arrays["terminated"] = np.array([t.terminated for t in self.trajectories], dtype=bool)
        has_rewards = [t.rewards is not None for t in self.trajectories]
        if all(has_rewards):
            arrays["rewards"] = np.concatenate([t.rewards for t in self.trajectories])
        label_keys = sorted(self.trajectories[0].labels or {})
        for index, trajectory in enumerate(self.trajectories):
            if sorted(trajectory.labels or {}) != label_keys:
                first = self.trajectories[0]
                raise ValueError(f"{trajectory.name(index)}: labels "
                                 f"{sorted(trajectory.labels or {})} differ from "
                                 f"{first.name(0)}'s {label_keys}; every episode of a saved "
                                 "set needs the same labels")
        for key in label_keys:
            arrays[f"labels/{key}"] = np.concatenate(
                [t.labels[key] for t in self.trajectories])  # type: ignore[index]
        header = {"format": TRAJECTORY_FORMAT, "version": TRAJECTORY_FORMAT_VERSION,
                  "observation_keys": list(keys) if keys is not None else None,
                  "label_keys": label_keys, "metadata": recorded}
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
        atomic_write_bytes(path, buffer.getvalue())
        return path

    @staticmethod
    def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
        """The ``metadata`` a file was saved with (``{}`` for files saved without it)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                header = json.loads(data["header"].tobytes().decode())
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as error:
            raise ValueError(f"{path}: not a readable mimetic trajectory file ({error})") from error
        metadata = header.get("metadata", {})
        if not isinstance(metadata, dict):
            raise ValueError(f"{path}: header metadata is {type(metadata).__name__}, expected "
                             "an object")
        return metadata

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> TrajectorySet:
        """Read a file written by :meth:`save`, checking its format, version and lengths."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                contents = {key: data[key] for key in data.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as error:
            raise ValueError(f"{path}: not a readable mimetic trajectory file ({error})") from error
        if "header" not in contents:
            raise ValueError(f"{path}: missing key 'header'; expected a file written by "
                             "TrajectorySet.save")
        header = json.loads(contents["header"].tobytes().decode())
        if header.get("format") != TRAJECTORY_FORMAT:
            raise ValueError(f"{path}: expected format {TRAJECTORY_FORMAT!r}, "
                             f"got {header.get('format')!r}")
        if header.get("version") != TRAJECTORY_FORMAT_VERSION:
            raise ValueError(f"{path}: expected format version {TRAJECTORY_FORMAT_VERSION}, "
                             f"got {header.get('version')!r}")
        for key in ("actions", "lengths", "terminated"):
            if key not in contents:
                raise ValueError(f"{path}: missing key {key!r}")
        lengths = contents["lengths"]
        keys = header.get("observation_keys")
        obs_arrays: dict[str | None, np.ndarray | None] = (
            {None: contents.get("observations")} if keys is None
            else {k: contents.get(f"observations/{k}") for k in keys})
        for obs_key, array in obs_arrays.items():
            name = "observations" if obs_key is None else f"observations/{obs_key}"
            if array is None:
                raise ValueError(f"{path}: missing key {name!r}")
            if array.shape[0] != int(lengths.sum() + len(lengths)):
                raise ValueError(f"{path}: key {name!r} has {array.shape[0]} rows, expected "
                                 f"sum(lengths + 1) = {int(lengths.sum() + len(lengths))}")
        if contents["actions"].shape[0] != int(lengths.sum()):
            raise ValueError(f"{path}: key 'actions' has {contents['actions'].shape[0]} rows, "
                             f"expected sum(lengths) = {int(lengths.sum())}")
        rewards = contents.get("rewards")
        labels = {key: contents.get(f"labels/{key}") for key in header.get("label_keys", [])}
        for key, array in labels.items():
            if array is None or array.shape[0] != int(lengths.sum()):
                raise ValueError(f"{path}: key 'labels/{key}' is missing or does not have "
                                 f"sum(lengths) = {int(lengths.sum())} rows")
        trajectories = []
        a0 = o0 = 0
        for index, length in enumerate(lengths.tolist()):
            if keys is None:
                obs: Observations = obs_arrays[None][o0:o0 + length + 1]  # type: ignore[index]
            else:
                obs = {k: v[o0:o0 + length + 1] for k, v in obs_arrays.items()  # type: ignore[index]
                       if k is not None}
            try:
                trajectories.append(Trajectory(
                    observations=obs, actions=contents["actions"][a0:a0 + length],
                    rewards=None if rewards is None else rewards[a0:a0 + length],
                    terminated=bool(contents["terminated"][index]),
                    labels={k: v[a0:a0 + length] for k, v in labels.items()  # type: ignore[index]
                            } or None))
            except ValueError as error:
                raise ValueError(f"{path}: trajectory {index}: {error}") from error
            a0 += length
            o0 += length + 1
        return cls(tuple(trajectories))
