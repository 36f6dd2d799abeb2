"""Inverse RL on continuous control: Guided Cost Learning, GAIL and AIRL around one RL step.

One loop serves the three methods (:func:`learn_reward`):

1. the policy (stable-baselines3 PPO, one torch thread) collects ``n_envs x n_steps``
   transitions on the true environment, whose reward it never sees (the wrapper records it
   for the learning curve and hands PPO zeros);
2. the reward model is updated on those samples against the demonstrations -- GCL's cost by
   the importance-sampled MaxEnt objective over a mixture of the last policies' trajectories
   and the demonstrations (:mod:`mimetic.irl.gcl`); GAIL's and AIRL's discriminators by the
   logistic loss (:mod:`mimetic.irl.adversarial`);
3. the batch is relabelled with the updated learned reward (scaled by a running std), its
   advantages recomputed, and PPO updates on it.

The paper's policy step for GCL is guided policy search with time-varying linear-Gaussian
controllers; here every method shares the model-free PPO step (so the comparison isolates
the reward objectives). The policy's log-densities of its own raw actions, recorded before
the update, give GCL's importance weights.

A learned reward is tested by :func:`reoptimise`: a fresh PPO policy trained from scratch on
the frozen learned reward, scored by the true return.
"""

from __future__ import annotations

import contextlib
import copy
import os
import random
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from tqdm.auto import tqdm

from mimetic import peers
from mimetic.core.configs import check_choices
from mimetic.core.executor import limit_threads
from mimetic.core.seeding import SeedLike, numpy_generator, stream, torch_seed
from mimetic.core.types import Trajectory
from mimetic.irl.adversarial import (
    AdversarialConfig,
    AIRLRewardNetwork,
    DiscriminatorNetwork,
    airl_logits,
    discriminator_accuracy,
    discriminator_loss,
    gail_reward,
)
from mimetic.irl.gcl import (
    CostNetwork,
    GCLConfig,
    effective_sample_size,
    gcl_loss,
    importance_weights,
    lcr_penalty,
    mixture_log_density,
    mono_penalty,
)
from mimetic.nn.encoders import MLP

