"""Scripted HYDRA demonstrators for the robosuite tasks, from privileged object poses.

Each expert moves through **waypoints** (above the object, the grasp pose, lift, above the
target) and acts **densely** in the contact phases (closing the gripper, lowering onto the
target and letting go), the structure HYDRA (Belkhale, Cui & Sadigh 2023) assumes of human
demonstrations. Between waypoints it moves as a person does, not as HYDRA's controller does
(``ExpertConfig.motion="minimum-jerk"``, the default): along a minimum-jerk profile
(:func:`mimetic.control.waypoints.minimum_jerk_path`) at a speed drawn per segment, bowed
sideways by a random amount, so relabelling (which replaces these actions by the waypoint
controller's) changes what a learner is taught; ``motion="controller"`` drives straight at
the waypoint with :func:`~mimetic.control.waypoints.waypoint_action` itself. Human-like
low-level noise (:class:`DemonstratorNoise`: jitter, pauses and small detours) is added to
every executed action, so the recorded actions are noisy at the low level while the
waypoints (the high level) are exact: the premise of HYDRA's action relabelling.

Every step records ``(s, a, w, m)``: the action executed, the waypoint ``w`` (in waypoint
segments the target being reached; in dense segments the pose where the segment ends, as for
human data, :func:`~mimetic.control.waypoints.segment_waypoints`), and the mode ``m``
(0 waypoint, 1 dense). :func:`scripted_demonstration` returns a
:class:`~mimetic.core.types.Trajectory` with ``labels = {"waypoints", "modes"}``.

Needs the optional extra ``robosuite``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from mimetic.control.waypoints import (
    WaypointControllerConfig,
    minimum_jerk_path,
    pose_to_waypoint,
    waypoint_action,
    waypoint_errors,
    waypoint_reached,
)
from mimetic.core.configs import check_choices, check_ranges
from mimetic.core.rotations import quaternion_multiply, rotvec_to_quaternion
from mimetic.core.types import Trajectory
from mimetic.envs.robosuite import RobosuiteEnv, xyzw_to_wxyz

HORIZONS = {"Lift": 150, "Stack": 300, "PickPlaceCan": 400}
"""Steps per episode (20 Hz) that leave each task's expert room to finish."""


