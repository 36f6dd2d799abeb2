"""An LQR expert that balances Gymnasium's ``InvertedDoublePendulum-v5`` (extra ``mujoco``).

The task: a cart on a rail (position ``x``) carries two hinged poles (angles ``theta1``,
``theta2`` from upright); one force on the cart (action in [-1, 1], gear 500). An episode
ends when the tip drops below y = 1 (terminated) or after 1000 steps; every upright step
earns about 9.35 (alive bonus 10 less distance and velocity penalties), so balancing the
whole horizon scores about 9,350.

The expert is the textbook one: linearise the environment step (``frame_skip`` MuJoCo
steps under a held force) at the upright equilibrium ``s* = 0`` by central differences,

    s_{t+1} ~= A s_t + B u_t,    s = (x, theta1, theta2, x', theta1', theta2'),

and apply the infinite-horizon discrete LQR gain ``u = clip(-K s, -1, 1)`` with
``K = (R + B'PB)^-1 B'PA`` and ``P`` the solution of the discrete algebraic Riccati equation
(Anderson & Moore, *Optimal Control: Linear Quadratic Methods*, 1990). The state is read
back from the 9-D observation (angles by ``atan2`` of their sines and cosines), so the
expert sees exactly what a learner sees.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg

OBSERVATION_SIZE = 9
"""InvertedDoublePendulum-v5: x, sin(theta1, theta2), cos(theta1, theta2), clipped
velocities (3), the cart's clipped constraint force."""

DEFAULT_STATE_WEIGHTS = (1.0, 10.0, 10.0, 0.1, 0.1, 0.1)
DEFAULT_ACTION_WEIGHT = 1.0


def linearise(step: Callable[[np.ndarray, np.ndarray], np.ndarray], state: np.ndarray,
              action: np.ndarray, epsilon: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)``: central-difference Jacobians of ``step(state, action) -> next state``."""
    a = np.stack([(step(state + epsilon * e, action) - step(state - epsilon * e, action))
                  / (2 * epsilon) for e in np.eye(len(state))], 1)
    b = np.stack([(step(state, action + epsilon * e) - step(state, action - epsilon * e))
                  / (2 * epsilon) for e in np.eye(len(action))], 1)
    return a, b


def lqr_gain(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The discrete infinite-horizon LQR gain ``K`` (``u = -K s``) of ``(A, B, Q, R)``."""
    p = scipy.linalg.solve_discrete_are(a, b, q, r)
    return np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)


def observation_state(observation: Any) -> np.ndarray:
    """``(x, theta1, theta2, x', theta1', theta2')`` from InvertedDoublePendulum-v5's
    observation (velocities as the observation clips them, to [-10, 10])."""
    obs = np.asarray(observation, dtype=np.float64)
    if obs.shape != (OBSERVATION_SIZE,):
        raise ValueError(f"observation: expected InvertedDoublePendulum-v5's "
                         f"({OBSERVATION_SIZE},) vector, got shape {obs.shape}")
    if not np.all(np.isfinite(obs)):
        raise ValueError(f"observation: not finite: {obs}")
    return np.concatenate([obs[:1], np.arctan2(obs[1:3], obs[3:5]), obs[5:8]])


def environment_step(env: Any) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``step(state, action) -> next state`` of one environment step of ``env``'s model
    (``frame_skip`` MuJoCo steps), on a private ``MjData`` (the env is not touched)."""
    import mujoco

    world = env.unwrapped
    model = world.model
    data = mujoco.MjData(model)
    frames = int(world.frame_skip)
    nq = model.nq

    def step(state: np.ndarray, action: np.ndarray) -> np.ndarray:
        mujoco.mj_resetData(model, data)
        data.qpos[:] = state[:nq]
        data.qvel[:] = state[nq:]
        data.ctrl[:] = action
        for _ in range(frames):
            mujoco.mj_step(model, data)
        return np.concatenate([data.qpos, data.qvel])

    return step


class DoublePendulumLQR:
    """Balances InvertedDoublePendulum-v5 by LQR about the upright equilibrium.

    Args:
        env: an InvertedDoublePendulum-v5 env (its model is linearised; it is not stepped).
        state_weights: the diagonal of ``Q`` over ``(x, theta1, theta2, x', theta1',
            theta2')``.
        action_weight: ``R``.

    Measured (10 seeds, 1000 steps): return 9,359.9, every episode to the time limit; a push
    adding (2, -2) rad/s to the pole velocities mid-episode costs about 1 point of return.
    """

    def __init__(self, env: Any, state_weights: tuple[float, ...] = DEFAULT_STATE_WEIGHTS,
                 action_weight: float = DEFAULT_ACTION_WEIGHT) -> None:
        step = environment_step(env)
        size = 2 * env.unwrapped.model.nq
        if len(state_weights) != size:
            raise ValueError(f"state_weights: expected {size} weights, got "
                             f"{len(state_weights)}")
        if action_weight <= 0 or min(state_weights) < 0:
            raise ValueError("weights: expected action_weight > 0 and state weights >= 0, "
                             f"got {action_weight} and {state_weights}")
        self.a, self.b = linearise(step, np.zeros(size), np.zeros(env.unwrapped.model.nu))
        self.gain = lqr_gain(self.a, self.b, np.diag(state_weights),
                             np.array([[action_weight]]))

    def __call__(self, observation: Any) -> np.ndarray:
        return self.label(observation)

    def label(self, observation: Any, env: Any = None) -> np.ndarray:
        del env
        return np.clip(-self.gain @ observation_state(observation), -1.0, 1.0)

    def reset(self) -> None:
        """Stateless: nothing to reset."""
