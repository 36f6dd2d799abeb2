"""Experiment ``diffusion-multimodal``: behaviour cloning vs Diffusion Policy where the
demonstrators succeed in more than one way (Chi et al. 2023, "Diffusion Policy", Sec. V).

Tasks (``--tasks``):

* ``point-mass`` (:mod:`mimetic.envs.point_mass`): pass a central obstacle to reach a goal;
  :class:`~mimetic.envs.point_mass.TwoWayExpert` goes left or right with probability 1/2.
  Mode = the side of the obstacle the mass passes.
* ``push-t`` (:mod:`mimetic.envs.push_t`, extra ``pusht``): push a T onto its target from
  the low-dimensional observation (pusher position and the T's 8 corners);
  :class:`~mimetic.envs.push_t.PushTExpert` goes around the block clockwise or anticlockwise
  (probability 1/2 per episode). Mode = the sense in which the pusher sweeps around the
  block before its first contact.

At equal demonstrations the run trains, per task and training seed: BC (MSE), a
deterministic regressor -- the mean of the modes; BC (GMM), a Gaussian mixture by maximum
likelihood (sampled at test time); and Diffusion Policy with the temporal U-Net, evaluated
with three samplers on the same network: DDPM (all ``K`` steps), DDIM and DPM-Solver++.

Per method: success rate (mean over ``training_seeds`` x ``evaluation_episodes`` paired
test episodes, with a Student-t interval over the per-seed means and the two-way bootstrap
over seeds and episodes as a secondary column), final and maximum coverage (Push-T; Chi et
al. report the maximum), collisions (point mass), mode coverage, CPU seconds per chunk, the
paired difference of each Diffusion sampler against each BC variant (and of DPM-Solver++
against the other samplers) by a paired t-test over the seeds, Holm-adjusted over those 8
pairs (no significance from fewer than 3 seeds), the expert's own figures on the same
episodes, pictures of rollouts and of chunks sampled at a start state, and videos.

Every method's test episodes run in lockstep (:func:`mimetic.evaluation.episodes.
evaluate_policy`): one batched policy call per step for all episodes, so Diffusion Policy
denoises the chunks of every episode that needs one in a single call. Each episode samples
from its own stream, seeded by its environment seed (BC (GMM) and DDPM draw the same noise as
one episode at a time did). Each training seed (all its methods) is one cell of the study,
and so is the expert's scoring: ``--resume RUN_DIR`` recomputes only the missing ones.

Seeds: task ``i`` (its position in :data:`TASKS`) uses ``stream(seed, i)``; its test
episodes ``stream(., 0)``; training seed ``r`` draws its demonstrations from
``stream(., 1, r, 0)`` (distinct from, and checked disjoint with, the test episodes) and its
learners' initialisation and batches from ``stream(., 1, r, 1 + m)``; the bootstrap column
``stream(., 2)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.diffusion import DiffusionLearnerConfig, train_diffusion
from mimetic.collection.rollouts import rollout
from mimetic.core.configs import check_choices
from mimetic.core.extras import require
from mimetic.core.seeding import env_seeds, numpy_generator, stream
from mimetic.core.statistics import compare, interval_summary
from mimetic.core.types import Trajectory
from mimetic.envs.point_mass import PointMassConfig, PointMassEnv, TwoWayExpert
from mimetic.envs.push_t import PushTConfig
from mimetic.evaluation.episodes import EachEpisode, Evaluation, Sampled, evaluate_policy
from mimetic.policies.bc import BCConfig
from mimetic.policies.diffusion import DiffusionConfig
from mimetic.reporting.plots import save_figure
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table, number
from mimetic.training.config import OptimizerConfig, TrainerConfig

NAME = "diffusion-multimodal"

TASKS = ("point-mass", "push-t")
Task = Literal["point-mass", "push-t"]
TEST, LEARNERS, BOOTSTRAP = 0, 1, 2
"""Children of a task's stream (learners: ``(1, r)`` for training seed ``r``)."""
DEMOS = 0
"""Child of a training seed's stream; learner ``m`` takes child ``1 + m``."""
BC_METHODS = ("bc-mse", "bc-gmm")
LABELS = {"expert": "expert", "bc-mse": "BC (MSE)", "bc-gmm": "BC (GMM)",
          "diffusion-ddpm": "Diffusion, DDPM", "diffusion-ddim": "Diffusion, DDIM",
          "diffusion-dpm-solver++": "Diffusion, DPM-Solver++"}


