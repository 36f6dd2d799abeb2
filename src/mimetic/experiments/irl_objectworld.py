"""Experiment ``irl-objectworld``: linear MaxEnt IRL (Ziebart et al. 2008/2010), Maximum
Entropy Deep IRL (Wulfmeier, Ondruska & Posner 2015) and apprenticeship learning (Abbeel & Ng
2004, projection) on the ObjectWorld of Levine, Popovic & Koltun (2011).

For each seed ``s`` in ``seeds``:

1. build an ObjectWorld (a fresh object placement per seed, or one fixed world) and its
   hidden true reward, which is not linear in the features;
2. sample one pool of ``max(demo_counts)`` demonstrations; every count uses a prefix of it,
   so the methods are compared on the same demonstrations (paired over seeds);
3. run every method on each prefix and measure the expected value difference (Levine et al.
   2011) of the policy it yields, under the true reward.

Reported: the mean value difference per method and count with a 95% Student-t interval over
seeds; per count, whether deep minus linear MaxEnt (paired by seed) differs from 0; a plot of
value difference vs number of demonstrations; true vs learned reward heat maps (first seed,
most demonstrations).

Wulfmeier et al. report that deep MaxEnt beats linear MaxEnt on ObjectWorld, most clearly with
the continuous features and many demonstrations; ``--features discrete`` runs the other set.

Seeds are streams (``mimetic.core.seeding``): seed ``s`` gives the world ``stream(s, WORLD,
run.seed)`` (the run's ``--seed`` picks the family of placements; with ``worlds='fixed'`` it
is the one placement), the demonstrations ``stream(s, DEMOS)`` and the network's initial
weights ``stream(s, NETWORK, deep.seed)``.

Each (seed, number of demonstrations, method) is one cell of the study: saved as it finishes,
skipped on ``--resume RUN_DIR``, run on ``--workers`` processes. Statistics
(:mod:`mimetic.core.statistics`): a Student-t interval over the seeds; deep minus linear
MaxEnt paired by seed with a t-test, Holm-adjusted over the numbers of demonstrations, and
no significance claimed from fewer than 3 seeds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tyro

from mimetic.core.configs import check_choices
from mimetic.core.seeding import env_seed, stream
from mimetic.core.statistics import compare, seed_interval
from mimetic.core.types import TrajectorySet
from mimetic.irl.apprenticeship import ApprenticeshipConfig, apprenticeship_learning
from mimetic.irl.deep_maxent import DeepMaxEntConfig, deep_maxent_irl
from mimetic.irl.maxent import MaxEntConfig, maxent_irl
from mimetic.irl.metrics import (
    expected_value_difference,
    mixture_value_difference,
    optimal_value,
    reward_correlation,
)
from mimetic.reporting.plots import interval_plot, line_plot, reward_heatmaps
from mimetic.reporting.runs import to_jsonable
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, interval, markdown_table
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.objectworld import ObjectWorldConfig, objectworld
from mimetic.tabular.planning import policy_value
from mimetic.tabular.sampling import DemonstratorConfig, demonstrations

Flat = tyro.conf.OmitArgPrefixes  # --size, not --world.size
Method = Literal["maxent", "deep-maxent", "apprenticeship"]
METHODS: tuple[Method, ...] = ("maxent", "deep-maxent", "apprenticeship")
WORLD, DEMOS, NETWORK = 0, 1, 2
"""Children of an experiment seed's stream."""


@dataclass(frozen=True)
class StudyWorldConfig(ObjectWorldConfig):
    """The ObjectWorld of the study: every setting but the placement's seed, which is the
    run's ``--seed`` (``run.seed``; with per-seed worlds a child of each experiment seed)."""

    seed: tyro.conf.Suppress[int] = 0
    """Not an option here (must be 0): the object placement comes from ``run.seed``."""


