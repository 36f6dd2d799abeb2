"""Experiment ``diffusion-multimodal``: behaviour cloning vs Diffusion Policy where the
demonstrators succeed in two ways (Chi et al. 2023, "Diffusion Policy", Sec. IV-A).

Task (``point-mass``, :mod:`mimetic.envs.point_mass`): a point mass must pass a central
obstacle to reach a goal; :class:`~mimetic.envs.point_mass.TwoWayExpert` goes left or right
with probability 1/2. At equal demonstrations the run trains, per training seed:

* BC (MSE): a deterministic regressor, ``min E ||pi(s) - a||^2`` -- the mean of the modes;
* BC (GMM): a mixture of Gaussians by maximum likelihood (sampled at test time);
* Diffusion Policy with the temporal U-Net, evaluated with three samplers on the same
  network: DDPM (all ``K`` steps), DDIM and DPM-Solver++ (few steps).

Per method it reports the success rate (mean over ``training_seeds`` x
``evaluation_episodes`` paired test episodes, with a two-way bootstrap interval over seeds
and episodes), collisions, mode coverage (the share of rollouts passing left and right), the
paired difference of each Diffusion sampler against each BC variant with a sentence on its
significance, the expert's own success on the same episodes, seconds per chunk, pictures of
the rollouts and of the chunks sampled at the start, and videos.

Seeds: test episodes ``stream(seed, 0)``; training seed ``r`` draws its demonstrations from
``stream(seed, 1, r, 0)`` (distinct, and disjoint from the test episodes, checked) and its
learners' initialisation and batches from ``stream(seed, 1, r, 1 + m)``.
"""

from __future__ import annotations

import multiprocessing
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from tqdm.auto import tqdm

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.diffusion import DiffusionLearnerConfig, train_diffusion
from mimetic.collection.rollouts import rollout
from mimetic.core.configs import check_choices
from mimetic.core.seeding import env_seeds, numpy_generator, seed_sequence, stream
from mimetic.core.statistics import crossed_bootstrap_interval, difference_sentence
from mimetic.core.types import Trajectory
from mimetic.envs.point_mass import PointMassConfig, PointMassEnv, TwoWayExpert
from mimetic.policies.bc import BCConfig
from mimetic.policies.diffusion import DiffusionConfig
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import OptimizerConfig, TrainerConfig

TEST, LEARNERS, BOOTSTRAP = 0, 1, 2
"""Children of the experiment's seed (learners: ``(1, r)`` for training seed ``r``)."""
DEMOS = 0
"""Child of a training seed's stream; learner ``m`` takes child ``1 + m``."""
BC_METHODS = ("bc-mse", "bc-gmm")
LABELS = {"expert": "expert", "bc-mse": "BC (MSE)", "bc-gmm": "BC (GMM)",
          "diffusion-ddpm": "Diffusion, DDPM", "diffusion-ddim": "Diffusion, DDIM",
          "diffusion-dpm-solver++": "Diffusion, DPM-Solver++"}


def _bc_learner(head: Literal["deterministic", "gmm"]) -> LearnerConfig:
    return LearnerConfig(BCConfig(head=head, hidden=(256, 256), features=256),
                         TrainerConfig(steps=2000, batch_size=256, checkpoint_every=0,
                                       optim=OptimizerConfig(learning_rate=1e-3)))


def _diffusion_learner() -> DiffusionLearnerConfig:
    return DiffusionLearnerConfig(
        DiffusionConfig(down_dims=(32, 64, 128), step_embedding=64),
        TrainerConfig(steps=2000, batch_size=64, checkpoint_every=0,
                      optim=OptimizerConfig(learning_rate=1e-3, ema_decay=0.995)))


