"""Experiment ``dagger-carracing``: behaviour cloning vs DAgger on CarRacing-v3.

The expert (:class:`mimetic.envs.carracing.CarRacingExpert`) is privileged: it reads the
track and the car's pose from the simulator, but only as far ahead as the frame shows, and it
recovers from mistakes (``mimetic check-expert carracing`` measures this first; the summary
carries its verdict). Both learners see the 96 x 96 x 3 frame and the dashboard (speed, yaw
rate, steering; ``observation="pixels"`` drops it) and are trained by
:func:`mimetic.algorithms.bc.train_bc` with the same network and steps.

At equal numbers of expert labels (``k * episodes_per_iteration * horizon`` for
``k = 1 .. iterations``):

* BC trains on ``k * episodes_per_iteration`` expert demonstrations;
* DAgger (Ross, Gordon & Bagnell 2011) starts from the same first round of expert
  demonstrations, then each round rolls out ``pi_i = beta_i pi* + (1 - beta_i) pi_hat_i``
  (by default ``beta = 0`` after the first round: the one-then-zero schedule), has the
  expert label every visited frame, aggregates and retrains.

Statistics (:mod:`mimetic.core.statistics`): ``training_seeds`` independent runs of both
methods, each learner scored on the same ``evaluation_episodes`` held-out test tracks as the
expert (seeds disjoint from every demonstration, DAgger round and validation track;
validation only picks DAgger's best learner). Per compared round: mean return and success
rate (the car on course at the end, or the lap finished) with 95% Student-t intervals over
the per-seed means, and the paired difference DAgger - BC with a paired t-test over the
seeds, Holm-adjusted over the compared rounds (no significance from fewer than 3 seeds).
Writes ``summary.json``, ``plots/return_vs_labels.png`` and mp4 videos of the expert, the
last BC learner and DAgger's best learner (training seed 0). Needs the ``box2d`` extra.

Each training seed (its DAgger run, its BC learners and their test tracks) is one cell of
the study, run on the executor (``--workers``) and saved as it finishes; ``--resume RUN_DIR``
skips the saved ones. Test tracks run in lockstep batches
(:func:`mimetic.evaluation.tasks.score_task`).

With ``--expert keyboard`` a person is the expert (:mod:`mimetic.envs.keyboard`): a window
shows every rollout, the person drives the demonstrations and, in DAgger's later rounds,
holds the keys they would press while the learner drives.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.dagger import DAggerConfig, DAggerSeeds, dagger, training_steps
from mimetic.collection.rollouts import rollout
from mimetic.core.configs import check_choices
from mimetic.core.extras import require
from mimetic.core.seeding import derive, env_seeds, numpy_generator, seed_sequence, stream
from mimetic.core.statistics import compare, seed_interval
from mimetic.core.types import Trajectory
from mimetic.envs.carracing import CarRacingExpert, make_carracing
from mimetic.envs.keyboard import carracing_keyboard_expert
from mimetic.envs.tasks import ImitationTask, carracing_task
from mimetic.evaluation.episodes import evaluate_policy
from mimetic.evaluation.expert_check import (
    ExpertCheckConfig,
    check_expert,
    label_disagreement,
    report_lines,
)
from mimetic.evaluation.tasks import expert_policy, score_task
from mimetic.evaluation.video import write_video
from mimetic.policies.bc import BCConfig
from mimetic.reporting.plots import line_plot
from mimetic.reporting.study import CellRunDirectory, RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table, number
from mimetic.training.config import TrainerConfig

TEST, RANDOM_POLICY, CHECK, NEIGHBOURS = 8, 9, 10, 13
"""Children of the experiment's seed stream used here (0-7 are DAgger's own, for training
seed 0; training seed ``r`` runs DAgger on the stream ``(12, r)``; 11 was the bootstrap's)."""
TRAINING_SEEDS = 12
METHODS = ("bc", "dagger")


def _default_dagger() -> DAggerConfig:
    return DAggerConfig(
        iterations=6, episodes_per_iteration=1, horizon=400, validation_episodes=5,
        learner=LearnerConfig(
            policy=BCConfig(head="deterministic", hidden=(128,), features=128, keypoints=16,
                            conv_strides=(2, 2, 1)),
            trainer=TrainerConfig(steps=600, batch_size=64, checkpoint_every=0)),
        steps_per_label=0.75)


