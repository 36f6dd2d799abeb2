"""A dense ``S x A x S`` reference implementation of one MaxEnt IRL gradient iteration.

This is the textbook layout most tabular IRL code uses (e.g. the dense transition tensor of
HumanCompatibleAI/imitation's ``mce_irl``): the transition model is a dense array and each
backup is a dense matrix-vector product (BLAS ``gemv``). It computes the same quantities as
:func:`mimetic.irl.maxent.maxent_step` and exists only so the benchmark can time both side by
side and check that their gradients agree. Memory is ``8 S^2 A`` bytes for the model alone.
"""

from __future__ import annotations

import numpy as np

from mimetic.irl.maxent import MaxEntStatistics, Variant
from mimetic.tabular.mdp import TabularMDP


def dense_transitions(mdp: TabularMDP) -> np.ndarray:
    """``(S * A, S)`` dense float64 copy of the transition model."""
    return mdp.transitions.toarray()


def dense_maxent_gradient(mdp: TabularMDP, dense: np.ndarray, theta: np.ndarray,
                          statistics: MaxEntStatistics, variant: Variant) -> np.ndarray:
    """``f_bar - sum_s D_s phi(s)`` with dense backups (no terminal states, as in the bench)."""
    num_states, num_actions = mdp.num_states, mdp.num_actions
    horizon = mdp.horizon
    assert horizon is not None
    discounts = mdp.discount ** np.arange(horizon)
    reward = mdp.features @ theta
    values = np.zeros(num_states)  # log Z_s (trajectory) or soft V (causal) at t + 1
    policy = np.empty((horizon, num_states, num_actions))
    for t in range(horizon - 1, -1, -1):
        if variant == "trajectory":
            top = values.max()
            backup = np.log(dense @ np.exp(values - top)) + top
        else:
            backup = dense @ values
        q = discounts[t] * reward[:, None] + backup.reshape(num_states, num_actions)
        q_top = q.max(axis=1, keepdims=True)
        weights = np.exp(q - q_top)
        total = weights.sum(axis=1, keepdims=True)
        policy[t] = weights / total
        values = q_top[:, 0] + np.log(total[:, 0])
    visitation = statistics.start.copy()
    expected = discounts[0] * visitation
    for t in range(horizon - 1):
        visitation = (visitation[:, None] * policy[t]).reshape(-1) @ dense
        expected = expected + discounts[t + 1] * visitation
    return statistics.expert_features - expected @ mdp.features
