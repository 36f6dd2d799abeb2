"""diffusion_policy's zarr replay buffers in and out of the demonstration store.

Diffusion Policy (Chi et al. 2023, "Diffusion Policy: Visuomotor Policy Learning via Action
Diffusion", RSS; github.com/real-stanford/diffusion_policy) keeps demonstrations in a zarr
group that its ``ReplayBuffer`` (``diffusion_policy/common/replay_buffer.py``) reads: every
array concatenated over all steps of all episodes, and the cumulative episode ends::

    /data/<key>            (N, ...)  one row per step; N = sum of the episode lengths T_i
    /data/action           (N, A)    a_t
    /meta/episode_ends     (E,)      int64, strictly increasing, episode_ends[-1] = N;
                                     episode i is rows episode_ends[i-1] .. episode_ends[i]

Rows are steps: ``data/<key>[t]`` is the observation ``o_t`` in which ``data/action[t]`` was
taken, so an episode of ``T`` actions has ``T`` observation rows and no final observation
``o_T`` (mimetic's :class:`~mimetic.core.types.Trajectory` has ``T + 1``). The mapping:

=========================  =======================================================
store (episode i)          replay buffer
=========================  =======================================================
``obs/<key>`` o_0..o_{T-1}   ``data/<key>`` rows of episode i
final obs o_T              ``meta/final_<key>[i]`` (``(E, ...)``; written by mimetic)
``actions``                ``data/action``
``rewards``                ``data/reward`` (only when every episode has rewards)
labels                     ``data/<label>``
``terminated``             ``meta/terminated[i]`` (bool)
env_args, key roles        root attribute ``mimetic`` (JSON): format, version,
                           env_args, observation_keys, label_keys, reward_key,
                           array_observations
=========================  =======================================================

diffusion_policy reads none of the mimetic additions: ``ReplayBuffer`` only asks that every
``data`` array has ``episode_ends[-1]`` rows, which ``meta/final_<key>`` (``E`` rows, in
``meta``) does not disturb, so a round trip store -> zarr -> store is exact. A buffer
without them (diffusion_policy's own, e.g. Push-T's ``pusht_cchi_v7_replay.zarr``) imports
with ``data/action`` as the actions, every other ``data`` key as an observation, no rewards,
``terminated = False``, and the final observation ``o_T`` a repeat of ``o_{T-1}``.

Camera images (``(N, H, W, C)``, C in 1, 3, 4) that are not uint8 -- Push-T stores float32
0..255 -- are converted to uint8 when every value is an integer in 0..255 (exactly), and
refused otherwise. Files are written with the zarr 3 API in zarr format 2 (diffusion_policy
pins zarr 2), Blosc-lz4 compressed like diffusion_policy's default, chunked along time only;
a target ending ``.zip`` is a single-file ``ZipStore``, anything else a directory.
"""

from __future__ import annotations

import os
import shutil
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.fileio import published, published_directory
from mimetic.core.types import Trajectory
from mimetic.data.store import (
    ARRAY_KEY,
    DemonstrationStore,
    _temporary,
    _temporary_directory,
    reading,
)

FORMAT = "mimetic.zarr-replay"
FORMAT_VERSION = 1
ACTION_KEY = "action"
REWARD_KEY = "reward"
FINAL_PREFIX = "final_"
CHUNK_BYTES = 2_000_000
"""About this many bytes per chunk along time (diffusion_policy aims at 2 MB too)."""


class ZarrReplayError(ValueError):
    """A replay buffer that cannot be converted; the message names file, episode and key."""


def _zarr() -> Any:
    try:
        import zarr
    except ModuleNotFoundError as error:
        raise ModuleNotFoundError(f'{error}; zarr replay buffers need zarr: pip install '
                                  '"mimetic[zarr]"') from error
    return zarr