def _bc_learner(head: Literal["deterministic", "gmm"], steps: int) -> LearnerConfig:
    return LearnerConfig(BCConfig(head=head, hidden=(256, 256), features=256),
                         TrainerConfig(steps=steps, batch_size=256, checkpoint_every=0,
                                       optim=OptimizerConfig(learning_rate=1e-3)))


def _diffusion_learner(steps: int) -> DiffusionLearnerConfig:
    return DiffusionLearnerConfig(
        DiffusionConfig(down_dims=(32, 64, 128), step_embedding=64),
        TrainerConfig(steps=steps, batch_size=64, checkpoint_every=0,
                      optim=OptimizerConfig(learning_rate=1e-3, ema_decay=0.995)))


@dataclass(frozen=True)
class MethodsConfig:
    """The learners compared on a task, and the samplers of Diffusion Policy."""

    bc_mse: LearnerConfig = field(default_factory=lambda: _bc_learner("deterministic", 2000))
    """BC with a squared loss (head deterministic)."""
    bc_gmm: LearnerConfig = field(default_factory=lambda: _bc_learner("gmm", 2000))
    """BC with a Gaussian-mixture head."""
    diffusion: DiffusionLearnerConfig = field(default_factory=lambda: _diffusion_learner(2000))
    """Diffusion Policy (its sampler setting is replaced by the three below)."""
    ddim_steps: int = 10
    """Denoising steps of DDIM."""
    fast_steps: int = 5
    """Denoising steps of DPM-Solver++."""

    def __post_init__(self) -> None:
        if self.bc_mse.policy.head != "deterministic" or self.bc_gmm.policy.head != "gmm":
            raise ValueError("bc_mse policy head must be deterministic and bc_gmm policy head "
                             "gmm (they are the two BC baselines)")
        limit = self.diffusion.policy.train_steps
        if not 1 <= min(self.ddim_steps, self.fast_steps) <= max(self.ddim_steps,
                                                                 self.fast_steps) <= limit:
            raise ValueError(f"ddim_steps and fast_steps: expected 1 .. {limit} (the diffusion "
                             f"schedule's steps), got {self.ddim_steps} and {self.fast_steps}")

    def samplers(self) -> dict[str, tuple[Any, int]]:
        """Diffusion method name -> (sampler, steps)."""
        return {"diffusion-ddpm": ("ddpm", self.diffusion.policy.train_steps),
                "diffusion-ddim": ("ddim", self.ddim_steps),
                "diffusion-dpm-solver++": ("dpm-solver++", self.fast_steps)}

    def names(self) -> list[str]:
        return [*BC_METHODS, *self.samplers()]

    def shortened(self, steps: int) -> MethodsConfig:
        def short(trainer: TrainerConfig) -> TrainerConfig:
            return replace(trainer, steps=min(trainer.steps, steps))

        return replace(self, bc_mse=replace(self.bc_mse, trainer=short(self.bc_mse.trainer)),
                       bc_gmm=replace(self.bc_gmm, trainer=short(self.bc_gmm.trainer)),
                       diffusion=replace(self.diffusion,
                                         trainer=short(self.diffusion.trainer)))


@dataclass(frozen=True)
class PointMassStudy:
    """The two-way point mass."""

    world: PointMassConfig = field(default_factory=PointMassConfig)
    """Geometry of the task."""
    demonstrations: int = 100
    """Expert episodes per training seed (every method trains on the same ones)."""
    expert_noise: float = 0.05
    """Std of the Gaussian noise on the expert's commands."""
    horizon: int = 100
    """Steps per episode."""
    methods: MethodsConfig = field(default_factory=MethodsConfig)
    """The learners."""


@dataclass(frozen=True)
class PushTStudy:
    """Push-T from the low-dimensional observation."""

    world: PushTConfig = field(default_factory=PushTConfig)
    """Control and success of the task."""
    demonstrations: int = 100
    """Successful expert episodes per training seed (failed ones are discarded, counted)."""
    expert_noise: float = 2.0
    """Std of the expert's target jitter, pixels."""
    expert_pause: float = 0.02
    """The expert's chance per step of holding its last target."""
    horizon: int = 300
    """Steps per episode (the reference's limit)."""
    methods: MethodsConfig = field(default_factory=lambda: MethodsConfig(
        bc_mse=_bc_learner("deterministic", 5000), bc_gmm=_bc_learner("gmm", 5000),
        diffusion=_diffusion_learner(20000)))
    """The learners (trained longer than on the point mass)."""