@dataclass(frozen=True)
class DemonstratorNoise:
    """Low-level noise of a human-like demonstrator, added to every executed action."""

    jitter: float = 0.15
    """Standard deviation of Gaussian noise on the six pose commands."""
    pause_probability: float = 0.02
    """Chance per step of starting a pause (no motion, gripper held)."""
    pause_steps: tuple[int, int] = (3, 8)
    """Length range of a pause."""
    detour_probability: float = 0.02
    """Chance per step of starting a detour (a constant push in a random direction)."""
    detour_steps: tuple[int, int] = (4, 10)
    """Length range of a detour."""
    detour_size: float = 0.25
    """Command magnitude of a detour's push."""

    def __post_init__(self) -> None:
        for name in ("jitter", "pause_probability", "detour_probability", "detour_size"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")
        for name in ("pause_probability", "detour_probability"):
            if getattr(self, name) > 1:
                raise ValueError(f"{name}: expected a probability <= 1")
        for name in ("pause_steps", "detour_steps"):
            low, high = getattr(self, name)
            if not 1 <= low <= high:
                raise ValueError(f"{name}: expected 1 <= low <= high, got {(low, high)}")


@dataclass(frozen=True)
class ExpertConfig:
    """A scripted demonstrator: its controller, noise, and the dense phases' lengths."""

    controller: WaypointControllerConfig = field(
        default_factory=lambda: WaypointControllerConfig(timeout=150))
    """The demonstrator's waypoint controller (patient: a long timeout): its tolerances and
    timeout end every waypoint segment and its gains drive the dense hold phases; with
    motion "minimum-jerk" the waypoint segments track their path at gain 1 and full speed
    instead of its gain and speed limits."""
    noise: DemonstratorNoise = field(default_factory=DemonstratorNoise)
    grasp_steps: int = 10
    """Steps of closing the gripper (a dense phase)."""
    release_steps: int = 8
    """Steps of opening the gripper (a dense phase)."""
    place_speed: float = 0.3
    """Translation command while lowering onto the target (dense)."""
    retries: int = 2
    """Fresh attempts after losing the object on the way up."""
    motion: Literal["minimum-jerk", "controller"] = "minimum-jerk"
    """How waypoint segments are travelled: a bowed minimum-jerk path at a speed drawn per
    segment (human-like; not the relabelling controller), or the waypoint controller
    itself (the relabelling controller's own actions, plus noise)."""
    path_speed: tuple[float, float] = (0.012, 0.026)
    """Range of a segment's mean speed (metres per step, drawn uniformly per segment); the
    minimum-jerk peak is 1.875 times the mean (0.05 m per step is a full command)."""
    path_turn_speed: float = 0.12
    """Mean turning speed (radians per step) that bounds a segment's duration from below."""
    path_bow: float = 0.2
    """Largest sideways bow of a path, as a fraction of its length (drawn uniformly in
    [0, path_bow] per segment, in a random direction across the path, never downward)."""
    settle_steps: int = 5
    """A waypoint segment also ends when, its path travelled, the hand has stopped closing
    on the waypoint: within settle_radius of it and less than settle_progress nearer than
    settle_steps steps before, none of them in a noise pause or detour (a person moves on
    once the hand is as near as it will get;
    holding an object, the arm can stall a few centimetres short of the controller's
    1 cm tolerance, and waiting out the timeout would make the switch to dense a matter of
    time spent hovering, which no observation shows)."""
    settle_progress: float = 0.002
    """Metres of progress over settle_steps below which the hand has settled."""
    settle_radius: float = 0.05
    """Metres: the hand settles only this near the waypoint."""

    def __post_init__(self) -> None:
        check_choices(self)
        check_ranges(self, counts=("grasp_steps", "release_steps", "settle_steps"),
                     non_negative=("retries", "path_bow", "settle_progress"),
                     positive=("place_speed", "path_speed", "path_turn_speed",
                               "settle_radius"))
        low, high = self.path_speed
        if not low <= high:
            raise ValueError(f"path_speed: expected low <= high, got {self.path_speed}")


@dataclass(frozen=True)
class Phase:
    """One step of a plan: a waypoint to reach, or a dense behaviour.

    target(env) gives the waypoint (read when the phase starts); a dense phase's
    action(env, step, target) gives its clean action at each step and None when the
    phase is over.
    """

    name: str
    target: Callable[[RobosuiteEnv], np.ndarray]
    dense: Callable[[RobosuiteEnv, int, np.ndarray], np.ndarray | None] | None = None
    verify: Callable[[RobosuiteEnv], bool] | None = None
    """Checked when the phase ends: False (e.g. the object slipped out of the gripper)
    starts the plan again from the first phase, as a person would try again."""


# ------------------------------------------------------------------------------ geometry
def _yaw_of(quaternion_wxyz: np.ndarray) -> float:
    w, x, y, z = quaternion_wxyz
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def _gripper_yaw(quaternion_wxyz: np.ndarray) -> float:
    w, x, y, z = quaternion_wxyz  # the x axis of the rotation matrix, projected on the table
    return float(np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z)))


def _aligned_orientation(env: RobosuiteEnv, object_quat_xyzw: np.ndarray | None,
                         avoid: np.ndarray | None = None) -> np.ndarray:
    """The current gripper orientation, turned about the vertical to square up with a
    cube's faces (the smallest turn, within +-45 degrees; unchanged for ``None``). With
    ``avoid`` (a horizontal direction, e.g. toward a neighbouring cube) the turn, within
    +-90 degrees, that closes the fingers across it, so no finger lands on the neighbour."""
    _, quaternion = env.eef_pose()
    if object_quat_xyzw is None:
        return quaternion
    turn = _yaw_of(xyzw_to_wxyz(object_quat_xyzw)) - _gripper_yaw(quaternion)
    turn = (turn + np.pi / 4) % (np.pi / 2) - np.pi / 4
    if avoid is not None:
        other = turn - np.sign(turn or 1.0) * np.pi / 2
        fingers = _gripper_yaw(quaternion) + np.pi / 2  # Panda's fingers close along eef y
        direction = np.arctan2(avoid[1], avoid[0])

        def across(angle: float) -> float:  # |cos| between the finger axis and avoid
            return abs(np.cos(fingers + angle - direction))

        turn = min((turn, other), key=across)
    return np.asarray(quaternion_multiply(rotvec_to_quaternion(np.array([0.0, 0.0, turn])),
                                          quaternion))


