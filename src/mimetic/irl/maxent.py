"""Maximum Entropy inverse reinforcement learning on sparse tabular MDPs.

Implements Algorithm 1 of Ziebart, Maas, Bagnell & Dey (2008), "Maximum Entropy Inverse
Reinforcement Learning", AAAI (backward pass, local action probabilities, forward pass) -- and,
as a second variant, maximum *causal* entropy IRL (Ziebart, Bagnell & Dey 2010, ICML; the soft
value iteration form used by e.g. Gleave & Toyer 2022, "A Primer on Maximum Causal Entropy
IRL").

Model: the reward is linear in the state features, ``r_theta(s) = theta^T phi(s)``, and a
demonstrated trajectory ``zeta`` has feature count ``f_zeta = sum_t gamma^t phi(s_t)``.

Symbols of Algorithm 1 and their names here (``t`` = time step, ``T`` = horizon)::

    Z_{a_{i,j}}      log_z_action[t, i, j]   (log space)
    Z_{s_i}          log_z_state[t, i]       (log space; log_z_state[T] = 0, i.e. Z = 1)
    P(a_{i,j}|s_i)   policy[t, i, j]         = exp(log_z_action - log_z_state)
    D_{s_i,t}        visitation[t, i]
    D_{s_i}          visitation.sum(0) (discounted by gamma^t)
    f_bar            expert_features         (mean over demonstrations)
    grad L(theta)    f_bar - sum_s D_s phi(s)

Backward pass and local action probabilities (Algorithm 1, steps 1-3), for ``t = T-1 .. 0``::

    Z_a[t](s, a) = e^{r_t(s)} sum_s' P(s'|s, a) Z_s[t+1](s')
    Z_s[t](s)    = sum_a Z_a[t](s, a)          (= e^{r_t(s)} for terminal s: the path stops)
    P_t(a|s)     = Z_a[t](s, a) / Z_s[t](s)

Algorithm 1 runs the recursion "for N iterations" from ``Z = 1`` at terminal states; with a
finite horizon every state may end a path at ``t = T`` (``Z_s[T] = 1``), and terminal states of
the MDP stop it earlier -- the indicator term ``1{s terminal}`` of the recursion. The local
action probabilities are kept per time step (``P_t``), which makes the forward pass exact for
the finite-horizon model; one stationary ``P(a|s)`` from the last backward iteration, used at
every step as Algorithm 1 is often written, is ``local_policy='stationary'`` (exact once ``Z``
has converged).

Forward pass (Algorithm 1, steps 4-6) **with the start time and the predecessor sum written
correctly**:

* step 4 initialises the *first* time step, ``D_{s,1} = P(s = s_initial)`` (a common
  mis-statement writes ``D_{s,t}``); here ``D[0]`` is the demonstrations' start-state
  distribution (or the MDP's, see :class:`MaxEntConfig`);
* step 5 sums over *predecessor* states ``k`` and their actions:
  ``D_{s_i,t+1} = sum_{a_{k,j}} sum_k D_{s_k,t} P(a_{k,j}|s_k) P(s_i|a_{k,j}, s_k)``
  (a common mis-statement of step 5 sums over the actions of ``s_i`` and the successors
  ``s_k`` instead).

All passes run in log space (a log-sum-exp over each state's successors, shifted by their
largest value), so long horizons and rewards of any spread neither overflow nor underflow, at
no extra cost.

How the two variants differ
    *trajectory* (Ziebart 2008): ``P(zeta) ~ e^{theta^T f_zeta} prod P(s'|s, a)``; the backward
    pass propagates ``log E_{s'}[Z(s')]`` (an optimistic, "log-sum-exp over outcomes" value).
    The gradient above is the exact gradient of the demonstrations' log-likelihood for
    **deterministic** transitions. For stochastic transitions Algorithm 1's forward pass (true
    dynamics, local action probabilities) is Ziebart's approximation, and the trajectory model
    lets the agent seem to choose its luck.

    *causal* (Ziebart 2010): the backward pass is soft value iteration, which propagates
    ``E_{s'}[V(s')]``; the policy is ``exp(Q_t - V_t)``. The same forward pass then gives the
    exact gradient, for any dynamics, of the maximum-causal-entropy dual
    ``theta^T f_bar - mean V_0(s_0)``, which is the causal log-likelihood
    ``sum_t log pi_t(a_t|s_t)`` up to a term that is zero in expectation over the dynamics
    (:attr:`MaxEntStep.objective`). For deterministic transitions the two variants coincide
    and the objective is exactly the demonstrations' log-likelihood.

Discounting is folded into the reward as ``r_t(s) = gamma^t theta^T phi(s)`` so that both
gradients stay exact for ``gamma < 1``. MaxEnt IRL needs a finite horizon.

The reward-model seam
    Everything above depends on ``theta`` only through the state reward ``r = Phi theta``.
    :func:`maxent_reward_step` takes ``r`` itself and returns the gradient with respect to it,
    ``dL/dr(s) = sum_t gamma^t (c_t(s) / m - D_{s,t})``, with ``c_t(s)`` the number of
    demonstrations in ``s`` at step ``t``: the expert's discounted state visitation minus the
    model's. The linear gradient is its image under the features, ``Phi^T dL/dr``
    (:func:`maxent_step`); a nonlinear reward ``r_theta`` backpropagates ``dL/dr`` through
    ``dr/dtheta`` (Wulfmeier, Ondruska & Posner 2015, Algorithm 1;
    :mod:`mimetic.irl.deep_maxent`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from tqdm.auto import tqdm

from mimetic.core.ascent import Adam, ConstantStep, GradientAscent
from mimetic.core.configs import check_choices
from mimetic.core.types import TrajectorySet
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import (
    counted_states,
    discounted_time_rewards,
    empirical_initial_distribution,
    forward_visitation,
    log_expected_exp,
    soft_value_iteration,
    trajectory_states,
)

Variant = Literal["trajectory", "causal"]
LocalPolicy = Literal["time-indexed", "stationary"]

@dataclass(frozen=True)
class MaxEntConfig:
    """Settings of Maximum Entropy IRL."""

    variant: Variant = "trajectory"
    """'trajectory' (Ziebart 2008, Algorithm 1) or 'causal' (maximum causal entropy, 2010)."""
    optimizer: Literal["adam", "gradient", "sgd"] = "adam"
    """Gradient-ascent rule on theta: Adam, 'gradient' (step learning_rate / sqrt(t)) or
    'sgd' (a constant step, as torch.optim.SGD: replays imitation's MCE IRL with SGD)."""
    learning_rate: float = 0.1
    """Step size of the optimiser."""
    max_iterations: int = 300
    """Upper bound on gradient iterations."""
    tolerance: float = 1e-3
    """Converged when max |gradient| per time step (gradient / sum_t gamma^t) is below this."""
    l2: float = 0.0
    """L2 penalty on theta (a Gaussian prior), subtracted from the gradient."""
    start: Literal["demonstrations", "mdp"] = "demonstrations"
    """Initial D: the demonstrations' start states (exact likelihood gradient) or the MDP's p0."""
    local_policy: LocalPolicy = "time-indexed"
    """P_t(a|s) per time step (exact), or 'stationary': one P(a|s) from the last of the N
    backward iterations, used at every forward step, as Algorithm 1 is often written."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.learning_rate <= 0:
            raise ValueError(f"learning_rate: expected > 0, got {self.learning_rate}")
        if self.max_iterations < 1:
            raise ValueError(f"max_iterations: expected >= 1, got {self.max_iterations}")
        if self.tolerance < 0:
            raise ValueError(f"tolerance: expected >= 0, got {self.tolerance}")
        if self.l2 < 0:
            raise ValueError(f"l2: expected >= 0, got {self.l2}")


# ----------------------------------------------------------------------- the two passes
@dataclass(frozen=True)
class BackwardPass:
    """Result of the backward pass.

    Attributes:
        policy: (T, S, A) local action probabilities P_t(a|s) = Z_a / Z_s (uniform at
            terminal states, where no action is taken).
        log_z_state: (T + 1, S) log Z_s (log_z_state[T] = 0).
    """

    policy: np.ndarray
    log_z_state: np.ndarray

    @property
    def log_z_action(self) -> np.ndarray:
        """``(T, S, A)`` ``log Z_a = log P_t(a|s) + log Z_s`` (meaningless at terminal states)."""
        with np.errstate(divide="ignore"):
            return np.log(self.policy) + self.log_z_state[:-1, :, None]


def backward_pass(mdp: TabularMDP, reward: np.ndarray) -> BackwardPass:
    """Backward pass and local action probabilities (Ziebart et al. 2008, Algorithm 1, steps
    1-3); ``reward`` (S,).

    ``BackwardPass.policy`` is step 3, ``P_t(a|s) = Z_a / Z_s``.

    Everything runs in log space (:func:`~mimetic.tabular.planning.log_expected_exp`): each
    state's successors are shifted by their largest ``log Z_{t+1}``, so rewards of any spread
    give finite, exact results at the same cost. Because the reward is a state reward,
    ``e^{r(s)}`` is common to all actions of ``s`` and cancels in ``Z_a / Z_s``: with
    ``y(s, a) = sum_s' P(s'|s, a) exp(log Z_s' - m(s))``, ``P_t(a|s) = y(s, a) / sum_a y(s, a)``
    and ``log Z_s = r_t(s) + m(s) + log sum_a y(s, a)``.

    ``policy`` is an ``(T, S, A)`` view of an action-major array (the passes reduce over
    actions along contiguous memory).
    """
    rewards = discounted_time_rewards(mdp, np.asarray(reward, dtype=np.float64))
    horizon, num_states = rewards.shape
    num_actions = mdp.num_actions
    terminal = mdp.terminal_mask
    has_terminal = bool(terminal.any())
    groups = mdp.successor_groups
    by_action = np.empty((horizon, num_actions, num_states))
    log_z_state = np.zeros((horizon + 1, num_states))
    for t in range(horizon - 1, -1, -1):
        local = by_action[t]
        shift, scaled = log_expected_exp(groups, log_z_state[t + 1],
                                         out=local if groups.by == "state" else None)
        if groups.by == "state":
            if scaled is not local:  # deterministic: the gathered values themselves
                np.copyto(local, scaled)
        else:  # one group per (s, a) row: log Z_a, then a log-sum-exp over the actions
            np.log(scaled[0], out=scaled[0])
            scaled[0] += shift
            np.copyto(local, scaled[0].reshape(num_states, num_actions).T)
            shift = np.maximum.reduce(local, axis=0)
            local -= shift
            np.exp(local, out=local)
        total = local.sum(axis=0)
        local /= total
        log_z_state[t] = rewards[t] + shift + np.log(total)
        if has_terminal:
            log_z_state[t][terminal] = rewards[t][terminal]
            local[:, terminal] = 1.0 / num_actions
    return BackwardPass(policy=by_action.transpose(0, 2, 1), log_z_state=log_z_state)


def log_partition(passes: BackwardPass, start_states: np.ndarray) -> np.ndarray:
    """``log Z_{s_0}`` for each start state: the log-normaliser of ``P(zeta | s_0)``."""
    return passes.log_z_state[0][np.asarray(start_states)]


@dataclass(frozen=True)
class MaxEntStatistics:
    """What the demonstrations contribute to every iteration (computed once).

    Attributes:
        expert_features: f_bar, (k,).
        start: (S,) initial distribution used by the forward pass.
        start_states: (m,) start state of each demonstration.
        steps, step_states, step_actions: (N,) the (t, s_t, a_t) of all N
            demonstrated decisions, for the causal log-likelihood.
        feature_counts: (m, k) f_zeta per demonstration.
        dynamics_log_likelihood: mean of sum_t log P(s_{t+1}|s_t, a_t) (constant in theta).
        expert_visitation: (S,) the demonstrations' discounted state counts
            sum_t gamma^t c_t(s) / m (the counted states of
            counted_states), so that
            expert_features = Phi^T expert_visitation.
        start_weights: None for demonstrations; for an occupancy measure
            (occupancy_statistics) the start distribution the log-partition is averaged
            over (there are no trajectories, so no log-likelihood).
    """

    expert_features: np.ndarray
    start: np.ndarray
    start_states: np.ndarray
    steps: np.ndarray
    step_states: np.ndarray
    step_actions: np.ndarray
    feature_counts: np.ndarray
    dynamics_log_likelihood: float
    expert_visitation: np.ndarray
    start_weights: np.ndarray | None = None


def occupancy_statistics(mdp: TabularMDP, occupancy: np.ndarray,
                         start: np.ndarray | None = None) -> MaxEntStatistics:
    """:class:`MaxEntStatistics` from an exact expert occupancy measure instead of sampled
    trajectories (e.g. an expert policy's forward visitation, or imitation's ``demo_state_om``).

    Args:
        occupancy: ``(T, S)`` the expert's state distribution at each step ``t = 0 .. T - 1``
            of the horizon (rows sum to 1, less any mass absorbed in terminal states), or
            ``(S,)`` its discounted sum ``sum_t gamma^t D_{s,t}``.
        start: ``(S,)`` the start distribution the model's forward pass uses; default:
            ``occupancy[0]`` for a ``(T, S)`` measure, else the MDP's ``p0``.

    The gradient is exact, with no sampling error; ``log_likelihood`` is NaN (there are no
    trajectories), and the objective averages ``log Z_{s_0}`` over ``start``.
    """
    if mdp.horizon is None:
        discounted_time_rewards(mdp, np.zeros(mdp.num_states))  # raises the explanatory error
    measure = np.asarray(occupancy, dtype=np.float64)
    if not np.all(np.isfinite(measure)) or np.any(measure < 0):
        raise ValueError("occupancy: expected finite, non-negative visitation frequencies")
    horizon, states = int(mdp.horizon), mdp.num_states  # type: ignore[arg-type]
    discounts = mdp.discount ** np.arange(horizon)
    if measure.shape == (horizon, states):
        totals = measure.sum(axis=1)
        if np.any(totals > 1 + 1e-9):
            step = int(np.flatnonzero(totals > 1 + 1e-9)[0])
            raise ValueError(f"occupancy: step {step} holds mass {totals[step]:.6g} > 1; "
                             "expected a state distribution per step")
        visitation = discounts @ measure
        initial = measure[0] if start is None else start
    elif measure.shape == (states,):
        if measure.sum() > discounts.sum() * (1 + 1e-9):
            raise ValueError(f"occupancy: total mass {measure.sum():.6g} exceeds "
                             f"sum_t gamma^t = {discounts.sum():.6g} over the horizon")
        visitation = measure
        initial = mdp.initial_distribution if start is None else start
    else:
        raise ValueError(f"occupancy: expected shape (T, S) = ({horizon}, {states}) or (S,) = "
                         f"({states},), got {measure.shape}")
    initial = np.asarray(initial, dtype=np.float64)
    if initial.shape != (states,) or np.any(initial < 0) or not np.isclose(initial.sum(), 1.0):
        source = ("start" if start is not None else "occupancy[0]" if measure.ndim == 2
                  else "mdp.initial_distribution")
        raise ValueError(f"{source}: expected a distribution over the {states} states (sum 1)"
                         + ("; pass start= when the measure's first step is not one"
                            if source == "occupancy[0]" else ""))
    empty = np.zeros(0, dtype=np.int64)
    features = visitation @ mdp.features
    return MaxEntStatistics(
        expert_features=features, start=initial, start_states=empty, steps=empty,
        step_states=empty, step_actions=empty, feature_counts=features[None],
        dynamics_log_likelihood=0.0, expert_visitation=visitation, start_weights=initial)


def demonstration_statistics(mdp: TabularMDP, demonstrations: TrajectorySet,
                             start: Literal["demonstrations", "mdp"] = "demonstrations"
                             ) -> MaxEntStatistics:
    """Check the demonstrations against the MDP and summarise them for :func:`maxent_step`.

    Raises:
        ValueError: out-of-range states or actions, or a trajectory that is shorter than the
            horizon without ending in a terminal state.
    """
    if mdp.horizon is None:
        discounted_time_rewards(mdp, np.zeros(mdp.num_states))  # raises the explanatory error
    if len(demonstrations) == 0:
        raise ValueError("demonstrations: expected at least one trajectory")
    states_list = trajectory_states(mdp, demonstrations)
    counts = []
    visitation = np.zeros(mdp.num_states)
    steps, step_states, step_actions, dynamics = [], [], [], []
    for index, (states, trajectory) in enumerate(zip(states_list, demonstrations, strict=True)):
        length = len(trajectory)
        if length != mdp.horizon and not mdp.terminal_mask[states[length]]:
            raise ValueError(f"trajectory {index}: {length} actions and no terminal state at "
                             f"the end; the MaxEnt model of horizon T = {mdp.horizon} expects T "
                             "actions or an episode that ends in a terminal state")
        counted = counted_states(mdp, states, length)
        discounts = mdp.discount ** np.arange(counted.size)
        counts.append(discounts @ mdp.features[counted])
        np.add.at(visitation, counted, discounts)
        steps.append(np.arange(length))
        step_states.append(states[:length])
        step_actions.append(trajectory.actions)
        if mdp.terminal_mask[states[0]]:
            raise ValueError(f"trajectory {index}: starts in terminal state {int(states[0])}; "
                             "episodes start in non-terminal states")
        rows = states[:length] * mdp.num_actions + trajectory.actions
        probabilities = np.asarray(mdp.transitions[rows, states[1:length + 1]]).ravel()
        if np.any(probabilities <= 0):
            step = int(np.flatnonzero(probabilities <= 0)[0])
            raise ValueError(f"trajectory {index}, step {step}: transition "
                             f"{int(states[step])} --{int(trajectory.actions[step])}--> "
                             f"{int(states[step + 1])} has probability 0 in the MDP")
        dynamics.append(float(np.log(probabilities).sum()))
    feature_counts = np.array(counts)
    start_states = np.array([int(s[0]) for s in states_list])
    start_distribution = (empirical_initial_distribution(mdp, demonstrations)
                          if start == "demonstrations" else mdp.initial_distribution)
    return MaxEntStatistics(
        expert_features=feature_counts.mean(axis=0), start=start_distribution,
        start_states=start_states, steps=np.concatenate(steps),
        step_states=np.concatenate(step_states), step_actions=np.concatenate(step_actions),
        feature_counts=feature_counts, dynamics_log_likelihood=float(np.mean(dynamics)),
        expert_visitation=visitation / len(demonstrations))


@dataclass(frozen=True)
class MaxEntRewardStep:
    """One evaluation of the objective at a state reward r (any reward model).

    Attributes:
        reward_gradient: (S,) dL/dr(s) = expert_visitation - state_visitation: the
            demonstrations' discounted state visitation minus the model's. Its sum over
            states is 0 when every path runs the whole horizon (no terminal states).
        state_visitation: (S,) the model's D_s = sum_t gamma^t D_{s,t}.
        log_partition: mean log Z_{s_0} (trajectory variant) or soft value V_0(s_0)
            (causal variant) over the demonstrations' start states.
        objective: r . expert_visitation - log_partition (for a linear reward this is
            theta^T f_bar - mean log Z_{s_0}; see MaxEntStep for when
            reward_gradient is its exact gradient).
        log_likelihood: mean log P(zeta | s_0) of a demonstration (see
            MaxEntStep).
        policy: (T, S, A) the model's policy ((S, A) when stationary).
        visitation: (T, S) D_{s,t}.
    """

    reward_gradient: np.ndarray
    state_visitation: np.ndarray
    log_partition: float
    objective: float
    log_likelihood: float
    policy: np.ndarray
    visitation: np.ndarray


def maxent_reward_step(mdp: TabularMDP, reward: np.ndarray, statistics: MaxEntStatistics,
                       variant: Variant = "trajectory",
                       local_policy: LocalPolicy = "time-indexed") -> MaxEntRewardStep:
    """Backward pass, local action probabilities, forward pass and ``dL/dr`` at ``reward``.

    Args:
        reward: ``(S,)`` the state reward ``r(s)`` (``gamma^t`` is folded in here).
        statistics: from :func:`demonstration_statistics` on the same MDP.

    ``local_policy='stationary'`` uses one ``P(a|s)``, the one after all ``T`` backward
    iterations (``policy[0]``), at every step of the forward pass, as Ziebart et al. (2008,
    Algorithm 1) write it; the gradient is then exact only where ``Z`` has converged (e.g. an
    absorbing goal reached well within the horizon). ``policy`` is ``(S, A)`` in that case.

    Raises:
        ValueError: ``reward`` is not a finite ``(S,)`` vector, or an unknown ``variant`` or
            ``local_policy``.
    """
    reward = np.asarray(reward, dtype=np.float64)
    if reward.shape != (mdp.num_states,):
        raise ValueError(f"reward: expected shape (S,) = ({mdp.num_states},), got "
                         f"{reward.shape}")
    if not np.all(np.isfinite(reward)):
        raise ValueError("reward: expected finite values (a diverging reward model? lower "
                         "its learning rate)")
    if variant == "trajectory":
        passes = backward_pass(mdp, reward)
        policy, start_values = passes.policy, passes.log_z_state[0]
    elif variant == "causal":
        plan = soft_value_iteration(mdp, discounted_time_rewards(mdp, reward), discount=1.0,
                                    keep_q_values=False)
        policy, start_values = plan.policy, plan.values[0]
    else:
        raise ValueError(f"variant: expected 'trajectory' or 'causal', got {variant!r}")
    if local_policy == "stationary":
        policy = policy[0]
        chosen = policy[statistics.step_states, statistics.step_actions]
    elif local_policy == "time-indexed":
        chosen = policy[statistics.steps, statistics.step_states, statistics.step_actions]
    else:
        raise ValueError(f"local_policy: expected 'time-indexed' or 'stationary', "
                         f"got {local_policy!r}")
    log_likelihood = (float(np.log(np.maximum(chosen, 1e-300)).sum()
                            / len(statistics.start_states))
                      if statistics.start_weights is None else float("nan"))
    visitation = forward_visitation(mdp, policy, statistics.start, mdp.horizon)  # type: ignore[arg-type]
    discounts = mdp.discount ** np.arange(mdp.horizon)  # type: ignore[arg-type]
    state_visitation = discounts @ visitation
    log_partition = (float(np.mean(start_values[statistics.start_states]))
                     if statistics.start_weights is None
                     else float(statistics.start_weights @ start_values))
    return MaxEntRewardStep(
        reward_gradient=statistics.expert_visitation - state_visitation,
        state_visitation=state_visitation, log_partition=log_partition,
        objective=float(statistics.expert_visitation @ reward) - log_partition,
        log_likelihood=log_likelihood + statistics.dynamics_log_likelihood,
        policy=policy, visitation=visitation)


@dataclass(frozen=True)
class MaxEntStep:
    """One evaluation of the objective at theta.

    Attributes:
        gradient: f_bar - sum_s D_s phi(s) (minus l2 * theta), (k,); equal to
            Phi^T reward_gradient of MaxEntRewardStep.
        objective: theta^T f_bar - mean log Z_{s_0} (minus l2 |theta|^2 / 2), with
            log Z_{s_0} the backward pass's log partition function (trajectory variant) or
            the soft value V_0(s_0) (causal variant), over the demonstrations' start
            states. With start='demonstrations' and time-indexed local policies,
            gradient is its exact gradient for the causal variant on any dynamics and for
            the trajectory variant on deterministic dynamics; otherwise (the trajectory
            variant on stochastic dynamics, start='mdp', stationary local policies) the
            gradient is an approximation and the objective need not increase. (The causal
            log-likelihood of sampled demonstrations differs from it by a term that is zero in
            expectation, sum_t E_{s'}[V_{t+1}(s')] - V_{t+1}(s_{t+1}).)
        log_likelihood: mean log P(zeta | s_0) of a demonstration under the model's
            policy and the true dynamics, sum_t log pi_t(a_t|s_t) + log P(s_{t+1}|s_t, a_t)
            (no penalty term).
            For the trajectory variant on deterministic MDPs this equals
            theta^T f_zeta - log Z_{s_0} (see log_partition).
        policy: (T, S, A) the model's policy ((S, A) when stationary).
        visitation: (T, S) D_{s,t}.
    """

    gradient: np.ndarray
    objective: float
    log_likelihood: float
    policy: np.ndarray
    visitation: np.ndarray


def maxent_step(mdp: TabularMDP, theta: np.ndarray, statistics: MaxEntStatistics,
                variant: Variant = "trajectory", l2: float = 0.0,
                local_policy: LocalPolicy = "time-indexed") -> MaxEntStep:
    """:func:`maxent_reward_step` at the linear reward ``r = Phi theta``, its gradient mapped
    to ``theta`` (``Phi^T dL/dr``) and the L2 penalty applied."""
    theta = np.asarray(theta, dtype=np.float64)
    if theta.shape != (mdp.num_features,):
        raise ValueError(f"theta: expected shape ({mdp.num_features},), got {theta.shape}")
    step = maxent_reward_step(mdp, mdp.features @ theta, statistics, variant, local_policy)
    # f_bar - D Phi rather than Phi^T (dL/dr): the same number, in the order of operations
    # that keeps the linear learner's iterates what they were before the seam existed
    gradient = statistics.expert_features - step.state_visitation @ mdp.features - l2 * theta
    penalty = 0.5 * l2 * float(theta @ theta)
    objective = float(statistics.expert_features @ theta - step.log_partition) - penalty
    return MaxEntStep(gradient=gradient, objective=objective,
                      log_likelihood=step.log_likelihood, policy=step.policy,
                      visitation=step.visitation)


# ------------------------------------------------------------------------------ the learner
@dataclass(frozen=True)
class MaxEntResult:
    """Outcome of maxent_irl.

    Attributes:
        theta: learned reward weights (k,).
        reward: learned state reward phi theta, (S,).
        policy: (T, S, A) the MaxEnt policy at theta ((S, A) when stationary).
        log_likelihood: per iteration (see MaxEntStep).
        objective: per iteration (see MaxEntStep for when the gradient is exactly
            its gradient).
        gradient_norm: max |gradient| per iteration.
        converged: whether the tolerance was met before max_iterations.
    """

    theta: np.ndarray
    reward: np.ndarray
    policy: np.ndarray
    log_likelihood: list[float] = field(default_factory=list)
    objective: list[float] = field(default_factory=list)
    gradient_norm: list[float] = field(default_factory=list)
    converged: bool = False

    @property
    def iterations(self) -> int:
        return len(self.log_likelihood)


def _check_statistics(mdp: TabularMDP, statistics: MaxEntStatistics) -> None:
    """Statistics built for another MDP would index or broadcast silently; name the field."""
    expected = {"expert_features": (mdp.num_features,), "start": (mdp.num_states,),
                "expert_visitation": (mdp.num_states,)}
    for name, shape in expected.items():
        got = np.shape(getattr(statistics, name))
        if got != shape:
            raise ValueError(f"demonstrations: statistics.{name} has shape {got}, the MDP "
                             f"needs {shape}; build them on this MDP "
                             "(demonstration_statistics or occupancy_statistics)")
    for name in ("start_states", "step_states"):
        states = np.asarray(getattr(statistics, name))
        outside = states[(states < 0) | (states >= mdp.num_states)]
        if outside.size:
            raise ValueError(f"demonstrations: statistics.{name} holds state "
                             f"{int(outside[0])}, outside the MDP's 0 .. {mdp.num_states - 1}")


def maxent_irl(mdp: TabularMDP, demonstrations: TrajectorySet | MaxEntStatistics,
               config: MaxEntConfig | None = None, *, theta0: np.ndarray | None = None,
               progress: bool = True) -> MaxEntResult:
    """Learn linear reward weights by maximising the demonstrations' MaxEnt log-likelihood.

    ``demonstrations`` is a TrajectorySet, or the statistics of an exact expert occupancy
    measure (:func:`occupancy_statistics`; ``config.start`` is then unused)."""
    config = config or MaxEntConfig()
    statistics = (demonstrations if isinstance(demonstrations, MaxEntStatistics)
                  else demonstration_statistics(mdp, demonstrations, config.start))
    _check_statistics(mdp, statistics)
    theta = np.zeros(mdp.num_features) if theta0 is None else np.array(theta0, np.float64)
    optimizer: Adam | GradientAscent | ConstantStep = (
        Adam(config.learning_rate) if config.optimizer == "adam"
        else ConstantStep(config.learning_rate) if config.optimizer == "sgd"
        else GradientAscent(config.learning_rate))
    scale = float(np.sum(mdp.discount ** np.arange(mdp.horizon)))  # type: ignore[arg-type]
    log_likelihoods: list[float] = []
    objectives: list[float] = []
    gradient_norms: list[float] = []
    converged = False
    bar = tqdm(range(config.max_iterations), desc=f"MaxEnt IRL ({config.variant})",
               disable=not progress, leave=False)
    step = None
    for _ in bar:
        step = maxent_step(mdp, theta, statistics, config.variant, config.l2,
                           config.local_policy)
        norm = float(np.max(np.abs(step.gradient)))
        log_likelihoods.append(step.log_likelihood)
        objectives.append(step.objective)
        gradient_norms.append(norm)
        bar.set_postfix(log_likelihood=f"{step.log_likelihood:.4f}", grad=f"{norm:.2e}",
                        refresh=False)
        if norm / scale <= config.tolerance:
            converged = True
            break
        theta = optimizer.step(theta, step.gradient)
    bar.close()
    final = step if converged and step is not None else maxent_step(
        mdp, theta, statistics, config.variant, config.l2, config.local_policy)
    return MaxEntResult(theta=theta, reward=mdp.features @ theta, policy=final.policy,
                        log_likelihood=log_likelihoods, objective=objectives,
                        gradient_norm=gradient_norms,
                        converged=converged)


__all__ = [
    "BackwardPass",
    "MaxEntConfig",
    "MaxEntResult",
    "MaxEntRewardStep",
    "MaxEntStatistics",
    "MaxEntStep",
    "backward_pass",
    "demonstration_statistics",
    "log_partition",
    "maxent_irl",
    "maxent_reward_step",
    "maxent_step",
    "occupancy_statistics",
]
