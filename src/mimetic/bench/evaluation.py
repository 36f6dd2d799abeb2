"""``mimetic bench eval``: evaluation episodes per second, one at a time against batched.

The same policy is evaluated on the same seeds twice through
:func:`mimetic.evaluation.episodes.evaluate_policy`: with ``batch_size=1`` (one episode at a
time, a batch of one through the policy: what every experiment did before) and with all the
episodes in one lockstep batch (one policy call per step for the episodes still running).
Both give the same episodes (checked: returns equal or, on contact-rich Push-T, compared),
so the ratio is the batching alone. One torch and BLAS thread, wall and CPU seconds, the
machine's load average beside the figures (this machine is shared).

Cases (``--cases``):

* ``diffusion-point-mass``: Diffusion Policy (the study's (32, 64, 128) U-Net, DDIM 10
  steps) on the two-way point mass;
* ``diffusion-push-t``: the same network on Push-T from keypoints (extra ``pusht``);
* ``bc-lane-keeping``: BC (an MLP of (64, 64)) on lane keeping;
* ``hydra-lift``: HYDRA on robosuite Lift from state (extra ``robosuite``).

Each policy is trained for a few hundred steps on a handful of expert demonstrations: enough
for realistic episode lengths, not for good behaviour (its speed does not depend on it).
``summary.json`` holds ``{"cases": {case: {"sequential": eps_per_s, "batched": eps_per_s,
...}}}``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.core.executor import limit_threads
from mimetic.core.extras import require
from mimetic.core.seeding import env_seeds, stream
from mimetic.reporting.runs import RunDirectory
from mimetic.reporting.tables import markdown_table

Case = Literal["diffusion-point-mass", "diffusion-push-t", "bc-lane-keeping", "hydra-lift"]
CASES: tuple[Case, ...] = ("diffusion-point-mass", "diffusion-push-t", "bc-lane-keeping",
                           "hydra-lift")
EXTRAS = {"diffusion-push-t": ("pusht",), "hydra-lift": ("robosuite",)}


@dataclass(frozen=True)
class EvalBenchConfig:
    """Settings of the evaluation benchmark."""

    cases: tuple[Case, ...] = CASES
    """The policies and tasks timed (module docstring)."""
    episodes: int = 50
    """Evaluation episodes per case (the same seeds both ways)."""
    demonstrations: int = 10
    """Expert demonstrations each policy is trained on."""
    training_steps: int = 500
    """Gradient steps of each policy."""
    quick: bool = False
    """A smoke run: 4 episodes, 2 demonstrations, 10 training steps, horizons cut to 60."""
    seed: int = 0
    """Root seed of demonstrations, training and the evaluation episodes."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        for case in self.cases:
            if case not in CASES:
                raise ValueError(f"cases: expected each of {list(CASES)}, got {case!r}")
        for name in ("episodes", "demonstrations", "training_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")

    def effective(self) -> EvalBenchConfig:
        if not self.quick:
            return self
        return replace(self, episodes=min(self.episodes, 4),
                       demonstrations=min(self.demonstrations, 2),
                       training_steps=min(self.training_steps, 10))


@dataclass(frozen=True)
class Setup:
    """A trained policy and where it acts."""

    make_env: Callable[[], Any]
    policy: Any
    horizon: int
    title: str


def _point_mass(config: EvalBenchConfig, horizon: int) -> Setup:
    from mimetic.collection.rollouts import rollout
    from mimetic.envs.point_mass import PointMassEnv, TwoWayExpert

    env = PointMassEnv(max_episode_steps=horizon)
    seeds = env_seeds(stream(config.seed, 0), config.demonstrations)
    demos = [rollout(env, TwoWayExpert(noise=0.05, seed=s), horizon, s).trajectory
             for s in seeds]
    return Setup(partial(PointMassEnv, max_episode_steps=horizon), _diffusion(config, demos),
                 horizon, "Diffusion Policy (U-Net, DDIM-10), point mass")


def _diffusion(config: EvalBenchConfig, demos: list[Any]) -> Any:
    """The study's Diffusion Policy (U-Net (32, 64, 128)) trained on ``demos``, DDIM-10."""
    from mimetic.algorithms.diffusion import DiffusionLearnerConfig, train_diffusion
    from mimetic.policies.diffusion import DiffusionConfig
    from mimetic.training.config import TrainerConfig

    policy = train_diffusion(demos, DiffusionLearnerConfig(
        DiffusionConfig(down_dims=(32, 64, 128), step_embedding=64),
        TrainerConfig(steps=config.training_steps, batch_size=64, checkpoint_every=0)),
        seed=stream(config.seed, 1), progress=False)
    return policy.set_sampler("ddim", 10)


def _push_t(config: EvalBenchConfig, horizon: int) -> Setup:
    from mimetic.collection.rollouts import rollout
    from mimetic.envs.push_t import PushTConfig, PushTEnv, PushTExpert

    world = PushTConfig()
    make = partial(PushTEnv, world, "environment_state_agent_pos", horizon)
    env = make()
    seeds = env_seeds(stream(config.seed, 0), config.demonstrations)
    demos = [rollout(env, PushTExpert(world, noise=2.0, seed=s), horizon, s).trajectory
             for s in seeds]
    return Setup(make, _diffusion(config, demos), horizon,
                 "Diffusion Policy (U-Net, DDIM-10), Push-T")


