"""``mimetic run hydra-robosuite``: BC against HYDRA (Belkhale, Cui & Sadigh 2023) on robosuite
Lift, Stack and PickPlaceCan, at equal demonstrations.

Demonstrations come from the scripted, noisy waypoint demonstrators of
:mod:`mimetic.envs.robosuite_experts` (human-like minimum-jerk motion between waypoints, so
relabelling changes the actions; only successful episodes are kept, and the share kept is
reported as the demonstrator's success rate). Methods, all trained on the same episodes:

* ``bc-gaussian``, ``bc-gmm``: behaviour cloning of the raw (noisy) actions;
* ``bc-gmm-relabelled``: BC (GMM) of the relabelled actions;
* ``bc-rnn``, ``bc-rnn-relabelled``: BC-RNN (robomimic's LSTM-GMM) over the same history
  HYDRA reads, of the raw or relabelled actions;
* ``hydra-raw``: HYDRA (with history) without action relabelling;
* ``hydra-no-history``: HYDRA reading only the current observation;
* ``hydra``: HYDRA (history, relabelled actions, mode and waypoint heads, the waypoint
  controller).

Every HYDRA learner is evaluated under each test-time execution of ``executions`` (``track``:
the mode and the waypoint decided every step; ``servo``: a waypoint chased until reached),
each a row of the tables. For every task, number of demonstrations, method and training seed
(each seed its own demonstrations), the policy is evaluated on the same test episodes (paired
seeds, disjoint from every demonstration seed), :data:`EPISODE_BATCH` of them in lockstep
(:func:`mimetic.evaluation.episodes.evaluate_policy`). Each learner's training CPU time and
wall time are recorded (the study's budget). Success rates carry 95% Student-t
intervals over the per-seed means (the two-way bootstrap over seeds and episodes beside
them), and HYDRA's paired differences against each baseline are paired t-tests over the
seeds, Holm-adjusted over every difference of the task's table (no significance from fewer
than 3 seeds). Plots (``plots/``): success against demonstrations per task, and one HYDRA
episode's mode sequence; videos (``videos/``) of HYDRA and the first baseline on the same
test episode.

Each training seed's demonstrations and each (demonstrations, method, training seed) learner
are cells of the study, run on spawned worker processes (MuJoCo's EGL does not survive a
fork); ``--resume RUN_DIR`` recomputes only the missing ones.
"""

from __future__ import annotations

import time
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
from mimetic.policies.bc_rnn import BCRNNConfig
from mimetic.policies.hydra import HydraConfig
from mimetic.reporting.plots import save_figure
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table
from mimetic.training.config import TrainerConfig
from mimetic.training.policy import train_policy

METHODS = ("bc-gaussian", "bc-gmm", "bc-gmm-relabelled", "bc-rnn", "bc-rnn-relabelled",
           "hydra-raw", "hydra-no-history", "hydra")
LABELS = {"bc-gaussian": "BC (Gaussian)", "bc-gmm": "BC (GMM)",
          "bc-gmm-relabelled": "BC (GMM), relabelled", "bc-rnn": "BC-RNN",
          "bc-rnn-relabelled": "BC-RNN, relabelled", "hydra-raw": "HYDRA, no relabelling",
          "hydra-no-history": "HYDRA, no history", "hydra": "HYDRA"}
RELABELLED = ("bc-gmm-relabelled", "bc-rnn-relabelled", "hydra-no-history", "hydra")
"""The methods trained on relabelled actions."""
Execution = Literal["track", "servo"]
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

    tasks: tuple[Task, ...] = ("Lift", "PickPlaceCan")
    """robosuite tasks, each with its own scripted demonstrator (Stack: the GPU script)."""
    observation: Observation = "state"
    """What the learners see: state (proprio + object state) or pixels (agentview and
    eye-in-hand 84 x 84 cameras + proprio)."""
    demonstrations: tuple[int, ...] = (25, 200)
    """Successful demonstrations per training seed (the success-vs-demonstrations axis;
    the learners with the most demonstrations are trained first)."""
    methods: tuple[str, ...] = ("bc-gmm-relabelled", "bc-rnn", "hydra-no-history", "hydra")
    """Which of the methods (module docstring) to run."""
    executions: tuple[Execution, ...] = ("track", "servo")
    """HYDRA's test-time executions, each evaluated on every HYDRA learner (the first, which
    must be hydra.execution, is the one compared with the baselines)."""
    training_seeds: int = 5
    """Training seeds (each with its own demonstrations)."""
    evaluation_episodes: int = 50
    """Paired test episodes per method and seed."""
    steps: int = 30_000
    """Gradient steps of every learner."""
    batch_size: int = 100
    """Windows per gradient step (robomimic's BC-RNN batch)."""
    hydra: HydraConfig = field(default_factory=lambda: HydraConfig(rnn_hidden=128,
                                                                   rnn_layers=1))
    """HYDRA's network, history, alpha and test-time controller. The baselines use the same
    encoder and fusion MLP (hydra.network) with their own head (Gaussian or GMM), and
    BC-RNN the same history and LSTM (history, rnn_hidden, rnn_layers). The default LSTM
    (128 wide, one layer) keeps a 30k-step learner near 10 CPU-minutes; robomimic's 400 x 2
    is the GPU script's."""
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    """The demonstrators: controller, noise, dense phases."""
    videos: bool = True
    """Write one test episode of HYDRA and of the first baseline of methods per task as
    mp4."""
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
        if not self.executions or len(set(self.executions)) != len(self.executions):
            raise ValueError(f"executions: expected distinct entries of ('track', 'servo'), "
                             f"got {self.executions}")
        if self.hydra.execution != self.executions[0]:
            raise ValueError(f"hydra.execution: the study executes every HYDRA learner as "
                             f"each of executions {self.executions}, the first compared with "
                             f"the baselines; got hydra.execution {self.hydra.execution!r}: "
                             f"make it {self.executions[0]!r} or reorder --executions")
        if "hydra-no-history" in self.methods and self.hydra.history < 2:
            raise ValueError(f"hydra.history: {self.hydra.history} makes 'hydra' the same "
                             "learner as 'hydra-no-history'; use a history >= 2")

    def effective(self) -> HydraRobosuiteStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        return replace(self, tasks=("Lift",), demonstrations=(5,), training_seeds=1,
                       evaluation_episodes=5, steps=200, batch_size=32)


