"""A Gymnasium environment for any :class:`~mimetic.tabular.mdp.TabularMDP`.

The environment follows the MDP's reward conventions exactly, so the undiscounted return of an
episode is a sample of :func:`~mimetic.tabular.planning.policy_value` when ``discount = 1``::

    step t (t = 0 .. T-1):  s_t --a_t--> s_{t+1}
    reward r_t = R(s_t)                     (the state where the action is taken)
               + R(s_{t+1})                 if s_{t+1} is terminal and t + 1 < T
    terminated = s_{t+1} is terminal
    truncated  = t + 1 == T and not terminated

A terminal state's reward is collected once, on entry, unless the entry is the last of the
``T`` decision steps: like the planners, the state ``s_T`` after the horizon earns nothing.
The environment does not discount; ``gamma`` stays the learner's business. (With ``gamma < 1``
the planners discount a terminal reward by one step more than the step that enters it, while
this environment, like :func:`~mimetic.tabular.sampling.sample_trajectories`, adds it to that
step's reward.)
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.objectworld import objectworld
from mimetic.tabular.sampling import sample_from_rows, sample_next_states

MAX_IMAGE_PIXELS = 512
"""Cells are drawn with ``512 // max(rows, cols)`` pixels (at most 16, at least 1) per side."""
AGENT_COLOUR = np.array([220, 30, 30], dtype=np.uint8)


class TabularMDPEnv(gymnasium.Env[np.int64, np.int64]):
    """A :class:`TabularMDP` as a Gymnasium environment with its hidden true reward.

    Observations are state indices (``Discrete(S)``, as ``np.int64``), actions are
    ``Discrete(A)`` (Python or NumPy integers).

    Args:
        mdp: the MDP; it must have a true reward, and its initial distribution must put no mass
            on terminal states (an episode needs at least one step).
        render_mode: ``None`` or ``"rgb_array"`` (needs ``mdp.layout``): an ``(H, W, 3)``
            uint8 image of the grid, cells shaded from dark (lowest reward) to light (highest),
            the agent in red.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012 (gymnasium API)

    def __init__(self, mdp: TabularMDP, render_mode: str | None = None) -> None:
        if mdp.reward is None:
            raise ValueError(f"mdp.reward: the environment needs the MDP's true reward; "
                             f"{mdp.name!r} has None")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: expected None or one of "
                             f"{self.metadata['render_modes']}, got {render_mode!r}")
        if render_mode == "rgb_array" and mdp.layout is None:
            raise ValueError(f"render_mode: 'rgb_array' draws a grid and needs mdp.layout; "
                             f"{mdp.name!r} has none")
        starts_terminal = mdp.terminal_mask & (mdp.initial_distribution > 0)
        if np.any(starts_terminal):
            raise ValueError(f"mdp.initial_distribution: puts mass on terminal state "
                             f"{int(np.flatnonzero(starts_terminal)[0])}; an episode needs at "
                             "least one step")
        self.mdp = mdp
        self.reward: np.ndarray = mdp.reward
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(mdp.num_states)
        self.action_space = spaces.Discrete(mdp.num_actions)
        self._state: int | None = None
        self._steps = 0
        self._done = True

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.int64, dict[str, Any]]:
        """Draw ``s_0 ~ p_0`` with ``self.np_random`` (seeded by ``seed``)."""
        super().reset(seed=seed)
        self._state = int(sample_from_rows(self.mdp.initial_distribution[None, :],
                                           self.np_random)[0])
        self._steps = 0
        self._done = False
        return np.int64(self._state), {}

    def step(self, action: int | np.integer) -> tuple[np.int64, float, bool, bool,
                                                      dict[str, Any]]:
        """Take ``action`` in the current state; see the module docstring for the reward."""
        if not self.action_space.contains(action):
            raise ValueError(f"action: expected an integer in [0, {self.mdp.num_actions}), "
                             f"got {action!r}")
        if self._state is None or self._done:
            raise RuntimeError("step: the episode is over (or never began); call reset()")
        state = self._state
        next_state = int(sample_next_states(self.mdp, np.array([state]),
                                            np.array([int(action)]), self.np_random)[0])
        self._steps += 1
        horizon = self.mdp.horizon
        out_of_time = horizon is not None and self._steps >= horizon
        terminated = bool(self.mdp.terminal_mask[next_state])
        truncated = out_of_time and not terminated
        reward = float(self.reward[state])
        if terminated and not out_of_time:
            reward += float(self.reward[next_state])
        self._state = next_state
        self._done = terminated or truncated
        return np.int64(next_state), reward, terminated, truncated, {}

    def render(self) -> np.ndarray | None:
        """The ``(H, W, 3)`` uint8 frame in ``"rgb_array"`` mode; ``None`` without a mode."""
        if self.render_mode is None:
            return None
        assert self.mdp.layout is not None  # checked at construction
        return grid_image(self.reward, self.mdp.layout, self._state)


def grid_image(reward: np.ndarray, layout: tuple[int, int], agent: int | None) -> np.ndarray:
    """``(rows * c, cols * c, 3)`` uint8 picture of ``reward`` on the grid, agent in red.

    ``c = clip(512 // max(rows, cols), 1, 16)`` pixels per cell side.
    """
    rows, cols = layout
    cell = int(np.clip(MAX_IMAGE_PIXELS // max(rows, cols), 1, 16))
    span = float(reward.max() - reward.min())
    shade = (reward - reward.min()) / span if span > 0 else np.full(reward.shape, 0.5)
    grey = (40 + 190 * shade).astype(np.uint8).reshape(rows, cols)
    image = np.repeat(np.repeat(grey, cell, axis=0), cell, axis=1)
    image = np.repeat(image[:, :, None], 3, axis=2)
    if agent is not None:
        row, col = divmod(agent, cols)
        margin = cell // 4
        image[row * cell + margin:(row + 1) * cell - margin,
              col * cell + margin:(col + 1) * cell - margin] = AGENT_COLOUR
    return image


def make_gridworld_env(render_mode: str | None = None, **kwargs: Any) -> TabularMDPEnv:
    """A :func:`~mimetic.tabular.gridworld.gridworld` environment; ``kwargs`` go to the
    builder (``GridWorldConfig`` fields)."""
    return TabularMDPEnv(gridworld(**kwargs), render_mode=render_mode)


def make_objectworld_env(render_mode: str | None = None, **kwargs: Any) -> TabularMDPEnv:
    """A :func:`~mimetic.tabular.objectworld.objectworld` environment; ``kwargs`` go to the
    builder (``ObjectWorldConfig`` fields)."""
    return TabularMDPEnv(objectworld(**kwargs), render_mode=render_mode)