@dataclass(frozen=True)
class DiffusionMultimodalConfig:
    """BC (MSE, GMM) vs Diffusion Policy (DDPM, DDIM, DPM-Solver++) on a two-mode task."""

    task: Literal["point-mass"] = "point-mass"
    """The task with two ways to succeed."""
    point_mass: PointMassConfig = field(default_factory=PointMassConfig)
    """Geometry of the point-mass task."""
    demonstrations: int = 100
    """Expert episodes per training seed (every method trains on the same ones)."""
    expert_noise: float = 0.05
    """Std of the Gaussian noise on the expert's commands (a person's hand)."""
    horizon: int = 100
    """Steps per episode."""
    training_seeds: int = 3
    """Learners trained per method."""
    evaluation_episodes: int = 50
    """Paired test episodes per learner."""
    bc_mse: LearnerConfig = field(default_factory=lambda: _bc_learner("deterministic"))
    """BC with a squared loss."""
    bc_gmm: LearnerConfig = field(default_factory=lambda: _bc_learner("gmm"))
    """BC with a Gaussian-mixture head."""
    diffusion: DiffusionLearnerConfig = field(default_factory=_diffusion_learner)
    """Diffusion Policy (its sampler setting is replaced by the three below)."""
    ddim_steps: int = 10
    """Denoising steps of DDIM."""
    fast_steps: int = 5
    """Denoising steps of DPM-Solver++."""
    videos: int = 2
    """Test episodes recorded per method (first training seed)."""
    workers: int = 2
    """Processes training and scoring seeds in parallel (one torch thread each)."""
    seed: int = 0
    """Root seed."""
    quick: bool = False
    """Smoke run: 1 training seed, 10 episodes, 300 training steps."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show progress bars."""

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("demonstrations", "horizon", "training_seeds", "evaluation_episodes",
                     "ddim_steps", "fast_steps", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.expert_noise < 0 or self.videos < 0:
            raise ValueError(f"expert_noise and videos: expected >= 0, got "
                             f"{self.expert_noise} and {self.videos}")
        if self.bc_mse.policy.head != "deterministic" or self.bc_gmm.policy.head != "gmm":
            raise ValueError("bc_mse policy head must be deterministic and bc_gmm policy head "
                             "gmm (they are the two BC baselines)")
        limit = self.diffusion.policy.train_steps
        if max(self.ddim_steps, self.fast_steps) > limit:
            raise ValueError(f"ddim_steps and fast_steps: expected <= the diffusion schedule's "
                             f"{limit} steps, got {self.ddim_steps} and {self.fast_steps}")

    def effective(self) -> DiffusionMultimodalConfig:
        """The settings actually run (``quick`` shrinks them)."""
        if not self.quick:
            return self

        def short(trainer: TrainerConfig) -> TrainerConfig:
            return replace(trainer, steps=min(trainer.steps, 300))

        return replace(self, training_seeds=1, evaluation_episodes=10, videos=1,
                       demonstrations=min(self.demonstrations, 30),
                       bc_mse=replace(self.bc_mse, trainer=short(self.bc_mse.trainer)),
                       bc_gmm=replace(self.bc_gmm, trainer=short(self.bc_gmm.trainer)),
                       diffusion=replace(self.diffusion, trainer=short(self.diffusion.trainer)))

    def samplers(self) -> dict[str, tuple[Any, int]]:
        """Diffusion method name -> (sampler, steps)."""
        return {"diffusion-ddpm": ("ddpm", self.diffusion.policy.train_steps),
                "diffusion-ddim": ("ddim", self.ddim_steps),
                "diffusion-dpm-solver++": ("dpm-solver++", self.fast_steps)}

    def methods(self) -> list[str]:
        return [*BC_METHODS, *self.samplers()]


# --------------------------------------------------------------------------- episodes
def passing_side(trajectory: Trajectory) -> int:
    """-1 (left), +1 (right) or 0 (never level with the obstacle): the sign of ``x`` at the
    first step with ``y >= 0``."""
    positions = np.asarray(trajectory.observations)
    level = np.flatnonzero(positions[:, 1] >= 0.0)
    return 0 if level.size == 0 else int(np.sign(positions[level[0], 0]) or 1)


@dataclass(frozen=True)
class Scores:
    """One method's episodes on the test seeds."""

    success: np.ndarray
    collision: np.ndarray
    side: np.ndarray
    paths: list[np.ndarray]
    seconds_per_chunk: float = 0.0


def _score(env: PointMassEnv, act: Any, reset: Any, seeds: list[int], horizon: int
           ) -> Scores:
    success, collision, side, paths = [], [], [], []
    for seed in seeds:
        reset(seed)
        episode = rollout(env, act, horizon, seed)
        terminal = len(episode.trajectory) < horizon and not episode.success
        success.append(episode.success)
        collision.append(terminal)
        side.append(passing_side(episode.trajectory))
        paths.append(np.asarray(episode.trajectory.observations))
    return Scores(np.array(success), np.array(collision), np.array(side), paths)


def demonstrations(config: DiffusionMultimodalConfig, index: int) -> tuple[list[Trajectory],
                                                                            list[int]]:
    """Training seed ``index``'s expert episodes and their environment seeds."""
    source = stream(seed_sequence(config.seed), LEARNERS, index, DEMOS)
    seeds = env_seeds(source, config.demonstrations)
    env = PointMassEnv(config.point_mass, config.horizon)
    episodes = []
    for number, seed in enumerate(seeds):
        expert = TwoWayExpert(config.point_mass, noise=config.expert_noise,
                              seed=int(seeds[number]))
        episodes.append(rollout(env, expert, config.horizon, seed).trajectory)
    return episodes, seeds


def _seed_outcome(job: tuple[DiffusionMultimodalConfig, int, list[int]]
                  ) -> dict[str, Any]:
    """Train every method on training seed ``index``'s demonstrations; score each on the
    test seeds."""
    config, index, test_seeds = job
    torch.set_num_threads(1)
    demos, _ = demonstrations(config, index)
    learners = stream(seed_sequence(config.seed), LEARNERS, index)
    env = PointMassEnv(config.point_mass, config.horizon)
    out: dict[str, Any] = {}
    policies: dict[str, Any] = {}
    for number, (name, learner) in enumerate((("bc-mse", config.bc_mse),
                                              ("bc-gmm", config.bc_gmm))):
        policy = train_bc(demos, learner, seed=stream(learners, 1 + number), progress=False)
        deterministic = name == "bc-mse"
        policies[name] = (policy, deterministic)
        out[name] = _score(env, lambda o, p=policy, d=deterministic: p.act(o, d),
                           lambda s, p=policy: p.reset(seed=s), test_seeds, config.horizon)
    diffusion = train_diffusion(demos, config.diffusion, seed=stream(learners, 3),
                                progress=False)
    for name, (sampler, steps) in config.samplers().items():
        diffusion.set_sampler(sampler, steps)
        began = time.process_time()
        scores = _score(env, diffusion.act, lambda s: diffusion.reset(seed=s), test_seeds,
                        config.horizon)
        chunks = sum(int(np.ceil((len(p) - 1) / config.diffusion.policy.action_horizon))
                     for p in scores.paths)
        out[name] = replace(scores, seconds_per_chunk=(time.process_time() - began) / chunks)
    if index == 0:  # for the pictures and videos
        out["_policies"] = (demos, {**policies, "diffusion": diffusion})
    return out


def run(config: DiffusionMultimodalConfig) -> Path:
    """Run the comparison; returns the run directory."""
    config = config.effective()
    run_dir = RunDirectory.create("diffusion-multimodal", config.out_root)
    run_dir.write_config(config)
    root = seed_sequence(config.seed)
    seen = [s for index in range(config.training_seeds)
            for s in demonstrations(config, index)[1]]
    test_seeds = env_seeds(stream(root, TEST), config.evaluation_episodes, exclude=seen)
    env = PointMassEnv(config.point_mass, config.horizon)
    expert = TwoWayExpert(config.point_mass, noise=config.expert_noise)
    expert_scores = _score(env, expert, lambda s: expert.reset(seed=s), test_seeds,
                           config.horizon)
    jobs = [(config, index, test_seeds) for index in range(config.training_seeds)]
    bar = tqdm(total=len(jobs), desc="training seeds", disable=not config.progress)
    outcomes: list[dict[str, Any]] = []
    if config.workers > 1 and len(jobs) > 1:
        with multiprocessing.get_context("fork").Pool(min(config.workers, len(jobs))) as pool:
            for outcome in pool.imap(_seed_outcome, jobs):
                outcomes.append(outcome)
                bar.update()
    else:
        for job in jobs:
            outcomes.append(_seed_outcome(job))
            bar.update()
    bar.close()
    demos, policies = outcomes[0].pop("_policies")
    diffusion = policies["diffusion"]
    summary = summarise(config, expert_scores, outcomes, numpy_generator(stream(root,
                                                                              BOOTSTRAP)))
    plots = [_plot_paths(run_dir, config, expert_scores, outcomes[0]),
             _plot_chunks(run_dir, config, demos, diffusion)]
    summary["plots"] = [str(p.relative_to(run_dir.path)) for p in plots]
    summary["videos"] = _videos(run_dir, config, policies, test_seeds)
    run_dir.write_summary(summary)
    lines = _report(summary)
    run_dir.write_markdown("# diffusion-multimodal\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    run_dir.close()
    return run_dir.path


def summarise(config: DiffusionMultimodalConfig, expert: Scores,
              outcomes: list[dict[str, Scores]], generator: np.random.Generator
              ) -> dict[str, Any]:
    """Rows per method with intervals, and the paired differences."""
    rows = [{"method": "expert", "label": LABELS["expert"],
             "success": float(expert.success.mean()),
             "collision": float(expert.collision.mean()),
             "left": float(np.mean(expert.side < 0)), "right": float(np.mean(expert.side > 0))}]
    success = {}
    for method in config.methods():
        values = np.stack([o[method].success for o in outcomes]).astype(float)
        success[method] = values
        mean, low, high = crossed_bootstrap_interval(values, generator)
        sides = np.concatenate([o[method].side for o in outcomes])
        rows.append({"method": method, "label": LABELS[method], "success": mean,
                     "success_low": low, "success_high": high,
                     "collision": float(np.mean([o[method].collision.mean()
                                                 for o in outcomes])),
                     "left": float(np.mean(sides < 0)), "right": float(np.mean(sides > 0)),
                     "per_seed": values.mean(axis=1).tolist(),
                     "seconds_per_chunk": float(np.mean([o[method].seconds_per_chunk
                                                         for o in outcomes]))})
    differences = []
    for method in config.samplers():
        for baseline in BC_METHODS:
            mean, low, high = crossed_bootstrap_interval(success[method] - success[baseline],
                                                         generator)
            differences.append({"a": method, "b": baseline, "mean": mean, "low": low,
                                "high": high, "sentence": difference_sentence(
                                    LABELS[method], LABELS[baseline], mean, low, high,
                                    what="success rate")})
    fast = "diffusion-dpm-solver++"
    mean, low, high = crossed_bootstrap_interval(success[fast] - success["diffusion-ddpm"],
                                                 generator)
    differences.append({"a": fast, "b": "diffusion-ddpm", "mean": mean, "low": low,
                        "high": high, "sentence": difference_sentence(
                            LABELS[fast], LABELS["diffusion-ddpm"], mean, low, high,
                            what="success rate")})
    return {"task": config.task, "demonstrations": config.demonstrations,
            "training_seeds": config.training_seeds,
            "evaluation_episodes": config.evaluation_episodes, "rows": rows,
            "differences": differences, "quick": config.quick}


def _report(summary: dict[str, Any]) -> list[str]:
    lines = [f"Task {summary['task']}: {summary['demonstrations']} demonstrations per seed, "
             f"{summary['training_seeds']} training seeds x {summary['evaluation_episodes']} "
             "paired test episodes per method (95% two-way bootstrap intervals).", "",
             "| method | success | 95% interval | collisions | left / right | s per chunk |",
             "|---|---|---|---|---|---|"]
    for row in summary["rows"]:
        interval = (f"[{row['success_low']:.2f}, {row['success_high']:.2f}]"
                    if "success_low" in row else "(reference)")
        seconds = f"{row['seconds_per_chunk']:.4f}" if "seconds_per_chunk" in row else ""
        lines.append(f"| {row['label']} | {row['success']:.2f} | {interval} | "
                     f"{row['collision']:.2f} | {row['left']:.2f} / {row['right']:.2f} | "
                     f"{seconds} |")
    lines += ["", *[d["sentence"] for d in summary["differences"]]]
    if summary["quick"]:
        lines += ["", "A --quick smoke run: too few seeds and episodes for conclusions."]
    return lines


# ------------------------------------------------------------------------ pictures
def _scene(axis: Any, config: PointMassConfig) -> None:
    import matplotlib.patches as patches

    axis.add_patch(patches.Circle((0, 0), config.obstacle_radius, color="0.4"))
    axis.add_patch(patches.Circle(config.goal, config.goal_radius, color="tab:green"))
    axis.set_xlim(-1.1, 1.1)
    axis.set_ylim(-1.1, 1.1)
    axis.set_aspect("equal")
    axis.set_xticks([])
    axis.set_yticks([])


def _plot_paths(run_dir: RunDirectory, config: DiffusionMultimodalConfig, expert: Scores,
                outcome: dict[str, Scores]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = ["expert", *config.methods()]
    figure, axes = plt.subplots(1, len(methods), figsize=(2.6 * len(methods), 2.9))
    for axis, method in zip(axes, methods, strict=True):
        scores = expert if method == "expert" else outcome[method]
        _scene(axis, config.point_mass)
        for line, ok in zip(scores.paths, scores.success, strict=True):
            axis.plot(line[:, 0], line[:, 1], color="tab:blue" if ok else "tab:red",
                      alpha=0.35, linewidth=0.8)
        axis.set_title(f"{LABELS[method]}\nsuccess {scores.success.mean():.2f}", fontsize=8)
    figure.suptitle("Test rollouts (first training seed; red: failed)", fontsize=9)
    figure.tight_layout()
    output = run_dir.plot_path("rollouts")
    figure.savefig(output, dpi=120)
    plt.close(figure)
    return output


def _plot_chunks(run_dir: RunDirectory, config: DiffusionMultimodalConfig,
                 demos: list[Trajectory], diffusion: Any) -> Path:
    """Chunks sampled at the mean start by each sampler, drawn as the positions they lead to
    (``p + dt v_max cumsum(a)``), beside the demonstrations' first ``T_p`` steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world = config.point_mass
    start = np.array(world.start, dtype=np.float32)
    horizon = diffusion.config.observation_horizon
    count = 64
    panels: list[tuple[str, np.ndarray]] = [("demonstrations", np.stack([
        np.asarray(d.observations)[: diffusion.config.prediction_horizon + 1] for d in demos
        if len(d) >= diffusion.config.prediction_horizon]))]
    observations = {"obs": torch.from_numpy(np.tile(start, (count, horizon, 1)))}
    for method, (sampler, steps) in config.samplers().items():
        diffusion.set_sampler(sampler, steps)
        chunks = diffusion.sample_chunks(observations, torch.Generator().manual_seed(0))
        moves = world.dt * world.max_speed * np.clip(chunks.numpy(), -1, 1)
        panels.append((LABELS[method], np.concatenate([np.tile(start, (count, 1, 1)),
                                                      start + np.cumsum(moves, axis=1)], 1)))
    figure, axes = plt.subplots(1, len(panels), figsize=(2.8 * len(panels), 3.0))
    for axis, (title, lines) in zip(axes, panels, strict=True):
        _scene(axis, world)
        for line in lines:
            axis.plot(line[:, 0], line[:, 1], alpha=0.4, linewidth=0.8)
        axis.set_title(title, fontsize=8)
    figure.suptitle(f"{count} action chunks (T_p = {diffusion.config.prediction_horizon}) "
                    "sampled at the start", fontsize=9)
    figure.tight_layout()
    path = run_dir.plot_path("sampled_chunks")
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def _videos(run_dir: RunDirectory, config: DiffusionMultimodalConfig,
            policies: dict[str, Any], test_seeds: list[int]) -> list[str]:
    """The first ``videos`` test episodes of BC (MSE), BC (GMM) and Diffusion (DDIM), frames
    scaled 4x."""
    from mimetic.evaluation.video import write_video

    written = []
    env = PointMassEnv(config.point_mass, config.horizon, render_mode="rgb_array")
    diffusion = policies["diffusion"]
    diffusion.set_sampler(*config.samplers()["diffusion-ddim"])
    actors = {name: (lambda o, p=policy, d=deterministic: p.act(o, d))
              for name, (policy, deterministic) in ((n, policies[n]) for n in BC_METHODS)}
    actors["diffusion-ddim"] = diffusion.act
    resets = {name: policies[name][0].reset for name in BC_METHODS}
    resets["diffusion-ddim"] = diffusion.reset
    for name, act in actors.items():
        for number, seed in enumerate(test_seeds[: config.videos]):
            resets[name](seed=seed)
            observation, _ = env.reset(seed=seed)
            frames = [env.render()]
            for _ in range(config.horizon):
                observation, _, terminated, truncated, _ = env.step(act(observation))
                frames.append(env.render())
                if terminated or truncated:
                    break
            big = [np.repeat(np.repeat(np.asarray(f), 4, axis=0), 4, axis=1) for f in frames]
            path = write_video(big, run_dir.file(f"videos/{name}_{number}.mp4"))
            written.append(str(path.relative_to(run_dir.path)))
    return written
