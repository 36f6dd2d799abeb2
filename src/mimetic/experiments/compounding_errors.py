"""Experiment ``compounding-errors``: how imitation error grows with the horizon, BC vs DAgger.

The bounds of Ross & Bagnell 2010 and Ross, Gordon & Bagnell 2011: with per-step error
``epsilon`` under the expert's state distribution, behaviour cloning's cost can grow as
``T^2 epsilon``, DAgger's as ``u T epsilon``.

For each horizon ``T`` both learners get the same number of expert labels:

* BC: ``episodes`` expert demonstrations of ``T`` steps;
* DAgger: one expert round, then rounds of pure learner rollouts (``one-then-zero``) labelled
  by the expert, until the label budget is spent.

Cost = the learner's deviation from the expert *on its own rollouts*,
``sum_t ||pi_hat(s_t) - pi*(s_t)||^2`` per episode (the quantity the bounds are about),
plus the lost return ``J(pi*) - J(pi_hat)``. The growth exponent is the slope of
``log cost`` against ``log T``. Runs on Gymnasium's Reacher-v5 with the IK+PD expert (needs
the ``mujoco`` extra), or with ``env="carracing"`` from CarRacing-v3's pixels with the
privileged pure-pursuit expert (needs the ``box2d`` extra; learners use ``pixel_bc``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.dagger import DAggerConfig, dagger, training_steps
from mimetic.collection.rollouts import rollout
from mimetic.core.configs import check_choices
from mimetic.core.seeding import env_seeds, stream
from mimetic.core.statistics import confidence_interval
from mimetic.envs.carracing import CarRacingExpert, make_carracing
from mimetic.envs.experts import Expert, ReacherExpert
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.plots import line_plot
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import TrainerConfig


@dataclass(frozen=True)
class CompoundingErrorsConfig:
    """BC vs DAgger cost as a function of the horizon."""

    env: Literal["reacher", "carracing"] = "reacher"
    """Reacher-v5 from its 10-D state, or CarRacing-v3 from 96 x 96 pixels (slow: pass
    longer horizons, e.g. 100 200 400)."""
    horizons: tuple[int, ...] = (10, 20, 40, 80)
    """Horizons T to test."""
    episodes: int = 6
    """Expert episodes worth of labels per learner (labels = episodes * T)."""
    dagger_rounds: int = 3
    """DAgger rounds the label budget is split over (the first follows the expert)."""
    evaluation_episodes: int = 10
    """Learner rollouts per horizon for the cost."""
    learner: LearnerConfig = field(default_factory=lambda: LearnerConfig(
        BCConfig(head="deterministic", hidden=(64, 64), features=64),
        TrainerConfig(steps=600, batch_size=128, checkpoint_every=0)))
    """How every learner is trained on Reacher (an MLP on the 10-D state)."""
    pixel_learner: LearnerConfig = field(default_factory=lambda: LearnerConfig(
        BCConfig(head="deterministic", hidden=(128,), features=128, keypoints=16,
                 conv_strides=(2, 2, 1)),
        TrainerConfig(steps=600, batch_size=64, checkpoint_every=0)))
    """How every learner is trained on CarRacing (a small keypoint CNN)."""
    steps_per_label: float = 0.0
    """If > 0, every learner trains for ``max(steps, steps_per_label * its data size)``
    steps (a fixed number of passes; see :class:`mimetic.algorithms.dagger.DAggerConfig`)."""
    validation_episodes: int = 3
    """DAgger's validation rollouts per round (seeds distinct from the test ones)."""
    seed: int = 0
    """Root seed: horizon k's demonstrations, learners and test episodes are streams of
    its child k."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show progress bars."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.horizons or min(self.horizons) < 2:
            raise ValueError(f"horizons: expected horizons >= 2, got {self.horizons}")
        if self.dagger_rounds < 2 or self.episodes % self.dagger_rounds:
            raise ValueError(f"dagger_rounds: expected >= 2 and dividing episodes = "
                             f"{self.episodes} (equal label budgets), got {self.dagger_rounds}")


def _make_env(kind: str, horizon: int) -> Any:
    if kind == "carracing":
        return make_carracing(max_episode_steps=horizon)
    try:
        import gymnasium as gym

        return gym.make("Reacher-v5", max_episode_steps=horizon)
    except Exception as error:  # gymnasium raises DependencyNotInstalled and friends
        raise ModuleNotFoundError(f"compounding-errors runs Reacher-v5 and needs the "
                                  f"optional extra 'mujoco' (pip install 'mimetic[mujoco]'): "
                                  f"{error}") from error


def on_policy_cost(env: Any, policy: BCPolicy, expert: Expert, horizon: int,
                   seeds: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Per episode (one per seed): ``sum_t ||pi_hat(s_t) - pi*(s_t)||^2`` on the learner's
    rollout, and its return."""
    costs, returns = [], []
    for seed in seeds:
        policy.reset()
        result = rollout(env, policy.act, horizon, seed, expert=expert, beta=0.0)
        assert result.expert_actions is not None
        deviation = result.trajectory.actions - result.expert_actions
        costs.append(float(np.sum(deviation**2)))
        returns.append(result.episode_return)
    return np.array(costs), np.array(returns)


def growth_exponent(horizons: np.ndarray, costs: np.ndarray) -> float:
    """Least-squares slope of ``log cost`` on ``log T``."""
    return float(np.polyfit(np.log(horizons), np.log(np.maximum(costs, 1e-12)), 1)[0])


