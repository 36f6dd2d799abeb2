"""robosuite (Zhu et al. 2020, "robosuite: a modular simulation framework and benchmark for
robot learning") manipulation tasks for HYDRA: Lift, Stack and PickPlaceCan with a Panda arm
under the ``OSC_POSE`` controller, whose action is exactly the 7-D delta pose + gripper
``a = (dx, dy, dz, drx, dry, drz, close_gripper)`` in ``[-1, 1]`` (0.05 m and 0.5 rad per step
at full scale, gripper ``-1`` open, ``+1`` close).

:class:`RobosuiteEnv` (``mimetic/Robosuite-v0``) observes, by ``observation``:

* ``"state"``: ``proprio`` (end-effector position, orientation as a ``(w, x, y, z)``
  quaternion, the two finger joints: 9-D) and ``object`` (robosuite's object-state vector);
* ``"pixels"``: HYDRA's ``s = (RGB external, RGB wrist, proprio)`` (Belkhale, Cui & Sadigh
  2023): ``agentview`` and ``eye_in_hand`` ``(H, W, 3)`` uint8 images (flipped upright;
  robosuite renders them upside down) and ``proprio``.

Resets keep the simulator (``hard_reset=False``: 0.1 s instead of 1.2 s); camera frames are
rendered with shadows, reflections and the skybox off. robosuite draws object placements
from NumPy's global generator; :meth:`RobosuiteEnv.reset` seeds it for the reset only and
puts the caller's global state back, so ``reset(seed=s)`` is reproducible and nothing else
is disturbed. ``info["success"]`` is the task's own success check.

Needs the optional extra ``robosuite`` (``pip install 'mimetic[robosuite]'``: robosuite
1.5.1 with mink 0.0.13, beside MuJoCo 3.3.0).
"""

from __future__ import annotations

import importlib.util
import logging
import os
import sys
from typing import Any

import gymnasium
import numpy as np

TASKS = ("Lift", "Stack", "PickPlaceCan")
CAMERAS = {"agentview": "agentview", "eye_in_hand": "robot0_eye_in_hand"}
OBSERVATIONS = ("state", "pixels")


def require_robosuite() -> None:
    """Fail early, naming the extra, when robosuite is not installed."""
    if importlib.util.find_spec("robosuite") is None:
        raise ModuleNotFoundError(
            "the robosuite tasks need robosuite 1.5.1: pip install 'mimetic[robosuite]' "
            "(robosuite==1.5.1, mink==0.0.13, mujoco==3.3.0)")


def _quiet_robosuite() -> None:
    # robosuite warns about its private macro file and missing optional robot parts on
    # import and on every make; they are not actionable for these tasks
    for name in ("robosuite_logs", "robosuite"):
        logging.getLogger(name).setLevel(logging.ERROR)


def _import_robosuite() -> Any:
    require_robosuite()
    if sys.platform.startswith("linux") and not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = "egl"  # offscreen frames, with or without a display
    if os.environ.get("MUJOCO_GL") == "egl" and not (os.environ.get("MUJOCO_EGL_DEVICE_ID")
                                                    or os.environ.get("CUDA_VISIBLE_DEVICES")):
        # with an X display, robosuite's EGL device search otherwise lands on GLX and fails
        os.environ["MUJOCO_EGL_DEVICE_ID"] = "0"
    _quiet_robosuite()
    import robosuite

    _quiet_robosuite()
    return robosuite


def xyzw_to_wxyz(quaternion: np.ndarray) -> np.ndarray:
    """robosuite's scalar-last quaternions -> mimetic's scalar-first ones."""
    quaternion = np.asarray(quaternion, dtype=np.float64)
    return np.concatenate([quaternion[..., 3:], quaternion[..., :3]], axis=-1)


