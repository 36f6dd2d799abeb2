"""Experiment ``compounding-errors``: BC vs DAgger cost against the horizon, in the bounds'
regime.

The bounds (Ross & Bagnell 2010, Theorem 2.1; Ross, Gordon & Bagnell 2011, Theorem 3.2), for
a task cost ``C(s) in [0, 1]`` per step and the 0-1 mistake ``l(s, pi)``:

* behaviour cloning with ``epsilon = E_{s ~ d_pi*}[l(s, pi)]`` (its error on the *expert's*
  states): ``J(pi) <= J(pi*) + T^2 epsilon``;
* DAgger with ``epsilon = E_{s ~ d_pi}[l(s, pi)]`` (its error on its *own* states) and an
  expert whose one-mistake regret is at most ``u``: ``J(pi) <= J(pi*) + u T epsilon``.

Both are statements at a fixed ``epsilon``, so here every learner is trained **once**, on a
label budget that does not depend on ``T`` (``labels`` expert labels in episodes of
``episode_steps``), and scored on the first ``T`` steps of one rollout of ``max(horizons)``
steps per test episode. Per ``T`` the run reports the regret ``J_T(pi) - J_T(pi*)`` (paired:
the expert drives the same test episodes), ``epsilon`` and ``epsilon * T``, and the bound
values ``T^2 epsilon`` and ``u T epsilon`` with the measured ``epsilon`` and ``u``
(:mod:`mimetic.collection.expert_check`, whose verdict says whether the expert can teach).
A growth exponent is fitted, in log-log, only on the points with ``epsilon * T <= 1`` (at
most one expected mistake per episode) and positive regret.

Statistics (:mod:`mimetic.core.statistics`): ``training_seeds`` learners per method, each
scored on the same ``evaluation_episodes`` test episodes (seeds disjoint from every
demonstration, DAgger and validation seed); means with a Student-t interval over the
per-seed means, and the paired difference BC - DAgger per horizon with a paired t-test,
Holm-adjusted over the horizons; no significance is claimed from fewer than 3 seeds.

Each training seed is one cell of the study (saved as it finishes; ``--resume RUN_DIR``
skips the saved ones), and the test episodes run in lockstep batches
(:func:`mimetic.evaluation.tasks.score_task`).

Tasks (:mod:`mimetic.envs.tasks`): ``lane-keeping`` (default; stationary, recoverable, no
extra), ``reacher`` (Reacher-v5, extra ``mujoco``) and ``carracing`` (CarRacing-v3 from frame
and dashboard, extra ``box2d``; slow).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.dagger import DAggerConfig, DAggerSeeds, dagger, training_steps
from mimetic.collection.rollouts import rollout
from mimetic.core.configs import check_choices
from mimetic.core.extras import ENV_EXTRAS, require
from mimetic.core.seeding import derive, env_seeds, seed_sequence, stream
from mimetic.core.statistics import compare, growth_exponent, seed_interval
from mimetic.envs.lane_keeping import LaneKeepingConfig
from mimetic.envs.tasks import ImitationTask, imitation_task, mistakes
from mimetic.evaluation.episodes import replay_actions
from mimetic.evaluation.expert_check import ExpertCheckConfig, check_expert, report_lines
from mimetic.evaluation.tasks import expert_policy, score_task
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.plots import line_plot
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table, number
from mimetic.tabular.compounding import chain_check
from mimetic.training.config import TrainerConfig

TEST, CHECK, LEARNERS = 0, 1, 2
"""Children of the experiment's seed (learners: ``(2, r)`` for training seed ``r``)."""
DEMOS, BC, DAGGER = 0, 1, 2
"""Children of a training seed's stream."""
METHODS = ("bc", "dagger")
CHAIN_EPSILON = 0.001
"""Error rate of the known-answer chain (:mod:`mimetic.tabular.compounding`) every run
reports first."""


