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

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as scipy_stats

from mimetic.envs.experts import Expert
from mimetic.types import Trajectory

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


def confidence_interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """``(mean, half-width)`` of a Student-t interval (half-width 0 for one value)."""
    values = np.asarray(values, dtype=np.float64)
    mean = float(values.mean())
    if values.size < 2:
        return mean, 0.0
    half = float(scipy_stats.t.ppf(0.5 + level / 2, values.size - 1)
                 * values.std(ddof=1) / np.sqrt(values.size))
    return mean, half


def evaluate(env: Any, act: ActionFunction, episodes: int, horizon: int,
             seed: int = 0, reset: Callable[[], None] | None = None) -> dict[str, float]:
    """Mean return (with a 95% interval) and success rate over ``episodes`` seeded rollouts."""
    returns, successes = [], []
    for episode in range(episodes):
        if reset is not None:
            reset()
        result = rollout(env, act, horizon, seed + episode)
        returns.append(result.episode_return)
        successes.append(result.success)
    mean, half = confidence_interval(np.array(returns))
    return {"return_mean": mean, "return_ci95": half,
            "success_rate": float(np.mean(successes)), "episodes": float(episodes)}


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


def evaluate_parallel(env_id: str, act: ActionFunction, episodes: int, horizon: int,
                      seed: int = 0, workers: int = 2,
                      env_kwargs: dict[str, Any] | None = None) -> dict[str, float]:
    """:func:`evaluate` with the episodes spread over ``workers`` processes.

    ``act`` must be picklable (a policy object with ``__call__`` or a module-level function);
    an object with a ``reset()`` method is reset before each episode.
    """
    import multiprocessing

    if workers < 1:
        raise ValueError(f"workers: expected >= 1, got {workers}")
    jobs = [(env_id, env_kwargs or {}, act, horizon, seed + k) for k in range(episodes)]
    context = multiprocessing.get_context("fork")
    with context.Pool(processes=min(workers, episodes)) as pool:
        outcomes = pool.map(_worker_episode, jobs)
    returns = np.array([r for r, _ in outcomes])
    mean, half = confidence_interval(returns)
    return {"return_mean": mean, "return_ci95": half,
            "success_rate": float(np.mean([s for _, s in outcomes])),
            "episodes": float(episodes)}
