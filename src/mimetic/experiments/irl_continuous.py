"""Experiment ``irl-continuous``: Guided Cost Learning, GAIL, AIRL and BC on continuous control.

Tasks (``--tasks``):

* ``cost-map`` (:mod:`mimetic.envs.cost_map`): a 2-D point mass crossing a hidden cost map,
  demonstrated by a trajectory optimiser on the true cost (fast; the paper-like task of
  Finn et al. 2016's 2-D navigation);
* ``reacher``: Reacher-v5 (extra ``mujoco``) with the IK + PD expert of
  :class:`mimetic.envs.experts.ReacherExpert`;
* ``double-pendulum``: InvertedDoublePendulum-v5 (extra ``mujoco``), unstable, episodes end
  when it falls (up to 1000 steps), with the LQR expert of
  :class:`mimetic.envs.double_pendulum_expert.DoublePendulumLQR`; success: still upright at
  the time limit.

Per task and training seed, on the same demonstrations (``--demonstrations`` episodes of the
expert): BC (MSE) on the training core; GCL, GAIL and AIRL (:mod:`mimetic.algorithms.
irl_continuous`, all with the same PPO step and environment budget). Then, for the three
reward-learning methods, a **fresh PPO policy re-optimised from scratch on the frozen
learned reward** -- the test of whether the reward, not only the policy, was learned -- and
the Pearson correlation of the learned reward with the true one on a fixed pool of expert,
noisy-expert and random transitions (and, on the cost map, over a grid of the map).

Scores: true return (and, on the cost map, success: ending within 0.1 of the goal) of the
deterministic policy on ``--episodes`` paired test episodes per training seed, disjoint from
the demonstration seeds, run in lockstep batches
(:func:`mimetic.evaluation.episodes.evaluate_policy`); 95% Student-t intervals over the
per-seed means (:mod:`mimetic.core.statistics`); paired differences against the expert and
between methods by paired t-tests over the seeds, Holm-adjusted over the pairs of each
task's table (no significance from fewer than 3 seeds). Every policy is also scored on
``--validation-episodes`` validation episodes, on seeds of their own (disjoint from the test
and demonstration seeds): ``summary.json``'s ``validation`` (task -> method -> mean return) is
what ``mimetic sweep irl-continuous`` chooses settings on, never the test seeds.

Each task x training seed (its demonstrations, every method, the re-optimisations) is one
cell of the study, run on the executor (``--workers``, spawned processes) and saved as it
finishes; ``--resume RUN_DIR`` skips the saved ones.

With ``--reference-python`` (a venv with imitation 1.0.1, see
``mimetic/peers/irl_reference.py``), imitation's GAIL and AIRL run on the same demonstrations,
environment budget and PPO settings, and are scored on the same test seeds, side by side
(cost map: the same task file; Reacher: imitation's gymnasium 0.29 has Reacher-v4 only).

Seeds: task ``i`` uses ``stream(seed, i)``; its test episodes ``stream(., 0)``, its
validation episodes ``stream(., 6)``; the reward pool ``stream(., 1)``; training seed ``r``
draws its demonstrations from ``stream(., 2, r)`` and method ``m``'s learner from
``stream(., 3, r, m)`` (re-optimisation ``stream(., 4, r, m)``; PPO on the true reward
``stream(., 5, r)``).
"""

from __future__ import annotations

import functools
import itertools
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic import peers
from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.collection.rollouts import Episode, rollout
from mimetic.core.configs import check_choices
from mimetic.core.extras import require
from mimetic.core.seeding import env_seed, env_seeds, numpy_generator, stream
from mimetic.core.statistics import compare, confidence_interval, seed_interval
from mimetic.envs.irl_tasks import (
    TASK_NAMES,
    AbsorbAfterTermination,
    ContinuousIrlTask,
    TaskName,
    continuous_irl_task,
)
from mimetic.evaluation.episodes import EachEpisode, evaluate_policy
from mimetic.evaluation.video import write_video
from mimetic.irl.adversarial import AdversarialConfig
from mimetic.irl.continuous import IrlLearnerConfig, learn_reward, reoptimise
from mimetic.irl.gcl import GCLConfig
from mimetic.irl.imitation_peer import imitation_reference
from mimetic.irl.metrics import transition_reward_correlation
from mimetic.irl.ppo import PPOConfig
from mimetic.irl.rewards import TrueReward
from mimetic.irl.transitions import Transitions, transitions_of
from mimetic.policies.bc import BCConfig
from mimetic.reporting.plots import interval_plot, reward_heatmaps
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table, number
from mimetic.training.config import OptimizerConfig, TrainerConfig

