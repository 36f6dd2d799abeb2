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

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from mimetic.algorithms.store_job import StoreJobConfig
from mimetic.control.waypoints import WaypointControllerConfig, relabel_actions
from mimetic.core.types import Trajectory
from mimetic.data.windows import WindowDataset
from mimetic.policies.hydra import HydraConfig, HydraPolicy
from mimetic.training.config import TrainerConfig
from mimetic.training.policy import train_policy
from mimetic.training.trainer import TrainingResult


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


def train_hydra(data: Sequence[Trajectory] | WindowDataset,
                config: HydraLearnerConfig | None = None, **options: Any) -> HydraPolicy:
    """Train a :class:`HydraPolicy` on labelled demonstrations (relabel them first with
    :func:`relabel` for full HYDRA); options as
    :func:`mimetic.training.policy.train_policy`."""
    config = config or HydraLearnerConfig()
    return train_policy("hydra", data, config.policy, config.trainer,  # type: ignore[return-value]
                        **options).policy


# ----------------------------------------------------------------- mimetic train hydra
@dataclass(frozen=True)
class TrainHydraConfig(StoreJobConfig):
    """HYDRA from a demonstration store whose episodes carry waypoints and modes."""

    name: ClassVar[str] = "hydra"
    policy: HydraConfig = field(default_factory=HydraConfig)
    """The network, alpha and the controller."""
    relabel: bool = True
    """Relabel the waypoint segments' actions first (HYDRA); False trains on the store's
    actions as recorded ("HYDRA without relabelling")."""

    def prepare(self, windows: WindowDataset) -> None:
        if self.relabel:
            relabel_windows(windows, self.policy.controller, self.policy.pose_key)

    def report(self, result: TrainingResult, windows: WindowDataset
               ) -> tuple[dict[str, Any], str]:
        return open_loop_report(result, windows)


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


def open_loop_report(result: TrainingResult, windows: Any) -> tuple[dict[str, Any], str]:
    """The trained policy acting on the recorded observations of episode 0 (open loop, as
    it will at test time: its history, mode threshold and execution, track or servo): how
    often its executed mode agrees with the recorded label."""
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
