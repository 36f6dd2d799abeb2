"""Waypoints and the controller that reaches them (Belkhale, Cui & Sadigh 2023, "HYDRA:
hybrid robot actions for imitation learning", CoRL), as pure functions.

A waypoint ``w = (x, y, z, rx, ry, rz, gripper_state)`` is an absolute end-effector pose
(position in metres, orientation as a rotation vector ``theta * axis`` in the world frame)
and a gripper command (``-1`` open, ``+1`` closed). A dense action
``a = (dx, dy, dz, drx, dry, drz, close_gripper)`` is robosuite's ``OSC_POSE`` delta command
in ``[-1, 1]``: the controller moves the goal by ``a[:3] * max_translation`` metres and
rotates it by ``a[3:6] * max_rotation`` radians per step.

:func:`waypoint_action` is the low-level controller HYDRA runs in waypoint mode: a
proportional step toward ``w``, clipped to the controller's range; :func:`waypoint_reached`
its stopping test (position and orientation tolerances); :func:`relabel_actions` HYDRA's
action relabelling (Sec. 4.2): inside waypoint segments (``m = 0``) the recorded, noisy
actions are replaced by what this controller would command toward ``w`` from the recorded
pose, and dense segments (``m = 1``) are left untouched. :func:`segment_waypoints` labels
human data the way the paper does: the waypoint of a segment is the pose where it ends.
:func:`minimum_jerk_path` is a human-like way of reaching ``w`` that is *not* this controller:
the minimum-jerk profile of Flash & Hogan (1985), bowed sideways, which the scripted
demonstrators follow so that relabelling changes what a learner is taught.

Quaternions are scalar-first ``(w, x, y, z)`` (:mod:`mimetic.core.rotations`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mimetic.core.rotations import (
    quaternion_difference,
    quaternion_multiply,
    quaternion_to_rotvec,
    rotvec_to_quaternion,
)


@dataclass(frozen=True)
class WaypointControllerConfig:
    """The waypoint controller: gains, speed limits, tolerances and the timeout."""

    max_translation: float = 0.05
    """Metres per step at |a| = 1 (robosuite's OSC_POSE output_max)."""
    max_rotation: float = 0.5
    """Radians per step at |a| = 1 (OSC_POSE output_max)."""
    speed: float = 0.6
    """Largest translation command |a_i| (a fraction of max_translation)."""
    rotation_speed: float = 0.4
    """Largest rotation command |a_i|."""
    gain: float = 1.0
    """Proportional gain: the command is gain * error / max_step before clipping."""
    position_tolerance: float = 0.01
    """Metres: the waypoint is reached within this distance..."""
    rotation_tolerance: float = 0.1
    """... and this angle (radians)."""
    timeout: int = 60
    """Steps after which the policy stops chasing a waypoint and re-queries."""

    def __post_init__(self) -> None:
        for name in ("max_translation", "max_rotation", "speed", "rotation_speed", "gain",
                     "position_tolerance", "rotation_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        if self.speed > 1 or self.rotation_speed > 1:
            raise ValueError("speed, rotation_speed: expected <= 1 (commands live in [-1, 1])")
        if self.timeout < 1:
            raise ValueError(f"timeout: expected >= 1, got {self.timeout}")


def _check_pose(position: np.ndarray, quaternion: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    position = np.asarray(position, dtype=np.float64)
    quaternion = np.asarray(quaternion, dtype=np.float64)
    if position.shape[-1:] != (3,) or quaternion.shape[-1:] != (4,):
        raise ValueError(f"pose: expected positions (..., 3) and quaternions (..., 4), got "
                         f"{position.shape} and {quaternion.shape}")
    quaternion = quaternion / np.linalg.norm(quaternion, axis=-1, keepdims=True)
    return position, quaternion


def check_waypoints(waypoints: np.ndarray, name: str = "waypoints") -> np.ndarray:
    """``(..., 7)`` finite float64 waypoints, else a ValueError naming ``name``."""
    waypoints = np.asarray(waypoints, dtype=np.float64)
    if waypoints.shape[-1:] != (7,):
        raise ValueError(f"{name}: expected shape (..., 7) = (x, y, z, rx, ry, rz, gripper), "
                         f"got {waypoints.shape}")
    if not np.all(np.isfinite(waypoints)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return waypoints


def pose_to_waypoint(position: np.ndarray, quaternion: np.ndarray,
                     gripper: np.ndarray | float) -> np.ndarray:
    """``(..., 7)`` waypoints from positions, ``(w, x, y, z)`` quaternions, gripper states."""
    position, quaternion = _check_pose(position, quaternion)
    gripper = np.broadcast_to(np.asarray(gripper, dtype=np.float64), position.shape[:-1])
    return np.concatenate([position, quaternion_to_rotvec(quaternion), gripper[..., None]],
                          axis=-1)


def waypoint_errors(position: np.ndarray, quaternion: np.ndarray, waypoints: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Translation ``(..., 3)`` and rotation-vector ``(..., 3)`` errors from the pose to ``w``
    (world frame; the rotation that takes the current orientation to the waypoint's)."""
    position, quaternion = _check_pose(position, quaternion)
    waypoints = check_waypoints(waypoints)
    target = rotvec_to_quaternion(waypoints[..., 3:6])
    return waypoints[..., :3] - position, quaternion_difference(target, quaternion)


def waypoint_action(position: np.ndarray, quaternion: np.ndarray, waypoints: np.ndarray,
                    config: WaypointControllerConfig | None = None) -> np.ndarray:
    """The dense action ``(..., 7)`` that moves the end effector toward ``w``:
    ``clip(gain * error / max_step, -speed, speed)`` per axis, and ``w``'s gripper state."""
    config = config or WaypointControllerConfig()
    translation, rotation = waypoint_errors(position, quaternion, waypoints)
    move = np.clip(config.gain * translation / config.max_translation, -config.speed,
                   config.speed)
    turn = np.clip(config.gain * rotation / config.max_rotation, -config.rotation_speed,
                   config.rotation_speed)
    gripper = np.where(np.asarray(waypoints)[..., 6:7] > 0, 1.0, -1.0)
    return np.concatenate([move, turn, gripper], axis=-1)


def waypoint_reached(position: np.ndarray, quaternion: np.ndarray, waypoints: np.ndarray,
                     config: WaypointControllerConfig | None = None) -> np.ndarray:
    """Whether the pose is within the position and rotation tolerances of ``w``."""
    config = config or WaypointControllerConfig()
    translation, rotation = waypoint_errors(position, quaternion, waypoints)
    return np.asarray((np.linalg.norm(translation, axis=-1) <= config.position_tolerance)
                      & (np.linalg.norm(rotation, axis=-1) <= config.rotation_tolerance))


def check_modes(modes: np.ndarray, length: int | None = None, name: str = "modes"
                ) -> np.ndarray:
    """``(T,)`` int64 mode labels in ``{0, 1}`` (0 waypoint, 1 dense), else a ValueError."""
    modes = np.asarray(modes)
    if modes.ndim != 1 or (length is not None and modes.shape[0] != length):
        raise ValueError(f"{name}: expected shape ({length if length is not None else 'T'},), "
                         f"got {modes.shape}")
    if modes.size and not np.all((modes == 0) | (modes == 1)):
        bad = int(np.flatnonzero((modes != 0) & (modes != 1))[0])
        raise ValueError(f"{name}: entry {bad} is {modes[bad]}; expected 0 (waypoint) or 1 "
                         "(dense)")
    return modes.astype(np.int64)


def relabel_actions(actions: np.ndarray, positions: np.ndarray, quaternions: np.ndarray,
                    waypoints: np.ndarray, modes: np.ndarray,
                    config: WaypointControllerConfig | None = None) -> np.ndarray:
    """HYDRA's action relabelling: ``(T, 7)`` actions where every waypoint step (``m = 0``)
    is :func:`waypoint_action` from the recorded pose ``(positions[t], quaternions[t])``
    toward ``waypoints[t]``, and every dense step (``m = 1``) keeps its recorded action.

    Args:
        actions: ``(T, 7)`` recorded actions; positions ``(T(+1), 3)``, quaternions
            ``(T(+1), 4)``: the end-effector pose at each step (a final row is ignored);
        waypoints: ``(T, 7)``; modes: ``(T,)`` in ``{0, 1}``.
    """
    actions = np.asarray(actions, dtype=np.float64)
    if actions.ndim != 2 or actions.shape[1] != 7:
        raise ValueError(f"actions: expected (T, 7) delta-pose + gripper actions, got "
                         f"{actions.shape}")
    length = actions.shape[0]
    waypoints = check_waypoints(waypoints)
    modes = check_modes(modes, length)
    if waypoints.shape != (length, 7):
        raise ValueError(f"waypoints: expected ({length}, 7), got {waypoints.shape}")
    positions, quaternions = _check_pose(positions, quaternions)
    if positions.shape[0] < length or quaternions.shape[0] < length:
        raise ValueError(f"positions, quaternions: expected at least T = {length} rows, got "
                         f"{positions.shape[0]} and {quaternions.shape[0]}")
    controlled = waypoint_action(positions[:length], quaternions[:length], waypoints, config)
    return np.where((modes == 0)[:, None], controlled, actions)


def segment_waypoints(positions: np.ndarray, quaternions: np.ndarray, gripper: np.ndarray,
                      modes: np.ndarray) -> np.ndarray:
    """Waypoint labels ``(T, 7)`` for demonstrations labelled only with modes (a person's
    teleoperation): every step of a segment (a maximal run of one mode) gets the pose and
    gripper command at the segment's end (``positions[end]`` with ``T + 1`` rows: the pose
    after the segment's last action).

    Args:
        positions ``(T + 1, 3)``, quaternions ``(T + 1, 4)``: the end-effector poses;
        gripper: ``(T,)`` gripper commands of the actions (``> 0`` closed); modes: ``(T,)``.
    """
    modes = check_modes(modes)
    length = modes.shape[0]
    positions, quaternions = _check_pose(positions, quaternions)
    if positions.shape[0] != length + 1 or quaternions.shape[0] != length + 1:
        raise ValueError(f"positions, quaternions: expected T + 1 = {length + 1} rows, got "
                         f"{positions.shape[0]} and {quaternions.shape[0]}")
    gripper = np.where(np.asarray(gripper, dtype=np.float64) > 0, 1.0, -1.0)
    out = np.empty((length, 7))
    start = 0
    for end in range(1, length + 1):
        if end == length or modes[end] != modes[start]:
            out[start:end] = pose_to_waypoint(positions[end], quaternions[end],
                                              gripper[end - 1])
            start = end
    return out


def minimum_jerk(tau: np.ndarray | float) -> np.ndarray:
    """The minimum-jerk profile ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` on ``[0, 1]``
    (Flash & Hogan 1985): ``s(0) = 0``, ``s(1) = 1``, zero velocity and acceleration at
    both ends; ``tau`` is clipped to ``[0, 1]``."""
    tau = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return np.asarray(tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2))


def minimum_jerk_path(position: np.ndarray, quaternion: np.ndarray, waypoint: np.ndarray,
                      steps: int, bow: np.ndarray | None = None) -> np.ndarray:
    """``(steps, 7)`` intermediate waypoints from the pose to ``w``, one per step
    ``k = 1 .. steps``, along the minimum-jerk profile ``s_k = s(k / steps)``: the position
    ``p_0 + s_k (p_w - p_0) + sin(pi s_k) bow`` (``bow`` ``(3,)``: the sideways offset at
    the middle of the path, zero at both ends), the orientation turned by ``s_k`` times the
    rotation that takes the current orientation to ``w``'s, and ``w``'s gripper state. The
    last row is ``w``."""
    if steps < 1:
        raise ValueError(f"steps: expected >= 1, got {steps}")
    start, quaternion = _check_pose(position, quaternion)
    waypoint = check_waypoints(waypoint)
    if start.shape != (3,) or waypoint.shape != (7,):
        raise ValueError(f"pose, waypoint: expected one pose and one (7,) waypoint, got "
                         f"{start.shape} and {waypoint.shape}")
    bow = np.zeros(3) if bow is None else np.asarray(bow, dtype=np.float64)
    if bow.shape != (3,) or not np.all(np.isfinite(bow)):
        raise ValueError(f"bow: expected a finite (3,) offset, got {bow!r}")
    s = minimum_jerk(np.arange(1, steps + 1) / steps)
    positions = (start + s[:, None] * (waypoint[:3] - start)
                 + np.sin(np.pi * s)[:, None] * bow)
    turn = quaternion_difference(rotvec_to_quaternion(waypoint[3:6]), quaternion)
    orientations = quaternion_multiply(rotvec_to_quaternion(s[:, None] * turn),
                                       np.broadcast_to(quaternion, (steps, 4)))
    path = pose_to_waypoint(positions, orientations, waypoint[6])
    path[-1] = waypoint
    return path
