"""A DMP used through the policy interface."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.dmp.discrete import DMPConfig, fit
from mimetic.dmp.policy import DMPPolicy
from mimetic.policies.base import Policy

TIMES = np.linspace(0.0, 1.0, 200)
BLEND = 10 * TIMES**3 - 15 * TIMES**4 + 6 * TIMES**5
DEMO = np.stack([BLEND, 2 * BLEND - np.sin(np.pi * BLEND)], axis=1)


def test_open_loop_policy_steps_match_the_rollout() -> None:
    dmp = fit(DEMO, TIMES)
    policy = DMPPolicy(dmp, dt=dmp.duration / (TIMES.size - 1), closed_loop=False)
    assert isinstance(policy, Policy)
    position = dmp.start.copy()
    path = [position.copy()]
    for _ in range(TIMES.size - 1):
        position = position + policy.act(position)
        path.append(position.copy())
    np.testing.assert_allclose(np.array(path), dmp.rollout(num_steps=TIMES.size).positions[0],
                               atol=1e-12)


def test_closed_loop_policy_reaches_the_goal_despite_a_push_and_resets() -> None:
    dmp = fit(DEMO, TIMES, DMPConfig(formulation="hoffmann2009"))
    policy = DMPPolicy(dmp, dt=0.005)
    for _ in range(2):  # the second episode checks reset()
        policy.reset()
        position = dmp.start.copy()
        for step in range(600):
            position = position + policy.act(position)
            if step == 60:
                position = position + np.array([0.3, -0.3])
        np.testing.assert_allclose(position, dmp.goal, atol=1e-2)
        assert policy.phase < 0.05


def test_policy_rejects_observations_of_the_wrong_shape() -> None:
    policy = DMPPolicy(fit(DEMO, TIMES), dt=0.01)
    with pytest.raises(ValueError, match=r"observation: expected a position of shape \(2,\)"):
        policy.act(np.zeros(3))
    with pytest.raises(ValueError, match="dt: expected > 0"):
        DMPPolicy(fit(DEMO, TIMES), dt=0.0)