Task = TaskName
MethodName = Literal["bc", "gcl", "gail", "airl"]
TASKS: tuple[Task, ...] = TASK_NAMES
REWARD_METHODS = ("gcl", "gail", "airl")
LABELS = {"expert": "expert", "ppo-true": "PPO (true reward)", "bc": "BC", "gcl": "GCL",
          "gail": "GAIL", "airl": "AIRL",
          "imitation-gail": "imitation GAIL", "imitation-airl": "imitation AIRL"}
_TEST, _POOL, _DEMOS, _LEARN, _REOPT, _TRUE, _VALIDATION = range(7)


@dataclass(frozen=True)
class IrlContinuousStudyConfig:
    """GCL, GAIL, AIRL and BC at equal demonstrations on continuous-control tasks."""

    tasks: tuple[Task, ...] = TASKS
    """Tasks to run (see the module docstring)."""
    methods: tuple[MethodName, ...] = ("bc", "gcl", "gail", "airl")
    """Learners to compare."""
    demonstrations: int = 20
    """Expert episodes every learner gets (per training seed)."""
    training_seeds: int = 3
    """Independent demonstration sets and learner initialisations."""
    episodes: int = 50
    """Paired test episodes per training seed and method."""
    validation_episodes: int = 20
    """Paired validation episodes per training seed and method, on seeds disjoint from the
    test and demonstration seeds: what a sweep chooses settings on (the summary's
    validation section)."""
    steps: int | None = None
    """Environment steps of each IRL learner (default: the task's, see TASK_BUDGETS)."""
    reoptimise_steps: int | None = None
    """Environment steps of each re-optimisation (default: the task's)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The RL step of every IRL learner, of re-optimisation and of the trained expert."""
    adversarial: AdversarialConfig = field(default_factory=AdversarialConfig)
    """GAIL's and AIRL's discriminators."""
    gcl: GCLConfig = field(default_factory=GCLConfig)
    """GCL's cost and importance sampling."""
    gcl_action_cost: Literal["control-cost-tasks", "all-tasks"] = "control-cost-tasks"
    """Where GCL's w_u |u|^2 term (gcl.action_weight) is added: on the tasks whose true
    reward charges for the action (Reacher), or on every task."""
    bc_steps: int = 3000
    """Gradient steps of BC."""
    absorbing: bool = True
    """On tasks whose episodes end early (double-pendulum), train every learner, every
    re-optimisation and PPO on the true reward on episodes that go on in an absorbing state
    after the fall, to the horizon (mimetic.envs.irl_tasks.AbsorbAfterTermination; Kostrikov
    et al. 2019), so that the learned reward, not its sign, decides whether falling
    pays (--no-absorbing: episodes end at the fall). Scoring is unchanged; imitation's runs
    (--reference-python) still end at the fall."""
    true_reward_reference: bool = True
    """Also train PPO on the true reward with the re-optimisation budget: what the RL step
    reaches when the reward is right (the ceiling of re-optimisation)."""
    reference_python: str | None = None
    """Python of a venv with imitation 1.0.1 (mimetic/peers/irl_reference.py): its GAIL and
    AIRL run beside ours; None: ours only."""
    videos: bool = True
    """Write one video per method and task (first training seed)."""
    run: RunField = field(default_factory=RunOptions)
    """Seed (task i uses its stream i), workers (training seeds in parallel, spawned,
    one torch thread each; results do not depend on it), --quick (1 training seed, 5
    demonstrations, 5 test and 5 validation episodes, a few thousand environment steps, 200
    BC steps, 4 PPO environments), output, resume."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.tasks or not self.methods:
            raise ValueError("tasks and methods: expected at least one of each")
        for name in ("demonstrations", "training_seeds", "episodes", "validation_episodes",
                     "bc_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        for name in ("steps", "reoptimise_steps"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1 or None, got {getattr(self, name)}")
        # os.path.exists, not Path.exists: a name the system refuses (too long) is False
        if self.reference_python is not None and not os.path.exists(self.reference_python):
            raise ValueError(f"reference_python: {self.reference_python} does not exist; "
                             "create the venv described in the docstring of "
                             "mimetic/peers/irl_reference.py (python -m mimetic.peers irl)")

    def effective(self) -> IrlContinuousStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        return replace(self, training_seeds=1, demonstrations=min(self.demonstrations, 5),
                       episodes=min(self.episodes, 5),
                       validation_episodes=min(self.validation_episodes, 5),
                       steps=self.steps or 3840,
                       reoptimise_steps=self.reoptimise_steps or 1920, bc_steps=200,
                       ppo=replace(self.ppo, n_envs=4))


@dataclass(frozen=True)
class TaskBudget:
    """A task's horizon and default environment budgets."""

    horizon: int
    steps: int
    reoptimise_steps: int