@dataclass(frozen=True)
class DiffusionMultimodalStudyConfig:
    """BC (MSE, GMM) vs Diffusion Policy (DDPM, DDIM, DPM-Solver++) on multimodal tasks."""

    tasks: tuple[Task, ...] = ("point-mass", "push-t")
    """Tasks to run (push-t needs the 'pusht' extra and about an hour on 2 cores)."""
    point_mass: PointMassStudy = field(default_factory=PointMassStudy)
    """The point-mass study."""
    push_t: PushTStudy = field(default_factory=PushTStudy)
    """The Push-T study."""
    training_seeds: int = 3
    """Learners trained per method and task."""
    evaluation_episodes: int = 50
    """Paired test episodes per learner."""
    videos: int = 2
    """Test episodes recorded per method (first training seed)."""
    run: RunField = field(default_factory=lambda: RunOptions(workers=2))
    """Seed, workers (training seeds trained and scored in parallel, one torch thread each;
    default 2), --quick (1 training seed, 10 episodes, 1 video, at most 300 training steps,
    30 point-mass and 10 Push-T demonstrations, Push-T horizon 150), output, resume."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks: expected distinct tasks from {list(TASKS)}, got "
                             f"{self.tasks}")
        for name in ("training_seeds", "evaluation_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        for study in (self.point_mass, self.push_t):
            if study.demonstrations < 1 or study.horizon < 1 or study.expert_noise < 0:
                raise ValueError(f"demonstrations and horizon >= 1, expert_noise >= 0 "
                                 f"expected, got {study}")
        if self.videos < 0:
            raise ValueError(f"videos: expected >= 0, got {self.videos}")

    def effective(self) -> DiffusionMultimodalStudyConfig:
        """The settings actually run (``quick`` shrinks them; applying it twice changes
        nothing)."""
        if not self.run.quick:
            return self
        point_mass = replace(self.point_mass, demonstrations=min(
            self.point_mass.demonstrations, 30), methods=self.point_mass.methods.shortened(300))
        push_t = replace(self.push_t, demonstrations=min(self.push_t.demonstrations, 10),
                         horizon=min(self.push_t.horizon, 150),
                         methods=self.push_t.methods.shortened(300))
        return replace(self, training_seeds=1, evaluation_episodes=min(
            self.evaluation_episodes, 10), videos=min(self.videos, 1), point_mass=point_mass,
            push_t=push_t)

    def study(self, task: str) -> Any:
        return self.point_mass if task == "point-mass" else self.push_t


# ----------------------------------------------------------------------------- tasks
def passing_side(trajectory: Trajectory) -> int:
    """Point mass: -1 (left), +1 (right) or 0 (never level with the obstacle), the sign of
    ``x`` at the first step with ``y >= 0``."""
    positions = np.asarray(trajectory.observations)
    level = np.flatnonzero(positions[:, 1] >= 0.0)
    return 0 if level.size == 0 else int(np.sign(positions[level[0], 0]) or 1)


def sweep_side(trajectory: Trajectory, contacts: np.ndarray, least: float = 0.3) -> int:
    """Push-T: the sense in which the pusher sweeps around the block's centre of gravity
    before its first contact, +1 anticlockwise and -1 clockwise in the image (y down), 0 if
    it sweeps less than ``least`` radians (a direct approach) or never touches the block."""
    from mimetic.envs.push_t import centre_of_gravity, state_of

    touched = np.flatnonzero(np.asarray(contacts) > 0)
    if touched.size == 0:
        return 0
    observations = trajectory.observations
    if not isinstance(observations, dict):
        raise ValueError("trajectory: expected Push-T's keypoint observations (a dict)")
    states = np.stack([state_of({k: np.asarray(v)[t] for k, v in observations.items()})
                       for t in range(int(touched[0]) + 1)])
    relative = states[:, :2] - np.stack([centre_of_gravity(s[2:]) for s in states])
    angles = np.unwrap(np.arctan2(relative[:, 1], relative[:, 0]))
    swept = float(angles[-1] - angles[0])
    return 0 if abs(swept) < least else int(np.sign(swept))


def pusht_coverages(observations: Any, world: PushTConfig) -> np.ndarray:
    """Push-T: the target's coverage at every step, from the block corners observed."""
    from mimetic.envs.push_t import coverage, tee_world

    goal = tee_world(np.array(world.goal_pose))
    corners = np.asarray(observations["environment_state"]).reshape(-1, 2, 4, 2)
    return np.array([coverage(list(parts), goal) for parts in corners])


