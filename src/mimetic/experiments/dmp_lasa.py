"""Experiment ``dmp-lasa``: DMPs (Pastor et al. 2009) on the LASA handwriting dataset.

1. Fit a DMP to each of the 7 human demonstrations of each of the 30 shapes and reproduce it;
   report the reproduction error per shape (RMSE on the demonstration's time grid, and DTW).
2. Draw a gallery: demonstrations vs reproductions, a fan of generalisations to new goals,
   temporal scaling, a perturbation with and without phase stopping, and obstacle avoidance
   in 2-D and 3-D.

Each shape (its DMPs and its ProMP, with their metrics) is one cell of the study, run on the
executor (``--workers``) and saved as it finishes; ``--resume RUN_DIR`` skips the saved ones.
The figures are drawn under ``plots/`` and linked from ``summary.md``.

Needs the optional extra ``lasa`` (``pip install 'mimetic[lasa]'``).
"""

from __future__ import annotations

import importlib.util
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from mimetic.core.seeding import numpy_generator
from mimetic.data.lasa import LasaShape, load_lasa
from mimetic.dmp.discrete import DMP, DMPConfig, RegressionCache, fit, integrate, obstacle_avoidance
from mimetic.dmp.metrics import dtw_distance, rmse
from mimetic.dmp.promp import ProMP, ProMPConfig, fit_promp
from mimetic.reporting.plots import save_figure
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, markdown_table

QUICK_SHAPES = ("Angle", "Line", "Sshape")
"""The shapes a ``--quick`` run fits when none are named."""


@dataclass(frozen=True)
class DmpLasaStudyConfig:
    """DMPs on the LASA handwriting shapes."""

    dmp: DMPConfig = field(default_factory=lambda: DMPConfig(formulation="hoffmann2009"))
    """DMP settings; 'pastor2009' (forcing term scaled by g - x0) cannot learn the shapes whose
    goal equals the start in one coordinate, so 'hoffmann2009' is the default here."""
    shapes: tuple[str, ...] = ()
    """Shapes to fit (empty: all 30)."""
    promp: ProMPConfig = field(default_factory=ProMPConfig)
    """ProMP settings (one ProMP per shape, from its 7 demonstrations)."""
    demo_start_velocity: bool = True
    """Reproduce from each demonstration's initial velocity (LASA demos start moving)."""
    dtw_points: int = 250
    """Points each path is resampled to for DTW (DTW is quadratic in the length)."""
    gallery_shape: str = "Angle"
    """Shape used for the generalisation, timing, perturbation, obstacle and arm figures."""
    arm: bool = True
    """Draw the gallery shape with the simulated MuJoCo arm (needs the 'mujoco' extra)."""
    arm_size: float = 0.3
    """Size of the drawn shape in the arm's workspace (metres)."""
    run: RunField = field(default_factory=RunOptions)
    """Seed (of the ProMP figure's samples), workers (shapes fitted in parallel), --quick
    (at most 3 shapes: Angle, Line and Sshape unless --shapes names them), output, resume."""

    def __post_init__(self) -> None:
        if self.dtw_points < 2:
            raise ValueError(f"dtw_points: expected >= 2, got {self.dtw_points}")

    def effective(self) -> DmpLasaStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        return replace(self, shapes=self.shapes[:3] or QUICK_SHAPES)


def _resample(path: np.ndarray, points: int) -> np.ndarray:
    index = np.linspace(0, path.shape[0] - 1, points).round().astype(int)
    return path[index]