@dataclass(frozen=True)
class CompoundingErrorsStudyConfig:
    """BC vs DAgger regret as a function of the horizon, at a fixed label budget."""

    env: Literal["lane-keeping", "reacher", "carracing"] = "lane-keeping"
    """The task: lane keeping from state, Reacher-v5 from state, or CarRacing-v3 from frame
    and dashboard (slow: pass e.g. --labels 800 --horizons 50 100 200 400)."""
    horizons: tuple[int, ...] = (25, 50, 100, 200, 400)
    """Horizons T at which every learner is scored (prefixes of one rollout of max T)."""
    labels: int = 400
    """Expert labels per learner, the same for every T (so epsilon does not vary with T)."""
    episode_steps: int = 100
    """Steps per demonstration and per DAgger rollout (labels / episode_steps episodes)."""
    dagger_rounds: int = 4
    """DAgger rounds the budget is split over (round 1 follows the expert)."""
    training_seeds: int = 3
    """Learners trained per method (each on its own demonstrations and initialisation)."""
    evaluation_episodes: int = 50
    """Paired test episodes per learner (the expert drives the same ones)."""
    validation_episodes: int = 5
    """DAgger's validation rollouts per round (seeds disjoint from the test ones)."""
    check_episodes: int = 10
    """Episodes of the expert check that measures u and the recovery rate."""
    mistake_tolerance: float = 0.0
    """An action is a mistake when off the expert's by more than this (0: the task's)."""
    lane: LaneKeepingConfig = field(default_factory=LaneKeepingConfig)
    """The lane-keeping physics, lane and disturbances (env=lane-keeping only)."""
    learner: LearnerConfig = field(default_factory=lambda: LearnerConfig(
        BCConfig(head="deterministic", hidden=(64, 64), features=64),
        TrainerConfig(steps=1000, batch_size=64, checkpoint_every=0)))
    """How every learner is trained on a state task (an MLP)."""
    pixel_learner: LearnerConfig = field(default_factory=lambda: LearnerConfig(
        BCConfig(head="deterministic", hidden=(128,), features=128, keypoints=16,
                 conv_strides=(2, 2, 1)),
        TrainerConfig(steps=600, batch_size=64, checkpoint_every=0)))
    """How every learner is trained on CarRacing (a small keypoint CNN and the dashboard)."""
    steps_per_label: float = 0.0
    """If > 0, learners train for max(steps, steps_per_label * labels) steps."""
    run: RunField = field(default_factory=RunOptions)
    """Seed, workers (training seeds in parallel, one torch thread each), --quick (2 training
    seeds, 10 test episodes, horizons up to 100, 3 check episodes), output, resume."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.horizons or min(self.horizons) < 2:
            raise ValueError(f"horizons: expected horizons >= 2, got {self.horizons}")
        if self.episode_steps < 1 or self.labels % self.episode_steps:
            raise ValueError(f"labels: expected a multiple of episode_steps = "
                             f"{self.episode_steps}, got {self.labels}")
        episodes = self.labels // self.episode_steps
        if self.dagger_rounds < 2 or episodes % self.dagger_rounds:
            raise ValueError(f"dagger_rounds: expected >= 2 and dividing the {episodes} "
                             f"episodes of the budget (equal labels), got {self.dagger_rounds}")
        for name in ("training_seeds", "evaluation_episodes", "validation_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.check_episodes < 2:
            raise ValueError(f"check_episodes: expected >= 2, got {self.check_episodes}")
        if self.mistake_tolerance < 0:
            raise ValueError(f"mistake_tolerance: expected >= 0, got {self.mistake_tolerance}")

    def effective(self) -> CompoundingErrorsStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        return replace(self, training_seeds=min(self.training_seeds, 2),
                       evaluation_episodes=min(self.evaluation_episodes, 10),
                       horizons=tuple(h for h in self.horizons if h <= 100) or self.horizons,
                       check_episodes=min(self.check_episodes, 3))


@dataclass(frozen=True)
class SeedOutcome:
    """One training seed's measurements (arrays over test episodes and steps)."""

    expert_costs: np.ndarray
    """(E, T_max) the expert's cost per step on the test episodes."""
    costs: dict[str, np.ndarray]
    """Per method, (E, T_max) the learner's cost per step."""
    epsilon_expert: dict[str, float]
    """Per method, the mistake rate on the expert's test states."""
    epsilon_own: dict[str, float]
    """Per method, the mistake rate on its own rollouts' states."""
    excluded: list[int]
    """Seeds the learners met in training (the test seeds must avoid them)."""