@dataclass(frozen=True)
class Scores:
    """One method's episodes on the test seeds."""

    success: np.ndarray
    side: np.ndarray
    paths: list[np.ndarray]
    """Per episode, the pusher's (or mass's) positions."""
    collision: np.ndarray | None = None
    final_coverage: np.ndarray | None = None
    max_coverage: np.ndarray | None = None
    seconds_per_chunk: float = 0.0


def make_env(config: DiffusionMultimodalStudyConfig, task: str, render_mode: str | None = None
             ) -> Any:
    study = config.study(task)
    if task == "point-mass":
        return PointMassEnv(study.world, study.horizon, render_mode=render_mode)
    from mimetic.envs.push_t import PushTEnv

    return PushTEnv(study.world, "environment_state_agent_pos", study.horizon,
                    render_mode=render_mode, render_size=192)


def make_expert(config: DiffusionMultimodalStudyConfig, task: str, seed: int | None) -> Any:
    study = config.study(task)
    if task == "point-mass":
        return TwoWayExpert(study.world, noise=study.expert_noise, seed=seed)
    from mimetic.envs.push_t import PushTExpert

    return PushTExpert(study.world, noise=study.expert_noise, pause=study.expert_pause,
                       seed=seed)


def _expert_actor(config: DiffusionMultimodalStudyConfig, task: str, env: Any, seed: int
                  ) -> Callable[[Any], Any]:
    """One test episode's expert, seeded by the episode's seed (for :class:`EachEpisode`)."""
    del env
    return make_expert(config, task, seed)


def _contacts(env: Any) -> float:
    return float(env.contacts)


def evaluate(config: DiffusionMultimodalStudyConfig, task: str, policy: Any, seeds: list[int],
             render: int = 0) -> Evaluation:
    """``policy``'s episodes on ``seeds``, in lockstep, with their trajectories (and Push-T's
    pusher-block contacts after every step, for the mode)."""
    return evaluate_policy(
        partial(make_env, config, task, "rgb_array" if render else None), policy, seeds,
        horizon=config.study(task).horizon, keep_trajectories=True, render=render,
        probes={"contacts": _contacts} if task == "push-t" else None)


def scores(config: DiffusionMultimodalStudyConfig, task: str, evaluation: Evaluation) -> Scores:
    """Success, mode, path and the task's own figures of each episode."""
    horizon = config.study(task).horizon
    success, side, paths, collision, final, best = [], [], [], [], [], []
    for episode in evaluation.episodes:
        trajectory = episode.trajectory
        assert trajectory is not None
        success.append(episode.success)
        observations = trajectory.observations
        if task == "point-mass":
            side.append(passing_side(trajectory))
            paths.append(np.asarray(observations))
            collision.append(episode.length < horizon and not episode.success)
        else:
            side.append(sweep_side(trajectory, episode.probes["contacts"]))
            paths.append(np.asarray(observations["agent_pos"]))
            covered = pusht_coverages(observations, config.push_t.world)
            final.append(float(covered[-1]))
            best.append(float(covered.max()))
    if task == "point-mass":
        return Scores(np.array(success), np.array(side), paths, collision=np.array(collision))
    return Scores(np.array(success), np.array(side), paths, final_coverage=np.array(final),
                  max_coverage=np.array(best))


