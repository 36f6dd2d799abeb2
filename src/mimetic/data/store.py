"""The demonstration store: episodes in HDF5, in the robomimic layout.

robomimic's own tools open these files; mimetic adds a format version and the final
observation of each episode (robomimic stores ``T`` observations, mimetic's
:class:`~mimetic.core.types.Trajectory` has ``T + 1``)::

    /data                         attrs: total, env_args (JSON: env_name, type, env_kwargs),
                                         mimetic_format, mimetic_format_version
    /data/demo_<i>                attrs: num_samples = T
        obs/<key>                 (T, ...)   o_0 .. o_{T-1}
        next_obs/<key>            (T, ...)   o_1 .. o_T: a virtual dataset over obs and
                                             final_obs (no copy), as robomimic loads it
        final_obs/<key>           (1, ...)   o_T (mimetic; robomimic ignores it)
        actions                   (T, ...)
        rewards                   (T,)       (zeros when the episode has none)
        dones                     (T,)       dones[-1] = terminated
        <label>                   (T, ...)   per-step labels (HYDRA: waypoints (T, 7), modes
                                             (T,)); attr mimetic_labels lists them, and
                                             robomimic reads them as extra dataset_keys

    /mask/train, /mask/valid      demo names (robomimic's filter keys): every tenth episode
                                  (index 9, 19, ...) is in valid, the rest in train

``env_args["type"]`` is robomimic's ``EnvType``: 1 for robosuite, 2 for Gymnasium and
everything else (robomimic's gym type). robomimic's ``SequenceDataset`` opens these files
with its default config (tested with robomimic 0.3.0's own code); files written in
robomimic's own layout are read with :func:`mimetic.data.robomimic.import_robomimic`.

Camera images (uint8 arrays with at least 3 dimensions per sample) are stored chunked one
frame per chunk and gzip-compressed; reading an episode touches only that episode's data.
Every dataset carries HDF5's fletcher32 checksum per chunk (files written since mimetic
0.6.1), so a damaged chunk fails to read instead of returning wrong numbers;
:func:`check_store` reads every chunk. Array (non-dict) observations are stored under the
key ``state``.

Appending is typed, atomic and safe between processes (docs/reliability.md):

* new episodes must have the file's observation keys, and each array the file's per-sample
  shape and kind of dtype (uint8 images stay uint8; floats are written in the file's float
  type), checked before anything is written, as is the space they need (free disk space and
  the process's file-size limit; :func:`mimetic.core.fileio.check_space`);
* writers take the exclusive lock ``.<name>.lock`` beside the store (``flock``, waiting up to
  ``lock_timeout`` seconds, then an error naming the holder's host and pid), so concurrent
  appends all land; the kernel releases a killed writer's lock;
* with no reader holding the file open, episodes are written in place, each overwritten
  page of the file first saved to a rollback journal (``.<name>.journal``,
  :mod:`mimetic.core.journal`): an append costs the size of the new episodes, and a writer
  killed mid-way leaves a journal that the next writer or reader rolls back, restoring the
  file byte for byte. Readers hold a shared lock on the file while it is open (HDF5 takes
  the same lock for h5py and robomimic readers), so they see it before or after an append;
* while a reader holds the file open, the writer instead writes a copy of the file and
  renames it over the original (readers keep the old one). The copy is named after the
  writer's host and process (``.<name>~<host>~<pid>~<random>.tmp``); opening the store
  removes copies whose writer on this host is gone.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.fileio import check_space, explained_write_errors, published
from mimetic.core.journal import GuardedFile, changed_in_place, journal_path, roll_back
from mimetic.core.locks import (
    DEFAULT_TIMEOUT,
    LockTimeout,
    acquire,
    file_lock,
    writer_lock,
)
from mimetic.core.types import Trajectory
from mimetic.data.windows import WindowBatch, WindowSpec, compact, window_indices

STORE_FORMAT = "mimetic.demonstrations"
STORE_FORMAT_VERSION = 1
ROBOSUITE_TYPE, GYM_TYPE = 1, 2
"""robomimic's ``EnvType`` values for ``env_args["type"]``."""
VALID_EVERY = 10
"""Every ``VALID_EVERY``-th episode goes to ``mask/valid``."""
ARRAY_KEY = "state"
RESERVED = frozenset({"obs", "final_obs", "actions", "rewards", "dones", "next_obs", "states"})


def _label_names(group: Any) -> list[str]:
    return list(json.loads(group.attrs.get("mimetic_labels", "[]")))


def _h5py() -> Any:
    import h5py

    return h5py


def _is_image(array: np.ndarray) -> bool:
    return array.dtype == np.uint8 and array.ndim >= 4 and array.shape[-1] in (1, 3, 4)


def _write_dataset(group: Any, name: str, array: np.ndarray) -> None:
    """One dataset, with a fletcher32 checksum per chunk (images: a frame per chunk, gzip)."""
    array = np.asarray(array)
    if array.size == 0:  # HDF5 cannot chunk an empty extent
        group.create_dataset(name, data=array)
    elif _is_image(array):
        group.create_dataset(name, data=array, chunks=(1, *array.shape[1:]),
                             compression="gzip", compression_opts=4, fletcher32=True)
    else:
        group.create_dataset(name, data=array, fletcher32=True)


_TEMPORARY_SEPARATOR = "~"
LEGACY_TEMPORARY_AGE = 3600.0
"""Seconds after which a temporary copy from a writer that did not name itself (mimetic
< 0.6.1) counts as abandoned."""


