"""Collection rollouts with dict observations (several cameras + proprioception) and the
expert in the loop."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest

from mimetic.collection.rollouts import rollout
from mimetic.core.types import stack_observations


class CameraWorld(gymnasium.Env):  # type: ignore[type-arg]
    """A 1-D point observed through a tiny camera and its position; success at x >= 1."""

    observation_space = gymnasium.spaces.Dict({
        "camera": gymnasium.spaces.Box(0, 255, (4, 4, 3), np.uint8),
        "proprio": gymnasium.spaces.Box(-np.inf, np.inf, (1,), np.float64)})
    action_space = gymnasium.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def _observe(self) -> dict[str, np.ndarray]:
        image = np.full((4, 4, 3), int(np.clip(self.x * 100, 0, 255)), np.uint8)
        return {"camera": image, "proprio": np.array([self.x])}

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-0.5, 0.0))
        return self._observe(), {}

    def step(self, action: Any) -> Any:
        self.x += 0.25 * float(np.asarray(action).reshape(-1)[0])
        return self._observe(), -abs(1.0 - self.x), False, False, {"success": self.x >= 1.0}


class _Expert:
    def label(self, observation: Any, env: Any = None) -> np.ndarray:
        return np.array([0.5])


def test_stack_observations_of_dicts_and_arrays() -> None:
    stacked = stack_observations([{"a": np.zeros(2), "b": np.ones((3, 3))}] * 4)
    assert stacked["a"].shape == (4, 2) and stacked["b"].shape == (4, 3, 3)
    assert stack_observations([np.zeros(2)] * 3).shape == (3, 2)


def test_rollout_with_dict_observations_and_expert_labels() -> None:
    env = CameraWorld()
    episode = rollout(env, lambda o: np.array([1.0]), 8, seed=0,
                      expert=_Expert(), beta=0.0)
    observations = episode.trajectory.observations
    assert isinstance(observations, dict)
    assert observations["camera"].shape == (9, 4, 4, 3)
    assert observations["camera"].dtype == np.uint8
    assert episode.expert_actions is not None and episode.expert_actions.shape == (8, 1)
    np.testing.assert_array_equal(episode.expert_actions, 0.5)
    assert episode.success


def test_the_mixture_executes_the_expert_with_probability_beta() -> None:
    env = CameraWorld()
    always = rollout(env, lambda o: np.array([1.0]), 8, seed=0, expert=_Expert(), beta=1.0)
    np.testing.assert_array_equal(always.trajectory.actions, 0.5)
    with pytest.raises(ValueError, match="beta > 0 needs an expert"):
        rollout(env, lambda o: np.array([1.0]), 8, seed=0, beta=0.5)