def fit_shape(shape: LasaShape, config: DmpLasaStudyConfig) -> tuple[list[DMP], list[np.ndarray],
                                                                 dict[str, float]]:
    """Fit and reproduce every demonstration of a shape; ``(dmps, reproductions, metrics)``."""
    dmps, reproductions, errors, warps = [], [], [], []
    cache = RegressionCache()
    for positions, times in zip(shape.positions, shape.times, strict=True):
        dmp = fit(positions, times, config.dmp, cache)
        initial = (np.gradient(positions, times, axis=0, edge_order=2)[0]
                   if config.demo_start_velocity else None)
        reproduced = integrate(dmp, start=dmp.start, goal=dmp.goal, duration=dmp.duration,
                               num_steps=times.size, start_velocity=initial).positions[0]
        dmps.append(dmp)
        reproductions.append(reproduced)
        errors.append(rmse(reproduced, positions))
        warps.append(dtw_distance(_resample(reproduced, config.dtw_points),
                                  _resample(positions, config.dtw_points)))
    return dmps, reproductions, {"rmse": float(np.mean(errors)), "dtw": float(np.mean(warps)),
                                 "rmse_max": float(np.max(errors))}


CHI2_2D_95 = 5.991464547107979
"""The 95% quantile of the chi-squared distribution with 2 degrees of freedom."""


def promp_shape(shape: LasaShape, config: DmpLasaStudyConfig) -> tuple[ProMP, dict[str, float]]:
    """One ProMP from a shape's 7 demonstrations: its mean path against the demonstrations'
    mean; the share of a held-out demonstration's samples inside the 95% region of the ProMP
    learned from the other 6 (leave-one-out: in-sample, 7 points can never leave a fitted
    95% ellipse, whose squared radius 5.99 exceeds the largest possible, 36 / 7); and how
    closely the mean conditioned on a shifted goal ends there."""
    pairs = list(zip(shape.positions, shape.times, strict=True))
    promp = fit_promp(pairs, config.promp)
    steps = shape.positions[0].shape[0]
    mean, _ = promp.distribution(steps)
    phase = np.linspace(0.0, 1.0, steps)
    demos = np.stack([np.stack([np.interp(phase, (t - t[0]) / (t[-1] - t[0]), p[:, d])
                                for d in range(p.shape[1])], axis=1) for p, t in pairs])
    inside = []
    for held in range(len(pairs)):
        rest = fit_promp(pairs[:held] + pairs[held + 1:], config.promp)
        centre, covariance = rest.distribution(steps)
        offset = demos[held] - centre
        distance = np.einsum("td,tde,te->t", offset, np.linalg.inv(covariance), offset)
        inside.append(np.mean(distance <= CHI2_2D_95))
    extent = float(np.ptp(demos.reshape(-1, demos.shape[-1]), axis=0).max())
    start, goal = _promp_start_and_goal(shape, mean, extent)
    to_start = promp.condition_start(start).mean_trajectory(steps)
    to_goal = promp.condition_goal(goal).mean_trajectory(steps)
    early = slice(0, int(0.6 * steps))  # how far a new goal moves the first 60% of the path
    return promp, {"promp_mean_error": float(np.mean(np.linalg.norm(
                       mean - demos.mean(axis=0), axis=1))),
                   "promp_coverage_95": float(np.mean(inside)),
                   "promp_start_error": float(np.linalg.norm(to_start[0] - start)),
                   "promp_goal_error": float(np.linalg.norm(to_goal[-1] - goal)),
                   "promp_goal_path_change": float(np.abs(to_goal[early] - mean[early]).max()
                                                   / extent)}


def _promp_start_and_goal(shape: LasaShape, mean: np.ndarray, extent: float
                          ) -> tuple[np.ndarray, np.ndarray]:
    """A new start 1.5 standard deviations of the demonstrated starts away from their mean
    (inside the demonstrated variation), and a goal 20% of the extent away from the mean
    end (outside it: every LASA demonstration ends at the origin)."""
    starts = np.stack([p[0] for p in shape.positions])
    spread = np.maximum(starts.std(axis=0, ddof=1), 1e-3 * extent)
    return (mean[0] + 1.5 * spread * np.array([1.0, -1.0]),
            mean[-1] + 0.2 * extent * np.array([1.0, -1.0]))


@dataclass(frozen=True)
class ShapeOutcome:
    """One shape's cell: its reproductions (for the grid) and metrics."""

    reproductions: list[np.ndarray]
    metrics: dict[str, float]
    seconds: float
    """Fitting and reproducing with the metrics, the ProMP's included."""