def demonstrations(config: DiffusionMultimodalStudyConfig, task: str, index: int
                   ) -> tuple[list[Trajectory], list[int], int]:
    """Training seed ``index``'s successful expert episodes, the seeds of every episode it
    ran, and how many failed (discarded)."""
    study = config.study(task)
    source = stream(config.run.seed, TASKS.index(task), LEARNERS, index, DEMOS)
    env = make_env(config, task)
    episodes: list[Trajectory] = []
    seeds: list[int] = []
    failed = 0
    batch = 0
    while len(episodes) < study.demonstrations:
        fresh = env_seeds(stream(source, batch), study.demonstrations)
        batch += 1
        for seed in fresh:
            if len(episodes) == study.demonstrations:
                break
            seeds.append(seed)
            episode = rollout(env, make_expert(config, task, seed), study.horizon, seed)
            if episode.success:
                episodes.append(episode.trajectory)
            else:
                failed += 1
        if batch > 10:
            raise RuntimeError(f"{task}: the expert failed {failed} of {len(seeds)} "
                               "demonstrations; check it with a smaller horizon or more noise")
    return episodes, seeds, failed


def _expert_scores(job: tuple[DiffusionMultimodalStudyConfig, str, list[int]]) -> Scores:
    """The expert on the test seeds, each episode's expert seeded by its seed."""
    config, task, test_seeds = job
    return scores(config, task, evaluate(config, task, EachEpisode(
        partial(_expert_actor, config, task)), test_seeds))


def _seed_outcome(job: tuple[DiffusionMultimodalStudyConfig, str, int, list[int], str | None]
                  ) -> dict[str, Any]:
    """Train every method on training seed ``index``'s demonstrations; score each on the
    test seeds (a cell of the study). Given the run directory (the first training seed), also
    sample the chunk picture's chunks and write the videos there."""
    config, task, index, test_seeds, run_path = job
    methods = config.study(task).methods
    demos, _, failed = demonstrations(config, task, index)
    learners = stream(config.run.seed, TASKS.index(task), LEARNERS, index)
    out: dict[str, Any] = {"_failed": failed}
    policies: dict[str, Any] = {}
    for child, (name, learner) in enumerate((("bc-mse", methods.bc_mse),
                                             ("bc-gmm", methods.bc_gmm))):
        policy = train_bc(demos, learner, seed=stream(learners, 1 + child), progress=False)
        policies[name] = policy
        out[name] = scores(config, task, evaluate(config, task, _bc_actor(name, policy),
                                                  test_seeds))
    diffusion = train_diffusion(demos, methods.diffusion, seed=stream(learners, 3),
                                progress=False)
    for name, (sampler, steps) in methods.samplers().items():
        diffusion.set_sampler(sampler, steps)
        began = time.process_time()
        found = scores(config, task, evaluate(config, task, diffusion, test_seeds))
        chunks = sum(int(np.ceil((len(p) - 1) / methods.diffusion.policy.action_horizon))
                     for p in found.paths)
        out[name] = replace(found, seconds_per_chunk=(time.process_time() - began) / chunks)
    if run_path is not None:  # the pictures' chunks and the videos (plain data in the cell)
        out["_chunks"] = sampled_chunks(config, task, demos, diffusion)
        out["_videos"] = _videos(run_path, config, task, {**policies, "diffusion": diffusion},
                                 test_seeds)
    return out


def _bc_actor(name: str, policy: Any) -> Any:
    """BC (MSE) acts with its regression; BC (GMM) samples its mixture."""
    return policy if name == "bc-mse" else Sampled(policy)


def run(config: DiffusionMultimodalStudyConfig) -> Path:
    """Run the comparison on every task; returns the run directory."""
    config = config.effective()
    require(*(["pusht"] if "push-t" in config.tasks else []),
            *(["video"] if config.videos else []), what=NAME)
    study = Study.start(NAME, config)
    summary: dict[str, Any] = {"tasks": {}, "quick": config.run.quick,
                               "training_seeds": config.training_seeds,
                               "evaluation_episodes": config.evaluation_episodes}
    lines: list[str] = []
    console: list[str] = []
    for task in config.tasks:
        result = _run_task(study, config, task)
        summary["tasks"][task] = result
        lines += _report(task, result, config)
        console += _report(task, result, config, markdown=False)
    return study.finish(summary, [f"# {NAME}", "", *lines], console)


