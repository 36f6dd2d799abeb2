"""The ``mimetic train maxent-irl`` and ``mimetic train apprenticeship`` jobs: one tabular IRL
algorithm (:mod:`mimetic.irl.maxent`, :mod:`mimetic.irl.apprenticeship`) on a gridworld from
sampled or saved demonstrations, measured against the hidden true reward
(:mod:`mimetic.irl.metrics`). :func:`evaluate_maxent` and :func:`evaluate_apprenticeship` also
serve the ``irl-gridworld`` experiment.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import tyro

from mimetic.core.types import TrajectorySet
from mimetic.irl.apprenticeship import ApprenticeshipConfig, apprenticeship_learning
from mimetic.irl.maxent import MaxEntConfig, maxent_irl
from mimetic.irl.metrics import (
    expected_value_difference,
    feature_expectation_distance,
    mixture_value_difference,
    reward_correlation,
)
from mimetic.reporting.plots import line_plot, reward_heatmaps
from mimetic.reporting.runs import RunDirectory, to_jsonable
from mimetic.tabular.gridworld import GridWorldConfig, gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import (
    empirical_feature_expectations,
    empirical_initial_distribution,
    feature_expectations,
    value_iteration,
)
from mimetic.tabular.sampling import DemonstratorConfig, demonstrations

Flat = tyro.conf.OmitArgPrefixes  # --size, not --world.size

REGULARISATION = 0.1
"""L2 penalty on theta of the experiments' MaxEnt fits (a Gaussian prior of variance 10).
Optimal demonstrations have no finite maximum-likelihood reward: without it theta grows
without bound (|theta| about 100 after 1,000 Adam iterations on the quickstart's world) and
the fit never converges; with it the causal fit converges in about 300 iterations there."""


# ------------------------------------------------------------------------- the two methods
def evaluate_maxent(mdp: TabularMDP, demos: TrajectorySet, config: MaxEntConfig,
                    progress: bool) -> tuple[dict[str, Any], Any]:
    """Fit MaxEnt IRL and measure it against the hidden true reward."""
    assert mdp.reward is not None
    start = time.perf_counter()
    result = maxent_irl(mdp, demos, config, progress=progress)
    seconds = time.perf_counter() - start
    policy = value_iteration(mdp, result.reward).policy
    metrics = {
        "value_difference": expected_value_difference(mdp, mdp.reward, policy=policy),
        # mu(pi) from the demonstrations' own start states, as apprenticeship learning does,
        # so the distance measures behaviour, not where the few demonstrations started
        "feature_expectation_distance": feature_expectation_distance(
            empirical_feature_expectations(mdp, demos),
            feature_expectations(mdp, policy, empirical_initial_distribution(mdp, demos))),
        "reward_correlation": reward_correlation(mdp.reward, result.reward),
        "iterations": result.iterations,
        "converged": result.converged,
        "convergence": _maxent_convergence(mdp, config, result),
        "final_log_likelihood": result.log_likelihood[-1],
        "seconds": seconds,
    }
    return metrics, result


def _maxent_convergence(mdp: TabularMDP, config: MaxEntConfig, result: Any) -> str:
    """Why MaxEnt stopped, in words (its test: max |gradient| / sum_t gamma^t <= tolerance)."""
    scale = float(np.sum(mdp.discount ** np.arange(mdp.horizon)))  # type: ignore[arg-type]
    gradient = result.gradient_norm[-1] / scale
    if result.converged:
        return (f"scaled gradient {gradient:.2g} <= tolerance {config.tolerance:g} at "
                f"iteration {result.iterations}")
    hint = ("; with l2 = 0 optimal demonstrations have no finite maximum-likelihood reward: "
            "set l2 > 0 (a Gaussian prior on theta)" if config.l2 == 0 else "")
    return (f"not converged: scaled gradient {gradient:.2g} > tolerance {config.tolerance:g} "
            f"after max_iterations = {config.max_iterations} (raise max_iterations or the "
            f"learning rate, or loosen the tolerance{hint})")


def _apprenticeship_convergence(config: ApprenticeshipConfig, result: Any) -> str:
    """Why apprenticeship learning stopped, in words."""
    margin, count = float(result.margins[-1]), len(result.margins)
    if result.converged:
        return f"margin {margin:.3g} <= epsilon {config.epsilon:g} at iteration {count}"
    if result.stalled:
        return (f"stalled at iteration {count}: the margin {margin:.3g} fell by less than "
                f"{config.stall_tolerance:.1%} over {config.stall_iterations} iterations; the "
                "demonstrations' feature expectations lie about that far from every mixture "
                f"of the policies found, so epsilon {config.epsilon:g} is out of reach")
    return (f"not converged: margin {margin:.3g} > epsilon {config.epsilon:g} after "
            f"max_iterations = {config.max_iterations} (raise max_iterations or epsilon)")


def evaluate_apprenticeship(mdp: TabularMDP, demos: TrajectorySet,
                            config: ApprenticeshipConfig,
                            progress: bool) -> tuple[dict[str, Any], Any]:
    """Run apprenticeship learning; the value difference is that of the paper's mixture."""
    assert mdp.reward is not None
    start = time.perf_counter()
    result = apprenticeship_learning(mdp, demos, config, progress=progress)
    seconds = time.perf_counter() - start
    learned = mdp.features @ result.mixture_reward_weights
    metrics = {
        "value_difference": mixture_value_difference(mdp, mdp.reward, result.policies,
                                                     result.mixture_weights),
        "value_difference_last_policy": expected_value_difference(
            mdp, mdp.reward, policy=result.policies[-1]),
        "feature_expectation_distance": feature_expectation_distance(
            result.expert_features, result.mixture_features),
        "reward_correlation": reward_correlation(mdp.reward, learned),
        "iterations": len(result.margins),
        "converged": result.converged,
        "stalled": result.stalled,
        "convergence": _apprenticeship_convergence(config, result),
        "final_margin": float(result.margins[-1]),
        "seconds": seconds,
    }
    return metrics, result


# ------------------------------------------------------------ demonstration files
def demonstration_record(world: GridWorldConfig, demonstrator: DemonstratorConfig,
                         seed: int) -> dict[str, Any]:
    """What a saved demonstrations file records about its origin (the world rebuilt by
    ``train ... --demos FILE``)."""
    return {"world": {"kind": "gridworld", **to_jsonable(world)},
            "demonstrator": to_jsonable(demonstrator), "seed": seed}


def world_of_demos(path: str, given: GridWorldConfig) -> GridWorldConfig:
    """The gridworld the demonstrations at ``path`` were made on: the one the file records
    when ``given`` is the default (no world options passed); ``given`` for files that record
    none. World options that contradict the file are an error naming the fields."""
    recorded = TrajectorySet.read_metadata(path).get("world")
    if recorded is None:
        return given
    if recorded.get("kind") != "gridworld":
        raise ValueError(f"{path}: demonstrations made on a {recorded.get('kind')!r} world; "
                         "train maxent-irl / apprenticeship learn on gridworlds (use "
                         "`mimetic run irl-objectworld` for object worlds)")
    names = {f.name for f in fields(GridWorldConfig)}
    unknown = sorted(set(recorded) - names - {"kind"})
    if unknown:
        raise ValueError(f"{path}: the recorded world has unknown fields {unknown}; was it "
                         "written by a newer mimetic?")
    made_on = GridWorldConfig(**{k: v for k, v in recorded.items() if k in names})
    if given in (GridWorldConfig(), made_on):
        return made_on
    differ = [f"--{n.replace('_', '-')} {getattr(made_on, n)} (not {getattr(given, n)})"
              for n in sorted(names) if getattr(made_on, n) != getattr(given, n)]
    raise ValueError(f"{path}: the demonstrations were made on another world: "
                     f"{', '.join(differ)}; drop the world options to use the file's world")


def check_demonstrations(mdp: TabularMDP, demos: TrajectorySet, where: str) -> None:
    """Every state and action id of ``demos`` inside ``mdp``'s ranges (errors name the
    trajectory and the step)."""
    for index, trajectory in enumerate(demos):
        for name, values, bound in (("observations", trajectory.observations, mdp.num_states),
                                    ("actions", trajectory.actions, mdp.num_actions)):
            ids = np.asarray(values)
            if ids.ndim != 1 or not np.issubdtype(ids.dtype, np.integer):
                raise ValueError(f"{where}: trajectory {index}: {name} must be integer ids of "
                                 f"shape (T,), got {ids.dtype} {ids.shape}")
            bad = np.flatnonzero((ids < 0) | (ids >= bound))
            if bad.size:
                raise ValueError(f"{where}: trajectory {index}, step {int(bad[0])}: {name[:-1]} "
                                 f"id {int(ids[bad[0]])} outside [0, {bound}) of {mdp.name}; "
                                 "were the demonstrations made on another world?")


# ------------------------------------------------------------------------- train entries
@dataclass(frozen=True)
class TrainConfig:
    """What every mimetic train job on a gridworld shares: the world, the demonstrations
    (sampled, or read from a file) and the output."""

    world: Annotated[GridWorldConfig, Flat] = field(default_factory=GridWorldConfig)
    """The gridworld."""
    demonstrator: DemonstratorConfig = field(default_factory=DemonstratorConfig)
    """Who demonstrates (ignored with --demos)."""
    num_demos: int = 50
    """Demonstrations to sample (ignored with --demos)."""
    demos: str | None = None
    """A TrajectorySet .npz (e.g. a run's artifacts/demonstrations.npz) to learn from."""
    seed: int = 0
    """Seed of the demonstrations."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show progress bars."""


@dataclass(frozen=True)
class TrainMaxEntConfig(TrainConfig):
    """Train MaxEnt IRL on a gridworld from built-in or saved demonstrations."""

    algorithm: MaxEntConfig = field(default_factory=lambda: MaxEntConfig(
        max_iterations=1000, l2=REGULARISATION))
    """MaxEnt IRL settings (l2 > 0 so that fits to optimal demonstrations converge)."""


@dataclass(frozen=True)
class TrainApprenticeshipConfig(TrainConfig):
    """Train apprenticeship learning on a gridworld from built-in or saved demonstrations."""

    algorithm: ApprenticeshipConfig = field(
        default_factory=lambda: ApprenticeshipConfig(epsilon=0.01, max_iterations=200))
    """Apprenticeship learning settings."""


def train(config: TrainMaxEntConfig | TrainApprenticeshipConfig) -> Path:
    """Run one IRL algorithm; writes the learned reward and its measures."""
    is_maxent = isinstance(config, TrainMaxEntConfig)
    name = "train-maxent-irl" if is_maxent else "train-apprenticeship"
    world = config.world if config.demos is None else world_of_demos(config.demos, config.world)
    if is_maxent and world.horizon is None:
        world = replace(world, horizon=32)
    mdp = gridworld(world)
    demos = (TrajectorySet.load(config.demos) if config.demos is not None
             else demonstrations(mdp, config.num_demos, config.seed, config.demonstrator))
    check_demonstrations(mdp, demos, config.demos or "demonstrations")
    run_dir = RunDirectory.create(name, config.out_root)
    run_dir.write_config(replace(config, world=world))
    if config.demos is None:
        demos.save(run_dir.file("artifacts/demonstrations.npz"),
                   metadata=demonstration_record(world, config.demonstrator, config.seed))
    if isinstance(config, TrainMaxEntConfig):
        metrics, result = evaluate_maxent(mdp, demos, config.algorithm, config.progress)
        learned = result.reward
        run_dir.log_series("maxent", log_likelihood=result.log_likelihood,
                           objective=result.objective, gradient_norm=result.gradient_norm)
        steps = range(len(result.log_likelihood))
        curve = line_plot(run_dir.plot_path("log_likelihood"), {
            "log-likelihood": (steps, result.log_likelihood),
            "objective": (steps, result.objective)},
            xlabel="iteration", ylabel="per demonstration", title="MaxEnt IRL")
        np.savez(run_dir.file("artifacts/reward.npz"), theta=result.theta, reward=learned)
    else:
        metrics, result = evaluate_apprenticeship(mdp, demos, config.algorithm,
                                                  config.progress)
        learned = mdp.features @ result.mixture_reward_weights
        run_dir.log_series("apprenticeship", margin=list(result.margins))
        curve = line_plot(run_dir.plot_path("margin"), {
            config.algorithm.method: (range(1, len(result.margins) + 1), result.margins)},
            xlabel="iteration", ylabel="margin t_i", title="Apprenticeship learning",
            logy=True)
        np.savez(run_dir.file("artifacts/reward.npz"), weights=result.weights,
                 mixture_weights=result.mixture_weights, reward=learned)
    run_dir.flush_metrics()
    assert mdp.layout is not None and mdp.reward is not None
    heat = reward_heatmaps(run_dir.plot_path("rewards"), mdp.layout,
                           {"true reward": mdp.reward, "learned": learned})
    plots = [str(p.relative_to(run_dir.path)) for p in (heat, curve)]
    summary = {"experiment": name, "num_demos": len(demos), "metrics": metrics,
               "plots": plots}
    run_dir.write_summary(summary)
    run_dir.write_markdown(
        f"# {name}\n\n{len(demos)} demonstrations on {mdp.name}.\n\n"
        + "\n".join(f"- {k}: {v}" for k, v in metrics.items()) + "\n\n"
        + "\n".join(f"![{Path(p).stem}]({p})" for p in plots) + "\n")
    print(f"{name}: value difference {metrics['value_difference']:.4f}, reward correlation "
          f"{metrics['reward_correlation']:.3f}; {metrics['convergence']}")
    return run_dir.path
