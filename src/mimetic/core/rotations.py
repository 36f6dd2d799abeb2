"""Unit quaternions and rotation vectors, vectorised over leading axes.

Convention: quaternions are ``(..., 4)`` arrays ``(w, x, y, z)`` (scalar first). A rotation
vector ``r = theta * axis`` (the ``drx, dry, drz`` of the delta-pose action
``a = (dx, dy, dz, drx, dry, drz, gripper)`` of robosuite's ``OSC_POSE`` controller, see
:mod:`mimetic.envs.robosuite`) relates to a quaternion by
``q = exp(r / 2)`` and ``r = 2 log(q)``, with the maps of Ude, Nemec, Petric & Morimoto (2014)::

    log(q) = arccos(w) * u / ||u||        for q = (w, u), ||q|| = 1   (log(1) = 0)
    exp(r) = (cos ||r||, sin ||r|| * r / ||r||)                       (exp(0) = 1)

``log`` returns the half-angle vector for ``w >= 0``; quaternions ``q`` and ``-q`` are the same
rotation, and :func:`quaternion_to_rotvec` picks the representative with ``w >= 0`` (angles in
``[0, pi]``).
"""

from __future__ import annotations

import numpy as np


def check_quaternions(q: np.ndarray, name: str = "quaternion") -> np.ndarray:
    """``q`` as float64 ``(..., 4)`` with unit norm (within 1e-6), else a ValueError."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise ValueError(f"{name}: expected shape (..., 4) (w, x, y, z), got {q.shape}")
    norms = np.linalg.norm(q, axis=-1)
    bad = np.argwhere(~(np.abs(norms - 1.0) <= 1e-6))
    if bad.size:
        index = tuple(int(i) for i in bad[0])
        raise ValueError(f"{name}: entry {index} has norm {norms[index]:.9g}; expected unit "
                         "quaternions (normalise first)")
    return q


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (broadcasting)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def quaternion_conjugate(q: np.ndarray) -> np.ndarray:
    """``q_bar = (w, -x, -y, -z)``, the inverse of a unit quaternion."""
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_log(q: np.ndarray) -> np.ndarray:
    """``(..., 3)`` ``log(q)`` of unit quaternions (half-angle times axis)."""
    q = np.asarray(q, dtype=np.float64)
    w = np.clip(q[..., 0], -1.0, 1.0)
    u = q[..., 1:]
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    angle = np.arccos(w)[..., None]
    # arccos(w) / ||u|| -> 1 as ||u|| -> 0 (w -> 1): a first-order series keeps it smooth
    safe = norm > 1e-12
    scale = np.where(safe, angle / np.where(safe, norm, 1.0), 1.0)
    return u * scale


def quaternion_exp(r: np.ndarray) -> np.ndarray:
    """``(..., 4)`` ``exp(r)`` of ``(..., 3)`` vectors: a unit quaternion."""
    r = np.asarray(r, dtype=np.float64)
    norm = np.linalg.norm(r, axis=-1, keepdims=True)
    safe = norm > 1e-12
    sinc = np.where(safe, np.sin(norm) / np.where(safe, norm, 1.0), 1.0)
    return np.concatenate([np.cos(norm), r * sinc], axis=-1)


def rotvec_to_quaternion(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta * axis`` -> unit quaternion ``exp(r / 2)``."""
    return quaternion_exp(0.5 * np.asarray(rotvec, dtype=np.float64))


def quaternion_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Unit quaternion -> rotation vector ``2 log(q)`` with angle in ``[0, pi]``."""
    q = check_quaternions(q)
    q = np.where(q[..., :1] < 0, -q, q)
    return 2.0 * quaternion_log(q)


def quaternion_difference(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """``2 log(target * conj(current))``: the rotation vector taking ``current`` to
    ``target`` (shortest way), as used in the orientation DMP's spring term."""
    product = quaternion_multiply(target, quaternion_conjugate(current))
    product = np.where(product[..., :1] < 0, -product, product)
    return 2.0 * quaternion_log(product)