def _run_task(study: Study, config: DiffusionMultimodalStudyConfig, task: str) -> dict[str, Any]:
    root = study.stream(TASKS.index(task))
    seen = [s for index in range(config.training_seeds)
            for s in demonstrations(config, task, index)[1]]
    test_seeds = env_seeds(stream(root, TEST), config.evaluation_episodes, exclude=seen)
    expert_scores = study.cell(f"{task}/expert", _expert_scores, (config, task, test_seeds))
    jobs = [(config, task, index, test_seeds, str(study.path) if index == 0 else None)
            for index in range(config.training_seeds)]
    outcomes: list[dict[str, Any]] = study.cells(
        _seed_outcome, jobs, [f"{task}/seed-{index}" for index in range(len(jobs))],
        f"{task}: training seeds")
    failed = [int(o["_failed"]) for o in outcomes]
    result = summarise(config, task, expert_scores, outcomes,
                       numpy_generator(stream(root, BOOTSTRAP)))
    result["expert_failed_demonstrations"] = failed
    plots = [_plot_rollouts(study, config, task, expert_scores, outcomes[0]),
             _plot_chunks(study, config, task, outcomes[0]["_chunks"])]
    result["plots"] = [study.relative(p) for p in plots]
    result["videos"] = outcomes[0]["_videos"]
    return result


def summarise(config: DiffusionMultimodalStudyConfig, task: str, expert: Scores,
              outcomes: list[dict[str, Any]], generator: np.random.Generator
              ) -> dict[str, Any]:
    """Rows per method with seed intervals (and the bootstrap beside them), and the paired
    comparisons (Holm over the 8 pairs)."""
    methods = config.study(task).methods

    def modes(side: np.ndarray) -> dict[str, float]:
        return {"mode_minus": float(np.mean(side < 0)), "mode_plus": float(np.mean(side > 0)),
                "mode_none": float(np.mean(side == 0))}

    rows: list[dict[str, Any]] = [{"method": "expert", "label": LABELS["expert"],
                                   "success": {"mean": float(expert.success.mean())},
                                   **modes(expert.side)}]
    if expert.final_coverage is not None and expert.max_coverage is not None:
        rows[0]["final_coverage"] = {"mean": float(expert.final_coverage.mean())}
        rows[0]["max_coverage"] = {"mean": float(expert.max_coverage.mean())}
    if expert.collision is not None:
        rows[0]["collision"] = float(expert.collision.mean())
    success = {}
    for method in methods.names():
        found = [o[method] for o in outcomes]
        success[method] = np.stack([s.success for s in found]).astype(float)
        row: dict[str, Any] = {"method": method, "label": LABELS[method],
                               "success": interval_summary(success[method], generator),
                               **modes(np.concatenate([s.side for s in found])),
                               "per_seed_success": success[method].mean(axis=1).tolist(),
                               "seconds_per_chunk": float(np.mean([s.seconds_per_chunk
                                                                   for s in found]))}
        if task == "point-mass":
            row["collision"] = float(np.mean([s.collision.mean() for s in found]))
        else:
            for name in ("final_coverage", "max_coverage"):
                row[name] = interval_summary(np.stack([getattr(s, name) for s in found]),
                                             generator)
        rows.append(row)
    pairs = [(m, b) for m in methods.samplers() for b in BC_METHODS]
    pairs += [("diffusion-dpm-solver++", "diffusion-ddpm"),
              ("diffusion-dpm-solver++", "diffusion-ddim")]
    comparisons = compare({(LABELS[a], LABELS[b]): success[a] - success[b] for a, b in pairs},
                          what="success rate")
    differences = [{**c.to_json(), "a": a, "b": b}
                   for (a, b), c in zip(pairs, comparisons, strict=True)]
    study = config.study(task)
    return {"demonstrations": study.demonstrations, "horizon": study.horizon, "rows": rows,
            "differences": differences}


