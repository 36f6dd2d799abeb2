"""Reference rollouts for ``mimetic bench pusht``: gym-pusht 0.1.8 on given actions.

gym-pusht pins pymunk 6 and pygame, which clash with mimetic's gymnasium[box2d]; install it
in its own virtual environment (``--no-deps``, with its runtime dependencies by hand)::

    python -m venv /tmp/pusht-ref
    /tmp/pusht-ref/bin/pip install "pymunk>=6.6,<7" "pygame>=2.5.2,<2.7" shapely \\
        gymnasium==1.4.0 opencv-python-headless numpy
    /tmp/pusht-ref/bin/pip install --no-deps gym-pusht==0.1.8
    mimetic bench pusht --reference-python /tmp/pusht-ref/bin/python

Reads one JSON object on stdin: ``starts`` (E x 5 states), ``actions`` (E x T x 2),
``one_step_states`` (N x 5) and ``one_step_actions`` (N x 2). Prints one JSON object: the
state observations and coverages of each open-loop rollout from its start, the observation
and coverage after one action from each one-step state, and seconds per step. Imports
nothing from mimetic.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np


def main() -> None:
    from gym_pusht.envs.pusht import PushTEnv

    request = json.load(sys.stdin)
    env = PushTEnv(obs_type="state")
    trajectories, coverages = [], []
    began, steps = time.perf_counter(), 0
    for start, actions in zip(request["starts"], request["actions"], strict=True):
        observation, _ = env.reset(options={"reset_to_state": start})
        states, covered = [observation.tolist()], []
        for action in actions:
            observation, _, _, _, info = env.step(np.asarray(action))
            states.append(observation.tolist())
            covered.append(float(info["coverage"]))
            steps += 1
        trajectories.append(states)
        coverages.append(covered)
    seconds = (time.perf_counter() - began) / max(steps, 1)
    one_step, one_step_coverage = [], []
    for state, action in zip(request["one_step_states"], request["one_step_actions"],
                             strict=True):
        env.reset(options={"reset_to_state": state})
        observation, _, _, _, info = env.step(np.asarray(action))
        one_step.append(observation.tolist())
        one_step_coverage.append(float(info["coverage"]))
    print(json.dumps({"trajectories": trajectories, "coverage": coverages,
                      "one_step": one_step, "one_step_coverage": one_step_coverage,
                      "seconds_per_step": seconds, "pymunk": __import__("pymunk").version}))


if __name__ == "__main__":
    main()
