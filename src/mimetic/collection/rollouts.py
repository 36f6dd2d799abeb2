"""Rolling policies out in Gymnasium environments and summarising their returns.

``evaluate_parallel`` runs the episodes in worker processes (one environment each), with the
same seeds and hence the same results as ``evaluate``.

``rollout`` runs one episode with an optional expert in the loop: every visited state is
labelled by the expert, and each executed action is the expert's with probability ``beta``,
else the learner's (DAgger's ``pi_i = beta_i pi* + (1 - beta_i) pi_hat_i``). ``evaluate``
reports the mean return with a 95% confidence interval (Student t) and the success rate when
the environment reports ``info["success"]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mimetic.core.statistics import confidence_interval
from mimetic.core.types import Trajectory
from mimetic.envs.experts import Expert

ActionFunction = Callable[[Any], Any]


@dataclass(frozen=True)
class Episode:
    """One rollout: the trajectory actually executed, and the expert's labels (or None)."""

    trajectory: Trajectory
    expert_actions: np.ndarray | None
    episode_return: float
    success: bool


def stack_observations(observations: list[Any]) -> Any:
    """Per-step observations (arrays, or dicts of arrays) -> one array or dict of arrays."""
    if observations and isinstance(observations[0], dict):
        return {key: np.stack([np.asarray(o[key]) for o in observations])
                for key in observations[0]}
    return np.asarray(observations)


def rollout(env: Any, act: ActionFunction, horizon: int, seed: int, *,
            expert: Expert | None = None, beta: float = 0.0,
            rng: np.random.Generator | None = None) -> Episode:
    """Run one episode of at most ``horizon`` steps from ``env.reset(seed=seed)``."""
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta: expected a probability in [0, 1], got {beta}")
    if beta > 0 and expert is None:
        raise ValueError("beta > 0 needs an expert")
    rng = rng or np.random.default_rng(seed)
    observation, _ = env.reset(seed=seed)
    observations, actions, rewards, labels = [observation], [], [], []
    success = False
    terminated = False
    for _ in range(horizon):
        label = expert.label(observation, env) if expert is not None else None
        use_expert = label is not None and rng.random() < beta
        action = label if use_expert else act(observation)
        observation, reward, terminated, truncated, info = env.step(action)
        observations.append(observation)
        actions.append(np.asarray(action))
        rewards.append(float(reward))
        if label is not None:
            labels.append(np.asarray(label))
        success = success or bool(info.get("success", False))
        if terminated or truncated:
            break
    trajectory = Trajectory(observations=stack_observations(observations),
                            actions=np.asarray(actions), rewards=np.asarray(rewards),
                            terminated=bool(terminated))
    return Episode(trajectory=trajectory,
                   expert_actions=np.asarray(labels) if expert is not None else None,
                   episode_return=float(np.sum(rewards)), success=success)


def evaluate(env: Any, act: ActionFunction, seeds: Sequence[int], horizon: int,
             reset: Callable[[], None] | None = None) -> dict[str, float]:
    """Mean return (with a 95% interval) and success rate over one rollout per seed in
    ``seeds`` (draw them with :func:`mimetic.core.seeding.env_seeds`)."""
    seeds = _checked_seeds(seeds)
    returns, successes = [], []
    for seed in seeds:
        if reset is not None:
            reset()
        result = rollout(env, act, horizon, seed)
        returns.append(result.episode_return)
        successes.append(result.success)
    return _summary(np.array(returns), successes)


def _checked_seeds(seeds: Sequence[int]) -> list[int]:
    if isinstance(seeds, (int, np.integer)):
        raise TypeError("seeds: expected a sequence of episode seeds (e.g. env_seeds(stream, "
                        f"n)), got the single integer {seeds}")
    out = [int(s) for s in seeds]
    if not out:
        raise ValueError("seeds: expected at least one episode seed")
    return out


def _summary(returns: np.ndarray, successes: Sequence[bool]) -> dict[str, float]:
    mean, half = confidence_interval(returns)
    return {"return_mean": mean, "return_ci95": half,
            "success_rate": float(np.mean(successes)), "episodes": float(len(returns))}


def _worker_episode(arguments: tuple[str, dict[str, Any], ActionFunction, int, int]
                    ) -> tuple[float, bool]:
    import gymnasium as gym

    import mimetic.envs  # noqa: F401  (registers mimetic's environments in the worker)

    env_id, env_kwargs, act, horizon, seed = arguments
    env = gym.make(env_id, **env_kwargs)
    try:
        reset = getattr(act, "reset", None)
        if callable(reset):
            reset()
        result = rollout(env, act, horizon, seed)
        return result.episode_return, result.success
    finally:
        env.close()


def evaluate_parallel(env_id: str, act: ActionFunction, seeds: Sequence[int], horizon: int,
                      workers: int = 2,
                      env_kwargs: dict[str, Any] | None = None) -> dict[str, float]:
    """:func:`evaluate` with the episodes spread over ``workers`` processes.

    ``act`` must be picklable (a policy object with ``__call__`` or a module-level function);
    an object with a ``reset()`` method is reset before each episode.
    """
    import multiprocessing

    if workers < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    seeds = _checked_seeds(seeds)
    jobs = [(env_id, env_kwargs or {}, act, horizon, seed) for seed in seeds]
    context = multiprocessing.get_context("fork")
    with context.Pool(processes=min(workers, len(seeds))) as pool:
        outcomes = pool.map(_worker_episode, jobs)
    return _summary(np.array([r for r, _ in outcomes]), [s for _, s in outcomes])
