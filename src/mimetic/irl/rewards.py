"""The reward models of the continuous inverse-RL loop (:mod:`mimetic.irl.continuous`): what
each method learns and how it turns transitions into the policy's reward.

- GAIL (Ho & Ermon 2016): ``r = -log(1 - D(s, a))`` of the discriminator
  (:func:`mimetic.irl.adversarial.gail_reward`);
- AIRL (Fu et al. 2018): the shaped ``f(s, a, s') = g(s, a) + gamma h(s') - h(s)`` (minus
  ``log pi`` where the entropy is in the reward); the learned reward is ``g``;
- GCL (Finn et al. 2016): ``r = -c_theta(s', a)`` of the cost network;
- :class:`FrozenReward`: a fixed reward function (re-optimisation), :class:`TrueReward`: the
  environment's own (plain PPO through the same loop).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from mimetic.irl.adversarial import AIRLRewardNetwork, DiscriminatorNetwork, gail_reward
from mimetic.irl.gcl import CostNetwork

RewardFunction = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``reward(obs, actions, next_obs, terminated) -> (N,)`` on batches of transitions."""


class RewardModel:
    """What a method learns, and how it turns transitions into the policy's reward."""

    network: Any
    """The learned torch module (cost, discriminator, or g and h)."""

    def policy_reward(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor,
                      terminated: torch.Tensor, log_pi: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def learned_reward(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor,
                       terminated: torch.Tensor) -> torch.Tensor:
        """The reward a fresh policy is re-optimised on (and correlated with the truth)."""
        raise NotImplementedError

    def as_function(self) -> RewardFunction:
        network = copy.deepcopy(self.network).eval()
        model = copy.copy(self)
        model.network = network

        def reward(obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray,
                   terminated: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                values = model.learned_reward(*(torch.as_tensor(np.asarray(x), dtype=torch.float32)
                                                for x in (obs, actions, next_obs, terminated)))
            return values.numpy().astype(np.float64)
        return reward


class GailReward(RewardModel):
    def __init__(self, network: DiscriminatorNetwork) -> None:
        self.network = network

    def policy_reward(self, obs, actions, next_obs, terminated, log_pi):  # type: ignore[no-untyped-def]
        return gail_reward(self.network(obs, actions))

    def learned_reward(self, obs, actions, next_obs, terminated):  # type: ignore[no-untyped-def]
        return gail_reward(self.network(obs, actions))


class AirlReward(RewardModel):
    def __init__(self, network: AIRLRewardNetwork, entropy_in_reward: bool) -> None:
        self.network = network
        self.entropy_in_reward = entropy_in_reward

    def policy_reward(self, obs, actions, next_obs, terminated, log_pi):  # type: ignore[no-untyped-def]
        f = self.network.shaped(obs, actions, next_obs, terminated)
        return f - log_pi if self.entropy_in_reward else f

    def learned_reward(self, obs, actions, next_obs, terminated):  # type: ignore[no-untyped-def]
        # g of the state reached: the environments here reward the state a step reaches.
        return self.network.reward(next_obs, actions)


class GclReward(RewardModel):
    def __init__(self, network: CostNetwork) -> None:
        self.network = network

    def policy_reward(self, obs, actions, next_obs, terminated, log_pi):  # type: ignore[no-untyped-def]
        return -self.network(next_obs, actions)

    def learned_reward(self, obs, actions, next_obs, terminated):  # type: ignore[no-untyped-def]
        return -self.network(next_obs, actions)


class FrozenReward(RewardModel):
    """A fixed reward function (re-optimisation): nothing is learned."""

    def __init__(self, function: RewardFunction) -> None:
        self.function = function
        self.network = torch.nn.Identity()

    def policy_reward(self, obs, actions, next_obs, terminated, log_pi):  # type: ignore[no-untyped-def]
        values = self.function(obs.numpy(), actions.numpy(), next_obs.numpy(),
                               terminated.numpy())
        return torch.as_tensor(values, dtype=torch.float32)

    def learned_reward(self, obs, actions, next_obs, terminated):  # type: ignore[no-untyped-def]
        return self.policy_reward(obs, actions, next_obs, terminated, None)


class TrueReward(RewardModel):
    """The environment's own reward: plain PPO through the same loop (training an expert)."""

    def __init__(self) -> None:
        self.network = torch.nn.Identity()

    def learned_reward(self, obs, actions, next_obs, terminated):  # type: ignore[no-untyped-def]
        raise ValueError("TrueReward: the environment's reward is not a function of "
                         "transitions here; it is read from the environment")
