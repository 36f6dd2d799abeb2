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
the demonstration seeds; two-way bootstrap intervals over seeds and episodes; paired
differences against the expert and between methods with significance sentences.

With ``--reference-python`` (a venv with imitation 1.0.1, see
``benchmarks/irl_reference.py``), imitation's GAIL and AIRL run on the same demonstrations,
environment budget and PPO settings, and are scored on the same test seeds, side by side
(cost map: the same task file; Reacher: imitation's gymnasium 0.29 has Reacher-v4 only).

Seeds: task ``i`` uses ``stream(seed, i)``; its test episodes ``stream(., 0)``; the reward
pool ``stream(., 1)``; training seed ``r`` draws its demonstrations from ``stream(., 2, r)``
and method ``m``'s learner from ``stream(., 3, r, m)`` (re-optimisation ``stream(., 4, r,
m)``).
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
import torch

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.irl_continuous import (
    IrlLearnerConfig,
    PPOConfig,
    Transitions,
    TrueReward,
    imitation_reference,
    learn_reward,
    reoptimise,
    reward_correlation,
    transitions_of,
)
from mimetic.collection.rollouts import Episode, rollout
from mimetic.core.configs import check_choices
from mimetic.core.executor import map_jobs
from mimetic.core.extras import require
from mimetic.core.seeding import env_seed, env_seeds, numpy_generator, stream
from mimetic.core.statistics import (
    confidence_interval,
    crossed_bootstrap_summary,
    difference_sentence,
)
from mimetic.envs.irl_tasks import (
    TASK_NAMES,
    AbsorbAfterTermination,
    ContinuousIrlTask,
    TaskName,
    continuous_irl_task,
)
from mimetic.irl.adversarial import AdversarialConfig
from mimetic.irl.gcl import GCLConfig
from mimetic.policies.bc import BCConfig
from mimetic.reporting.plots import interval_plot, reward_heatmaps
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import OptimizerConfig, TrainerConfig

Task = TaskName
MethodName = Literal["bc", "gcl", "gail", "airl"]
TASKS: tuple[Task, ...] = TASK_NAMES
REWARD_METHODS = ("gcl", "gail", "airl")
LABELS = {"expert": "expert", "ppo-true": "PPO (true reward)", "bc": "BC", "gcl": "GCL",
          "gail": "GAIL", "airl": "AIRL",
          "imitation-gail": "imitation GAIL", "imitation-airl": "imitation AIRL"}
_TEST, _POOL, _DEMOS, _LEARN, _REOPT, _TRUE = range(6)