TASK_BUDGETS: dict[str, TaskBudget] = {
    "cost-map": TaskBudget(horizon=60, steps=150_000, reoptimise_steps=100_000),
    "reacher": TaskBudget(horizon=50, steps=600_000, reoptimise_steps=600_000),
    "double-pendulum": TaskBudget(horizon=1000, steps=300_000, reoptimise_steps=300_000),
}


def _learner(config: IrlContinuousStudyConfig, kit: ContinuousIrlTask, method: str,
             steps: int, seed: int) -> IrlLearnerConfig:
    """The learner of ``method`` on ``kit``: GCL's action cost only where it applies."""
    gcl = config.gcl
    if config.gcl_action_cost == "control-cost-tasks" and not kit.control_cost:
        gcl = replace(gcl, action_weight=0.0)
    return IrlLearnerConfig(method=method, steps=steps, ppo=config.ppo,  # type: ignore[arg-type]
                            adversarial=config.adversarial, gcl=gcl, seed=seed)


# ------------------------------------------------------------------------------ the tasks
def _kit(task: str) -> ContinuousIrlTask:
    return continuous_irl_task(task, TASK_BUDGETS[task].horizon)


def _training_make(config: IrlContinuousStudyConfig, kit: ContinuousIrlTask
                   ) -> Callable[..., Any]:
    """The env factory learners train on (absorbing after termination when asked)."""
    if not (config.absorbing and kit.terminates):
        return kit.make
    return functools.partial(_absorbing_env, kit.make, kit.horizon)


def _absorbing_env(make: Callable[..., Any], horizon: int, **kwargs: Any) -> Any:
    return AbsorbAfterTermination(make(**kwargs), horizon)


def split_seeds(task_stream: Any, episodes: int, validation_episodes: int
                ) -> tuple[list[int], list[int]]:
    """A task's test seeds and its validation seeds (streams of their own; a collision
    raises)."""
    test = env_seeds(stream(task_stream, _TEST), episodes)
    return test, env_seeds(stream(task_stream, _VALIDATION), validation_episodes,
                           exclude=test)


# ------------------------------------------------------------------------------ rollouts
def _episodes(make: Callable[..., Any], act: Callable[[Any], Any], seeds: list[int],
              horizon: int, reset: Callable[[], None] | None = None) -> list[Episode]:
    """Episodes collected as data (demonstrations, the reward pool), one after another."""
    env = make()
    out = []
    for seed in seeds:
        if reset is not None:
            reset()
        out.append(rollout(env, act, horizon, seed))
    env.close()
    return out


def _scores(kit: ContinuousIrlTask, policy: Any, seeds: list[int]
            ) -> tuple[np.ndarray, np.ndarray]:
    """True returns and successes of ``policy`` on the test episodes ``seeds`` (lockstep)."""
    evaluation = evaluate_policy(kit.make, policy, seeds, horizon=kit.horizon)
    return evaluation.returns, evaluation.success.astype(float)


def _expert_actor(expert: Any) -> Callable[[Any], Any]:
    return lambda observation: expert.label(observation)


def _fresh_expert(kit: ContinuousIrlTask, env: Any, seed: int) -> Callable[[Any], Any]:
    """One episode's expert (for :class:`EachEpisode`): built and reset for it."""
    del env, seed
    expert = kit.expert()
    expert.reset()
    return _expert_actor(expert)


