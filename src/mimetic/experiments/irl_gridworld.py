"""Experiment ``irl-gridworld`` (and ``quickstart``): apprenticeship learning (Abbeel & Ng
2004) and Maximum Entropy IRL (Ziebart et al. 2008) on an Abbeel & Ng gridworld.

1. Build the gridworld and its hidden sparse true reward; sample demonstrations from the
   chosen demonstrator (optimal, Boltzmann, or noisy and sometimes suboptimal).
2. Run both methods -- MaxEnt IRL in each of ``maxent_variants`` (the trajectory model of
   Ziebart et al. 2008 and the causal one of Ziebart, Bagnell & Dey 2010) and apprenticeship
   learning -- on ``num_demos`` demonstrations; report per method the expected value
   difference, the feature-expectation distance and the reward correlation.
3. Repeat for each count in ``demo_counts`` (nested subsets of one demonstration pool) and
   ``repetitions`` pools to plot value difference vs number of demonstrations, with a 95%
   Student-t interval over the pools (:func:`mimetic.core.statistics.seed_interval`).

Seeds: the main comparison and the first pool of the sweep use the demonstrations of the run
seed itself; pool ``r >= 1`` those of ``stream(seed, POOLS, r)`` (it was ``seed + 1000 r``).
The main comparison and each (pool, count) of the sweep are cells of the study (saved as they
finish, skipped on ``--resume RUN_DIR``, on ``--workers`` processes).

The two ``mimetic train`` jobs (``maxent-irl``, ``apprenticeship``), which run one method, are
in :mod:`mimetic.irl.tabular_jobs`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from mimetic.core.configs import check_choices
from mimetic.core.seeding import env_seed, stream
from mimetic.core.statistics import seed_interval
from mimetic.core.types import TrajectorySet
from mimetic.irl.apprenticeship import ApprenticeshipConfig
from mimetic.irl.maxent import MaxEntConfig, Variant
from mimetic.irl.metrics import (
    optimal_value,
)
from mimetic.irl.tabular_jobs import (
    REGULARISATION,
    Flat,
    demonstration_record,
    evaluate_apprenticeship,
    evaluate_maxent,
)
from mimetic.reporting.plots import interval_plot, line_plot, reward_heatmaps
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table, number
from mimetic.tabular.gridworld import GridWorldConfig, gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import (
    policy_value,
)
from mimetic.tabular.sampling import DemonstratorConfig, demonstrations

POOLS = 0
"""Child of the run seed: ``stream(seed, POOLS, r)`` draws the sweep's pool ``r >= 1``."""