def _temporary(path: Path) -> str:
    """A new, empty temporary file beside ``path`` named after this host and process."""
    host = socket.gethostname().replace(_TEMPORARY_SEPARATOR, "-").replace("/", "-")
    prefix = _TEMPORARY_SEPARATOR.join((f".{path.name}", host, str(os.getpid()), ""))
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=path.parent)
    os.close(fd)
    return tmp


def _temporary_directory(path: Path) -> str:
    """A new, empty temporary directory beside ``path``, named like :func:`_temporary`'s files
    but ending ``.tmpdir`` (datasets that are directories: zarr, Minari, LeRobot); the strays
    of killed writers of ``path`` are removed first."""
    remove_stray_temporaries(path)
    host = socket.gethostname().replace(_TEMPORARY_SEPARATOR, "-").replace("/", "-")
    prefix = _TEMPORARY_SEPARATOR.join((f".{path.name}", host, str(os.getpid()), ""))
    return tempfile.mkdtemp(prefix=prefix, suffix=".tmpdir", dir=path.parent)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # somebody else's live process
        return True
    return True


def remove_stray_temporaries(path: str | os.PathLike[str]) -> list[Path]:
    """Delete the temporary copies (files, or ``.tmpdir`` directories of directory
    datasets) that killed writers of ``path`` left beside it; returns them. A copy is stray
    when its writer ran on this host and is gone, or (unnamed copies of older versions) when
    it is older than :data:`LEGACY_TEMPORARY_AGE` seconds."""
    path = Path(path)
    host = socket.gethostname().replace(_TEMPORARY_SEPARATOR, "-").replace("/", "-")
    removed = []
    candidates = [*path.parent.glob(f".{path.name}*.tmp"),
                  *path.parent.glob(f".{path.name}{_TEMPORARY_SEPARATOR}*.tmpdir")]
    for candidate in candidates:
        rest = candidate.name[len(path.name) + 1:]
        if rest.startswith(_TEMPORARY_SEPARATOR):
            parts = rest[1:].split(_TEMPORARY_SEPARATOR)
            stray = (len(parts) == 3 and parts[0] == host and parts[1].isdigit()
                     and not _process_alive(int(parts[1])))
        elif rest.startswith("."):
            try:
                stray = time.time() - candidate.stat().st_mtime > LEGACY_TEMPORARY_AGE
            except FileNotFoundError:
                continue
        else:
            continue
        if stray:
            if candidate.is_dir():
                shutil.rmtree(candidate, ignore_errors=True)
            else:
                candidate.unlink(missing_ok=True)
            removed.append(candidate)
    return removed


def recover(path: str | os.PathLike[str], timeout: float = DEFAULT_TIMEOUT) -> bool:
    """Roll back the append a killed writer left half done (its journal), under the
    writers' lock and with no reader; returns whether there was one to roll back."""
    path = Path(path)
    if not journal_path(path).exists():
        return False
    with writer_lock(path, timeout):
        return _roll_back_locked(path, timeout)


def _roll_back_locked(path: Path, timeout: float) -> bool:
    """:func:`recover` for a caller that holds the writers' lock already."""
    if not journal_path(path).exists():
        return False
    with file_lock(path, exclusive=True, timeout=timeout):
        return roll_back(path)


def _open_shared(path: Path, timeout: float) -> tuple[int, Any]:
    """A shared lock on ``path`` (a descriptor) and an h5py handle for reading it, after
    rolling back a dead writer's journal; an unreadable file raises OSError naming it.

    A writer may rename a copy over ``path`` between the lock and the open (and a second
    writer start on the copy in place, so that HDF5's own lock refuses the open): the lock
    is taken again on the file ``path`` names then."""
    deadline = time.monotonic() + timeout
    while True:
        fd = os.open(path, os.O_RDONLY)
        try:
            if not acquire(fd, exclusive=False, timeout=max(deadline - time.monotonic(), 0)):
                raise LockTimeout(f"{path}: a writer changing it in place kept it locked for "
                                  f"over {timeout:g} s")
            if not journal_path(path).exists():
                locked, named = os.fstat(fd), os.stat(path)
                if (locked.st_ino, locked.st_dev) == (named.st_ino, named.st_dev):
                    try:
                        return fd, _h5py().File(path, "r")
                    except BlockingIOError:  # replaced meanwhile and being appended to
                        if time.monotonic() > deadline:
                            raise
                    except OSError as error:
                        raise OSError(f"{path}: not a readable HDF5 file (truncated or "
                                      f"damaged? run `mimetic data check {path}`): "
                                      f"{error}") from error
                os.close(fd)
                continue
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # a killed writer's journal: roll it back (needs no reader), then retry
        recover(path, timeout)


@contextmanager
def reading(path: str | os.PathLike[str], timeout: float = DEFAULT_TIMEOUT
            ) -> Iterator[Any]:
    """An h5py handle on the store at ``path`` for reading, under a shared lock: an append
    in place waits until no reader has the file open, and a reader waits for it to end."""
    fd, handle = _open_shared(Path(path), timeout)
    try:
        yield handle
    finally:
        handle.close()
        os.close(fd)


def _estimated_bytes(episodes: list[Trajectory]) -> int:
    """An upper bound on what appending ``episodes`` adds to a file (arrays uncompressed,
    rewards and dones as 8-byte numbers, and room for HDF5's metadata)."""
    total = 64 << 10
    for trajectory in episodes:
        arrays = _episode_arrays(trajectory)
        total += sum(int(v.nbytes) for v in arrays["obs"].values())
        total += int(arrays["actions"].nbytes) + sum(int(v.nbytes)
                                                      for v in arrays["labels"].values())
        total += 16 * len(trajectory) + (32 << 10)
    return total


