"""Meta-World (Yu et al. 2019, "Meta-World: a benchmark and evaluation for multi-task and meta
reinforcement learning", CoRL) tasks with their shipped scripted policies as experts.

:class:`MetaWorldEnv` wraps one goal-observable Sawyer task (``pick-place-v3``, ``push-v3``,
``drawer-open-v3``, ...). Each ``reset(seed=s)`` draws a fresh object and goal placement from
``s``. What the learner observes is chosen by ``observation``:

* ``"state"``: the task's 39-D state vector (hand, gripper, object poses, goal);
* ``"pixels"``: ``s = (third-person view, wrist view, proprio)`` as in HYDRA (Belkhale, Cui &
  Sadigh 2023): a dict with one ``(H, W, 3)`` uint8 image per camera (default ``corner`` and
  the gripper camera ``gripperPOV``) and ``proprio`` (hand position and gripper opening, 4-D).

Images are rendered with MuJoCo's offscreen renderer, shadows, reflections, skybox and
multisampling off (about 25x faster than the defaults, and plenty for learning). Headless
machines need ``MUJOCO_GL=egl`` (set here when no display is present).

:class:`MetaWorldExpert` queries the scripted policy on the true state, whatever the learner
observes, so it can label any state DAgger visits. ``info["success"]`` is Meta-World's own
success flag.

Needs the optional extra ``metaworld`` (``pip install 'mimetic[metaworld]'``: metaworld 3.1.1,
which pins MuJoCo 3.3.0).
"""

from __future__ import annotations

import atexit
import importlib
import importlib.util
import os
import re
import warnings
import weakref
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np

from mimetic.envs.tasks import headless_gl

_OPEN_ENVS: weakref.WeakSet[MetaWorldEnv] = weakref.WeakSet()
_EXIT_HOOK: list[bool] = []


def _close_renderers() -> None:
    # EGL contexts freed during interpreter teardown print tracebacks; free them first
    for env in list(_OPEN_ENVS):
        env.close_renderers()


def _register_exit_hook() -> None:
    # registered after mujoco's EGL module (imported with the first renderer), so that it
    # runs before mujoco terminates the EGL display (atexit runs last-in, first-out)
    if not _EXIT_HOOK:
        atexit.register(_close_renderers)
        _EXIT_HOOK.append(True)


CAMERAS = ("topview", "corner", "corner2", "corner3", "corner4", "behindGripper", "gripperPOV")


def require_metaworld() -> None:
    """Raise a clear error when the metaworld extra is missing."""
    if importlib.util.find_spec("metaworld") is None:
        raise ModuleNotFoundError(
            "Meta-World tasks need the optional extra 'metaworld': pip install "
            "'mimetic[metaworld]' (metaworld 3.1.1 with MuJoCo 3.3.0)")


headless_gl()


def task_names() -> list[str]:
    """Every Meta-World v3 task name (``pick-place-v3``, ...)."""
    require_metaworld()
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    return sorted(ALL_V3_ENVIRONMENTS)


def scripted_policy(task: str) -> Any:
    """Meta-World's shipped scripted policy for ``task`` (``pick-place-v3`` ->
    ``SawyerPickPlaceV3Policy``)."""
    require_metaworld()
    policies = importlib.import_module("metaworld.policies")
    name = "Sawyer" + "".join(part.capitalize() for part in re.split(r"[-_]", task)) + "Policy"
    cls = getattr(policies, name, None)
    if cls is None:
        raise ValueError(f"task: Meta-World ships no scripted policy {name} for {task!r}")
    # the shipped policies warn on every call that their gains exceed the action bounds
    # (the env clips, as intended)
    warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high")
    return cls()


