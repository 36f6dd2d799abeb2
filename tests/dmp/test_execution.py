"""Executing task-space DMPs on the simulated MuJoCo arm (the test extra installs MuJoCo)."""

from __future__ import annotations

import builtins
from typing import Any

import numpy as np
import pytest

from mimetic.dmp import execution
from mimetic.dmp.discrete import DMPConfig, fit
from mimetic.dmp.execution import HOME, ArmConfig, SimulatedArm, damped_least_squares, execute


def test_damped_least_squares_inverts_a_well_conditioned_jacobian() -> None:
    jacobian = np.array([[1.0, 0.0, 0.5], [0.0, 2.0, 0.0]])
    twist = np.array([0.3, -0.4])
    np.testing.assert_allclose(jacobian @ damped_least_squares(jacobian, twist, 1e-8), twist,
                               atol=1e-9)
    # near a singularity the damped step stays bounded
    singular = np.array([[1.0, 1.0], [1.0, 1.0 + 1e-9]])
    assert np.linalg.norm(damped_least_squares(singular, np.array([1.0, -1.0]), 0.05)) < 50


def test_inverse_kinematics_reaches_a_reachable_target() -> None:
    arm = SimulatedArm()
    start, _ = arm.forward_kinematics(HOME)
    target = start + np.array([-0.1, 0.15, 0.05])
    joints = arm.inverse_kinematics(target, HOME)
    np.testing.assert_allclose(arm.forward_kinematics(joints)[0], target, atol=1e-6)


def test_arm_tracks_a_smooth_dmp_path_within_a_few_millimetres() -> None:
    arm = SimulatedArm()
    start, _ = arm.forward_kinematics(HOME)
    times = np.linspace(0.0, 2.0, 400)
    u = 10 * (times / 2) ** 3 - 15 * (times / 2) ** 4 + 6 * (times / 2) ** 5
    path = start + np.stack([-0.15 * u, 0.25 * np.sin(np.pi * u), 0.1 * u], axis=1)
    rollout = fit(path, times, DMPConfig(formulation="hoffmann2009")).rollout(num_steps=400)
    result = execute(rollout.positions[0], rollout.velocities[0], rollout.times[0], arm=arm)
    assert result.max_error < 3e-3  # metres
    assert np.ptp(result.end_effector, axis=0).max() > 0.2  # it really moved
    loose = execute(rollout.positions[0], rollout.velocities[0], rollout.times[0],
                    config=ArmConfig(kp=4.0, kd=0.4), arm=arm)
    assert loose.max_error > 3 * result.max_error  # the controller is what tracks


def test_missing_mujoco_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def blocked(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "mujoco":
            raise ModuleNotFoundError("No module named 'mujoco'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", blocked)
    with pytest.raises(ModuleNotFoundError, match=r"mimetic\[mujoco\]"):
        execution.SimulatedArm()