def _lane(config: EvalBenchConfig, horizon: int) -> Setup:
    from mimetic.algorithms.bc import LearnerConfig, train_bc
    from mimetic.collection.rollouts import rollout
    from mimetic.envs.lane_keeping import LaneKeepingEnv, LaneKeepingExpert
    from mimetic.policies.bc import BCConfig
    from mimetic.training.config import TrainerConfig

    env = LaneKeepingEnv(max_episode_steps=horizon)
    expert = LaneKeepingExpert()
    seeds = env_seeds(stream(config.seed, 0), config.demonstrations)
    demos = [rollout(env, lambda o: expert.label(o, env), horizon, s).trajectory
             for s in seeds]
    policy = train_bc(demos, LearnerConfig(
        BCConfig(head="deterministic", hidden=(64, 64), features=64),
        TrainerConfig(steps=config.training_steps, batch_size=64, checkpoint_every=0)),
        seed=stream(config.seed, 1), progress=False)
    return Setup(partial(LaneKeepingEnv, max_episode_steps=horizon), policy, horizon,
                 "BC (MLP 64-64), lane keeping")


def _lift(config: EvalBenchConfig, horizon: int) -> Setup:
    from mimetic.algorithms.hydra import HydraLearnerConfig, relabel, train_hydra
    from mimetic.envs.robosuite import RobosuiteEnv
    from mimetic.envs.robosuite_experts import scripted_demonstration
    from mimetic.training.config import TrainerConfig

    make = partial(RobosuiteEnv, "Lift", "state", max_episode_steps=horizon)
    env = make()
    seeds = env_seeds(stream(config.seed, 0), config.demonstrations)
    demos = [relabel(scripted_demonstration(env, s)[0]) for s in seeds]
    env.close()
    policy = train_hydra(demos, HydraLearnerConfig(trainer=TrainerConfig(
        steps=config.training_steps, batch_size=64, checkpoint_every=0)),
        seed=stream(config.seed, 1), progress=False)
    return Setup(make, policy, horizon, "HYDRA, robosuite Lift from state")


BUILDERS: dict[str, tuple[Callable[[EvalBenchConfig, int], Setup], int]] = {
    "diffusion-point-mass": (_point_mass, 100), "diffusion-push-t": (_push_t, 300),
    "bc-lane-keeping": (_lane, 400), "hydra-lift": (_lift, 150)}
"""Case -> (builder, horizon)."""


def time_case(setup: Setup, seeds: list[int]) -> dict[str, Any]:
    """Sequential and batched evaluation of one setup: episodes per second (wall and CPU),
    and whether the two gave the same episodes. The environments are built before the clock
    starts (``len(seeds)`` of them for the batch, one for the sequential run; their
    construction is timed apart), so the figures compare the episodes alone."""
    from mimetic.evaluation.episodes import evaluate_policy

    out: dict[str, Any] = {}
    began = time.perf_counter()
    envs = [setup.make_env() for _ in seeds]
    out["env_construction_seconds"] = time.perf_counter() - began
    results = {}
    for name, batch in (("sequential", 1), ("batched", len(seeds))):
        wall, cpu = time.perf_counter(), time.process_time()
        results[name] = evaluate_policy(None, setup.policy, seeds, envs=envs[:batch],
                                        horizon=setup.horizon)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        out[name] = len(seeds) / wall
        out[f"{name}_cpu"] = len(seeds) / cpu
        out[f"{name}_seconds"] = wall
        out[f"{name}_policy_calls"] = results[name].policy_calls
    for env in envs:
        env.close()
    one, many = results["sequential"], results["batched"]
    out["speedup"] = out["batched"] / out["sequential"]
    out["same_returns"] = bool(np.allclose(one.returns, many.returns, atol=1e-6))
    out["return_difference"] = float(np.abs(one.returns - many.returns).max())
    out["mean_length"] = float(one.lengths.mean())
    return out


def run(config: EvalBenchConfig) -> Path:
    """Time every case; returns the run directory."""
    config = config.effective()
    require(*(e for case in config.cases for e in EXTRAS.get(case, ())),
            what="bench eval --cases " + " ".join(config.cases))
    require("torch", what="bench eval")
    run_dir = RunDirectory.create("bench-eval", config.out_root)
    run_dir.write_config(config)
    load_before = os.getloadavg()
    seeds = env_seeds(stream(config.seed, 2), config.episodes)
    cases: dict[str, dict[str, Any]] = {}
    with limit_threads(1):
        for case in config.cases:
            build, horizon = BUILDERS[case]
            setup = build(config, 60 if config.quick else horizon)
            cases[case] = {"title": setup.title, "horizon": setup.horizon,
                           **time_case(setup, seeds)}
            print(f"{case}: {cases[case]['sequential']:.2f} -> {cases[case]['batched']:.2f} "
                  f"episodes/s ({cases[case]['speedup']:.1f}x)", flush=True)
    load_after = os.getloadavg()
    summary = {"experiment": "bench-eval", "episodes": config.episodes, "cases": cases,
               "load_average_before": list(load_before), "load_average_after": list(load_after),
               "torch_threads": 1}
    run_dir.write_summary(summary)
    rows = [[case, found["title"], found["horizon"], f"{found['mean_length']:.0f}",
             f"{found['sequential']:.2f}", f"{found['batched']:.2f}",
             f"{found['speedup']:.1f}x",
             "yes" if found["same_returns"] else f"no (max {found['return_difference']:.3g})"]
            for case, found in cases.items()]
    lines = ["# bench eval", "",
             f"{config.episodes} evaluation episodes per case, one at a time (batch of one) "
             "and in one lockstep batch, the same seeds; one torch thread; wall-clock "
             f"episodes per second. Load average {load_before[0]:.2f} before, "
             f"{load_after[0]:.2f} after (2 cores: above ~1 other work slows the figures).",
             "", *markdown_table(["case", "policy and task", "horizon", "mean length",
                                  "one at a time (eps/s)", "batched (eps/s)", "speed-up",
                                  "same returns"], rows)]
    run_dir.write_markdown("\n".join(lines) + "\n")
    run_dir.close()
    print("\n".join(lines))
    return run_dir.path