@dataclass(frozen=True)
class IrlObjectWorldStudyConfig:
    """Linear MaxEnt, deep MaxEnt and apprenticeship learning on ObjectWorld."""

    world: Annotated[StudyWorldConfig, Flat] = field(default_factory=lambda: StudyWorldConfig(
        size=32, num_objects=32, features="continuous"))
    """The ObjectWorld (size, objects, colours, slip, features, horizon, ...); the object
    placement's seed is the run seed (--seed)."""
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    """Who demonstrates."""
    demo_counts: tuple[int, ...] = (2, 4, 8, 16, 32, 64)
    """Numbers of demonstrations (prefixes of each seed's pool)."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """Experiment seeds (intervals are over these): each draws demonstrations, initial
    network weights and, with per-seed worlds, an object placement."""
    worlds: Literal["per-seed", "fixed"] = "per-seed"
    """A fresh object placement for every seed, or the one world of --seed for all."""
    methods: tuple[Method, ...] = METHODS
    """Methods to compare."""
    maxent: MaxEntConfig = field(default_factory=lambda: MaxEntConfig(variant="causal"))
    """Linear MaxEnt IRL settings (its variant must match deep's)."""
    deep: DeepMaxEntConfig = field(default_factory=DeepMaxEntConfig)
    """Deep MaxEnt IRL settings (network, optimiser, variant)."""
    apprenticeship: ApprenticeshipConfig = field(default_factory=lambda: ApprenticeshipConfig(
        method="projection", epsilon=0.01))
    """Apprenticeship learning settings; its value difference is that of the mixture."""
    run: RunField = field(default_factory=RunOptions)
    """Seed (of the object placements), workers (the (seed, demonstrations, method) cells in
    parallel, one thread each), --quick (an 8 x 8 world, 2 seeds, 2 demonstration counts,
    few iterations), output, resume."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.world.seed != 0:
            raise ValueError(f"world.seed: irl-objectworld places its objects from the run seed "
                             f"(--seed, run.seed); expected 0, got {self.world.seed}")
        if not self.demo_counts or min(self.demo_counts) < 1:
            raise ValueError(f"demo_counts: expected positive counts, got {self.demo_counts}")
        if len(set(self.seeds)) < 2 or min(self.seeds) < 0:
            raise ValueError(f"seeds: expected at least 2 distinct non-negative seeds (the "
                             f"intervals are over seeds), got {self.seeds}")
        if not self.methods or len(set(self.methods)) != len(self.methods):
            raise ValueError(f"methods: expected distinct entries of {list(METHODS)}, got "
                             f"{self.methods}")
        if self.world.horizon is None:
            raise ValueError("horizon: MaxEnt IRL needs a finite horizon; got None")
        if ("maxent" in self.methods and "deep-maxent" in self.methods
                and self.maxent.variant != self.deep.variant):
            raise ValueError(f"maxent.variant and deep.variant: expected the same MaxEnt model "
                             f"so that only the reward model differs, got "
                             f"{self.maxent.variant!r} and {self.deep.variant!r}")

    def effective(self) -> IrlObjectWorldStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        world = replace(self.world, size=min(self.world.size, 8),
                        num_objects=min(self.world.num_objects, 8),
                        horizon=min(self.world.horizon or 12, 12))
        return replace(
            self, world=world, demo_counts=(2, 8), seeds=self.seeds[:2],
            maxent=replace(self.maxent, max_iterations=min(self.maxent.max_iterations, 30)),
            deep=replace(self.deep, max_iterations=min(self.deep.max_iterations, 30)),
            apprenticeship=replace(self.apprenticeship, max_iterations=min(
                self.apprenticeship.max_iterations, 5)))


# ------------------------------------------------------------------------- one seed's world
def seed_world_config(config: IrlObjectWorldStudyConfig, seed: int) -> ObjectWorldConfig:
    """The settings of the ObjectWorld of experiment seed ``seed`` (its object placement)."""
    if config.worlds == "fixed":
        return replace(config.world, seed=config.run.seed)
    return replace(config.world, seed=env_seed(stream(seed, WORLD, config.run.seed)))


def seed_world(config: IrlObjectWorldStudyConfig, seed: int) -> TabularMDP:
    """The ObjectWorld of experiment seed ``seed``."""
    return objectworld(seed_world_config(config, seed))


def seed_demonstrations(config: IrlObjectWorldStudyConfig, mdp: TabularMDP,
                        seed: int) -> TrajectorySet:
    """Experiment seed ``seed``'s pool of ``max(demo_counts)`` demonstrations."""
    return demonstrations(mdp, max(config.demo_counts), env_seed(stream(seed, DEMOS)),
                          config.demonstrator)


def evaluate(method: Method, mdp: TabularMDP, demos: TrajectorySet,
             config: IrlObjectWorldStudyConfig, seed: int
             ) -> tuple[dict[str, float], Any, np.ndarray]:
    """Run ``method`` on ``demos``: ``(metrics, result, learned state reward)``."""
    assert mdp.reward is not None
    start = time.perf_counter()
    if method == "maxent":
        result: Any = maxent_irl(mdp, demos, config.maxent, progress=False)
        learned = result.reward
        difference = expected_value_difference(mdp, mdp.reward, learned)
    elif method == "deep-maxent":
        result = deep_maxent_irl(mdp, demos, config.deep, seed=stream(seed, NETWORK),
                                 progress=False)
        learned = result.reward
        difference = expected_value_difference(mdp, mdp.reward, learned)
    else:
        result = apprenticeship_learning(mdp, demos, config.apprenticeship, progress=False)
        learned = mdp.features @ result.mixture_reward_weights
        difference = mixture_value_difference(mdp, mdp.reward, result.policies,
                                              result.mixture_weights)
    seconds = time.perf_counter() - start
    metrics = {"value_difference": difference,
               "reward_correlation": reward_correlation(mdp.reward, learned),
               "seconds": seconds}
    return metrics, result, learned


@dataclass(frozen=True)
class MethodOutcome:
    """One cell: a method's measures on one seed's first ``count`` demonstrations."""

    metrics: dict[str, float]
    """Value difference, reward correlation, seconds."""
    learned: np.ndarray
    """(S,) the learned state reward."""
    curves: dict[str, list[float]]
    """MaxEnt's per-iteration log-likelihood, objective and gradient norm (empty for
    apprenticeship learning)."""


def _method_cell(job: tuple[IrlObjectWorldStudyConfig, int, int, Method]) -> MethodOutcome:
    config, seed, count, method = job
    mdp = seed_world(config, seed)
    pool = seed_demonstrations(config, mdp, seed)
    metrics, result, learned = evaluate(method, mdp, pool[:count], config, seed)
    curves = ({} if method == "apprenticeship" else {
        "log_likelihood": list(result.log_likelihood), "objective": list(result.objective),
        "gradient_norm": list(result.gradient_norm)})
    return MethodOutcome(metrics, np.asarray(learned), curves)


# ---------------------------------------------------------------------------- experiment
def run(config: IrlObjectWorldStudyConfig) -> Path:
    """Run the experiment; returns the run directory."""
    name = "irl-objectworld"
    started = time.perf_counter()
    settings = config.effective()
    study = Study.start(name, settings)
    counts = sorted(set(settings.demo_counts))
    seeds = list(dict.fromkeys(settings.seeds))
    random_gaps, expert_values = [], []
    for seed in seeds:
        mdp = seed_world(settings, seed)
        assert mdp.reward is not None
        expert = optimal_value(mdp, mdp.reward)
        uniform = np.full((mdp.num_states, mdp.num_actions), 1.0 / mdp.num_actions)
        expert_values.append(expert)
        random_gaps.append(expert - policy_value(mdp, mdp.reward, uniform))
    shown_world = seed_world(settings, seeds[0])
    assert shown_world.reward is not None
    seed_demonstrations(settings, shown_world, seeds[0]).save(
        study.run_dir.file("artifacts/demonstrations.npz"), metadata={
            "world": {"kind": "objectworld",
                      **to_jsonable(seed_world_config(settings, seeds[0]))},
            "seed": seeds[0], "demonstrator": to_jsonable(settings.demonstrator)})

    cells = [(seed, count, method) for seed in seeds for count in counts
             for method in settings.methods]
    outcomes = dict(zip(cells, study.cells(
        _method_cell, [(settings, *cell) for cell in cells],
        [f"seed-{seed}/demos-{count}/{method}" for seed, count, method in cells], name),
        strict=True))
    for (seed, count, method), outcome in outcomes.items():
        study.run_dir.log(f"sweep/{method}", count, seed=seed, **outcome.metrics)
    shown: dict[str, MethodOutcome] = {
        method: outcomes[(seeds[0], counts[-1], method)] for method in settings.methods}
    for method in ("maxent", "deep-maxent"):
        if method in shown:
            study.run_dir.log_series(method, **shown[method].curves)
    study.run_dir.flush_metrics()

    def per_seed(method: Method, count: int, key: str) -> np.ndarray:
        return np.array([outcomes[(seed, count, method)].metrics[key] for seed in seeds])

    results = {method: {str(n): _interval(per_seed(method, n, "value_difference"))
                        | {"reward_correlation": float(per_seed(method, n,
                                                                "reward_correlation").mean()),
                           "seconds": float(per_seed(method, n, "seconds").mean())}
                        for n in counts} for method in settings.methods}
    comparison = {}
    if "maxent" in settings.methods and "deep-maxent" in settings.methods:
        differences = {("deep-maxent", f"maxent at {n} demonstrations"):
                       per_seed("deep-maxent", n, "value_difference")
                       - per_seed("maxent", n, "value_difference") for n in counts}
        found = compare(differences, what="expected value difference, paired over seeds")
        comparison = {str(n): {**c.to_json(), "values": differences[(c.a, c.b)].tolist()}
                      for n, c in zip(counts, found, strict=True)}
    world = settings.world
    summary: dict[str, Any] = {
        "experiment": name,
        "quick": settings.run.quick,
        "world": {"size": world.size, "states": shown_world.num_states,
                  "actions": shown_world.num_actions, "features": shown_world.num_features,
                  "feature_set": world.features, "objects": world.num_objects,
                  "colours": world.num_colours, "slip": world.slip, "horizon": world.horizon,
                  "discount": world.discount, "worlds": settings.worlds,
                  "placement_seed": settings.run.seed},
        "demonstrator": settings.demonstrator.kind,
        "seeds": seeds,
        "demo_counts": counts,
        "methods": list(settings.methods),
        "variant": settings.deep.variant if "deep-maxent" in settings.methods else
        settings.maxent.variant,
        "expert_value": float(np.mean(expert_values)),
        "random_policy_value_difference": float(np.mean(random_gaps)),
        "value_difference": results,
        "deep_minus_linear": comparison,
        "seconds": time.perf_counter() - started,
    }
    summary["plots"] = _plots(study, shown_world, shown, summary)
    learned: dict[str, Any] = {method.replace("-", "_"): outcome.learned
                               for method, outcome in shown.items()}
    np.savez(study.run_dir.file("artifacts/rewards.npz"), true=shown_world.reward, **learned)
    return study.finish(summary, _markdown(summary), _console(summary))


def _interval(values: np.ndarray) -> dict[str, Any]:
    """Mean and 95% Student-t interval over the seeds, with the per-seed values."""
    found = seed_interval(values)
    return {"mean": found.mean, "low": found.low, "high": found.high, "seeds": found.seeds,
            "values": values.tolist()}


_LABELS = {"maxent": "MaxEnt (linear)", "deep-maxent": "deep MaxEnt",
           "apprenticeship": "apprenticeship (mixture)"}


def _plots(study: Study, mdp: TabularMDP, shown: dict[str, MethodOutcome],
           summary: dict[str, Any]) -> list[str]:
    assert mdp.layout is not None and mdp.reward is not None
    counts = summary["demo_counts"]
    per_method = summary["value_difference"]
    paths = [interval_plot(
        study.plot_path("value_difference_vs_demos"),
        {_LABELS[m]: (counts, [per_method[m][str(n)]["mean"] for n in counts],
                      [per_method[m][str(n)]["low"] for n in counts],
                      [per_method[m][str(n)]["high"] for n in counts]) for m in per_method},
        xlabel="number of demonstrations", ylabel="expected value difference", logx=True,
        title=f"ObjectWorld {mdp.layout[0]} x {mdp.layout[1]}, {summary['world']['feature_set']}"
              f" features",
        note=f"mean and 95% interval over {len(summary['seeds'])} seeds")]
    paths.append(reward_heatmaps(study.plot_path("rewards"), mdp.layout, {
        "true reward": mdp.reward, **{_LABELS[m]: o.learned for m, o in shown.items()}},
        title=f"true vs learned reward, seed {summary['seeds'][0]}, {counts[-1]} "
              f"demonstrations"))
    curves = {_LABELS[m]: (range(len(shown[m].curves["log_likelihood"])),
                           shown[m].curves["log_likelihood"])
              for m in ("maxent", "deep-maxent") if m in shown}
    if curves:
        paths.append(line_plot(study.plot_path("log_likelihood"), curves,
                               xlabel="iteration", ylabel="log-likelihood per demonstration",
                               title=f"seed {summary['seeds'][0]}, {counts[-1]} "
                                     f"demonstrations"))
    return [study.relative(p) for p in paths]


def _cell(entry: dict[str, Any]) -> str:
    return interval(entry)


def _markdown(summary: dict[str, Any]) -> list[str]:
    world = summary["world"]
    methods = summary["methods"]
    lines = [
        f"# {summary['experiment']}", "",
        escape(f"ObjectWorld {world['size']} x {world['size']} ({world['objects']} objects, "
               f"{world['colours']} colours, {world['slip']:.0%} slip, horizon "
               f"{world['horizon']}), {world['feature_set']} features ({world['features']}), "
               f"{world['worlds']} worlds; {summary['demonstrator']} demonstrator; MaxEnt "
               f"variant {summary['variant']}. Expected value difference (lower is better) "
               f"over seeds {summary['seeds']}: mean and 95% Student-t interval over the "
               f"seeds. A uniform random policy's is "
               f"{summary['random_policy_value_difference']:.2f}; the expert's value "
               f"{summary['expert_value']:.2f}."), "",
        *markdown_table(["demonstrations", *methods], [
            [n, *(_cell(summary["value_difference"][m][str(n)]) for m in methods)]
            for n in summary["demo_counts"]]),
    ]
    if summary["deep_minus_linear"]:
        lines += ["", "Deep minus linear MaxEnt, per number of demonstrations (negative: deep "
                  "MaxEnt's value difference is lower; paired t-tests over the seeds, "
                  "Holm-adjusted over the numbers of demonstrations):", ""]
        lines += [f"- {n} demonstrations: {escape(entry['sentence'])}"
                  for n, entry in summary["deep_minus_linear"].items()]
    if summary["quick"]:
        lines += ["", "A --quick smoke run: too few seeds and iterations for conclusions."]
    lines += ["", f"Wall time {summary['seconds']:.0f} s.", ""]
    lines += [f"![{Path(p).stem}]({p})" for p in summary["plots"]]
    return lines


def _console(summary: dict[str, Any]) -> list[str]:
    methods = summary["methods"]
    lines = [f"\n{summary['experiment']}: expected value difference, mean [95% interval] "
             f"over {len(summary['seeds'])} seeds (random policy "
             f"{summary['random_policy_value_difference']:.2f})",
             f"  {'demos':>6}" + "".join(f"{m:>24}" for m in methods)
             + ("  deep - linear" if summary["deep_minus_linear"] else "")]
    for n in summary["demo_counts"]:
        row = f"  {n:>6}" + "".join(f"{_cell(summary['value_difference'][m][str(n)]):>24}"
                                    for m in methods)
        if summary["deep_minus_linear"]:
            entry = summary["deep_minus_linear"][str(n)]
            row += f"  {entry['mean']:+.2f}{' *' if entry['significant'] else ''}"
        lines.append(row)
    if summary["deep_minus_linear"]:
        lines.append("  (* significant: paired t-test over the seeds, Holm-adjusted)")
    lines.append(f"  wall time {summary['seconds']:.0f} s")
    return lines