def run(config: CompoundingErrorsConfig) -> Path:
    """Run the study; returns the run directory."""
    run_dir = RunDirectory.create("compounding-errors", config.out_root)
    run_dir.write_config(config)
    expert: Expert = CarRacingExpert() if config.env == "carracing" else ReacherExpert()
    learner = config.pixel_learner if config.env == "carracing" else config.learner
    env_name = {"carracing": "CarRacing-v3", "reacher": "Reacher-v5"}[config.env]
    rows: list[dict[str, Any]] = []
    for index, horizon in enumerate(tqdm(config.horizons, desc="horizons",
                                         disable=not config.progress)):
        env = _make_env(config.env, horizon)
        cell = stream(config.seed, index)  # DEMOS 0, BC 1, DAGGER 2, TEST 3

        def expert_act(observation: Any) -> Any:
            return expert.label(observation, env)  # noqa: B023  (used within this horizon)

        demo_seeds = env_seeds(stream(cell, 0), config.episodes)
        demos = [rollout(env, expert_act, horizon, seed).trajectory for seed in demo_seeds]
        bc_policy = train_bc(demos, training_steps(learner, config.episodes * horizon,
                                                   config.steps_per_label),
                             seed=stream(cell, 1), progress=False)
        per_round = config.episodes // config.dagger_rounds
        dagger_result = dagger(env, expert, DAggerConfig(
            iterations=config.dagger_rounds, episodes_per_iteration=per_round,
            horizon=horizon, schedule="one-then-zero",
            validation_episodes=config.validation_episodes, learner=learner,
            steps_per_label=config.steps_per_label), seed=stream(cell, 2), progress=False)
        dagger_policy = dagger_result.policies[-1]
        test_seeds = env_seeds(stream(cell, 3), config.evaluation_episodes,
                               exclude=[*demo_seeds, *dagger_result.validation_seeds])
        expert_returns = np.array([rollout(env, expert_act, horizon, seed).episode_return
                                   for seed in test_seeds])
        row: dict[str, Any] = {"horizon": horizon, "expert_return": float(expert_returns.mean()),
                               "labels_bc": config.episodes * horizon,
                               "labels_dagger": int(sum(dagger_result.labels_per_iteration))}
        for name, policy in (("bc", bc_policy), ("dagger", dagger_policy)):
            costs, returns = on_policy_cost(env, policy, expert, horizon, test_seeds)
            mean, half = confidence_interval(costs)
            row[f"{name}_cost"] = mean
            row[f"{name}_cost_ci95"] = half
            row[f"{name}_lost_return"] = float(expert_returns.mean() - returns.mean())
        env.close()
        rows.append(row)
        run_dir.log("horizons", horizon, **{k: v for k, v in row.items() if k != "horizon"})
    run_dir.flush_metrics()

    horizons = np.array([r["horizon"] for r in rows], dtype=np.float64)
    summary: dict[str, Any] = {"experiment": "compounding-errors", "env": env_name,
                               "rows": rows}
    for name in ("bc", "dagger"):
        summary[f"{name}_exponent"] = growth_exponent(horizons,
                                                      np.array([r[f"{name}_cost"] for r in rows]))
    first_bc, first_dagger = rows[0]["bc_cost"], rows[0]["dagger_cost"]
    ratio = horizons / horizons[0]
    grid = horizons.tolist()
    plot = line_plot(run_dir.plot_path("cost_vs_horizon"), {
        "BC": (grid, [r["bc_cost"] for r in rows]),
        "DAgger": (grid, [r["dagger_cost"] for r in rows]),
        "T^2 epsilon bound shape (from BC at the first T)": (grid,
                                                             (first_bc * ratio**2).tolist()),
        "u T epsilon bound shape (from DAgger at the first T)": (grid,
                                                                 (first_dagger * ratio).tolist())},
        errors={"BC": [r["bc_cost_ci95"] for r in rows],
                "DAgger": [r["dagger_cost_ci95"] for r in rows]},
        xlabel="horizon T", ylabel="sum_t ||pi_hat(s_t) - pi*(s_t)||^2 on own rollouts",
        logx=True, logy=True,
        title=f"{env_name}: growth exponent BC {summary['bc_exponent']:.2f}, "
              f"DAgger {summary['dagger_exponent']:.2f}")
    summary["plots"] = [str(plot.relative_to(run_dir.path))]
    run_dir.write_summary(summary)
    lines = ["# compounding-errors", "", f"Environment: {env_name}.", "",
             f"Growth exponent of the on-policy cost in T: BC {summary['bc_exponent']:.2f}, "
             f"DAgger {summary['dagger_exponent']:.2f} (the worst-case bounds: 2 and 1).", "",
             "| T | labels | BC cost | DAgger cost | BC lost return | DAgger lost return |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['horizon']} | {r['labels_bc']} | {r['bc_cost']:.3f} | "
              f"{r['dagger_cost']:.3f} | {r['bc_lost_return']:.3f} | "
              f"{r['dagger_lost_return']:.3f} |" for r in rows]
    lines += ["", f"![cost]({summary['plots'][0]})"]
    run_dir.write_markdown("\n".join(lines) + "\n")
    print(f"compounding-errors: growth exponent BC {summary['bc_exponent']:.2f}, DAgger "
          f"{summary['dagger_exponent']:.2f}")
    for r in rows:
        print(f"  T={r['horizon']:>4}  BC cost {r['bc_cost']:.3f}  DAgger cost "
              f"{r['dagger_cost']:.3f}  (labels {r['labels_bc']} / {r['labels_dagger']})")
    return run_dir.path