def _expert_policy(kit: ContinuousIrlTask) -> EachEpisode:
    return EachEpisode(functools.partial(_fresh_expert, kit))


def _noisy(act: Callable[[Any], Any], generator: np.random.Generator, scale: float
           ) -> Callable[[Any], Any]:
    def noisy(observation: Any) -> Any:
        action = np.asarray(act(observation), np.float64)
        return np.clip(action + scale * generator.standard_normal(action.shape), -1, 1)
    return noisy


def _reward_pool(kit: ContinuousIrlTask, sequence: Any, count: int
                 ) -> tuple[Transitions, np.ndarray]:
    """Transitions of the expert, a noisy expert and a uniformly random policy, with their
    true rewards: where learned rewards are correlated with the truth."""
    generator = numpy_generator(stream(sequence, 0))
    seeds = env_seeds(stream(sequence, 1), 3 * count)
    expert = kit.expert()
    env = kit.make()
    low, high = env.action_space.low, env.action_space.high
    env.close()
    episodes = _episodes(kit.make, _expert_actor(expert), seeds[:count], kit.horizon,
                         expert.reset)
    noisy = (kit.noisy_expert or kit.expert)()
    episodes += _episodes(kit.make, _noisy(_expert_actor(noisy), generator, 0.5),
                          seeds[count:2 * count], kit.horizon, noisy.reset)
    episodes += _episodes(kit.make, lambda _: generator.uniform(low, high),
                          seeds[2 * count:], kit.horizon)
    trajectories = [e.trajectory for e in episodes]
    rewards = np.concatenate([np.asarray(t.rewards) for t in trajectories])
    return transitions_of(trajectories), rewards


def _map_rewards(reward: Callable[..., np.ndarray], positions: np.ndarray) -> np.ndarray:
    """A learned reward over map positions, averaged over nine actions (GAIL's depends on
    the action; the others' on the position reached)."""
    directions = np.array([[x, y] for x in (-1, 0, 1) for y in (-1, 0, 1)], np.float32)
    values = [reward(positions, np.repeat(d[None], len(positions), 0), positions,
                     np.zeros(len(positions), bool)) for d in directions]
    return np.mean(values, axis=0)


# ------------------------------------------------------------------------------ the study
def _bc_learner(steps: int) -> LearnerConfig:
    return LearnerConfig(BCConfig(head="deterministic", hidden=(256, 256), features=256),
                         TrainerConfig(steps=steps, batch_size=256, checkpoint_every=0,
                                       optim=OptimizerConfig(learning_rate=1e-3)))


@dataclass(frozen=True)
class _SeedJob:
    """One training seed of one task (picklable: workers rebuild the task)."""

    config: IrlContinuousStudyConfig
    task: str
    index: int
    test_seeds: list[int]
    validation_seeds: list[int]
    pool: tuple[Transitions, np.ndarray]
    grid: np.ndarray | None
    folder: Path


def _seed_job(job: _SeedJob) -> dict[str, Any]:
    """One cell: every method of one training seed of one task."""
    config = job.config
    if config.run.workers > 1:
        config = replace(config, run=replace(config.run, progress=False))
    task_stream = stream(config.run.seed, TASKS.index(job.task))
    return _seed_run(config, _kit(job.task), TASK_BUDGETS[job.task], task_stream, job.index,
                     job.test_seeds, job.validation_seeds, job.pool, job.grid, job.folder)


