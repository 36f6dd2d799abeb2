"""Experiment ``dagger-carracing``: behaviour cloning vs DAgger from pixels on CarRacing-v3.

The expert (:class:`mimetic.envs.carracing.CarRacingExpert`) is privileged: it reads the
track and the car's pose from the simulator. Both learners see only the 96 x 96 x 3 frames
and are trained by :func:`mimetic.algorithms.bc.train_bc` with the same network and steps.

At equal numbers of expert labels (``k * episodes_per_iteration * horizon`` for
``k = 1 .. iterations``):

* BC trains on ``k * episodes_per_iteration`` expert demonstrations;
* DAgger (Ross, Gordon & Bagnell 2011) starts from the same first round of expert
  demonstrations, then each round rolls out ``pi_i = beta_i pi* + (1 - beta_i) pi_hat_i``
  (by default ``beta = 0`` after the first round: the one-then-zero schedule), has the
  expert label every visited frame, aggregates and retrains.

Each learner's return is measured on the same held-out test tracks (seeds distinct from
DAgger's validation tracks, which only pick its best learner), beside the expert's and a
random policy's. Writes ``summary.json``, ``plots/return_vs_labels.png`` and mp4 videos of the
expert, the last BC learner and DAgger's best learner. Needs the ``box2d`` extra.

With ``--expert keyboard`` a person is the expert (:mod:`mimetic.envs.keyboard`): a window
shows every rollout, the person drives the demonstrations and, in DAgger's later rounds,
holds the keys they would press while the learner drives.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.dagger import (
    DAggerConfig,
    DAggerSeeds,
    dagger,
    evaluate_on,
    training_steps,
)
from mimetic.collection.rollouts import evaluate, rollout
from mimetic.core.configs import check_choices
from mimetic.core.seeding import env_seeds, numpy_generator
from mimetic.envs.carracing import CarRacingExpert, make_carracing
from mimetic.envs.keyboard import carracing_keyboard_expert
from mimetic.evaluation.video import record_episode
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.plots import line_plot
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import TrainerConfig

TEST, RANDOM_POLICY = 8, 9
"""Children of DAgger's seed this experiment uses (DAgger's own are 0-7)."""


def _default_dagger() -> DAggerConfig:
    return DAggerConfig(
        iterations=4, episodes_per_iteration=2, horizon=400, validation_episodes=5,
        learner=LearnerConfig(
            policy=BCConfig(head="deterministic", hidden=(128,), features=128, keypoints=16,
                            conv_strides=(2, 2, 1)),
            trainer=TrainerConfig(steps=600, batch_size=64, checkpoint_every=0)),
        steps_per_label=0.75)


@dataclass(frozen=True)
class DaggerCarRacingConfig:
    """BC vs DAgger from pixels on CarRacing-v3 at equal expert labels."""

    dagger: DAggerConfig = field(default_factory=_default_dagger)
    """DAgger's rounds (T = 400 steps; a full lap takes about 900), schedule (one-then-zero:
    the expert drives round 1 only; exponential: beta_i = beta^(i-1)), validation episodes,
    learner (a small keypoint CNN on the frames) and seed. BC is trained at the same label
    counts with the same learner settings and steps per label."""
    evaluation_episodes: int = 5
    """Held-out test episodes per learner (seeds distinct from DAgger's validation ones)."""
    expert: Literal["pursuit", "keyboard"] = "pursuit"
    """Who demonstrates and labels: the privileged pure-pursuit controller, or a person at
    the arrow keys of the window that opens (left/right steer, up gas, down brake; Escape
    stops). With ``keyboard`` no expert video is recorded."""
    videos: bool = True
    """Write mp4 videos of the expert and the learners."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show progress bars."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.evaluation_episodes < 1:
            raise ValueError(f"evaluation_episodes: expected >= 1, got "
                             f"{self.evaluation_episodes}")
        if self.dagger.schedule == "constant" and self.dagger.beta < 1.0:
            raise ValueError("schedule: round 1 is the expert demonstrations BC also gets, so "
                             f"beta_1 must be 1; 'constant' with beta={self.dagger.beta} is not")


def run(config: DaggerCarRacingConfig) -> Path:
    """Run the comparison; returns the run directory."""
    person = config.expert == "keyboard"
    settings = config.dagger
    horizon = settings.horizon
    env = make_carracing(render_mode="human") if person else make_carracing()
    run_dir = RunDirectory.create("dagger-carracing", config.out_root)
    run_dir.write_config(config)
    expert = carracing_keyboard_expert() if person else CarRacingExpert()
    seeds = DAggerSeeds(settings.seed)
    validation = seeds.validation(settings.validation_episodes)
    test_seeds = env_seeds(seeds.child(TEST), config.evaluation_episodes, exclude=validation)

    def expert_act(observation: Any) -> Any:
        return expert.label(observation, env)

    expert_score = evaluate(env, expert_act, test_seeds, horizon)
    random_generator = numpy_generator(seeds.child(RANDOM_POLICY))
    random_score = evaluate(env, lambda o: np.array([random_generator.uniform(-1, 1),
                                                     *random_generator.uniform(0, 1, 2)],
                                                    dtype=np.float32), test_seeds, horizon)

    # DAgger: round 1 follows the expert, later rounds the learner (labels from the expert)
    result = dagger(env, expert, settings, run_dir=run_dir, progress=config.progress)

    # BC at the same label counts: demonstrations on the seeds of DAgger's rounds, each
    # learner from the stream of DAgger's learner of that round (round 1: the same learner)
    demos = []
    rows: list[dict[str, Any]] = []
    bc_policy: BCPolicy | None = None
    bar = tqdm(range(1, settings.iterations + 1), desc="BC", disable=not config.progress,
               leave=False)
    for iteration in bar:
        for episode in range(settings.episodes_per_iteration):
            demos.append(rollout(env, expert_act, horizon,
                                 seeds.episode(iteration, episode)).trajectory)
        size = sum(len(d) for d in demos)
        bc_policy = train_bc(demos, training_steps(settings.learner, size,
                                                   settings.steps_per_label),
                             seed=seeds.learner(iteration), progress=False)
        score = evaluate_on(env, bc_policy, test_seeds, horizon)
        dagger_score = evaluate_on(env, result.policies[iteration - 1], test_seeds, horizon)
        row = {"iteration": iteration,
               "labels_bc": int(sum(len(d) for d in demos)),
               "labels_dagger": int(sum(result.labels_per_iteration[:iteration])),
               "bc_return": score["return_mean"], "bc_return_ci95": score["return_ci95"],
               "dagger_return": dagger_score["return_mean"],
               "dagger_return_ci95": dagger_score["return_ci95"],
               "dagger_validation_return": result.validation[iteration - 1]["return_mean"]}
        rows.append(row)
        run_dir.log("comparison", iteration, **{k: v for k, v in row.items()
                                                if k != "iteration"})
    run_dir.close()

    summary: dict[str, Any] = {
        "experiment": "dagger-carracing", "env": "CarRacing-v3", "horizon": horizon,
        "expert_return": expert_score["return_mean"],
        "expert_return_ci95": expert_score["return_ci95"],
        "random_return": random_score["return_mean"], "rows": rows,
        "dagger_best_iteration": result.best_index + 1,
        "dagger_best_return": rows[result.best_index]["dagger_return"],
        "dagger_best_validation_return": result.validation[result.best_index]["return_mean"],
        "test_seeds": test_seeds, "validation_seeds": validation,
        "bc_final_return": rows[-1]["bc_return"],
    }
    labels = [float(r["labels_dagger"]) for r in rows]
    plot = line_plot(run_dir.plot_path("return_vs_labels"), {
        "BC": ([float(r["labels_bc"]) for r in rows], [r["bc_return"] for r in rows]),
        "DAgger": (labels, [r["dagger_return"] for r in rows]),
        "expert": (labels, [expert_score["return_mean"]] * len(rows)),
        "random": (labels, [random_score["return_mean"]] * len(rows))},
        errors={"BC": [r["bc_return_ci95"] for r in rows],
                "DAgger": [r["dagger_return_ci95"] for r in rows]},
        xlabel="expert labels (frames)", ylabel=f"return over {horizon} steps",
        title="CarRacing-v3 from pixels: BC vs DAgger")
    summary["plots"] = [str(plot.relative_to(run_dir.path))]
    summary["videos"] = []
    if config.videos:
        video_env = make_carracing(render_mode="rgb_array")
        best = result.best_policy
        assert bc_policy is not None
        learners: dict[str, Any] = {"bc": bc_policy, "dagger": best}
        if not person:  # a person would have to drive again, unseen, for this video
            learners = {"expert": lambda o: expert.label(o, video_env), **learners}
        for name, actor in tqdm(learners.items(), desc="videos", disable=not config.progress,
                                leave=False):
            if isinstance(actor, BCPolicy):
                actor.reset()
                actor = actor.act
            path, _ = record_episode(video_env, actor, horizon, test_seeds[0],
                                     run_dir.file(f"videos/{name}.mp4"), fps=50)
            summary["videos"].append(str(path.relative_to(run_dir.path)))
        video_env.close()
    env.close()
    run_dir.write_summary(summary)
    lines = ["# dagger-carracing", "",
             f"Expert return {expert_score['return_mean']:.1f} "
             f"(+/- {expert_score['return_ci95']:.1f}), random {random_score['return_mean']:.1f},"
             f" over {horizon} steps on {config.evaluation_episodes} held-out tracks.", "",
             "| round | labels | BC return | DAgger return |", "|---|---|---|---|"]
    lines += [f"| {r['iteration']} | {r['labels_dagger']} | {r['bc_return']:.1f} +/- "
              f"{r['bc_return_ci95']:.1f} | {r['dagger_return']:.1f} +/- "
              f"{r['dagger_return_ci95']:.1f} |" for r in rows]
    lines += ["", f"![return]({summary['plots'][0]})", ""]
    lines += [f"- [{Path(v).stem}]({v})" for v in summary["videos"]]
    run_dir.write_markdown("\n".join(lines) + "\n")
    print(f"dagger-carracing: expert {expert_score['return_mean']:.1f}, random "
          f"{random_score['return_mean']:.1f} (T={horizon})")
    for r in rows:
        print(f"  labels {r['labels_dagger']:>6}  BC {r['bc_return']:8.1f}  DAgger "
              f"{r['dagger_return']:8.1f}")
    print(f"  run directory: {run_dir.path}")
    return run_dir.path
