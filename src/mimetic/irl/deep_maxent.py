"""Maximum Entropy Deep IRL (Wulfmeier, Ondruska & Posner 2015, "Maximum Entropy Deep Inverse
Reinforcement Learning", arXiv:1507.04888) on sparse tabular MDPs.

Model: the reward is a neural network of the state features, ``r_theta(s) = g(phi(s); theta)``,
the same small MLP applied to every state (the paper's network "of width one", a fully
convolutional network with 1 x 1 kernels). The demonstrations' MaxEnt log-likelihood
``L_D(r)`` is that of :mod:`mimetic.irl.maxent`; only the map from parameters to the state
reward changes, so the learner is the linear one with the chain rule in the middle.

Symbols of the paper and their names here::

    f = phi(s)        mdp.features, standardised: (phi - feature_mean) / feature_scale
    g(f, theta)       reward_module; r = network_reward(module, inputs), (S,)
    mu_D              MaxEntStatistics.expert_visitation       (S,) discounted state counts
    E[mu]             MaxEntRewardStep.state_visitation        (S,) the model's D_s
    dL_D/dr           MaxEntRewardStep.reward_gradient         = mu_D - E[mu]
    dL_D/dtheta       (dL_D/dr)^T dr/dtheta                     backpropagated by autograd
    L_theta           -(weight_decay / 2) |theta|^2             the paper's l2 prior on weights

One iteration (the paper's Algorithm 1)::

    r         = g(phi; theta)                 the network on every state's features
    pi, E[mu] = maxent_reward_step(mdp, r)    backward pass (soft value iteration) and
                                              forward pass: the tabular MaxEnt machinery
    dL/dr     = mu_D - E[mu]
    theta    <- Adam(theta, dL/dr . dr/dtheta - weight_decay * theta)

The chain rule is carried out by the surrogate loss ``-(dL/dr) . r`` with ``dL/dr`` held
constant (:func:`maxent_surrogate_loss`): its autograd gradient with respect to any parameter
is ``-dL_D/dtheta``, whatever the network. With a linear module ``r = Phi w`` this is exactly
the linear MaxEnt gradient ``Phi^T (mu_D - E[mu])`` (tested).

Where this departs from the paper: the finite-horizon model of :mod:`mimetic.irl.maxent`
(``gamma^t`` folded into the reward) replaces the discounted infinite horizon; the default
variant is the causal one (soft value iteration, whose gradient is exact on stochastic
dynamics); Adam replaces plain gradient ascent; the inputs are standardised per feature (the
statistics travel in :class:`DeepMaxEntResult`); and the iterate returned is chosen as below.

Which iterate is returned (``keep``)
    On stochastic dynamics the empirical visitation ``mu_D`` of a few demonstrations is in
    general not the visitation of *any* policy (the demonstrators were lucky or unlucky in
    where the slips took them). A linear reward of ``k`` features only has to match ``k``
    feature counts; a network that can shape every state's reward tries to match all ``S``
    counts, and the ascent direction ``mu_D - E[mu]`` then never vanishes: the MaxEnt
    objective grows without bound while the demonstrations' log-likelihood peaks and falls
    (on a 32 x 32 ObjectWorld with 8 demonstrations: objective -51 -> 20666 and
    log-likelihood -77 -> -44 -> -1711 over 500 Adam steps, rewards of order 1e4). The
    paper's l2 prior does not stop it (a ReLU network's output grows faster than the squared
    norm of its weights). The default keeps the parameters with the highest
    demonstration log-likelihood seen, the quantity the paper sets out to maximise, which
    also makes the result insensitive to ``max_iterations`` past that peak.

Any ``torch.nn.Module`` that maps ``(S, k)`` inputs to ``(S,)`` or ``(S, 1)`` rewards can be
trained in place of the MLP (``deep_maxent_irl(..., reward_module=...)``), e.g. the cost
network of Guided Cost Learning.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

from mimetic.core.configs import check_choices
from mimetic.core.executor import limit_threads
from mimetic.core.seeding import SeedLike, derive, stream, torch_seed
from mimetic.core.types import TrajectorySet
from mimetic.irl.maxent import (
    LocalPolicy,
    MaxEntRewardStep,
    MaxEntStatistics,
    Variant,
    demonstration_statistics,
    maxent_reward_step,
)
from mimetic.nn.encoders import ACTIVATIONS, MLP
from mimetic.nn.init import initialize, untouched_global_generator
from mimetic.tabular.mdp import TabularMDP

Activation = Literal["relu", "tanh", "elu", "softplus"]
INIT = 0
"""Child of the learner's seed stream that draws the network's initial weights."""


@dataclass(frozen=True)
class DeepMaxEntConfig:
    """Settings of Maximum Entropy Deep IRL."""

    hidden: tuple[int, ...] = (32, 32)
    """Hidden layer widths of the reward MLP (empty: an affine reward of the features)."""
    activation: Activation = "relu"
    """Nonlinearity between the hidden layers."""
    learning_rate: float = 0.01
    """Adam step size."""
    weight_decay: float = 1e-3
    """The paper's l2 prior on the network weights: (weight_decay / 2) |theta|^2."""
    max_iterations: int = 200
    """Upper bound on gradient iterations (one backward and forward pass each)."""
    tolerance: float = 1e-3
    """Converged when max |dL/dr| per time step (dL/dr / sum_t gamma^t) is below this."""
    variant: Variant = "causal"
    """MaxEnt model: 'causal' (soft value iteration) or 'trajectory' (Ziebart 2008)."""
    local_policy: LocalPolicy = "time-indexed"
    """P_t(a|s) per time step (exact), or one stationary P(a|s) (see maxent_reward_step)."""
    start: Literal["demonstrations", "mdp"] = "demonstrations"
    """Initial D of the forward pass: the demonstrations' start states, or the MDP's p0."""
    standardise: bool = True
    """Feed the network (phi - mean) / std per feature (over states) instead of raw phi."""
    keep: Literal["best-log-likelihood", "last"] = "best-log-likelihood"
    """Return the iterate of highest demonstration log-likelihood, or the last one."""
    seed: int = 0
    """Seed of the initial weights (a child of the caller's stream inside an outer loop)."""
    threads: int = 1
    """torch and BLAS threads while learning (restored afterwards); tiny nets need one."""

    def __post_init__(self) -> None:
        check_choices(self)
        if any(width < 1 for width in self.hidden):
            raise ValueError(f"hidden: expected positive layer widths, got {self.hidden}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate}")
        if not self.weight_decay >= 0:
            raise ValueError(f"weight_decay: expected >= 0, got {self.weight_decay}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations: expected >= 1, got {self.max_iterations}")
        if not self.tolerance >= 0:
            raise ValueError(f"tolerance: expected >= 0, got {self.tolerance}")
        if self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed}")
        if self.threads < 1:
            raise ValueError(f"threads: expected >= 1, got {self.threads}")