def _waypoint(position: np.ndarray, quaternion: np.ndarray, gripper: float) -> np.ndarray:
    return np.asarray(pose_to_waypoint(position, quaternion, gripper))


def _object(env: RobosuiteEnv) -> tuple[np.ndarray, np.ndarray]:
    raw = env.raw_observation()
    key = {"Lift": "cube", "Stack": "cubeA", "PickPlaceCan": "Can"}[env.task]
    return np.asarray(raw[f"{key}_pos"], dtype=np.float64), np.asarray(raw[f"{key}_quat"])


def plan(env: RobosuiteEnv, config: ExpertConfig) -> list[Phase]:
    """The task's phases, each target computed from the privileged state when it starts."""
    state: dict[str, np.ndarray] = {}

    def grasp_orientation() -> np.ndarray:
        if "orientation" not in state:
            position, quat = _object(env)
            avoid = None
            if env.task == "Stack":  # keep the fingers off cube B
                avoid = np.asarray(env.raw_observation()["cubeB_pos"])[:2] - position[:2]
            state["orientation"] = _aligned_orientation(
                env, None if env.task == "PickPlaceCan" else quat, avoid)
        return state["orientation"]

    def above_object(height: float) -> Callable[[RobosuiteEnv], np.ndarray]:
        return lambda e: _waypoint(_object(e)[0] + np.array([0.0, 0.0, height]),
                                   grasp_orientation(), -1.0)

    def hold(gripper: float) -> Callable[[RobosuiteEnv, int, np.ndarray], np.ndarray | None]:
        steps = config.grasp_steps if gripper > 0 else config.release_steps

        def act(e: RobosuiteEnv, step: int, target: np.ndarray) -> np.ndarray | None:
            if step >= steps:
                return None
            # hold the pose where the phase began (correcting drift), and work the gripper
            return np.asarray(waypoint_action(*e.eef_pose(), target, config.controller))
        return act

    def current(gripper: float) -> Callable[[RobosuiteEnv], np.ndarray]:
        return lambda e: _waypoint(*e.eef_pose(), gripper)

    start_height = float(_object(env)[0][2])

    def holding(e: RobosuiteEnv) -> bool:
        return float(_object(e)[0][2]) > start_height + 0.03

    def lift(height: float) -> Callable[[RobosuiteEnv], np.ndarray]:
        def target(e: RobosuiteEnv) -> np.ndarray:
            position, _ = e.eef_pose()
            return _waypoint(position + np.array([0.0, 0.0, height]), grasp_orientation(), 1.0)
        return target

    phases = [Phase("above object", above_object(0.08)),
              Phase("grasp pose", above_object(0.015 if env.task == "PickPlaceCan" else 0.0)),
              Phase("close gripper", current(1.0), hold(1.0))]
    if env.task == "Lift":
        return [*phases, Phase("lift", lift(0.15))]

    if env.task == "Stack":
        def place_target(e: RobosuiteEnv) -> np.ndarray:
            raw = e.raw_observation()
            base = np.asarray(raw["cubeB_pos"], dtype=np.float64)
            position, _ = e.eef_pose()
            grip_offset = position[2] - np.asarray(raw["cubeA_pos"])[2]  # eef above A's centre
            return base + np.array([0.0, 0.0, 0.025 + 0.02 + grip_offset + 0.004])

        def above_target(e: RobosuiteEnv) -> np.ndarray:
            return _waypoint(place_target(e) + np.array([0.0, 0.0, 0.06]), grasp_orientation(), 1.0)
    else:
        suite = env.suite_env
        bin_xy = np.asarray(suite.target_bin_placements[suite.object_to_id["can"]][:2])
        # robosuite's success test: inside the target quarter of the bin (the placement's
        # centre), and the gripper at least ~7 cm from the can

        def place_target(e: RobosuiteEnv) -> np.ndarray:
            return np.array([bin_xy[0], bin_xy[1], float(suite.bin2_pos[2]) + 0.12])

        def above_target(e: RobosuiteEnv) -> np.ndarray:
            return _waypoint(place_target(e) + np.array([0.0, 0.0, 0.1]), grasp_orientation(), 1.0)

    def lower_and_release(e: RobosuiteEnv, step: int, target: np.ndarray) -> np.ndarray | None:
        if "place" not in state:
            state["place"] = _waypoint(place_target(e), grasp_orientation(), 1.0)
            state["released"] = np.array(-1)
        goal = state["place"]
        position, quaternion = e.eef_pose()
        slow = WaypointControllerConfig(speed=config.place_speed,
                                        position_tolerance=0.006,
                                        rotation_tolerance=config.controller.rotation_tolerance)
        if int(state["released"]) < 0 and (waypoint_reached(position, quaternion, goal, slow)
                                           or step >= 40):
            state["released"] = np.array(step)
        if int(state["released"]) < 0:
            return np.asarray(waypoint_action(position, quaternion, goal, slow))
        if step - int(state["released"]) >= config.release_steps:
            return None
        return np.array([0, 0, 0, 0, 0, 0, -1.0])

    return [*phases, Phase("lift", lift(0.12), verify=holding),
            Phase("above target", above_target),
            Phase("lower and release", current(-1.0), lower_and_release),
            Phase("retreat", lift_open(grasp_orientation))]


