"""Adversarial inverse RL: GAIL (Ho & Ermon 2016) and AIRL (Fu, Luo & Levine 2018).

Both train a discriminator ``D`` to tell demonstrated transitions (label 1) from the current
policy's (label 0) with the logistic loss, and reward the policy by the discriminator.

GAIL -- Ho, J. & Ermon, S. (2016), "Generative adversarial imitation learning", NeurIPS::

    D(s, a) = sigmoid(d_psi(s, a))                       d_psi: DiscriminatorNetwork
    r(s, a) = -log(1 - D(s, a)) = softplus(d_psi(s, a))  gail_reward

AIRL -- Fu, J., Luo, K. & Levine, S. (2018), "Learning robust rewards with adversarial
inverse reinforcement learning", ICLR::

    f(s, a, s') = g_theta(s) + gamma h_phi(s') - h_phi(s)     airl_shaped_reward
    D(s, a, s') = exp f / (exp f + pi(a|s))   i.e.  logit = f - log pi(a|s)   airl_logits
    policy reward  log D - log(1 - D) = f - log pi(a|s)

``g_theta(s)`` is the disentangled, state-only reward that transfers; ``h_phi`` is the
shaping potential. At a terminal ``s'`` the potential of ``s'`` is zero (``gamma (1 - done)``).
The ``-log pi`` term of the policy reward is an entropy bonus in expectation; the loop adds
it per step (``AdversarialConfig.entropy_in_reward``) or leaves entropy to the RL step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from torch import nn

from mimetic.core.configs import check_choices
from mimetic.nn.encoders import ACTIVATIONS, MLP


@dataclass(frozen=True)
class AdversarialConfig:
    """Settings of the GAIL / AIRL discriminator."""

    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of d_psi (GAIL) or of g_theta and h_phi (AIRL)."""
    activation: Literal["relu", "tanh"] = "relu"
    """Hidden activation (imitation's reward networks use ReLU)."""
    learning_rate: float = 1e-3
    """Adam step size of the discriminator (imitation's default, torch's Adam default)."""
    updates_per_round: int = 4
    """Discriminator steps after each batch of rollouts."""
    batch_size: int = 512
    """Transitions per side (demonstration, policy) in each discriminator step."""
    entropy_in_reward: bool = False
    """AIRL: reward the policy by f - log pi (the paper's log D - log(1-D)); False: by f."""
    state_only: bool = True
    """AIRL: g depends on s only (the disentangled reward); False: g(s, a)."""
    weight_decay: float = 0.0
    """L2 penalty on the discriminator's weights."""
    normalisation: Literal["running", "demonstrations"] = "running"
    """Input scaling: running statistics of every batch the discriminator trains on
    (demonstrations and policy samples), or the demonstrations' fixed mean and std (which
    make a policy action outside a near-constant expert action look huge)."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden: expected positive widths, got {self.hidden}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate}")
        for name in ("updates_per_round", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay: expected >= 0, got {self.weight_decay}")


Algorithm = Literal["gail", "airl"]


# ---------------------------------------------------------------------------- pure math
def airl_shaped_reward(g: torch.Tensor, h_state: torch.Tensor, h_next: torch.Tensor,
                       gamma: float, dones: torch.Tensor) -> torch.Tensor:
    """``f = g(s) + gamma (1 - done) h(s') - h(s)``."""
    return g + gamma * (1.0 - dones.to(g.dtype)) * h_next - h_state


def airl_logits(f: torch.Tensor, log_pi: torch.Tensor) -> torch.Tensor:
    """Logit of ``D = exp f / (exp f + pi)``: ``f - log pi(a|s)``."""
    return f - log_pi


def gail_reward(logits: torch.Tensor) -> torch.Tensor:
    """``-log(1 - D)`` with ``D = sigmoid(logits)``: ``softplus(logits)``."""
    return F.softplus(logits)


def discriminator_loss(expert_logits: torch.Tensor, policy_logits: torch.Tensor
                       ) -> torch.Tensor:
    """Logistic loss with demonstrations labelled 1 and policy samples 0 (mean per side)."""
    return (F.binary_cross_entropy_with_logits(expert_logits, torch.ones_like(expert_logits))
            + F.binary_cross_entropy_with_logits(policy_logits,
                                                 torch.zeros_like(policy_logits)))


def discriminator_accuracy(expert_logits: torch.Tensor, policy_logits: torch.Tensor) -> float:
    """Share of both sides classified correctly (0.5 each side weighted)."""
    return 0.5 * float((expert_logits > 0).float().mean() + (policy_logits < 0).float().mean())


# ---------------------------------------------------------------------------- networks
class Standardiser(nn.Module):
    """``(x - mean) / std`` with fixed statistics, or running ones that :meth:`observe`
    accumulates over every batch seen (cumulative mean and variance, as imitation's
    ``RunningNorm``); saved with the network's weights."""

    def __init__(self, dim: int, mean: torch.Tensor | None = None,
                 std: torch.Tensor | None = None, eps: float = 1e-5) -> None:
        super().__init__()
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim) if mean is None else mean.float())
        self.register_buffer("std", torch.ones(dim) if std is None else std.float())
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim))
        self.mean: torch.Tensor
        self.std: torch.Tensor
        self.count: torch.Tensor
        self.var: torch.Tensor

    def observe(self, x: torch.Tensor) -> None:
        """Merge a batch ``(N, dim)`` into the running statistics (Chan et al.'s update)."""
        x = x.detach().reshape(-1, self.mean.shape[0]).float()
        n = x.shape[0]
        if n == 0:
            return
        batch_mean, batch_var = x.mean(0), x.var(0, unbiased=False)
        total = float(self.count) + n
        delta = batch_mean - self.mean if float(self.count) > 0 else torch.zeros_like(batch_mean)
        old = float(self.count)
        mean = self.mean + delta * n / total if old > 0 else batch_mean
        var = ((self.var * old + batch_var * n + delta ** 2 * old * n / total) / total
               if old > 0 else batch_var)
        self.mean.copy_(mean)
        self.var.copy_(var)
        self.std.copy_(torch.sqrt(var + self.eps))
        self.count.fill_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class DiscriminatorNetwork(nn.Module):
    """GAIL's ``d_psi(s, a)`` (logits); inputs standardised by the demonstrations' stats."""

    def __init__(self, obs_dim: int, act_dim: int, config: AdversarialConfig,
                 mean: torch.Tensor | None = None, std: torch.Tensor | None = None) -> None:
        super().__init__()
        self.scale = Standardiser(obs_dim + act_dim, mean, std)
        self.net = MLP(obs_dim + act_dim, config.hidden, 1, ACTIVATIONS[config.activation])

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(self.scale(torch.cat([states, actions], dim=-1))).squeeze(-1)

    def observe(self, states: torch.Tensor, actions: torch.Tensor) -> None:
        """Update running input statistics (``normalisation='running'``)."""
        self.scale.observe(torch.cat([states, actions], dim=-1))


