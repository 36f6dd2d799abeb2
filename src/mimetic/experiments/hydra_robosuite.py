"""``mimetic run hydra-robosuite``: BC against HYDRA (Belkhale, Cui & Sadigh 2023) on robosuite
Lift, Stack and PickPlaceCan, at equal demonstrations.

Demonstrations come from the scripted, noisy waypoint demonstrators of
:mod:`mimetic.envs.robosuite_experts` (only successful episodes are kept, and the share kept
is reported as the demonstrator's success rate). Methods, all trained on the same episodes:

* ``bc-gaussian``, ``bc-gmm``: behaviour cloning of the raw (noisy) actions;
* ``bc-gmm-relabelled``: BC (GMM) of the relabelled actions;
* ``hydra-raw``: HYDRA without action relabelling;
* ``hydra``: HYDRA (relabelled actions, mode and waypoint heads, the waypoint controller).

For every task, number of demonstrations, method and training seed (each seed its own
demonstrations), the policy is evaluated on the same test episodes (paired seeds, disjoint
from every demonstration seed), :data:`EPISODE_BATCH` of them in lockstep
(:func:`mimetic.evaluation.episodes.evaluate_policy`). Success rates carry 95% Student-t
intervals over the per-seed means (the two-way bootstrap over seeds and episodes beside
them), and HYDRA's paired differences against each baseline are paired t-tests over the
seeds, Holm-adjusted over every difference of the task's table (no significance from fewer
than 3 seeds). Plots (``plots/``): success against demonstrations per task, and one HYDRA
episode's mode sequence; videos (``videos/``) of HYDRA and BC on the same test episode.

Each training seed's demonstrations and each (demonstrations, method, training seed) learner
are cells of the study, run on spawned worker processes (MuJoCo's EGL does not survive a
fork); ``--resume RUN_DIR`` recomputes only the missing ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.hydra import HydraLearnerConfig, relabel, train_hydra
from mimetic.collection.robosuite_demos import (
    Observation,
    Task,
    make_env,
    record_demonstrations,
)
from mimetic.core.configs import check_choices
from mimetic.core.extras import require
from mimetic.core.seeding import env_seeds, numpy_generator, stream
from mimetic.core.statistics import compare, interval_summary
from mimetic.core.types import Trajectory
from mimetic.envs.robosuite_experts import HORIZONS, ExpertConfig
from mimetic.evaluation.episodes import evaluate_policy
from mimetic.policies.hydra import HydraConfig
from mimetic.reporting.plots import save_figure
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table
from mimetic.training.config import TrainerConfig

METHODS = ("bc-gaussian", "bc-gmm", "bc-gmm-relabelled", "hydra-raw", "hydra")
LABELS = {"bc-gaussian": "BC (Gaussian)", "bc-gmm": "BC (GMM)",
          "bc-gmm-relabelled": "BC (GMM), relabelled", "hydra-raw": "HYDRA, no relabelling",
          "hydra": "HYDRA"}
TEST, DEMOS, BOOTSTRAP = 0, 1, 2
"""Children of a task's stream (demonstrations: ``(1, r)`` for training seed ``r``)."""
EPISODE_BATCH = 4
"""Test episodes stepped together. Each is its own robosuite environment (about 175 MB and
1.3 s to build with state observations, 440 MB with cameras), while a policy call is a
small part of a 10 ms step, so a few at a time."""


def _trainer(steps: int, batch_size: int) -> TrainerConfig:
    return TrainerConfig(steps=steps, batch_size=batch_size, checkpoint_every=0)