@dataclass(frozen=True)
class IrlGridworldStudyConfig:
    """Apprenticeship learning and MaxEnt IRL on a gridworld."""

    world: Annotated[GridWorldConfig, Flat] = field(default_factory=GridWorldConfig)
    """The gridworld (size, slip, macrocells, horizon, ...)."""
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    """Who demonstrates."""
    num_demos: int = 50
    """Demonstrations for the main comparison."""
    demo_counts: tuple[int, ...] = (1, 2, 5, 10, 25, 50, 100)
    """Demonstration counts of the value-difference sweep (empty to skip it)."""
    repetitions: int = 3
    """Independent demonstration pools per sweep point (the interval is over them)."""
    maxent: MaxEntConfig = field(default_factory=lambda: MaxEntConfig(
        max_iterations=1000, l2=REGULARISATION))
    """MaxEnt IRL settings, shared by every variant in maxent_variants (which sets variant);
    l2 > 0 so that fits to optimal demonstrations converge (see REGULARISATION)."""
    maxent_variants: tuple[Variant, ...] = ("trajectory", "causal")
    """MaxEnt variants to compare: 'trajectory' (Ziebart 2008) and 'causal' (Ziebart 2010)."""
    apprenticeship: ApprenticeshipConfig = field(
        default_factory=lambda: ApprenticeshipConfig(epsilon=0.01, max_iterations=200))
    """Apprenticeship learning settings."""
    run: RunField = field(default_factory=RunOptions)
    """Seed (of the demonstrations; the reward has its own, reward_seed), workers (the main
    comparison and the sweep's (pool, count) cells in parallel), --quick (one pool, counts
    up to num_demos, at most 100 MaxEnt and 20 apprenticeship iterations), output, resume."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.num_demos < 1:
            raise ValueError(f"num_demos: expected >= 1, got {self.num_demos}")
        if any(n < 1 for n in self.demo_counts):
            raise ValueError(f"demo_counts: expected positive counts, got {self.demo_counts}")
        if self.repetitions < 1:
            raise ValueError(f"repetitions: expected >= 1, got {self.repetitions}")
        if self.world.horizon is None:
            raise ValueError("horizon: MaxEnt IRL needs a finite horizon; got None")
        if not self.maxent_variants:
            raise ValueError("maxent_variants: expected at least one variant")

    def effective(self) -> IrlGridworldStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        counts = tuple(n for n in self.demo_counts if n <= self.num_demos)
        return replace(
            self, repetitions=1, demo_counts=counts or self.demo_counts[:1],
            maxent=replace(self.maxent, max_iterations=min(self.maxent.max_iterations, 100)),
            apprenticeship=replace(self.apprenticeship, max_iterations=min(
                self.apprenticeship.max_iterations, 20)))


def quickstart_config() -> IrlGridworldStudyConfig:
    """The one-minute tour: an 8 x 8 world, a short sweep."""
    return IrlGridworldStudyConfig(
        world=GridWorldConfig(size=8, macrocells=4, slip=0.3, horizon=16),
        num_demos=20, demo_counts=(1, 2, 5, 10, 20, 50), repetitions=3,
        maxent=MaxEntConfig(max_iterations=1000, l2=REGULARISATION))


# ---------------------------------------------------------------------------- experiment
def run_quickstart(config: IrlGridworldStudyConfig) -> Path:
    """``mimetic run quickstart``: :func:`run` under the quickstart's name."""
    return run(config, name="quickstart")


def _evaluate_all(mdp: TabularMDP, demos: TrajectorySet, config: IrlGridworldStudyConfig,
                  progress: bool) -> dict[str, tuple[dict[str, Any], Any]]:
    """Every method of the comparison: ``name -> (metrics, result)``."""
    results = {f"maxent-{variant}": evaluate_maxent(
        mdp, demos, replace(config.maxent, variant=variant), progress)
        for variant in config.maxent_variants}
    results["apprenticeship"] = evaluate_apprenticeship(mdp, demos, config.apprenticeship,
                                                        progress)
    return results


def demonstration_pool(mdp: TabularMDP, config: IrlGridworldStudyConfig,
                       repetition: int) -> TrajectorySet:
    """Pool ``repetition`` of the study: pool 0 (the main comparison's demonstrations and the
    sweep's first pool) from the run seed, pool ``r >= 1`` from ``stream(seed, POOLS, r)``."""
    if repetition == 0:
        size = max((config.num_demos, *config.demo_counts))
        return demonstrations(mdp, size, config.run.seed, config.demonstrator)
    return demonstrations(mdp, max(config.demo_counts),
                          env_seed(stream(config.run.seed, POOLS, repetition)),
                          config.demonstrator)


def _methods_cell(job: tuple[IrlGridworldStudyConfig, int, int | None]
                  ) -> dict[str, tuple[dict[str, Any], Any]]:
    """One cell: every method on the first ``count`` demonstrations of pool ``repetition``
    (``count`` None: the main comparison on ``num_demos``, with the methods' results; a sweep
    cell keeps the metrics only)."""
    config, repetition, count = job
    mdp = gridworld(config.world)
    pool = demonstration_pool(mdp, config, repetition)
    found = _evaluate_all(mdp, pool[: config.num_demos if count is None else count], config,
                          progress=False)
    return found if count is None else {m: (metrics, None) for m, (metrics, _) in found.items()}