def is_replay_buffer(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` looks like a zarr group (a directory with ``.zgroup`` or
    ``zarr.json``, or a ``.zip`` file); reads nothing but the directory listing."""
    path = Path(path)
    if path.is_file():
        return path.suffix == ".zip"
    return (path / ".zgroup").is_file() or (path / "zarr.json").is_file()


# ------------------------------------------------------------------------------ reading
def _rows(values: np.ndarray) -> str:
    return str(values.shape[0]) if values.ndim else "no"


def _open(path: Path, mode: str, zipped: bool) -> tuple[Any, Any]:
    """The root group of ``path`` and its store (a ZipStore, or the directory)."""
    zarr = _zarr()
    store: Any = path
    if zipped:
        from zarr.storage import ZipStore

        store = ZipStore(path, mode="r" if mode == "r" else "w")
    return zarr.open_group(store, mode=mode, **({"zarr_format": 2} if mode == "w" else {})), store


def _episode_ends(path: Path, root: Any) -> np.ndarray:
    for name in ("data", "meta"):
        if name not in root or not hasattr(root[name], "keys"):
            raise ZarrReplayError(f"{path}: missing group {name!r}; diffusion_policy's replay "
                                  "buffer has data/<key> arrays and meta/episode_ends")
    if "episode_ends" not in root["meta"]:
        raise ZarrReplayError(f"{path}: missing key meta/episode_ends (the cumulative step "
                              "count at the end of each episode, int64)")
    ends = np.asarray(root["meta"]["episode_ends"][...])
    if ends.ndim != 1 or not np.issubdtype(ends.dtype, np.integer):
        raise ZarrReplayError(f"{path}: key meta/episode_ends: expected a 1-D integer array, "
                              f"got shape {ends.shape} dtype {ends.dtype}")
    if ends.size == 0:
        raise ZarrReplayError(f"{path}: key meta/episode_ends is empty; the buffer has no "
                              "episodes")
    steps = np.diff(ends, prepend=0)
    if np.any(steps <= 0):
        bad = int(np.argmax(steps <= 0))
        before = int(ends[bad - 1]) if bad else 0
        raise ZarrReplayError(f"{path}: episode {bad}, key meta/episode_ends: {int(ends[bad])} "
                              f"after {before}; episode_ends must be strictly increasing "
                              "cumulative step counts (each episode at least one step)")
    return ends.astype(np.int64)


def _as_uint8_images(path: Path, key: str, values: np.ndarray, ends: np.ndarray
                     ) -> np.ndarray:
    """Camera frames as uint8, exactly, or a :class:`ZarrReplayError`."""
    if (values.dtype == np.uint8 or values.dtype.kind not in "fiu" or values.ndim < 4
            or values.shape[-1] not in (1, 3, 4)):
        return values
    exact = np.isfinite(values) & (values >= 0) & (values <= 255) & (values == np.round(values))
    if not np.all(exact):
        row = int(np.argmax(~exact.reshape(len(values), -1).all(axis=1)))
        episode = int(np.searchsorted(ends, row, side="right"))
        raise ZarrReplayError(f"{path}: episode {episode}, key data/{key}: camera images of "
                              f"dtype {values.dtype} with values that are not integers in "
                              "0..255; mimetic stores images as uint8: convert them (e.g. "
                              "np.round(x * 255).astype(np.uint8) for 0..1 images) first")
    return values.astype(np.uint8)


def _check_finite(path: Path, where: str, values: np.ndarray, ends: np.ndarray | None) -> None:
    if np.issubdtype(values.dtype, np.floating) and not np.all(np.isfinite(values)):
        row = int(np.argmax(~np.isfinite(values.reshape(len(values), -1)).all(axis=1)))
        episode = row if ends is None else int(np.searchsorted(ends, row, side="right"))
        raise ZarrReplayError(f"{path}: episode {episode}, key {where}: contains NaN or "
                              "infinite values; clean or drop the episode first")


def _roles(path: Path, root: Any, action_key: str) -> dict[str, Any]:
    """Which data keys are observations, labels and rewards, from the ``mimetic`` attribute
    (files written by :func:`export_zarr`) or by diffusion_policy's convention."""
    data_keys = sorted(root["data"].array_keys())
    stored = dict(root.attrs.get("mimetic", {}))
    roles: dict[str, Any]
    if stored:
        if stored.get("format") != FORMAT or int(stored.get("version", -1)) != FORMAT_VERSION:
            raise ZarrReplayError(f"{path}: attribute mimetic says format "
                                  f"{stored.get('format')!r} version {stored.get('version')!r}"
                                  f"; this mimetic reads {FORMAT!r} version {FORMAT_VERSION}")
        roles = {"observations": list(stored.get("observation_keys", [])),
                 "labels": list(stored.get("label_keys", [])),
                 "reward": stored.get("reward_key"),
                 "array_observations": bool(stored.get("array_observations", False)),
                 "env_args": dict(stored.get("env_args", {}))}
    else:
        roles = {"observations": [k for k in data_keys if k != action_key], "labels": [],
                 "reward": None, "array_observations": False, "env_args": {}}
    wanted = [action_key, *roles["observations"], *roles["labels"]]
    wanted += [roles["reward"]] if roles["reward"] else []
    for key in wanted:
        if key not in data_keys:
            hint = (f"; pass action_key= one of {data_keys}" if key == action_key else "")
            raise ZarrReplayError(f"{path}: missing key data/{key} (data has {data_keys}){hint}")
    if not roles["observations"]:
        raise ZarrReplayError(f"{path}: data has no observation keys besides data/{action_key}")
    return roles


def read_replay_buffer(source: str | os.PathLike[str], *, action_key: str = ACTION_KEY
                       ) -> tuple[list[Trajectory], dict[str, Any]]:
    """Every episode of the replay buffer at ``source``, checked, and the env_args recorded
    with it (empty for buffers mimetic did not write). Raises :class:`ZarrReplayError`."""
    path = Path(source)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or directory")
    try:
        root, store = _open(path, "r", path.is_file())
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as error:
        raise ZarrReplayError(f"{path}: not a readable zarr group ({error}); expected "
                              "diffusion_policy's replay buffer (a .zarr directory or "
                              ".zarr.zip file)") from error
    try:
        ends = _episode_ends(path, root)
        roles = _roles(path, root, action_key)
        meta_keys = set(root["meta"].keys())
        arrays: dict[str, np.ndarray] = {}
        for key in [action_key, *roles["observations"], *roles["labels"],
                    *([roles["reward"]] if roles["reward"] else [])]:
            values = np.asarray(root["data"][key][...])
            if values.ndim == 0 or values.shape[0] != ends[-1]:
                raise ZarrReplayError(f"{path}: key data/{key}: {_rows(values)} rows,"
                                      f" expected meta/episode_ends[-1] = {int(ends[-1])} (one "
                                      "row per step)")
            if key in roles["observations"]:
                values = _as_uint8_images(path, key, values, ends)
            _check_finite(path, f"data/{key}", values, ends)
            arrays[key] = values
        finals: dict[str, np.ndarray] = {}
        for key in roles["observations"]:
            name = FINAL_PREFIX + key
            if name not in meta_keys:
                continue
            final = np.asarray(root["meta"][name][...])
            if final.shape != (len(ends), *arrays[key].shape[1:]):
                raise ZarrReplayError(f"{path}: key meta/{name}: shape {final.shape}, expected "
                                      f"{(len(ends), *arrays[key].shape[1:])} (one final "
                                      "observation per episode)")
            final = _as_uint8_images(path, name, final, np.arange(1, len(ends) + 1))
            _check_finite(path, f"meta/{name}", final, None)
            finals[key] = final.astype(arrays[key].dtype, copy=False)
        terminated = np.zeros(len(ends), dtype=bool)
        if "terminated" in meta_keys:
            terminated = np.asarray(root["meta"]["terminated"][...]).astype(bool)
            if terminated.shape != ends.shape:
                raise ZarrReplayError(f"{path}: key meta/terminated: shape {terminated.shape}, "
                                      f"expected ({len(ends)},)")
    finally:
        if path.is_file():
            store.close()
    episodes = []
    starts = np.concatenate([[0], ends[:-1]])
    for index, (lo, hi) in enumerate(zip(starts.tolist(), ends.tolist(), strict=True)):
        observations = {key: np.concatenate([arrays[key][lo:hi],
                                             finals[key][index:index + 1] if key in finals
                                             else arrays[key][hi - 1:hi]])
                        for key in roles["observations"]}
        obs: Any = (observations[ARRAY_KEY] if roles["array_observations"]
                    and list(observations) == [ARRAY_KEY] else observations)
        try:
            episodes.append(Trajectory(
                observations=obs, actions=arrays[action_key][lo:hi],
                rewards=arrays[roles["reward"]][lo:hi] if roles["reward"] else None,
                terminated=bool(terminated[index]),
                labels={k: arrays[k][lo:hi] for k in roles["labels"]} or None))
        except ValueError as error:
            raise ZarrReplayError(f"{path}: episode {index}: {error}") from error
    return episodes, roles["env_args"]


def import_zarr(source: str | os.PathLike[str], target: str | os.PathLike[str], *,
                overwrite: bool = False, action_key: str = ACTION_KEY) -> DemonstrationStore:
    """A new store at ``target`` holding every episode of the replay buffer ``source`` (a
    ``.zarr`` directory or ``.zarr.zip`` file), in order. Every episode is read and checked
    before the store is written (see the module docstring for the mapping)."""
    source, target = Path(source), Path(target)
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to "
                              "replace it")
    episodes, env_args = read_replay_buffer(source, action_key=action_key)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(target)
    with published(tmp, target):
        name = str(env_args.get("env_name", source.name.split(".")[0]))
        store = DemonstrationStore.create(tmp, name, env_args.get("env_kwargs", {}),
                                          overwrite=True)
        store.append(episodes)
    return DemonstrationStore(target)


# ------------------------------------------------------------------------------ writing
def _chunks(shape: tuple[int, ...], dtype: np.dtype[Any]) -> tuple[int, ...]:
    """Chunks along time only, about :data:`CHUNK_BYTES` each."""
    row = max(1, int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize)
    return (max(1, min(shape[0], CHUNK_BYTES // row)), *shape[1:])


def _check_target(target: Path, overwrite: bool) -> None:
    if not (target.exists() or target.is_symlink()):
        return
    if not overwrite:
        raise FileExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to "
                              "replace it")
    if target.is_dir() and any(target.iterdir()) and not is_replay_buffer(target):
        raise FileExistsError(f"{target}: a directory that is not a zarr group; refusing to "
                              "replace it (remove it yourself or pick another target)")


def export_zarr(store_path: str | os.PathLike[str], target: str | os.PathLike[str], *,
                overwrite: bool = False) -> Path:
    """Write the store at ``store_path`` as a diffusion_policy replay buffer at ``target`` (a
    directory, or a single ``.zip`` file), atomically; see the module docstring."""
    _zarr()
    store = DemonstrationStore(store_path)
    target = Path(target)
    _check_target(target, overwrite)
    layout = store.layout()
    if len(store) == 0:
        raise ZarrReplayError(f"{store.path}: the store has no episodes; a replay buffer "
                              "needs at least one")
    taken = {ACTION_KEY: "the actions", REWARD_KEY: "the rewards",
             **{label: "a label" for label in layout["labels"]}}
    for key in sorted(layout["obs"]):
        if key in taken:
            raise ZarrReplayError(f"{store.path}: episode 0, key obs/{key}: the replay buffer "
                                  f"keeps {taken[key]} in data/{key}; rename the observation")
    target.parent.mkdir(parents=True, exist_ok=True)
    directory = _temporary_directory(target)
    if target.suffix != ".zip":
        with published_directory(directory, target, replace=overwrite):
            _write_buffer(Path(directory), store, layout)
        return target
    try:  # a zip member cannot be rewritten: write a directory, then zip it in one pass
        _write_buffer(Path(directory), store, layout)
        tmp = _temporary(target)
        with published(tmp, target), zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as archive:
            for file in sorted(Path(directory).rglob("*")):
                if file.is_file():
                    archive.write(file, file.relative_to(directory).as_posix())
    finally:
        shutil.rmtree(directory, ignore_errors=True)
    return target


def _observations(episode: Trajectory) -> dict[str, np.ndarray]:
    if isinstance(episode.observations, Mapping):
        return dict(episode.observations)
    return {ARRAY_KEY: np.asarray(episode.observations)}


def _write_buffer(directory: Path, store: DemonstrationStore, layout: dict[str, Any]) -> None:
    """The replay buffer of ``store`` in the (empty) directory, episode by episode."""
    import numcodecs

    keys, labels = sorted(layout["obs"]), sorted(layout["labels"])
    with reading(store.path) as handle:
        demos = [handle["data"][f"demo_{i}"] for i in range(len(store))]
        lengths = np.array([int(d.attrs["num_samples"]) for d in demos], dtype=np.int64)
        with_rewards = all(bool(d.attrs.get("has_rewards", True)) for d in demos)
        reward_dtype = demos[0]["rewards"].dtype
    ends = np.cumsum(lengths)
    total = int(ends[-1])
    compressor = numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.NOSHUFFLE)
    specs = {**{key: layout["obs"][key] for key in keys}, ACTION_KEY: layout["actions"],
             **{label: layout["labels"][label] for label in labels}}
    if with_rewards:
        specs[REWARD_KEY] = ((), reward_dtype)
    root, _ = _open(directory, "w", zipped=False)
    data, meta = root.create_group("data"), root.create_group("meta")
    out = {}
    for key, (shape, dtype) in specs.items():
        full = (total, *shape)
        out[key] = data.create_array(key, shape=full, dtype=dtype,
                                     chunks=_chunks(full, np.dtype(dtype)),
                                     compressors=compressor)
    finals = {key: meta.create_array(FINAL_PREFIX + key, shape=(len(ends), *shape),
                                     dtype=dtype, chunks=(1, *shape), compressors=compressor)
              for key, (shape, dtype) in layout["obs"].items()}
    terminated = np.zeros(len(ends), dtype=bool)
    start = 0
    for index, stop in enumerate(ends.tolist()):
        episode = store.episode(index)
        observations = _observations(episode)
        for key in keys:
            out[key][start:stop] = observations[key][:-1]
            finals[key][index] = observations[key][-1]
        out[ACTION_KEY][start:stop] = episode.actions
        for label in labels:
            out[label][start:stop] = episode.labels[label]  # type: ignore[index]
        if with_rewards:
            out[REWARD_KEY][start:stop] = episode.rewards
        terminated[index] = episode.terminated
        start = stop
    meta.create_array("episode_ends", data=ends, chunks=ends.shape, compressors=None)
    meta.create_array("terminated", data=terminated, chunks=terminated.shape,
                      compressors=None)
    root.attrs["mimetic"] = {
        "format": FORMAT, "version": FORMAT_VERSION, "env_args": store.env_args,
        "observation_keys": keys, "label_keys": labels,
        "reward_key": REWARD_KEY if with_rewards else None,
        "array_observations": bool(layout["array_observations"])}


__all__ = ["ZarrReplayError", "export_zarr", "import_zarr", "is_replay_buffer",
           "read_replay_buffer"]
