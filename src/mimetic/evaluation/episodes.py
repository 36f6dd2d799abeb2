"""Evaluating a policy: N episodes in lockstep, one batched policy call per step.

:func:`evaluate_policy` is where every experiment, benchmark and the expert check roll a
policy out for scoring. It steps ``batch_size`` environments together: each step stacks the
observations of the episodes still running, asks the policy once
(:meth:`~mimetic.policies.base.BatchPolicy.act_batch`), and steps each environment with its
row. An episode that terminates or is truncated leaves the batch (there is no autoreset);
the next batch of seeds starts when the whole batch has ended. Each episode ``k`` is reset
with ``seeds[k]`` and its policy samples from its own stream ``policy_seeds[k]`` (by default
the episode's seed), so an episode's result does not depend on the batch size or on the
worker it ran on (up to the rounding of batched matrix products).

Per episode it records the return, success (``info["success"]`` at any step), length,
termination, and optionally the trajectory, named per-step probes of the simulator (a task's
cost ``C(s)``), probes read once at the end (an absorbing cost), the expert's labels of the
states visited (DAgger's ``l(s, pi)``), and rendered frames for videos. With ``workers > 1``
the seeds are split over worker processes (the policy and ``make_env`` must pickle: a policy
object and a ``functools.partial`` of a module-level function do).

Anything that acts can be evaluated: a :class:`~mimetic.policies.base.BatchPolicy`; a
single-episode :class:`~mimetic.policies.base.Policy` (copied per episode,
:class:`Replicated`); a function of the observation (:class:`Stateless`); or a factory that
builds an actor per episode from its environment and seed, for privileged experts and
scripted demonstrators (:class:`EachEpisode`).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from mimetic.core.executor import Executor, LocalExecutor
from mimetic.core.seeding import SeedLike, env_seed, seed_sequence
from mimetic.core.statistics import confidence_interval
from mimetic.core.types import Trajectory, stack_observations

Probe = Callable[[Any], float]
"""``probe(env) -> float``, read from the simulator after a step (or at an episode's end)."""


# ---------------------------------------------------------------------------- adapters
def _row(observations: Any, index: int) -> Any:
    if isinstance(observations, Mapping):
        return {key: value[index] for key, value in observations.items()}
    return observations[index]


def _int_seed(seed: Any) -> int:
    return int(seed) if isinstance(seed, (int, np.integer)) else env_seed(seed_sequence(seed))


class Stateless:
    """A function ``act(observation) -> action`` as a batch policy (one call per row)."""

    def __init__(self, act: Callable[[Any], Any]) -> None:
        self.act = act

    def reset(self, n: int = 1, generators: Sequence[Any] | None = None) -> None:
        del n, generators

    def act_batch(self, observations: Any, episodes: Sequence[int] | None = None
                  ) -> np.ndarray:
        count = len(episodes) if episodes is not None else len(
            next(iter(observations.values())) if isinstance(observations, Mapping)
            else observations)
        return np.stack([np.asarray(self.act(_row(observations, j))) for j in range(count)])


class Replicated:
    """A single-episode policy (``act``, ``reset(seed=)``) as a batch policy: one deep copy
    per episode, each reset with its episode's seed."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self._copies: list[Any] = []

    def reset(self, n: int = 1, generators: Sequence[Any] | None = None) -> None:
        self._copies = [copy.deepcopy(self.policy) for _ in range(n)]
        for index, replica in enumerate(self._copies):
            reset = getattr(replica, "reset", None)
            if callable(reset):
                if generators is None:
                    reset()
                else:
                    reset(seed=_int_seed(generators[index]))

    def act_batch(self, observations: Any, episodes: Sequence[int] | None = None
                  ) -> np.ndarray:
        rows = range(len(self._copies)) if episodes is None else episodes
        return np.stack([np.asarray(self._copies[e].act(_row(observations, j)))
                         for j, e in enumerate(rows)])


class EachEpisode:
    """Actors built per episode: ``factory(env, seed) -> act(observation)``, where ``env``
    is the episode's environment (a privileged expert reads the simulator) and ``seed`` its
    stream (a scripted demonstrator's noise). Pass a module-level function (or a
    ``functools.partial`` of one) to evaluate on workers."""

    def __init__(self, factory: Callable[[Any, int], Callable[[Any], Any]]) -> None:
        self.factory = factory
        self._envs: list[Any] = []
        self._actors: list[Callable[[Any], Any]] = []

    def bind_envs(self, envs: Sequence[Any]) -> None:
        """The environments of the coming episodes (called before :meth:`reset`)."""
        self._envs = list(envs)

    def reset(self, n: int = 1, generators: Sequence[Any] | None = None) -> None:
        if len(self._envs) < n:
            raise ValueError(f"EachEpisode: {n} episodes but {len(self._envs)} environments; "
                             "evaluate_policy binds them (bind_envs) before reset")
        seeds = [0] * n if generators is None else [_int_seed(g) for g in generators]
        self._actors = [self.factory(self._envs[i], seeds[i]) for i in range(n)]

    def act_batch(self, observations: Any, episodes: Sequence[int] | None = None
                  ) -> np.ndarray:
        rows = range(len(self._actors)) if episodes is None else episodes
        return np.stack([np.asarray(self._actors[e](_row(observations, j)))
                         for j, e in enumerate(rows)])


def expert_actor(expert: Any, env: Any, seed: int) -> Callable[[Any], Any]:
    """``expert.label(observation, env)`` as one episode's actor (for :class:`EachEpisode`:
    ``EachEpisode(partial(expert_actor, expert))``)."""
    del seed
    return _ExpertActor(expert, env)


class _ExpertActor:
    def __init__(self, expert: Any, env: Any) -> None:
        self.expert, self.env = expert, env

    def __call__(self, observation: Any) -> Any:
        return self.expert.label(observation, self.env)


class Sampled:
    """A policy whose ``act_batch`` takes ``deterministic`` (BC's Gaussian and GMM heads,
    HYDRA), evaluated by sampling its distribution instead of taking its mode."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def reset(self, n: int = 1, generators: Sequence[Any] | None = None) -> None:
        self.policy.reset(n, generators)

    def act_batch(self, observations: Any, episodes: Sequence[int] | None = None
                  ) -> np.ndarray:
        return np.asarray(self.policy.act_batch(observations, episodes, deterministic=False))