@dataclass(frozen=True)
class DaggerCarRacingStudyConfig:
    """BC vs DAgger on CarRacing-v3 at equal expert labels, with statistical power."""

    dagger: DAggerConfig = field(default_factory=_default_dagger)
    """DAgger's rounds (T = 400 steps; a full lap takes about 900), schedule (one-then-zero:
    the expert drives round 1 only; exponential: beta_i = beta^(i-1)), validation episodes,
    learner (a small keypoint CNN on the frame, fused with the dashboard) and seed (of each
    training seed's DAgger streams). BC is trained at the same label counts with the same
    learner settings and steps per label."""
    compare_rounds: tuple[int, ...] = (1, 3, 6)
    """Rounds at which BC and DAgger are both scored on the test tracks (labels = round *
    episodes_per_iteration * horizon); rounds past dagger.iterations are ignored."""
    training_seeds: int = 3
    """Independent runs of both methods (demonstrations, DAgger rounds, initialisation)."""
    evaluation_episodes: int = 50
    """Held-out test tracks, the same for every learner and the expert (paired)."""
    observation: Literal["dashboard", "pixels"] = "dashboard"
    """What the learners see: the frame and the dashboard (speed, yaw rate, steering), or
    the frame alone."""
    expert: Literal["pursuit", "pursuit-v0.2", "keyboard"] = "pursuit"
    """Who demonstrates and labels: the pursuit controller built to teach, mimetic 0.2's
    pursuit controller (far preview, no recovery), or a person at the arrow keys of the
    window that opens (left/right steer, up gas, down brake; Escape stops; one training
    seed, no expert check or expert video)."""
    check_episodes: int = 5
    """Tracks of the expert check run first (0 skips it)."""
    videos: bool = True
    """Write mp4 videos of the expert and the learners."""
    run: RunField = field(default_factory=lambda: RunOptions(workers=2))
    """Seed (the root of every stream), workers (training seeds in parallel, one torch
    thread each; the expert's test tracks too), --quick (1 training seed, 4 test tracks, 2
    rounds of up to 100 steps, no expert check), output, resume."""

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("evaluation_episodes", "training_seeds"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.check_episodes < 0 or self.check_episodes == 1:
            raise ValueError(f"check_episodes: expected 0 (skip) or >= 2, got "
                             f"{self.check_episodes}")
        if not self.compare_rounds or min(self.compare_rounds) < 1:
            raise ValueError(f"compare_rounds: expected rounds >= 1, got "
                             f"{self.compare_rounds}")
        if self.dagger.schedule == "constant" and self.dagger.beta < 1.0:
            raise ValueError("schedule: round 1 is the expert demonstrations BC also gets, so "
                             f"beta_1 must be 1; 'constant' with beta={self.dagger.beta} is not")

    def effective(self) -> DaggerCarRacingStudyConfig:
        """The settings actually run (``quick`` and a person at the keys applied; applying
        it twice changes nothing)."""
        config = self
        if config.run.quick:
            config = replace(config, training_seeds=1,
                             evaluation_episodes=min(config.evaluation_episodes, 4),
                             check_episodes=0, compare_rounds=(1, 2),
                             dagger=replace(config.dagger, iterations=2,
                                            horizon=min(config.dagger.horizon, 100),
                                            validation_episodes=2))
        if config.expert == "keyboard":
            config = replace(config, training_seeds=1, check_episodes=0)
        return config


def _task(config: DaggerCarRacingStudyConfig) -> ImitationTask:
    task = carracing_task()
    if config.expert == "pursuit-v0.2":
        task = replace(task, expert=CarRacingExpert.v0_2())
    if config.observation == "pixels":
        task = replace(task, make_env=_pixel_env)
    if config.expert == "keyboard":
        task = replace(task, expert=carracing_keyboard_expert())
    return task


def _pixel_env(horizon: int, **kwargs: Any) -> Any:
    return make_carracing(max_episode_steps=horizon, **kwargs)


def _runs(config: DaggerCarRacingStudyConfig) -> list[DAggerSeeds]:
    """Every training seed's DAgger seeds (what the test tracks must avoid)."""
    root = seed_sequence(config.run.seed)
    return [DAggerSeeds(derive(stream(root, TRAINING_SEEDS, r), config.dagger.seed))
            for r in range(config.training_seeds)]


@dataclass(frozen=True)
class _SeedJob:
    """One training seed: DAgger, BC at the compared rounds, both scored on the test tracks."""

    config: DaggerCarRacingStudyConfig
    task: ImitationTask
    index: int
    test_seeds: list[int]
    rounds: list[int]
    run_path: str
    """The run directory: training seed 0's learners log their series and checkpoints."""


@dataclass(frozen=True)
class SeedOutcome:
    """What one training seed contributes (a saved cell)."""

    returns: dict[tuple[str, int], np.ndarray]
    """(method, round) -> (test tracks,) returns."""
    successes: dict[tuple[str, int], np.ndarray]
    labels: dict[tuple[str, int], int]
    validation_returns: list[float]
    """DAgger's validation return per round."""
    predictability: list[list[float]] = field(default_factory=list)
    """Training seed 0: :func:`round_predictability` of DAgger's aggregate."""
    videos: list[str] = field(default_factory=list)
    """Training seed 0: its videos of the last BC learner and DAgger's best (paths relative
    to the run directory; the cell holds no policies)."""
    logged: list[tuple[str, int, dict[str, float]]] = field(default_factory=list)
    """Training seed 0: the rows its learners and DAgger logged, for the study's metrics."""


def _seed_outcome(job: _SeedJob) -> SeedOutcome:
    """Run DAgger for training seed ``job.index``, train BC at each compared round on as many
    expert labels, and score both on the test tracks."""
    config, task, index = job.config, job.task, job.index
    settings = config.dagger
    horizon = settings.horizon
    person = config.expert == "keyboard"
    seeds = _runs(config)[index]
    progress = config.run.progress and config.run.workers == 1
    recorder = CellRunDirectory(job.run_path) if index == 0 else None
    returns: dict[tuple[str, int], np.ndarray] = {}
    successes: dict[tuple[str, int], np.ndarray] = {}
    labels: dict[tuple[str, int], int] = {}
    predictability: list[list[float]] = []
    learners: dict[str, Any] = {}
    videos: list[str] = []
    env = task.make_env(horizon, **({"render_mode": "human"} if person else {}))
    try:
        result = dagger(env, task.expert, settings, run_dir=recorder, progress=progress,
                        seed=stream(config.run.seed, TRAINING_SEEDS, index))
        if index == 0:
            predictability = round_predictability(
                task, result.dataset, settings.episodes_per_iteration,
                numpy_generator(stream(config.run.seed, NEIGHBOURS)))
        demos: list[Trajectory] = []
        for iteration in range(1, settings.iterations + 1):
            for episode in range(settings.episodes_per_iteration):  # BC's demonstrations
                demos.append(rollout(env, lambda o: task.expert.label(o, env),
                                     horizon, seeds.episode(iteration, episode)).trajectory)
            if iteration not in job.rounds:
                continue
            size = sum(len(d) for d in demos)
            bc_policy = train_bc(demos, training_steps(settings.learner, size,
                                                       settings.steps_per_label),
                                 seed=seeds.learner(iteration), progress=False)
            for name, policy in (("bc", bc_policy), ("dagger", result.policies[iteration - 1])):
                scores = score_task(task, policy, job.test_seeds, horizon)
                returns[(name, iteration)] = scores.returns
                successes[(name, iteration)] = scores.success
            labels[("bc", iteration)] = size
            labels[("dagger", iteration)] = int(sum(result.labels_per_iteration[:iteration]))
            learners = {"bc": bc_policy, "dagger": result.best_policy}
    finally:
        env.close()
    if index == 0 and config.videos:
        for name, policy in learners.items():
            path = Path(job.run_path) / "videos" / f"{name}.mp4"
            _video(task, horizon, policy, job.test_seeds[0], path)
            videos.append(path.relative_to(job.run_path).as_posix())
    return SeedOutcome(returns=returns, successes=successes, labels=labels,
                       validation_returns=[v["return_mean"] for v in result.validation],
                       predictability=predictability, videos=videos,
                       logged=recorder.rows if recorder is not None else [])


def _expert_check(job: tuple[DaggerCarRacingStudyConfig, ImitationTask, Any]) -> Any:
    config, task, seed = job
    return check_expert(task, ExpertCheckConfig(
        env="carracing", episodes=config.check_episodes, horizon=config.dagger.horizon,
        perturbation_steps=(1, 3, 5, 10), run=RunOptions(progress=config.run.progress,
                                                         workers=config.run.workers)),
        seed=seed)


def run(config: DaggerCarRacingStudyConfig) -> Path:
    """Run the comparison; returns the run directory."""
    config = config.effective()
    person = config.expert == "keyboard"
    settings = config.dagger
    horizon = settings.horizon
    rounds = sorted({r for r in config.compare_rounds if r <= settings.iterations})
    if not rounds:
        raise ValueError(f"compare_rounds: none of {config.compare_rounds} is within the "
                         f"{settings.iterations} DAgger rounds")
    require("box2d", *(["video"] if config.videos else []), what="dagger-carracing")
    task = _task(config)
    study = Study.start("dagger-carracing", config)
    report = (study.cell("expert-check", _expert_check, (config, task, study.stream(CHECK)))
              if config.check_episodes else None)

    seen = [seed for seeds in _runs(config) for seed in (
        *seeds.validation(settings.validation_episodes),
        *(seeds.episode(i, k) for i in range(1, settings.iterations + 1)
          for k in range(settings.episodes_per_iteration)))]
    test_seeds = env_seeds(study.stream(TEST), config.evaluation_episodes, exclude=seen)
    expert_scores = None
    if not person:
        expert_scores = score_task(task, expert_policy(task), test_seeds, horizon,
                                   workers=config.run.workers)
    # one generator drawn episode after episode, as before the batched evaluation (a batch
    # of one keeps its order, so the baseline is unchanged)
    random_scores = score_task(task, RandomPolicy(numpy_generator(study.stream(RANDOM_POLICY))),
                               test_seeds, horizon, batch_size=1)

    jobs = [_SeedJob(config, task, index, test_seeds, rounds, str(study.path))
            for index in range(config.training_seeds)]
    outcomes: list[SeedOutcome] = study.cells(
        _seed_outcome, jobs, [f"seed-{index}" for index in range(config.training_seeds)],
        "training seeds")
    study.log_rows(outcomes[0].logged)

    summary = summarise(config, rounds, outcomes, test_seeds, expert_scores, random_scores,
                        report)
    for row in summary["rows"]:
        study.run_dir.log("comparison", row["iteration"], **{
            k: v for k, v in row.items() if isinstance(v, float)})
    summary["plots"] = [study.relative(_plot(study, summary))]
    summary["videos"] = outcomes[0].videos
    if config.videos and not person:  # a person would have to drive again, unseen
        path = study.run_dir.file("videos/expert.mp4")
        _video(task, horizon, expert_policy(task), test_seeds[0], path)
        summary["videos"] = [study.relative(path), *summary["videos"]]
    return study.finish(summary, _markdown(summary, report),
                        [*_console(summary, report), f"  run directory: {study.path}"])


def summarise(config: DaggerCarRacingStudyConfig, rounds: list[int], outcomes: list[SeedOutcome],
              test_seeds: list[int], expert_scores: Any, random_scores: Any,
              report: Any) -> dict[str, Any]:
    """Rows per compared round (seed intervals) and the paired comparisons DAgger - BC (Holm
    over the rounds)."""
    expert_return = (float(expert_scores.returns.mean()) if expert_scores is not None
                     else float("nan"))
    rows: list[dict[str, Any]] = []
    differences = {}
    for iteration in rounds:
        first = outcomes[0].labels
        row: dict[str, Any] = {"iteration": iteration, "labels_bc": first[("bc", iteration)],
                               "labels_dagger": first[("dagger", iteration)]}
        for name in METHODS:
            values = np.stack([o.returns[(name, iteration)] for o in outcomes])
            found = seed_interval(values)
            rate = seed_interval(np.stack([o.successes[(name, iteration)]
                                           for o in outcomes]).astype(np.float64))
            row.update({f"{name}_return": found.mean, f"{name}_low": found.low,
                        f"{name}_high": found.high, f"{name}_success": rate.mean,
                        f"{name}_success_low": rate.low, f"{name}_success_high": rate.high,
                        f"{name}_expert_fraction": found.mean / expert_return,
                        f"{name}_per_seed": values.mean(axis=1).tolist()})
        differences[("DAgger", f"BC at {row['labels_dagger']} labels")] = (
            np.stack([o.returns[("dagger", iteration)] for o in outcomes])
            - np.stack([o.returns[("bc", iteration)] for o in outcomes]))
        rows.append(row)
    comparisons = compare(differences, what="return")
    for row, comparison in zip(rows, comparisons, strict=True):
        row.update({"difference": comparison.interval.mean,
                    "difference_low": comparison.interval.low,
                    "difference_high": comparison.interval.high,
                    "p_holm": comparison.p_adjusted, "significant": comparison.significant,
                    "sentence": comparison.sentence()})
    return {
        "experiment": "dagger-carracing", "env": "CarRacing-v3", "horizon": config.dagger.horizon,
        "observation": config.observation, "expert": config.expert,
        "training_seeds": config.training_seeds,
        "evaluation_episodes": config.evaluation_episodes,
        "expert_return": expert_return,
        "expert_success": (float(expert_scores.success.mean()) if expert_scores is not None
                           else float("nan")),
        "random_return": float(random_scores.returns.mean()), "rows": rows,
        "comparisons": [c.to_json() for c in comparisons],
        "dagger_validation_returns": [o.validation_returns for o in outcomes],
        "label_disagreement_per_round": outcomes[0].predictability,
        "test_seeds": test_seeds,
        "expert_check": report.to_json() if report is not None else None,
    }


def round_predictability(task: ImitationTask, dataset: list[Trajectory], per_round: int,
                         generator: np.random.Generator, points: int = 1000
                         ) -> list[list[float]]:
    """Per DAgger round, per action dimension: the nearest-neighbour label disagreement of
    that round's labelled observations against those of every other episode (over random
    pairs; see :func:`mimetic.evaluation.expert_check.label_disagreement`). A rising ratio
    means the expert's labels on the learner's states are less a function of what the
    learner sees."""
    features, labels, groups, rounds = [], [], [], []
    for episode, trajectory in enumerate(dataset):
        for step in range(len(trajectory)):
            features.append(task.features(trajectory.observation(step)))
            labels.append(np.asarray(trajectory.actions[step], dtype=np.float64).reshape(-1))
            groups.append(episode)
            rounds.append(episode // per_round)
    if len(set(groups)) < 2:
        return []
    feature_array, label_array = np.array(features), np.array(labels)
    group_array, round_array = np.array(groups), np.array(rounds)
    out = []
    for index in range(int(round_array.max()) + 1):
        candidates = np.flatnonzero(round_array == index)
        queries = generator.choice(candidates, size=min(points, len(candidates)), replace=False)
        out.append(label_disagreement(feature_array, label_array, group_array, queries,
                                      generator).tolist())
    return out


class RandomPolicy:
    """Uniform CarRacing actions from a generator."""

    def __init__(self, generator: np.random.Generator) -> None:
        self.generator = generator

    def __call__(self, observation: Any) -> np.ndarray:
        del observation
        return np.array([self.generator.uniform(-1, 1), *self.generator.uniform(0, 1, 2)],
                        dtype=np.float32)


def _plot(study: Study, summary: dict[str, Any]) -> Path:
    rows = summary["rows"]
    grid = [float(r["labels_dagger"]) for r in rows]
    return line_plot(study.plot_path("return_vs_labels"), {
        "BC": ([float(r["labels_bc"]) for r in rows], [r["bc_return"] for r in rows]),
        "DAgger": (grid, [r["dagger_return"] for r in rows]),
        "expert": (grid, [summary["expert_return"]] * len(rows)),
        "0.9 x expert": (grid, [0.9 * summary["expert_return"]] * len(rows)),
        "random": (grid, [summary["random_return"]] * len(rows))},
        errors={"BC": [(r["bc_high"] - r["bc_low"]) / 2 for r in rows],
                "DAgger": [(r["dagger_high"] - r["dagger_low"]) / 2 for r in rows]},
        xlabel="expert labels (frames)", ylabel=f"return over {summary['horizon']} steps",
        title=f"CarRacing-v3 ({summary['observation']}): BC vs DAgger, "
              f"{summary['training_seeds']} seeds x {summary['evaluation_episodes']} tracks")


def _video(task: ImitationTask, horizon: int, policy: Any, seed: int, path: Path) -> Path:
    """Test track ``seed`` driven by ``policy``, rendered by the evaluation itself."""
    make_env = partial(task.make_env, horizon, render_mode="rgb_array")
    episode = evaluate_policy(make_env, policy, [seed], horizon=horizon, render=1).episodes[0]
    assert episode.frames is not None
    return write_video(episode.frames, path, fps=50)


def _console(summary: dict[str, Any], report: Any) -> list[str]:
    lines = [f"dagger-carracing ({summary['observation']}, expert {summary['expert']}): "
             f"expert {summary['expert_return']:.1f}, random {summary['random_return']:.1f} "
             f"(T={summary['horizon']}, {summary['training_seeds']} training seeds x "
             f"{summary['evaluation_episodes']} test tracks)"]
    if report is not None:
        lines.append(f"  {report.verdict()}")
    for r in summary["rows"]:
        lines.append(f"  labels {r['labels_dagger']:>6}  BC {r['bc_return']:7.1f} "
                     f"[{r['bc_low']:.1f}, {r['bc_high']:.1f}] success {r['bc_success']:.2f}"
                     f"  DAgger {r['dagger_return']:7.1f} [{r['dagger_low']:.1f}, "
                     f"{r['dagger_high']:.1f}] success {r['dagger_success']:.2f}")
        lines.append(f"    {r['sentence']}")
    return lines


def _markdown(summary: dict[str, Any], report: Any) -> list[str]:
    def span(row: dict[str, Any], key: str, low: str, high: str, digits: int = 1,
             signed: bool = False) -> str:
        return interval({"mean": row[key], "low": row[low], "high": row[high]}, digits,
                        signed)

    lines = ["# dagger-carracing", "", escape(
        f"Learners see: {summary['observation']}. Expert: {summary['expert']}; return "
        f"{summary['expert_return']:.1f} (success {summary['expert_success']:.2f}), random "
        f"{summary['random_return']:.1f}, over {summary['horizon']} steps on "
        f"{summary['evaluation_episodes']} held-out tracks; {summary['training_seeds']} "
        "training seeds per method. Intervals: 95% Student t over the per-seed means; "
        "DAgger - BC by a paired t-test over the seeds, Holm-adjusted over the rounds (no "
        "significance from fewer than 3 seeds)."), ""]
    if report is not None:
        lines += ["## The expert", "", *report_lines(report, "CarRacing-v3"), ""]
    rows = [[r["iteration"], r["labels_dagger"], span(r, "bc_return", "bc_low", "bc_high"),
             span(r, "bc_success", "bc_success_low", "bc_success_high", 2),
             span(r, "dagger_return", "dagger_low", "dagger_high"),
             span(r, "dagger_success", "dagger_success_low", "dagger_success_high", 2),
             span(r, "difference", "difference_low", "difference_high", signed=True)
             + (" (significant)" if r["significant"] else "")] for r in summary["rows"]]
    lines += ["## BC vs DAgger", "",
              *markdown_table(["round", "labels", "BC return", "BC success", "DAgger return",
                               "DAgger success", "DAgger - BC"], rows), ""]
    lines += [escape(r["sentence"]) for r in summary["rows"]]
    if summary["label_disagreement_per_round"]:
        lines += ["", "Label disagreement of each DAgger round's observations with their nearest "
                  "neighbour from another episode (training seed 0; over random pairs; steer, "
                  "gas, brake):", ""]
        lines += [f"- round {i + 1}: " + ", ".join(number(v) for v in ratios)
                  for i, ratios in enumerate(summary["label_disagreement_per_round"])]
    lines += ["", f"![return]({summary['plots'][0]})", ""]
    lines += [f"- [{escape(Path(v).stem)}]({v})" for v in summary["videos"]]
    return lines
