"""Experiment ``dagger-carracing``: behaviour cloning vs DAgger from pixels on CarRacing-v3.

The expert (:class:`mimetic.envs.carracing.CarRacingExpert`) is privileged: it reads the
track and the car's pose from the simulator. Both learners see only the 96 x 96 x 3 frames
and are trained by :func:`mimetic.algorithms.bc.train_bc` with the same network and steps.

At equal numbers of expert labels (``k * episodes_per_iteration * horizon`` for
``k = 1 .. iterations``):

* BC trains on ``k * episodes_per_iteration`` expert demonstrations;
* DAgger (Ross, Gordon & Bagnell 2011) starts from the same first round of expert
  demonstrations, then each round rolls out ``pi_i = beta_i pi* + (1 - beta_i) pi_hat_i``
  (by default ``beta = 0`` after the first round: the notes' one-then-zero schedule), has the
  expert label every visited frame, aggregates and retrains.

Each learner's return is measured on the same held-out seeds, beside the expert's and a
random policy's. Writes ``summary.json``, ``plots/return_vs_labels.png`` and mp4 videos of the
expert, the last BC learner and DAgger's best learner. Needs the ``box2d`` extra.

With ``--expert keyboard`` a person is the expert (:mod:`mimetic.envs.keyboard`): a window
shows every rollout, the person drives the demonstrations and, in DAgger's later rounds,
holds the keys they would press while the learner drives.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from mimetic.algorithms.bc import BCConfig, BCPolicy, train_bc
from mimetic.algorithms.dagger import DAggerConfig, Schedule, dagger, training_steps
from mimetic.configs import check_choices
from mimetic.envs.carracing import CarRacingExpert, make_carracing
from mimetic.envs.keyboard import carracing_keyboard_expert
from mimetic.evaluation.rollouts import evaluate, rollout
from mimetic.evaluation.video import record_episode
from mimetic.plots import line_plot
from mimetic.runs import RunDirectory

VALIDATION_OFFSET = 10**6  # seeds of held-out evaluation episodes (as DAgger's validation)


@dataclass(frozen=True)
class DaggerCarRacingConfig:
    """BC vs DAgger from pixels on CarRacing-v3 at equal expert labels."""

    iterations: int = 4
    """DAgger rounds; BC is trained at the same label counts."""
    episodes_per_iteration: int = 2
    """Episodes labelled by the expert per round."""
    schedule: Schedule = "one-then-zero"
    """DAgger's beta schedule: one-then-zero (the expert drives round 1 only), exponential
    (``beta_i = beta^(i-1)``: the expert keeps driving a share of the steps) or constant."""
    beta: float = 0.5
    """The base of the exponential schedule, or the constant."""
    horizon: int = 400
    """T, steps per episode (a full lap takes about 900)."""
    evaluation_episodes: int = 5
    """Held-out episodes per learner (also DAgger's validation)."""
    expert: Literal["pursuit", "keyboard"] = "pursuit"
    """Who demonstrates and labels: the privileged pure-pursuit controller, or a person at
    the arrow keys of the window that opens (left/right steer, up gas, down brake; Escape
    stops). With ``keyboard`` no expert video is recorded."""
    bc: BCConfig = field(default_factory=lambda: BCConfig(
        head="deterministic", steps=600, batch_size=64, hidden=(128,), features=128,
        keypoints=16, conv_strides=(2, 2, 1), learning_rate=1e-3))
    """How every learner is trained (a small keypoint CNN on the frames)."""
    steps_per_label: float = 0.75
    """Training steps per frame in a learner's data (at least ``bc.steps``): BC and DAgger
    learners make the same number of passes over their data as it grows."""
    videos: bool = True
    """Write mp4 videos of the expert and the learners."""
    seed: int = 0
    """Seed of tracks, rollouts and training."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show progress bars."""

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("iterations", "episodes_per_iteration", "horizon", "evaluation_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if not self.steps_per_label >= 0.0:
            raise ValueError(f"steps_per_label: expected >= 0, got {self.steps_per_label}")
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"beta: expected a probability in [0, 1], got {self.beta}")
        if self.schedule == "constant" and self.beta < 1.0:
            raise ValueError("schedule: round 1 is the expert demonstrations BC also gets, so "
                             f"beta_1 must be 1; 'constant' with beta={self.beta} is not")


def run(config: DaggerCarRacingConfig) -> Path:
    """Run the comparison; returns the run directory."""
    person = config.expert == "keyboard"
    env = make_carracing(render_mode="human") if person else make_carracing()
    run_dir = RunDirectory.create("dagger-carracing", config.out_root)
    run_dir.write_config(config)
    expert = carracing_keyboard_expert() if person else CarRacingExpert()
    evaluation_seed = config.seed + VALIDATION_OFFSET

    def expert_act(observation: Any) -> Any:
        return expert.label(observation, env)

    expert_score = evaluate(env, expert_act, config.evaluation_episodes, config.horizon,
                            seed=evaluation_seed)
    random_generator = np.random.default_rng(config.seed)
    random_score = evaluate(env, lambda o: np.array([random_generator.uniform(-1, 1),
                                                     *random_generator.uniform(0, 1, 2)],
                                                    dtype=np.float32),
                            config.evaluation_episodes, config.horizon, seed=evaluation_seed)

    # DAgger: round 1 follows the expert, later rounds the learner (labels from the expert)
    result = dagger(env, expert, DAggerConfig(
        iterations=config.iterations, episodes_per_iteration=config.episodes_per_iteration,
        horizon=config.horizon, schedule=config.schedule, beta=config.beta,
        validation_episodes=config.evaluation_episodes, bc=config.bc,
        steps_per_label=config.steps_per_label, seed=config.seed),
        run_dir=run_dir, progress=config.progress)

    # BC at the same label counts; demonstrations on the seeds of DAgger's first round onwards
    demos = []
    rows: list[dict[str, Any]] = []
    bc_policy: BCPolicy | None = None
    bar = tqdm(range(1, config.iterations + 1), desc="BC", disable=not config.progress,
               leave=False)
    for iteration in bar:
        for episode in range(config.episodes_per_iteration):
            seed = config.seed + 1000 * iteration + episode
            demos.append(rollout(env, expert_act, config.horizon, seed).trajectory)
        size = sum(len(d) for d in demos)
        bc_policy = train_bc(demos, replace(training_steps(config.bc, size,
                                                           config.steps_per_label),
                                            seed=config.seed + iteration), progress=False)
        score = evaluate(env, bc_policy.act, config.evaluation_episodes,
                         config.horizon, seed=evaluation_seed, reset=bc_policy.reset)
        dagger_score = result.validation[iteration - 1]
        row = {"iteration": iteration,
               "labels_bc": int(sum(len(d) for d in demos)),
               "labels_dagger": int(sum(result.labels_per_iteration[:iteration])),
               "bc_return": score["return_mean"], "bc_return_ci95": score["return_ci95"],
               "dagger_return": dagger_score["return_mean"],
               "dagger_return_ci95": dagger_score["return_ci95"]}
        rows.append(row)
        run_dir.log("comparison", iteration, **{k: v for k, v in row.items()
                                                if k != "iteration"})
    run_dir.close()

    summary: dict[str, Any] = {
        "experiment": "dagger-carracing", "env": "CarRacing-v3", "horizon": config.horizon,
        "expert_return": expert_score["return_mean"],
        "expert_return_ci95": expert_score["return_ci95"],
        "random_return": random_score["return_mean"], "rows": rows,
        "dagger_best_iteration": result.best_index + 1,
        "dagger_best_return": result.validation[result.best_index]["return_mean"],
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
        xlabel="expert labels (frames)", ylabel=f"return over {config.horizon} steps",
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
            path, _ = record_episode(video_env, actor, config.horizon, evaluation_seed,
                                     run_dir.file(f"videos/{name}.mp4"), fps=50)
            summary["videos"].append(str(path.relative_to(run_dir.path)))
        video_env.close()
    env.close()
    run_dir.write_summary(summary)
    lines = ["# dagger-carracing", "",
             f"Expert return {expert_score['return_mean']:.1f} "
             f"(+/- {expert_score['return_ci95']:.1f}), random {random_score['return_mean']:.1f},"
             f" over {config.horizon} steps on {config.evaluation_episodes} held-out tracks.", "",
             "| round | labels | BC return | DAgger return |", "|---|---|---|---|"]
    lines += [f"| {r['iteration']} | {r['labels_dagger']} | {r['bc_return']:.1f} +/- "
              f"{r['bc_return_ci95']:.1f} | {r['dagger_return']:.1f} +/- "
              f"{r['dagger_return_ci95']:.1f} |" for r in rows]
    lines += ["", f"![return]({summary['plots'][0]})", ""]
    lines += [f"- [{Path(v).stem}]({v})" for v in summary["videos"]]
    run_dir.write_markdown("\n".join(lines) + "\n")
    print(f"dagger-carracing: expert {expert_score['return_mean']:.1f}, random "
          f"{random_score['return_mean']:.1f} (T={config.horizon})")
    for r in rows:
        print(f"  labels {r['labels_dagger']:>6}  BC {r['bc_return']:8.1f}  DAgger "
              f"{r['dagger_return']:8.1f}")
    print(f"  run directory: {run_dir.path}")
    return run_dir.path