class MetaWorldEnv(gymnasium.Env):
    """One Meta-World task as a seeded Gymnasium env with state or camera observations.

    Args:
        task: Meta-World v3 task name, e.g. ``pick-place-v3``.
        observation: ``state`` (39-D vector), ``pixels`` (cameras + ``proprio`` dict) or
            ``all`` (that dict and ``state``).
        cameras: camera names for ``pixels`` (see :data:`CAMERAS`).
        image_size: side of the square camera images.
        max_episode_steps: truncation (Meta-World's own limit is 500).
        render_mode: ``rgb_array`` renders ``render_camera`` at ``render_size`` for videos.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 40}  # noqa: RUF012

    def __init__(self, task: str = "pick-place-v3", observation: str = "state",
                 cameras: Sequence[str] = ("corner", "gripperPOV"), image_size: int = 64,
                 max_episode_steps: int = 150, render_mode: str | None = None,
                 render_camera: str = "corner", render_size: int = 256) -> None:
        require_metaworld()
        headless_gl()
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE

        key = f"{task}-goal-observable"
        if key not in ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE:
            raise ValueError(f"task: unknown Meta-World task {task!r}; expected one of "
                             f"{', '.join(task_names())}")
        if observation not in ("state", "pixels", "all"):
            raise ValueError(f"observation: expected 'state', 'pixels' or 'all', got "
                             f"{observation!r}")
        for camera in [*cameras, render_camera]:
            if camera not in CAMERAS:
                raise ValueError(f"cameras: unknown camera {camera!r}; expected one of "
                                 f"{', '.join(CAMERAS)}")
        if observation != "state" and not cameras:
            raise ValueError("cameras: pixel observations need at least one camera")
        if image_size < 8 or max_episode_steps < 1:
            raise ValueError(f"image_size >= 8 and max_episode_steps >= 1 expected, got "
                             f"{image_size} and {max_episode_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.task, self.observation, self.cameras = task, observation, tuple(cameras)
        self.image_size, self.max_episode_steps = int(image_size), int(max_episode_steps)
        self.render_mode, self.render_camera, self.render_size = (render_mode, render_camera,
                                                                  int(render_size))
        self.sim = ALL_V3_ENVIRONMENTS_GOAL_OBSERVABLE[key](seed=0)  # type: ignore[call-arg]
        self.sim.max_path_length = max(self.sim.max_path_length, self.max_episode_steps)
        self.action_space = self.sim.action_space
        state_space = gymnasium.spaces.Box(-np.inf, np.inf, (39,), np.float64)
        if observation == "state":
            self.observation_space = state_space
        else:
            image = gymnasium.spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
            spaces: dict[str, gymnasium.spaces.Space[Any]] = {camera: image
                                                              for camera in self.cameras}
            spaces["proprio"] = gymnasium.spaces.Box(-np.inf, np.inf, (4,), np.float32)
            if observation == "all":
                spaces["state"] = state_space
            self.observation_space = gymnasium.spaces.Dict(spaces)
        self.state = np.zeros(39)
        self._renderers: dict[int, Any] = {}
        self._steps = 0

    # -------------------------------------------------------------------------- rendering
    def _renderer(self, size: int) -> Any:
        import mujoco

        if size not in self._renderers:
            self.sim.model.vis.quality.offsamples = 0
            try:
                renderer = mujoco.Renderer(self.sim.model, size, size)
            except Exception as error:
                raise RuntimeError(
                    f"camera images: MuJoCo could not create an OpenGL context "
                    f"(MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}). On a headless machine set "
                    f"MUJOCO_GL=egl before anything imports mujoco: {error}") from error
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                         mujoco.mjtRndFlag.mjRND_SKYBOX):
                renderer.scene.flags[flag] = False
            self._renderers[size] = renderer
            _OPEN_ENVS.add(self)
            _register_exit_hook()
        return self._renderers[size]

    def camera_image(self, camera: str, size: int | None = None) -> np.ndarray:
        """``(size, size, 3)`` uint8 view from ``camera`` of the current state."""
        renderer = self._renderer(size or self.image_size)
        renderer.update_scene(self.sim.data, camera=camera)
        return np.array(renderer.render(), dtype=np.uint8)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.camera_image(self.render_camera, self.render_size)

    def _observe(self, state: np.ndarray) -> Any:
        self.state = np.asarray(state, dtype=np.float64).copy()
        if self.observation == "state":
            return self.state.copy()
        observation = {camera: self.camera_image(camera) for camera in self.cameras}
        observation["proprio"] = self.state[:4].astype(np.float32)
        if self.observation == "all":
            observation["state"] = self.state.copy()
        return observation

    # ------------------------------------------------------------------------ interface
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(2**31))
        self.sim.seed(int(seed))
        self.sim._freeze_rand_vec = False  # a fresh object / goal placement ...
        self.sim.seeded_rand_vec = True  # ... drawn from the env's generator, not np.random
        state, info = self.sim.reset()
        self._steps = 0
        return self._observe(state), dict(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (4,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action: expected 4 finite values, got {action}")
        state, reward, _, _, info = self.sim.step(np.clip(action, -1.0, 1.0))
        self._steps += 1
        info = dict(info)
        info["success"] = bool(info.get("success", 0.0))
        truncated = self._steps >= self.max_episode_steps
        return self._observe(state), float(reward), False, truncated, info

    def close_renderers(self) -> None:
        """Free the offscreen renderers (re-created on the next image)."""
        for renderer in self._renderers.values():
            try:
                renderer.close()
            except Exception:
                pass
        self._renderers.clear()

    def close(self) -> None:
        self.close_renderers()
        self.sim.close()


class MetaWorldExpert:
    """Meta-World's scripted policy for ``task``, queried on the true state.

    ``label(observation, env)`` uses ``observation`` when it is the 39-D state, else the
    state held by ``env`` (a :class:`MetaWorldEnv`, possibly wrapped).
    """

    def __init__(self, task: str) -> None:
        self.task = task
        self.policy = scripted_policy(task)

    def label(self, observation: Any, env: Any = None) -> np.ndarray:
        state = None
        if isinstance(observation, dict) and "state" in observation:
            state = np.asarray(observation["state"], dtype=np.float64)
        elif not isinstance(observation, dict) and np.shape(observation) == (39,):
            state = np.asarray(observation, dtype=np.float64)
        elif env is not None:
            state = np.asarray(env.get_wrapper_attr("state"), dtype=np.float64)
        if state is None:
            raise ValueError("observation: the Meta-World expert needs the 39-D state or the "
                             "environment to read it from")
        action = np.asarray(self.policy.get_action(state), dtype=np.float64)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def __call__(self, observation: Any, env: Any = None) -> np.ndarray:
        return self.label(observation, env)