def _training_seeds(config: CompoundingErrorsStudyConfig, index: int) -> tuple[list[int], Any]:
    cell = stream(seed_sequence(config.run.seed), LEARNERS, index)
    episodes = config.labels // config.episode_steps
    demo_seeds = env_seeds(stream(cell, DEMOS), episodes)
    dagger_seeds = DAggerSeeds(derive(stream(cell, DAGGER), 0))
    per_round = episodes // config.dagger_rounds
    seen = [*demo_seeds, *dagger_seeds.validation(config.validation_episodes),
            *(dagger_seeds.episode(i, k) for i in range(1, config.dagger_rounds + 1)
              for k in range(per_round))]
    return seen, cell


def _seed_outcome(arguments: tuple[CompoundingErrorsStudyConfig, ImitationTask, int, list[int]]
                  ) -> SeedOutcome:
    """Train BC and DAgger for training seed ``index`` and score them on ``test_seeds``."""
    config, task, index, test_seeds = arguments
    horizon = max(config.horizons)
    learner = config.pixel_learner if task.name == "carracing" else config.learner
    tolerance = config.mistake_tolerance or task.mistake_tolerance
    seen, cell = _training_seeds(config, index)
    episodes = config.labels // config.episode_steps
    train_env = task.make_env(config.episode_steps)
    try:
        demo_seeds = env_seeds(stream(cell, DEMOS), episodes)
        demos = [rollout(train_env, lambda o: task.expert.label(o, train_env),
                         config.episode_steps, seed).trajectory for seed in demo_seeds]
        policies: dict[str, BCPolicy] = {
            "bc": train_bc(demos, training_steps(learner, config.labels,
                                                 config.steps_per_label),
                           seed=stream(cell, BC), progress=False)}
        result = dagger(train_env, task.expert, DAggerConfig(
            iterations=config.dagger_rounds,
            episodes_per_iteration=episodes // config.dagger_rounds,
            horizon=config.episode_steps, schedule="one-then-zero",
            validation_episodes=config.validation_episodes, learner=learner,
            steps_per_label=config.steps_per_label), seed=stream(cell, DAGGER), progress=False)
        policies["dagger"] = result.policies[-1]  # the learner trained on every label
    finally:
        train_env.close()
    expert = score_task(task, expert_policy(task), test_seeds, horizon, keep_trajectories=True)
    assert expert.evaluation is not None
    expert_episodes = [e.trajectory for e in expert.evaluation.episodes
                       if e.trajectory is not None]
    costs: dict[str, np.ndarray] = {}
    epsilon_expert: dict[str, float] = {}
    epsilon_own: dict[str, float] = {}
    for name, policy in policies.items():
        scores = score_task(task, policy, test_seeds, horizon, expert_labels=True,
                            keep_trajectories=True)
        assert scores.evaluation is not None
        own = [mistakes(e.trajectory.actions, e.expert_actions, tolerance)
               for e in scores.evaluation.episodes
               if e.trajectory is not None and e.expert_actions is not None]
        costs[name] = scores.costs
        epsilon_own[name] = float(np.concatenate(own).mean())
        on_expert = replay_actions(policy, expert_episodes)
        epsilon_expert[name] = float(np.concatenate([
            mistakes(actions, trajectory.actions, tolerance)
            for actions, trajectory in zip(on_expert, expert_episodes, strict=True)]).mean())
    return SeedOutcome(expert_costs=expert.costs, costs=costs, epsilon_expert=epsilon_expert,
                       epsilon_own=epsilon_own, excluded=seen)


def task_of(config: CompoundingErrorsStudyConfig) -> ImitationTask:
    """The configured task (lane keeping with ``config.lane``'s physics)."""
    task = imitation_task(config.env)
    if config.env == "lane-keeping":
        task = replace(task, make_env=partial(lane_env, lane=config.lane))
    return task


