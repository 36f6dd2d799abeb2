"""A DMP as a policy: a deterministic, time-dependent policy (the canonical system's phase is its
clock; Ijspeert et al. 2013).

:class:`DMPPolicy` follows the small policy interface of :mod:`mimetic.policies.base`: ``reset()``
restarts the phase; ``act(observation)`` advances the DMP by one control step and returns the
desired displacement ``dx`` (the position part of the delta-pose action
``a = (dx, dy, dz, drx, dry, drz, gripper)`` of robosuite's ``OSC_POSE`` controller, see
:mod:`mimetic.envs.robosuite`). With ``closed_loop=True`` the observation (the measured
position) replaces the DMP's own state before each step, so perturbations are absorbed by the
attractor.
"""

from __future__ import annotations

import numpy as np

from mimetic.dmp.discrete import (
    DMP,
    basis_centres,
    basis_widths,
    check_finite,
    forcing_drive,
    forcing_features,
    spring_damper_ramp,
    spring_damper_transition,
    transformation_drive,
    transformation_step,
)


class DMPPolicy:
    """Step a DMP at a fixed control period.

    Args:
        dmp: the movement primitive.
        dt: control period in seconds.
        goal: goal for this episode (default ``dmp.goal``); start is the first observation
            in closed loop, else ``dmp.start``.
        closed_loop: feed the observed position back into the DMP state.
    """

    def __init__(self, dmp: DMP, dt: float, goal: np.ndarray | None = None,
                 closed_loop: bool = True) -> None:
        if not dt > 0 or not np.isfinite(dt):
            raise ValueError(f"dt: expected > 0 and finite, got {dt}")
        self.dmp = dmp
        self.dt = float(dt)
        self.goal = check_finite("goal", dmp.goal if goal is None else goal).copy()
        if self.goal.shape != (dmp.dims,):
            raise ValueError(f"goal: expected shape ({dmp.dims},), got {self.goal.shape}")
        self.closed_loop = closed_loop
        self._transition = spring_damper_transition(dmp.config, self.dt / dmp.duration)
        self._ramp = spring_damper_ramp(dmp.config, self.dt / dmp.duration)
        self._centres = basis_centres(dmp.config)
        self._widths = basis_widths(dmp.config, self._centres)
        self.reset()

    def reset(self, *, seed: int | None = None) -> None:
        del seed  # deterministic
        self._x: np.ndarray | None = None
        self._v = np.zeros((1, self.dmp.dims))
        self._s = np.ones(1)
        self._start = self.dmp.start[None, :]

    @property
    def phase(self) -> float:
        return float(self._s[0])

    def act(self, observation: np.ndarray) -> np.ndarray:
        """Desired displacement ``(D,)`` for this control step from position ``observation``."""
        measured = check_finite("observation", observation).reshape(1, -1)
        if measured.shape[1] != self.dmp.dims:
            raise ValueError(f"observation: expected a position of shape ({self.dmp.dims},), "
                             f"got {np.shape(observation)}")
        if self._x is None:
            self._x = measured.copy() if self.closed_loop else self._start.copy()
            self._start = self._x.copy()
        elif self.closed_loop:
            self._x = measured.copy()
        tau, config = self.dmp.duration, self.dmp.config
        span = self.goal[None, :] - self._start
        following = self._s * np.exp(-config.alpha * self.dt / tau)
        forcing = forcing_features(self._s, self._centres, self._widths) @ self.dmp.weights.T
        upcoming = forcing_features(following, self._centres, self._widths) @ self.dmp.weights.T
        speed = (None if self.dmp.goal_velocity is None
                 else tau * self.dmp.goal_velocity[None, :])
        drive = transformation_drive(config, self._x, self._v, self._s, forcing, span,
                                     self.goal[None, :], speed)
        change = (forcing_drive(config, following, upcoming, span, speed)
                  - forcing_drive(config, self._s, forcing, span, speed))  # the linear hold
        moved, self._v = transformation_step(config, self._x, self._v, drive,
                                             self._transition, change, self._ramp)
        step = moved - self._x
        self._s = following
        self._x = moved
        return step[0]
