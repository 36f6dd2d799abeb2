"""Inverse RL on continuous control: Guided Cost Learning, GAIL and AIRL around one RL step.

One loop serves the three methods (:func:`learn_reward`):

1. the policy (stable-baselines3 PPO, one torch thread) collects ``n_envs x n_steps``
   transitions on the true environment, whose reward it never sees (the wrapper records it
   for the learning curve and hands PPO zeros);
2. the reward model is updated on those samples against the demonstrations -- GCL's cost by
   the importance-sampled MaxEnt objective over a mixture of the last policies' trajectories
   and the demonstrations, with per-step (per-decision) or whole-trajectory weights
   (``GCLConfig.importance``; :mod:`mimetic.irl.gcl`); GAIL's and AIRL's discriminators by the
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

import copy
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch
from tqdm.auto import tqdm

from mimetic.core.configs import check_choices
from mimetic.core.seeding import SeedLike, numpy_generator, stream, torch_seed
from mimetic.core.types import Trajectory
from mimetic.irl.adversarial import (
    AdversarialConfig,
    AIRLRewardNetwork,
    DiscriminatorNetwork,
    airl_logits,
    discriminator_accuracy,
    discriminator_loss,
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
    per_step_effective_sample_size,
    per_step_gcl_loss,
    prefix_importance_weights,
    prefix_mixture_log_density,
    schedule_step_log_probs,
)
from mimetic.irl.ppo import (
    PPOConfig,
    Recorder,
    ReturnScale,
    isolated_randomness,
    make_vec_env,
    policy_log_prob,
)
from mimetic.irl.rewards import (
    AirlReward,
    FrozenReward,
    GailReward,
    GclReward,
    RewardFunction,
    RewardModel,
    TrueReward,
)
from mimetic.irl.transitions import Transitions, transitions_of
from mimetic.nn.encoders import MLP

Method = Literal["gail", "airl", "gcl"]

_INIT, _PPO, _DEMO_DENSITY = 0, 1, 2  # seed streams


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


@dataclass
class RoundLog:
    """Diagnostics of one round."""

    env_steps: int
    reward_loss: float
    accuracy: float = float("nan")
    effective_sample_size: float = float("nan")
    """GCL: Kish's effective sample size of the estimator's weights as a share of the
    background batch (per-step weights: the mean over steps)."""
    trajectory_effective_sample_size: float = float("nan")
    """GCL: the same of the whole-trajectory weights 1 / q(tau), whichever estimator runs."""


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
    """GCL's background pool: whole episodes from the last rounds, with raw actions and the
    round whose policy produced each step (an episode can straddle policy updates)."""

    def __init__(self, n_envs: int, retained: int) -> None:
        self.partial: list[list[tuple[np.ndarray, np.ndarray, int]]] = [
            [] for _ in range(n_envs)]
        self.rounds: deque[list[Episode]] = deque(maxlen=retained)
        self.snapshots: dict[int, dict[str, torch.Tensor]] = {}
        """Round -> its policy's weights, kept while a pooled (or partial) episode has a step
        it produced."""
        self.count = 0

    def add_round(self, obs: np.ndarray, raw_actions: np.ndarray, next_obs: np.ndarray,
                  dones: np.ndarray, snapshot: dict[str, torch.Tensor]) -> None:
        """Round ``count``'s steps (collected by ``snapshot``); episodes that end in it join
        the pool as this round's."""
        round_id, finished = self.count, []
        self.snapshots[round_id] = snapshot
        for t in range(obs.shape[0]):
            for i in range(obs.shape[1]):
                self.partial[i].append((obs[t, i], raw_actions[t, i], round_id))
                if dones[t, i]:
                    states = np.stack([o for o, _, _ in self.partial[i]] + [next_obs[t, i]])
                    actions = np.stack([a for _, a, _ in self.partial[i]])
                    producers = np.array([r for _, _, r in self.partial[i]])
                    finished.append(Episode(states, actions, producers))
                    self.partial[i] = []
        self.rounds.append(finished)
        self.count += 1
        used = {int(r) for round_ in self.rounds for e in round_ for r in e.producers}
        used |= {r for steps in self.partial for _, _, r in steps}
        self.snapshots = {r: w for r, w in self.snapshots.items() if r in used}

    def episodes(self) -> list[Episode]:
        return [episode for round_ in self.rounds for episode in round_]