def lane_env(horizon: int, lane: LaneKeepingConfig, **kwargs: Any) -> Any:
    """A lane-keeping environment of ``horizon`` steps with the physics ``lane``."""
    from mimetic.envs.lane_keeping import LaneKeepingEnv

    return LaneKeepingEnv(lane, max_episode_steps=horizon, **kwargs)


def fitted_exponent(horizons: np.ndarray, regrets: np.ndarray, epsilon: float
                    ) -> tuple[float | None, str]:
    """The growth exponent over the points with ``epsilon * T <= 1`` and positive regret,
    and a note; ``None`` when fewer than two points qualify."""
    usable = (epsilon * horizons <= 1.0) & (regrets > 0)
    if usable.sum() < 2:
        return None, (f"not claimed: {int(usable.sum())} point(s) with epsilon*T <= 1 and "
                      f"positive regret")
    chosen = horizons[usable]
    return (growth_exponent(chosen, regrets[usable]),
            f"fitted on T = {', '.join(str(int(t)) for t in chosen)}")


def run(config: CompoundingErrorsStudyConfig) -> Path:
    """Run the study; returns the run directory."""
    config = config.effective()
    require(*ENV_EXTRAS.get(config.env, ()), what=f"compounding-errors --env {config.env}")
    task = task_of(config)
    study = Study.start("compounding-errors", config)
    report = study.cell("expert-check", _expert_check, (config, task, study.stream(CHECK)))
    seen = [s for index in range(config.training_seeds)
            for s in _training_seeds(config, index)[0]]
    test_seeds = env_seeds(study.stream(TEST), config.evaluation_episodes, exclude=seen)
    jobs = [(config, task, index, test_seeds) for index in range(config.training_seeds)]
    outcomes: list[SeedOutcome] = study.cells(
        _seed_outcome, jobs, [f"seed-{index}" for index in range(config.training_seeds)],
        "training seeds")
    for outcome in outcomes[1:]:
        if not np.array_equal(outcome.expert_costs, outcomes[0].expert_costs):
            raise RuntimeError("the expert's test episodes differ between processes; the "
                               "environment is not reproducible from its seed")
    summary = summarise(config, task, report, outcomes, test_seeds)
    summary["known_answer"] = dataclasses.asdict(chain_check(CHAIN_EPSILON, config.horizons))
    summary["plots"] = [study.relative(_plot(study, task, summary))]
    for row in summary["rows"]:
        study.run_dir.log("horizons", row["horizon"], **{k: v for k, v in row.items()
                                                         if isinstance(v, float)})
    return study.finish(summary, _markdown(task, report, summary),
                        _console(task, report, summary))


def _expert_check(job: tuple[CompoundingErrorsStudyConfig, ImitationTask, Any]) -> Any:
    config, task, seed = job
    return check_expert(task, ExpertCheckConfig(
        env=config.env, episodes=config.check_episodes, horizon=max(config.horizons),
        perturbation_steps=(1, 2, 3, 4, 5), run=RunOptions(progress=config.run.progress)),
        seed=seed)