def lift_open(orientation: Callable[[], np.ndarray]) -> Callable[[RobosuiteEnv], np.ndarray]:
    def target(e: RobosuiteEnv) -> np.ndarray:
        position, _ = e.eef_pose()
        return _waypoint(position + np.array([0.0, 0.0, 0.08]), orientation(), -1.0)
    return target


# --------------------------------------------------------------------------------- noise
class _Noise:
    """The demonstrator's low-level noise process (one per episode)."""

    def __init__(self, config: DemonstratorNoise, rng: np.random.Generator) -> None:
        self.config, self.rng = config, rng
        self.pause = 0
        self.detour = 0
        self.push = np.zeros(6)
        self.disturbed = False
        """Whether the last action was a pause's or a detour's."""

    def __call__(self, action: np.ndarray) -> np.ndarray:
        c, rng = self.config, self.rng
        out = np.array(action, dtype=np.float64)
        if self.pause == 0 and self.detour == 0:
            if rng.random() < c.pause_probability:
                self.pause = int(rng.integers(c.pause_steps[0], c.pause_steps[1] + 1))
            elif rng.random() < c.detour_probability:
                self.detour = int(rng.integers(c.detour_steps[0], c.detour_steps[1] + 1))
                direction = rng.normal(size=3)
                self.push = np.concatenate([c.detour_size * direction
                                            / np.linalg.norm(direction), np.zeros(3)])
        self.disturbed = self.pause > 0 or self.detour > 0
        if self.pause > 0:
            self.pause -= 1
            out[:6] = 0.0
        elif self.detour > 0:
            self.detour -= 1
            out[:6] += self.push
        out[:6] += c.jitter * rng.normal(size=6)
        return np.clip(out, -1.0, 1.0)


# -------------------------------------------------------------------------------- motion
def segment_path(position: np.ndarray, quaternion: np.ndarray, target: np.ndarray,
                 config: ExpertConfig, rng: np.random.Generator) -> np.ndarray:
    """A waypoint segment's human-like path from the pose to ``target``: ``(K, 7)``
    intermediate waypoints of :func:`~mimetic.control.waypoints.minimum_jerk_path`, with a
    mean speed and a bow drawn from ``rng`` (:class:`ExpertConfig`'s ranges)."""
    translation, rotation = waypoint_errors(position, quaternion, target)
    distance, angle = float(np.linalg.norm(translation)), float(np.linalg.norm(rotation))
    speed = float(rng.uniform(*config.path_speed))
    steps = max(3, int(np.ceil(max(distance / speed, angle / config.path_turn_speed))))
    across = rng.normal(size=3)
    if distance > 1e-9:  # perpendicular to the path
        direction = translation / distance
        across -= direction * float(across @ direction)
    norm = float(np.linalg.norm(across))
    across = across / norm if norm > 1e-9 else np.zeros(3)
    if across[2] < 0:  # bow up or sideways, never into the table
        across = -across
    bow = across * distance * float(rng.uniform(0.0, config.path_bow))
    return minimum_jerk_path(position, quaternion, target, steps, bow)


