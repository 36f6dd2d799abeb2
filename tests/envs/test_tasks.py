"""Imitation tasks: per-step costs with absorbing ends, and the 0-1 mistake."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.envs.tasks import TASKS, episode_costs, imitation_task, mistakes


def test_episode_costs_fill_the_steps_after_a_termination() -> None:
    np.testing.assert_array_equal(episode_costs(np.array([0, 1, 0]), True, 1.0, 6),
                                  [0, 1, 0, 1, 1, 1])
    np.testing.assert_array_equal(episode_costs(np.array([0, 1, 0]), True, 0.0, 5),
                                  [0, 1, 0, 0, 0])
    np.testing.assert_array_equal(episode_costs(np.array([1, 0, 0, 1]), False, 1.0, 2), [1, 0])
    with pytest.raises(ValueError, match="did not terminate"):
        episode_costs(np.array([0, 0]), False, 1.0, 4)


def test_a_mistake_is_any_component_off_by_more_than_the_tolerance() -> None:
    actions = np.array([[0.0, 0.0], [0.05, 0.0], [0.0, -0.3]])
    labels = np.zeros((3, 2))
    np.testing.assert_array_equal(mistakes(actions, labels, 0.1), [0, 0, 1])
    with pytest.raises(ValueError, match="shape"):
        mistakes(actions, np.zeros((3, 3)), 0.1)


def test_every_task_is_named_and_unknown_names_are_refused() -> None:
    assert set(TASKS) == {"lane-keeping", "reacher", "carracing"}
    task = imitation_task("lane-keeping")
    assert task.name == "lane-keeping" and len(task.lock_actions) == 2
    with pytest.raises(ValueError, match="env: expected one of"):
        imitation_task("pong")