def _seed_run(config: IrlContinuousStudyConfig, kit: ContinuousIrlTask, budget: TaskBudget,
              task_stream: Any, index: int, test_seeds: list[int], validation_seeds: list[int],
              pool: tuple[Transitions, np.ndarray], grid: np.ndarray | None,
              folder: Path) -> dict[str, Any]:
    demo_seeds = env_seeds(stream(task_stream, _DEMOS, index), config.demonstrations,
                           exclude=[*test_seeds, *validation_seeds])
    expert = kit.expert()
    demo_episodes = _episodes(kit.make, _expert_actor(expert), demo_seeds, kit.horizon,
                              expert.reset)
    demos = [e.trajectory for e in demo_episodes]
    demo_transitions = transitions_of(demos)
    out: dict[str, Any] = {"demo_return": float(np.mean([e.episode_return
                                                         for e in demo_episodes])),
                           "methods": {}}
    train_make = _training_make(config, kit)
    steps = config.steps or budget.steps
    reopt_steps = config.reoptimise_steps or budget.reoptimise_steps
    if config.true_reward_reference:
        started = time.perf_counter()
        reference = learn_reward(
            train_make, demo_transitions,
            _learner(config, kit, "gail", reopt_steps,
                     env_seed(stream(task_stream, _TRUE, index))),
            reward_model=TrueReward(), progress=config.run.progress,
            description=f"{kit.name} PPO (true reward) seed {index}")
        returns, successes = _scores(kit, reference, test_seeds)
        out["methods"]["ppo-true"] = {"returns": returns, "successes": successes,
                                      "validation_returns": _scores(kit, reference,
                                                                    validation_seeds)[0],
                                      "seconds": time.perf_counter() - started,
                                      "env_steps": reference.env_steps,
                                      "curve": reference.curve}
    for position, method in enumerate(config.methods):
        entry: dict[str, Any] = {}
        if method == "bc":
            started = time.perf_counter()
            policy = train_bc(demos, _bc_learner(config.bc_steps),
                              seed=stream(task_stream, _LEARN, index, position), progress=False)
            entry["seconds"] = time.perf_counter() - started
            entry["returns"], entry["successes"] = _scores(kit, policy, test_seeds)
            entry["validation_returns"] = _scores(kit, policy, validation_seeds)[0]
        else:
            learner = _learner(config, kit, method, steps,
                               env_seed(stream(task_stream, _LEARN, index, position)))
            learned = learn_reward(train_make, demo_transitions, learner,
                                   progress=config.run.progress,
                                   description=f"{kit.name} {method} seed {index}")
            entry.update(seconds=learned.seconds, cpu_seconds=learned.cpu_seconds,
                         env_steps=learned.env_steps, curve=learned.curve,
                         rounds=[vars(r) for r in learned.rounds])
            entry["returns"], entry["successes"] = _scores(kit, learned, test_seeds)
            entry["validation_returns"] = _scores(kit, learned, validation_seeds)[0]
            entry["correlation"] = transition_reward_correlation(pool[1], learned.reward, pool[0])
            again = reoptimise(train_make, learned.reward, demo_transitions,
                               replace(learner, steps=reopt_steps,
                                       seed=env_seed(stream(task_stream, _REOPT, index,
                                                            position))),
                               progress=config.run.progress)
            entry["reoptimised_returns"], entry["reoptimised_successes"] = _scores(
                kit, again, test_seeds)
            entry["reoptimised_validation_returns"] = _scores(kit, again, validation_seeds)[0]
            entry["reoptimised_curve"] = again.curve
            if grid is not None:
                entry["map"] = _map_rewards(learned.reward, grid)
            if config.videos and index == 0:
                _video(kit, learned, test_seeds[0], folder, f"{kit.name}-{method}")
        if config.videos and index == 0 and method == "bc":
            _video(kit, policy, test_seeds[0], folder, f"{kit.name}-bc")
        out["methods"][method] = entry
    if config.reference_python is not None and kit.peer_env is not None:
        for algorithm in ("gail", "airl"):
            learner = _learner(config, kit, algorithm, steps, 0)
            peer = imitation_reference(config.reference_python, algorithm, kit,
                                       demo_transitions, learner,
                                       env_seed(stream(task_stream, _LEARN, index, 10)),
                                       test_seeds, folder / "peer")
            out["methods"][f"imitation-{algorithm}"] = {
                "returns": np.asarray(peer["returns"], float),
                "successes": np.asarray(peer.get("successes", [np.nan] * len(test_seeds)),
                                        float),
                "seconds": peer["wall_seconds"], "cpu_seconds": peer["cpu_seconds"],
                "env_steps": peer["env_steps"], "curve": peer.get("curve", []),
                "versions": peer.get("versions", {})}
    return out


def _video(kit: ContinuousIrlTask, policy: Any, seed: int, folder: Path, name: str) -> None:
    """``videos/<name>.mp4``: test episode ``seed`` of ``policy``, rendered by the
    evaluation (skipped where nothing can render here: videos are optional)."""
    try:
        env = kit.make(render_mode="rgb_array")
    except Exception:  # no renderer here
        return
    try:
        episode = evaluate_policy(None, policy, [seed], horizon=kit.horizon, envs=[env],
                                  render=1).episodes[0]
    finally:
        env.close()
    assert episode.frames is not None
    write_video(episode.frames, folder / "videos" / f"{name}.mp4")