class DemonstrationStore:
    """An HDF5 file of demonstrations; see the module docstring for the layout.

    Args:
        path: an existing store (use :meth:`create` for a new one).
        lock_timeout: seconds to wait for another writer (or, reading, for an append in
            place) before giving up with an error that names it.
    """

    def __init__(self, path: str | os.PathLike[str], *,
                 lock_timeout: float = DEFAULT_TIMEOUT) -> None:
        self.path = Path(path)
        self.lock_timeout = float(lock_timeout)
        problems = header_problems(self.path, self.lock_timeout)
        if problems:
            raise ValueError(problems[0])
        remove_stray_temporaries(self.path)

    def _reading(self) -> Any:
        return reading(self.path, self.lock_timeout)

    # ---------------------------------------------------------------------------- creation
    @classmethod
    def create(cls, path: str | os.PathLike[str], env_name: str,
               env_kwargs: dict[str, Any] | None = None, *,
               overwrite: bool = False) -> DemonstrationStore:
        """Write an empty store (atomically); refuses to replace a file unless ``overwrite``."""
        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path}: exists; pass overwrite=True to replace it")
        h5py = _h5py()
        path.parent.mkdir(parents=True, exist_ok=True)
        check_space(path, 64 << 10)
        with writer_lock(path):
            journal_path(path).unlink(missing_ok=True)  # the replaced file's, if any
            tmp = _temporary(path)
            with published(tmp, path):
                with h5py.File(tmp, "w") as handle:
                    data = handle.create_group("data")
                    data.attrs["total"] = 0
                    env_type = ROBOSUITE_TYPE if env_name.startswith("robosuite") else GYM_TYPE
                    data.attrs["env_args"] = json.dumps({"env_name": env_name,
                                                         "type": env_type,
                                                         "env_kwargs": env_kwargs or {}})
                    data.attrs["mimetic_format"] = STORE_FORMAT
                    data.attrs["mimetic_format_version"] = STORE_FORMAT_VERSION
                _fsync(tmp)
        return cls(path)

    # ------------------------------------------------------------------------------- writing
    def append(self, trajectories: Iterable[Trajectory]) -> list[int]:
        """Add episodes atomically; returns their indices."""
        episodes = list(trajectories)
        for index, trajectory in enumerate(episodes):
            if not isinstance(trajectory, Trajectory):
                raise TypeError(f"trajectories[{index}]: expected a Trajectory, got "
                                f"{type(trajectory).__name__}")
        _check_label_names(self.path, episodes)
        with writer_lock(self.path, self.lock_timeout):
            _roll_back_locked(self.path, self.lock_timeout)  # a killed writer's append
            layout = self.layout()
            self._check_compatible(episodes, layout)
            return self._append_locked(episodes, layout)

    def _append_locked(self, episodes: list[Trajectory], layout: dict[str, Any]) -> list[int]:
        """Write ``episodes`` holding the writers' lock: in place (journaled) when no reader
        has the file open, else into a copy renamed over it."""
        h5py = _h5py()
        new = _estimated_bytes(episodes)
        size = self.path.stat().st_size
        fd = os.open(self.path, os.O_RDONLY)
        try:
            if acquire(fd, exclusive=True, timeout=0):
                check_space(self.path, new, final_size=size + new)
                with explained_write_errors(self.path), changed_in_place(self.path) as journaled, \
                        h5py.File(journaled, "r+") as handle:
                    first = _write_episodes(handle, episodes, layout)
            else:
                check_space(self.path, size + new, final_size=size + new)
                tmp = _temporary(self.path)
                with published(tmp, self.path):
                    shutil.copyfile(self.path, tmp)
                    with GuardedFile(tmp) as raw:
                        with h5py.File(raw, "r+") as handle:
                            first = _write_episodes(handle, episodes, layout)
                        if raw.failure is not None:
                            raise raw.failure
                        raw.sync()
        finally:
            os.close(fd)
        return list(range(first, first + len(episodes)))

    def _check_compatible(self, episodes: list[Trajectory], layout: dict[str, Any]) -> None:
        """Refuse episodes whose keys, per-sample shapes or kinds of dtype differ from the
        file's ``layout`` (its first episode), naming the episode and key."""
        for index, trajectory in enumerate(episodes):
            for key, values in _episode_arrays(trajectory)["obs"].items():
                if values.ndim >= 4 and values.dtype != np.uint8:
                    raise ValueError(f"{self.path}: new episode {index}, key obs/{key}: "
                                     f"{values.ndim - 1}-D samples of {values.dtype}; arrays "
                                     "of 3 or more dimensions per sample are camera images "
                                     "and must be uint8 (0-255): convert them, or flatten "
                                     "the samples")
        if layout["actions"] is None:  # an empty store takes any first episode
            return
        expected = _by_dataset(layout)
        for index, trajectory in enumerate(episodes):
            where = f"{self.path}: new episode {index}"
            arrays = _episode_arrays(trajectory)
            if sorted(arrays["obs"]) != sorted(layout["obs"]) or (
                    trajectory.observation_keys is None) != layout["array_observations"]:
                raise ValueError(f"{where} has observation keys {trajectory.observation_keys}, "
                                 f"the store has {sorted(layout['obs'])}")
            if sorted(arrays["labels"]) != sorted(layout["labels"]):
                raise ValueError(f"{where} has labels {sorted(arrays['labels'])}, the store "
                                 f"has {sorted(layout['labels'])}")
            found = _by_dataset(arrays)
            for key, (shape, dtype) in expected.items():
                array = found[key]
                if tuple(array.shape[1:]) != shape:
                    raise ValueError(f"{where}, key {key}: per-sample shape "
                                     f"{tuple(array.shape[1:])}, the store has {shape}")
                if not _same_kind(array.dtype, dtype):
                    raise ValueError(f"{where}, key {key}: dtype {array.dtype}, the store has "
                                     f"{dtype}; convert it first (images: uint8 0-255)")

    def layout(self) -> dict[str, Any]:
        """The file's per-sample ``(shape, dtype)`` of each observation key (``obs``), of the
        actions and of each label (``labels``), from its first episode's metadata (nothing
        is read from the datasets); empty mappings for an empty store."""
        with self._reading() as handle:
            data = handle["data"]
            if int(data.attrs["total"]) == 0:
                return {"obs": {}, "labels": {}, "actions": None, "array_observations": False}
            first = data["demo_0"]
            return {"obs": {k: (tuple(v.shape[1:]), v.dtype) for k, v in first["obs"].items()},
                    "actions": (tuple(first["actions"].shape[1:]), first["actions"].dtype),
                    "labels": {k: (tuple(first[k].shape[1:]), first[k].dtype)
                               for k in _label_names(first) if k in first},
                    "array_observations": bool(first.attrs.get("array_observations", False))}

    # ------------------------------------------------------------------------------- reading
    def __len__(self) -> int:
        with self._reading() as handle:
            return int(handle["data"].attrs["total"])

    def __iter__(self) -> Iterator[Trajectory]:
        for index in range(len(self)):
            yield self.episode(index)

    @property
    def env_args(self) -> dict[str, Any]:
        with self._reading() as handle:
            return dict(json.loads(handle["data"].attrs["env_args"]))

    def episode(self, index: int) -> Trajectory:
        """Load episode ``index`` (only its own datasets are read)."""
        where = f"{self.path}: episode {index}"
        with self._reading() as handle:
            total = int(handle["data"].attrs["total"])
            if not 0 <= index < total:
                raise IndexError(f"{self.path}: episode {index} out of range [0, {total})")
            group = handle["data"].get(f"demo_{index}")
            if group is None:
                raise KeyError(f"{where}: group data/demo_{index} is missing (run `mimetic "
                               f"data check {self.path}`)")

            def read(key: str) -> np.ndarray:
                if key not in group:
                    raise KeyError(f"{where}, key {key}: missing (run `mimetic data check "
                                   f"{self.path}`)")
                try:
                    return np.asarray(group[key][()])
                except (OSError, ValueError) as error:
                    raise OSError(f"{where}, key {key}: read failed (damaged file? run "
                                  f"`mimetic data check {self.path}`): {error}") from error

            keys = list(group["obs"].keys()) if "obs" in group else []
            if not keys:
                raise KeyError(f"{where}, key obs: missing or empty (run `mimetic data check "
                               f"{self.path}`)")
            observations = {key: np.concatenate([read(f"obs/{key}"),
                                                 read(f"final_obs/{key}")])
                            for key in keys}
            dones = read("dones")
            rewards = read("rewards")
            has_rewards = bool(group.attrs.get("has_rewards", True))
            obs: Any = observations[ARRAY_KEY] if keys == [ARRAY_KEY] and bool(
                group.attrs.get("array_observations", False)) else observations
            labels = {key: read(key) for key in _label_names(group)}
            try:
                return Trajectory(observations=obs, actions=read("actions"),
                                  rewards=rewards if has_rewards else None,
                                  terminated=bool(dones[-1]) if dones.size else False,
                                  labels=labels or None, source=where)
            except ValueError as error:
                raise ValueError(f"{where}: {error} (run `mimetic data check "
                                 f"{self.path}`)") from error

    def info(self) -> dict[str, Any]:
        """Episodes, transitions, observation keys with shapes and dtypes, env arguments."""
        with self._reading() as handle:
            data = handle["data"]
            total = int(data.attrs["total"])
            lengths = [int(data[f"demo_{i}"].attrs["num_samples"]) for i in range(total)]
            keys: dict[str, Any] = {}
            actions: Any = None
            labels: dict[str, Any] = {}
            if total:
                first = data["demo_0"]
                keys = {k: {"shape": list(v.shape[1:]), "dtype": str(v.dtype),
                            "compression": v.compression}
                        for k, v in first["obs"].items()}
                actions = {"shape": list(first["actions"].shape[1:]),
                           "dtype": str(first["actions"].dtype)}
                labels = {k: {"shape": list(first[k].shape[1:]), "dtype": str(first[k].dtype)}
                          for k in _label_names(first) if k in first}
            return {"file": str(self.path), "format_version": int(
                data.attrs["mimetic_format_version"]), "episodes": total,
                "transitions": int(sum(lengths)), "lengths": lengths,
                "observations": keys, "actions": actions, "labels": labels,
                "env_args": json.loads(data.attrs["env_args"])}


