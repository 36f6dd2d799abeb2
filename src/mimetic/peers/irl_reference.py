"""Peer reference for mimetic's GAIL and AIRL: HumanCompatibleAI/imitation 1.0.1.

imitation 1.0.1 needs gymnasium 0.29 and stable-baselines3 2.2, which clash with mimetic's
gymnasium 1.4; install it in its own virtual environment. These commands worked (CPython
3.11; ``torch==2.13.0`` resolves to the CPU wheel kept on this machine's disk, any other
version pulls a multi-GB CUDA build; ``numpy<2`` as a precaution, since mujoco 2.3.7 and
gymnasium 0.29.1 predate numpy 2 (untried with it); mujoco 2.3.7 is the release that
gymnasium 0.29.1's ``*-v4`` MuJoCo envs target)::

    python3 -m venv /work/peers/imitation
    /work/peers/imitation/bin/pip install torch==2.13.0
    /work/peers/imitation/bin/pip install imitation==1.0.1 "gymnasium[mujoco]==0.29.1" \\
        stable-baselines3==2.2.1 torch==2.13.0 mujoco==2.3.7 "numpy<2"
    /work/peers/imitation/bin/python "$(python -m mimetic.peers irl)" < payload.json

(imitation's own pins accept this set as it is; ``pip check`` is clean. The resolver also
brings in numpy 1.26.4, scipy 1.17.1, sacred 0.8.7, datasets 5.0.1, seals 0.2.1.)

Reads one JSON object on stdin::

    {"algorithm": "gail" | "airl",
     "env": {"kind": "gymnasium", "id": "Reacher-v4", "kwargs": {}}
            or {"kind": "file", "path": "/abs/module.py", "class": "CostMapEnv", "kwargs": {}},
     "max_episode_steps": 50,          # TimeLimit; null: the registry's (gymnasium kind only)
     "demonstrations": "/abs/demos.npz",  # obs (N, d), acts (N, k), next_obs (N, d), dones (N,)
     "total_timesteps": 100000,        # upper bound; rounds of n_envs * n_steps env steps
     "n_envs": 8, "seed": 0,
     "ppo": {"n_steps": 256, "batch_size": 256, "learning_rate": 3e-4, "n_epochs": 5,
             "ent_coef": 0.0, "gamma": 0.99},   # any stable_baselines3.PPO keyword
     "demo_batch_size": 1024,          # at most N
     "gen_replay_buffer_capacity": null, "n_disc_updates_per_round": 4,
     "reward_net": {"hidden": [32, 32]},  # GAIL: BasicRewardNet hid_sizes;
                                           # AIRL: BasicShapedRewardNet reward and potential
     "eval_seeds": [1000, 1001],
     "curve_points": 5,                # train in this many chunks, evaluating after each
     "curve_eval_seeds": null,         # optional; null: the first 5 of eval_seeds
     "allow_variable_horizon": false,  # optional; imitation refuses early termination unless
     "torch_threads": 1}               # optional

Trains imitation's GAIL (``BasicRewardNet``) or AIRL (``BasicShapedRewardNet``, discount =
PPO's gamma), both with ``RunningNorm`` input normalisation and a PPO ``MlpPolicy``
generator, as in imitation's documentation. The training envs are a ``DummyVecEnv`` of
``TimeLimit`` -> ``Monitor`` -> ``RolloutInfoWrapper``, built the way
``imitation.util.util.make_vec_env`` builds them (which only takes registered ids).
Evaluation is deterministic, on a fresh env per seed (``reset(seed=s)``), summing the true
environment reward until terminated or truncated.

Prints one JSON object as the last line of stdout: ``algorithm``, ``env``, ``returns`` (one
per eval seed), ``env_steps`` (learner env steps taken), ``wall_seconds`` and
``cpu_seconds`` (training only, evaluations excluded), ``steps_per_second``, ``curve``
(``[[env_steps, mean_return], ...]``) and ``versions``. Imports nothing from mimetic.

Cost here (2 shared cores, one thread, Reacher-v4, 8 envs x 256 steps, 5 PPO epochs, 4
discriminator updates a round): about 4,000-5,000 env steps/s of training, so 100k steps of
GAIL take ~20 s wall (AIRL ~25 s) and 1M steps ~4-5 min. Reacher needs the long run:
at 100k both stay near the zero-action return (-11); at 1M GAIL reaches about -6.4 and AIRL
-7.3 against the IK+PD expert's -4.1. ``total_timesteps`` is rounded down to whole rounds
(``env_steps`` says what ran), and a chunk's curve point costs a few extra evaluation episodes.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from importlib import metadata
from typing import Any

REQUIRED = ("algorithm", "env", "demonstrations", "total_timesteps", "n_envs", "seed", "ppo",
            "demo_batch_size", "n_disc_updates_per_round", "reward_net", "eval_seeds")
OPTIONAL = {"max_episode_steps": None, "gen_replay_buffer_capacity": None, "curve_points": 0,
            "curve_eval_seeds": None, "allow_variable_horizon": False, "torch_threads": 1}
DEMO_KEYS = ("obs", "acts", "next_obs", "dones")
CURVE_EVAL_SEEDS = 5


class PayloadError(ValueError):
    """A payload key is missing or malformed; the message names the key and the fix."""


def check_payload(request: Any) -> dict[str, Any]:
    """The payload with optional keys filled in; raises PayloadError naming a bad key."""
    if not isinstance(request, dict):
        raise PayloadError(f"payload: expected a JSON object, got {type(request).__name__}")
    missing = [key for key in REQUIRED if key not in request]
    if missing:
        raise PayloadError(f"payload: missing key(s) {missing}; see this script's docstring")
    unknown = sorted(set(request) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        raise PayloadError(f"payload: unknown key(s) {unknown}; expected some of "
                           f"{sorted(REQUIRED + tuple(OPTIONAL))}")
    config = {**OPTIONAL, **request}
    if config["algorithm"] not in ("gail", "airl"):
        raise PayloadError(f"algorithm: expected 'gail' or 'airl', got {config['algorithm']!r}")
    env = config["env"]
    if not isinstance(env, dict) or env.get("kind") not in ("gymnasium", "file"):
        raise PayloadError(f"env: expected {{'kind': 'gymnasium', 'id': ...}} or "
                           f"{{'kind': 'file', 'path': ..., 'class': ...}}, got {env!r}")
    needed = ("id",) if env["kind"] == "gymnasium" else ("path", "class")
    for key in needed:
        if not isinstance(env.get(key), str):
            raise PayloadError(f"env.{key}: expected a string for kind {env['kind']!r}, "
                               f"got {env.get(key)!r}")
    if not isinstance(env.get("kwargs", {}), dict):
        raise PayloadError(f"env.kwargs: expected an object, got {env['kwargs']!r}")
    if env["kind"] == "file" and config["max_episode_steps"] is None:
        raise PayloadError("max_episode_steps: required (a positive integer) for env kind "
                           "'file', which has no registry default")
    positive = ["total_timesteps", "n_envs", "demo_batch_size", "n_disc_updates_per_round",
                "torch_threads"]
    positive += [key for key in ("max_episode_steps", "gen_replay_buffer_capacity")
                 if config[key] is not None]
    for key in positive:
        if not isinstance(config[key], int) or isinstance(config[key], bool) or config[key] < 1:
            raise PayloadError(f"{key}: expected a positive integer, got {config[key]!r}")
    if not isinstance(config["curve_points"], int) or config["curve_points"] < 0:
        raise PayloadError(f"curve_points: expected an integer >= 0, got "
                           f"{config['curve_points']!r}")
    if not isinstance(config["seed"], int) or config["seed"] < 0:
        raise PayloadError(f"seed: expected an integer >= 0, got {config['seed']!r}")
    for key in ("eval_seeds", "curve_eval_seeds"):
        seeds = config[key]
        if key == "curve_eval_seeds" and seeds is None:
            continue
        if (not isinstance(seeds, list) or not seeds
                or not all(isinstance(s, int) and s >= 0 for s in seeds)):
            raise PayloadError(f"{key}: expected a non-empty list of integers >= 0, got "
                               f"{seeds!r}")
    if config["curve_eval_seeds"] is None:
        config["curve_eval_seeds"] = config["eval_seeds"][:CURVE_EVAL_SEEDS]
    if not isinstance(config["ppo"], dict):
        raise PayloadError(f"ppo: expected an object of PPO keywords, got {config['ppo']!r}")
    for key in ("policy", "env", "seed", "device", "verbose"):
        if key in config["ppo"]:
            raise PayloadError(f"ppo.{key}: set by this script; remove it from the payload")
    hidden = config["reward_net"].get("hidden") if isinstance(config["reward_net"], dict) else None
    if (not isinstance(hidden, list) or set(config["reward_net"]) != {"hidden"}
            or not all(isinstance(h, int) and h > 0 for h in hidden)):
        raise PayloadError(f"reward_net: expected {{'hidden': [positive ints]}}, got "
                           f"{config['reward_net']!r}")
    return config


def load_demonstrations(path: str, observation_shape: tuple[int, ...],
                        action_shape: tuple[int, ...]) -> Any:
    """Flat expert transitions from an npz, checked against the env's spaces.

    Args:
        path: npz with ``obs`` (N, d), ``acts`` (N, k), ``next_obs`` (N, d) float32 and
            ``dones`` (N,) bool.
        observation_shape, action_shape: the env's ``(d,)`` and ``(k,)``.

    Returns:
        ``imitation.data.types.Transitions`` with empty infos.
    """
    import numpy as np
    from imitation.data import types

    if not os.path.isfile(path):
        raise PayloadError(f"demonstrations: no such file {path!r}; give an absolute path "
                           "to an npz")
    with np.load(path, allow_pickle=False) as data:
        missing = [key for key in DEMO_KEYS if key not in data]
        if missing:
            raise PayloadError(f"demonstrations {path}: missing array(s) {missing}; expected "
                               f"{list(DEMO_KEYS)}, got {sorted(data.keys())}")
        arrays = {key: data[key] for key in DEMO_KEYS}
    n = len(arrays["obs"])
    expected = {"obs": (n, *observation_shape), "acts": (n, *action_shape),
                "next_obs": (n, *observation_shape), "dones": (n,)}
    for key, shape in expected.items():
        if arrays[key].shape != shape:
            raise PayloadError(f"demonstrations {path}: {key} expected shape {shape} (N={n} "
                               f"from obs, the env's spaces), got {arrays[key].shape}")
    for key in ("obs", "acts", "next_obs"):
        if not np.issubdtype(arrays[key].dtype, np.floating):
            raise PayloadError(f"demonstrations {path}: {key} expected float32, got "
                               f"{arrays[key].dtype}")
        if not np.all(np.isfinite(arrays[key])):
            raise PayloadError(f"demonstrations {path}: {key} holds NaN or inf")
        arrays[key] = arrays[key].astype(np.float32)
    if arrays["dones"].dtype != np.bool_:
        raise PayloadError(f"demonstrations {path}: dones expected bool, got "
                           f"{arrays['dones'].dtype}; save it with .astype(bool)")
    return types.Transitions(obs=arrays["obs"], acts=arrays["acts"],
                             next_obs=arrays["next_obs"], dones=arrays["dones"],
                             infos=np.array([{}] * n))


def env_factory(spec: dict[str, Any], max_episode_steps: int | None) -> Callable[[], Any]:
    """A no-argument function making one TimeLimit-wrapped env of the payload's ``env``."""
    import gymnasium as gym
    from gymnasium.wrappers import TimeLimit

    kwargs = spec.get("kwargs", {})
    if spec["kind"] == "gymnasium":
        return lambda: gym.make(spec["id"], max_episode_steps=max_episode_steps, **kwargs)
    path = spec["path"]
    if not os.path.isfile(path):
        raise PayloadError(f"env.path: no such file {path!r}; give an absolute path to a "
                           "Python module")
    module_spec = importlib.util.spec_from_file_location("irl_reference_env", path)
    assert module_spec is not None and module_spec.loader is not None
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[module_spec.name] = module  # dataclasses look their module up there
    module_spec.loader.exec_module(module)
    cls = getattr(module, spec["class"], None)
    if not (isinstance(cls, type) and issubclass(cls, gym.Env)):
        raise PayloadError(f"env.class: {spec['class']!r} in {path} is not a gymnasium.Env "
                           f"subclass (got {cls!r})")
    steps = int(max_episode_steps or 0)  # check_payload requires it for this kind
    return lambda: TimeLimit(cls(**kwargs), max_episode_steps=steps)


