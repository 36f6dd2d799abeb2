"""How well a learned reward explains the expert: the measures of the IRL literature.

* **Expected value difference** (Levine, Popovic & Koltun 2011, "Nonlinear inverse
  reinforcement learning with Gaussian processes"): the true value of the optimal policy minus
  the true value of the policy that is optimal for the learned reward. Zero is perfect; it is
  invariant to the scale of the learned reward. The reference is ``V*``, not the
  demonstrator's own value: with noisy or suboptimal demonstrators the two differ (the
  experiments also report the demonstrations' mean return).
* **Feature-expectation distance** (Abbeel & Ng 2004): ``||mu_E - mu(pi)||_2``.
* **Reward correlation**: Pearson correlation of learned and true state rewards (IRL rewards
  are defined only up to scale and shift, so correlation, not error, is the fair comparison);
  on continuous tasks, of the learned and true rewards of the same transitions
  (:func:`transition_reward_correlation`). Both take the true reward first.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import policy_value, value_iteration

if TYPE_CHECKING:  # the tabular metrics load no torch
    from mimetic.irl.rewards import RewardFunction
    from mimetic.irl.transitions import Transitions


def optimal_value(mdp: TabularMDP, reward: np.ndarray) -> float:
    """``E_{p_0}[V*(s_0)]`` for ``reward``."""
    return policy_value(mdp, reward, value_iteration(mdp, reward).policy)


def expected_value_difference(mdp: TabularMDP, true_reward: np.ndarray,
                              learned_reward: np.ndarray | None = None, *,
                              policy: np.ndarray | None = None) -> float:
    """``V*_true - V^{pi_learned}_true`` under the MDP's start distribution.

    Args:
        true_reward: ``(S,)``.
        learned_reward: ``(S,)``; ``pi_learned`` is then the optimal policy for it.
        policy: or give ``pi_learned`` directly (e.g. an apprenticeship mixture component).
    """
    if (learned_reward is None) == (policy is None):
        raise ValueError("pass exactly one of learned_reward and policy")
    if policy is None:
        policy = value_iteration(mdp, np.asarray(learned_reward)).policy
    return optimal_value(mdp, true_reward) - policy_value(mdp, true_reward, policy)


def mixture_value_difference(mdp: TabularMDP, true_reward: np.ndarray,
                             policies: tuple[np.ndarray, ...],
                             weights: np.ndarray) -> float:
    """Expected value difference of a mixture policy (``pi_i`` drawn with prob. ``weights[i]``)."""
    if len(policies) != len(weights):
        raise ValueError(f"weights: expected {len(policies)} entries, got {len(weights)}")
    value = sum(float(w) * policy_value(mdp, true_reward, p)
                for p, w in zip(policies, weights, strict=True) if w > 0)
    return optimal_value(mdp, true_reward) - value


def feature_expectation_distance(expert: np.ndarray, learner: np.ndarray) -> float:
    """``||mu_E - mu||_2``."""
    expert, learner = np.asarray(expert), np.asarray(learner)
    if expert.shape != learner.shape:
        raise ValueError(f"feature expectations: shapes differ, {expert.shape} vs "
                         f"{learner.shape}")
    return float(np.linalg.norm(expert - learner))


def reward_correlation(true_reward: np.ndarray, learned_reward: np.ndarray) -> float:
    """Pearson correlation of two ``(S,)`` rewards (0 when either is constant)."""
    a = np.asarray(true_reward, dtype=np.float64) - np.mean(true_reward)
    b = np.asarray(learned_reward, dtype=np.float64) - np.mean(learned_reward)
    denominator = float(np.linalg.norm(a) * np.linalg.norm(b))
    return float(a @ b) / denominator if denominator > 0 else 0.0


def transition_reward_correlation(true_rewards: np.ndarray, reward: RewardFunction,
                                  transitions: Transitions) -> float:
    """Pearson correlation of the true rewards ``(N,)`` of ``transitions`` and the learned
    ``reward`` on them (0 when either is constant to 1e-12)."""
    learned = reward(transitions.observations, transitions.actions,
                     transitions.next_observations, transitions.terminated)
    true_rewards = np.asarray(true_rewards, np.float64)
    if learned.std() < 1e-12 or true_rewards.std() < 1e-12:
        return 0.0
    return float(np.corrcoef(learned, true_rewards)[0, 1])
