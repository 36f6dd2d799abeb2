"""Rhythmic (periodic) Dynamic Movement Primitives (Ijspeert, Nakanishi, Hoffmann, Pastor &
Schaal 2013, "Dynamical movement primitives: learning attractor models for motor behaviors",
Neural Computation, Sec. 2.2), learned from one period of a demonstration.

Symbols and their names here (``D`` dimensions, ``N`` basis functions)::

    tau phi' = 1                                   canonical system: phase phi in radians,
                                                   period P = 2 pi tau
    tau v' = K (g - x) - D v + r f(phi)            transformation system
    tau x' = v
    f(phi) = sum_i w_i psi_i(phi) / sum_i psi_i(phi),  psi_i = exp(h (cos(phi - c_i) - 1))

    g -> anchor (the centre the oscillation is about; the demonstration's mean),
    r -> amplitude (scale of the learned oscillation, 1 as demonstrated), K -> stiffness,
    D -> damping (default 2 sqrt(K)), c_i -> centres (evenly spaced on [0, 2 pi)),
    h -> width (von Mises concentration), w_i -> weights[:, i], tau -> period / (2 pi)

Learning: ``f_target = tau^2 x'' - K (g - x) + D tau x'`` over one period (velocities and
accelerations by periodic central differences), and ``w`` by ridge regression. The system
converges to a limit cycle from any start: a rollout started at rest joins the learned
oscillation after a transient of a few ``1 / sqrt(K)`` (in units of ``tau``).

Integration is the exact spring-damper step with the forcing term linear over each step (as
:func:`mimetic.dmp.discrete.integrate`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mimetic.dmp.discrete import (
    DMPConfig,
    check_demonstration,
    check_finite,
    spring_damper_ramp,
    spring_damper_transition,
    transformation_step,
)


@dataclass(frozen=True)
class RhythmicDMPConfig:
    """Settings of a rhythmic DMP."""

    num_basis: int = 50
    """Von Mises basis functions N per dimension."""
    stiffness: float = 150.0
    """Spring constant K."""
    damping: float | None = None
    """Damping D; None for critical damping 2 sqrt(K)."""
    width: float | None = None
    """Von Mises concentration h of each basis; None: 2.5 N (neighbours overlap at about
    exp(-2.5 (1 - cos(2 pi / N))) ~ 0.7 for large N)."""
    regularization: float = 1e-8
    """Ridge penalty of the weight regression (relative to the basis energy)."""

    def __post_init__(self) -> None:
        if self.num_basis < 2:
            raise ValueError(f"num_basis: expected >= 2, got {self.num_basis}")
        if not self.stiffness > 0:
            raise ValueError(f"stiffness: expected > 0, got {self.stiffness}")
        if self.damping is not None and self.damping < 0:
            raise ValueError(f"damping: expected >= 0 or None, got {self.damping}")
        if self.width is not None and not self.width > 0:
            raise ValueError(f"width: expected > 0 or None, got {self.width}")
        if self.regularization < 0:
            raise ValueError(f"regularization: expected >= 0, got {self.regularization}")

    @property
    def spring(self) -> DMPConfig:
        """The spring-damper part as a :class:`DMPConfig` (for the shared integrator)."""
        return DMPConfig(num_basis=1, stiffness=self.stiffness, damping=self.damping,
                         formulation="plain")

    @property
    def width_value(self) -> float:
        return 2.5 * self.num_basis if self.width is None else self.width


def rhythmic_features(phase: np.ndarray, config: RhythmicDMPConfig) -> np.ndarray:
    """``(..., N)`` normalised von Mises basis ``psi_i(phi) / sum_j psi_j(phi)``."""
    centres = np.linspace(0.0, 2.0 * np.pi, config.num_basis, endpoint=False)
    psi = np.exp(config.width_value * (np.cos(np.asarray(phase)[..., None] - centres) - 1.0))
    return psi / psi.sum(axis=-1, keepdims=True)


@dataclass(frozen=True, eq=False)
class RhythmicDMP:
    """A learned rhythmic DMP for D dimensions.

    Attributes:
        weights: (D, N); anchor: (D,) g; period: P seconds; config: its settings.
    """

    weights: np.ndarray
    anchor: np.ndarray
    period: float
    config: RhythmicDMPConfig = field(default_factory=RhythmicDMPConfig)

    def __post_init__(self) -> None:
        weights = check_finite("weights", self.weights).copy()
        if weights.ndim != 2 or weights.shape[1] != self.config.num_basis:
            raise ValueError(f"weights: expected shape (D, {self.config.num_basis}), got "
                             f"{weights.shape}")
        anchor = check_finite("anchor", self.anchor).copy()
        if anchor.shape != (weights.shape[0],):
            raise ValueError(f"anchor: expected shape ({weights.shape[0]},), got "
                             f"{anchor.shape}")
        if not self.period > 0 or not np.isfinite(self.period):
            raise ValueError(f"period: expected a finite value > 0, got {self.period}")
        for array in (weights, anchor):
            array.setflags(write=False)
        object.__setattr__(self, "weights", weights)
        object.__setattr__(self, "anchor", anchor)
        object.__setattr__(self, "period", float(self.period))

    @property
    def dims(self) -> int:
        return int(self.weights.shape[0])

    def rollout(self, *, periods: float = 3.0, steps_per_period: int = 200,
                start: np.ndarray | None = None, start_velocity: np.ndarray | None = None,
                anchor: np.ndarray | None = None, amplitude: float | np.ndarray = 1.0,
                period: float | None = None, phase: float = 0.0) -> RhythmicRollout:
        """Integrate for ``periods`` periods (see :func:`integrate_rhythmic`)."""
        return integrate_rhythmic(self, periods=periods, steps_per_period=steps_per_period,
                                  start=start, start_velocity=start_velocity, anchor=anchor,
                                  amplitude=amplitude, period=period, phase=phase)


@dataclass(frozen=True)
class RhythmicRollout:
    """times (T,), positions and velocities (T, D), phase (T,) in radians."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    phase: np.ndarray


