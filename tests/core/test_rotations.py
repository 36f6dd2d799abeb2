"""Quaternion log/exp maps and rotation-vector conversions."""

from __future__ import annotations

import numpy as np
import pytest

from mimetic.core.rotations import (
    check_quaternions,
    quaternion_conjugate,
    quaternion_difference,
    quaternion_exp,
    quaternion_log,
    quaternion_multiply,
    quaternion_to_rotvec,
    rotvec_to_quaternion,
)


def _rotation_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_rotation_vector_round_trip_and_known_rotation() -> None:
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(100, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, np.pi - 1e-6, size=100)
    rotvecs = axes * angles[:, None]
    np.testing.assert_allclose(quaternion_to_rotvec(rotvec_to_quaternion(rotvecs)), rotvecs,
                               atol=1e-9)
    quarter_turn = rotvec_to_quaternion(np.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(_rotation_matrix(quarter_turn) @ [1.0, 0.0, 0.0], [0, 1, 0],
                               atol=1e-12)


def test_exp_and_log_are_inverse_and_smooth_at_the_identity() -> None:
    for r in (np.zeros(3), np.array([1e-14, 0.0, 0.0]), np.array([0.3, -0.2, 0.1])):
        q = quaternion_exp(r)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(quaternion_log(q), r, atol=1e-15)


def test_q_and_minus_q_give_the_same_rotation_vector() -> None:
    q = rotvec_to_quaternion(np.array([0.4, 0.5, -0.6]))
    np.testing.assert_allclose(quaternion_to_rotvec(-q), quaternion_to_rotvec(q), atol=1e-12)


def test_difference_is_the_rotation_that_maps_current_to_target() -> None:
    a = rotvec_to_quaternion(np.array([0.1, 0.2, 0.3]))
    step = np.array([0.0, -0.4, 0.25])
    b = quaternion_multiply(rotvec_to_quaternion(step), a)
    np.testing.assert_allclose(quaternion_difference(b, a), step, atol=1e-12)
    identity = quaternion_multiply(a, quaternion_conjugate(a))
    np.testing.assert_allclose(identity, [1.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_non_unit_quaternions_are_rejected_naming_the_entry() -> None:
    with pytest.raises(ValueError, match=r"entry \(1,\) has norm 2"):
        check_quaternions(np.array([[1.0, 0, 0, 0], [2.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match=r"expected shape \(\.\.\., 4\)"):
        check_quaternions(np.zeros(3))