def make_venv(make_env: Callable[[], Any], n_envs: int, env_seeds: list[int]) -> Any:
    """DummyVecEnv of Monitor + RolloutInfoWrapper envs, each reset once with its seed."""
    from imitation.data.wrappers import RolloutInfoWrapper
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def build(seed: int) -> Any:
        env = make_env()
        env.reset(seed=int(seed))
        return RolloutInfoWrapper(Monitor(env))

    return DummyVecEnv([functools.partial(build, s) for s in env_seeds[:n_envs]])


def evaluate(policy: Any, make_env: Callable[[], Any], seeds: list[int]) -> list[float]:
    """Deterministic true-reward return of ``policy`` from ``reset(seed=s)`` for each seed."""
    returns = []
    for seed in seeds:
        env = make_env()
        observation, _ = env.reset(seed=int(seed))
        total, done = 0.0, False
        while not done:
            action, _ = policy.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        env.close()
        returns.append(total)
    return returns


def build_trainer(config: dict[str, Any], venv: Any, demonstrations: Any, ppo_seed: int,
                  log_dir: str) -> Any:
    """imitation's GAIL or AIRL over a PPO MlpPolicy generator."""
    from imitation.algorithms.adversarial.airl import AIRL
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.rewards.reward_nets import BasicRewardNet, BasicShapedRewardNet
    from imitation.util import logger as imitation_logger
    from imitation.util.networks import RunningNorm
    from stable_baselines3 import PPO
    from stable_baselines3.ppo import MlpPolicy

    try:
        learner = PPO(env=venv, policy=MlpPolicy, seed=ppo_seed, device="cpu", verbose=0,
                      **config["ppo"])
    except TypeError as error:
        raise PayloadError(f"ppo: {error}; use stable_baselines3.PPO keywords") from error
    hidden = tuple(config["reward_net"]["hidden"])
    if config["algorithm"] == "gail":
        reward_net = BasicRewardNet(venv.observation_space, venv.action_space,
                                    normalize_input_layer=RunningNorm, hid_sizes=hidden)
        trainer_cls = GAIL
    else:
        reward_net = BasicShapedRewardNet(venv.observation_space, venv.action_space,
                                          normalize_input_layer=RunningNorm,
                                          reward_hid_sizes=hidden, potential_hid_sizes=hidden,
                                          discount_factor=learner.gamma)
        trainer_cls = AIRL
    # No stdout/csv output: the result must be stdout's last line.
    quiet = imitation_logger.configure(folder=log_dir, format_strs=[])
    return trainer_cls(demonstrations=demonstrations,
                       demo_batch_size=config["demo_batch_size"], venv=venv, gen_algo=learner,
                       reward_net=reward_net,
                       n_disc_updates_per_round=config["n_disc_updates_per_round"],
                       gen_replay_buffer_capacity=config["gen_replay_buffer_capacity"],
                       allow_variable_horizon=config["allow_variable_horizon"],
                       custom_logger=quiet, log_dir=log_dir)


