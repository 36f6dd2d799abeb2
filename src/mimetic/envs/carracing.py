"""CarRacing-v3 (Gymnasium's box2d extra) with a privileged track-following expert.

The expert reads the simulator: the track's centreline (``env.unwrapped.track``, one
``(alpha, beta, x, y)`` per tile) and the car's pose and velocity from the Box2D hull. It
steers by pure pursuit (Coulter 1992, "Implementation of the pure pursuit path tracking
algorithm") towards a centreline point a speed-dependent distance ahead, and sets the speed
from the curvature of the next stretch of track: the largest speed ``v`` with
``v^2 kappa <= a_lat`` at every point ahead, relaxed by the distance left to brake. The
learner sees only the 96 x 96 x 3 pixels, which makes this the classic setting for behaviour
cloning against DAgger (Ross et al. 2011 used a racing game in the same way).

Measured on seeds 0-5 of CarRacing-v3 with the defaults below: returns 902, 915, 831, 919,
914, 879 (mean 893); a random policy scores about -35 (see ``docs/bc-dagger.md``).

Needs the optional extra ``box2d`` (``pip install 'mimetic[box2d]'``).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import Any

import numpy as np

TRACK_STEP = 21 / 6.0
"""Distance between consecutive centreline points (CarRacing's ``TRACK_DETAIL_STEP``)."""


def require_box2d() -> None:
    """Raise a clear error when gymnasium's box2d extra is missing."""
    if importlib.util.find_spec("Box2D") is None:
        raise ModuleNotFoundError(
            "CarRacing-v3 needs the optional extra 'box2d': pip install 'mimetic[box2d]' "
            "(gymnasium's box2d extra: Box2D and pygame-ce)")


def make_carracing(**kwargs: Any) -> Any:
    """``gymnasium.make("CarRacing-v3", **kwargs)`` with a clear error if box2d is missing."""
    require_box2d()
    import gymnasium

    return gymnasium.make("CarRacing-v3", **kwargs)


@dataclass(frozen=True)
class CarRacingExpert:
    """Pure pursuit on the centreline with a curvature-limited speed.

    Args:
        steering_gain: steering command per radian of heading error to the pursuit point.
        lookahead_base, lookahead_time: pursuit distance ``base + time * speed``.
        lateral_acceleration: ``a_lat`` bounding ``v^2 kappa`` on the stretch ahead.
        braking: deceleration assumed when relaxing the limit by the distance to a bend.
        preview: centreline points considered for the speed limit.
        max_speed: speed cap; gas_gain, max_gas, brake_gain, max_brake: speed controller.
    """

    steering_gain: float = 1.5
    lookahead_base: float = 4.0
    lookahead_time: float = 0.15
    lateral_acceleration: float = 150.0
    braking: float = 20.0
    preview: int = 25
    max_speed: float = 150.0
    gas_gain: float = 0.1
    max_gas: float = 1.0
    brake_gain: float = 0.1
    max_brake: float = 0.8

    def __call__(self, observation: Any, env: Any) -> np.ndarray:
        return self.label(observation, env)

    def label(self, observation: Any, env: Any = None) -> np.ndarray:
        """``[steer, gas, brake]`` for the car's current state (the pixels are not used)."""
        del observation
        if env is None:
            raise ValueError("env: the CarRacing expert is privileged and reads the simulator; "
                             "pass the environment")
        world = env.unwrapped
        if getattr(world, "car", None) is None or not getattr(world, "track", None):
            raise RuntimeError("env: CarRacing has no car or track yet; call reset() first")
        hull = world.car.hull
        track = np.array([tile[2:4] for tile in world.track], dtype=np.float64)
        return pursuit_action(track, np.array(hull.position, dtype=np.float64),
                              float(hull.angle),
                              float(np.linalg.norm(np.array(hull.linearVelocity))), self)


def pursuit_action(track: np.ndarray, position: np.ndarray, angle: float, speed: float,
                   expert: CarRacingExpert) -> np.ndarray:
    """The expert's ``[steer, gas, brake]`` from the centreline ``(N, 2)`` and the car's pose
    (the hull's +y axis is the car's forward direction)."""
    count = len(track)
    forward = np.array([-np.sin(angle), np.cos(angle)])
    left = np.array([-forward[1], forward[0]])
    nearest = int(np.argmin(np.linalg.norm(track - position, axis=1)))
    ahead = max(3, round((expert.lookahead_base + expert.lookahead_time * speed)
                         / TRACK_STEP))
    target = track[(nearest + ahead) % count] - position
    heading_error = float(np.arctan2(target @ left, target @ forward))
    # positive steer turns right (CarRacing applies steer(-action[0]))
    steer = float(np.clip(-expert.steering_gain * heading_error, -1.0, 1.0))

    window = track[(nearest + np.arange(expert.preview + 2)) % count]
    segments = np.diff(window, axis=0)
    headings = np.unwrap(np.arctan2(segments[:, 1], segments[:, 0]))
    curvature = np.abs(np.diff(headings)) / TRACK_STEP
    distance = TRACK_STEP * np.arange(1, len(curvature) + 1)
    limit = expert.lateral_acceleration / np.maximum(curvature, 1e-4)  # v^2 bound per point
    allowed = float(np.sqrt(limit + 2.0 * expert.braking * distance).min())
    target_speed = min(expert.max_speed, allowed)
    gas = float(np.clip(expert.gas_gain * (target_speed - speed), 0.0, expert.max_gas))
    brake = float(np.clip(expert.brake_gain * (speed - target_speed), 0.0, expert.max_brake))
    return np.array([steer, gas, brake], dtype=np.float32)