def run(config: IrlGridworldStudyConfig, name: str = "irl-gridworld") -> Path:
    """Run the experiment; returns the run directory."""
    config = config.effective()
    study = Study.start(name, config)
    mdp = gridworld(config.world)
    assert mdp.reward is not None
    demos = demonstration_pool(mdp, config, 0)
    demos.save(study.run_dir.file("artifacts/demonstrations.npz"),
               metadata=demonstration_record(config.world, config.demonstrator,
                                             config.run.seed))

    expert_value = optimal_value(mdp, mdp.reward)
    uniform = np.full((mdp.num_states, mdp.num_actions), 1.0 / mdp.num_actions)
    random_gap = expert_value - policy_value(mdp, mdp.reward, uniform)
    counts = sorted(set(config.demo_counts))
    sweep_jobs = [(r, n) for r in range(config.repetitions if counts else 0) for n in counts]
    outcomes = study.cells(
        _methods_cell, [(config, 0, None), *((config, r, n) for r, n in sweep_jobs)],
        ["main", *(f"sweep/pool-{r}/demos-{n}" for r, n in sweep_jobs)],
        "methods on demonstration pools")
    main = outcomes[0]
    for method, (_, result) in main.items():
        if method.startswith("maxent"):
            study.run_dir.log_series(method, log_likelihood=result.log_likelihood,
                                     objective=result.objective,
                                     gradient_norm=result.gradient_norm)
        else:
            study.run_dir.log_series(method, margin=list(result.margins))
    sweep: dict[str, dict[str, list[float]]] = {method: {} for method in main}
    for (repetition, count), found in zip(sweep_jobs, outcomes[1:], strict=True):
        for method, (values, _) in found.items():
            sweep[method].setdefault(str(count), []).append(values["value_difference"])
            study.run_dir.log(f"sweep/{method}", count, repetition=repetition,
                              value_difference=values["value_difference"])
    study.run_dir.flush_metrics()

    summary: dict[str, Any] = {
        "experiment": name,
        "world": {"states": mdp.num_states, "actions": mdp.num_actions,
                  "features": mdp.num_features, "nonzero_transitions": mdp.nnz,
                  "horizon": mdp.horizon, "discount": mdp.discount, "slip": config.world.slip},
        "demonstrator": config.demonstrator.kind,
        "num_demos": config.num_demos,
        "quick": config.run.quick,
        "expert_value": expert_value,
        "demonstration_return": float(np.mean([
            0.0 if t.rewards is None else np.sum(t.rewards) for t in demos[: config.num_demos]])),
        "random_policy_value_difference": random_gap,
        "methods": {method: metrics for method, (metrics, _) in main.items()},
        "sweep": {method: {count: _sweep_entry(v) for count, v in per.items()}
                  for method, per in sweep.items()},
        "repetitions": config.repetitions,
    }
    summary["plots"] = _plots(study, mdp, {m: r for m, (_, r) in main.items()}, summary,
                              config)
    app = main["apprenticeship"][1]
    rewards = {f"{m.replace('-', '_')}_theta": r.theta for m, (_, r) in main.items()
               if m.startswith("maxent")}
    np.savez(study.run_dir.file("artifacts/rewards.npz"), true=mdp.reward,
             apprenticeship_weights=app.weights, apprenticeship_mixture=app.mixture_weights,
             apprenticeship_mixture_reward=mdp.features @ app.mixture_reward_weights,
             **rewards)
    return study.finish(summary, _markdown(summary), _console(summary))


def _sweep_entry(values: list[float]) -> dict[str, Any]:
    """Mean, 95% Student-t interval over the pools, spread and the values of one count."""
    found = seed_interval(np.asarray(values))
    return {"mean": found.mean, "low": found.low, "high": found.high, "seeds": found.seeds,
            "std": float(np.std(values)), "values": values}


def _pools(count: int) -> str:
    return f"{count} demonstration pool{'s' if count != 1 else ''}"


