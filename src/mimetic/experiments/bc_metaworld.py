"""Experiment ``bc-metaworld``: behaviour cloning from Meta-World's scripted experts, from the
true state and from cameras.

For each task, ``demonstrations`` episodes of the scripted policy are recorded once with every
observation (two camera images, proprioception and the 39-D state; see
:class:`mimetic.envs.metaworld.MetaWorldEnv`) and stored in the robomimic HDF5 layout
(``artifacts/demos_<task>.hdf5``). Two learners are cloned from the same episodes:

* ``state``: an MLP on the 39-D state;
* ``pixels``: ``s = (third-person view, wrist view, proprio)``, one small
  spatial-softmax CNN per camera fused with the proprioception.

Each learner's success rate (Meta-World's ``info["success"]`` at any step) is measured on the
same held-out placements, beside the expert's, every learner's episodes in one lockstep batch
(:func:`mimetic.evaluation.episodes.evaluate_policy`). Writes ``summary.json``,
``plots/success.png`` and mp4 videos of one held-out episode per learner. Needs the
``metaworld`` extra (and ``MUJOCO_GL=egl`` on a headless machine, set automatically).

Each task is one cell of the study (``--resume RUN_DIR`` recomputes only the missing ones);
with ``--workers`` the tasks run in parallel, in spawned processes (MuJoCo renders the
cameras, and a forked child can hang on the parent's EGL context).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.collection.rollouts import rollout
from mimetic.core.extras import require
from mimetic.core.seeding import env_seeds, stream
from mimetic.data.store import DemonstrationStore, StoreWindows
from mimetic.envs.metaworld import MetaWorldEnv, MetaWorldExpert
from mimetic.evaluation.episodes import Evaluation, evaluate_policy
from mimetic.evaluation.video import write_video
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.plots import save_figure
from mimetic.reporting.study import CellRunDirectory, RunField, RunOptions, Study
from mimetic.reporting.tables import escape, markdown_table, number
from mimetic.training.config import TrainerConfig

NAME = "bc-metaworld"
DEMOS, STATE_LEARNER, PIXEL_LEARNER, TEST = 0, 1, 2, 3
"""Children of a task's stream (``stream(seed, task_index)``)."""
EPISODE_BATCH = 16
"""Held-out episodes stepped together (each its own environment: 0.4 s to build with the
state, 0.9 s with cameras; the expert and the state learner share theirs)."""


@dataclass(frozen=True)
class BcMetaWorldStudyConfig:
    """BC success rates on Meta-World tasks, from state and from images."""

    tasks: tuple[str, ...] = ("reach-v3", "drawer-open-v3")
    """Meta-World v3 task names."""
    demonstrations: int = 20
    """Expert episodes per task."""
    horizon: int = 120
    """Steps per episode."""
    evaluation_episodes: int = 10
    """Held-out episodes per learner."""
    cameras: tuple[str, str] = ("corner", "gripperPOV")
    """Third-person and wrist cameras of the pixel learner."""
    image_size: int = 64
    """Side of the camera images."""
    state_learner: LearnerConfig = field(default_factory=lambda: LearnerConfig(
        BCConfig(head="deterministic", hidden=(256, 256), features=256),
        TrainerConfig(steps=3000, batch_size=256, checkpoint_every=0)))
    """The state learner and its training."""
    pixel_learner: LearnerConfig = field(default_factory=lambda: LearnerConfig(
        BCConfig(head="deterministic", hidden=(256,), features=256, keypoints=32,
                 conv_strides=(2, 2, 1)),
        TrainerConfig(steps=1000, batch_size=64, checkpoint_every=0)))
    """The pixel learner and its training (trained from the store, frames read on
    demand)."""
    videos: bool = True
    """Write mp4 videos of held-out episodes."""
    run: RunField = field(default_factory=RunOptions)
    """Seed (task k's demonstrations, learners and test placements are streams of its child
    k), workers (tasks in parallel, spawned processes), --quick (the first task, 5
    demonstrations, 3 held-out episodes, at most 200 training steps per learner), output,
    resume."""

    def __post_init__(self) -> None:
        if not self.tasks or len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks: expected distinct Meta-World tasks, got {self.tasks}")
        for name in ("demonstrations", "horizon", "evaluation_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")

    def effective(self) -> BcMetaWorldStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self

        def short(learner: LearnerConfig) -> LearnerConfig:
            return replace(learner, trainer=replace(learner.trainer,
                                                    steps=min(learner.trainer.steps, 200)))

        return replace(self, tasks=self.tasks[:1], demonstrations=min(self.demonstrations, 5),
                       evaluation_episodes=min(self.evaluation_episodes, 3),
                       state_learner=short(self.state_learner),
                       pixel_learner=short(self.pixel_learner))