@dataclass(frozen=True)
class IrlContinuousConfig:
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
    bc_steps: int = 3000
    """Gradient steps of BC."""
    absorbing: bool = False
    """On tasks whose episodes end early (double-pendulum), train every learner, every
    re-optimisation and PPO on the true reward on episodes that go on in an absorbing state
    after the fall, to the horizon (mimetic.envs.irl_tasks.AbsorbAfterTermination; Kostrikov
    et al. 2019), so that the learned reward, not its sign, decides whether falling
    pays. Scoring is unchanged; imitation's runs (--reference-python) still end at the
    fall."""
    true_reward_reference: bool = True
    """Also train PPO on the true reward with the re-optimisation budget: what the RL step
    reaches when the reward is right (the ceiling of re-optimisation)."""
    workers: int = 1
    """Processes for the training seeds (results do not depend on it)."""
    reference_python: str | None = None
    """Python of a venv with imitation 1.0.1 (benchmarks/irl_reference.py): its GAIL and
    AIRL run beside ours; None: ours only."""
    videos: bool = True
    """Write one video per method and task (first training seed)."""
    quick: bool = False
    """A smoke run: 1 seed, 5 demonstrations, 5 episodes, a few thousand steps."""
    seed: int = 0
    """Root seed."""
    out_root: str | None = None
    """Folder that receives the run directory (default ./runs or $MIMETIC_RUNS)."""
    progress: bool = True
    """Show progress bars."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.tasks or not self.methods:
            raise ValueError("tasks and methods: expected at least one of each")
        for name in ("demonstrations", "training_seeds", "episodes", "bc_steps", "workers"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        for name in ("steps", "reoptimise_steps"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1 or None, got {getattr(self, name)}")
        if self.reference_python is not None and not Path(self.reference_python).exists():
            raise ValueError(f"reference_python: {self.reference_python} does not exist; "
                             "create the venv described in benchmarks/irl_reference.py")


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


def _quick(config: IrlContinuousConfig) -> IrlContinuousConfig:
    if not config.quick:
        return config
    return replace(config, training_seeds=1, demonstrations=min(config.demonstrations, 5),
                   episodes=min(config.episodes, 5), steps=config.steps or 3840,
                   reoptimise_steps=config.reoptimise_steps or 1920, bc_steps=200,
                   ppo=replace(config.ppo, n_envs=4))


def _learner(config: IrlContinuousConfig, method: str, steps: int, seed: int
             ) -> IrlLearnerConfig:
    return IrlLearnerConfig(method=method, steps=steps, ppo=config.ppo,  # type: ignore[arg-type]
                            adversarial=config.adversarial, gcl=config.gcl, seed=seed)


# ------------------------------------------------------------------------------ the tasks
def _kit(task: str) -> ContinuousIrlTask:
    return continuous_irl_task(task, TASK_BUDGETS[task].horizon)


def _training_make(config: IrlContinuousConfig, kit: ContinuousIrlTask
                   ) -> Callable[..., Any]:
    """The env factory learners train on (absorbing after termination when asked)."""
    if not (config.absorbing and kit.terminates):
        return kit.make
    return functools.partial(_absorbing_env, kit.make, kit.horizon)


def _absorbing_env(make: Callable[..., Any], horizon: int, **kwargs: Any) -> Any:
    return AbsorbAfterTermination(make(**kwargs), horizon)


# ------------------------------------------------------------------------------ rollouts
def _episodes(make: Callable[..., Any], act: Callable[[Any], Any], seeds: list[int],
              horizon: int, reset: Callable[[], None] | None = None) -> list[Episode]:
    env = make()
    out = []
    for seed in seeds:
        if reset is not None:
            reset()
        out.append(rollout(env, act, horizon, seed))
    env.close()
    return out


def _scores(episodes: list[Episode]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([e.episode_return for e in episodes]),
            np.array([e.success for e in episodes], float))


def _expert_actor(expert: Any) -> Callable[[Any], Any]:
    return lambda observation: expert.label(observation)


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


def _bc_actor(policy: Any) -> Callable[[Any], Any]:
    return lambda observation: policy.act(observation, True)


@dataclass(frozen=True)
class _SeedJob:
    """One training seed of one task (picklable: workers rebuild the task)."""

    config: IrlContinuousConfig
    task: str
    index: int
    test_seeds: list[int]
    pool: tuple[Transitions, np.ndarray]
    grid: np.ndarray | None
    folder: Path


def _seed_job(job: _SeedJob) -> dict[str, Any]:
    torch.set_num_threads(1)
    config = job.config
    if config.workers > 1:
        config = replace(config, progress=False)
    task_stream = stream(config.seed, TASKS.index(job.task))
    return _seed_run(config, _kit(job.task), TASK_BUDGETS[job.task], task_stream, job.index,
                     job.test_seeds, job.pool, job.grid, job.folder)


def _seed_run(config: IrlContinuousConfig, kit: ContinuousIrlTask, budget: TaskBudget,
              task_stream: Any, index: int, test_seeds: list[int],
              pool: tuple[Transitions, np.ndarray], grid: np.ndarray | None,
              folder: Path) -> dict[str, Any]:
    demo_seeds = env_seeds(stream(task_stream, _DEMOS, index), config.demonstrations,
                           exclude=test_seeds)
    expert = kit.expert()
    demo_episodes = _episodes(kit.make, _expert_actor(expert), demo_seeds, kit.horizon,
                              expert.reset)
    demos = [e.trajectory for e in demo_episodes]
    demo_transitions = transitions_of(demos)
    out: dict[str, Any] = {"demo_return": float(np.mean(_scores(demo_episodes)[0])),
                           "methods": {}}
    train_make = _training_make(config, kit)
    steps = config.steps or budget.steps
    reopt_steps = config.reoptimise_steps or budget.reoptimise_steps
    if config.true_reward_reference:
        started = time.perf_counter()
        reference = learn_reward(
            train_make, demo_transitions,
            _learner(config, "gail", reopt_steps, env_seed(stream(task_stream, _TRUE, index))),
            reward_model=TrueReward(), progress=config.progress,
            description=f"{kit.name} PPO (true reward) seed {index}")
        returns, successes = _scores(_episodes(kit.make, reference.act, test_seeds,
                                               kit.horizon))
        out["methods"]["ppo-true"] = {"returns": returns, "successes": successes,
                                      "seconds": time.perf_counter() - started,
                                      "env_steps": reference.env_steps,
                                      "curve": reference.curve}
    for number, method in enumerate(config.methods):
        entry: dict[str, Any] = {}
        if method == "bc":
            started = time.perf_counter()
            policy = train_bc(demos, _bc_learner(config.bc_steps),
                              seed=stream(task_stream, _LEARN, index, number), progress=False)
            entry["seconds"] = time.perf_counter() - started
            act = _bc_actor(policy)
            entry["returns"], entry["successes"] = _scores(
                _episodes(kit.make, act, test_seeds, kit.horizon, policy.reset))
        else:
            learner = _learner(config, method, steps,
                               env_seed(stream(task_stream, _LEARN, index, number)))
            learned = learn_reward(train_make, demo_transitions, learner,
                                   progress=config.progress,
                                   description=f"{kit.name} {method} seed {index}")
            entry.update(seconds=learned.seconds, cpu_seconds=learned.cpu_seconds,
                         env_steps=learned.env_steps, curve=learned.curve,
                         rounds=[vars(r) for r in learned.rounds])
            entry["returns"], entry["successes"] = _scores(
                _episodes(kit.make, learned.act, test_seeds, kit.horizon))
            entry["correlation"] = reward_correlation(learned.reward, *pool)
            again = reoptimise(train_make, learned.reward, demo_transitions,
                               replace(learner, steps=reopt_steps,
                                       seed=env_seed(stream(task_stream, _REOPT, index,
                                                            number))),
                               progress=config.progress)
            entry["reoptimised_returns"], entry["reoptimised_successes"] = _scores(
                _episodes(kit.make, again.act, test_seeds, kit.horizon))
            entry["reoptimised_curve"] = again.curve
            if grid is not None:
                entry["map"] = _map_rewards(learned.reward, grid)
            if config.videos and index == 0:
                _video(kit, learned.act, test_seeds[0], folder, f"{kit.name}-{method}")
        if config.videos and index == 0 and method == "bc":
            _video(kit, act, test_seeds[0], folder, f"{kit.name}-bc", policy.reset)
        out["methods"][method] = entry
    if config.reference_python is not None and kit.peer_env is not None:
        for algorithm in ("gail", "airl"):
            learner = _learner(config, algorithm, steps, 0)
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


def _video(kit: ContinuousIrlTask, act: Callable[[Any], Any], seed: int, folder: Path,
           name: str, reset: Callable[[], None] | None = None) -> None:
    from mimetic.evaluation.video import record_episode

    try:
        env = kit.make(render_mode="rgb_array")
    except Exception:  # no renderer here: videos are optional
        return
    if reset is not None:
        reset()
    try:
        record_episode(env, act, kit.horizon, seed, folder / "videos" / f"{name}.mp4")
    finally:
        env.close()


def run(config: IrlContinuousConfig) -> Path:
    """Run the study; returns the run directory (summary.json, summary.md, plots, videos)."""
    config = _quick(config)
    require(*(["mujoco"] if set(config.tasks) & {"reacher", "double-pendulum"} else []),
            *(["video"] if config.videos else []), what=f"irl-continuous --tasks "
            f"{' '.join(config.tasks)}")
    run_dir = RunDirectory.create("irl-continuous", config.out_root)
    run_dir.write_config(config)
    torch_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    summary: dict[str, Any] = {"tasks": {}, "machine_load": _load()}
    started = time.perf_counter()
    try:
        for task in config.tasks:
            task_stream = stream(config.seed, TASKS.index(task))
            kit = _kit(task)
            test_seeds = env_seeds(stream(task_stream, _TEST), config.episodes)
            expert = kit.expert()
            expert_returns, expert_successes = _scores(
                _episodes(kit.make, _expert_actor(expert), test_seeds, kit.horizon,
                          expert.reset))
            pool = _reward_pool(kit, stream(task_stream, _POOL), 10)
            grid = truth = None
            if kit.cost_map is not None:
                from mimetic.envs.cost_map import cost_grid

                grid, cost = cost_grid(kit.cost_map, 48)
                truth = -cost
            jobs = [_SeedJob(config, task, index, test_seeds, pool, grid, run_dir.path)
                    for index in range(config.training_seeds)]
            seeds = map_jobs(_seed_job, jobs, config.workers, f"{task}: training seeds",
                             config.progress, start_method="spawn")
            summary["tasks"][task] = _task_summary(config, task, seeds, expert_returns,
                                                   expert_successes, truth)
            summary["tasks"][task]["absorbing"] = config.absorbing and kit.terminates
            _plots(run_dir, task, seeds, summary["tasks"][task], grid, truth)
            if config.videos:
                _video(kit, _expert_actor(expert), test_seeds[0], run_dir.path,
                       f"{task}-expert", expert.reset)
    finally:
        torch.set_num_threads(torch_threads)
    summary["seconds"] = time.perf_counter() - started
    summary["machine_load_after"] = _load()
    run_dir.write_summary(summary)
    run_dir.write_markdown(_markdown(summary))
    print(_markdown(summary))
    run_dir.close()
    return run_dir.path


def _load() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def _task_summary(config: IrlContinuousConfig, task: str, seeds: list[dict[str, Any]],
                  expert_returns: np.ndarray, expert_successes: np.ndarray,
                  truth: np.ndarray | None) -> dict[str, Any]:
    generator = numpy_generator(stream(config.seed, 99))
    methods = list(seeds[0]["methods"])
    out: dict[str, Any] = {
        "expert": {"return": confidence_interval(expert_returns),
                   "success": float(expert_successes.mean())},
        "demo_return": float(np.mean([s["demo_return"] for s in seeds])),
        "methods": {}, "sentences": [],
    }
    for method in methods:
        entries = [s["methods"][method] for s in seeds]
        returns = np.stack([e["returns"] for e in entries])
        row: dict[str, Any] = {
            "return": crossed_bootstrap_summary(returns, generator),
            "success": crossed_bootstrap_summary(np.stack([e["successes"] for e in entries]),
                                                 generator),
            "minus_expert": crossed_bootstrap_summary(returns - expert_returns[None],
                                                      generator),
            "seconds": float(np.mean([e["seconds"] for e in entries])),
        }
        if "env_steps" in entries[0]:
            row["env_steps"] = int(np.mean([e["env_steps"] for e in entries]))
            row["steps_per_second"] = float(np.mean([e["env_steps"] / e["seconds"]
                                                     for e in entries]))
        if "reoptimised_returns" in entries[0]:
            again = np.stack([e["reoptimised_returns"] for e in entries])
            row["reoptimised_return"] = crossed_bootstrap_summary(again, generator)
            row["reoptimised_success"] = crossed_bootstrap_summary(
                np.stack([e["reoptimised_successes"] for e in entries]), generator)
            row["reoptimised_minus_expert"] = crossed_bootstrap_summary(
                again - expert_returns[None], generator)
            correlations = [e["correlation"] for e in entries]
            row["correlation"] = {"mean": float(np.mean(correlations)),
                                  "half_width": confidence_interval(np.array(correlations))[1],
                                  "per_seed": correlations}
            if truth is not None and "map" in entries[0]:
                maps = [float(np.corrcoef(e["map"], truth)[0, 1]) for e in entries]
                row["map_correlation"] = {"mean": float(np.mean(maps)),
                                          "half_width": confidence_interval(np.array(maps))[1]}
            diff = row["reoptimised_minus_expert"]
            out["sentences"].append(difference_sentence(
                f"{LABELS[method]} re-optimised", "the expert", diff["mean"], diff["low"],
                diff["high"], what="true return"))
            if "ppo-true" in methods:
                ceiling = np.stack([s["methods"]["ppo-true"]["returns"] for s in seeds])
                diff = crossed_bootstrap_summary(again - ceiling, generator)
                row["reoptimised_minus_true_reward_ppo"] = diff
                out["sentences"].append(difference_sentence(
                    f"{LABELS[method]} re-optimised", "PPO on the true reward", diff["mean"],
                    diff["low"], diff["high"], what="true return"))
        out["methods"][method] = row
    for a, b in [("gcl", "gail"), ("gcl", "airl"), ("airl", "gail"), ("gail", "bc"),
                 ("airl", "bc"), ("gcl", "bc"), ("gail", "imitation-gail"),
                 ("airl", "imitation-airl")]:
        if a in methods and b in methods:
            paired = (np.stack([s["methods"][a]["returns"] for s in seeds])
                      - np.stack([s["methods"][b]["returns"] for s in seeds]))
            diff = crossed_bootstrap_summary(paired, generator)
            out["sentences"].append(difference_sentence(LABELS[a], LABELS[b], diff["mean"],
                                                        diff["low"], diff["high"],
                                                        what="true return"))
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
        mean, half = confidence_interval(np.array(per_seed))
        xs.append(float(right))
        means.append(mean)
        lows.append(mean - half)
        highs.append(mean + half)
    return xs, means, lows, highs


def _plots(run_dir: RunDirectory, task: str, seeds: list[dict[str, Any]],
           summary: dict[str, Any], grid: np.ndarray | None, truth: np.ndarray | None) -> None:
    curves = {LABELS[m]: _binned_curve([s["methods"][m]["curve"] for s in seeds])
              for m in seeds[0]["methods"] if seeds[0]["methods"][m].get("curve")}
    expert = summary["expert"]["return"][0]
    if curves:
        interval_plot(run_dir.plot_path(f"{task}-return-vs-steps"), curves,
                      xlabel="environment steps", ylabel="true return (training episodes)",
                      title=f"{task}: learning curves", note=f"expert {expert:.1f}; bands: "
                      "95% intervals over training seeds")
    again = {f"{LABELS[m]} re-optimised": _binned_curve(
        [s["methods"][m]["reoptimised_curve"] for s in seeds])
        for m in seeds[0]["methods"] if seeds[0]["methods"][m].get("reoptimised_curve")}
    if again:
        interval_plot(run_dir.plot_path(f"{task}-reoptimised-vs-steps"), again,
                      xlabel="environment steps", ylabel="true return (training episodes)",
                      title=f"{task}: fresh PPO on each learned reward",
                      note=f"expert {expert:.1f}")
    if grid is not None and truth is not None:
        side = round(float(np.sqrt(len(grid))))
        maps = {"true reward -c(p)": truth}
        for method in REWARD_METHODS:
            if method in seeds[0]["methods"] and "map" in seeds[0]["methods"][method]:
                maps[f"{LABELS[method]} (seed 0)"] = seeds[0]["methods"][method]["map"]
        flipped = {k: np.asarray(v).reshape(side, side)[::-1].ravel() for k, v in maps.items()}
        reward_heatmaps(run_dir.plot_path(f"{task}-learned-vs-true-reward"), (side, side),
                        flipped, title="learned vs true reward over the map (y up)")


def _cell(value: dict[str, float], digits: int = 1) -> str:
    return f"{value['mean']:.{digits}f} [{value['low']:.{digits}f}, {value['high']:.{digits}f}]"


def _markdown(summary: dict[str, Any]) -> str:
    lines = [f"# irl-continuous (load {summary.get('machine_load')})", ""]
    for task, result in summary["tasks"].items():
        mean, half = result["expert"]["return"]
        lines += [f"## {task}", "",
                  f"Expert on the test episodes: {mean:.1f} +- {half:.1f} (success "
                  f"{result['expert']['success']:.2f}); demonstrations' mean return "
                  f"{result['demo_return']:.1f}." + (
                      " Learners trained on episodes that go on in an absorbing state after "
                      "the fall." if result.get("absorbing") else ""), "",
                  "| method | true return | success | minus expert | re-optimised return | "
                  "re-optimised minus expert | reward corr. | map corr. | env steps | steps/s |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for method, row in result["methods"].items():
            again = row.get("reoptimised_return")
            corr = row.get("correlation")
            maps = row.get("map_correlation")
            lines.append(
                f"| {LABELS[method]} | {_cell(row['return'])} | {row['success']['mean']:.2f} | "
                f"{_cell(row['minus_expert'])} | {_cell(again) if again else '-'} | "
                f"{_cell(row['reoptimised_minus_expert']) if again else '-'} | "
                f"{corr['mean']:.2f} +- {corr['half_width']:.2f} |" if corr else
                f"| {LABELS[method]} | {_cell(row['return'])} | {row['success']['mean']:.2f} | "
                f"{_cell(row['minus_expert'])} | - | - | - |")
            if corr:
                lines[-1] += (f" {maps['mean']:.2f} +- {maps['half_width']:.2f} |" if maps
                              else " - |")
            else:
                lines[-1] += " - |"
            lines[-1] += (f" {row['env_steps']} | {row['steps_per_second']:.0f} |"
                          if "env_steps" in row else " - | - |")
        lines += ["", *[f"- {s}" for s in result["sentences"]], ""]
    return "\n".join(lines)