# ------------------------------------------------------------------------------ helpers
def _learner(config: HydraRobosuiteStudyConfig, method: str, seed_index: int) -> Any:
    trainer = replace(_trainer(config.steps, config.batch_size), seed=seed_index)
    hydra = config.hydra
    if method.startswith("bc-rnn"):
        return BCRNNConfig(replace(hydra.network, head="gmm"), hydra.history,
                           hydra.rnn_hidden, hydra.rnn_layers), trainer
    if method.startswith("bc"):
        head: Literal["gaussian", "gmm"] = "gaussian" if method == "bc-gaussian" else "gmm"
        return LearnerConfig(replace(hydra.network, head=head), trainer)
    if method == "hydra-no-history":
        hydra = replace(hydra, history=1)
    return HydraLearnerConfig(hydra, trainer)


def rows_of(config: HydraRobosuiteStudyConfig) -> list[tuple[str, str, Execution | None]]:
    """The tables' rows: ``(row, method, execution)``, a HYDRA method once per execution
    (row ``method`` for the first execution, ``method/servo`` etc. for the others)."""
    rows: list[tuple[str, str, Execution | None]] = []
    for method in config.methods:
        if not method.startswith("hydra"):
            rows.append((method, method, None))
            continue
        for index, execution in enumerate(config.executions):
            rows.append((method if index == 0 else f"{method}/{execution}", method, execution))
    return rows


