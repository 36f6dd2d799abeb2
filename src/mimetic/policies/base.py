"""The small policy interface every mimetic policy implements, and what a neural policy is
built from.

``act(obs) -> action`` chooses an action for one observation, ``reset()`` starts a new episode
(clearing step counters, observation histories or action-chunk queues, which live inside the
policy).

The batch interface (:class:`BatchPolicy`) runs ``n`` episodes in lockstep with one network
call per step: ``reset(n, generators)`` starts ``n`` episodes, episode ``i`` drawing its
samples from its own stream ``generators[i]`` (an int or a ``SeedSequence``), and
``act_batch(observations, episodes)`` acts for the rows of a stacked observation (key ->
``(B, ...)``), row ``j`` belonging to episode ``episodes[j]``; episodes that ended are simply
left out of later calls. Because each episode owns its stream and its state, its actions do
not depend on which other episodes share the batch (up to the floating-point rounding of
batched matrix products). ``act(obs)`` is ``act_batch`` of a batch of one.

Trainable policies add ``loss(batch) -> (loss, metrics)`` on a
:class:`~mimetic.data.windows.WindowBatch` of tensors. Optimisation, distributed training and
logging stay outside the policy, in :mod:`mimetic.training`.

A neural policy class has a registered ``name`` (:data:`mimetic.policies.table.POLICIES`), a
``config_type`` (its model settings), a ``window`` (the observation and action horizons it
trains on), and is constructed as ``cls(config, spec, stats)`` from a :class:`PolicySpec` and
the normalisation statistics of its training data, so
:func:`mimetic.policies.checkpoint.load_policy` can rebuild any of them from a checkpoint.
:class:`BuiltFromData` builds one for a dataset.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from mimetic.data.normalization import NormalizationStats
from mimetic.data.windows import SequenceWindows, WindowDataset, WindowSpec


@runtime_checkable
class Policy(Protocol):
    """Anything that acts in an environment, one observation at a time."""

    def act(self, observation: Any) -> Any:
        """Return the action for ``observation`` at the current step of the episode."""
        ...

    def reset(self, *, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` re-seeds the policy's own random generator."""
        ...


EpisodeSeed = int | np.random.SeedSequence
"""An episode's random stream for a policy: an int (``torch.Generator.manual_seed``) or a
``SeedSequence``."""


@runtime_checkable
class BatchPolicy(Protocol):
    """A policy that acts for many episodes at once (see the module docstring)."""

    def reset(self, n: int = 1, generators: Sequence[EpisodeSeed] | None = None) -> None:
        """Start ``n`` episodes; episode ``i`` samples from ``generators[i]``."""
        ...

    def act_batch(self, observations: Any, episodes: Sequence[int] | None = None
                  ) -> np.ndarray:
        """``(B, *action_shape)`` actions for the rows of ``observations`` (key -> ``(B,
        ...)`` or one ``(B, D)`` array), row ``j`` of episode ``episodes[j]`` (default: all
        ``n`` episodes in order)."""
        ...


def batch_of_one(observation: Any) -> Any:
    """One observation (array, or dict of arrays) as a batch of one."""
    if isinstance(observation, Mapping):
        return {key: np.asarray(value)[None] for key, value in observation.items()}
    return np.asarray(observation)[None]


def episode_rows(episodes: Sequence[int] | None, batch: int, count: int) -> np.ndarray:
    """The episode index of each of ``batch`` rows: ``episodes`` checked (distinct, in
    ``0 .. count - 1``, one per row), or all ``count`` episodes in order when None."""
    if episodes is None:
        if batch != count:
            raise ValueError(f"observations: {batch} rows for {count} episodes; pass "
                             "episodes= (the episode of each row) or reset(n) first")
        return np.arange(count)
    rows = np.asarray(episodes, dtype=np.int64).reshape(-1)
    if rows.size != batch:
        raise ValueError(f"episodes: expected one per row ({batch}), got {rows.size}")
    if rows.size and (rows.min() < 0 or rows.max() >= count):
        raise ValueError(f"episodes: expected indices in 0 .. {count - 1} (reset(n={count})), "
                         f"got {rows.tolist()}")
    if len(set(rows.tolist())) != rows.size:
        raise ValueError(f"episodes: expected distinct episodes, got {rows.tolist()}")
    return rows