def run(config: IrlContinuousStudyConfig) -> Path:
    """Run the study; returns the run directory (summary.json, summary.md, plots, videos)."""
    config = config.effective()
    require(*(["mujoco"] if set(config.tasks) & {"reacher", "double-pendulum"} else []),
            *(["video"] if config.videos else []), what=f"irl-continuous --tasks "
            f"{' '.join(config.tasks)}")
    if config.reference_python is not None:  # before any cell trains
        peers.require(config.reference_python, "irl")
    study = Study.start("irl-continuous", config)
    executor = study.executor(start_method="spawn")
    summary: dict[str, Any] = {"tasks": {}, "validation": {}, "machine_load": _load()}
    plots: list[Path] = []
    started = time.perf_counter()
    for task in config.tasks:
        task_stream = study.stream(TASKS.index(task))
        kit = _kit(task)
        test_seeds, validation_seeds = split_seeds(task_stream, config.episodes,
                                                   config.validation_episodes)
        expert_returns, expert_successes = _scores(kit, _expert_policy(kit), test_seeds)
        pool = _reward_pool(kit, stream(task_stream, _POOL), 10)
        grid = truth = None
        if kit.cost_map is not None:
            from mimetic.envs.cost_map import cost_grid

            grid, cost = cost_grid(kit.cost_map, 48)
            truth = -cost
        jobs = [_SeedJob(config, task, index, test_seeds, validation_seeds, pool, grid,
                         study.path)
                for index in range(config.training_seeds)]
        seeds = study.cells(_seed_job, jobs,
                            [f"{task}/seed-{index}" for index in range(config.training_seeds)],
                            f"{task}: training seeds", executor=executor)
        study.log_rows(round_rows(task, seeds))
        summary["tasks"][task] = _task_summary(seeds, expert_returns, expert_successes, truth)
        summary["tasks"][task]["absorbing"] = config.absorbing and kit.terminates
        summary["validation"][task] = validation_summary(seeds)
        plots += _plots(study, task, seeds, summary["tasks"][task], grid, truth)
        if config.videos:
            _video(kit, _expert_policy(kit), test_seeds[0], study.path, f"{task}-expert")
    summary["seconds"] = time.perf_counter() - started
    summary["machine_load_after"] = _load()
    summary["plots"] = [study.relative(path) for path in plots]
    return study.finish(summary, _markdown(summary))


def round_rows(task: str, seeds: list[dict[str, Any]]) -> list[tuple[str, int, dict[str,
                                                                             float]]]:
    """metrics.csv rows of every learner's rounds: ``<task>/<method>/seed-<i>/rounds`` at
    each round's env steps, its reward loss, discriminator accuracy and (GCL) effective
    sample size of the background batch, as a share of it."""
    rows = []
    for index, seed in enumerate(seeds):
        for method, entry in seed["methods"].items():
            for log in entry.get("rounds", []):
                values = {k: float(v) for k, v in log.items()
                          if k != "env_steps" and np.isfinite(v)}
                rows.append((f"{task}/{method}/seed-{index}/rounds", int(log["env_steps"]),
                             values))
    return rows


def validation_summary(seeds: list[dict[str, Any]]) -> dict[str, float]:
    """Method -> mean return on the validation episodes over the training seeds (and
    ``<method>-reoptimised`` for a re-optimised reward): a sweep's score, never the test
    seeds'. imitation's runs are scored on the test seeds only and are left out."""
    out: dict[str, float] = {}
    for method, entry in seeds[0]["methods"].items():
        for key, name in (("validation_returns", method),
                          ("reoptimised_validation_returns", f"{method}-reoptimised")):
            if key in entry:
                out[name] = float(np.mean([np.mean(s["methods"][method][key])
                                           for s in seeds]))
    return out


def _load() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def _success_interval(successes: np.ndarray) -> dict[str, float]:
    """The seed interval of the success rate; ``{"mean": nan}`` where none was reported
    (imitation's runs do not report success)."""
    if np.isnan(successes).all():
        return {"mean": float("nan")}
    return seed_interval(successes).to_json()