def row_label(config: HydraRobosuiteStudyConfig, row: str) -> str:
    """The row's name in the tables: the method's, and a HYDRA row's execution."""
    method, _, execution = row.partition("/")
    if not method.startswith("hydra"):
        return LABELS[method]
    return f"{LABELS[method]} ({execution or config.executions[0]})"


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
    """Train one learner and evaluate it (under each execution, for HYDRA): its rows'
    evaluations and the training's CPU and wall seconds."""
    config, task, count, method, seed_index, demos, test_seeds, video = job
    data = demos[:count]
    if method in RELABELLED:
        data = [relabel(t, config.hydra.controller, config.hydra.pose_key) for t in data]
    learner = _learner(config, method, seed_index)
    wall, cpu = time.perf_counter(), time.process_time()
    if method.startswith("bc-rnn"):
        policy: Any = train_policy("bc-rnn", data, *learner, progress=False).policy
    elif method.startswith("bc"):
        policy = train_bc(data, learner, progress=False)
    else:
        policy = train_hydra(data, learner, progress=False)
    seconds = {"train_cpu_seconds": time.process_time() - cpu,
               "train_wall_seconds": time.perf_counter() - wall}
    policy.cpu().eval()
    rows: dict[str, Any] = {}
    wall = time.perf_counter()
    for row, row_method, execution in rows_of(config):
        if row_method != method:
            continue
        if execution is not None:  # the same trained weights, executed another way
            policy.config = replace(policy.config, execution=execution)
        first = execution is None or execution == config.executions[0]
        rows[row] = evaluate(policy, task, config.observation, test_seeds,
                             None if video is None or not first else Path(video))
    return {"rows": rows, **seconds, "evaluation_wall_seconds": time.perf_counter() - wall}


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
    filmed = {"hydra", next((m for m in config.methods if not m.startswith("hydra")), "hydra")}
    for count in sorted(config.demonstrations, reverse=True):  # the claim's cells first,
        for r in range(config.training_seeds):  # a seed's methods together (paired early)
            for method in config.methods:
                video = None
                if config.videos and r == 0 and count == most and method in filmed:
                    video = str(study.run_dir.file(f"videos/{task.lower()}-{method}.mp4"))
                jobs.append((config, task, count, method, r, demos[r], test_seeds, video))
                keys.append(f"{task}/{count}-demos/{method}/seed-{r}")
    outcomes = study.cells(_job, jobs, keys, f"{task}: train and evaluate", executor=spawned)
    generator = numpy_generator(stream(root, BOOTSTRAP))
    cells: dict[str, dict[str, Any]] = {}
    successes: dict[tuple[int, str], np.ndarray] = {}
    budget: dict[str, dict[str, float]] = {}
    for count in config.demonstrations:
        for row, method, _ in rows_of(config):
            learners = [o for j, o in zip(jobs, outcomes, strict=True)
                        if j[2] == count and j[3] == method]
            evaluations = [o["rows"][row] for o in learners]
            success = np.stack([e["success"] for e in evaluations])
            successes[(count, row)] = success
            dense = np.concatenate([e["dense_fraction"] for e in evaluations])
            cell = {"success": interval_summary(success, generator),
                    "length": float(np.mean([e["length"].mean() for e in evaluations])),
                    "per_seed": [float(s.mean()) for s in success],
                    "episodes": success.astype(int).tolist()}
            if method.startswith("hydra"):
                cell["dense_fraction"] = float(np.nanmean(dense))
                if count == most and row == "hydra":  # the videos' episode: seed 0, first
                    cells["hydra_modes"] = {"modes": evaluations[0]["first_modes"]}
            cells[f"{count}/{row}"] = cell
            if row == method:
                budget[f"{count}/{method}"] = {
                    key: float(np.mean([o[key] for o in learners]))
                    for key in ("train_cpu_seconds", "train_wall_seconds",
                                "evaluation_wall_seconds")}
    rows = [row for row, _, _ in rows_of(config)]
    pairs = [("hydra", row) for row in rows if row != "hydra" and "hydra" in rows]
    if {"bc-gmm", "bc-gmm-relabelled"} <= set(rows):
        pairs.append(("bc-gmm-relabelled", "bc-gmm"))  # what relabelling does for BC
    compared = [(count, row, baseline) for count in config.demonstrations
                for row, baseline in pairs]
    comparisons = compare({(row_label(config, m), f"{row_label(config, b)} at {c} "
                            "demonstrations"): successes[(c, m)] - successes[(c, b)]
                           for c, m, b in compared}, what="success rate")
    differences = [{**comparison.to_json(), "demonstrations": count, "method": method,
                    "baseline": baseline}
                   for (count, method, baseline), comparison in zip(compared, comparisons,
                                                                    strict=True)]
    demo_steps = [len(t) for d in demos for t in d]
    dense_share = [float(np.mean((t.labels or {})["modes"])) for d in demos for t in d]
    result = {"demonstrator_success": most * config.training_seeds / attempted,
              "demonstrator_attempts": attempted, "demonstration_length": float(
                  np.mean(demo_steps)), "demonstration_dense_share": float(np.mean(dense_share)),
              "test_seeds": test_seeds, "cells": cells, "differences": differences,
              "budget": budget}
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
    rows = [row for row, _, _ in rows_of(config)]
    for index, row in enumerate(rows):
        means = [cells[f"{c}/{row}"]["success"]["mean"] for c in counts]
        low = [m - cells[f"{c}/{row}"]["success"]["low"] for c, m in zip(counts, means,
                                                                          strict=True)]
        high = [cells[f"{c}/{row}"]["success"]["high"] - m for c, m in zip(counts, means,
                                                                            strict=True)]
        shift = (index - (len(rows) - 1) / 2) * spread
        axis.errorbar([c + shift for c in counts], means, yerr=[low, high], marker="o",
                      capsize=3, label=row_label(config, row))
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

    rows = [[row_label(config, row), *[interval(result["cells"][f"{count}/{row}"]["success"])
                                       for count in config.demonstrations]]
            for row, _, _ in rows_of(config)]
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
                        raw=not markdown), "",
        text("Budget per learner (mean over seeds; training in host CPU minutes and wall "
             "minutes, and the wall minutes of its evaluations, every execution of a HYDRA "
             "learner together): " + "; ".join(
                 f"{LABELS[key.split('/')[1]]} at {key.split('/')[0]} demos "
                 f"{b['train_cpu_seconds'] / 60:.1f} CPU-min "
                 f"({b['train_wall_seconds'] / 60:.1f} wall), evaluation "
                 f"{b['evaluation_wall_seconds'] / 60:.1f} min"
                 for key, b in result["budget"].items()) + "."), ""]
    lines += [f"- {text(d['sentence'])}" for d in result["differences"]]
    if markdown:
        lines += ["", *[f"![{escape(Path(p).stem)}]({p})" for p in result["plots"]]]
        lines += [f"- [{escape(Path(v).stem)}]({v})" for v in result["videos"]]
    lines.append("")
    return lines