class AIRLRewardNetwork(nn.Module):
    """AIRL's ``g_theta`` (reward) and ``h_phi`` (potential); ``f`` by :meth:`shaped`, with
    the RL step's discount ``gamma``."""

    def __init__(self, obs_dim: int, act_dim: int, config: AdversarialConfig, gamma: float,
                 mean: torch.Tensor | None = None, std: torch.Tensor | None = None) -> None:
        super().__init__()
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma: expected in (0, 1], got {gamma}")
        self.config = config
        self.gamma = gamma
        self.state_scale = Standardiser(obs_dim, None if mean is None else mean[:obs_dim],
                                         None if std is None else std[:obs_dim])
        self.action_scale = Standardiser(act_dim, None if mean is None else mean[obs_dim:],
                                          None if std is None else std[obs_dim:])
        g_inputs = obs_dim if config.state_only else obs_dim + act_dim
        activation = ACTIVATIONS[config.activation]
        self.g = MLP(g_inputs, config.hidden, 1, activation)
        self.h = MLP(obs_dim, config.hidden, 1, activation)

    def reward(self, states: torch.Tensor, actions: torch.Tensor | None = None
               ) -> torch.Tensor:
        """The disentangled reward ``g_theta(s)`` (``g(s, a)`` unless ``state_only``)."""
        inputs = self.state_scale(states)
        if not self.config.state_only:
            if actions is None:
                raise ValueError("actions: AIRL with state_only=False needs actions")
            inputs = torch.cat([inputs, self.action_scale(actions)], dim=-1)
        return self.g(inputs).squeeze(-1)

    def observe(self, states: torch.Tensor, actions: torch.Tensor) -> None:
        """Update running input statistics (``normalisation='running'``)."""
        self.state_scale.observe(states)
        self.action_scale.observe(actions)

    def potential(self, states: torch.Tensor) -> torch.Tensor:
        return self.h(self.state_scale(states)).squeeze(-1)

    def shaped(self, states: torch.Tensor, actions: torch.Tensor, next_states: torch.Tensor,
               dones: torch.Tensor) -> torch.Tensor:
        """``f(s, a, s')``."""
        return airl_shaped_reward(self.reward(states, actions), self.potential(states),
                                  self.potential(next_states), self.gamma, dones)