class RobosuiteEnv(gymnasium.Env):
    """One robosuite task as a Gymnasium environment (see the module docstring).

    Args:
        task: ``Lift``, ``Stack`` or ``PickPlaceCan``.
        observation: ``state`` or ``pixels`` (two cameras + proprio).
        image_size: camera frames are ``image_size x image_size``.
        max_episode_steps: the horizon (steps at 20 Hz).
        render_mode: ``rgb_array`` renders the agentview camera at 256 x 256 for videos.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012 (gymnasium API)

    def __init__(self, task: str = "Lift", observation: str = "state", image_size: int = 84,
                 max_episode_steps: int = 300, render_mode: str | None = None) -> None:
        if task not in TASKS:
            raise ValueError(f"task: expected one of {TASKS}, got {task!r}")
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation: expected one of {OBSERVATIONS}, got "
                             f"{observation!r}")
        if image_size < 8:
            raise ValueError(f"image_size: expected >= 8, got {image_size}")
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps: expected >= 1, got {max_episode_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        suite = _import_robosuite()
        from robosuite.controllers import load_composite_controller_config

        self.task, self.observation, self.image_size = task, observation, int(image_size)
        self.max_episode_steps, self.render_mode = int(max_episode_steps), render_mode
        pixels = observation == "pixels"
        controller = load_composite_controller_config(controller="BASIC")
        arm = controller["body_parts"]["right"]
        if arm["type"] != "OSC_POSE":  # the delta-pose action depends on it
            raise RuntimeError(f"robosuite's BASIC controller drives the arm with "
                               f"{arm['type']}, expected OSC_POSE")
        self.max_translation = float(arm["output_max"][0])
        self.max_rotation = float(arm["output_max"][3])
        self._env = suite.make(
            task, robots="Panda", controller_configs=controller, has_renderer=False,
            has_offscreen_renderer=pixels or render_mode is not None,
            use_camera_obs=pixels, camera_names=list(CAMERAS.values()),
            camera_heights=self.image_size, camera_widths=self.image_size,
            reward_shaping=False, control_freq=20, horizon=self.max_episode_steps + 1,
            ignore_done=True, hard_reset=False)
        self._raw: dict[str, Any] = {}
        self._steps = 0
        self.object_size = int(np.asarray(self._env.observation_spec()["object-state"]).size)
        space = gymnasium.spaces
        spaces: dict[str, Any] = {
            "proprio": space.Box(-np.inf, np.inf, (9,), np.float64)}
        if pixels:
            for key in CAMERAS:
                spaces[key] = space.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        else:
            spaces["object"] = space.Box(-np.inf, np.inf, (self.object_size,), np.float64)
        self.observation_space = space.Dict(spaces)
        self.action_space = space.Box(-1.0, 1.0, (7,), np.float64)

    # --------------------------------------------------------------------------- internals
    @property
    def sim(self) -> Any:
        """robosuite's simulator (privileged: the experts read object poses from it)."""
        return self._env.sim

    @property
    def suite_env(self) -> Any:
        return self._env

    def _fast_rendering(self) -> None:
        context = getattr(self._env.sim, "_render_context_offscreen", None)
        if context is not None:
            import mujoco

            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                         mujoco.mjtRndFlag.mjRND_SKYBOX):
                context.scn.flags[flag] = 0

    def eef_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The end effector's position and ``(w, x, y, z)`` orientation now."""
        return (np.array(self._raw["robot0_eef_pos"], dtype=np.float64),
                xyzw_to_wxyz(self._raw["robot0_eef_quat"]))

    def raw_observation(self) -> dict[str, np.ndarray]:
        """robosuite's own observation dictionary of the current step (privileged)."""
        return dict(self._raw)

    def _observe(self) -> dict[str, np.ndarray]:
        raw = self._raw
        proprio = np.concatenate([raw["robot0_eef_pos"], xyzw_to_wxyz(raw["robot0_eef_quat"]),
                                  raw["robot0_gripper_qpos"]]).astype(np.float64)
        out = {"proprio": proprio}
        if self.observation == "pixels":
            for key, camera in CAMERAS.items():
                out[key] = np.ascontiguousarray(raw[f"{camera}_image"][::-1])
        else:
            out["object"] = np.asarray(raw["object-state"], dtype=np.float64)
        return out

    def success(self) -> bool:
        return bool(self._env._check_success())

    # --------------------------------------------------------------------------- gymnasium
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        # robosuite samples placements from NumPy's global generator: seed it for this reset
        # only, and give the caller's state back
        saved = np.random.get_state()  # noqa: NPY002
        try:
            np.random.seed(int(seed) % 2**32)  # noqa: NPY002
            self._raw = self._env.reset()
        finally:
            np.random.set_state(saved)  # noqa: NPY002
        self._fast_rendering()
        self._steps = 0
        return self._observe(), {"success": self.success()}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool,
                                         dict[str, Any]]:
        if not self._raw:
            raise RuntimeError("step: call reset() first")
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (7,):
            raise ValueError(f"action: expected 7 values (dx, dy, dz, drx, dry, drz, "
                             f"close_gripper), got shape {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action: contains NaN or infinite values: {action}")
        self._raw, _, _, _ = self._env.step(np.clip(action, -1.0, 1.0))
        self._steps += 1
        success = self.success()
        truncated = self._steps >= self.max_episode_steps
        return self._observe(), float(success), success, truncated and not success, {
            "success": success}

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        frame = self._env.sim.render(camera_name="agentview", width=256, height=256)
        return np.ascontiguousarray(frame[::-1])

    def close(self) -> None:
        env = getattr(self, "_env", None)
        if env is not None:
            env.close()
            self._env = None