Method = Literal["gail", "airl", "gcl"]
RewardFunction = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""``reward(obs, actions, next_obs, terminated) -> (N,)`` on batches of transitions."""

_INIT, _PPO, _DEMO_DENSITY = 0, 1, 2  # seed streams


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


@dataclass(frozen=True)
class IrlLearnerConfig:
    """One inverse-RL run: the method, its reward model and the RL step."""

    method: Method = "airl"
    """'gcl' (Finn et al. 2016), 'gail' (Ho & Ermon 2016) or 'airl' (Fu et al. 2018)."""
    steps: int = 100_000
    """Environment steps of the learner (rounded up to whole rounds)."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """The RL step."""
    adversarial: AdversarialConfig = field(default_factory=AdversarialConfig)
    """GAIL's / AIRL's discriminator (used when method is 'gail' or 'airl')."""
    gcl: GCLConfig = field(default_factory=GCLConfig)
    """GCL's cost and importance sampling (used when method is 'gcl')."""
    relabel: Literal["after-update", "before-update"] = "after-update"
    """Which reward model scores a round's transitions for PPO: the one just updated on them,
    or the one before the update (as imitation 1.0.1 does: its reward is computed while the
    transitions are collected)."""
    seed: int = 0
    """Root of the run's streams (network init, PPO, the demonstrations' density fit)."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.steps < 1:
            raise ValueError(f"steps: expected >= 1, got {self.steps}")


# ------------------------------------------------------------------------ demonstrations
@dataclass(frozen=True)
class Transitions:
    """Flat transitions (s, a, s', terminated) and their episodes' boundaries."""

    observations: np.ndarray
    actions: np.ndarray
    next_observations: np.ndarray
    terminated: np.ndarray
    episode_starts: np.ndarray
    """Index of each episode's first transition (ascending; episodes are contiguous)."""

    def __len__(self) -> int:
        return len(self.actions)

    def episodes(self) -> list[slice]:
        ends = [*self.episode_starts[1:].tolist(), len(self)]
        return [slice(int(a), int(b)) for a, b in zip(self.episode_starts, ends, strict=True)]


def transitions_of(trajectories: Sequence[Trajectory]) -> Transitions:
    """Demonstrations (vector observations, continuous actions) as :class:`Transitions`.

    Raises:
        ValueError: no trajectories, an empty one, dict observations or non-finite values,
            naming the trajectory.
    """
    if not trajectories:
        raise ValueError("demonstrations: expected at least one trajectory")
    obs, acts, nxt, term, starts = [], [], [], [], []
    count = 0
    for index, trajectory in enumerate(trajectories):
        observations = trajectory.observations
        if isinstance(observations, dict) or not isinstance(observations, np.ndarray):
            raise ValueError(f"demonstrations[{index}]: expected vector observations (an "
                             "array (T + 1, d)); inverse RL here takes state observations")
        length = len(trajectory)
        if length == 0:
            raise ValueError(f"demonstrations[{index}]: an empty trajectory")
        actions = np.asarray(trajectory.actions, np.float32).reshape(length, -1)
        states = np.asarray(observations, np.float32).reshape(length + 1, -1)
        if not (np.all(np.isfinite(actions)) and np.all(np.isfinite(states))):
            raise ValueError(f"demonstrations[{index}]: non-finite observations or actions")
        starts.append(count)
        count += length
        obs.append(states[:-1])
        nxt.append(states[1:])
        acts.append(actions)
        done = np.zeros(length, bool)
        done[-1] = bool(trajectory.terminated)
        term.append(done)
    shapes = {o.shape[1] for o in obs}, {a.shape[1] for a in acts}
    if len(shapes[0]) != 1 or len(shapes[1]) != 1:
        raise ValueError(f"demonstrations: observation / action sizes differ between "
                         f"trajectories ({sorted(shapes[0])} / {sorted(shapes[1])})")
    return Transitions(np.concatenate(obs), np.concatenate(acts), np.concatenate(nxt),
                       np.concatenate(term), np.array(starts))


# ------------------------------------------------------------------------ global state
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


# ------------------------------------------------------------------------ the reward models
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


class _GailReward(RewardModel):
    def __init__(self, network: DiscriminatorNetwork) -> None:
        self.network = network

    def policy_reward(self, obs, actions, next_obs, terminated, log_pi):  # type: ignore[no-untyped-def]
        return gail_reward(self.network(obs, actions))

    def learned_reward(self, obs, actions, next_obs, terminated):  # type: ignore[no-untyped-def]
        return gail_reward(self.network(obs, actions))


class _AirlReward(RewardModel):
    def __init__(self, network: AIRLRewardNetwork, entropy_in_reward: bool) -> None:
        self.network = network
        self.entropy_in_reward = entropy_in_reward

    def policy_reward(self, obs, actions, next_obs, terminated, log_pi):  # type: ignore[no-untyped-def]
        f = self.network.shaped(obs, actions, next_obs, terminated)
        return f - log_pi if self.entropy_in_reward else f

    def learned_reward(self, obs, actions, next_obs, terminated):  # type: ignore[no-untyped-def]
        # g of the state reached: the environments here reward the state a step reaches.
        return self.network.reward(next_obs, actions)


class _GclReward(RewardModel):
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


# ------------------------------------------------------------------------ the environment side
class _Recorder:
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


# ------------------------------------------------------------------------ the loop
@dataclass
class RoundLog:
    """Diagnostics of one round."""

    env_steps: int
    reward_loss: float
    accuracy: float = float("nan")
    effective_sample_size: float = float("nan")


@dataclass
class IrlResult:
    """Outcome of learn_reward (or reoptimise).

    Attributes:
        method: 'gcl', 'gail', 'airl' or 'frozen' (re-optimisation).
        model: the trained stable-baselines3 PPO model (the policy).
        reward: the learned reward as a function of transitions (frozen copy).
        network: the reward model's network (cost, discriminator or g/h).
        curve: (environment steps, true return) of each finished training episode.
        rounds: per-round diagnostics.
        env_steps: environment steps taken.
        seconds, cpu_seconds: wall and process CPU time of the whole loop.
    """

    method: str
    model: Any
    reward: RewardFunction
    network: torch.nn.Module
    curve: list[tuple[int, float]]
    rounds: list[RoundLog]
    env_steps: int
    seconds: float
    cpu_seconds: float

    def act(self, observation: Any) -> np.ndarray:
        """The policy's deterministic action."""
        action, _ = self.model.predict(np.asarray(observation, np.float32), deterministic=True)
        return np.asarray(action)

    def reset(self, n: int = 1, generators: Sequence[Any] | None = None) -> None:
        """Start ``n`` episodes: nothing to do, the deterministic policy keeps no state."""
        del n, generators

    def act_batch(self, observations: Any, episodes: Sequence[int] | None = None
                  ) -> np.ndarray:
        """``(B, action_dim)`` deterministic actions for ``(B, obs_dim)`` observations, in one
        forward pass (what :func:`mimetic.evaluation.episodes.evaluate_policy` calls)."""
        del episodes
        actions, _ = self.model.predict(np.asarray(observations, np.float32),
                                        deterministic=True)
        return np.asarray(actions)

    @property
    def steps_per_second(self) -> float:
        return self.env_steps / max(self.seconds, 1e-9)


def _standardisation(demos: Transitions) -> tuple[torch.Tensor, torch.Tensor]:
    joined = np.concatenate([demos.observations, demos.actions], axis=1)
    mean = torch.as_tensor(joined.mean(axis=0), dtype=torch.float32)
    std = torch.as_tensor(joined.std(axis=0) + 1e-3, dtype=torch.float32)
    return mean, std


class _GaussianFit(torch.nn.Module):
    """A Gaussian behaviour-cloning fit of the demonstrations: their density in GCL's mixture."""

    def __init__(self, obs_dim: int, act_dim: int, mean: torch.Tensor, std: torch.Tensor
                 ) -> None:
        super().__init__()
        self.net = MLP(obs_dim, (64, 64), act_dim, torch.nn.Tanh)
        self.log_std = torch.nn.Parameter(torch.zeros(act_dim))
        self.mean: torch.Tensor
        self.std: torch.Tensor
        self.register_buffer("mean", mean[:obs_dim])
        self.register_buffer("std", std[:obs_dim])

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        distribution = torch.distributions.Normal(self.net((obs - self.mean) / self.std),
                                                  self.log_std.exp())
        return distribution.log_prob(actions).sum(-1)


def fit_demo_density(demos: Transitions, seed: SeedLike, steps: int = 500
                     ) -> _GaussianFit:
    """Fit :class:`_GaussianFit` by maximum likelihood (Adam, full batch)."""
    mean, std = _standardisation(demos)
    torch.manual_seed(torch_seed(seed))
    model = _GaussianFit(demos.observations.shape[1], demos.actions.shape[1], mean, std)
    optimiser = torch.optim.Adam(model.parameters(), lr=3e-3)
    obs = torch.as_tensor(demos.observations)
    actions = torch.as_tensor(demos.actions)
    for _ in range(steps):
        loss = -model.log_prob(obs, actions).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return model.eval()


class _Episodes:
    """GCL's background pool: whole episodes from the last rounds, with raw actions."""

    def __init__(self, n_envs: int, retained: int) -> None:
        self.partial: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in range(n_envs)]
        self.rounds: deque[list[tuple[np.ndarray, np.ndarray]]] = deque(maxlen=retained)
        self.snapshots: deque[dict[str, torch.Tensor]] = deque(maxlen=retained)

    def add_round(self, obs: np.ndarray, raw_actions: np.ndarray, next_obs: np.ndarray,
                  dones: np.ndarray, snapshot: dict[str, torch.Tensor]) -> None:
        finished = []
        for t in range(obs.shape[0]):
            for i in range(obs.shape[1]):
                self.partial[i].append((obs[t, i], raw_actions[t, i]))
                if dones[t, i]:
                    states = np.stack([o for o, _ in self.partial[i]] + [next_obs[t, i]])
                    actions = np.stack([a for _, a in self.partial[i]])
                    finished.append((states, actions))
                    self.partial[i] = []
        self.rounds.append(finished)
        self.snapshots.append(snapshot)

    def episodes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [episode for round_ in self.rounds for episode in round_]