@dataclass(frozen=True)
class Episode:
    """A background episode: states (T + 1), raw actions (T) and the round of each step."""

    states: np.ndarray
    actions: np.ndarray
    producers: np.ndarray

    def schedule(self) -> tuple[tuple[int, int], ...]:
        """``((round, first step), ...)``: the policies that produced it, in order."""
        changes = [0, *(np.flatnonzero(np.diff(self.producers)) + 1).tolist()]
        return tuple((int(self.producers[t]), int(t)) for t in changes)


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
        self.reward_scale = ReturnScale(config.ppo.n_envs, config.ppo.gamma)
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
            self.model = GailReward(DiscriminatorNetwork(obs_dim, act_dim, config.adversarial,
                                                          scale_mean, scale_std))
        elif config.method == "airl":
            self.model = AirlReward(AIRLRewardNetwork(obs_dim, act_dim, config.adversarial,
                                                       config.ppo.gamma, scale_mean,
                                                       scale_std),
                                     config.adversarial.entropy_in_reward)
        else:
            settings = config.gcl
            self.model = GclReward(CostNetwork(obs_dim, config.gcl, mean[:obs_dim],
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
            log_pi = policy_log_prob(model.policy, flat[0], flat[1])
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
                    expert_log_pi = policy_log_prob(model.policy, expert[0], expert[1])
                    policy_log_pi = policy_log_prob(model.policy, policy[0], policy[1])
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
        pooled = self.pool.episodes()
        if not pooled:
            return RoundLog(env_steps, float("nan"))
        everything = [(e.states, e.actions) for e in pooled] + self.demo_episodes
        component_steps, counts = self._component_step_log_probs(model, pooled, everything)
        count_tensor = torch.tensor(counts, dtype=torch.float64)
        log_q_all = mixture_log_density(component_steps.sum(-1), count_tensor).float()
        prefix_log_q_all = (prefix_mixture_log_density(component_steps, count_tensor).float()
                            if settings.importance == "per-step" else None)
        states, actions, mask = _padded(everything)
        network = self.model.network
        demo_rows = len(pooled) + np.arange(len(self.demo_episodes))
        losses, sizes, trajectory_sizes = [], [], []
        for _ in range(settings.updates_per_round):
            d = demo_rows[self.generator.integers(0, len(self.demo_episodes),
                                                  settings.demo_batch)]
            s = self.generator.integers(0, len(pooled), settings.sample_batch)
            background = torch.as_tensor(np.concatenate([s, d]))
            step_costs = network(states[background], actions[background]) * mask[background]
            demo_steps = step_costs[len(s):]
            costs = step_costs.sum(dim=1)
            log_q = log_q_all[background]
            if prefix_log_q_all is None:
                loss = gcl_loss(costs[len(s):], costs, log_q)
            else:
                prefix_log_q = prefix_log_q_all[background]
                loss = per_step_gcl_loss(demo_steps, step_costs, prefix_log_q)
                sizes.append(per_step_effective_sample_size(prefix_importance_weights(
                    step_costs.detach(), prefix_log_q)) / len(background))
            if settings.lcr > 0:
                loss = loss + settings.lcr * lcr_penalty(step_costs, mask[background]).mean()
            if settings.mono > 0:
                loss = loss + settings.mono * mono_penalty(demo_steps,
                                                           mask[background][len(s):]).mean()
            self.optimiser.zero_grad()
            loss.backward()
            self.optimiser.step()
            losses.append(float(loss.detach()))
            trajectory_sizes.append(effective_sample_size(
                importance_weights(costs.detach(), log_q)) / len(background))
        trajectory_size = float(np.mean(trajectory_sizes))
        return RoundLog(env_steps, float(np.mean(losses)),
                        effective_sample_size=float(np.mean(sizes)) if sizes
                        else trajectory_size,
                        trajectory_effective_sample_size=trajectory_size)

    def _component_step_log_probs(self, model: Any, pooled: list[Episode],
                                  episodes: list[tuple[np.ndarray, np.ndarray]]
                                  ) -> tuple[torch.Tensor, list[int]]:
        """``(K, M, T)`` per-step ``log q_j`` of every episode under every producing schedule
        of the pooled ones (:func:`~mimetic.irl.gcl.schedule_step_log_probs`; a straddling
        episode's own schedule gives its exact density) and under the demonstrations' fit,
        0 beyond an episode's end, with each component's count."""
        assert self.pool is not None
        lengths = torch.as_tensor([len(a) for _, a in episodes])
        starts = torch.cumsum(lengths, 0) - lengths
        obs = torch.as_tensor(np.concatenate([s[:-1] for s, _ in episodes]), dtype=torch.float32)
        actions = torch.as_tensor(np.concatenate([a for _, a in episodes]), dtype=torch.float32)
        schedules: dict[tuple[tuple[int, int], ...], int] = {}
        for episode in pooled:
            key = episode.schedule()
            schedules[key] = schedules.get(key, 0) + 1
        rounds = sorted({r for key in schedules for r, _ in key})
        row_of = {r: i for i, r in enumerate(rounds)}
        policy = copy.deepcopy(model.policy)
        with torch.no_grad():
            steps = []
            for r in rounds:
                policy.load_state_dict(self.pool.snapshots[r])
                steps.append(policy_log_prob(policy, obs, actions).double())
            rows = [schedule_step_log_probs(torch.stack(steps), starts, lengths,
                                            [[(row_of[r], t) for r, t in key]
                                             for key in schedules])]
            counts = list(schedules.values())
            if self.demo_density is not None:
                demo = self.demo_density.log_prob(obs, actions).double()
                rows.append(schedule_step_log_probs(demo[None], starts, lengths, [[(0, 0)]]))
                counts.append(len(self.demo_episodes))
        return torch.cat(rows), counts


def _padded(episodes: list[tuple[np.ndarray, np.ndarray]]
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(E, T, obs)`` states reached, ``(E, T, act)`` executed (clipped) actions and the
    ``(E, T)`` mask of real steps of ``E`` episodes, zero-padded to the longest ``T``: what
    GCL's per-step costs ``c(x_{t+1}, u_t)`` are computed on in one forward pass."""
    longest = max(len(a) for _, a in episodes)
    obs_dim, act_dim = episodes[0][0].shape[1], episodes[0][1].shape[1]
    states = np.zeros((len(episodes), longest, obs_dim), np.float32)
    actions = np.zeros((len(episodes), longest, act_dim), np.float32)
    mask = np.zeros((len(episodes), longest), bool)
    for i, (s, a) in enumerate(episodes):
        states[i, :len(a)] = s[1:]
        actions[i, :len(a)] = np.clip(a, -1, 1)
        mask[i, :len(a)] = True
    return torch.as_tensor(states), torch.as_tensor(actions), torch.as_tensor(mask)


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
        recorder = Recorder(venv)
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
