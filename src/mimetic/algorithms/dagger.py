"""DAgger: dataset aggregation (Ross, Gordon & Bagnell 2011, "A reduction of imitation
learning and structured prediction to no-regret online learning", AISTATS), exactly the
loop of the lecture notes::

    initialise D <- {} and pi_hat_1 to any policy
    for i = 1 .. N:
        pi_i = beta_i pi* + (1 - beta_i) pi_hat_i
        sample T-step trajectories with pi_i
        D_i = {(s, pi*(s))} for the states visited by pi_i, labelled by the expert
        D <- D u D_i
        train pi_hat_{i+1} on D
    return the best pi_hat_i on validation

The mixture acts per step: with probability ``beta_i`` the expert's action is executed, else
the learner's. ``pi_hat_1`` is behaviour cloning on the initial demonstrations (or, with
none, the expert: ``beta_1 = 1`` is then required). Learners are trained by
:func:`mimetic.algorithms.bc.train_bc` from scratch on the aggregate at each iteration, for a
fixed number of steps or (``steps_per_label``) a fixed number of passes over the aggregate.
Theorem 2.2 of the notes: with per-step error ``epsilon`` the cost grows as ``u T epsilon``
(linearly in the horizon), against ``T^2 epsilon`` for behaviour cloning.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from tqdm.auto import tqdm

from mimetic.algorithms.bc import BCConfig, BCPolicy, train_bc
from mimetic.configs import check_choices
from mimetic.envs.experts import Expert
from mimetic.evaluation.rollouts import evaluate, rollout
from mimetic.runs import RunDirectory
from mimetic.types import Trajectory

Schedule = Literal["constant", "exponential", "one-then-zero"]


def beta_schedule(kind: Schedule, iteration: int, value: float = 0.5) -> float:
    """``beta_i`` for iteration ``i = 1, 2, ...``.

    * ``constant``: ``beta_i = value``;
    * ``exponential``: ``beta_i = value^(i - 1)`` (so ``beta_1 = 1``);
    * ``one-then-zero``: ``beta_1 = 1``, then 0 (pure DAgger after the first round).
    """
    if iteration < 1:
        raise ValueError(f"iteration: expected >= 1, got {iteration}")
    if kind == "constant":
        return value
    if kind == "exponential":
        return value ** (iteration - 1)
    if kind == "one-then-zero":
        return 1.0 if iteration == 1 else 0.0
    raise ValueError(f"kind: expected constant, exponential or one-then-zero, got {kind!r}")


@dataclass(frozen=True)
class DAggerConfig:
    """Settings of DAgger."""

    iterations: int = 5
    """N, rounds of data collection and retraining."""
    episodes_per_iteration: int = 5
    """Rollouts of pi_i per round."""
    horizon: int = 50
    """T, steps per rollout."""
    schedule: Schedule = "one-then-zero"
    """Beta schedule: constant, exponential (value^(i-1)) or one-then-zero."""
    beta: float = 0.5
    """The constant, or the base of the exponential schedule."""
    validation_episodes: int = 5
    """Rollouts of each learner to pick the best one."""
    bc: BCConfig = field(default_factory=BCConfig)
    """How each learner is trained on the aggregate."""
    steps_per_label: float = 0.0
    """If > 0, each learner trains for ``max(bc.steps, steps_per_label * |D|)`` steps, so the
    passes over the aggregate stay constant as it grows (0: always ``bc.steps``)."""
    seed: int = 0
    """Seed of rollouts and training."""

    def __post_init__(self) -> None:
        check_choices(self)
        for name in ("iterations", "episodes_per_iteration", "horizon", "validation_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"beta: expected a probability in [0, 1], got {self.beta}")
        if not self.steps_per_label >= 0.0:
            raise ValueError(f"steps_per_label: expected >= 0, got {self.steps_per_label}")


def training_steps(bc: BCConfig, transitions: int, steps_per_label: float) -> BCConfig:
    """``bc`` with ``max(bc.steps, round(steps_per_label * transitions))`` steps (unchanged
    for ``steps_per_label = 0``): a fixed number of passes over a growing dataset."""
    if steps_per_label <= 0:
        return bc
    return replace(bc, steps=max(bc.steps, round(steps_per_label * transitions)))


@dataclass
class DAggerResult:
    """Learners per iteration, their validation returns, the aggregate and the best one."""

    policies: list[BCPolicy]
    validation: list[dict[str, float]]
    dataset: list[Trajectory]
    labels_per_iteration: list[int]
    betas: list[float]

    @property
    def best_index(self) -> int:
        return int(np.argmax([v["return_mean"] for v in self.validation]))

    @property
    def best_policy(self) -> BCPolicy:
        return self.policies[self.best_index]


def _act(policy: BCPolicy) -> Callable[[Any], Any]:
    return lambda observation: policy.act(observation)


def dagger(env: Any, expert: Expert, config: DAggerConfig | None = None, *,
           demonstrations: Sequence[Trajectory] = (), run_dir: RunDirectory | None = None,
           progress: bool = True) -> DAggerResult:
    """Run DAgger in ``env`` with ``expert`` labelling every visited state."""
    config = config or DAggerConfig()
    dataset = list(demonstrations)
    if not dataset and beta_schedule(config.schedule, 1, config.beta) < 1.0:
        raise ValueError("demonstrations: without initial demonstrations the first round "
                         "must follow the expert (beta_1 = 1)")
    rng = np.random.default_rng(config.seed)
    def learner_config(seed: int) -> BCConfig:
        size = sum(len(t) for t in dataset)
        return replace(training_steps(config.bc, size, config.steps_per_label), seed=seed)

    policy = train_bc(dataset, learner_config(config.seed), progress=False) if dataset else None
    result = DAggerResult(policies=[], validation=[], dataset=dataset, labels_per_iteration=[],
                          betas=[])
    bar = tqdm(range(1, config.iterations + 1), desc="DAgger", disable=not progress,
               leave=False)
    for iteration in bar:
        beta = beta_schedule(config.schedule, iteration, config.beta)
        labels = 0
        for episode in range(config.episodes_per_iteration):
            if policy is not None:
                policy.reset()
            act = _act(policy) if policy is not None else (lambda o: expert.label(o, env))
            seed = config.seed + 1000 * iteration + episode
            result_episode = rollout(env, act, config.horizon, seed, expert=expert, beta=beta,
                                     rng=rng)
            visited = result_episode.trajectory
            assert result_episode.expert_actions is not None
            dataset.append(Trajectory(observations=visited.observations,
                                      actions=result_episode.expert_actions))
            labels += len(visited)
        policy = train_bc(dataset, learner_config(config.seed + iteration), progress=False)
        learner = policy
        validation = evaluate(env, _act(learner), config.validation_episodes, config.horizon,
                              seed=config.seed + 10**6, reset=learner.reset)
        result.policies.append(learner)
        result.validation.append(validation)
        result.labels_per_iteration.append(labels)
        result.betas.append(beta)
        if run_dir is not None:
            run_dir.log("dagger", iteration, beta=beta, labels=labels,
                        training_steps=learner_config(0).steps,
                        dataset_transitions=sum(len(t) for t in dataset),
                        validation_return=validation["return_mean"])
        bar.set_postfix(beta=f"{beta:.2f}", validation=f"{validation['return_mean']:.2f}",
                        refresh=False)
    bar.close()
    if run_dir is not None:
        run_dir.flush_metrics()
    return result