def _report(task: str, result: dict[str, Any], config: DiffusionMultimodalStudyConfig,
            markdown: bool = True) -> list[str]:
    """The task's section of summary.md (``markdown``), or the same as plain console text."""
    def text(value: str) -> str:
        return escape(value) if markdown else value

    mode_names = ("left / right" if task == "point-mass" else
                  "clockwise / anticlockwise / direct")
    extra = ["collisions"] if task == "point-mass" else ["final coverage", "max coverage"]
    rows = []
    for row in result["rows"]:
        success = row["success"]
        if "low" in success:
            bounds = f"[{number(success['low'])}, {number(success['high'])}]"
            bootstrap = (f"[{number(success['bootstrap_low'])}, "
                         f"{number(success['bootstrap_high'])}]")
        else:
            bounds = bootstrap = "(reference)"
        if task == "point-mass":
            figures = [number(row["collision"])]
            sides = f"{row['mode_minus']:.2f} / {row['mode_plus']:.2f}"
        else:
            figures = [interval(row[k], 3) for k in ("final_coverage", "max_coverage")]
            sides = (f"{row['mode_minus']:.2f} / {row['mode_plus']:.2f} / "
                     f"{row['mode_none']:.2f}")
        seconds = f"{row['seconds_per_chunk']:.4f}" if "seconds_per_chunk" in row else ""
        rows.append([row["label"], number(success["mean"]), bounds, bootstrap, *figures,
                     sides, seconds])
    lines = [f"## {task}", "", text(
        f"{result['demonstrations']} demonstrations per seed, {config.training_seeds} "
        f"training seeds x {config.evaluation_episodes} paired test episodes per method "
        f"(horizon {result['horizon']}). Intervals: 95% Student t over the per-seed means "
        "(the two-way bootstrap over seeds and episodes beside it); differences by a paired "
        f"t-test over the seeds, Holm-adjusted over the {len(result['differences'])} pairs "
        "(no significance from fewer than 3 seeds)."), "",
        *markdown_table(["method", "success", "95% interval", "bootstrap", *extra,
                         mode_names, "CPU s per chunk"], rows, raw=not markdown),
        "", *[f"- {text(d['sentence'])}" for d in result["differences"]]]
    failed = result.get("expert_failed_demonstrations", [])
    if any(failed):
        lines += ["", f"Failed expert demonstrations discarded per training seed: {failed}."]
    if config.run.quick:
        lines += ["", "A --quick smoke run: too few seeds and episodes for conclusions."]
    if markdown:
        lines += ["", *[f"![{escape(Path(p).stem)}]({p})" for p in result["plots"]]]
        lines += [f"- [{escape(Path(v).stem)}]({v})" for v in result["videos"]]
    return [*lines, ""]


# ------------------------------------------------------------------------ pictures
def _scene(axis: Any, config: DiffusionMultimodalStudyConfig, task: str,
           start: Any = None) -> None:
    import matplotlib.patches as patches

    if task == "point-mass":
        world = config.point_mass.world
        axis.add_patch(patches.Circle((0, 0), world.obstacle_radius, color="0.4"))
        axis.add_patch(patches.Circle(world.goal, world.goal_radius, color="tab:green"))
        axis.set_xlim(-1.1, 1.1)
        axis.set_ylim(-1.1, 1.1)
    else:
        from mimetic.envs.push_t import ARENA, state_of, tee_world

        for part in tee_world(np.array(config.push_t.world.goal_pose)):
            axis.add_patch(patches.Polygon(part, color="lightgreen"))
        if start is not None:
            for part in tee_world(state_of(start)[2:]):
                axis.add_patch(patches.Polygon(part, color="slategray", alpha=0.7))
        axis.set_xlim(0, ARENA)
        axis.set_ylim(ARENA, 0)  # image rows are world y
    axis.set_aspect("equal")
    axis.set_xticks([])
    axis.set_yticks([])