def _same_kind(new: np.dtype[Any], stored: np.dtype[Any]) -> bool:
    """Whether an array of dtype ``new`` may be written into a dataset of dtype ``stored``:
    the same kind (float, signed, unsigned, bool), and exactly uint8 where the file has it."""
    if stored == np.uint8:
        return new == np.uint8
    return new.kind == stored.kind


def _episode_arrays(trajectory: Trajectory) -> dict[str, Any]:
    observations = trajectory.observations
    obs = ({ARRAY_KEY: observations} if not isinstance(observations, dict)
           else dict(observations))
    return {"obs": {k: np.asarray(v) for k, v in obs.items()},
            "actions": np.asarray(trajectory.actions),
            "labels": {k: np.asarray(v) for k, v in (trajectory.labels or {}).items()}}


def _by_dataset(groups: dict[str, Any]) -> dict[str, Any]:
    """An episode's arrays (:func:`_episode_arrays`) or a store's layout, keyed by dataset
    path within the episode group: ``obs/<key>``, ``actions``, ``<label>``."""
    actions = {} if groups["actions"] is None else {"actions": groups["actions"]}
    return {**{f"obs/{k}": v for k, v in groups["obs"].items()}, **actions,
            **groups["labels"]}


def _write_episode(data: Any, index: int, trajectory: Trajectory,
                   layout: dict[str, Any] | None = None) -> None:
    """Write one episode; arrays are cast to the dtypes of ``layout`` (the file's) if given."""
    group = data.create_group(f"demo_{index}")
    length = len(trajectory)
    arrays = _episode_arrays(trajectory)
    group.attrs["num_samples"] = length
    group.attrs["array_observations"] = not isinstance(trajectory.observations, dict)
    group.attrs["has_rewards"] = trajectory.rewards is not None

    expected = _by_dataset(layout) if layout else {}

    def typed(array: np.ndarray, key: str) -> np.ndarray:
        stored = expected.get(key)
        return array if stored is None else array.astype(stored[1], copy=False)

    obs_group = group.create_group("obs")
    final_group = group.create_group("final_obs")
    for key, values in arrays["obs"].items():
        values = typed(values, f"obs/{key}")
        _write_dataset(obs_group, key, values[:length])
        _write_dataset(final_group, key, values[length:])
        _write_next_obs(group, key)
    _write_dataset(group, "actions", typed(arrays["actions"], "actions"))
    rewards = trajectory.rewards if trajectory.rewards is not None else np.zeros(length)
    _write_dataset(group, "rewards", np.asarray(rewards))
    dones = np.zeros(length, dtype=np.int64)
    if length and trajectory.terminated:
        dones[-1] = 1
    _write_dataset(group, "dones", dones)
    for key, values in arrays["labels"].items():
        _write_dataset(group, key, typed(values, key))
    group.attrs["mimetic_labels"] = json.dumps(sorted(arrays["labels"]))