class _StateKeyed:
    """The state learner on the state environment, whose observations are the bare
    ``(B, 39)`` states: the learner was trained on them under the key ``state``."""

    def __init__(self, policy: BCPolicy) -> None:
        self.policy = policy

    def reset(self, n: int = 1, generators: Any = None) -> None:
        self.policy.reset(n, generators)

    def act_batch(self, observations: Any, episodes: Any = None) -> np.ndarray:
        return self.policy.act_batch({"state": np.asarray(observations)}, episodes)


@dataclass(frozen=True)
class TaskOutcome:
    """One task's cell: its summary row, videos and training metric rows."""

    row: dict[str, Any]
    videos: list[str]
    metrics: list[tuple[str, int, dict[str, float]]]


def _envs(env_kwargs: dict[str, Any], observation: str, count: int,
          render_mode: str | None = None) -> list[MetaWorldEnv]:
    return [MetaWorldEnv(observation=observation, render_mode=render_mode, **env_kwargs)
            for _ in range(count)]


def run(config: BcMetaWorldStudyConfig) -> Path:
    """Run the study; returns the run directory."""
    config = config.effective()
    require("metaworld", *(["video"] if config.videos else []), what=NAME)
    study = Study.start(NAME, config)
    jobs = [(config, index, task, str(study.path)) for index, task in enumerate(config.tasks)]
    outcomes: list[TaskOutcome] = study.cells(_task_outcome, jobs, list(config.tasks), "tasks",
                                              executor=study.executor(start_method="spawn"))
    rows = [o.row for o in outcomes]
    videos = [v for o in outcomes for v in o.videos]
    for index, outcome in enumerate(outcomes):
        study.log_rows(outcome.metrics)
        study.run_dir.log("tasks", index, **{k: v for k, v in outcome.row.items()
                                             if isinstance(v, float)})
    plot = _success_plot(study.plot_path("success"), rows, config.evaluation_episodes)
    summary: dict[str, Any] = {"experiment": NAME, "rows": rows,
                               "plots": [study.relative(plot)], "videos": videos}
    table = [[r["task"], number(r["expert_success"]), number(r["state_success"]),
              number(r["pixels_success"])] for r in rows]
    header = ["task", "expert", "BC from state", "BC from pixels"]
    lines = [f"# {NAME}", "", escape(
        f"{config.demonstrations} scripted-expert demonstrations per task, success on "
        f"{config.evaluation_episodes} held-out placements (horizon {config.horizon})."), "",
        *markdown_table(header, table), "", f"![success]({summary['plots'][0]})", "",
        *[f"- [{escape(Path(v).stem)}]({v})" for v in videos]]
    console = [f"{NAME}: success rate (expert / BC from state / BC from pixels)",
               *[f"  {r['task']:<18} {r['expert_success']:.2f} / {r['state_success']:.2f} / "
                 f"{r['pixels_success']:.2f}" for r in rows],
               f"  run directory: {study.path}"]
    return study.finish(summary, lines, console)