def _policy_log_prob(policy: Any, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    _, log_prob, _ = policy.evaluate_actions(obs, actions)
    return log_prob.reshape(-1)


class _Learner:
    """The reward side of the loop (see the module docstring)."""

    def __init__(self, config: IrlLearnerConfig, demos: Transitions,
                 reward_model: RewardModel | None, obs_dim: int, act_dim: int) -> None:
        self.config = config
        self.demos = demos
        self.generator = numpy_generator(stream(config.seed, _INIT))
        mean, std = _standardisation(demos)
        self.rounds: list[RoundLog] = []
        self.optimiser: torch.optim.Optimizer | None = None
        self.demo_density: _GaussianFit | None = None
        self.pool: _Episodes | None = None
        self.reward_scale = _ReturnScale(config.ppo.n_envs, config.ppo.gamma)
        adversarial = reward_model is None and config.method in ("gail", "airl")
        self._scaled = (config.ppo.scale_reward == "on"
                        or (config.ppo.scale_reward == "auto" and not adversarial))
        if reward_model is not None:
            self.model = reward_model
            return
        torch.manual_seed(torch_seed(stream(config.seed, _INIT)))
        settings: GCLConfig | AdversarialConfig = config.adversarial
        self.demo_tensors = [torch.as_tensor(x, dtype=torch.float32) for x in
                             (demos.observations, demos.actions, demos.next_observations,
                              demos.terminated)]
        fixed = config.adversarial.normalisation == "demonstrations"
        scale_mean, scale_std = (mean, std) if fixed else (None, None)
        if config.method == "gail":
            self.model = _GailReward(DiscriminatorNetwork(obs_dim, act_dim, config.adversarial,
                                                          scale_mean, scale_std))
        elif config.method == "airl":
            self.model = _AirlReward(AIRLRewardNetwork(obs_dim, act_dim, config.adversarial,
                                                       config.ppo.gamma, scale_mean,
                                                       scale_std),
                                     config.adversarial.entropy_in_reward)
        else:
            settings = config.gcl
            self.model = _GclReward(CostNetwork(obs_dim, config.gcl, mean[:obs_dim],
                                                std[:obs_dim]))
            self.pool = _Episodes(config.ppo.n_envs, config.gcl.retained_rounds)
            if config.gcl.demo_density == "bc":
                self.demo_density = fit_demo_density(demos, stream(config.seed, _DEMO_DENSITY))
            self.demo_episodes = [(np.concatenate([demos.observations[s],
                                                   demos.next_observations[s][-1:]]),
                                   demos.actions[s]) for s in demos.episodes()]
        self.optimiser = torch.optim.Adam(self.model.network.parameters(),
                                          lr=settings.learning_rate,
                                          weight_decay=settings.weight_decay)

    # -- one round
    def round(self, model: Any, batch: tuple[np.ndarray, ...], env_steps: int) -> None:
        obs, actions, next_obs, terminated, dones, true_rewards = batch
        buffer = model.rollout_buffer
        flat = [torch.as_tensor(x.reshape(-1, *x.shape[2:]), dtype=torch.float32)
                for x in (obs, actions, next_obs, terminated)]
        if self.config.relabel == "before-update":
            reward = self._policy_rewards(model, flat, true_rewards, buffer.rewards.shape)
        if self.optimiser is not None:
            if self.config.method == "gcl":
                assert self.pool is not None
                self.pool.add_round(obs, buffer.actions.copy(), next_obs, dones,
                                    copy.deepcopy(model.policy.state_dict()))
                log = self._gcl_update(model, env_steps)
            else:
                log = self._discriminator_update(model, flat, env_steps)
            self.rounds.append(log)
        if self.config.relabel == "after-update":
            reward = self._policy_rewards(model, flat, true_rewards, buffer.rewards.shape)
        if self._scaled:
            reward = self.reward_scale(reward, dones)
        buffer.rewards += reward.astype(buffer.rewards.dtype)

    def _policy_rewards(self, model: Any, flat: list[torch.Tensor], true_rewards: np.ndarray,
                        shape: tuple[int, ...]) -> np.ndarray:
        if isinstance(self.model, TrueReward):
            return true_rewards
        with torch.no_grad():
            log_pi = _policy_log_prob(model.policy, flat[0], flat[1])
            reward = self.model.policy_reward(flat[0], flat[1], flat[2], flat[3], log_pi)
        return reward.numpy().reshape(shape)

    def _discriminator_update(self, model: Any, flat: list[torch.Tensor], env_steps: int
                              ) -> RoundLog:
        settings = self.config.adversarial
        demos = self.demo_tensors
        assert self.optimiser is not None
        losses, accuracies = [], []
        for _ in range(settings.updates_per_round):
            e = self.generator.integers(0, len(self.demos), settings.batch_size)
            p = self.generator.integers(0, len(flat[0]), settings.batch_size)
            expert = [x[e] for x in demos]
            policy = [x[p] for x in flat]
            if settings.normalisation == "running":
                self.model.network.observe(torch.cat([expert[0], policy[0]]),
                                           torch.cat([expert[1], policy[1]]))
            if self.config.method == "gail":
                expert_logits = self.model.network(expert[0], expert[1])
                policy_logits = self.model.network(policy[0], policy[1])
            else:
                with torch.no_grad():
                    expert_log_pi = _policy_log_prob(model.policy, expert[0], expert[1])
                    policy_log_pi = _policy_log_prob(model.policy, policy[0], policy[1])
                expert_logits = airl_logits(self.model.network.shaped(*expert), expert_log_pi)
                policy_logits = airl_logits(self.model.network.shaped(*policy), policy_log_pi)
            loss = discriminator_loss(expert_logits, policy_logits)
            self.optimiser.zero_grad()
            loss.backward()
            self.optimiser.step()
            losses.append(float(loss.detach()))
            accuracies.append(discriminator_accuracy(expert_logits.detach(),
                                                     policy_logits.detach()))
        return RoundLog(env_steps, float(np.mean(losses)), accuracy=float(np.mean(accuracies)))

    def _gcl_update(self, model: Any, env_steps: int) -> RoundLog:
        settings = self.config.gcl
        assert self.pool is not None and self.optimiser is not None
        samples = self.pool.episodes()
        if not samples:
            return RoundLog(env_steps, float("nan"))
        everything = samples + self.demo_episodes
        component_logs = self._component_log_densities(model, everything)
        counts = [len(r) for r in self.pool.rounds]
        if self.demo_density is not None:
            counts.append(len(self.demo_episodes))
        log_q_all = mixture_log_density(component_logs, torch.tensor(counts, dtype=torch.float64)
                                        ).float()
        network = self.model.network
        losses, sizes = [], []
        for _ in range(settings.updates_per_round):
            d = self.generator.integers(0, len(self.demo_episodes), settings.demo_batch)
            s = self.generator.integers(0, len(samples), settings.sample_batch)
            background = [*s.tolist(), *(len(samples) + d).tolist()]
            demo_steps = [self._step_costs(network, self.demo_episodes[i]) for i in d]
            sample_steps = [self._step_costs(network, everything[i]) for i in s]
            demo_costs = torch.stack([c.sum() for c in demo_steps])
            background_costs = torch.cat([torch.stack([c.sum() for c in sample_steps]),
                                          demo_costs])
            log_q = log_q_all[background]
            loss = gcl_loss(demo_costs, background_costs, log_q)
            if settings.lcr > 0:
                loss = loss + settings.lcr * torch.stack(
                    [lcr_penalty(c[None])[0] for c in demo_steps + sample_steps]).mean()
            if settings.mono > 0:
                loss = loss + settings.mono * torch.stack(
                    [mono_penalty(c[None])[0] for c in demo_steps]).mean()
            self.optimiser.zero_grad()
            loss.backward()
            self.optimiser.step()
            losses.append(float(loss.detach()))
            sizes.append(effective_sample_size(
                importance_weights(background_costs.detach(), log_q)) / len(background))
        return RoundLog(env_steps, float(np.mean(losses)),
                        effective_sample_size=float(np.mean(sizes)))

    @staticmethod
    def _step_costs(network: torch.nn.Module, episode: tuple[np.ndarray, np.ndarray]
                    ) -> torch.Tensor:
        states, actions = episode
        return network(torch.as_tensor(states[1:], dtype=torch.float32),
                       torch.as_tensor(np.clip(actions, -1, 1), dtype=torch.float32))

    def _component_log_densities(self, model: Any, episodes: list[tuple[np.ndarray, np.ndarray]]
                                 ) -> torch.Tensor:
        assert self.pool is not None
        lengths = [len(a) for _, a in episodes]
        obs = torch.as_tensor(np.concatenate([s[:-1] for s, _ in episodes]), dtype=torch.float32)
        actions = torch.as_tensor(np.concatenate([a for _, a in episodes]), dtype=torch.float32)
        segments = torch.as_tensor(np.repeat(np.arange(len(episodes)), lengths))
        policy = copy.deepcopy(model.policy)
        rows = []
        with torch.no_grad():
            for snapshot in self.pool.snapshots:
                policy.load_state_dict(snapshot)
                steps = _policy_log_prob(policy, obs, actions).double()
                rows.append(torch.zeros(len(episodes), dtype=torch.float64)
                            .index_add_(0, segments, steps))
            if self.demo_density is not None:
                steps = self.demo_density.log_prob(obs, actions).double()
                rows.append(torch.zeros(len(episodes), dtype=torch.float64)
                            .index_add_(0, segments, steps))
        return torch.stack(rows)


class _ReturnScale:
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


def learn_reward(env_factory: Callable[[], Any], demonstrations: Sequence[Trajectory] |
                 Transitions, config: IrlLearnerConfig | None = None, *,
                 reward_model: RewardModel | None = None, progress: bool = True,
                 description: str | None = None) -> IrlResult:
    """Run GCL, GAIL or AIRL (``config.method``) for ``config.steps`` environment steps.

    ``reward_model`` (a :class:`FrozenReward`) turns the loop into plain RL on a fixed reward:
    :func:`reoptimise`. The caller's global random state is left as it was.
    """
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    config = config or IrlLearnerConfig()
    demos = (demonstrations if isinstance(demonstrations, Transitions)
             else transitions_of(demonstrations))
    ppo = config.ppo
    start, cpu_start = time.perf_counter(), time.process_time()
    with isolated_randomness(threads=1):
        ppo_seed = int(numpy_generator(stream(config.seed, _PPO)).integers(2 ** 31 - 1))
        venv = make_vec_env(env_factory, ppo.n_envs, ppo_seed)
        recorder = _Recorder(venv)
        obs_dim = int(np.prod(venv.observation_space.shape))
        act_dim = int(np.prod(venv.action_space.shape))
        if demos.observations.shape[1] != obs_dim or demos.actions.shape[1] != act_dim:
            raise ValueError(f"demonstrations: observations of size "
                             f"{demos.observations.shape[1]} and actions of size "
                             f"{demos.actions.shape[1]}, the environment has {obs_dim} and "
                             f"{act_dim}")
        learner = _Learner(config, demos, reward_model, obs_dim, act_dim)
        model = PPO("MlpPolicy", recorder.env, n_steps=ppo.n_steps, batch_size=ppo.batch_size,
                    n_epochs=ppo.n_epochs, learning_rate=ppo.learning_rate, gamma=ppo.gamma,
                    gae_lambda=ppo.gae_lambda, ent_coef=ppo.ent_coef,
                    clip_range=ppo.clip_range, seed=ppo_seed, device="cpu", verbose=0,
                    policy_kwargs={"net_arch": list(ppo.hidden),
                                   "log_std_init": ppo.log_std_init})
        per_round = ppo.n_envs * ppo.n_steps
        total = -(-config.steps // per_round) * per_round
        label = description or (config.method if reward_model is None else "re-optimise")
        bar = tqdm(total=total, desc=label, disable=not progress, leave=False, unit="step")

        class Callback(BaseCallback):
            def _on_step(self) -> bool:
                return True

            def _on_rollout_end(self) -> None:
                learner.round(self.model, recorder.take(), recorder.steps)
                self.model.rollout_buffer.compute_returns_and_advantage(  # type: ignore[attr-defined]
                    last_values=self.locals["values"], dones=self.locals["dones"])
                bar.update(per_round)
                if recorder.curve:
                    recent = [r for _, r in recorder.curve[-ppo.n_envs:]]
                    postfix = {"true_return": f"{np.mean(recent):.1f}"}
                    if learner.rounds:
                        postfix["loss"] = f"{learner.rounds[-1].reward_loss:.3f}"
                    bar.set_postfix(postfix)

        model.learn(total_timesteps=total, callback=Callback())
        bar.close()
        venv.close()
    return IrlResult(method=config.method if reward_model is None else
                     type(reward_model).__name__, model=model,
                     reward=learner.model.as_function(), network=learner.model.network,
                     curve=recorder.curve, rounds=learner.rounds, env_steps=recorder.steps,
                     seconds=time.perf_counter() - start,
                     cpu_seconds=time.process_time() - cpu_start)


def reoptimise(env_factory: Callable[[], Any], reward: RewardFunction, demonstrations:
               Sequence[Trajectory] | Transitions, config: IrlLearnerConfig | None = None, *,
               progress: bool = True) -> IrlResult:
    """A fresh PPO policy trained from scratch on a frozen learned reward (``config.ppo`` and
    ``config.steps``); the demonstrations only check sizes."""
    return learn_reward(env_factory, demonstrations, config, reward_model=FrozenReward(reward),
                        progress=progress, description="re-optimise")


def reward_correlation(reward: RewardFunction, transitions: Transitions,
                       true_rewards: np.ndarray) -> float:
    """Pearson correlation of a learned reward and the true one on the same transitions."""
    learned = reward(transitions.observations, transitions.actions,
                     transitions.next_observations, transitions.terminated)
    true_rewards = np.asarray(true_rewards, np.float64)
    if learned.std() < 1e-12 or true_rewards.std() < 1e-12:
        return 0.0
    return float(np.corrcoef(learned, true_rewards)[0, 1])


# ------------------------------------------------------------------------ the peer


def imitation_reference(python: str, algorithm: str, task: Any, demos: Transitions,
                        learner: IrlLearnerConfig, seed: int, test_seeds: Sequence[int],
                        folder: Path) -> dict[str, Any]:
    """imitation's GAIL or AIRL on the same demonstrations, environment budget and PPO
    settings as ``learner``, scored on ``test_seeds``; the script's JSON result.

    ``task`` is a :class:`mimetic.envs.irl_tasks.ContinuousIrlTask` with a ``peer_env``.
    """
    if task.peer_env is None:
        raise ValueError(f"{task.name}: imitation has no counterpart of this task")
    peers.require(python, "irl")
    folder.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(suffix=".npz", dir=folder)
    os.close(fd)
    convert = task.peer_observations or (lambda x: x)
    ends = np.zeros(len(demos), bool)
    ends[[s.stop - 1 for s in demos.episodes()]] = True
    np.savez(name, obs=convert(demos.observations), acts=demos.actions,
             next_obs=convert(demos.next_observations), dones=ends)
    ppo = learner.ppo
    payload = {"algorithm": algorithm, "env": task.peer_env,
               "max_episode_steps": task.horizon, "demonstrations": name,
               "total_timesteps": learner.steps, "n_envs": ppo.n_envs, "seed": seed,
               "ppo": {"n_steps": ppo.n_steps, "batch_size": ppo.batch_size,
                       "learning_rate": ppo.learning_rate, "n_epochs": ppo.n_epochs,
                       "ent_coef": ppo.ent_coef, "gamma": ppo.gamma,
                       "gae_lambda": ppo.gae_lambda, "clip_range": ppo.clip_range,
                       "policy_kwargs": {"net_arch": list(ppo.hidden),
                                         "log_std_init": ppo.log_std_init}},
               "demo_batch_size": min(learner.adversarial.batch_size, len(demos)),
               "n_disc_updates_per_round": learner.adversarial.updates_per_round,
               "reward_net": {"hidden": list(learner.adversarial.hidden)},
               "eval_seeds": list(test_seeds), "curve_points": 10,
               "allow_variable_horizon": bool(getattr(task, "terminates", False))}
    environment = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    try:
        return peers.run(python, "irl", request=payload, env=environment)
    finally:
        Path(name).unlink(missing_ok=True)
