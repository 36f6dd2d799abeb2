"""``mimetic record robosuite``: demonstrations of a robosuite task (Lift, Stack, PickPlaceCan)
labelled as HYDRA reads them (Belkhale, Cui & Sadigh 2023): ``(s, a, w, m)`` with the
waypoint ``w`` and the mode ``m`` (0 waypoint, 1 dense) beside each action, from the noisy
scripted demonstrator (:mod:`mimetic.envs.robosuite_experts`) or from a person at the
keyboard (:mod:`mimetic.envs.robosuite_teleop`), appended to a demonstration store.

:func:`record_demonstrations` is also how ``mimetic run hydra-robosuite`` collects its
demonstrations. Needs the extra ``robosuite``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.core.configs import check_choices
from mimetic.core.seeding import env_seeds, seed_sequence, stream
from mimetic.core.types import Trajectory
from mimetic.envs.robosuite_experts import HORIZONS, ExpertConfig

Task = Literal["Lift", "Stack", "PickPlaceCan"]
Observation = Literal["state", "pixels"]
DEMOS = 1
"""Child of the root seed the recorded episodes' environment seeds come from (the stream
``hydra-robosuite`` draws its demonstrations from)."""


def make_env(task: str, observation: str, render: bool = False) -> Any:
    """A :class:`~mimetic.envs.robosuite.RobosuiteEnv` of ``task`` with its horizon."""
    from mimetic.envs.robosuite import RobosuiteEnv

    return RobosuiteEnv(task, observation, max_episode_steps=HORIZONS[task],
                        render_mode="rgb_array" if render else None)


def record_demonstrations(task: str, observation: str, count: int, seeds: list[int],
                          expert: ExpertConfig) -> tuple[list[Trajectory], int]:
    """The first ``count`` successful demonstrations over ``seeds``, and how many episodes
    were attempted."""
    from mimetic.envs.robosuite_experts import scripted_demonstration

    env = make_env(task, observation)
    demos: list[Trajectory] = []
    attempted = 0
    try:
        for seed in seeds:
            if len(demos) == count:
                break
            trajectory, success = scripted_demonstration(env, seed, expert)
            attempted += 1
            if success:
                demos.append(trajectory)
    finally:
        env.close()
    if len(demos) < count:
        raise RuntimeError(f"{task}: the demonstrator succeeded in {len(demos)} of "
                           f"{attempted} episodes, fewer than the {count} demonstrations "
                           "asked for")
    return demos, attempted


@dataclass(frozen=True)
class RobosuiteDemosConfig:
    """Record HYDRA demonstrations (s, a, w, m) of a robosuite task into a store."""

    out: str = "robosuite-demos.hdf5"
    """The demonstration store to create or extend (HDF5, robomimic layout, with the labels
    waypoints and modes beside the actions)."""
    task: Task = "Lift"
    """The robosuite task."""
    observation: Observation = "state"
    """What is recorded: state, or pixels (two 84 x 84 cameras + proprio)."""
    demonstrator: Literal["scripted", "keyboard"] = "scripted"
    """The noisy scripted waypoint demonstrator, or a person at the keyboard (a pygame
    window; `m` toggles the mode label, see docs/hydra.md)."""
    episodes: int = 10
    """Episodes to record (scripted: successful ones)."""
    seed: int = 0
    """Root of the episodes' environment seeds."""
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    """The scripted demonstrator's settings."""
    max_steps: int = 0
    """Keyboard: the longest episode in steps (0: the task's horizon)."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.episodes < 1 or self.max_steps < 0:
            raise ValueError(f"episodes, max_steps: expected >= 1 and >= 0, got "
                             f"{self.episodes} and {self.max_steps}")
        if not self.out:
            raise ValueError("out: expected a file name, e.g. --out demos.hdf5")


def record(config: RobosuiteDemosConfig) -> Path:
    """Record the episodes and append them to ``config.out`` (atomically); returns it."""
    from mimetic.data.store import DemonstrationStore
    from mimetic.envs.robosuite import require_robosuite

    require_robosuite()
    path = Path(config.out)
    store = (DemonstrationStore(path) if path.exists() else None)
    seeds = env_seeds(stream(seed_sequence(config.seed), DEMOS), 3 * config.episodes + 10)
    if config.demonstrator == "scripted":
        demos, attempted = record_demonstrations(config.task, config.observation,
                                                 config.episodes, seeds, config.expert)
        print(f"{config.task}: {len(demos)} successful demonstrations in {attempted} episodes")
    else:
        from mimetic.envs.robosuite import RobosuiteEnv
        from mimetic.envs.robosuite_teleop import KeyboardTeleop

        env = RobosuiteEnv(config.task, config.observation,
                           max_episode_steps=HORIZONS[config.task], render_mode="rgb_array")
        teleop = KeyboardTeleop(env)
        demos = []
        try:
            for seed in seeds[:config.episodes]:
                trajectory, success = teleop.record(seed, config.max_steps or None)
                demos.append(trajectory)
                print(f"episode {len(demos)}: {len(trajectory)} steps, success {success}, "
                      f"{float(np.mean(trajectory.labels['modes'])):.2f} of them dense")  # type: ignore[index]
        finally:
            teleop.close()
            env.close()
    if store is None:
        store = DemonstrationStore.create(path, f"robosuite/{config.task}", {
            "task": config.task, "observation": config.observation,
            "controller": "OSC_POSE", "demonstrator": config.demonstrator})
    indices = store.append(demos)
    print(f"{path}: episodes {indices[0]}..{indices[-1]} written ({len(store)} in all)")
    return path