def summarise(config: CompoundingErrorsStudyConfig, task: ImitationTask, report: Any,
              outcomes: list[SeedOutcome], test_seeds: list[int]) -> dict[str, Any]:
    """Rows per horizon (seed intervals), epsilons, bounds, exponents and the paired
    comparisons (Holm over the horizons)."""
    horizons = np.array(sorted(config.horizons), dtype=np.float64)
    expert = outcomes[0].expert_costs
    epsilon = {
        "bc": float(np.mean([o.epsilon_expert["bc"] for o in outcomes])),
        "dagger": float(np.mean([o.epsilon_own["dagger"] for o in outcomes]))}
    diagnostics = {f"{name}_epsilon_{where}": float(np.mean([getattr(o, f"epsilon_{where}")
                                                             [name] for o in outcomes]))
                   for name in METHODS for where in ("expert", "own")}
    u = report.u
    rows: list[dict[str, Any]] = []
    differences = {}
    for horizon in horizons.astype(int):
        row: dict[str, Any] = {"horizon": int(horizon),
                               "expert_cost": float(expert[:, :horizon].sum(axis=1).mean())}
        regrets = {}
        for name in METHODS:
            per_seed = np.stack([o.costs[name][:, :horizon].sum(axis=1)
                                 - expert[:, :horizon].sum(axis=1) for o in outcomes])
            regrets[name] = per_seed
            found = seed_interval(per_seed)
            row.update({f"{name}_regret": found.mean, f"{name}_low": found.low,
                        f"{name}_high": found.high,
                        f"{name}_epsilon_T": epsilon[name] * horizon})
        differences[("BC", f"DAgger at T = {horizon}")] = regrets["bc"] - regrets["dagger"]
        row.update({"bc_bound": float(horizon**2 * epsilon["bc"]),
                    "dagger_bound": float(u * horizon * epsilon["dagger"])})
        rows.append(row)
    comparisons = compare(differences, what="regret")
    for row, comparison in zip(rows, comparisons, strict=True):
        row.update({"difference": comparison.interval.mean,
                    "difference_low": comparison.interval.low,
                    "difference_high": comparison.interval.high,
                    "p_holm": comparison.p_adjusted, "significant": comparison.significant})
    exponents = {}
    for name in METHODS:
        value, note = fitted_exponent(horizons, np.array([r[f"{name}_regret"] for r in rows]),
                                      epsilon[name])
        exponents[name] = {"exponent": value, "note": note}
    return {"experiment": "compounding-errors", "env": task.title, "labels": config.labels,
            "training_seeds": config.training_seeds,
            "evaluation_episodes": config.evaluation_episodes, "test_seeds": test_seeds,
            "mistake_tolerance": config.mistake_tolerance or task.mistake_tolerance,
            "epsilon": epsilon, **diagnostics, "u": u, "expert_check": report.to_json(),
            "rows": rows, "exponents": exponents,
            "comparisons": [c.to_json() for c in comparisons],
            "significance": comparisons[-1].sentence()}


def _plot(study: Study, task: ImitationTask, summary: dict[str, Any]) -> Path:
    rows = summary["rows"]
    grid = [float(r["horizon"]) for r in rows]
    series = {name: (grid, [max(r[f"{key}_regret"], 1e-3) for r in rows])
              for name, key in (("BC (measured)", "bc"), ("DAgger (measured)", "dagger"))}
    series["T^2 epsilon_BC"] = (grid, [max(r["bc_bound"], 1e-3) for r in rows])
    series["u T epsilon_DAgger"] = (grid, [max(r["dagger_bound"], 1e-3) for r in rows])
    return line_plot(
        study.plot_path("regret_vs_horizon"), series,
        errors={"BC (measured)": [(r["bc_high"] - r["bc_low"]) / 2 for r in rows],
                "DAgger (measured)": [(r["dagger_high"] - r["dagger_low"]) / 2 for r in rows]},
        xlabel="horizon T", ylabel="J_T(pi) - J_T(pi*) (steps of cost; floor 1e-3)",
        logx=True, logy=True,
        title=f"{task.title}: regret at {summary['labels']} labels, with the bounds")


def _exponent_text(summary: dict[str, Any], name: str) -> str:
    entry = summary["exponents"][name]
    value = entry["exponent"]
    return f"{value:.2f} ({entry['note']})" if value is not None else entry["note"]


def _console(task: ImitationTask, report: Any, summary: dict[str, Any]) -> list[str]:
    eps = summary["epsilon"]
    lines = [f"compounding-errors on {task.title}: {summary['labels']} labels per learner, "
             f"{summary['training_seeds']} training seeds x "
             f"{summary['evaluation_episodes']} paired test episodes",
             f"  {report.verdict()}",
             f"  epsilon: BC {eps['bc']:.4f} (on expert states), DAgger {eps['dagger']:.4f} "
             f"(on its own); u = {summary['u']:.2f}",
             f"  growth exponent of the regret: BC {_exponent_text(summary, 'bc')}; "
             f"DAgger {_exponent_text(summary, 'dagger')}"]
    for r in summary["rows"]:
        lines.append(f"  T={r['horizon']:>4}  BC {r['bc_regret']:8.2f} "
                     f"[{r['bc_low']:.2f}, {r['bc_high']:.2f}]  DAgger {r['dagger_regret']:8.2f}"
                     f" [{r['dagger_low']:.2f}, {r['dagger_high']:.2f}]  eps*T "
                     f"{r['bc_epsilon_T']:.2f} / {r['dagger_epsilon_T']:.2f}  expert cost "
                     f"{r['expert_cost']:.2f}")
    lines.append(f"  {summary['significance']}")
    lines.append(f"  {_known_answer_text(summary['known_answer'])}")
    return lines