@runtime_checkable
class TrainablePolicy(Policy, Protocol):
    """A policy learned by gradient descent on a loss."""

    def loss(self, batch: Any, generator: Any = None) -> tuple[Any, dict[str, float]]:
        """Return ``(loss, metrics)`` for a batch of training data; any noise the loss needs
        is drawn from ``generator`` (the trainer's ``torch.Generator``)."""
        ...


@dataclass(frozen=True)
class PolicySpec:
    """The data a policy is built for: observation keys with per-sample shapes and dtypes,
    the action's shape and kind, and the longest episode (T, for time inputs)."""

    observation_shapes: dict[str, tuple[int, ...]]
    """Key -> per-sample shape: (D,) vectors, (H, W, C) uint8 images."""
    action_shape: tuple[int, ...]
    """Per-sample action shape (() for discrete actions)."""
    action_kind: Literal["continuous", "discrete"] = "continuous"
    """Real-valued actions, or integer action ids."""
    num_actions: int = 0
    """Number of discrete actions (0 for continuous ones)."""
    horizon: int = 1
    """Steps of the longest training episode."""

    def __post_init__(self) -> None:
        if not self.observation_shapes:
            raise ValueError("observation_shapes: expected at least one observation key")
        for key, shape in self.observation_shapes.items():
            if len(shape) not in (1, 3):
                raise ValueError(f"observation_shapes[{key!r}]: expected a vector (D,) or an "
                                 f"image (H, W, C), got {tuple(shape)}")
        if self.action_kind == "discrete" and self.num_actions < 2:
            raise ValueError(f"num_actions: expected >= 2 for discrete actions, got "
                             f"{self.num_actions}")

    def image_keys(self) -> list[str]:
        return sorted(k for k, s in self.observation_shapes.items() if len(s) == 3)

    def check_observation(self, observation: Mapping[str, Any]) -> dict[str, np.ndarray]:
        """One unbatched observation as arrays, checked against the spec: every key present,
        per-sample shapes, uint8 images, finite vectors (errors name the key and the fix)."""
        return {key: self._checked(key, observation, shape, batched=False)
                for key, shape in self.observation_shapes.items()}

    def check_batch(self, observations: Mapping[str, Any]) -> tuple[dict[str, np.ndarray], int]:
        """A batch of observations (key -> ``(B, ...)``) checked like
        :meth:`check_observation`, and ``B``; errors name the key (and the row for NaN)."""
        checked = {key: self._checked(key, observations, shape, batched=True)
                   for key, shape in self.observation_shapes.items()}
        rows = {key: len(value) for key, value in checked.items()}
        if len(set(rows.values())) > 1:
            raise ValueError(f"observation: keys have different numbers of rows {rows}")
        return checked, next(iter(rows.values()), 0)

    def _checked(self, key: str, observations: Mapping[str, Any], shape: tuple[int, ...],
                 batched: bool) -> np.ndarray:
        if key not in observations:
            raise KeyError(f"observation: missing key {key!r}; the policy was trained on "
                           f"{sorted(self.observation_shapes)}")
        value = np.asarray(observations[key])
        sample = value.shape[1:] if batched else value.shape
        if sample != shape or (batched and value.ndim != len(shape) + 1):
            where = f" in a batch (B, *{shape})" if batched else ""
            raise ValueError(f"observation[{key!r}]: expected per-sample shape {shape}{where}, "
                             f"got {value.shape}")
        if len(shape) == 3:
            if value.dtype != np.uint8:
                raise ValueError(f"observation[{key!r}]: expected a uint8 image (0-255), got "
                                 f"{value.dtype}; convert with (image * 255).astype(np.uint8)")
        elif not np.all(np.isfinite(value)):
            row = ""
            if batched:
                bad = ~np.isfinite(value.reshape(len(value), -1)).all(axis=1)
                row = f" row {int(np.flatnonzero(bad)[0])}"
            raise ValueError(f"observation[{key!r}]:{row} contains NaN or infinite values")
        return value

    def to_json(self) -> dict[str, Any]:
        return {"observation_shapes": {k: list(v) for k, v in self.observation_shapes.items()},
                "action_shape": list(self.action_shape), "action_kind": self.action_kind,
                "num_actions": self.num_actions, "horizon": self.horizon}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PolicySpec:
        return cls(observation_shapes={k: tuple(v) for k, v in
                                       data["observation_shapes"].items()},
                   action_shape=tuple(data["action_shape"]),
                   action_kind=data.get("action_kind", "continuous"),
                   num_actions=int(data.get("num_actions", 0)), horizon=int(data["horizon"]))