def _write_next_obs(group: Any, key: str) -> None:
    """``next_obs/<key>`` = ``obs/<key>[1:]`` followed by ``final_obs/<key>``, virtually."""
    h5py = _h5py()
    obs, final = group["obs"][key], group["final_obs"][key]
    length = obs.shape[0]
    if length == 0:
        return
    layout = h5py.VirtualLayout(shape=obs.shape, dtype=obs.dtype)
    if length > 1:
        layout[: length - 1] = h5py.VirtualSource(".", obs.name, shape=obs.shape)[1:]
    layout[length - 1:] = h5py.VirtualSource(".", final.name, shape=final.shape)[:1]
    group.require_group("next_obs").create_virtual_dataset(key, layout)


def _write_episodes(handle: Any, episodes: list[Trajectory], layout: dict[str, Any]) -> int:
    """Append ``episodes`` to an open store file, then its count and masks; returns the
    index of the first."""
    data = handle["data"]
    first = int(data.attrs["total"])
    for offset, trajectory in enumerate(episodes):
        _write_episode(data, first + offset, trajectory, layout)
    data.attrs["total"] = first + len(episodes)
    _write_masks(handle, first + len(episodes))
    return first


def _write_masks(handle: Any, total: int) -> None:
    """robomimic's train / valid filter keys over all ``total`` episodes."""
    names = {"train": [f"demo_{i}" for i in range(total) if i % VALID_EVERY != VALID_EVERY - 1],
             "valid": [f"demo_{i}" for i in range(total) if i % VALID_EVERY == VALID_EVERY - 1]}
    masks = handle.require_group("mask")
    for name, demos in names.items():
        if name in masks:
            del masks[name]
        masks.create_dataset(name, data=np.array(demos, dtype="S"))


def _check_label_names(path: Path, episodes: list[Trajectory]) -> None:
    """Refuse names HDF5 would read as paths, and episodes with no step."""
    for index, trajectory in enumerate(episodes):
        if len(trajectory) == 0:
            raise ValueError(f"{path}: new episode {index} has no actions (T = 0); a store "
                             "holds episodes of at least one step")
        for key in trajectory.observation_keys or ():
            if not key or "/" in key or key in (".", ".."):
                raise ValueError(f"{path}: new episode {index}: observation key {key!r} is "
                                 "not a valid dataset name (empty, '.', '..' or containing "
                                 "'/'); rename it")
        for key in trajectory.labels or {}:
            if key in RESERVED or "/" in key:
                raise ValueError(f"{path}: new episode {index}: label name {key!r} clashes "
                                 f"with the store's own datasets {sorted(RESERVED)} (or "
                                 "contains '/'); rename it")


def _fsync(path: str) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


# ------------------------------------------------------------------------------- checking
def header_problems(path: Path, timeout: float = DEFAULT_TIMEOUT) -> list[str]:
    """Problems that make ``path`` unusable as a store (empty when it opens fine)."""
    if not path.is_file():
        return [f"{path}: no such file"]
    try:
        with reading(path, timeout) as handle:
            if "data" not in handle:
                return [f"{path}: missing group 'data'; not a robomimic/mimetic file"]
            attrs = handle["data"].attrs
            if "mimetic_format_version" not in attrs and any(
                    k.startswith("demo_") for k in handle["data"]):
                return [f"{path}: not a mimetic store (data has no attribute "
                        "'mimetic_format_version'), but it has robomimic's layout: convert "
                        f"it with `mimetic data import {path} OUT.hdf5`"]
            for key in ("total", "env_args", "mimetic_format_version"):
                if key not in attrs:
                    return [f"{path}: data is missing attribute {key!r}"]
            if int(attrs["mimetic_format_version"]) != STORE_FORMAT_VERSION:
                return [f"{path}: format version {int(attrs['mimetic_format_version'])}, "
                        f"expected {STORE_FORMAT_VERSION}"]
    except LockTimeout:
        raise
    except OSError as error:
        text = str(error)
        return [text if text.startswith(str(path)) else
                f"{path}: not a readable HDF5 file (truncated or damaged?): {error}"]
    return []