def _known_answer_text(check: dict[str, Any]) -> str:
    """One sentence on the exact chain check (the bounds where their answer is known)."""
    def exponent(value: float | None) -> str:
        return "not fitted" if value is None else f"{value:.2f}"

    fitted = ", ".join(str(t) for t in check["fitted_on"]) or "none"
    return (f"known answer (exact chain, epsilon {check['epsilon']}): BC regret "
            f"{check['bc'][-1]:.3g} at T = {check['horizons'][-1]} (closed form "
            f"{check['bc_closed_form'][-1]:.3g}), exponent {exponent(check['bc_exponent'])}; "
            f"DAgger {check['dagger'][-1]:.3g} (closed form "
            f"{check['dagger_closed_form'][-1]:.3g}), exponent "
            f"{exponent(check['dagger_exponent'])}; fitted on T = {fitted}")


def _markdown(task: ImitationTask, report: Any, summary: dict[str, Any]) -> list[str]:
    eps = summary["epsilon"]
    rows = [[r["horizon"], number(r["expert_cost"]),
             interval({"mean": r["bc_regret"], "low": r["bc_low"], "high": r["bc_high"]}),
             interval({"mean": r["dagger_regret"], "low": r["dagger_low"],
                       "high": r["dagger_high"]}),
             interval({"mean": r["difference"], "low": r["difference_low"],
                       "high": r["difference_high"]}, signed=True)
             + (" (significant)" if r["significant"] else ""),
             f"{r['bc_epsilon_T']:.2f} / {r['dagger_epsilon_T']:.2f}", number(r["bc_bound"]),
             number(r["dagger_bound"])] for r in summary["rows"]]
    lines = ["# compounding-errors", "", escape(
        f"Task: {task.title}. {summary['labels']} expert labels per learner at every T; "
        f"{summary['training_seeds']} training seeds per method, each scored on the same "
        f"{summary['evaluation_episodes']} test episodes as the expert. Intervals: 95% "
        "Student t over the per-seed means; BC - DAgger by a paired t-test over the seeds, "
        "Holm-adjusted over the horizons (no significance from fewer than 3 seeds)."),
        "", "## The expert", "", *report_lines(report, task.title), "",
        "## Regret against the horizon", "", escape(
        f"epsilon (mistake: an action off the expert's by more than "
        f"{summary['mistake_tolerance']}): BC {eps['bc']:.4f} on the expert's states "
        f"({summary['bc_epsilon_own']:.4f} on its own), DAgger {eps['dagger']:.4f} on "
        f"its own states ({summary['dagger_epsilon_expert']:.4f} on the expert's); u = "
        f"{summary['u']:.2f}."), "",
        *markdown_table(["T", "expert cost", "BC regret", "DAgger regret", "BC - DAgger",
                         "eps*T (BC / DAgger)", "T^2 eps", "u T eps"], rows),
        "", escape(f"Growth exponent of the regret: BC {_exponent_text(summary, 'bc')}; "
                   f"DAgger {_exponent_text(summary, 'dagger')}."),
        "", escape(summary["significance"]), "", f"![regret]({summary['plots'][0]})",
        "", "## The known answer", "", escape(
            "The bounds on a chain where they are tight (mimetic.tabular.compounding: cost 1 "
            "off the centre cell, a tabular learner that errs at rate epsilon, BC never saw "
            "an off-centre cell, DAgger did), computed exactly: "
            + _known_answer_text(summary["known_answer"]) + ".")]
    return lines