def _task_summary(seeds: list[dict[str, Any]], expert_returns: np.ndarray,
                  expert_successes: np.ndarray, truth: np.ndarray | None) -> dict[str, Any]:
    """Per method: seed intervals of the scores; the paired comparisons of the task's table
    (each re-optimised reward against the expert and PPO on the true reward, and the method
    pairs), Holm-adjusted together."""
    methods = list(seeds[0]["methods"])
    out: dict[str, Any] = {
        "expert": {"return": confidence_interval(expert_returns),
                   "success": float(expert_successes.mean())},
        "demo_return": float(np.mean([s["demo_return"] for s in seeds])),
        "methods": {},
    }

    def scores(method: str, key: str = "returns") -> np.ndarray:
        return np.stack([s["methods"][method][key] for s in seeds])

    differences: dict[tuple[str, str], np.ndarray] = {}
    for method in methods:
        entries = [s["methods"][method] for s in seeds]
        returns = scores(method)
        row: dict[str, Any] = {
            "return": seed_interval(returns).to_json(),
            "success": _success_interval(scores(method, "successes")),
            "minus_expert": seed_interval(returns - expert_returns[None]).to_json(),
            **({"validation_return": seed_interval(scores(method, "validation_returns")
                                                   ).to_json()}
               if "validation_returns" in entries[0] else {}),
            "seconds": float(np.mean([e["seconds"] for e in entries])),
        }
        if "env_steps" in entries[0]:
            row["env_steps"] = int(np.mean([e["env_steps"] for e in entries]))
            row["steps_per_second"] = float(np.mean([e["env_steps"] / e["seconds"]
                                                     for e in entries]))
        if "reoptimised_returns" in entries[0]:
            again = scores(method, "reoptimised_returns")
            row["reoptimised_return"] = seed_interval(again).to_json()
            row["reoptimised_validation_return"] = seed_interval(
                scores(method, "reoptimised_validation_returns")).to_json()
            row["reoptimised_success"] = seed_interval(
                scores(method, "reoptimised_successes")).to_json()
            row["reoptimised_minus_expert"] = seed_interval(again - expert_returns[None]
                                                            ).to_json()
            correlations = [float(e["correlation"]) for e in entries]
            row["correlation"] = {**seed_interval(np.array(correlations)).to_json(),
                                  "per_seed": correlations}
            if truth is not None and "map" in entries[0]:
                maps = [float(np.corrcoef(e["map"], truth)[0, 1]) for e in entries]
                row["map_correlation"] = {**seed_interval(np.array(maps)).to_json(),
                                          "per_seed": maps}
            label = f"{LABELS[method]} re-optimised"
            differences[(label, "the expert")] = again - expert_returns[None]
            if "ppo-true" in methods:
                differences[(label, "PPO on the true reward")] = again - scores("ppo-true")
        out["methods"][method] = row
    for a, b in [("gcl", "gail"), ("gcl", "airl"), ("airl", "gail"), ("gail", "bc"),
                 ("airl", "bc"), ("gcl", "bc"), ("gail", "imitation-gail"),
                 ("airl", "imitation-airl")]:
        if a in methods and b in methods:
            differences[(LABELS[a], LABELS[b])] = scores(a) - scores(b)
    comparisons = compare(differences, what="true return")
    for comparison in comparisons:
        if comparison.b == "PPO on the true reward":
            method = next(m for m in methods if f"{LABELS[m]} re-optimised" == comparison.a)
            out["methods"][method]["reoptimised_minus_true_reward_ppo"] = (
                comparison.interval.to_json())
    out["comparisons"] = [c.to_json() for c in comparisons]
    out["sentences"] = [c.sentence() for c in comparisons]
    return out


def _binned_curve(curves: list[list[tuple[int, float]]], bins: int = 15
                  ) -> tuple[list[float], list[float], list[float], list[float]]:
    longest = max((c[-1][0] for c in curves if c), default=1)
    edges = np.linspace(0, longest, bins + 1)
    xs, means, lows, highs = [], [], [], []
    for left, right in itertools.pairwise(edges):
        per_seed = [np.mean([r for s, r in c if left < s <= right]) for c in curves
                    if any(left < s <= right for s, _ in c)]
        if not per_seed:
            continue
        found = seed_interval(np.array(per_seed))
        xs.append(float(right))
        means.append(found.mean)
        lows.append(found.low)
        highs.append(found.high)
    return xs, means, lows, highs


