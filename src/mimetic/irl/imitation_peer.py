"""imitation 1.0.1's GAIL and AIRL (HumanCompatibleAI/imitation) on our demonstrations and
budget, in the peer's own virtual environment (:mod:`mimetic.peers`, script
``irl_reference.py``): the comparison of ``mimetic run irl-continuous --reference-python``
and ``mimetic bench irl-continuous``."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mimetic import peers
from mimetic.irl.continuous import IrlLearnerConfig
from mimetic.irl.transitions import Transitions


def imitation_reference(python: str, algorithm: str, task: Any, demos: Transitions,
                        learner: IrlLearnerConfig, seed: int, test_seeds: Sequence[int],
                        folder: Path) -> dict[str, Any]:
    """imitation's GAIL or AIRL on the same demonstrations, environment budget and PPO
    settings as ``learner``, scored on ``test_seeds``; the script's JSON result.

    ``task`` is a :class:`mimetic.envs.irl_tasks.ContinuousIrlTask` with a ``peer_env``.
    """
    if task.peer_env is None:
        raise ValueError(f"{task.name}: imitation has no counterpart of this task")
    peers.require(python, "irl")
    folder.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(suffix=".npz", dir=folder)
    os.close(fd)
    convert = task.peer_observations or (lambda x: x)
    ends = np.zeros(len(demos), bool)
    ends[[s.stop - 1 for s in demos.episodes()]] = True
    np.savez(name, obs=convert(demos.observations), acts=demos.actions,
             next_obs=convert(demos.next_observations), dones=ends)
    ppo = learner.ppo
    payload = {"algorithm": algorithm, "env": task.peer_env,
               "max_episode_steps": task.horizon, "demonstrations": name,
               "total_timesteps": learner.steps, "n_envs": ppo.n_envs, "seed": seed,
               "ppo": {"n_steps": ppo.n_steps, "batch_size": ppo.batch_size,
                       "learning_rate": ppo.learning_rate, "n_epochs": ppo.n_epochs,
                       "ent_coef": ppo.ent_coef, "gamma": ppo.gamma,
                       "gae_lambda": ppo.gae_lambda, "clip_range": ppo.clip_range,
                       "policy_kwargs": {"net_arch": list(ppo.hidden),
                                         "log_std_init": ppo.log_std_init}},
               "demo_batch_size": min(learner.adversarial.batch_size, len(demos)),
               "n_disc_updates_per_round": learner.adversarial.updates_per_round,
               "reward_net": {"hidden": list(learner.adversarial.hidden)},
               "eval_seeds": list(test_seeds), "curve_points": 10,
               "allow_variable_horizon": bool(getattr(task, "terminates", False))}
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    try:
        return peers.run(python, "irl", request=payload, env=environment)
    finally:
        Path(name).unlink(missing_ok=True)