def _plot_rollouts(study: Study, config: DiffusionMultimodalStudyConfig, task: str,
                   expert: Scores, outcome: dict[str, Any]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = ["expert", *config.study(task).methods.names()]
    figure, axes = plt.subplots(1, len(methods), figsize=(2.6 * len(methods), 2.9))
    for axis, method in zip(axes, methods, strict=True):
        scores = expert if method == "expert" else outcome[method]
        _scene(axis, config, task)
        for line, ok in zip(scores.paths, scores.success, strict=True):
            axis.plot(line[:, 0], line[:, 1], color="tab:blue" if ok else "tab:red",
                      alpha=0.35, linewidth=0.8)
        axis.set_title(f"{LABELS[method]}\nsuccess {scores.success.mean():.2f}", fontsize=8)
    what = "mass" if task == "point-mass" else "pusher"
    figure.suptitle(f"{task}: the {what}'s test paths (first training seed; red: failed)",
                    fontsize=9)
    figure.tight_layout()
    output = study.plot_path(f"{task}_rollouts")
    save_figure(figure, output, dpi=120)
    plt.close(figure)
    return output


@dataclass(frozen=True)
class SampledChunks:
    """Chunks sampled at one start by each sampler (what the chunk picture draws): on the
    point mass the positions they lead to (``p + dt v_max cumsum(a)``), on Push-T the pusher
    targets they command."""

    panels: list[tuple[str, np.ndarray]]
    """(sampler label, ``(count, T_p (+1), 2)`` lines)."""
    start: dict[str, np.ndarray] | None
    """Push-T: the first demonstration's first observation (None on the point mass)."""
    prediction_horizon: int


def sampled_chunks(config: DiffusionMultimodalStudyConfig, task: str, demos: list[Trajectory],
                   diffusion: Any, count: int = 64) -> SampledChunks:
    """``count`` chunks per sampler from one start (the point mass's mean start, Push-T's
    first demonstration's), each sampler from the same generator seed."""
    methods = config.study(task).methods
    horizon = diffusion.config.observation_horizon
    first = demos[0].observations
    if task == "point-mass":
        world = config.point_mass.world
        start: Any = np.array(world.start, dtype=np.float32)
        observations = {"obs": torch.from_numpy(np.tile(start, (count, horizon, 1)))}
        shown: Any = None
    else:
        shown = {k: np.asarray(v)[0] for k, v in first.items()}  # type: ignore[union-attr]
        observations = {k: torch.from_numpy(np.tile(v.astype(np.float32), (count, horizon, 1)))
                        for k, v in shown.items()}
    panels = []
    for method, (sampler, steps) in methods.samplers().items():
        diffusion.set_sampler(sampler, steps)
        chunks = diffusion.sample_chunks(observations, torch.Generator().manual_seed(0)).numpy()
        if task == "point-mass":
            moves = world.dt * world.max_speed * np.clip(chunks, -1, 1)
            chunks = np.concatenate([np.tile(start, (count, 1, 1)),
                                     start + np.cumsum(moves, axis=1)], axis=1)
        panels.append((LABELS[method], chunks))
    return SampledChunks(panels, shown, diffusion.config.prediction_horizon)


def _plot_chunks(study: Study, config: DiffusionMultimodalStudyConfig, task: str,
                 sampled: SampledChunks) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = sampled.start
    figure, axes = plt.subplots(1, len(sampled.panels), figsize=(2.8 * len(sampled.panels),
                                                                 3.0))
    for axis, (title, lines) in zip(axes, sampled.panels, strict=True):
        _scene(axis, config, task, shown)
        if shown is not None:
            axis.plot(*shown["agent_pos"], "o", color="royalblue")
        for line in lines:
            axis.plot(line[:, 0], line[:, 1], alpha=0.4, linewidth=0.8)
        axis.set_title(title, fontsize=8)
    figure.suptitle(f"{task}: {len(sampled.panels[0][1])} action chunks (T_p = "
                    f"{sampled.prediction_horizon}) sampled at one start", fontsize=9)
    figure.tight_layout()
    output = study.plot_path(f"{task}_sampled_chunks")
    save_figure(figure, output, dpi=120)
    plt.close(figure)
    return output


def _videos(run_path: str, config: DiffusionMultimodalStudyConfig, task: str,
            policies: dict[str, Any], test_seeds: list[int]) -> list[str]:
    """The first ``videos`` test episodes of BC (MSE), BC (GMM) and Diffusion (DDIM)."""
    from mimetic.evaluation.video import write_video

    written: list[str] = []
    if not config.videos:
        return written
    diffusion = policies["diffusion"]
    diffusion.set_sampler(*config.study(task).methods.samplers()["diffusion-ddim"])
    actors = {name: _bc_actor(name, policies[name]) for name in BC_METHODS}
    actors["diffusion-ddim"] = diffusion
    scale = 4 if task == "point-mass" else 1
    for name, actor in actors.items():
        recorded = evaluate(config, task, actor, test_seeds[: config.videos],
                            render=config.videos)
        for index, episode in enumerate(recorded.episodes):
            assert episode.frames is not None
            big = [np.repeat(np.repeat(np.asarray(f), scale, axis=0), scale, axis=1)
                   for f in episode.frames]
            relative = f"videos/{task}_{name}_{index}.mp4"
            (Path(run_path) / relative).parent.mkdir(parents=True, exist_ok=True)
            write_video(big, Path(run_path) / relative, fps=20 if task == "point-mass" else 10)
            written.append(relative)
    return written