def _shape_outcome(job: tuple[DmpLasaStudyConfig, LasaShape]) -> ShapeOutcome:
    config, shape = job
    start = time.perf_counter()
    _, reproductions, metrics = fit_shape(shape, config)
    _, promp_metrics = promp_shape(shape, config)
    return ShapeOutcome(reproductions, {**metrics, **promp_metrics},
                        time.perf_counter() - start)


def _cell_key(name: str) -> str:
    return "shape-" + name.replace("_", "-")


def run(config: DmpLasaStudyConfig) -> Path:
    """Run the experiment; returns the run directory."""
    config = config.effective()
    if config.arm and importlib.util.find_spec("mujoco") is None:
        raise ModuleNotFoundError(
            "dmp-lasa draws the gallery shape with the simulated MuJoCo arm (--arm, the "
            "default), which needs the optional extra 'mujoco': pip install "
            "'mimetic[mujoco]', or pass --no-arm")
    data = load_lasa()
    names = list(config.shapes) or list(data)
    unknown = [n for n in (*names, config.gallery_shape) if n not in data]
    if unknown:
        raise ValueError(f"shapes: unknown LASA shape {unknown[0]!r}; expected one of "
                         f"{', '.join(data)}")
    study = Study.start("dmp-lasa", config)
    outcomes: list[ShapeOutcome] = study.cells(
        _shape_outcome, [(config, data[name]) for name in names],
        [_cell_key(name) for name in names], "DMPs on LASA")
    per_shape = {name: outcome.metrics for name, outcome in zip(names, outcomes, strict=True)}
    reproductions = {name: outcome.reproductions
                     for name, outcome in zip(names, outcomes, strict=True)}
    for step, metrics in enumerate(per_shape.values()):
        study.run_dir.log("shapes", step, rmse=metrics["rmse"], dtw=metrics["dtw"])
    seconds = float(sum(outcome.seconds for outcome in outcomes))

    gallery = data[config.gallery_shape]
    plots = [
        _reproduction_grid(study.plot_path("reproductions"), data, reproductions, per_shape),
        _goal_fan(study.plot_path("generalisation_goals"), gallery, config),
        _temporal_scaling(study.plot_path("temporal_scaling"), gallery, config),
        _perturbation(study.plot_path("perturbation_phase_stopping"), gallery, config),
        _obstacles(study.plot_path("obstacle_avoidance"), gallery, config),
        _promp_figure(study.plot_path("promp"), gallery, config, study.stream()),
    ]
    arm_summary: dict[str, Any] | None = None
    if config.arm:
        arm_plot, arm_summary = _arm(study.plot_path("arm_tracking"), gallery, config)
        plots.append(arm_plot)
    rmse_values = [m["rmse"] for m in per_shape.values()]
    summary: dict[str, Any] = {
        "experiment": "dmp-lasa",
        "formulation": config.dmp.formulation,
        "num_basis": config.dmp.num_basis,
        "demonstrations": 7 * len(names),
        "mean_rmse": float(np.mean(rmse_values)),
        "mean_dtw": float(np.mean([m["dtw"] for m in per_shape.values()])),
        "promp": {"num_basis": config.promp.num_basis, **{
            key: float(np.mean([m[key] for m in per_shape.values()]))
            for key in ("promp_mean_error", "promp_coverage_95", "promp_start_error",
                        "promp_goal_error")},
            "promp_goal_path_change_median": float(np.median(
                [m["promp_goal_path_change"] for m in per_shape.values()]))},
        "seconds_fit_and_reproduce_with_metrics": seconds,
        "shapes": per_shape,
        "arm_tracking": arm_summary,
        "plots": [study.relative(p) for p in plots],
    }
    return study.finish(summary, _markdown(config, summary),
                        _console(config, gallery, summary))


