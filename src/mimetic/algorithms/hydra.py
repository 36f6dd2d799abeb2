"""HYDRA (Belkhale, Cui & Sadigh 2023): imitation with hybrid actions, on the training core.

Two steps, as in the paper:

1. **Action relabelling** (:func:`relabel`): in every waypoint segment (``m = 0``) the
   demonstrator's noisy low-level actions are replaced by the actions the waypoint controller
   would take toward ``w`` from the recorded pose
   (:func:`mimetic.control.waypoints.relabel_actions`); dense segments are kept.
2. **Training** :class:`mimetic.policies.hydra.HydraPolicy` on ``(s, a, w, m)`` with
   ``L = L_a + L_m`` (:func:`train_hydra`).

``mimetic train hydra --data FILE.hdf5`` trains from a store whose episodes carry the labels
``waypoints`` and ``modes`` (written by :mod:`mimetic.envs.robosuite_experts` or by keyboard
teleoperation, :mod:`mimetic.envs.robosuite_teleop`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.control.waypoints import WaypointControllerConfig, relabel_actions
from mimetic.core.seeding import SeedLike, derive
from mimetic.core.types import Trajectory
from mimetic.data.normalization import NormalizationStats
from mimetic.data.windows import SequenceWindows, WindowDataset
from mimetic.policies.base import observation_dtypes, spec_from_data
from mimetic.policies.hydra import HydraConfig, HydraPolicy
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import TrainerConfig
from mimetic.training.trainer import TrainingResult, initial_generator, train


def relabel(trajectory: Trajectory, controller: WaypointControllerConfig | None = None,
            pose_key: str = "proprio") -> Trajectory:
    """The episode with HYDRA's relabelled actions (module docstring); needs the labels
    ``waypoints`` and ``modes`` and the pose (first 7 entries of ``pose_key``)."""
    labels = trajectory.labels or {}
    for key in ("waypoints", "modes"):
        if key not in labels:
            raise KeyError(f"relabel: the episode has no {key!r} label (labels: "
                           f"{sorted(labels)}); record demonstrations with (w, m)")
    if not isinstance(trajectory.observations, dict) or pose_key not in trajectory.observations:
        raise KeyError(f"relabel: the episode has no observation {pose_key!r} holding the "
                       "end-effector pose")
    pose = np.asarray(trajectory.observations[pose_key], dtype=np.float64)
    actions = relabel_actions(trajectory.actions, pose[:, :3], pose[:, 3:7],
                              labels["waypoints"], labels["modes"], controller)
    return Trajectory(observations=trajectory.observations, actions=actions,
                      rewards=trajectory.rewards, infos=trajectory.infos,
                      terminated=trajectory.terminated, labels=labels)


@dataclass(frozen=True)
class HydraLearnerConfig:
    """A HYDRA policy and how it is trained."""

    policy: HydraConfig = field(default_factory=HydraConfig)
    """The network, alpha and the test-time controller."""
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    """Optimisation, steps, batch, seed and cadence."""


def build_hydra_policy(data: WindowDataset, config: HydraConfig, seed: SeedLike = 0
                       ) -> HydraPolicy:
    """A freshly initialised policy for ``data`` (its spec and statistics from the data)."""
    shapes = data.observation_shapes()  # type: ignore[attr-defined]
    spec = spec_from_data(shapes, data.action_array(),  # type: ignore[attr-defined]
                          data.episode_lengths(),  # type: ignore[attr-defined]
                          discrete=False, observation_dtypes=observation_dtypes(data))
    stats = NormalizationStats.from_arrays(
        data.vector_arrays(skip=spec.image_keys()))  # type: ignore[attr-defined]
    return HydraPolicy(config, spec, stats).initialize(initial_generator(seed))


def windows_of(data: Sequence[Trajectory] | WindowDataset) -> WindowDataset:
    """Trajectories as HYDRA's windows; datasets pass through (checked)."""
    if isinstance(data, WindowDataset):
        if data.spec != HydraPolicy.window:
            raise ValueError(f"data: HYDRA trains on windows {HydraPolicy.window}, got "
                             f"{data.spec}")
        return data
    if not data:
        raise ValueError("trajectories: expected at least one demonstration")
    return SequenceWindows(list(data), HydraPolicy.window)


