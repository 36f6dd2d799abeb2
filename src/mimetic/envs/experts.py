"""Experts that can be queried at any state, for behaviour cloning and DAgger.

An :class:`Expert` maps the environment's current observation (and, for privileged experts,
the simulator itself) to the action it would take. Here: an inverse-kinematics + PD expert
for Gymnasium's MuJoCo ``Reacher-v5`` (cheap, for fast tests), and :class:`CallableExpert`,
a hook that turns any function -- a script, a keyboard or a person -- into DAgger's expert.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Expert(Protocol):
    """``label(observation, env) -> action``: the expert's action in the current state."""

    def label(self, observation: Any, env: Any = None) -> Any: ...


class CallableExpert:
    """Wrap ``function(observation) -> action`` (e.g. a person at a keyboard) as an expert."""

    def __init__(self, function: Callable[[Any], Any]) -> None:
        self.function = function

    def label(self, observation: Any, env: Any = None) -> Any:
        del env
        return self.function(observation)


class ReacherExpert:
    """Reacher-v5: analytic two-link inverse kinematics for the target, then a PD torque.

    Observation layout of Reacher-v5 (10-D): ``cos q (2), sin q (2), target (2),
    q' (2), fingertip - target (2)``. Link lengths 0.1 and 0.11 (the MJCF).

    Args:
        kp, kd: PD gains on joint angle and velocity; actions are clipped to [-1, 1].
    """

    LINKS = (0.1, 0.11)

    def __init__(self, kp: float = 0.5, kd: float = 0.1) -> None:
        self.kp, self.kd = kp, kd

    def joint_targets(self, target: np.ndarray, elbow_up: np.ndarray) -> np.ndarray:
        """``(2,)`` joint angles putting the fingertip on ``target`` (closest elbow branch)."""
        l1, l2 = self.LINKS
        distance2 = float(np.clip(target @ target, 1e-8, (l1 + l2) ** 2 * 0.999))
        cos_elbow = np.clip((distance2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
        solutions = []
        for sign in (1.0, -1.0):
            elbow = sign * np.arccos(cos_elbow)
            shoulder = np.arctan2(target[1], target[0]) - np.arctan2(
                l2 * np.sin(elbow), l1 + l2 * np.cos(elbow))
            solutions.append(np.array([shoulder, elbow]))
        # choose the branch nearer the current configuration (wrapped angles)
        def gap(solution: np.ndarray) -> float:
            return float(np.sum(np.angle(np.exp(1j * (solution - elbow_up))) ** 2))
        return min(solutions, key=gap)

    def __call__(self, observation: Any) -> np.ndarray:
        """The expert as a policy (picklable, for worker processes)."""
        return self.label(observation)

    def label(self, observation: Any, env: Any = None) -> np.ndarray:
        del env
        obs = np.asarray(observation, dtype=np.float64)
        if obs.shape != (10,):
            raise ValueError(f"observation: expected Reacher-v5's (10,) vector, got {obs.shape}")
        q = np.arctan2(obs[2:4], obs[0:2])
        velocity = obs[6:8]
        desired = self.joint_targets(obs[4:6], q)
        error = np.angle(np.exp(1j * (desired - q)))
        return np.clip(self.kp * error - self.kd * velocity, -1.0, 1.0).astype(np.float32)