@dataclass(frozen=True)
class HydraRobosuiteStudyConfig:
    """The HYDRA vs BC comparison on robosuite (module docstring)."""

    tasks: tuple[Task, ...] = ("Lift", "Stack", "PickPlaceCan")
    """robosuite tasks, each with its own scripted demonstrator."""
    observation: Observation = "state"
    """What the learners see: state (proprio + object state) or pixels (agentview and
    eye-in-hand 84 x 84 cameras + proprio)."""
    demonstrations: tuple[int, ...] = (10, 25)
    """Successful demonstrations per training seed (the success-vs-demonstrations axis)."""
    methods: tuple[str, ...] = METHODS
    """Which of the five methods to run."""
    training_seeds: int = 3
    """Training seeds (each with its own demonstrations)."""
    evaluation_episodes: int = 50
    """Paired test episodes per method and seed."""
    steps: int = 3000
    """Gradient steps of every learner."""
    batch_size: int = 256
    """Windows per gradient step (camera runs: 64 keeps a step under a second on a CPU)."""
    hydra: HydraConfig = field(default_factory=HydraConfig)
    """HYDRA's network, alpha and test-time controller. The BC baselines use the same
    encoder and fusion MLP (hydra.network) with their own head (Gaussian or GMM)."""
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    """The demonstrators: controller, noise, dense phases."""
    videos: bool = True
    """Write one test episode of HYDRA and of BC (GMM) per task as mp4."""
    save_demonstrations: bool = True
    """Write training seed 0's demonstrations (with w and m) to a store in the run
    directory (`mimetic train hydra --data` reads it)."""
    run: RunField = field(default_factory=lambda: RunOptions(workers=2))
    """Seed (demonstrations, test episodes), workers (the demonstrations of each training
    seed and the (demonstrations, method, seed) learners in parallel, spawned processes;
    default 2), --quick (Lift only, 5 demonstrations, 1 seed, 5 episodes, 200 steps),
    output, resume."""

    def __post_init__(self) -> None:
        check_choices(self)
        unknown = sorted(set(self.methods) - set(METHODS))
        if unknown or not self.methods:
            raise ValueError(f"methods: expected some of {METHODS}, got {self.methods}")
        if not self.demonstrations or min(self.demonstrations) < 1:
            raise ValueError(f"demonstrations: expected positive counts, got "
                             f"{self.demonstrations}")
        for name in ("training_seeds", "evaluation_episodes", "steps", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if not self.tasks:
            raise ValueError("tasks: expected at least one task")

    def effective(self) -> HydraRobosuiteStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        return replace(self, tasks=("Lift",), demonstrations=(5,), training_seeds=1,
                       evaluation_episodes=5, steps=200)


# ------------------------------------------------------------------------------ helpers
def _learner(config: HydraRobosuiteStudyConfig, method: str, seed_index: int) -> Any:
    trainer = replace(_trainer(config.steps, config.batch_size), seed=seed_index)
    if method.startswith("bc"):
        head: Literal["gaussian", "gmm"] = "gaussian" if method == "bc-gaussian" else "gmm"
        return LearnerConfig(replace(config.hydra.network, head=head), trainer)
    return HydraLearnerConfig(config.hydra, trainer)


class _ModeLogged:
    """A HYDRA policy whose per-episode mode logs (``mode_logs[i]``: 1 dense, 0 waypoint per
    executed step) are kept across the lockstep batches of one evaluation."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.logs: list[list[int]] = []
        self._open = False

    def _collect(self) -> None:
        if self._open:
            self.logs += [list(log) for log in self.policy.mode_logs]
            self._open = False

    def reset(self, n: int = 1, generators: Sequence[Any] | None = None) -> None:
        self._collect()
        self.policy.reset(n, generators)
        self._open = True

    def act_batch(self, observations: Any, episodes: Sequence[int] | None = None
                  ) -> np.ndarray:
        return np.asarray(self.policy.act_batch(observations, episodes))

    def episode_logs(self) -> list[list[int]]:
        """Every evaluated episode's mode log, in the order of the seeds."""
        self._collect()
        return self.logs


def evaluate(policy: Any, task: str, observation: str, seeds: list[int],
             video: Path | None = None) -> dict[str, Any]:
    """Success, episode length and (HYDRA) the share of dense steps on each test seed; the
    first episode's mode sequence; an mp4 of the first episode when ``video`` is given."""
    actor = _ModeLogged(policy) if hasattr(policy, "mode_logs") else policy
    evaluation = evaluate_policy(partial(make_env, task, observation, video is not None),
                                 actor, seeds, horizon=HORIZONS[task],
                                 batch_size=EPISODE_BATCH, render=int(video is not None))
    logs = actor.episode_logs() if isinstance(actor, _ModeLogged) else [[] for _ in seeds]
    first = evaluation.episodes[0]
    if video is not None and first.frames:
        from mimetic.evaluation.video import write_video

        write_video(first.frames, video)
    return {"success": evaluation.success.astype(np.float64), "length": evaluation.lengths,
            "dense_fraction": np.array([float(np.mean(log)) if log else float("nan")
                                        for log in logs]),
            "first_modes": logs[0]}


def _job(job: tuple[Any, ...]) -> dict[str, Any]:
    config, task, count, method, seed_index, demos, test_seeds, video = job
    data = demos[:count]
    if method in ("bc-gmm-relabelled", "hydra"):
        data = [relabel(t, config.hydra.controller, config.hydra.pose_key) for t in data]
    if method.startswith("bc"):
        policy: Any = train_bc(data, _learner(config, method, seed_index), progress=False)
    else:
        policy = train_hydra(data, _learner(config, method, seed_index), progress=False)
    policy.eval()
    return evaluate(policy, task, config.observation, test_seeds,
                    None if video is None else Path(video))


def _demos_job(job: tuple[Any, ...]) -> tuple[list[Trajectory], int]:
    task, observation, count, seeds, expert = job
    return record_demonstrations(task, observation, count, seeds, expert)


# --------------------------------------------------------------------------------- run
def run(config: HydraRobosuiteStudyConfig) -> Path:
    """The comparison on every task; returns the run directory."""
    from mimetic.envs.robosuite import require_robosuite

    require_robosuite()
    config = config.effective()
    require(*(["video"] if config.videos else []), what="hydra-robosuite videos")
    study = Study.start("hydra-robosuite", config)
    summary: dict[str, Any] = {"tasks": {}, "observation": config.observation,
                               "training_seeds": config.training_seeds,
                               "evaluation_episodes": config.evaluation_episodes,
                               "steps": config.steps, "batch_size": config.batch_size}
    lines: list[str] = []
    console: list[str] = []
    for task in config.tasks:
        result = _run_task(study, config, task)
        summary["tasks"][task] = result
        lines += report(task, result, config)
        console += report(task, result, config, markdown=False)
    return study.finish(summary, ["# hydra-robosuite", "", *lines], console)


def _run_task(study: Study, config: HydraRobosuiteStudyConfig, task: str) -> dict[str, Any]:
    root = study.stream(("Lift", "Stack", "PickPlaceCan").index(task))
    most = max(config.demonstrations)
    demo_seeds = [env_seeds(stream(root, DEMOS, r), 3 * most + 10)
                  for r in range(config.training_seeds)]
    test_seeds = env_seeds(stream(root, TEST), config.evaluation_episodes,
                           exclude=[s for seeds in demo_seeds for s in seeds])
    spawned = study.executor(start_method="spawn")  # MuJoCo's EGL and fork
    recorded = study.cells(
        _demos_job, [(task, config.observation, most, seeds, config.expert)
                     for seeds in demo_seeds],
        [f"{task}/demonstrations/seed-{r}" for r in range(config.training_seeds)],
        f"{task}: demonstrations", executor=spawned)
    demos = [d for d, _ in recorded]
    attempted = sum(a for _, a in recorded)
    if config.save_demonstrations:
        from mimetic.data.store import DemonstrationStore

        store_path = study.path / f"{task.lower()}-demonstrations.hdf5"
        store_path.unlink(missing_ok=True)  # a resumed run writes it again
        store = DemonstrationStore.create(
            store_path, f"robosuite/{task}",
            {"task": task, "observation": config.observation, "controller": "OSC_POSE",
             "demonstrator": "scripted", "training_seed": 0})
        store.append(demos[0])
    jobs, keys = [], []
    for count in config.demonstrations:
        for method in config.methods:
            for r in range(config.training_seeds):
                video = None
                if config.videos and r == 0 and count == most and method in ("hydra", "bc-gmm"):
                    video = str(study.run_dir.file(f"videos/{task.lower()}-{method}.mp4"))
                jobs.append((config, task, count, method, r, demos[r], test_seeds, video))
                keys.append(f"{task}/{count}-demos/{method}/seed-{r}")
    outcomes = study.cells(_job, jobs, keys, f"{task}: train and evaluate", executor=spawned)
    generator = numpy_generator(stream(root, BOOTSTRAP))
    cells: dict[str, dict[str, Any]] = {}
    successes: dict[tuple[int, str], np.ndarray] = {}
    for count in config.demonstrations:
        for method in config.methods:
            rows = [o for j, o in zip(jobs, outcomes, strict=True)
                    if j[2] == count and j[3] == method]
            success = np.stack([o["success"] for o in rows])
            successes[(count, method)] = success
            dense = np.concatenate([o["dense_fraction"] for o in rows])
            cell = {"success": interval_summary(success, generator),
                    "length": float(np.mean([o["length"].mean() for o in rows])),
                    "per_seed": [float(s.mean()) for s in success],
                    "episodes": success.astype(int).tolist()}
            if method.startswith("hydra"):
                cell["dense_fraction"] = float(np.nanmean(dense))
                if count == most:  # the episode of the videos: seed 0, first test episode
                    cells[f"{method}_modes"] = {"modes": rows[0]["first_modes"]}
            cells[f"{count}/{method}"] = cell
    pairs = [("hydra", m) for m in config.methods if m != "hydra" and "hydra" in config.methods]
    if {"bc-gmm", "bc-gmm-relabelled"} <= set(config.methods):
        pairs.append(("bc-gmm-relabelled", "bc-gmm"))  # what relabelling does for BC
    compared = [(count, method, baseline) for count in config.demonstrations
                for method, baseline in pairs]
    comparisons = compare({(LABELS[m], f"{LABELS[b]} at {c} demonstrations"):
                           successes[(c, m)] - successes[(c, b)] for c, m, b in compared},
                          what="success rate")
    differences = [{**comparison.to_json(), "demonstrations": count, "method": method,
                    "baseline": baseline}
                   for (count, method, baseline), comparison in zip(compared, comparisons,
                                                                    strict=True)]
    demo_steps = [len(t) for d in demos for t in d]
    dense_share = [float(np.mean((t.labels or {})["modes"])) for d in demos for t in d]
    result = {"demonstrator_success": most * config.training_seeds / attempted,
              "demonstrator_attempts": attempted, "demonstration_length": float(
                  np.mean(demo_steps)), "demonstration_dense_share": float(np.mean(dense_share)),
              "test_seeds": test_seeds, "cells": cells, "differences": differences}
    result["plots"] = [study.relative(p) for p in _plots(study, config, task, cells)]
    result["videos"] = sorted(study.relative(j[-1]) for j in jobs if j[-1] is not None)
    return result


def _plots(study: Study, config: HydraRobosuiteStudyConfig, task: str,
           cells: dict[str, Any]) -> list[Path]:
    from matplotlib.figure import Figure

    paths = []
    figure = Figure(figsize=(5.6, 3.8), layout="constrained")
    axis = figure.subplots()
    counts = list(config.demonstrations)
    spread = 0.012 * (max(counts) - min(counts) or 10)  # side by side, so the bars show
    for index, method in enumerate(config.methods):
        means = [cells[f"{c}/{method}"]["success"]["mean"] for c in counts]
        low = [m - cells[f"{c}/{method}"]["success"]["low"] for c, m in zip(counts, means,
                                                                             strict=True)]
        high = [cells[f"{c}/{method}"]["success"]["high"] - m for c, m in zip(counts, means,
                                                                               strict=True)]
        shift = (index - (len(config.methods) - 1) / 2) * spread
        axis.errorbar([c + shift for c in counts], means, yerr=[low, high], marker="o",
                      capsize=3, label=LABELS[method])
    axis.set(xlabel="demonstrations per seed", ylabel="success rate", ylim=(-0.02, 1.02),
             title=f"{task} ({config.observation}): success vs demonstrations")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    path = study.plot_path(f"{task.lower()}-success")
    save_figure(figure, path, dpi=110)
    paths.append(path)
    modes = cells.get("hydra_modes", {}).get("modes")
    if modes:
        figure = Figure(figsize=(6.4, 1.8), layout="constrained")
        axis = figure.subplots()
        axis.step(np.arange(len(modes)), modes, where="post")
        axis.set(xlabel="step", yticks=[0, 1], yticklabels=["waypoint", "dense"],
                 title=f"{task}: HYDRA's mode over one test episode")
        path = study.plot_path(f"{task.lower()}-modes")
        save_figure(figure, path, dpi=110)
        paths.append(path)
    return paths


def report(task: str, result: dict[str, Any], config: HydraRobosuiteStudyConfig,
           markdown: bool = True) -> list[str]:
    """The markdown lines of one task (``markdown=False``: the same as console text)."""
    def text(value: str) -> str:
        return escape(value) if markdown else value

    rows = [[LABELS[method], *[interval(result["cells"][f"{count}/{method}"]["success"])
                               for count in config.demonstrations]]
            for method in config.methods]
    lines = [f"## {task} ({config.observation})", "", text(
        f"Demonstrator: {result['demonstrator_success']:.2f} success over "
        f"{result['demonstrator_attempts']} noisy episodes (only successes kept); "
        f"{result['demonstration_length']:.0f} steps per demonstration, "
        f"{result['demonstration_dense_share']:.2f} of them dense. "
        f"{config.training_seeds} training seeds x {config.evaluation_episodes} paired "
        f"test episodes; {config.steps} steps at batch {config.batch_size}. Intervals: 95% "
        "Student t over the per-seed means; differences by a paired t-test over the seeds, "
        f"Holm-adjusted over the {len(result['differences'])} below (no significance from "
        "fewer than 3 seeds)."), "",
        *markdown_table(["method", *[f"{c} demos" for c in config.demonstrations]], rows,
                        raw=not markdown), ""]
    lines += [f"- {text(d['sentence'])}" for d in result["differences"]]
    if markdown:
        lines += ["", *[f"![{escape(Path(p).stem)}]({p})" for p in result["plots"]]]
        lines += [f"- [{escape(Path(v).stem)}]({v})" for v in result["videos"]]
    lines.append("")
    return lines
