"""``mimetic bench irl-continuous``: environment steps per second of the whole inverse-RL loop.

For each task and method, one run of ``steps`` environment steps of the full loop --
rollouts, the reward update (GAIL's / AIRL's discriminator, GCL's importance-sampled cost
step) and the PPO update -- on one torch thread, from the same demonstrations, with the same
PPO settings, beside imitation 1.0.1's GAIL and AIRL (``--reference-python``, a venv set up
as ``mimetic/peers/irl_reference.py`` describes) in the same run. Figures: wall-clock steps per
second and steps per CPU second (the latter is less sensitive to other load on a shared
machine; the load average is printed beside them). Learning quality is measured by
``mimetic run irl-continuous`` (``docs/irl-continuous.md``), not here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from mimetic import peers
from mimetic.collection.rollouts import rollout
from mimetic.core.configs import check_choices
from mimetic.core.seeding import env_seeds, stream
from mimetic.envs.irl_tasks import TASK_NAMES, TaskName, continuous_irl_task
from mimetic.irl.adversarial import AdversarialConfig
from mimetic.irl.continuous import IrlLearnerConfig, learn_reward
from mimetic.irl.gcl import GCLConfig
from mimetic.irl.imitation_peer import imitation_reference
from mimetic.irl.ppo import PPOConfig
from mimetic.irl.transitions import transitions_of
from mimetic.reporting.runs import RunDirectory

BenchTask = TaskName
BenchMethod = Literal["gail", "airl", "gcl"]


@dataclass(frozen=True)
class IrlContinuousBenchConfig:
    """Settings of the inverse-RL loop benchmark."""

    tasks: tuple[BenchTask, ...] = TASK_NAMES
    """Tasks to time ('reacher' and 'double-pendulum' need the 'mujoco' extra)."""
    methods: tuple[BenchMethod, ...] = ("gail", "airl", "gcl")
    """mimetic's methods to time (imitation has GAIL and AIRL)."""
    steps: int = 30_720
    """Environment steps per timed run (16 rounds of 8 x 240)."""
    demonstrations: int = 20
    """Expert episodes the runs learn from."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The RL step (the same settings are passed to imitation's PPO)."""
    adversarial: AdversarialConfig = field(default_factory=AdversarialConfig)
    """GAIL's and AIRL's discriminators (batch and updates are passed to imitation too)."""
    gcl: GCLConfig = field(default_factory=GCLConfig)
    """GCL's cost update."""
    reference_python: str | None = None
    """Python of a venv with imitation 1.0.1 (mimetic/peers/irl_reference.py); None: ours
    only."""
    seed: int = 0
    """Seed of the demonstrations and the learners."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.steps < 1 or self.demonstrations < 1:
            raise ValueError(f"steps and demonstrations: expected >= 1, got {self.steps} and "
                             f"{self.demonstrations}")
        if not self.tasks or not self.methods:
            raise ValueError("tasks and methods: expected at least one of each")


def run(config: IrlContinuousBenchConfig) -> Path:
    """Time every (task, method) and the peer's; returns the run directory."""
    if config.reference_python is not None:  # before anything is timed or written
        peers.require(config.reference_python, "irl")
    run_dir = RunDirectory.create("bench-irl-continuous", config.out_root)
    run_dir.write_config(config)
    load_before = list(os.getloadavg())
    rows: list[dict[str, Any]] = []
    for number, name in enumerate(config.tasks):
        task = continuous_irl_task(name)
        expert = task.expert()
        env = task.make()
        demos = []
        for seed in env_seeds(stream(config.seed, number), config.demonstrations):
            expert.reset()
            demos.append(rollout(env, expert.label, task.horizon, seed).trajectory)
        env.close()
        transitions = transitions_of(demos)
        for method in config.methods:
            learner = IrlLearnerConfig(method=method, steps=config.steps, ppo=config.ppo,
                                       adversarial=config.adversarial, gcl=config.gcl,
                                       seed=config.seed)
            result = learn_reward(task.make, transitions, learner, progress=True,
                                  description=f"{name} {method}")
            rows.append({"task": name, "library": "mimetic", "method": method,
                         "env_steps": result.env_steps, "seconds": result.seconds,
                         "cpu_seconds": result.cpu_seconds})
        if config.reference_python is not None:
            for method in ("gail", "airl"):
                learner = IrlLearnerConfig(method=method, steps=config.steps, ppo=config.ppo,
                                           adversarial=config.adversarial, gcl=config.gcl)
                peer = imitation_reference(config.reference_python, method, task, transitions,
                                           learner, config.seed, [0], run_dir.path / "peer")
                rows.append({"task": name, "library": "imitation 1.0.1", "method": method,
                             "env_steps": peer["env_steps"], "seconds": peer["wall_seconds"],
                             "cpu_seconds": peer["cpu_seconds"],
                             "versions": peer.get("versions", {})})
    for row in rows:
        row["steps_per_second"] = row["env_steps"] / max(row["seconds"], 1e-9)
        row["steps_per_cpu_second"] = row["env_steps"] / max(row["cpu_seconds"], 1e-9)
    summary = {"rows": rows, "load_before": load_before, "load_after": list(os.getloadavg()),
               "ratios": _ratios(rows)}
    run_dir.write_summary(summary)
    text = _markdown(summary)
    run_dir.write_markdown(text)
    print(text)
    run_dir.close()
    return run_dir.path


def _ratios(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """mimetic's steps per CPU second over imitation's, per task and method."""
    out = []
    for row in rows:
        if row["library"] != "mimetic":
            continue
        for other in rows:
            if (other["library"] != "mimetic" and other["task"] == row["task"]
                    and other["method"] == row["method"]):
                out.append({"task": row["task"], "method": row["method"],
                            "cpu_ratio": row["steps_per_cpu_second"]
                            / other["steps_per_cpu_second"],
                            "wall_ratio": row["steps_per_second"] / other["steps_per_second"]})
    return out


def _markdown(summary: dict[str, Any]) -> str:
    before = " ".join(f"{v:.2f}" for v in summary["load_before"])
    after = " ".join(f"{v:.2f}" for v in summary["load_after"])
    lines = ["# bench irl-continuous: environment steps per second of the whole loop", "",
             f"Load average before: {before}; after: {after}. One torch thread each.", "",
             "| task | library | method | env steps | wall s | steps/s | steps/CPU s |",
             "|---|---|---|---|---|---|---|"]
    for row in summary["rows"]:
        lines.append(f"| {row['task']} | {row['library']} | {row['method'].upper()} | "
                     f"{row['env_steps']} | {row['seconds']:.1f} | "
                     f"{row['steps_per_second']:.0f} | {row['steps_per_cpu_second']:.0f} |")
    if summary["ratios"]:
        lines += ["", "mimetic / imitation (steps per CPU second; wall clock in brackets):", ""]
        lines += [f"- {r['task']} {r['method'].upper()}: {r['cpu_ratio']:.2f}x "
                  f"({r['wall_ratio']:.2f}x)" for r in summary["ratios"]]
    return "\n".join(lines) + "\n"