def _plots(study: Study, task: str, seeds: list[dict[str, Any]],
           summary: dict[str, Any], grid: np.ndarray | None, truth: np.ndarray | None
           ) -> list[Path]:
    """The task's figures under ``plots/``: learning curves, re-optimisation curves and, on
    the cost map, the learned rewards over the map."""
    paths: list[Path] = []
    curves = {LABELS[m]: _binned_curve([s["methods"][m]["curve"] for s in seeds])
              for m in seeds[0]["methods"] if seeds[0]["methods"][m].get("curve")}
    expert = summary["expert"]["return"][0]
    if curves:
        paths.append(interval_plot(
            study.plot_path(f"{task}-return-vs-steps"), curves, xlabel="environment steps",
            ylabel="true return (training episodes)", title=f"{task}: learning curves",
            note=f"expert {expert:.1f}; bands: 95% intervals over training seeds"))
    again = {f"{LABELS[m]} re-optimised": _binned_curve(
        [s["methods"][m]["reoptimised_curve"] for s in seeds])
        for m in seeds[0]["methods"] if seeds[0]["methods"][m].get("reoptimised_curve")}
    if again:
        paths.append(interval_plot(
            study.plot_path(f"{task}-reoptimised-vs-steps"), again, xlabel="environment steps",
            ylabel="true return (training episodes)",
            title=f"{task}: fresh PPO on each learned reward", note=f"expert {expert:.1f}"))
    if grid is not None and truth is not None:
        side = round(float(np.sqrt(len(grid))))
        maps = {"true reward -c(p)": truth}
        for method in REWARD_METHODS:
            if method in seeds[0]["methods"] and "map" in seeds[0]["methods"][method]:
                maps[f"{LABELS[method]} (seed 0)"] = seeds[0]["methods"][method]["map"]
        flipped = {k: np.asarray(v).reshape(side, side)[::-1].ravel() for k, v in maps.items()}
        paths.append(reward_heatmaps(
            study.plot_path(f"{task}-learned-vs-true-reward"), (side, side), flipped,
            title="learned vs true reward over the map (y up)"))
    return paths


def _markdown(summary: dict[str, Any]) -> list[str]:
    lines = [f"# irl-continuous (load {summary.get('machine_load')})", "", escape(
        "Intervals: 95% Student t over the per-seed means (training seeds); differences by "
        "paired t-tests over the seeds, Holm-adjusted over each task's comparisons (no "
        "significance from fewer than 3 seeds)."), ""]
    for task, result in summary["tasks"].items():
        mean, half = result["expert"]["return"]
        rows = []
        for method, row in result["methods"].items():
            again = "reoptimised_return" in row
            rows.append([
                LABELS[method], interval(row["return"], 1), number(row["success"]["mean"]),
                interval(row["minus_expert"], 1),
                interval(row["validation_return"], 1) if "validation_return" in row else "-",
                interval(row["reoptimised_return"], 1) if again else "-",
                interval(row["reoptimised_minus_expert"], 1) if again else "-",
                interval(row["correlation"]) if "correlation" in row else "-",
                interval(row["map_correlation"]) if "map_correlation" in row else "-",
                row.get("env_steps", "-"),
                f"{row['steps_per_second']:.0f}" if "steps_per_second" in row else "-"])
        lines += [f"## {escape(task)}", "", escape(
            f"Expert on the test episodes: {mean:.1f} +- {half:.1f} (success "
            f"{result['expert']['success']:.2f}); demonstrations' mean return "
            f"{result['demo_return']:.1f}." + (
                " Learners trained on episodes that go on in an absorbing state after the "
                "fall." if result.get("absorbing") else "")), "",
            *markdown_table(["method", "true return", "success", "minus expert",
                             "validation return", "re-optimised return",
                             "re-optimised minus expert", "reward corr.", "map corr.",
                             "env steps", "steps/s"], rows),
            "", *[f"- {escape(s)}" for s in result["sentences"]], ""]
    lines += [f"![{Path(p).stem}]({p})" for p in summary.get("plots", [])]
    return lines