def observation_dtypes(data: Any) -> dict[str, Any] | None:
    """``data.observation_dtypes()`` where the dataset has it (None otherwise)."""
    method = getattr(data, "observation_dtypes", None)
    return dict(method()) if callable(method) else None


def spec_from_data(observation_shapes: dict[str, tuple[int, ...]], actions: np.ndarray,
                   lengths: np.ndarray, discrete: bool,
                   observation_dtypes: Mapping[str, Any] | None = None) -> PolicySpec:
    """The spec of a dataset: ``actions`` is every action ``(N, ...)``; with ``discrete``
    they must be non-negative integers, and ``num_actions`` is ``max + 1``. Observations
    with three dimensions per sample are camera images to the encoders, which scale them
    from 0-255: with ``observation_dtypes`` they must be uint8."""
    for key, dtype in (observation_dtypes or {}).items():
        if len(observation_shapes.get(key, ())) == 3 and np.dtype(dtype) != np.uint8:
            raise ValueError(
                f"observations[{key!r}]: per-sample shape {observation_shapes[key]} is a "
                f"camera image to the policies and must be uint8 (0-255), got {dtype}; "
                "convert with (image * 255).round().astype(np.uint8) for images in [0, 1]")
    if discrete:
        if not np.issubdtype(actions.dtype, np.integer) and not np.all(
                np.equal(np.mod(actions, 1), 0)):
            raise ValueError(f"actions: a discrete (categorical) policy needs integer action "
                             f"ids, got dtype {actions.dtype} with fractional values")
        if actions.size and actions.min() < 0:
            raise ValueError(f"actions: expected action ids >= 0, got {actions.min()}")
        return PolicySpec(observation_shapes, (), "discrete", max(int(actions.max()) + 1, 2),
                          int(lengths.max()))
    return PolicySpec(observation_shapes, tuple(actions.shape[1:]), "continuous", 0,
                      int(lengths.max()))


class BuiltFromData:
    """What a neural policy class says about its training data (mixed into each of them):
    the windows a config trains on (:meth:`window_for`) and a freshly initialised policy for
    a dataset (:meth:`from_data`: its :class:`PolicySpec` and normalisation statistics come
    from the data). :func:`mimetic.training.policy.train_policy` needs nothing else."""

    @classmethod
    def window_for(cls, config: Any) -> WindowSpec:
        """The windows a policy with ``config`` trains on."""
        window = getattr(cls, "window", None)  # a class attribute WindowSpec, or a property
        if not isinstance(window, WindowSpec):
            raise TypeError(f"{cls.__name__}: a window that depends on the config needs its "
                            "own window_for")
        return window

    @classmethod
    def saved_config(cls, data: dict[str, Any]) -> dict[str, Any]:
        """A checkpoint's recorded config (JSON) as this release reads it: the place where a
        policy fills in what older releases did not record, so their checkpoints load as
        they were trained."""
        return data

    @classmethod
    def discrete_actions(cls, config: Any) -> bool:
        """Whether ``config`` learns action ids (a categorical head) rather than vectors."""
        del config
        return False

    @classmethod
    def windows_of(cls, data: Any, config: Any) -> WindowDataset:
        """Trajectories as this policy's windows; window datasets pass through, checked."""
        spec = cls.window_for(config)
        if isinstance(data, WindowDataset):
            if data.spec != spec:
                raise ValueError(f"data: {cls.__name__} with these settings trains on windows "
                                 f"{spec}, got {data.spec}")
            return data
        if not data:
            raise ValueError("trajectories: expected at least one demonstration")
        return SequenceWindows(list(data), spec)

    @classmethod
    def from_data(cls, data: WindowDataset, config: Any, generator: Any) -> Any:
        """``cls(config, spec, stats)`` for ``data`` (``SequenceWindows`` or
        ``StoreWindows``), its weights drawn from the torch ``generator``."""
        shapes = data.observation_shapes()  # type: ignore[attr-defined]
        spec = spec_from_data(shapes, data.action_array(),  # type: ignore[attr-defined]
                              data.episode_lengths(),  # type: ignore[attr-defined]
                              discrete=cls.discrete_actions(config),
                              observation_dtypes=observation_dtypes(data))
        stats = NormalizationStats.from_arrays(
            data.vector_arrays(skip=spec.image_keys()))  # type: ignore[attr-defined]
        return cls(config, spec, stats).initialize(generator)  # type: ignore[call-arg, attr-defined]