def as_batch_policy(policy: Any) -> Any:
    """``policy`` itself if it has ``act_batch``, else :class:`Replicated` for an object with
    ``act``, :class:`Stateless` for a function."""
    if callable(getattr(policy, "act_batch", None)):
        return policy
    if callable(getattr(policy, "act", None)):
        return Replicated(policy)
    if callable(policy):
        return Stateless(policy)
    raise TypeError(f"policy: expected an object with act_batch or act, or a function of the "
                    f"observation, got {type(policy).__name__}")


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class EpisodeResult:
    """One evaluated episode."""

    seed: int
    """The environment seed it was reset with."""
    episode_return: float
    success: bool
    """``info["success"]`` at some step."""
    length: int
    """Steps taken."""
    terminated: bool
    """Ended in a terminal state (not by truncation or the horizon)."""
    trajectory: Trajectory | None = None
    """What was executed (with ``keep_trajectories``)."""
    probes: Mapping[str, np.ndarray] = field(default_factory=dict)
    """Name -> ``(length,)`` values read after each step."""
    final: Mapping[str, float] = field(default_factory=dict)
    """Name -> value read when the episode ended."""
    expert_actions: np.ndarray | None = None
    """``(length, ...)`` the expert's labels of the states visited (with ``expert``)."""
    frames: tuple[np.ndarray, ...] | None = None
    """Rendered frames, ``length + 1`` of them (for the first ``render`` episodes)."""


@dataclass(frozen=True)
class Evaluation:
    """Episodes in the order of the seeds, and what the evaluation cost."""

    episodes: tuple[EpisodeResult, ...]
    seconds: float = 0.0
    """Wall time (the longest worker's, with workers)."""
    policy_calls: int = 0
    """Batched policy calls made."""

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def returns(self) -> np.ndarray:
        return np.array([e.episode_return for e in self.episodes])

    @property
    def success(self) -> np.ndarray:
        return np.array([e.success for e in self.episodes], dtype=bool)

    @property
    def lengths(self) -> np.ndarray:
        return np.array([e.length for e in self.episodes], dtype=np.int64)

    def probe(self, name: str) -> list[np.ndarray]:
        """Per episode, the ``(length,)`` values of probe ``name``."""
        return [np.asarray(e.probes[name]) for e in self.episodes]

    def summary(self) -> dict[str, float]:
        """Mean return with a 95% Student-t interval over episodes, success rate, count."""
        mean, half = confidence_interval(self.returns)
        return {"return_mean": mean, "return_ci95": half,
                "success_rate": float(np.mean(self.success)), "episodes": float(len(self))}


# ------------------------------------------------------------------------- evaluation
@dataclass
class _Running:
    """One episode's buffers while it runs."""

    seed: int
    env: Any
    observation: Any
    observations: list[Any]
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    probes: dict[str, list[float]] = field(default_factory=dict)
    labels: list[np.ndarray] = field(default_factory=list)
    frames: list[np.ndarray] | None = None
    success: bool = False
    terminated: bool = False