def _markdown(config: DmpLasaStudyConfig, summary: dict[str, Any]) -> list[str]:
    promp = summary["promp"]
    rows = [[name, f"{m['rmse']:.4f}", f"{m['dtw']:.4f}", f"{m['promp_mean_error']:.4f}",
             f"{m['promp_coverage_95']:.1%}"] for name, m in summary["shapes"].items()]
    return ["# dmp-lasa", "", escape(
        f"{summary['demonstrations']} demonstrations, {config.dmp.formulation}, "
        f"{config.dmp.num_basis} basis functions: mean RMSE {summary['mean_rmse']:.4f}, "
        f"mean DTW {summary['mean_dtw']:.4f}."), "", escape(
        f"ProMPs ({config.promp.num_basis} basis functions, one per shape from its 7 "
        f"demonstrations): mean path {promp['promp_mean_error']:.4f} from the "
        f"demonstrations' mean; {promp['promp_coverage_95']:.1%} of a held-out "
        "demonstration's samples inside the 95% region of the ProMP of the other 6 "
        "(leave-one-out); conditioned on a new start it starts "
        f"{promp['promp_start_error']:.4f} from it; conditioned on a goal 20% of the extent "
        f"away it ends {promp['promp_goal_error']:.4f} from it, but, as every demonstration "
        "ends at the origin, this is an extrapolation that moves the first 60% of the path "
        f"by {promp['promp_goal_path_change_median']:.0%} of the extent (median over "
        "shapes; a DMP is the tool for new goals)."), "",
        *markdown_table(["shape", "RMSE", "DTW", "ProMP mean error",
                         "ProMP 95% coverage (held out)"], rows),
        "", *[f"![{Path(p).stem}]({p})" for p in summary["plots"]]]


def _console(config: DmpLasaStudyConfig, gallery: LasaShape, summary: dict[str, Any]) -> list[str]:
    promp, arm = summary["promp"], summary["arm_tracking"]
    lines = [f"dmp-lasa: {summary['demonstrations']} demonstrations, mean RMSE "
             f"{summary['mean_rmse']:.4f}, mean DTW {summary['mean_dtw']:.4f} "
             f"({summary['seconds_fit_and_reproduce_with_metrics']:.2f} s with metrics)",
             f"  ProMPs: mean path {promp['promp_mean_error']:.4f} from the demonstrations' "
             f"mean, {promp['promp_coverage_95']:.1%} of held-out samples in the 95% region "
             f"(leave-one-out); new start missed by {promp['promp_start_error']:.4f}, new "
             f"goal by {promp['promp_goal_error']:.4f} (an extrapolation: the path moves "
             f"{promp['promp_goal_path_change_median']:.0%} of the extent)"]
    if arm is not None:
        lines.append(f"  arm drawing {gallery.name} ({config.arm_size:g} m): max tracking "
                     f"error {1000 * arm['max_error_m']:.2f} mm, RMS "
                     f"{1000 * arm['rms_error_m']:.2f} mm")
    return lines


# ----------------------------------------------------------------------------- figures
def _reproduction_grid(path: Path, data: dict[str, LasaShape],
                       reproductions: dict[str, list[np.ndarray]],
                       per_shape: dict[str, dict[str, float]]) -> Path:
    names = list(reproductions)
    cols = min(6, len(names))
    rows = int(np.ceil(len(names) / cols))
    figure = Figure(figsize=(2.2 * cols, 2.2 * rows), layout="constrained")
    axes = np.atleast_1d(figure.subplots(rows, cols, squeeze=False)).ravel()
    for axis, name in zip(axes, names, strict=False):
        for demo, reproduced in zip(data[name].positions, reproductions[name], strict=True):
            axis.plot(demo[:, 0], demo[:, 1], color="0.7", linewidth=2.0)
            axis.plot(reproduced[:, 0], reproduced[:, 1], color="tab:blue", linewidth=0.8)
        axis.set_title(f"{name}\nRMSE {per_shape[name]['rmse']:.3f}", fontsize=7)
        axis.set_xticks([])
        axis.set_yticks([])
        axis.set_aspect("equal", adjustable="datalim")
    for axis in axes[len(names):]:
        axis.axis("off")
    figure.suptitle("LASA: demonstrations (grey) and DMP reproductions (blue)")
    figure.supxlabel("x")
    figure.supylabel("y")
    save_figure(figure, path, dpi=100)
    return path