def check_store(path: str | os.PathLike[str], quick: bool = False,
                progress: bool = False) -> list[str]:
    """Every problem found, each naming the file, episode and key; empty when the file is
    sound. Checks the header, the episode count, lengths, dtypes and NaN values, and reads
    every dataset in full, chunk by chunk, so a chunk that fails to decompress or (files
    written since 0.6.1) to match its fletcher32 checksum is reported with its samples.
    ``quick`` skips reading the integer datasets (the image chunks): metadata, lengths and
    the float arrays' NaN check only. ``progress`` shows a bar over the episodes."""
    path = Path(path)
    problems = header_problems(path)
    if problems:
        return problems
    try:
        with reading(path) as handle:
            data = handle["data"]
            total = int(data.attrs["total"])
            demos = [k for k in data.keys() if k.startswith("demo_")]
            if len(demos) != total:
                problems.append(f"{path}: data.attrs['total'] is {total} but there are "
                                f"{len(demos)} episodes")
            reference_keys: list[str] | None = None
            from tqdm.auto import tqdm

            for index in tqdm(range(total), desc=f"checking {path.name}", unit="episode",
                              disable=not progress, leave=False):
                name = f"demo_{index}"
                if name not in data:
                    problems.append(f"{path}: episode {index}: group data/{name} is missing")
                    continue
                problems.extend(_episode_problems(path, index, data[name], reference_keys,
                                                  quick))
                if reference_keys is None and "obs" in data[name]:
                    reference_keys = sorted(data[name]["obs"].keys())
    except LockTimeout:
        raise
    except OSError as error:
        problems.append(f"{path}: read error (truncated or damaged?): {error}")
    return problems


def _episode_problems(path: Path, index: int, group: Any,
                      reference_keys: list[str] | None, quick: bool = False) -> list[str]:
    where = f"{path}: episode {index}"
    problems = []
    for required in ("obs", "final_obs", "actions", "rewards", "dones"):
        if required not in group:
            problems.append(f"{where}: missing key {required!r}")
    if problems:
        return problems
    length = int(group.attrs.get("num_samples", -1))
    keys = sorted(group["obs"].keys())
    if reference_keys is not None and keys != reference_keys:
        problems.append(f"{where}: observation keys {keys} differ from episode 0's "
                        f"{reference_keys}")
    datasets = []
    dataset_type = _h5py().Dataset
    for key in keys:
        values = group["obs"][key]
        if not isinstance(values, dataset_type):
            problems.append(f"{where}, key obs/{key}: a group, expected a dataset")
            continue
        if values.shape[0] != length:
            problems.append(f"{where}, key obs/{key}: {values.shape[0]} samples, expected "
                            f"num_samples = {length}")
        if key not in group["final_obs"] or group["final_obs"][key].shape[0] != 1:
            problems.append(f"{where}, key final_obs/{key}: expected one final observation")
        else:
            datasets.append((f"final_obs/{key}", group["final_obs"][key]))
        if values.ndim >= 4 and values.dtype != np.uint8:
            problems.append(f"{where}, key obs/{key}: images must be uint8, got "
                            f"{values.dtype}")
        datasets.append((f"obs/{key}", values))
    labels = _label_names(group)
    for key in labels:
        if key not in group:
            problems.append(f"{where}: missing label dataset {key!r} (listed in "
                            "attrs['mimetic_labels'])")
    for key in ("actions", "rewards", "dones", *[k for k in labels if k in group]):
        values = group.get(key)
        if not isinstance(values, dataset_type):
            problems.append(f"{where}, key {key}: " + ("missing" if values is None else
                                                       "a group, expected a dataset"))
            continue
        if values.shape[0] != length:
            problems.append(f"{where}, key {key}: {values.shape[0]} samples, expected "
                            f"num_samples = {length}")
        datasets.append((key, values))
    for key, values in datasets:
        floating = np.issubdtype(values.dtype, np.floating)
        if quick and not floating:
            continue
        problems.extend(_dataset_problems(where, key, values, floating))
    return problems


def _unreadable_chunks(where: str, key: str, values: Any, start: int, stop: int,
                       rows: int) -> list[str]:
    """The runs of chunks in samples ``[start, stop)`` that fail to read, one line each."""
    bad: list[list[int]] = []
    reason = ""
    for first in range(start, stop, rows):
        last = min(first + rows, stop)
        try:
            values[first:last]
        except OSError as error:
            reason = reason or str(error)
            if bad and bad[-1][1] == first:
                bad[-1][1] = last
            else:
                bad.append([first, last])
    return [f"{where}, key {key}, samples {a}-{b - 1}: cannot be read (damaged chunk or "
            f"checksum mismatch; h5py: {reason})" for a, b in bad]