def _checked_seeds(seeds: Sequence[int]) -> list[int]:
    if isinstance(seeds, (int, np.integer)):
        raise TypeError("seeds: expected a sequence of episode seeds (e.g. env_seeds(stream, "
                        f"n)), got the single integer {seeds}")
    out = [int(s) for s in seeds]
    if not out:
        raise ValueError("seeds: expected at least one episode seed")
    return out


def evaluate_policy(make_env: Callable[[], Any] | None, policy: Any, seeds: Sequence[int], *,
                    horizon: int, envs: Sequence[Any] | None = None,
                    policy_seeds: Sequence[SeedLike] | None = None,
                    batch_size: int = 64, probes: Mapping[str, Probe] | None = None,
                    final_probes: Mapping[str, Probe] | None = None, expert: Any = None,
                    keep_trajectories: bool = False, render: int = 0, workers: int = 1,
                    executor: Executor | None = None, progress: bool = False,
                    desc: str = "episodes") -> Evaluation:
    """Roll ``policy`` out once per seed, ``batch_size`` episodes in lockstep (module
    docstring).

    Args:
        make_env: builds one environment (called once per concurrent episode slot).
        envs: instead of ``make_env``, environments the caller owns (not closed; at most
            ``len(envs)`` episodes run together; not with workers).
        policy: a batch policy, a single-episode policy, a function, or :class:`EachEpisode`.
        seeds: one environment seed per episode (:func:`mimetic.core.seeding.env_seeds`).
        horizon: at most this many steps per episode.
        policy_seeds: episode ``k``'s policy stream (default ``seeds[k]``).
        batch_size: episodes stepped together.
        probes: name -> ``probe(env)`` read after every step.
        final_probes: name -> ``probe(env)`` read when an episode ends.
        expert: an :class:`~mimetic.envs.experts.Expert` whose labels of the visited states
            are recorded (never executed).
        keep_trajectories: keep each episode's :class:`~mimetic.core.types.Trajectory`.
        render: keep ``env.render()`` frames of the first ``render`` episodes (``make_env``
            must render ``rgb_array``).
        workers: processes the seeds are split over (``executor`` overrides).
        progress: a progress bar over episodes (in this process).
    """
    seeds = _checked_seeds(seeds)
    if (make_env is None) == (envs is None):
        raise ValueError("evaluate_policy: pass make_env or envs (one of them)")
    streams = list(seeds) if policy_seeds is None else list(policy_seeds)
    if len(streams) != len(seeds):
        raise ValueError(f"policy_seeds: expected one per seed ({len(seeds)}), got "
                         f"{len(streams)}")
    if horizon < 1 or batch_size < 1:
        raise ValueError(f"horizon and batch_size: expected >= 1, got {horizon} and "
                         f"{batch_size}")
    options = dict(horizon=horizon, batch_size=batch_size, probes=dict(probes or {}),
                   final_probes=dict(final_probes or {}), expert=expert,
                   keep_trajectories=keep_trajectories)
    runner = executor or (LocalExecutor(workers) if workers > 1 else None)
    if envs is not None:
        if not envs:
            raise ValueError("envs: expected at least one environment")
        options["batch_size"] = min(batch_size, len(envs))
        return _evaluate(None, policy, seeds, streams, render, progress, desc,
                         owned=list(envs), **options)
    if runner is not None and runner.workers > 1 and len(seeds) > 1:
        parts = np.array_split(np.arange(len(seeds)), min(runner.workers, len(seeds)))
        jobs = [(make_env, policy, [seeds[i] for i in part], [streams[i] for i in part],
                 render - int(part[0]), options) for part in parts]
        results = runner.map(_evaluate_part, jobs, desc=desc, progress=progress)
        return Evaluation(tuple(e for r in results for e in r.episodes),
                          max(r.seconds for r in results),
                          sum(r.policy_calls for r in results))
    return _evaluate(make_env, policy, seeds, streams, render, progress, desc, **options)


def _evaluate_part(job: tuple[Any, ...]) -> Evaluation:
    make_env, policy, seeds, streams, render, options = job
    return _evaluate(make_env, policy, seeds, streams, max(render, 0), False, "", **options)