def _plots(study: Study, mdp: TabularMDP, results: dict[str, Any], summary: dict[str, Any],
           config: IrlGridworldStudyConfig) -> list[str]:
    assert mdp.layout is not None and mdp.reward is not None
    maxent = {m: r for m, r in results.items() if m.startswith("maxent")}
    app = results["apprenticeship"]
    learned = {f"MaxEnt IRL ({m.removeprefix('maxent-')})": r.reward for m, r in maxent.items()}
    paths = [reward_heatmaps(study.plot_path("rewards"), mdp.layout, {
        "true reward": mdp.reward, **learned,
        "apprenticeship (mixture w)": mdp.features @ app.mixture_reward_weights},
        title=f"{mdp.name}: true vs learned reward")]
    for quantity in ("log_likelihood", "objective"):
        paths.append(line_plot(study.plot_path(f"maxent_{quantity}"), {
            m.removeprefix("maxent-"): (range(len(getattr(r, quantity))), getattr(r, quantity))
            for m, r in maxent.items()},
            xlabel="iteration", ylabel=f"{quantity.replace('_', '-')} per demonstration",
            title="MaxEnt IRL"))
    paths.append(line_plot(study.plot_path("apprenticeship_margin"), {
        config.apprenticeship.method: (range(1, len(app.margins) + 1), app.margins)},
        xlabel="iteration", ylabel="margin t_i", title="Apprenticeship learning", logy=True))
    sweep = summary["sweep"]
    if any(sweep.values()):
        series = {}
        for method, per in sweep.items():
            counts = sorted(per, key=int)
            series[method] = ([int(c) for c in counts], [per[c]["mean"] for c in counts],
                              [per[c]["low"] for c in counts], [per[c]["high"] for c in counts])
        paths.append(interval_plot(
            study.plot_path("value_difference_vs_demos"), series,
            xlabel="number of demonstrations", ylabel="expected value difference", logx=True,
            title=f"{mdp.name}", note=f"mean and 95% interval over "
                                      f"{_pools(summary['repetitions'])}"))
    return [study.relative(p) for p in paths]


def _markdown(summary: dict[str, Any]) -> list[str]:
    world = summary["world"]
    methods = summary["methods"]
    lines = [
        f"# {summary['experiment']}", "",
        f"Gridworld with {world['states']} states, {world['actions']} actions, "
        f"{world['features']} features, horizon {world['horizon']}; "
        f"{summary['num_demos']} demonstrations. Expert value {summary['expert_value']:.4f}; "
        f"the uniform random policy's value difference is "
        f"{summary['random_policy_value_difference']:.4f}.", "",
        *markdown_table(
            ["method", "value difference", "feature-expectation distance",
             "reward correlation", "iterations", "seconds"],
            [[method, number(m["value_difference"], 4),
              number(m["feature_expectation_distance"], 4), number(m["reward_correlation"], 3),
              m["iterations"], number(m["seconds"])] for method, m in methods.items()]),
        "", *(f"- {escape(method)}: {escape(m['convergence'])}." for method, m in methods.items()),
    ]
    sweep = summary["sweep"]
    counts = sorted({c for per in sweep.values() for c in per}, key=int)
    if counts:
        lines += ["", f"Expected value difference against the number of demonstrations: mean "
                  f"and 95% Student-t interval over {_pools(summary['repetitions'])} "
                  "(nested prefixes of each pool).", "",
                  *markdown_table(["demonstrations", *sweep], [
                      [c, *(interval(per[c], 4) for per in sweep.values())] for c in counts])]
    if summary["quick"]:
        lines += ["", "A --quick smoke run: one pool and few iterations; no conclusions."]
    lines.append("")
    lines += [f"![{Path(p).stem}]({p})" for p in summary["plots"]]
    return lines


def _console(summary: dict[str, Any]) -> list[str]:
    lines = [f"\n{summary['experiment']}: {summary['world']['states']} states, "
             f"{summary['num_demos']} demonstrations (random policy value difference "
             f"{summary['random_policy_value_difference']:.4f})",
             f"  {'method':<20}{'value diff':>12}{'feat. dist':>12}{'reward corr':>13}"
             f"{'seconds':>9}"]
    for method, m in summary["methods"].items():
        lines.append(f"  {method:<20}{m['value_difference']:>12.4f}"
                     f"{m['feature_expectation_distance']:>12.4f}"
                     f"{m['reward_correlation']:>13.3f}{m['seconds']:>9.2f}")
    lines += [f"  {method}: {m['convergence']}" for method, m in summary["methods"].items()
              if not m["converged"]]
    return lines