# ------------------------------------------------------------------------------ the network
def reward_network(num_features: int, hidden: tuple[int, ...] = (32, 32),
                   activation: Activation = "relu") -> nn.Sequential:
    """``k -> hidden... -> 1`` MLP in float64 (weights from torch's default initialiser; see
    :func:`build_reward_network` for seeded weights)."""
    if num_features < 1:
        raise ValueError(f"num_features: expected >= 1, got {num_features}")
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation: expected one of {sorted(ACTIVATIONS)}, got "
                         f"{activation!r}")
    return MLP(num_features, hidden, 1, ACTIVATIONS[activation]).double()


def build_reward_network(num_features: int, config: DeepMaxEntConfig,
                         generator: torch.Generator) -> nn.Sequential:
    """:func:`reward_network` with its initial weights drawn from ``generator`` (torch's global
    generator is neither read nor advanced)."""
    with untouched_global_generator():
        network = reward_network(num_features, config.hidden, config.activation)
    initialize(network, generator)
    return network


def standardisation(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(mean, scale)`` per feature over the states of ``features`` ``(S, k)``; a constant
    feature gets scale 1 (it becomes 0, not a division by zero)."""
    features = np.asarray(features, dtype=np.float64)
    if features.ndim != 2:
        raise ValueError(f"features: expected (S, k), got shape {features.shape}")
    mean = features.mean(axis=0)
    scale = features.std(axis=0)
    scale[scale < 1e-12] = 1.0
    return mean, scale


def network_reward(module: nn.Module, inputs: torch.Tensor) -> torch.Tensor:
    """``(S,)`` state rewards of ``module`` on ``inputs`` ``(S, k)``.

    Raises:
        ValueError: the module returns anything but ``(S,)`` or ``(S, 1)``.
    """
    output = module(inputs)
    count = inputs.shape[0]
    if output.shape == (count, 1):
        return output[:, 0]
    if output.shape != (count,):
        raise ValueError(f"reward_module: expected an output of shape (S,) or (S, 1) = "
                         f"({count}, 1) for inputs {tuple(inputs.shape)}, got "
                         f"{tuple(output.shape)}")
    return output


def maxent_surrogate_loss(reward: torch.Tensor, reward_gradient: np.ndarray) -> torch.Tensor:
    """``-(dL/dr) . r`` with ``dL/dr`` ``(S,)`` held constant: backpropagating it gives
    ``-dL_D/dtheta`` for every parameter behind ``reward`` ``(S,)``."""
    if reward.shape != reward_gradient.shape:
        raise ValueError(f"reward_gradient: expected shape {tuple(reward.shape)}, got "
                         f"{reward_gradient.shape}")
    weights = torch.as_tensor(reward_gradient, dtype=reward.dtype, device=reward.device)
    return -(weights * reward).sum()


def backpropagate_maxent(mdp: TabularMDP, module: nn.Module, inputs: torch.Tensor,
                         statistics: MaxEntStatistics, variant: Variant = "causal",
                         local_policy: LocalPolicy = "time-indexed") -> MaxEntRewardStep:
    """One MaxEnt evaluation at ``r = module(inputs)``; accumulates ``-dL_D/dtheta`` into the
    ``.grad`` of ``module``'s parameters (zero them first) and returns the step."""
    reward = network_reward(module, inputs)
    step = maxent_reward_step(mdp, reward.detach().cpu().numpy().astype(np.float64),
                              statistics, variant, local_policy)
    maxent_surrogate_loss(reward, step.reward_gradient).backward()
    return step


# ------------------------------------------------------------------------------ the learner
@dataclass(frozen=True)
class DeepMaxEntResult:
    """Outcome of deep_maxent_irl.

    Attributes:
        reward: (S,) learned state reward g(phi(s); theta).
        module: the trained reward module (the one passed in, trained in place, or the MLP).
        feature_mean, feature_scale: (k,) the input standardisation (phi - mean) /
            scale (zeros and ones with standardise=False); reward_of applies it.
        policy: (T, S, A) the MaxEnt policy at reward ((S, A) when stationary).
        log_likelihood: per iteration (see MaxEntStep).
        objective: per iteration, L_D(r) - (weight_decay / 2) |theta|^2.
        gradient_norm: max |dL/dr| per iteration.
        converged: whether the tolerance was met before max_iterations.
    """

    reward: np.ndarray
    module: nn.Module
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    policy: np.ndarray
    log_likelihood: list[float] = field(default_factory=list)
    objective: list[float] = field(default_factory=list)
    gradient_norm: list[float] = field(default_factory=list)
    converged: bool = False

    @property
    def iterations(self) -> int:
        return len(self.log_likelihood)

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The trained module's parameters and buffers."""
        return self.module.state_dict()

    def reward_of(self, features: np.ndarray) -> np.ndarray:
        """``(S',)`` rewards of the learned model on another world's features ``(S', k)``
        (the transfer setting of Levine et al. 2011), standardised with this world's stats."""
        features = np.asarray(features, dtype=np.float64)
        if features.ndim != 2 or features.shape[1] != self.feature_mean.size:
            raise ValueError(f"features: expected (S, {self.feature_mean.size}), got shape "
                             f"{features.shape}")
        parameter = _first_parameter(self.module)
        inputs = torch.as_tensor((features - self.feature_mean) / self.feature_scale,
                                 dtype=parameter.dtype, device=parameter.device)
        with torch.no_grad():
            return network_reward(self.module, inputs).double().cpu().numpy()


def _first_parameter(module: nn.Module) -> torch.Tensor:
    for parameter in module.parameters():
        return parameter
    raise ValueError("reward_module: expected a module with trainable parameters, got one "
                     "with none")


def deep_maxent_irl(mdp: TabularMDP, demonstrations: TrajectorySet,
                    config: DeepMaxEntConfig | None = None, *,
                    reward_module: nn.Module | None = None, seed: SeedLike | None = None,
                    progress: bool = True) -> DeepMaxEntResult:
    """Learn a neural state reward by maximising the demonstrations' MaxEnt log-likelihood.

    Args:
        reward_module: a module mapping ``(S, k)`` inputs (in its parameters' dtype) to
            ``(S,)`` or ``(S, 1)`` rewards, trained in place; default a fresh
            :func:`build_reward_network` (``config.hidden``, ``config.activation`` and
            ``config.seed`` only shape that default).
        seed: an outer loop's stream; the initial weights then come from its child
            ``config.seed`` (see :func:`mimetic.core.seeding.derive`).

    Raises:
        ValueError: bad demonstrations (see
            :func:`~mimetic.irl.maxent.demonstration_statistics`), a module with no trainable
            parameters or of the wrong output shape, or a reward that stops being finite.
    """
    config = config or DeepMaxEntConfig()
    statistics = demonstration_statistics(mdp, demonstrations, config.start)
    features = np.asarray(mdp.features, dtype=np.float64)
    if config.standardise:
        mean, scale = standardisation(features)
    else:
        mean, scale = np.zeros(mdp.num_features), np.ones(mdp.num_features)
    horizon_scale = float(np.sum(mdp.discount ** np.arange(mdp.horizon)))  # type: ignore[arg-type]
    log_likelihoods: list[float] = []
    objectives: list[float] = []
    gradient_norms: list[float] = []
    converged = False
    step: MaxEntRewardStep | None = None
    best: tuple[float, dict[str, torch.Tensor], MaxEntRewardStep] | None = None
    with limit_threads(config.threads):
        if reward_module is None:
            generator = torch.Generator().manual_seed(
                torch_seed(stream(derive(seed, config.seed), INIT)))
            module: nn.Module = build_reward_network(mdp.num_features, config, generator)
        else:
            module = reward_module
        parameters = [p for p in module.parameters() if p.requires_grad]
        if not parameters:
            raise ValueError("reward_module: expected a module with trainable parameters, "
                             "got one with none")
        inputs = torch.as_tensor((features - mean) / scale, dtype=parameters[0].dtype,
                                 device=parameters[0].device)
        # torch's weight_decay adds weight_decay * theta to the loss gradient: the l2 prior
        optimizer = torch.optim.Adam(parameters, lr=config.learning_rate,
                                     weight_decay=config.weight_decay)
        bar = tqdm(range(config.max_iterations), desc=f"deep MaxEnt IRL ({config.variant})",
                   disable=not progress, leave=False)
        for _ in bar:
            optimizer.zero_grad(set_to_none=True)
            step = backpropagate_maxent(mdp, module, inputs, statistics, config.variant,
                                        config.local_policy)
            with torch.no_grad():
                penalty = 0.5 * config.weight_decay * float(
                    sum(torch.sum(p.double() ** 2) for p in parameters))
            norm = float(np.max(np.abs(step.reward_gradient)))
            log_likelihoods.append(step.log_likelihood)
            objectives.append(step.objective - penalty)
            gradient_norms.append(norm)
            bar.set_postfix(log_likelihood=f"{step.log_likelihood:.4f}", grad=f"{norm:.2e}",
                            refresh=False)
            if config.keep == "best-log-likelihood" and (
                    best is None or step.log_likelihood > best[0]):
                best = (step.log_likelihood, copy.deepcopy(module.state_dict()), step)
            if norm / horizon_scale <= config.tolerance:
                converged = True
                break
            optimizer.step()
        bar.close()
        final: MaxEntRewardStep | None = step if converged else None
        if best is not None:
            module.load_state_dict(best[1])
            final = best[2]
        with torch.no_grad():
            reward = network_reward(module, inputs).double().cpu().numpy()
    if not np.all(np.isfinite(reward)):
        raise ValueError("reward: the network's reward stopped being finite; lower "
                         "learning_rate")
    if final is None:
        final = maxent_reward_step(mdp, reward, statistics, config.variant,
                                   config.local_policy)
    return DeepMaxEntResult(reward=reward, module=module, feature_mean=mean,
                            feature_scale=scale, policy=final.policy,
                            log_likelihood=log_likelihoods, objective=objectives,
                            gradient_norm=gradient_norms, converged=converged)


__all__ = [
    "DeepMaxEntConfig",
    "DeepMaxEntResult",
    "backpropagate_maxent",
    "build_reward_network",
    "deep_maxent_irl",
    "maxent_surrogate_loss",
    "network_reward",
    "reward_network",
    "standardisation",
]