def _evaluate(make_env: Callable[[], Any] | None, policy: Any, seeds: list[int],
              streams: list[Any], render: int, progress: bool, desc: str, *, horizon: int,
              batch_size: int, probes: dict[str, Probe], final_probes: dict[str, Probe],
              expert: Any, keep_trajectories: bool, owned: list[Any] | None = None
              ) -> Evaluation:
    actor = as_batch_policy(policy)
    began = time.perf_counter()
    if owned is not None:
        envs = owned[:min(batch_size, len(seeds))]
    else:
        assert make_env is not None
        envs = [make_env() for _ in range(min(batch_size, len(seeds)))]
    results: list[EpisodeResult] = []
    calls = 0
    bar = tqdm(total=len(seeds), desc=desc, disable=not progress)
    try:
        for start in range(0, len(seeds), batch_size):
            chunk = seeds[start:start + batch_size]
            slots = envs[:len(chunk)]
            bind = getattr(actor, "bind_envs", None)
            if callable(bind):
                bind(slots)
            actor.reset(len(chunk), streams[start:start + len(chunk)])
            running = []
            for offset, (seed, env) in enumerate(zip(chunk, slots, strict=True)):
                observation, _ = env.reset(seed=seed)
                frames = None
                if start + offset < render:
                    frames = [env.render()]
                    if frames[0] is None:
                        raise ValueError("env: render() returned None; create it with "
                                         "render_mode='rgb_array' to record frames")
                episode = _Running(seed, env, observation, [observation],
                                   probes={name: [] for name in probes}, frames=frames)
                running.append(episode)
            done: dict[int, EpisodeResult] = {}
            active = list(range(len(chunk)))
            for _ in range(horizon):
                if not active:
                    break
                observations = stack_observations([running[i].observation for i in active])
                if expert is not None:
                    for i in active:
                        running[i].labels.append(np.asarray(
                            expert.label(running[i].observation, running[i].env)))
                actions = actor.act_batch(observations, active)
                calls += 1
                still = []
                for j, i in enumerate(active):
                    episode = running[i]
                    action = actions[j]
                    observation, reward, terminated, truncated, info = episode.env.step(action)
                    episode.observation = observation
                    episode.actions.append(np.asarray(action))
                    episode.rewards.append(float(reward))
                    for name, probe in probes.items():
                        episode.probes[name].append(float(probe(episode.env)))
                    if episode.frames is not None:
                        episode.frames.append(episode.env.render())
                    if keep_trajectories:
                        episode.observations.append(observation)
                    episode.success = episode.success or bool(info.get("success", False))
                    if terminated or truncated:
                        episode.terminated = bool(terminated)
                        done[i] = _finished(episode, final_probes, keep_trajectories,
                                            expert is not None)
                        bar.update()
                    else:
                        still.append(i)
                active = still
            for i in active:  # reached the horizon
                done[i] = _finished(running[i], final_probes, keep_trajectories,
                                    expert is not None)
                bar.update()
            results.extend(done[i] for i in range(len(chunk)))
    finally:
        bar.close()
        if owned is None:
            for env in envs:
                env.close()
    return Evaluation(tuple(results), time.perf_counter() - began, calls)


def _finished(episode: _Running, final_probes: dict[str, Probe], keep_trajectories: bool,
              labelled: bool) -> EpisodeResult:
    trajectory = None
    if keep_trajectories:
        trajectory = Trajectory(observations=stack_observations(episode.observations),
                                actions=np.asarray(episode.actions),
                                rewards=np.asarray(episode.rewards),
                                terminated=episode.terminated)
    return EpisodeResult(
        seed=episode.seed, episode_return=float(np.sum(episode.rewards)),
        success=episode.success, length=len(episode.actions), terminated=episode.terminated,
        trajectory=trajectory,
        probes={name: np.asarray(values) for name, values in episode.probes.items()},
        final={name: float(probe(episode.env)) for name, probe in final_probes.items()},
        expert_actions=np.asarray(episode.labels) if labelled else None,
        frames=tuple(episode.frames) if episode.frames is not None else None)


def replay_actions(policy: Any, trajectories: Sequence[Trajectory],
                   policy_seeds: Sequence[SeedLike] | None = None) -> list[np.ndarray]:
    """The actions ``policy`` chooses at the states of ``trajectories`` (e.g. the expert's,
    for behaviour cloning's error on the expert's distribution), every trajectory an episode
    of one lockstep batch: ``(len(trajectory), ...)`` per trajectory."""
    actor = as_batch_policy(policy)
    count = len(trajectories)
    if count == 0:
        return []
    actor.reset(count, None if policy_seeds is None else list(policy_seeds))
    lengths = [len(t) for t in trajectories]
    chosen: list[list[np.ndarray]] = [[] for _ in range(count)]
    for step in range(max(lengths)):
        active = [i for i in range(count) if lengths[i] > step]
        observations = stack_observations([trajectories[i].observation(step) for i in active])
        actions = actor.act_batch(observations, active)
        for j, i in enumerate(active):
            chosen[i].append(np.asarray(actions[j]))
    return [np.asarray(rows) for rows in chosen]
