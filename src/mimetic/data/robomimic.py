"""robomimic files in and out of the demonstration store.

robomimic (Mandlekar et al. 2021, "What Matters in Learning from Offline Human
Demonstrations for Robot Manipulation", CoRL) stores ``data/demo_<i>`` groups with
``obs/<key>`` and ``next_obs/<key>`` (``T`` rows each), ``actions``, ``rewards``, ``dones``,
``attrs["num_samples"]``, and ``data.attrs["env_args"]`` (JSON); ``mask/<name>`` lists demo
names per split. :class:`mimetic.data.store.DemonstrationStore` files are robomimic files
already (with ``next_obs`` as a virtual dataset); these functions convert files that were
not written by mimetic, and write fully standalone robomimic files:

* :func:`import_robomimic` -- any robomimic file (no mimetic attributes needed) into a new
  store: each episode's observations are ``obs`` plus the last row of ``next_obs`` (the
  final observation); masks and ``env_args`` are kept;
* :func:`export_robomimic` -- a store into a plain robomimic file: ``next_obs`` written out
  (no virtual datasets), no mimetic attributes, the store's masks.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.fileio import check_space, published
from mimetic.core.journal import GuardedFile
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore, _temporary, _write_dataset, reading


class RobomimicFileError(ValueError):
    """A robomimic file that cannot be converted; the message names file, demo and key."""


def _demo_names(path: Path, data: Any) -> list[str]:
    names = [k for k in data.keys() if k.startswith("demo_")]
    try:
        return sorted(names, key=lambda name: int(name[5:]))
    except ValueError:
        raise RobomimicFileError(f"{path}: data has groups {names}; robomimic names them "
                                 "demo_<integer>") from None


def _episode(path: Path, name: str, group: Any) -> Trajectory:
    where = f"{path}: data/{name}"
    for key in ("obs", "actions"):
        if key not in group:
            raise RobomimicFileError(f"{where}: missing key {key!r}")
    length = int(group.attrs.get("num_samples", group["actions"].shape[0]))
    observations = {}
    for key in group["obs"]:
        values = group["obs"][key][()]
        if values.shape[0] != length:
            raise RobomimicFileError(f"{where}, key obs/{key}: {values.shape[0]} rows, expected "
                                     f"num_samples = {length}")
        if "next_obs" in group and key in group["next_obs"]:
            final = group["next_obs"][key][length - 1:length]
        else:  # no s_T on file: repeat the last observation
            final = values[-1:]
        observations[key] = np.concatenate([values, final])
    actions = group["actions"][()]
    rewards = group["rewards"][()] if "rewards" in group else None
    dones = group["dones"][()] if "dones" in group else np.zeros(length)
    try:
        return Trajectory(observations=observations, actions=actions, rewards=rewards,
                          terminated=bool(dones[-1]) if len(dones) else False)
    except ValueError as error:
        raise RobomimicFileError(f"{where}: {error}") from error


def import_robomimic(source: str | os.PathLike[str], target: str | os.PathLike[str], *,
                     overwrite: bool = False) -> DemonstrationStore:
    """A new store at ``target`` holding every demo of the robomimic file ``source`` (in
    demo-number order, renumbered from 0). Every demo is read and checked before the store
    is written; its masks (renumbered) and ``env_args`` are kept. (robomimic's
    ``data.attrs["total"]`` counts samples; the store's counts episodes.)"""
    import h5py

    source, target = Path(source), Path(target)
    if not source.is_file():
        raise FileNotFoundError(f"{source}: no such file")
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to "
                              "replace it")
    try:
        with h5py.File(source, "r") as handle:
            if "data" not in handle:
                raise RobomimicFileError(f"{source}: no group 'data'; not a robomimic file")
            data = handle["data"]
            names = _demo_names(source, data)
            episodes = [_episode(source, name, data[name]) for name in names]
            env_args = json.loads(data.attrs.get("env_args", "{}"))
            masks = {str(k): [m.decode() if isinstance(m, bytes) else str(m)
                              for m in handle["mask"][k][()]]
                     for k in handle.get("mask", {})}
    except OSError as error:
        raise RobomimicFileError(f"{source}: not a readable HDF5 file (truncated or "
                                 f"damaged?): {error}") from error
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(target)
    with published(tmp, target):
        store = DemonstrationStore.create(tmp, str(env_args.get("env_name", source.stem)),
                                          env_args.get("env_kwargs", {}), overwrite=True)
        if episodes:
            store.append(episodes)
        renumber = {name: f"demo_{index}" for index, name in enumerate(names)}
        with GuardedFile(tmp) as raw, h5py.File(raw, "r+") as handle:
            for key, members in masks.items():
                kept = [renumber[m] for m in members if m in renumber]
                group = handle.require_group("mask")
                if key in group:
                    del group[key]
                group.create_dataset(key, data=np.array(kept, dtype="S"))
            if "type" in env_args:
                stored = json.loads(handle["data"].attrs["env_args"])
                handle["data"].attrs["env_args"] = json.dumps({**stored,
                                                               "type": env_args["type"]})
        if raw.failure is not None:
            raise raw.failure
    return DemonstrationStore(target)


def export_robomimic(store_path: str | os.PathLike[str], target: str | os.PathLike[str], *,
                     overwrite: bool = False) -> Path:
    """Write the store at ``store_path`` as a standalone robomimic file at ``target``
    (atomically): obs, next_obs, actions, rewards, dones, labels, masks and env_args."""
    import h5py

    store = DemonstrationStore(store_path)
    target = Path(target)
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to "
                              "replace it")
    target.parent.mkdir(parents=True, exist_ok=True)
    check_space(target, store.path.stat().st_size)  # at least what the store holds
    tmp = _temporary(target)
    with published(tmp, target):
        with reading(store.path) as source, GuardedFile(tmp) as raw, \
                h5py.File(raw, "w") as out:
            data = out.create_group("data")
            total = int(source["data"].attrs["total"])
            data.attrs["total"] = sum(int(source["data"][f"demo_{i}"].attrs["num_samples"])
                                      for i in range(total))
            data.attrs["env_args"] = source["data"].attrs["env_args"]
            for index in range(total):
                name = f"demo_{index}"
                group = source["data"][name]
                demo = data.create_group(name)
                demo.attrs["num_samples"] = int(group.attrs["num_samples"])
                for kind in ("obs", "next_obs"):
                    folder = demo.create_group(kind)
                    for key in group["obs"]:
                        _write_dataset(folder, key, group[kind][key][()] if kind in group
                                       else np.concatenate([group["obs"][key][1:],
                                                            group["final_obs"][key][()]]))
                labels = json.loads(group.attrs.get("mimetic_labels", "[]"))
                for key in ("actions", "rewards", "dones", *labels):
                    _write_dataset(demo, key, group[key][()])
            if "mask" in source:
                masks = out.create_group("mask")
                for key in source["mask"]:
                    masks.create_dataset(key, data=source["mask"][key][()])
        if raw.failure is not None:  # HDF5 wrote past a limit (latched, not raised)
            raise raw.failure
    return target