def _gallery_dmp(shape: LasaShape, config: DmpLasaStudyConfig) -> tuple[DMP, np.ndarray]:
    positions, times = shape.positions[0], shape.times[0]
    return fit(positions, times, config.dmp), positions


def _goal_fan(path: Path, shape: LasaShape, config: DmpLasaStudyConfig) -> Path:
    dmp, demo = _gallery_dmp(shape, config)
    radius = 0.3 * float(np.linalg.norm(dmp.start - dmp.goal))
    angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    goals = dmp.goal + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    # until they settle: LASA demonstrations end moving, so each rollout reaches its goal
    # at t = tau still moving, overshoots and comes back (dashed)
    fan = dmp.rollout(goal=goals, num_steps=500, extra_time=2.0).positions
    figure = Figure(figsize=(5.5, 5), layout="constrained")
    axis = figure.subplots()
    axis.plot(demo[:, 0], demo[:, 1], color="black", linewidth=2.5, label="demonstration")
    for index, goal in enumerate(goals):
        line = axis.plot(fan[index, :500, 0], fan[index, :500, 1], linewidth=1.0)[0]
        axis.plot(fan[index, 499:, 0], fan[index, 499:, 1], linewidth=0.7, linestyle="--",
                  color=line.get_color())
        axis.plot(*fan[index, 499], marker="o", markersize=3, color=line.get_color())
        axis.plot(*goal, marker="x", color="tab:red")
    miss = float(np.linalg.norm(fan[:, 499] - goals, axis=1).max())
    axis.set_title(f"{shape.name}: new goals without refitting ({config.dmp.formulation})\n"
                   f"at t = tau (dots) within {miss:.2f} of every goal; dashed: until settled",
                   fontsize=9)
    axis.set_xlabel("x")
    axis.set_ylabel("y")
    axis.legend()
    axis.set_aspect("equal", adjustable="datalim")
    save_figure(figure, path, dpi=110)
    return path


def _temporal_scaling(path: Path, shape: LasaShape, config: DmpLasaStudyConfig) -> Path:
    dmp, _ = _gallery_dmp(shape, config)
    figure = Figure(figsize=(6, 3.6), layout="constrained")
    axis = figure.subplots()
    for factor in (0.5, 1.0, 2.0):
        rollout = dmp.rollout(duration=factor * dmp.duration, num_steps=500)
        axis.plot(rollout.times[0], rollout.positions[0, :, 0], label=f"tau x {factor:g}")
    axis.set_xlabel("time [s]")
    axis.set_ylabel("x")
    axis.set_title(f"{shape.name}: temporal scaling (same path, stretched time)")
    axis.legend()
    save_figure(figure, path, dpi=110)
    return path


