"""The RL step every continuous inverse-RL method shares: stable-baselines3 PPO on vectorised
environments whose true reward the policy never sees (:class:`Recorder` records it and hands
PPO zeros), a running return scale for learned rewards, and isolation of the global random
state that stable-baselines3 seeds."""

from __future__ import annotations

import contextlib
import random
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from mimetic.core.configs import check_choices
from mimetic.core.executor import limit_threads


@dataclass(frozen=True)
class PPOConfig:
    """The RL step (stable-baselines3 PPO) shared by every method and by re-optimisation."""

    n_envs: int = 8
    """Environments stepped together (one process)."""
    n_steps: int = 240
    """Steps per environment between updates (one round of the IRL loop)."""
    batch_size: int = 240
    """PPO minibatch."""
    n_epochs: int = 10
    """PPO epochs per round."""
    learning_rate: float = 3e-4
    """Adam step size of the policy and value networks."""
    gamma: float = 0.99
    """Discount."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    ent_coef: float = 0.0
    """Entropy bonus."""
    clip_range: float = 0.2
    """PPO's ratio clip."""
    hidden: tuple[int, ...] = (64, 64)
    """Policy and value network widths."""
    log_std_init: float = -0.5
    """Initial log std of the Gaussian policy."""
    scale_reward: Literal["auto", "on", "off"] = "auto"
    """Divide the reward by the running std of its discounted return before PPO sees it:
    'auto' does for GCL's unbounded cost, the true reward and re-optimisation, and does not
    for GAIL's and AIRL's discriminator rewards (measured on the cost map: AIRL reached -56.7
    unscaled vs -70.8 scaled, 2 seeds; see docs/irl-continuous.md)."""

    def __post_init__(self) -> None:
        for name in ("n_envs", "n_steps", "batch_size", "n_epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden: expected positive widths, got {self.hidden}")
        if not 0 < self.gamma <= 1 or not 0 <= self.gae_lambda <= 1:
            raise ValueError(f"gamma / gae_lambda: expected in (0, 1] / [0, 1], got "
                             f"{self.gamma} / {self.gae_lambda}")
        check_choices(self)
        if not self.learning_rate > 0 or self.ent_coef < 0 or not self.clip_range > 0:
            raise ValueError("learning_rate and clip_range: expected > 0, ent_coef >= 0")


@contextlib.contextmanager
def isolated_randomness(threads: int = 1) -> Iterator[None]:
    """Run stable-baselines3 (which seeds Python's, NumPy's and torch's global generators)
    without leaving a trace on the caller's global random state, on ``threads`` torch and
    BLAS threads (:func:`mimetic.core.executor.limit_threads`)."""
    python_state, numpy_state = random.getstate(), np.random.get_state()  # noqa: NPY002
    try:
        with limit_threads(threads), torch.random.fork_rng(devices=[]):
            yield
    finally:
        random.setstate(python_state)
        np.random.set_state(numpy_state)  # noqa: NPY002


class Recorder:
    """Wraps a stable-baselines3 VecEnv: records ``(s, a, s', terminated, done)`` and the true
    episode returns, and hands PPO zero rewards (the loop writes the learned ones)."""

    def __init__(self, venv: Any) -> None:
        from stable_baselines3.common.vec_env import VecEnvWrapper

        recorder = self

        class Wrapper(VecEnvWrapper):
            def reset(self) -> Any:
                obs = self.venv.reset()
                recorder.last_obs = np.asarray(obs, np.float32).copy()
                recorder.returns[:] = 0.0
                return obs

            def step_async(self, actions: np.ndarray) -> None:
                recorder.actions = np.asarray(actions, np.float32).copy()
                self.venv.step_async(actions)

            def step_wait(self) -> Any:
                obs, rewards, dones, infos = self.venv.step_wait()
                recorder.record(np.asarray(obs, np.float32), rewards, dones, infos)
                return obs, np.zeros_like(rewards), dones, infos

        self.env = Wrapper(venv)
        n = venv.num_envs
        self.last_obs = np.zeros((n, *venv.observation_space.shape), np.float32)
        self.actions = np.zeros((n, *venv.action_space.shape), np.float32)
        self.returns = np.zeros(n)
        self.steps = 0
        self.curve: list[tuple[int, float]] = []
        self.buffer: list[tuple[np.ndarray, ...]] = []

    def record(self, obs: np.ndarray, rewards: np.ndarray, dones: np.ndarray,
               infos: Sequence[dict[str, Any]]) -> None:
        next_obs = obs.copy()
        terminated = np.zeros(len(dones), bool)
        for i, done in enumerate(dones):
            if done:
                next_obs[i] = infos[i]["terminal_observation"]
                terminated[i] = not infos[i].get("TimeLimit.truncated", False)
        self.buffer.append((self.last_obs, self.actions, next_obs, terminated,
                            np.asarray(dones, bool), np.asarray(rewards, np.float64)))
        self.returns += rewards
        self.steps += len(dones)
        for i in np.flatnonzero(dones).tolist():
            self.curve.append((self.steps, float(self.returns[i])))
            self.returns[i] = 0.0
        self.last_obs = obs.copy()

    def take(self) -> tuple[np.ndarray, ...]:
        """This round's ``(obs, actions, next_obs, terminated, dones, true rewards)``, each
        ``(n_steps, n_envs, ...)``."""
        stacked = tuple(np.stack(parts) for parts in zip(*self.buffer, strict=True))
        self.buffer = []
        return stacked


def make_vec_env(env_factory: Callable[[], Any], n_envs: int, seed: int) -> Any:
    """``n_envs`` copies of ``env_factory()`` in one process (a DummyVecEnv), seeded."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([env_factory for _ in range(n_envs)])
    venv.seed(seed)
    return venv


def policy_log_prob(policy: Any, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    _, log_prob, _ = policy.evaluate_actions(obs, actions)
    return log_prob.reshape(-1)


class ReturnScale:
    """Divides rewards by the running std of the discounted return they add up to (as
    stable-baselines3's ``VecNormalize`` does), so the value function sees returns of order 1
    whatever the learned reward's scale; signs are kept."""

    def __init__(self, n_envs: int, gamma: float) -> None:
        self.gamma = gamma
        self.returns = np.zeros(n_envs)
        self.count, self.mean, self.m2 = 0, 0.0, 0.0

    def __call__(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """``rewards`` and ``dones`` ``(n_steps, n_envs)`` in time order."""
        seen = np.empty_like(rewards, dtype=np.float64)
        for t in range(len(rewards)):
            self.returns = self.returns * self.gamma + rewards[t]
            seen[t] = self.returns
            self.returns[dones[t]] = 0.0
        values = seen.ravel()
        n = values.size
        batch_mean, batch_var = float(values.mean()), float(values.var())
        total = self.count + n
        delta = batch_mean - self.mean
        self.m2 += batch_var * n + delta ** 2 * self.count * n / total
        self.mean += delta * n / total
        self.count = int(total)
        std = float(np.sqrt(self.m2 / self.count))
        return np.asarray(rewards, np.float64) / max(std, 1e-8)
