"""Guided Cost Learning: sample-based MaxEnt IRL with a neural cost (Finn, Levine & Abbeel 2016).

Finn, C., Levine, S. & Abbeel, P. (2016), "Guided cost learning: deep inverse optimal control
via policy optimization", ICML. The model is MaxEnt IRL's (Ziebart et al. 2008),
``p(tau) = exp(-c_theta(tau)) / Z``, with ``c_theta(tau) = sum_t c_theta(x_t)``, but ``Z``
cannot be enumerated in a continuous space with unknown dynamics; it is estimated by
importance sampling from the trajectories a sampling policy produced.

Symbols of the paper and their names here::

    c_theta(x_t)            CostNetwork(...)(x_t, u_t)         per-step cost (c_t)
    c_theta(tau)            step costs summed over the trajectory
    c_theta(tau_{1:t})      the prefix cost, step costs summed to t (torch.cumsum)
    D_demo, D_samp          demonstrations, background samples
    N, M, T                 demo batch, background batch (demos appended), longest length
    q(tau)                  sampling density (policy part; the dynamics cancel)
    z_j = 1 / q(tau_j)      importance weight of background sample j ('trajectory')
    z_jt = 1 / q(tau_j,1:t) per-step weight of sample j at step t ('per-step')
    L(theta)                gcl_loss = 1/N sum_demo c(tau_i) + log 1/M sum_j z_j exp(-c(tau_j))
    L_step(theta)           per_step_gcl_loss (below)
    g_lcr, g_mono           lcr_penalty, mono_penalty
    w_u                     GCLConfig.action_weight

The importance weights: trajectories come from several distributions (the policies of past
iterations and the demonstrations; the paper adds the demonstration batch to the background
batch), so ``q`` is their mixture, ``q(tau) = sum_k (n_k / n) q_k(tau)``
(:func:`mixture_log_density`). ``q_k(tau) = prod_t pi_k(a_t|x_t)``: the initial-state and
transition densities appear in both the model and every ``q_k`` and cancel. A trajectory
whose collection straddled a policy update was produced by neither policy alone: its
component is its own schedule of policies (:func:`schedule_log_densities`), and the mixture
runs over the distinct schedules, each weighted by the trajectories it produced. The density of
the demonstrations is unknown; it is estimated by a Gaussian behaviour-cloning fit
(``demo_density='bc'``), or left out.

Regularisers (the paper's Section 4.3), on per-step costs ``c_t`` of a trajectory::

    g_lcr(tau)  = sum_{t=1}^{T-2} [(c_{t+1} - c_t) - (c_t - c_{t-1})]^2     (local constant rate)
    g_mono(tau) = sum_{t=1}^{T-1} max(0, c_t - c_{t-1} - 1)^2               (monotonic decrease)

``g_lcr`` is applied to demonstrations and samples, ``g_mono`` to demonstrations only.

Two estimators of ``log Z`` (``GCLConfig.importance``):

* ``'trajectory'``, the paper's (its eq. 4): one weight per background trajectory,
  ``z_j = 1 / q(tau_j)``, ``q(tau_j)`` a product of ``T`` action densities. Its variance
  grows with ``T``: on the cost map (60 steps) the effective sample size
  (:func:`effective_sample_size`) is 1-5% of the background batch, two or three
  trajectories carrying ``log Z``.
* ``'per-step'`` (the default): the per-decision form of importance sampling (Precup, Sutton
  & Singh 2000, "Eligibility traces for off-policy policy evaluation", ICML) applied to the
  objective. At every step ``t`` the sample-based MaxEnt objective of the horizon-``t``
  problem is formed over the trajectories' prefixes ``tau_{1:t}``, each weighted by the
  mixture density of its prefix only, and the ``T`` objectives are averaged::

      L_step(theta) = 1/T sum_{t=1}^{T} [ 1/N sum_i c(tau_i,1:t)
                                          + log 1/M sum_j z_jt exp(-c(tau_j,1:t)) ],
      z_jt = 1 / q(tau_j,1:t),   q(tau_{1:t}) = sum_k (n_k / n) prod_{s<=t} pi_k(u_s | x_s)

  (:func:`per_step_gcl_loss`, :func:`prefix_mixture_log_density`). Step ``t``'s weights are
  products of ``t`` densities, not ``T``, so the early steps' weights do not collapse (on
  the cost map the later ones still do, the learned cost being far sharper than the PPO
  policy: docs/irl-continuous.md); the last term (``t = T``) is the paper's ``L``. It is a
  different objective, not an unbiased estimate of the paper's: each term fits
  ``exp(-c(tau_{1:t})) / Z_t`` to the demonstrations' prefixes, which ignores the cost still
  to come after ``t`` (the soft value of ``x_{t+1}``), so it trades that bias for variance.
  Trajectories shorter than ``t`` (an episode that ended) enter with their whole length:
  their costs and densities are 0 (log 1) beyond their end.

The paper's cost is ``|A y_t + b|^2 + w_u |u_t|^2`` with ``y_t`` a learned feature vector
(``form='squared'``); ``form='linear'`` is a plain network output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import torch
from torch import nn

from mimetic.core.configs import check_choices
from mimetic.nn.encoders import ACTIVATIONS, MLP


@dataclass(frozen=True)
class GCLConfig:
    """Settings of Guided Cost Learning's cost update."""

    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the feature network y_t."""
    activation: Literal["relu", "tanh"] = "tanh"
    """Hidden activation of y_t."""
    feature_dim: int = 16
    """Size of y_t (the rows of A)."""
    form: Literal["squared", "linear"] = "squared"
    """'squared': c = |A y + b|^2 (the paper's form, c >= 0); 'linear': c = w^T y + b."""
    action_weight: float = 3.0
    """w_u of the w_u |u|^2 term, chosen on Reacher's validation episodes (0: a cost of states
    only, for a task whose true reward does not charge for the action; the irl-continuous
    study adds the term only where it does, see its gcl_action_cost)."""
    learning_rate: float = 1e-3
    """Adam step size of the cost."""
    updates_per_round: int = 10
    """Cost gradient steps after each batch of rollouts (the paper's K)."""
    demo_batch: int = 16
    """Demonstrations per cost step."""
    sample_batch: int = 128
    """Background trajectories per cost step, drawn from the retained rounds' pool (the demo
    batch is appended to them)."""
    importance: Literal["per-step", "trajectory"] = "per-step"
    """The log Z estimator: 'per-step' (per-decision weights 1 / q(tau_{1:t}) of every
    prefix, see the module docstring) or 'trajectory' (the paper's 1 / q(tau))."""
    retained_rounds: int = 5
    """Rounds of past policies whose samples (and densities) form the background mixture."""
    demo_density: Literal["bc", "none"] = "bc"
    """The demonstrations' density in the mixture: a Gaussian BC fit, or none."""
    lcr: float = 0.01
    """Weight of the local-constant-rate regulariser g_lcr (demos and samples); chosen on the
    cost map's validation episodes (docs/irl-continuous.md)."""
    mono: float = 1.0
    """Weight of the monotonic-decrease regulariser g_mono (demos); chosen with lcr."""
    weight_decay: float = 0.0
    """L2 penalty on the cost network's weights."""

    def __post_init__(self) -> None:
        check_choices(self)
        if not self.hidden or min(self.hidden) < 1 or self.feature_dim < 1:
            raise ValueError(f"hidden / feature_dim: expected positive sizes, got "
                             f"{self.hidden} / {self.feature_dim}")
        for name in ("learning_rate",):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)}")
        for name in ("updates_per_round", "demo_batch", "sample_batch", "retained_rounds"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        for name in ("action_weight", "lcr", "mono", "weight_decay"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected >= 0, got {getattr(self, name)}")


# ---------------------------------------------------------------------------- pure math
def log_mean_exp(values: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """``log mean exp(values)`` along ``dim``, without overflow."""
    return torch.logsumexp(values, dim=dim) - math.log(values.shape[dim])


def importance_log_partition(sample_costs: torch.Tensor, log_q: torch.Tensor) -> torch.Tensor:
    """``log Z ~ log 1/M sum_j exp(-c(tau_j)) / q(tau_j)`` from ``M`` samples of ``q``.

    Args:
        sample_costs: ``(M,)`` trajectory costs ``c(tau_j)``.
        log_q: ``(M,)`` ``log q(tau_j)`` of the distribution they were drawn from.
    """
    if sample_costs.shape != log_q.shape or sample_costs.ndim != 1:
        raise ValueError(f"sample_costs and log_q: expected equal (M,) shapes, got "
                         f"{tuple(sample_costs.shape)} and {tuple(log_q.shape)}")
    return log_mean_exp(-sample_costs - log_q)


def mixture_log_density(component_log_densities: torch.Tensor, counts: torch.Tensor
                        ) -> torch.Tensor:
    """``log q(tau) = log sum_k (n_k / n) q_k(tau)``.

    Args:
        component_log_densities: ``(K, M)`` ``log q_k(tau_j)`` of every trajectory under
            every component.
        counts: ``(K,)`` how many trajectories each component contributed (``n_k``).
    """
    counts = torch.as_tensor(counts, dtype=component_log_densities.dtype)
    if counts.shape != component_log_densities.shape[:1] or bool((counts < 0).any()):
        raise ValueError(f"counts: expected {component_log_densities.shape[0]} non-negative "
                         f"numbers, got {counts.tolist()}")
    log_share = torch.log(counts / counts.sum())
    return torch.logsumexp(component_log_densities + log_share[:, None], dim=0)


def schedule_step_log_probs(step_log_probs: torch.Tensor, starts: torch.Tensor,
                            lengths: torch.Tensor,
                            schedules: list[list[tuple[int, int]]]) -> torch.Tensor:
    """``(J, M, T)`` ``log pi_{k_j(t)}(a_t | x_t)`` of step ``t`` of each of ``M`` trajectories
    under each of ``J`` producing schedules; 0 beyond a trajectory's length (``T`` the
    longest).

    A schedule is the sequence of policies that produced one trajectory: ``[(k_0, 0), (k_1,
    s_1), ...]`` -- policy ``k_0`` from its first step, ``k_1`` from step ``s_1`` on, and so
    on (one segment for a trajectory collected by one policy; more for one that straddled
    policy updates). ``k_j(t)`` is the policy of the segment covering step ``t`` (the last one
    beyond the schedule's own length).

    Args:
        step_log_probs: ``(K, S)`` ``log pi_k(a | x)`` of every step of the concatenated
            trajectories under every policy ``k``.
        starts, lengths: ``(M,)`` where each trajectory's steps begin in ``S``, and how many.
        schedules: ``J`` schedules, policies indexing the rows of ``step_log_probs``.
    """
    if step_log_probs.ndim != 2 or starts.shape != lengths.shape or starts.ndim != 1:
        raise ValueError(f"step_log_probs, starts, lengths: expected (K, S), (M,), (M,), got "
                         f"{tuple(step_log_probs.shape)}, {tuple(starts.shape)}, "
                         f"{tuple(lengths.shape)}")
    longest = int(lengths.max()) if len(lengths) else 0
    position = torch.arange(longest)
    valid = position[None, :] < lengths[:, None]  # (M, T)
    columns = torch.where(valid, starts[:, None] + position[None, :], 0)
    rows = []
    for schedule in schedules:
        if not schedule or schedule[0][1] != 0 or any(
                b[1] <= a[1] for a, b in pairwise(schedule)):
            raise ValueError(f"schedules: expected segments starting at 0 with increasing "
                             f"steps, got {schedule}")
        bounds = torch.tensor([s for _, s in schedule])
        policies = torch.tensor([k for k, _ in schedule])
        policy = policies[torch.searchsorted(bounds, position, right=True) - 1]  # (T,)
        picked = step_log_probs[policy[None, :].expand_as(columns), columns]
        rows.append(torch.where(valid, picked, torch.zeros((), dtype=picked.dtype)))
    return torch.stack(rows)


def schedule_log_densities(step_log_probs: torch.Tensor, starts: torch.Tensor,
                           lengths: torch.Tensor,
                           schedules: list[list[tuple[int, int]]]) -> torch.Tensor:
    """``(J, M)`` ``log q_j(tau_m) = sum_t log pi_{k_j(t)}(a_t | x_t)`` of ``M`` trajectories
    under ``J`` producing schedules (:func:`schedule_step_log_probs`, summed over steps)."""
    return schedule_step_log_probs(step_log_probs, starts, lengths, schedules).sum(dim=-1)


def prefix_mixture_log_density(component_step_log_probs: torch.Tensor, counts: torch.Tensor
                               ) -> torch.Tensor:
    """``(M, T)`` ``log q(tau_{1:t}) = log sum_k (n_k / n) prod_{s<=t} pi_k(u_s | x_s)``: the
    mixture density of every trajectory's prefix (not the sum of per-step mixtures).

    Args:
        component_step_log_probs: ``(K, M, T)`` per-step log-densities under each component
            (0 beyond a trajectory's end).
        counts: ``(K,)`` how many trajectories each component contributed.
    """
    if component_step_log_probs.ndim != 3:
        raise ValueError(f"component_step_log_probs: expected (K, M, T), got "
                         f"{tuple(component_step_log_probs.shape)}")
    k, m, t = component_step_log_probs.shape
    prefixes = torch.cumsum(component_step_log_probs, dim=-1).reshape(k, m * t)
    return mixture_log_density(prefixes, counts).reshape(m, t)


def gcl_loss(demo_costs: torch.Tensor, sample_costs: torch.Tensor, sample_log_q: torch.Tensor
             ) -> torch.Tensor:
    """The sample-based MaxEnt IOC objective (minimised):
    ``1/N sum_i c(tau_i) + log 1/M sum_j z_j exp(-c(tau_j))``."""
    return demo_costs.mean() + importance_log_partition(sample_costs, sample_log_q)


def importance_weights(sample_costs: torch.Tensor, log_q: torch.Tensor) -> torch.Tensor:
    """Normalised weights ``w_j ~ exp(-c(tau_j)) / q(tau_j)`` (they sum to 1)."""
    return torch.softmax(-sample_costs - log_q, dim=0)


def effective_sample_size(weights: torch.Tensor) -> float:
    """Kish's effective sample size ``1 / sum_j w_j^2`` of normalised weights."""
    return float(1.0 / torch.sum(weights ** 2))


def _check_steps(step_costs: torch.Tensor, prefix_log_q: torch.Tensor) -> None:
    if step_costs.ndim != 2 or step_costs.shape != prefix_log_q.shape:
        raise ValueError(f"step costs and prefix log q: expected equal (M, T) shapes, got "
                         f"{tuple(step_costs.shape)} and {tuple(prefix_log_q.shape)}")


def prefix_log_partition(sample_step_costs: torch.Tensor, prefix_log_q: torch.Tensor
                         ) -> torch.Tensor:
    """``(T,)`` ``log Z_t ~ log 1/M sum_j exp(-c(tau_j,1:t)) / q(tau_j,1:t)``, one per step.

    Args:
        sample_step_costs: ``(M, T)`` per-step costs ``c_t`` (0 beyond a trajectory's end).
        prefix_log_q: ``(M, T)`` ``log q(tau_j,1:t)`` (:func:`prefix_mixture_log_density`).
    """
    _check_steps(sample_step_costs, prefix_log_q)
    return log_mean_exp(-torch.cumsum(sample_step_costs, dim=1) - prefix_log_q, dim=0)


def per_step_gcl_loss(demo_step_costs: torch.Tensor, sample_step_costs: torch.Tensor,
                      prefix_log_q: torch.Tensor) -> torch.Tensor:
    """The per-decision objective (minimised; module docstring):
    ``1/T sum_t [1/N sum_i c(tau_i,1:t) + log Z_t]``.

    Args:
        demo_step_costs: ``(N, T)`` per-step costs of the demonstrations.
        sample_step_costs, prefix_log_q: ``(M, T)`` as :func:`prefix_log_partition` takes.
    """
    if demo_step_costs.ndim != 2 or demo_step_costs.shape[1] != sample_step_costs.shape[1]:
        raise ValueError(f"demo_step_costs: expected (N, {sample_step_costs.shape[1]}), got "
                         f"{tuple(demo_step_costs.shape)}")
    demo = torch.cumsum(demo_step_costs, dim=1).mean(dim=0)
    return (demo + prefix_log_partition(sample_step_costs, prefix_log_q)).mean()


def prefix_importance_weights(sample_step_costs: torch.Tensor, prefix_log_q: torch.Tensor
                              ) -> torch.Tensor:
    """``(M, T)`` normalised per-step weights ``w_jt ~ exp(-c(tau_j,1:t)) / q(tau_j,1:t)``
    (each column sums to 1)."""
    _check_steps(sample_step_costs, prefix_log_q)
    return torch.softmax(-torch.cumsum(sample_step_costs, dim=1) - prefix_log_q, dim=0)


def per_step_effective_sample_size(weights: torch.Tensor) -> float:
    """The mean over steps of Kish's ``1 / sum_j w_jt^2`` of ``(M, T)`` per-step weights."""
    return float((1.0 / torch.sum(weights ** 2, dim=0)).mean())


def lcr_penalty(step_costs: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """``g_lcr`` per trajectory: squared second differences of the costs ``(B, T)``; with a
    ``(B, T)`` boolean ``mask`` of the real steps, only differences of three real steps."""
    if step_costs.ndim != 2:
        raise ValueError(f"step_costs: expected (trajectories, steps), got "
                         f"{tuple(step_costs.shape)}")
    if step_costs.shape[1] < 3:
        return step_costs.new_zeros(step_costs.shape[0])
    second = step_costs[:, 2:] - 2.0 * step_costs[:, 1:-1] + step_costs[:, :-2]
    if mask is not None:
        second = second * (mask[:, 2:] & mask[:, 1:-1] & mask[:, :-2])
    return (second ** 2).sum(dim=1)


def mono_penalty(step_costs: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """``g_mono`` per trajectory: squared excess of each cost increase over 1, ``(B, T)``;
    with a ``mask`` of the real steps, only increases between two real steps."""
    if step_costs.ndim != 2:
        raise ValueError(f"step_costs: expected (trajectories, steps), got "
                         f"{tuple(step_costs.shape)}")
    excess = torch.clamp(step_costs[:, 1:] - step_costs[:, :-1] - 1.0, min=0.0)
    if mask is not None:
        excess = excess * (mask[:, 1:] & mask[:, :-1])
    return (excess ** 2).sum(dim=1)


# ---------------------------------------------------------------------------- the network
class CostNetwork(nn.Module):
    """``c_theta(x, u)``: the paper's ``|A y(x) + b|^2 + w_u |u|^2`` or a linear read-out.

    Inputs are standardised with the demonstrations' mean and std (buffers, saved with the
    weights).
    """

    def __init__(self, obs_dim: int, config: GCLConfig, mean: torch.Tensor | None = None,
                 std: torch.Tensor | None = None) -> None:
        super().__init__()
        self.config = config
        self.features = MLP(obs_dim, config.hidden, config.feature_dim,
                            ACTIVATIONS[config.activation])
        self.readout = nn.Linear(config.feature_dim, config.feature_dim if
                                 config.form == "squared" else 1)
        self.register_buffer("mean", torch.zeros(obs_dim) if mean is None else mean.float())
        self.register_buffer("std", torch.ones(obs_dim) if std is None else std.float())
        self.mean: torch.Tensor
        self.std: torch.Tensor

    def forward(self, states: torch.Tensor, actions: torch.Tensor | None = None
                ) -> torch.Tensor:
        y = self.features((states - self.mean) / self.std)
        if self.config.form == "squared":
            cost = (self.readout(y) ** 2).sum(dim=-1)
        else:
            cost = self.readout(y).squeeze(-1)
        if self.config.action_weight > 0 and actions is not None:
            cost = cost + self.config.action_weight * (actions ** 2).sum(dim=-1)
        return cost