def _perturbation(path: Path, shape: LasaShape, config: DmpLasaStudyConfig) -> Path:
    dmp, demo = _gallery_dmp(shape, config)
    steps = 600
    hold = range(steps // 5, steps // 5 + steps // 6)
    held: dict[str, np.ndarray] = {}

    def actual(desired: np.ndarray, step: int) -> np.ndarray:
        if step in hold:
            if "at" not in held:
                held["at"] = desired.copy()
            return held["at"]
        return desired

    figure = Figure(figsize=(10, 4), layout="constrained")
    left, right = figure.subplots(1, 2)
    left.plot(demo[:, 0], demo[:, 1], color="0.7", linewidth=3, label="demonstration")
    for gain, label in ((0.0, "no phase stopping"), (1e5, "phase stopping")):
        held.clear()
        rollout = dmp.rollout(num_steps=steps, extra_time=0.3, actual=actual,
                              phase_stop_gain=gain)
        left.plot(rollout.positions[0, :, 0], rollout.positions[0, :, 1], label=label)
        right.plot(rollout.times[0], rollout.phase[0], label=label)
    left.set_title(f"{shape.name}: arm held still for {len(hold)} steps")
    left.set_xlabel("x")
    left.set_ylabel("y")
    left.legend(fontsize=8)
    left.set_aspect("equal", adjustable="datalim")
    right.set_xlabel("time [s]")
    right.set_ylabel("phase s")
    right.set_title("the phase waits while the arm is held")
    right.legend(fontsize=8)
    save_figure(figure, path, dpi=110)
    return path


def _obstacles(path: Path, shape: LasaShape, config: DmpLasaStudyConfig) -> Path:
    dmp, demo = _gallery_dmp(shape, config)
    obstacle = demo[demo.shape[0] // 2] + 0.5  # right next to the demonstrated path
    coupling = obstacle_avoidance(obstacle, gain=1000.0, beta=3.0)
    free = dmp.rollout(num_steps=600, extra_time=0.5).positions[0]
    avoided = dmp.rollout(num_steps=600, extra_time=0.5, coupling=coupling).positions[0]
    # 3-D: the shape lifted onto a rising ramp, obstacle next to the path
    lift = np.linspace(0.0, 1.0, demo.shape[0]) ** 2 * 0.3 * np.ptp(demo)
    demo3 = np.column_stack([demo, lift])
    dmp3 = fit(demo3, shape.times[0], config.dmp)
    obstacle3 = demo3[demo3.shape[0] // 2] + 0.5
    coupling3 = obstacle_avoidance(obstacle3, gain=1000.0, beta=3.0)
    free3 = dmp3.rollout(num_steps=600, extra_time=0.5).positions[0]
    avoided3 = dmp3.rollout(num_steps=600, extra_time=0.5, coupling=coupling3).positions[0]
    figure = Figure(figsize=(10, 4.5), layout="constrained")
    left = figure.add_subplot(1, 2, 1)
    right = figure.add_subplot(1, 2, 2, projection="3d")
    gap = float(np.linalg.norm(free - obstacle, axis=1).min())
    avoided_gap = float(np.linalg.norm(avoided - obstacle, axis=1).min())
    left.plot(free[:, 0], free[:, 1], label=f"without coupling (closest {gap:.1f})")
    left.plot(avoided[:, 0], avoided[:, 1],
              label=f"with obstacle coupling (closest {avoided_gap:.1f})")
    left.plot(*obstacle, marker="o", markersize=10, color="tab:red", label="obstacle")
    left.set_aspect("equal", adjustable="datalim")
    left.legend(fontsize=8)
    left.set_title("2-D")
    left.set_xlabel("x")
    left.set_ylabel("y")
    right.plot(free3[:, 0], free3[:, 1], free3[:, 2], label="without coupling")
    right.plot(avoided3[:, 0], avoided3[:, 1], avoided3[:, 2], label="with coupling")
    right.scatter(*obstacle3, s=60, color="tab:red")
    right.set_title("3-D")
    right.set_xlabel("x")
    right.set_ylabel("y")
    right.set_zlabel("z")
    figure.suptitle(f"{shape.name}: obstacle avoidance (Pastor et al. 2009 coupling term)")
    save_figure(figure, path, dpi=110)
    return path


def _arm(path: Path, shape: LasaShape, config: DmpLasaStudyConfig) -> tuple[Path, dict[str, Any]]:
    """The shape drawn by the MuJoCo arm in a vertical plane: DMP -> IK -> computed torque."""
    from mimetic.dmp.execution import HOME, SimulatedArm, execute

    arm = SimulatedArm()
    home, _ = arm.forward_kinematics(HOME)
    positions, times = shape.positions[0], shape.times[0]
    scale = config.arm_size / float(np.ptp(positions, axis=0).max())
    planar = (positions - positions[-1]) * scale
    task = home + np.column_stack([np.zeros(len(planar)), planar[:, 0], planar[:, 1]])
    dmp = fit(task, times, config.dmp)
    initial = np.gradient(task, times, axis=0, edge_order=2)[0]
    rollout = integrate(dmp, start=dmp.start, goal=dmp.goal, duration=dmp.duration,
                        num_steps=times.size, start_velocity=initial)
    result = execute(rollout.positions[0], rollout.velocities[0], rollout.times[0], arm=arm)
    figure = Figure(figsize=(10, 4), layout="constrained")
    left, right = figure.subplots(1, 2)
    left.plot(result.desired[:, 1], result.desired[:, 2], color="0.6", linewidth=3,
              label="DMP x_d")
    left.plot(result.end_effector[:, 1], result.end_effector[:, 2], color="tab:blue",
              linewidth=1, label="arm end effector")
    left.set_aspect("equal", adjustable="datalim")
    left.set_xlabel("y [m]")
    left.set_ylabel("z [m]")
    left.legend(fontsize=8)
    left.set_title(f"{shape.name} drawn by the simulated arm")
    right.plot(result.times, 1000 * result.errors)
    right.set_xlabel("time [s]")
    right.set_ylabel("||x - x_d|| [mm]")
    right.set_title("tracking error (damped least-squares IK + computed torque)")
    save_figure(figure, path, dpi=110)
    return path, {"shape": shape.name, "size_m": config.arm_size,
                  "max_error_m": result.max_error, "rms_error_m": result.rms_error,
                  "steps": int(result.times.size)}


def _promp_figure(path: Path, shape: LasaShape, config: DmpLasaStudyConfig,
                  seed: np.random.SeedSequence) -> Path:
    """The gallery shape's ProMP: the distribution with samples (15 per panel, each panel's
    drawn from the same stream ``seed``, so the panels differ by their conditioning only),
    conditioned on a via-point, and conditioned on a new goal."""
    promp, _ = promp_shape(shape, config)
    mean, covariance = promp.distribution(200)
    extent = float(np.ptp(mean, axis=0).max())
    spread = np.sqrt(covariance[100, [0, 1], [0, 1]])
    via = mean[100] + 1.5 * spread * np.array([-1.0, 1.0])
    start, goal = _promp_start_and_goal(shape, mean, extent)
    panels = [("learned from 7 demonstrations", promp, None),
              ("via-point at z = 0.5 (1.5 sd off the mean)", promp.condition(0.5, via), via),
              ("new start (1.5 sd of the starts)", promp.condition_start(start), start),
              ("new goal: an extrapolation (every\ndemonstration ends at the origin)",
               promp.condition_goal(goal), goal)]
    figure = Figure(figsize=(17, 4.6), layout="constrained")
    axes = figure.subplots(1, 4)
    for axis, (title, model, point) in zip(axes, panels, strict=True):
        for demo in shape.positions:
            axis.plot(demo[:, 0], demo[:, 1], color="0.75", linewidth=2.0)
        for sample in model.sample(15, seed=numpy_generator(seed), num_steps=200):
            axis.plot(sample[:, 0], sample[:, 1], color="tab:blue", linewidth=0.6, alpha=0.6)
        centre, covariance = model.distribution(200)
        for index in range(0, 200, 10):  # 95% ellipses along the path
            values, vectors = np.linalg.eigh(covariance[index])
            angle = np.linspace(0, 2 * np.pi, 40)
            ring = (vectors @ (np.sqrt(np.maximum(values, 0) * CHI2_2D_95)[:, None]
                               * np.stack([np.cos(angle), np.sin(angle)]))).T + centre[index]
            axis.plot(ring[:, 0], ring[:, 1], color="tab:orange", linewidth=0.5)
        axis.plot(centre[:, 0], centre[:, 1], color="black", linewidth=1.5, label="mean")
        if point is not None:
            axis.plot(*point, marker="*", markersize=14, color="tab:red", label="condition")
        axis.set_title(title, fontsize=10)
        axis.set_xlabel("x")
        axis.set_aspect("equal", adjustable="datalim")
    axes[0].set_ylabel("y")
    axes[0].legend(fontsize=8)
    figure.suptitle(f"{shape.name}: ProMP (Paraschos et al. 2013); grey demonstrations, blue "
                    "samples, orange 95% regions")
    save_figure(figure, path, dpi=100)
    return path