def _dataset_problems(where: str, key: str, values: Any, floating: bool) -> list[str]:
    """Read ``values`` chunk-aligned slice by slice: unreadable slices (decompression or
    checksum failures) and, for floats, NaN or infinite values."""
    problems = []
    total = values.shape[0] if values.ndim else 1
    rows = values.chunks[0] if values.chunks else max(total, 1)
    per_row = int(np.prod(values.shape[1:], dtype=np.int64)) * values.dtype.itemsize or 1
    step = rows * max(1, (8 << 20) // max(per_row * rows, 1))  # about 8 MB a read
    finite = True
    for start in range(0, max(total, 1), step):
        stop = min(start + step, total)
        try:
            block = values[start:stop] if values.ndim else values[()]
        except OSError:
            problems.extend(_unreadable_chunks(where, key, values, start, stop, rows))
            continue
        if floating and finite and not np.all(np.isfinite(block)):
            finite = False
    if not finite:
        problems.append(f"{where}, key {key}: contains NaN or infinite values")
    return problems


# ------------------------------------------------------------------------ training windows
class StoreWindows:
    """Sequence windows drawn from a demonstration store without loading it whole.

    Vector observations and actions (small) are read once when the dataset opens, and
    checked for NaN; camera frames (the bulk) are read on demand, exactly the frames of the
    requested windows (one HDF5 chunk per frame), so under torchrun each rank reads only the
    frames of its own shard of windows. Decoded frames are kept, up to ``cache_bytes``, so
    later epochs read memory instead of decompressing again. Takes the same
    :class:`~mimetic.data.windows.WindowSpec` horizons as
    :class:`~mimetic.data.windows.SequenceWindows`, and gives the same batches.

    Args:
        path: a demonstration store (see the module docstring).
        spec: the horizons.
        keys: observation keys to use (default: all of episode 0's).
        cache_bytes: memory for decoded camera frames (0: read every batch from the file).
    """

    def __init__(self, path: str | os.PathLike[str], spec: Any = None,
                 keys: Iterable[str] | None = None, cache_bytes: int = 2 * 1024**3) -> None:
        self.path = Path(path)
        self.spec = spec or WindowSpec()
        problems = header_problems(self.path)
        if problems:
            raise ValueError(problems[0])
        self._handle: Any = None
        self._lock_fd = -1
        self._pid = -1
        self.cache_bytes = int(cache_bytes)
        self._cached_bytes = 0
        self._frame_cache: dict[tuple[str, int], tuple[np.ndarray, np.ndarray]] = {}
        with reading(self.path) as handle:
            data = handle["data"]
            total = int(data.attrs["total"])
            if total == 0:
                raise ValueError(f"{self.path}: the store has no episodes")
            first = data["demo_0"]
            available = sorted(first["obs"].keys())
            self.keys = sorted(keys) if keys is not None else available
            missing = sorted(set(self.keys) - set(available))
            if missing:
                raise KeyError(f"{self.path}: observation key(s) {missing} not in the store; "
                               f"it has {available}")
            self.image_keys = [k for k in self.keys if first["obs"][k].ndim == 4]
            for key in self.image_keys:
                if first["obs"][key].dtype != np.uint8:
                    raise ValueError(f"{self.path}: episode 0, key obs/{key}: camera images "
                                     f"must be uint8, got {first['obs'][key].dtype}")
            self.vector_keys = [k for k in self.keys if k not in self.image_keys]
            self._image_shapes = {k: tuple(first["obs"][k].shape[1:]) for k in self.image_keys}
            lengths: list[int] = []
            vectors: dict[str, list[np.ndarray]] = {k: [] for k in self.vector_keys}
            actions: list[np.ndarray] = []
            label_keys = _label_names(first)
            labels: dict[str, list[np.ndarray]] = {k: [] for k in label_keys}
            for index in range(total):
                name = f"demo_{index}"
                if name not in data:
                    raise ValueError(f"{self.path}: episode {index}: group data/{name} is "
                                     "missing (run `mimetic data check`)")
                group = data[name]
                length = int(group.attrs["num_samples"])
                if length < 1:
                    raise ValueError(f"{self.path}: episode {index} has no actions")
                lengths.append(length)
                for key in self.keys:
                    if key not in group["obs"] or key not in group["final_obs"]:
                        raise KeyError(f"{self.path}: episode {index} lacks observation key "
                                       f"{key!r} (episode 0 has it)")
                for key in self.vector_keys:
                    values = np.concatenate([group["obs"][key][()],
                                             group["final_obs"][key][()]])
                    if values.shape[0] != length + 1:
                        raise ValueError(f"{self.path}: episode {index}, key obs/{key}: "
                                         f"{values.shape[0] - 1} samples, expected {length}")
                    if np.issubdtype(values.dtype, np.floating) and not np.all(
                            np.isfinite(values)):
                        raise ValueError(f"{self.path}: episode {index}, key obs/{key}: "
                                         "contains NaN or infinite values")
                    vectors[key].append(values)
                episode_actions = group["actions"][()]
                if episode_actions.shape[0] != length:
                    raise ValueError(f"{self.path}: episode {index}, key actions: "
                                     f"{episode_actions.shape[0]} samples, expected {length}")
                if np.issubdtype(episode_actions.dtype, np.floating) and not np.all(
                        np.isfinite(episode_actions)):
                    raise ValueError(f"{self.path}: episode {index}, key actions: contains "
                                     "NaN or infinite values")
                actions.append(episode_actions)
                if _label_names(group) != label_keys:
                    raise ValueError(f"{self.path}: episode {index} has labels "
                                     f"{_label_names(group)}, episode 0 has {label_keys}")
                for key in label_keys:
                    label: Any = group[key][()] if key in group else None
                    if label is None or label.shape[0] != length:
                        raise ValueError(f"{self.path}: episode {index}, label {key!r}: "
                                         f"missing or not {length} samples (run `mimetic "
                                         "data check`)")
                    if np.issubdtype(label.dtype, np.floating) and not np.all(
                            np.isfinite(label)):
                        raise ValueError(f"{self.path}: episode {index}, label {key!r}: "
                                         "contains NaN or infinite values")
                    labels[key].append(label)
        self.lengths = np.array(lengths, dtype=np.int64)
        self.vectors = {k: compact(np.concatenate(v)) for k, v in vectors.items()}
        self.actions = compact(np.concatenate(actions))
        self.labels = {k: compact(np.concatenate(v)) for k, v in labels.items()}
        self.episode_index = np.repeat(np.arange(self.lengths.size), self.lengths)
        self.step_index = np.concatenate([np.arange(n) for n in self.lengths])
        self._rows = window_indices(self.lengths, self.spec, self.episode_index,
                                    self.step_index)

    def __len__(self) -> int:
        return int(self.episode_index.size)

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_handle": None, "_pid": -1, "_lock_fd": -1,
                "_frame_cache": {}, "_cached_bytes": 0}

    def _file(self) -> Any:
        if self._handle is None or self._pid != os.getpid():  # h5py handles do not survive fork
            self._lock_fd, self._handle = _open_shared(self.path, DEFAULT_TIMEOUT)
            self._pid = os.getpid()
        return self._handle

    def close(self) -> None:
        """Close the file (and release the readers' lock that keeps appends out of it)."""
        if self._handle is not None and self._pid == os.getpid():
            self._handle.close()
            os.close(self._lock_fd)
        self._handle = None

    def batch(self, indices: np.ndarray) -> WindowBatch:
        """The windows at ``indices``, as :class:`~mimetic.data.windows.WindowBatch`."""
        indices = np.asarray(indices, dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= len(self)):
            raise IndexError(f"{self.path}: window index out of range [0, {len(self)})")
        episodes, steps = self.episode_index[indices], self.step_index[indices]
        obs_rows, act_rows, mask = (rows[indices] for rows in self._rows)
        observations = {k: self.vectors[k][obs_rows] for k in self.vector_keys}
        if self.image_keys:
            observations.update(self._frames(episodes, obs_rows))
        return WindowBatch(observations=observations, actions=self.actions[act_rows],
                           action_mask=mask, episodes=episodes, steps=steps,
                           labels={k: v[act_rows] for k, v in self.labels.items()})

    def _frames(self, episodes: np.ndarray, obs_rows: np.ndarray) -> dict[str, np.ndarray]:
        """Camera frames at the flat observation rows, read episode by episode."""
        starts = np.concatenate([[0], np.cumsum(self.lengths + 1)[:-1]])
        out = {k: np.empty((*obs_rows.shape, *self._image_shapes[k]), dtype=np.uint8)
               for k in self.image_keys}
        data = self._file()["data"]
        for episode in np.unique(episodes):
            where = episodes == episode
            local = obs_rows[where] - starts[episode]  # (n, T_o) steps within the episode
            wanted, inverse = np.unique(local, return_inverse=True)
            length = int(self.lengths[episode])
            group = data[f"demo_{int(episode)}"]
            for key in self.image_keys:
                cached = self._cache_entry(key, int(episode), length)
                if cached is None:
                    values = self._read(group, key, wanted, length, int(episode))
                else:
                    frames, loaded = cached
                    missing = wanted[~loaded[wanted]]
                    if missing.size:
                        frames[missing] = self._read(group, key, missing, length, int(episode))
                        loaded[missing] = True
                    values = frames[wanted]
                out[key][where] = values[inverse.reshape(local.shape)]
        return out

    def _cache_entry(self, key: str, episode: int, length: int
                     ) -> tuple[np.ndarray, np.ndarray] | None:
        """The episode's frame buffer and loaded-mask, allocated while the budget lasts."""
        entry = self._frame_cache.get((key, episode))
        if entry is None:
            shape = (length + 1, *self._image_shapes[key])
            size = int(np.prod(shape))
            if self._cached_bytes + size > self.cache_bytes:
                return None
            entry = (np.empty(shape, dtype=np.uint8), np.zeros(length + 1, dtype=bool))
            self._frame_cache[(key, episode)] = entry
            self._cached_bytes += size
        return entry

    def _read(self, group: Any, key: str, steps: np.ndarray, length: int, episode: int
              ) -> np.ndarray:
        """Frames at sorted ``steps`` (``length`` is the final observation) from the file."""
        try:
            inside = steps[steps < length]
            frames = [group["obs"][key][inside]] if inside.size else []
            if steps[-1] == length:  # the final observation o_T
                frames.append(group["final_obs"][key][()])
            return np.concatenate(frames)
        except (OSError, ValueError) as error:
            raise OSError(f"{self.path}: episode {episode}, key obs/{key}: read failed "
                          f"(damaged file? run `mimetic data check`): {error}") from error

    # ------------------------------------------------------------- what a policy needs
    def observation_shapes(self) -> dict[str, tuple[int, ...]]:
        shapes = {k: tuple(v.shape[1:]) for k, v in self.vectors.items()}
        return {**shapes, **self._image_shapes}

    def observation_dtypes(self) -> dict[str, np.dtype[Any]]:
        """dtype of each observation key as batches hold it (images uint8)."""
        return {**{k: v.dtype for k, v in self.vectors.items()},
                **{k: np.dtype(np.uint8) for k in self._image_shapes}}

    def action_array(self) -> np.ndarray:
        return self.actions

    def episode_lengths(self) -> np.ndarray:
        return self.lengths

    def vector_arrays(self, skip: Iterable[str] = ()) -> Iterator[dict[str, np.ndarray]]:
        """Per episode, the vector observations (not in ``skip``) and ``"actions"``."""
        skipped = set(skip)
        observation_starts = np.concatenate([[0], np.cumsum(self.lengths + 1)])
        action_starts = np.concatenate([[0], np.cumsum(self.lengths)])
        for episode in range(self.lengths.size):
            lo, hi = observation_starts[episode], observation_starts[episode + 1]
            chunk = {k: v[lo:hi] for k, v in self.vectors.items() if k not in skipped}
            chunk["actions"] = self.actions[action_starts[episode]:action_starts[episode + 1]]
            yield chunk
