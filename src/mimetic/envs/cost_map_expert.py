"""The cost-map expert: trajectory optimisation on the hidden cost, replanned when pushed off.

From a position ``p_0`` and ``T`` remaining steps the expert minimises the cost it will pay,
``J(a) = sum_{t=1}^{T} c(p_t)`` with ``p_t = p_0 + dt v_max sum_{s<t} a_s``, over the action
sequence inside the action box ``[-1, 1]^{T x 2}`` (L-BFGS-B with the exact gradient
``dJ/da_s = dt v_max sum_{t>s} grad c(p_t)``). The map's hills make ``J`` non-convex, so it
starts from the straight line and from detours on either side of every hill and keeps the
best. It then follows its plan and replans whenever the position it reaches differs from the
planned one by more than ``replan_tolerance`` (a perturbation): the recovery that
``mimetic check-expert``-style checks look for.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import minimize

from mimetic.envs.cost_map import CostMapConfig, position_cost, position_cost_gradient


def plan_cost(config: CostMapConfig, start: np.ndarray, actions: np.ndarray
              ) -> tuple[float, np.ndarray]:
    """``J(a)`` and ``dJ/da`` for actions ``(T, 2)`` inside the box (walls ignored)."""
    positions = np.asarray(start, np.float64) + config.step_length * np.cumsum(actions, axis=0)
    gradient = position_cost_gradient(config, positions)
    tail = np.cumsum(gradient[::-1], axis=0)[::-1]  # sum_{t >= s} grad c(p_t), p_t after a_s
    return float(position_cost(config, positions).sum()), config.step_length * tail


def _initial_guesses(config: CostMapConfig, start: np.ndarray, steps: int) -> list[np.ndarray]:
    goal = np.asarray(config.goal)
    vias = [None]
    for x, y, _, width in config.hills:
        centre = np.array([x, y])
        direction = goal - start
        normal = np.array([-direction[1], direction[0]]) / max(np.linalg.norm(direction), 1e-9)
        vias += [centre + 2.5 * width * normal, centre - 2.5 * width * normal]
    guesses = []
    for via in vias:
        points = [start, goal] if via is None else [start, via, goal]
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        ratios = np.cumsum(lengths) / max(lengths.sum(), 1e-9)
        actions = np.zeros((steps, 2))
        travel = 0.0
        for t in range(steps):
            leg = int(np.searchsorted(ratios, travel / max(lengths.sum(), 1e-9), side="right"))
            leg = min(leg, len(points) - 2)
            direction = points[leg + 1] - points[leg]
            actions[t] = direction / max(np.abs(direction).max(), 1e-9)
            travel += config.step_length * float(np.linalg.norm(actions[t]))
        guesses.append(np.clip(actions, -1.0, 1.0))
    return guesses


def plan(config: CostMapConfig, start: np.ndarray, steps: int, iterations: int = 200
         ) -> np.ndarray:
    """The best action sequence ``(steps, 2)`` from ``start`` (see the module docstring)."""
    if steps < 1:
        raise ValueError(f"steps: expected >= 1, got {steps}")
    start = np.asarray(start, np.float64)
    best, best_cost = None, np.inf
    bounds = [(-1.0, 1.0)] * (2 * steps)
    for guess in _initial_guesses(config, start, steps):
        result = minimize(lambda flat: _flat(config, start, flat, steps), guess.ravel(),
                          jac=True, method="L-BFGS-B", bounds=bounds,
                          options={"maxiter": iterations})
        if result.fun < best_cost:
            best, best_cost = result.x.reshape(steps, 2), float(result.fun)
    assert best is not None
    return best


def _flat(config: CostMapConfig, start: np.ndarray, flat: np.ndarray, steps: int
          ) -> tuple[float, np.ndarray]:
    value, gradient = plan_cost(config, start, flat.reshape(steps, 2))
    return value, gradient.ravel()


class CostMapExpert:
    """Plans at the first step of an episode, follows the plan, replans when pushed off it.

    Args:
        config: the task's configuration (the expert knows the hidden cost).
        horizon: the episode length ``T``.
        replan_tolerance: replan when the position is this far from the planned one.
    """

    def __init__(self, config: CostMapConfig, horizon: int, replan_tolerance: float = 1e-3
                 ) -> None:
        self.config = config
        self.horizon = horizon
        self.replan_tolerance = replan_tolerance
        self._plan: np.ndarray | None = None
        self._expected: np.ndarray | None = None
        self._step = 0
        self.replans = 0

    def reset(self) -> None:
        self._plan, self._expected, self._step = None, None, 0

    def label(self, observation: Any, env: Any = None) -> np.ndarray:
        position = np.asarray(observation, np.float64)[:2]
        remaining = max(self.horizon - self._step, 1)
        off = (self._expected is not None and
               float(np.abs(position - self._expected).max()) > self.replan_tolerance)
        if self._plan is None or off or len(self._plan) == 0:
            if self._plan is not None:
                self.replans += 1
            self._plan = plan(self.config, position, remaining)
        action = np.clip(self._plan[0], -1.0, 1.0)
        self._plan = self._plan[1:]
        self._expected = np.clip(position + self.config.step_length * action, -1.0, 1.0)
        self._step += 1
        return action.astype(np.float32)

    __call__ = label
