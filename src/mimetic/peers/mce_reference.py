"""Reference timings for ``mimetic bench irl``: imitation's maximum causal entropy IRL passes.

Run it with the Python of a virtual environment where imitation is installed (it is not a
mimetic dependency; imitation 1.0.1 needs gymnasium 0.29), e.g.::

    python -m venv /tmp/imitation && /tmp/imitation/bin/pip install imitation==1.0.1
    mimetic bench irl --reference-python /tmp/imitation/bin/python

Arguments: ``.npz`` files written by ``mimetic bench irl``, each a tabular MDP (the sparse
transition matrix of shape (S A, S) as data/indices/indptr, a state reward, the initial
distribution and the horizon). For each it builds imitation's dense ``TabularModelPOMDP``
(not timed) and times one MCE IRL gradient iteration's passes -- ``mce_partition_fh`` (the
soft Bellman backup) and ``mce_occupancy_measures`` (the forward pass) -- and one whole
``MCEIRL.train`` iteration with a linear reward on the features, by CPU time, the minimum over
the repeats (argument ``--repeats N``, default 2). It prints one JSON list. It
imports nothing from mimetic, so it runs beside any version of it. Run it with one BLAS
thread (``mimetic bench irl`` sets ``OMP_NUM_THREADS=1`` and friends).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import scipy.sparse as sp


def case(path: str, repeats: int) -> dict:
    from imitation.algorithms import mce_irl
    from seals.base_envs import TabularModelPOMDP

    with np.load(path) as data:
        shape = tuple(int(v) for v in data["shape"])
        matrix = sp.csr_array((data["data"], data["indices"], data["indptr"]), shape=shape)
        reward, initial = data["reward"], data["initial"]
        horizon, actions = int(data["horizon"]), int(data["actions"])
        features = data["features"]
    states = shape[1]
    dense = matrix.toarray().reshape(states, actions, states)
    env = TabularModelPOMDP(transition_matrix=dense,
                            observation_matrix=np.eye(states, dtype=np.float32),
                            reward_matrix=reward, horizon=horizon, initial_state_dist=initial)
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        _, _, pi = mce_irl.mce_partition_fh(env, reward=reward)
        _, visitation = mce_irl.mce_occupancy_measures(env, pi=pi)  # (S,): summed over t
        best = min(best, time.process_time() - start)
    full = full_iteration(dense, features, reward, initial, horizon, visitation, repeats)
    return {"file": path, "states": states, "seconds": best, "full_iteration_seconds": full,
            "policy_normalised": bool(np.allclose(pi.sum(axis=-1), 1.0)),
            "visitation_total": float(visitation.sum())}


def full_iteration(dense: np.ndarray, features: np.ndarray, reward: np.ndarray,
                   initial: np.ndarray, horizon: int, occupancy: np.ndarray,
                   repeats: int) -> float:
    """CPU seconds of one ``MCEIRL.train`` iteration with a linear reward on the features
    (its passes plus the reward net's forward and backward and an Adam step)."""
    import torch
    from imitation.algorithms import mce_irl
    from imitation.rewards.reward_nets import BasicRewardNet
    from seals.base_envs import TabularModelPOMDP

    torch.set_num_threads(1)
    env = TabularModelPOMDP(transition_matrix=dense,
                            observation_matrix=features.astype(np.float32),
                            reward_matrix=reward, horizon=horizon, initial_state_dist=initial)
    net = BasicRewardNet(env.observation_space, env.action_space, use_action=False,
                         use_next_state=False, use_done=False, hid_sizes=[])
    trainer = mce_irl.MCEIRL(occupancy, env, net, rng=np.random.default_rng(0),
                             linf_eps=0.0, grad_l2_eps=0.0, log_interval=None)
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        trainer.train(max_iter=1)
        best = min(best, time.process_time() - start)
    return float(best)


def main() -> None:
    arguments = sys.argv[1:]
    repeats = 2
    if "--repeats" in arguments:
        at = arguments.index("--repeats")
        repeats = int(arguments[at + 1])
        del arguments[at:at + 2]
    import imitation

    print(json.dumps({"imitation": imitation.__version__,
                      "cases": [case(path, repeats) for path in arguments]}))


if __name__ == "__main__":
    main()