def fit_rhythmic(positions: np.ndarray, times: np.ndarray,
                 config: RhythmicDMPConfig | None = None) -> RhythmicDMP:
    """Learn a rhythmic DMP from one period: ``(T, D)`` positions at ``(T,)`` evenly spaced
    times, the sample after the last being the first again (``times[-1] + dt`` is one
    period after ``times[0]``)."""
    config = config or RhythmicDMPConfig()
    positions, times = check_demonstration(positions, times, config.num_basis)
    steps = np.diff(times)
    if steps.size < 3 or not np.allclose(steps, steps[0], rtol=1e-6):
        raise ValueError("times: expected at least 4 evenly spaced, increasing time stamps "
                         "(resample one period onto a uniform grid)")
    dt = float(steps[0])
    period = dt * positions.shape[0]
    tau = period / (2.0 * np.pi)
    velocity = (np.roll(positions, -1, axis=0) - np.roll(positions, 1, axis=0)) / (2 * dt)
    acceleration = (np.roll(positions, -1, axis=0) - 2 * positions
                    + np.roll(positions, 1, axis=0)) / dt**2
    anchor = positions.mean(axis=0)
    spring = config.spring
    target = (tau**2 * acceleration - spring.stiffness * (anchor - positions)
              + spring.damping_value * tau * velocity)
    phase = 2.0 * np.pi * (times - times[0]) / period
    features = rhythmic_features(phase, config)
    gram = features.T @ features
    ridge = config.regularization * max(float(np.trace(gram)) / config.num_basis, 1e-300)
    weights = np.linalg.solve(gram + ridge * np.eye(config.num_basis), features.T @ target).T
    return RhythmicDMP(weights=weights, anchor=anchor, period=period, config=config)


def integrate_rhythmic(dmp: RhythmicDMP, *, periods: float = 3.0, steps_per_period: int = 200,
                       start: np.ndarray | None = None,
                       start_velocity: np.ndarray | None = None,
                       anchor: np.ndarray | None = None, amplitude: float | np.ndarray = 1.0,
                       period: float | None = None, phase: float = 0.0) -> RhythmicRollout:
    """Run the oscillator.

    Args:
        periods: how long, in periods; steps_per_period: integration steps per period.
        start, start_velocity: initial ``x`` and ``x'`` (default: at the anchor, at rest).
        anchor: ``g`` (default: the demonstrated one); amplitude: ``r`` (scalar or ``(D,)``).
        period: ``P`` seconds (default: the demonstrated one); phase: initial ``phi``.
    """
    if not periods > 0 or steps_per_period < 4:
        raise ValueError(f"periods, steps_per_period: expected > 0 and >= 4, got {periods}, "
                         f"{steps_per_period}")
    goal = dmp.anchor if anchor is None else check_finite("anchor", anchor)
    scale = check_finite("amplitude", amplitude) * np.ones(dmp.dims)
    cycle = dmp.period if period is None else float(check_finite("period", period))
    if not cycle > 0:
        raise ValueError(f"period: expected > 0, got {cycle}")
    x = np.array(goal if start is None else check_finite("start", start), dtype=np.float64)
    for name, value in (("anchor", goal), ("start", x), ("amplitude", scale)):
        if np.shape(value) != (dmp.dims,):
            raise ValueError(f"{name}: expected shape ({dmp.dims},), got {np.shape(value)}")
    tau = cycle / (2.0 * np.pi)
    v = (np.zeros(dmp.dims) if start_velocity is None
         else check_finite("start_velocity", start_velocity) * tau)
    total = round(periods * steps_per_period) + 1
    fraction = 2.0 * np.pi / steps_per_period  # dt / tau
    phases = float(check_finite("phase", phase)) + fraction * np.arange(total + 1)
    forcing = scale * (rhythmic_features(phases, dmp.config) @ dmp.weights.T)  # (T + 1, D)
    spring = dmp.config.spring
    transition = spring_damper_transition(spring, fraction)
    ramp = spring_damper_ramp(spring, fraction)
    positions = np.empty((total, dmp.dims))
    velocities = np.empty_like(positions)
    x, v = x[None], v[None]
    for step in range(total):
        positions[step], velocities[step] = x[0], v[0] / tau
        drive = spring.stiffness * (goal - x) - spring.damping_value * v + forcing[step]
        x, v = transformation_step(spring, x, v, drive, transition,
                                   (forcing[step + 1] - forcing[step])[None], ramp)
    return RhythmicRollout(times=np.arange(total) * fraction * tau, positions=positions,
                           velocities=velocities, phase=phases[:total])