def chunk_rounds(n_rounds: int, curve_points: int) -> list[int]:
    """Rounds per training chunk: ``curve_points`` near-equal non-empty chunks (1 if 0)."""
    chunks = max(1, min(curve_points, n_rounds))
    return [n_rounds // chunks + (i < n_rounds % chunks) for i in range(chunks)]


def versions() -> dict[str, str | None]:
    names = {"imitation": "imitation", "stable_baselines3": "stable-baselines3",
             "gymnasium": "gymnasium", "torch": "torch", "mujoco": "mujoco", "numpy": "numpy"}
    found: dict[str, str | None] = {}
    for key, distribution in names.items():
        try:
            found[key] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            found[key] = None
    return found


def run(config: dict[str, Any]) -> dict[str, Any]:
    import numpy as np
    import torch

    torch.set_num_threads(config["torch_threads"])
    # Seeds are streams: venv seeds, PPO, torch (the expert-batch shuffling) each get one.
    env_stream, ppo_stream, torch_stream = np.random.SeedSequence(config["seed"]).spawn(3)
    torch.manual_seed(int(torch_stream.generate_state(1)[0]))
    make_env = env_factory(config["env"], config["max_episode_steps"])
    env_seeds = [int(s) for s in env_stream.generate_state(config["n_envs"])]
    venv = make_venv(make_env, config["n_envs"], env_seeds)
    demonstrations = load_demonstrations(config["demonstrations"],
                                         venv.observation_space.shape,
                                         venv.action_space.shape)
    if config["demo_batch_size"] > len(demonstrations):
        raise PayloadError(f"demo_batch_size: {config['demo_batch_size']} exceeds the "
                           f"{len(demonstrations)} demonstration transitions; lower it or "
                           "record more demonstrations")
    with tempfile.TemporaryDirectory(prefix="irl-reference-") as log_dir:
        trainer = build_trainer(config, venv, demonstrations,
                                int(ppo_stream.generate_state(1)[0]), log_dir)
        round_steps = trainer.gen_train_timesteps
        n_rounds = config["total_timesteps"] // round_steps
        if n_rounds < 1:
            raise PayloadError(f"total_timesteps: {config['total_timesteps']} is under one "
                               f"round of n_envs * ppo.n_steps = {round_steps} env steps; "
                               "raise it or shrink the round")
        wall = cpu = 0.0
        curve = []
        for rounds in chunk_rounds(n_rounds, config["curve_points"]):
            began_wall, began_cpu = time.perf_counter(), time.process_time()
            trainer.train(rounds * round_steps)
            wall += time.perf_counter() - began_wall
            cpu += time.process_time() - began_cpu
            if config["curve_points"]:
                mean = float(np.mean(evaluate(trainer.policy, make_env,
                                              config["curve_eval_seeds"])))
                curve.append([int(trainer.gen_algo.num_timesteps), mean])
        returns = evaluate(trainer.policy, make_env, config["eval_seeds"])
        env_steps = int(trainer.gen_algo.num_timesteps)
    venv.close()
    return {"algorithm": config["algorithm"], "env": config["env"], "returns": returns,
            "env_steps": env_steps, "wall_seconds": wall, "cpu_seconds": cpu,
            "steps_per_second": env_steps / wall if wall > 0 else None, "curve": curve,
            "versions": versions()}


def main() -> None:
    config = check_payload(json.load(sys.stdin))
    # Before numpy and torch load, so their thread pools start at this size.
    for variable in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(variable, str(config["torch_threads"]))
    result = run(config)
    sys.stdout.flush()
    print(json.dumps(result))


if __name__ == "__main__":
    main()
