"""Gymnasium environments of mimetic, registered on import.

* ``mimetic/GridWorld-v0`` -- :func:`mimetic.tabular.gridworld.gridworld`; ``gymnasium.make``
  keyword arguments are ``GridWorldConfig`` fields (plus ``render_mode``).
* ``mimetic/ObjectWorld-v0`` -- :func:`mimetic.tabular.objectworld.objectworld`; keyword
  arguments are ``ObjectWorldConfig`` fields (plus ``render_mode``).

Registration uses string entry points, so importing this package builds nothing and imports
no environment module; ``gymnasium.make("mimetic/ObjectWorld-v0", size=8)`` does.
* ``mimetic/MetaWorld-v0`` -- :class:`mimetic.envs.metaworld.MetaWorldEnv` (extra
  ``metaworld``); keyword arguments ``task``, ``observation`` (``state`` or ``pixels``),
  ``cameras``, ``image_size``, ``max_episode_steps``, ``render_mode``.

* ``mimetic/LaneKeeping-v0`` -- :class:`mimetic.envs.lane_keeping.LaneKeepingEnv`; keyword
  arguments ``max_episode_steps`` (the horizon), ``render_mode`` and any
  ``LaneKeepingConfig`` field.
* ``mimetic/PointMass-v0`` -- :class:`mimetic.envs.point_mass.PointMassEnv`, a point mass
  with two ways past an obstacle; keyword arguments ``config``, ``max_episode_steps``,
  ``render_mode``.
* ``mimetic/CostMap-v0`` -- :class:`mimetic.envs.cost_map.CostMapEnv`, a point mass that
  crosses a hidden cost map (the inverse-RL task); keyword arguments ``config`` or any
  ``CostMapConfig`` field, ``max_episode_steps``, ``render_mode``.
* ``mimetic/PushT-v0`` -- :class:`mimetic.envs.push_t.PushTEnv` (extra ``pusht``), Push-T on
  pymunk 7; keyword arguments ``config``, ``obs_type`` (``state`` or ``pixels_agent_pos``),
  ``max_episode_steps``, ``render_mode``, ``render_size``.
* ``mimetic/Robosuite-v0`` -- :class:`mimetic.envs.robosuite.RobosuiteEnv` (extra
  ``robosuite``): Lift, Stack or PickPlaceCan with the OSC_POSE delta-pose action; keyword
  arguments ``task``, ``observation`` (``state`` or ``pixels``), ``image_size``,
  ``max_episode_steps``, ``render_mode``.

The environments truncate episodes at the MDP's own horizon, so no ``max_episode_steps``.
"""

from __future__ import annotations

import gymnasium

ENTRY_POINTS = {
    "mimetic/GridWorld-v0": "mimetic.envs.tabular:make_gridworld_env",
    "mimetic/ObjectWorld-v0": "mimetic.envs.tabular:make_objectworld_env",
    "mimetic/MetaWorld-v0": "mimetic.envs.metaworld:MetaWorldEnv",
    "mimetic/LaneKeeping-v0": "mimetic.envs.lane_keeping:LaneKeepingEnv",
    "mimetic/PointMass-v0": "mimetic.envs.point_mass:PointMassEnv",
    "mimetic/CostMap-v0": "mimetic.envs.cost_map:CostMapEnv",
    "mimetic/PushT-v0": "mimetic.envs.push_t:PushTEnv",
    "mimetic/Robosuite-v0": "mimetic.envs.robosuite:RobosuiteEnv",
}


def _register() -> None:
    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in gymnasium.registry:  # a re-import must not re-register (and warn)
            gymnasium.register(id=env_id, entry_point=entry_point)


_register()