def settled(distances: list[float], travelled: bool, config: ExpertConfig) -> bool:
    """Whether a waypoint segment's hand has settled (:attr:`ExpertConfig.settle_steps`):
    its path travelled, within ``settle_radius`` of the waypoint, and less than
    ``settle_progress`` nearer than ``settle_steps`` steps before; ``distances`` are the
    segment's distances to the waypoint so far, the current one last."""
    if not travelled or len(distances) <= config.settle_steps:
        return False
    return (distances[-1] <= config.settle_radius
            and distances[-1 - config.settle_steps] - distances[-1] < config.settle_progress)


# ----------------------------------------------------------------------------- recording
def scripted_demonstration(env: RobosuiteEnv, seed: int, config: ExpertConfig | None = None,
                   noisy: bool = True) -> tuple[Trajectory, bool]:
    """One demonstration from ``env.reset(seed=seed)``: a trajectory with
    ``labels = {"waypoints": (T, 7), "modes": (T,)}`` and ``info``-free steps, and whether
    the task succeeded. ``noisy=False`` executes the clean scripted actions."""
    config = config or ExpertConfig()
    rng = np.random.default_rng([seed, 7331])
    noise = _Noise(config.noise, rng)
    paths = np.random.default_rng([seed, 7332])  # the motion's draws, apart from the noise's
    tracker = replace(config.controller, speed=1.0, rotation_speed=1.0, gain=1.0)
    observation, _ = env.reset(seed=seed)
    observations: list[dict[str, np.ndarray]] = [observation]
    actions: list[np.ndarray] = []
    waypoints: list[np.ndarray] = []
    modes: list[int] = []
    success = False
    done = False
    phases = plan(env, config)
    retries = 0
    while phases and not done:
        phase = phases.pop(0)
        target = phase.target(env)
        start = len(actions)
        step = 0
        path = None
        if phase.dense is None and config.motion == "minimum-jerk":
            path = segment_path(*env.eef_pose(), target, config, paths)
        distances: list[float] = []
        while not done:
            position, quaternion = env.eef_pose()
            if phase.dense is None:
                if noise.disturbed:  # a pause or detour is no stall: settling starts over
                    distances.clear()
                distances.append(float(np.linalg.norm(target[:3] - position)))
                if waypoint_reached(position, quaternion, target, config.controller) or (
                        step >= config.controller.timeout) or settled(
                            distances, step >= (0 if path is None else len(path)), config):
                    break
                if path is None:
                    clean = waypoint_action(position, quaternion, target, config.controller)
                else:  # track the path's next point (then w itself)
                    clean = waypoint_action(position, quaternion,
                                            path[min(step, len(path) - 1)], tracker)
            else:
                dense = phase.dense(env, step, target)
                if dense is None:
                    break
                clean = dense
            action = noise(clean) if noisy else np.asarray(clean)
            if not noisy:
                noise.disturbed = False
            observation, _, terminated, truncated, info = env.step(action)
            observations.append(observation)
            actions.append(action)
            waypoints.append(target)
            modes.append(0 if phase.dense is None else 1)
            success = bool(info["success"])
            done = terminated or truncated
            step += 1
        if phase.dense is not None and len(actions) > start:  # w: where the segment ended
            position, quaternion = env.eef_pose()
            end = _waypoint(position, quaternion, float(actions[-1][6]))
            waypoints[start:] = [end] * (len(actions) - start)
        if retries < config.retries and not done and phase.verify is not None and (
                not phase.verify(env)):
            retries += 1
            phases = plan(env, config)
    obs = {key: np.stack([o[key] for o in observations]) for key in observations[0]}
    trajectory = Trajectory(observations=obs, actions=np.array(actions),
                            rewards=np.array([0.0] * (len(actions) - 1) + [float(success)]),
                            terminated=success,
                            labels={"waypoints": np.array(waypoints),
                                    "modes": np.array(modes, dtype=np.int64)})
    return trajectory, success