def _task_outcome(job: tuple[BcMetaWorldStudyConfig, int, str, str]) -> TaskOutcome:
    """Demonstrations, both learners, their evaluation and videos for one task (a cell)."""
    config, task_index, task, run_path = job
    files = CellRunDirectory(run_path)
    cell = stream(config.run.seed, task_index)
    demo_seeds = env_seeds(stream(cell, DEMOS), config.demonstrations)
    test_seeds = env_seeds(stream(cell, TEST), config.evaluation_episodes, exclude=demo_seeds)
    pixel_keys = [*config.cameras, "proprio"]
    env_kwargs: dict[str, Any] = {"task": task, "cameras": config.cameras,
                                  "image_size": config.image_size,
                                  "max_episode_steps": config.horizon}
    (recorder,) = _envs(env_kwargs, "all", 1)
    expert = MetaWorldExpert(task)
    try:
        demos = [rollout(recorder, expert, config.horizon, seed).trajectory
                 for seed in tqdm(demo_seeds, desc=f"{task} demos",
                                  disable=not config.run.progress, leave=False)]
    finally:
        recorder.close()
    store_path = files.file(f"artifacts/demos_{task}.hdf5")
    store_path.unlink(missing_ok=True)  # a cell computed again rewrites its store
    store = DemonstrationStore.create(store_path, "mimetic/MetaWorld-v0",
                                      {**env_kwargs, "observation": "all"})
    store.append(demos)
    state_policy = train_bc([d.select(["state"]) for d in demos], config.state_learner,
                            seed=stream(cell, STATE_LEARNER), series=f"{task}_state",
                            run_dir=files, checkpoint_dir=f"checkpoints/{task}_state",
                            progress=config.run.progress)
    pixel_data = StoreWindows(store.path, BCPolicy.window, keys=pixel_keys)
    pixel_policy = train_bc(pixel_data, config.pixel_learner, seed=stream(cell, PIXEL_LEARNER),
                            series=f"{task}_pixels", run_dir=files,
                            checkpoint_dir=f"checkpoints/{task}_pixels",
                            progress=config.run.progress)
    pixel_data.close()

    def score(envs: list[MetaWorldEnv], policy: Any) -> Evaluation:
        return evaluate_policy(None, policy, test_seeds, horizon=config.horizon, envs=envs)

    state_envs = _envs(env_kwargs, "state", min(len(test_seeds), EPISODE_BATCH))
    pixel_envs = _envs(env_kwargs, "pixels", min(len(test_seeds), EPISODE_BATCH))
    try:
        scores = {"expert": score(state_envs, expert),
                  "state": score(state_envs, _StateKeyed(state_policy)),
                  "pixels": score(pixel_envs, pixel_policy)}
    finally:
        for env in state_envs + pixel_envs:
            env.close()
    row: dict[str, Any] = {"task": task, "demonstrations": config.demonstrations}
    row |= {f"{name}_success": float(np.mean(e.success)) for name, e in scores.items()}
    row |= {f"{name}_return": float(np.mean(e.returns)) for name, e in scores.items()}
    videos: list[str] = []
    if config.videos:  # the state learner reads the key ``state`` of the full observation
        video_envs = _envs(env_kwargs, "all", 1, "rgb_array")
        try:
            for name, actor in {"expert": expert, "state": state_policy,
                                "pixels": pixel_policy}.items():
                recorded = evaluate_policy(None, actor, test_seeds[:1], envs=video_envs,
                                           horizon=config.horizon, render=1)
                frames = recorded.episodes[0].frames
                assert frames is not None
                path = write_video(frames, files.file(f"videos/{task}_{name}.mp4"), fps=40)
                videos.append(path.relative_to(files.path).as_posix())
        finally:
            video_envs[0].close()
    return TaskOutcome(row, videos, files.rows)


def _success_plot(path: Path, rows: list[dict[str, Any]], episodes: int) -> Path:
    from matplotlib.figure import Figure

    figure = Figure(figsize=(1.8 + 1.6 * len(rows), 3.6), layout="constrained")
    axis = figure.subplots()
    positions = np.arange(len(rows))
    for offset, (key, label) in enumerate((("expert_success", "expert"),
                                           ("state_success", "BC from state"),
                                           ("pixels_success", "BC from pixels"))):
        axis.bar(positions + (offset - 1) * 0.27, [r[key] for r in rows], 0.27, label=label)
    axis.set_xticks(positions, [r["task"] for r in rows])
    axis.set_ylim(0, 1.05)
    axis.set_ylabel(f"success rate ({episodes} episodes)")
    axis.legend(fontsize=8)
    axis.grid(alpha=0.3, axis="y")
    save_figure(figure, path, dpi=110)
    return path