def train_hydra_result(data: Sequence[Trajectory] | WindowDataset,
                       config: HydraLearnerConfig | None = None, *,
                       run_dir: RunDirectory | None = None,
                       resume: str | os.PathLike[str] | None = None,
                       seed: SeedLike | None = None,
                       evaluator: Callable[[Any], dict[str, float]] | None = None,
                       series: str = "hydra", checkpoint_dir: str = "checkpoints",
                       progress: bool = True, context: Any = None) -> TrainingResult:
    """:func:`train_hydra` returning the trainer's full :class:`TrainingResult`."""
    config = config or HydraLearnerConfig()
    windows = windows_of(data)
    policy = build_hydra_policy(windows, config.policy, derive(seed, config.trainer.seed))
    return train(policy, windows, config.trainer, run_dir=run_dir, seed=seed,
                 evaluator=evaluator, resume=resume, series=series,
                 checkpoint_dir=checkpoint_dir, progress=progress, context=context)


def train_hydra(data: Sequence[Trajectory] | WindowDataset,
                config: HydraLearnerConfig | None = None, **options: Any) -> HydraPolicy:
    """Train a :class:`HydraPolicy` on labelled demonstrations (relabel them first with
    :func:`relabel` for full HYDRA); options as :func:`mimetic.algorithms.bc.train_bc`."""
    return train_hydra_result(data, config, **options).policy  # type: ignore[return-value]


# ----------------------------------------------------------------- mimetic train hydra
@dataclass(frozen=True)
class TrainHydraConfig:
    """HYDRA from a demonstration store whose episodes carry waypoints and modes."""

    data: str = ""
    """The demonstration store (see `mimetic data info FILE`)."""
    keys: tuple[str, ...] = ()
    """Observation keys the policy sees (default: every key of the store)."""
    policy: HydraConfig = field(default_factory=HydraConfig)
    """The network, alpha and the controller."""
    relabel: bool = True
    """Relabel the waypoint segments' actions first (HYDRA); False trains on the store's
    actions as recorded ("HYDRA without relabelling")."""
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    """Optimisation, steps, batch, seed and cadence."""
    resume: str | None = None
    """Continue from a checkpoint of an earlier run."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show a progress bar."""


def relabel_windows(windows: Any, controller: WaypointControllerConfig | None = None,
                    pose_key: str = "proprio") -> None:
    """Relabel the actions of a :class:`~mimetic.data.store.StoreWindows` in memory (the file
    is not touched): each action row's pose is the observation row of the same step."""
    for key in ("waypoints", "modes"):
        if key not in windows.labels:
            raise KeyError(f"{windows.path}: the episodes have no {key!r} label (labels: "
                           f"{sorted(windows.labels)}); record them with `mimetic record "
                           "robosuite`, or pass --no-relabel")
    if pose_key not in windows.vectors:
        raise KeyError(f"{windows.path}: no vector observation {pose_key!r} with the "
                       "end-effector pose")
    pose = windows.vectors[pose_key][np.arange(windows.actions.shape[0])
                                     + windows.episode_index]
    windows.actions = relabel_actions(windows.actions, pose[:, :3], pose[:, 3:7],
                                      windows.labels["waypoints"], windows.labels["modes"],
                                      controller).astype(windows.actions.dtype)


def run(config: TrainHydraConfig) -> Path | None:
    """Train on the store (relabelled first unless ``relabel`` is off); returns the run
    directory (on rank 0; None on other ranks)."""
    from mimetic.algorithms.store_job import train_from_store

    def trainer(windows: WindowDataset, run_dir: RunDirectory | None, context: Any
                ) -> TrainingResult:
        if config.relabel:
            relabel_windows(windows, config.policy.controller, config.policy.pose_key)
        return train_hydra_result(windows, HydraLearnerConfig(config.policy, config.trainer),
                                  run_dir=run_dir, resume=config.resume,
                                  progress=config.progress, context=context)

    return train_from_store("hydra", config, HydraPolicy.window, trainer, open_loop_report)


def open_loop_report(result: TrainingResult, windows: Any) -> tuple[dict[str, Any], str]:
    """The trained policy acting on the recorded observations of episode 0 (open loop, as
    it will at test time: mode threshold, waypoint chasing and its tolerances): how often its
    executed mode agrees with the recorded label."""
    policy: Any = result.policy
    policy.eval()
    policy.reset(seed=0)
    rows = np.flatnonzero(windows.episode_index == 0)
    batch = windows.batch(rows)
    for index in range(rows.size):
        policy.act({key: batch.observations[key][index, -1] for key in policy.shapes})
    executed = np.array(policy.mode_log)
    recorded = np.asarray(batch.labels["modes"])[:, 0]
    agreement = float(np.mean(executed == recorded))
    return ({"open_loop_mode_agreement": agreement, "open_loop_steps": int(rows.size)},
            f"; acting open loop on episode 0 its mode agrees with the labels on "
            f"{agreement:.0%} of {rows.size} steps")
