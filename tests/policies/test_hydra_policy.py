"""The HYDRA policy: its losses against hand-computed values, mode switching at test time,
waypoint chasing, and the checkpoint round trip."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from mimetic.algorithms.hydra import HydraLearnerConfig, train_hydra
from mimetic.control.waypoints import WaypointControllerConfig, pose_to_waypoint, waypoint_action
from mimetic.core.rotations import quaternion_multiply, rotvec_to_quaternion
from mimetic.core.types import Trajectory
from mimetic.data.windows import SequenceWindows
from mimetic.policies.bc import BCConfig
from mimetic.policies.checkpoint import load_policy, save_checkpoint
from mimetic.policies.hydra import HydraConfig, HydraPolicy
from mimetic.policies.hydra.modeling import absolute_waypoint, relative_waypoints
from mimetic.training.config import TrainerConfig
from mimetic.training.policy import build_policy

DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def episodes(count: int = 3, length: int = 20, seed: int = 0) -> list[Trajectory]:
    """Random labelled episodes: proprio = (position, quaternion, fingers), object state."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        position = rng.normal(scale=0.1, size=(length + 1, 3))
        turns = rotvec_to_quaternion(rng.normal(scale=0.2, size=(length + 1, 3)))
        quaternion = quaternion_multiply(turns, DOWN)
        proprio = np.concatenate([position, quaternion, rng.uniform(0, 0.04, (length + 1, 2))],
                                 axis=1)
        modes = (np.arange(length) >= length // 2).astype(np.int64)
        w = pose_to_waypoint(position[1:] + rng.normal(scale=0.05, size=(length, 3)),
                             quaternion[1:], np.where(modes == 1, 1.0, -1.0))
        out.append(Trajectory(
            observations={"proprio": proprio, "object": rng.normal(size=(length + 1, 4))},
            actions=rng.uniform(-1, 1, (length, 7)),
            labels={"waypoints": w, "modes": modes}))
    return out


def small(head: str = "gaussian", alpha: float = 0.3, history: int = 1,
          execution: str = "servo", **controller: float) -> HydraConfig:
    return HydraConfig(network=BCConfig(head=head, hidden=(16,), features=8), alpha=alpha,
                       history=history, rnn_hidden=12, rnn_layers=1,
                       execution=execution,  # type: ignore[arg-type]
                       controller=WaypointControllerConfig(**controller))  # type: ignore[arg-type]


ONE = HydraPolicy.window_for(small())
"""Windows of one observation (history = 1)."""


def gaussian_nll(head: torch.nn.Module, features: torch.Tensor, target: torch.Tensor
                 ) -> torch.Tensor:
    mean, raw = head.linear(features).chunk(2, dim=-1)  # type: ignore[operator]
    std = torch.nn.functional.softplus(raw) + 1e-3
    per = 0.5 * ((target - mean) / std) ** 2 + torch.log(std) + 0.5 * math.log(2 * math.pi)
    return per.sum(-1).mean()


def test_the_losses_match_hand_computed_values() -> None:
    data = SequenceWindows(episodes(), ONE)
    policy = build_policy("hydra", data, small(alpha=0.3), 1)[0]
    batch = data.batch(np.arange(len(data))).to_torch()
    loss, metrics = policy.loss(batch)
    observations = dict(batch.observations)
    features = policy._features(observations)
    actions = batch.actions[:, 0]
    standard = (actions - policy.action_standardizer.mean) / policy.action_standardizer.std
    nll_a = gaussian_nll(policy.action_head, features, standard)
    pose = observations["proprio"][:, -1, :7]
    relative = relative_waypoints(pose, batch.labels["waypoints"][:, 0])
    nll_w = gaussian_nll(policy.waypoint_head, features, relative)
    p = torch.sigmoid(policy.mode_head(features)[:, 0])
    m = batch.labels["modes"][:, 0].float()
    nll_m = -(m * torch.log(p) + (1 - m) * torch.log(1 - p)).mean()
    torch.testing.assert_close(metrics["nll_action"], nll_a.detach(), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(metrics["nll_waypoint"], nll_w.detach(), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(metrics["nll_mode"], nll_m.detach(), rtol=1e-5, atol=1e-5)
    expected = 0.7 * nll_a + 0.3 * nll_w + nll_m
    torch.testing.assert_close(loss, expected, rtol=1e-5, atol=1e-5)
    # alpha = 1 drops pi^A from L_a, alpha = 0 drops pi^W
    for alpha, value in ((1.0, nll_w + nll_m), (0.0, nll_a + nll_m)):
        other = HydraPolicy(small(alpha=alpha), policy.spec, policy.stats)
        other.load_state_dict(policy.state_dict())
        torch.testing.assert_close(other.loss(batch)[0], value, rtol=1e-5, atol=1e-5)


def test_relative_waypoints_are_translation_and_rotation_errors_in_scaled_units() -> None:
    pose = torch.tensor([[0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    w = torch.tensor([[0.2, 0.2, 0.25, 0.0, 0.0, 0.25, 1.0]], dtype=torch.float64)
    relative = relative_waypoints(pose, w)
    torch.testing.assert_close(relative, torch.tensor(
        [[1.0, 0.0, -0.5, 0.0, 0.0, 0.5, 1.0]], dtype=torch.float64))
    # and back, for a pose pointing down (absolute rotation vectors jump at pi there)
    down = np.concatenate([[0.0, 0.1, 0.9], DOWN])
    target = pose_to_waypoint(np.array([0.05, 0.1, 0.8]),
                              quaternion_multiply(rotvec_to_quaternion(np.array([0, 0, 0.4])),
                                                  DOWN), -1.0)
    back = absolute_waypoint(down, relative_waypoints(
        torch.as_tensor(down)[None], torch.as_tensor(target)[None])[0].numpy())
    np.testing.assert_allclose(back, target, atol=1e-9)


def test_the_mode_head_switches_between_dense_actions_and_waypoint_chasing() -> None:
    data = SequenceWindows(episodes(), ONE)
    policy = build_policy("hydra", data, small(timeout=3), 0)[0].eval()
    observation = {"proprio": np.concatenate([[0.0, 0.0, 0.9], DOWN, [0.02, 0.02]]),
                   "object": np.zeros(4)}
    queries: list[int] = []
    original = policy.query_batch

    def counting(obs: dict[str, np.ndarray], steps: np.ndarray, generators: Any,
                 deterministic: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        queries.extend(int(s) for s in steps)
        return original(obs, steps, generators, deterministic)

    policy.query_batch = counting  # type: ignore[method-assign]
    with torch.no_grad():
        policy.mode_head.bias.fill_(20.0)  # pi^M(m = 1 | s) ~ 1: dense
        policy.mode_head.weight.zero_()
    policy.reset()
    _, _, dense_action = policy.query(observation)
    queries.clear()
    np.testing.assert_allclose(policy.act(observation), np.clip(dense_action, -1, 1))
    policy.act(observation)
    assert policy.mode_log == [1, 1] and len(queries) == 2  # dense: a query every step

    with torch.no_grad():
        policy.mode_head.bias.fill_(-20.0)  # waypoint mode
    policy.reset()
    _, waypoint, _ = policy.query(observation)
    queries.clear()
    first = policy.act(observation)
    assert first.shape == (7,) and first[6] in (-1.0, 1.0)
    for _ in range(4):  # the pose never moves here: chased until the timeout of 3 steps
        policy.act(observation)
    assert policy.mode_log == [0] * 5
    assert queries == [0, 3]  # queried at step 0, and again after the timeout at step 3
    np.testing.assert_allclose(policy._waypoints[0], waypoint)

    policy.reset()
    queries.clear()
    policy.act(observation)
    at_waypoint = dict(observation)  # once the arm is at w the policy asks again
    assert policy._waypoints[0] is not None
    pose = policy._waypoints[0]
    quaternion = rotvec_to_quaternion(pose[3:6])
    at_waypoint["proprio"] = np.concatenate([pose[:3], quaternion, [0.02, 0.02]])
    policy.act(at_waypoint)
    assert len(queries) == 2


def test_bad_specs_and_batches_are_named() -> None:
    data = SequenceWindows(episodes(), ONE)
    policy = build_policy("hydra", data, small(), 0)[0]
    with pytest.raises(ValueError, match="pose_key"):
        HydraPolicy(HydraConfig(network=BCConfig(head="gmm"), pose_key="object"),
                    policy.spec, policy.stats)
    unlabelled = [Trajectory(t.observations, t.actions) for t in episodes()]
    batch = SequenceWindows(unlabelled, ONE).batch(np.arange(4)).to_torch()
    with pytest.raises(KeyError, match="missing label 'waypoints'"):
        policy.loss(batch)
    with pytest.raises(ValueError, match=r"network\.head"):
        HydraConfig(network=BCConfig(head="deterministic"))
    with pytest.raises(ValueError, match="alpha"):
        HydraConfig(alpha=1.5)


def test_a_time_input_policy_sees_the_step() -> None:
    data = SequenceWindows(episodes(), ONE)
    config = HydraConfig(network=BCConfig(head="gaussian", hidden=(16,), features=8,
                                          time_input=True), history=1)
    policy = build_policy("hydra", data, config, 0)[0].eval()
    observation = {"proprio": np.concatenate([[0.0, 0.0, 0.9], DOWN, [0.02, 0.02]]),
                   "object": np.zeros(4)}
    early, late = policy.query(observation, step=0), policy.query(observation, step=15)
    assert not np.allclose(early[2], late[2])
    batch = data.batch(np.arange(8)).to_torch()
    assert torch.isfinite(policy.loss(batch)[0])


def test_tracking_decides_the_mode_and_the_waypoint_at_every_step() -> None:
    data = SequenceWindows(episodes(), ONE)
    policy = build_policy("hydra", data, small(execution="track"), 0)[0].eval()
    observation = {"proprio": np.concatenate([[0.0, 0.0, 0.9], DOWN, [0.02, 0.02]]),
                   "object": np.zeros(4)}
    with torch.no_grad():
        policy.mode_head.weight.zero_()
        policy.mode_head.bias.fill_(-20.0)  # waypoint mode
    policy.reset()
    moved = dict(observation)
    moved["proprio"] = observation["proprio"] + np.r_[0.05, -0.03, 0.0, np.zeros(6)]
    for current in (observation, moved):  # the waypoint predicted at this step is chased
        _, waypoint, _ = policy.query(current)
        action = policy.act(current)
        pose = current["proprio"]
        np.testing.assert_allclose(action, waypoint_action(pose[:3], pose[3:7], waypoint,
                                                           policy.config.controller))
    with torch.no_grad():
        policy.mode_head.bias.fill_(20.0)  # the next step decides again: dense
    _, _, dense_action = policy.query(observation)
    np.testing.assert_allclose(policy.act(observation), np.clip(dense_action, -1, 1))
    assert policy.mode_log == [0, 0, 1]
    servo = HydraPolicy(replace(policy.config, execution="servo"), policy.spec, policy.stats)
    servo.load_state_dict(policy.state_dict())
    servo.eval()
    with torch.no_grad():
        servo.mode_head.bias.fill_(-20.0)
    servo.reset()
    servo.act(observation)
    with torch.no_grad():
        servo.mode_head.bias.fill_(20.0)
    servo.act(observation)  # still chasing the first waypoint: no new decision
    assert servo.mode_log == [0, 0]


def test_a_history_policy_reads_the_last_observations_as_it_trained() -> None:
    config = small(history=3, execution="servo", timeout=2)
    window = HydraPolicy.window_for(config)
    assert window.observation_horizon == 3
    demos = episodes(count=2, length=8)
    data = SequenceWindows(demos, window)
    policy = build_policy("hydra", data, config, 0)[0].eval()
    assert isinstance(policy.rnn, torch.nn.LSTM)
    # acting along episode 0 queries exactly the windows it trained on
    batch = data.batch(np.flatnonzero(data.episode_index == 0))
    seen: list[dict[str, np.ndarray]] = []
    original = policy.query_batch

    def recording(obs: dict[str, np.ndarray], steps: np.ndarray, generators: Any,
                  deterministic: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        seen.append({k: np.array(v) for k, v in obs.items()})
        return original(obs, steps, generators, deterministic)

    policy.query_batch = recording  # type: ignore[method-assign]
    with torch.no_grad():
        policy.mode_head.weight.zero_()
        policy.mode_head.bias.fill_(20.0)  # dense: a query at every step
    policy.reset()
    obs = demos[0].observations
    for t in range(len(demos[0])):
        policy.act({k: obs[k][t] for k in ("proprio", "object")})  # type: ignore[index]
    assert len(seen) == len(demos[0])
    for t, query in enumerate(seen):
        for key in ("proprio", "object"):
            np.testing.assert_allclose(query[key][0], batch.observations[key][t],
                                       rtol=1e-6, atol=1e-6)
    # an earlier observation changes the prediction (the history is read)
    last = {k: obs[k][5] for k in ("proprio", "object")}  # type: ignore[index]
    policy.reset()
    fresh = policy.query(last)[2]
    policy.act({k: obs[k][0] for k in ("proprio", "object")})  # type: ignore[index]
    assert not np.allclose(policy.query(last)[2], fresh)
    # servo chasing still advances the history
    with torch.no_grad():
        policy.mode_head.bias.fill_(-20.0)
    policy.reset()
    for t in range(3):
        policy.act({k: obs[k][t] for k in ("proprio", "object")})  # type: ignore[index]
    history = policy._history.advance({"proprio": obs["proprio"][3:4]}, [0],  # type: ignore[index]
                                      commit=False)["proprio"][0]
    np.testing.assert_allclose(history, obs["proprio"][1:4])  # type: ignore[index]
    with pytest.raises(ValueError, match="history"):
        policy.loss(SequenceWindows(demos, ONE).batch(np.arange(4)).to_torch())
    with pytest.raises(ValueError, match="history"):
        HydraConfig(history=0)
    with pytest.raises(ValueError, match="execution"):
        HydraConfig(execution="chase")  # type: ignore[arg-type]


@pytest.mark.parametrize("history", [1, 3])
def test_history_and_single_observation_policies_train_and_round_trip(
        tmp_path: Path, history: int) -> None:
    demos = episodes(count=4)
    config = HydraLearnerConfig(small(head="gmm", history=history, execution="track"),
                                TrainerConfig(steps=60, batch_size=32, checkpoint_every=0))
    data = SequenceWindows(demos, HydraPolicy.window_for(config.policy))
    fresh = build_policy("hydra", data, config.policy, 0)[0]
    batch = data.batch(np.arange(len(data))).to_torch()
    before = float(fresh.loss(batch)[0].detach())
    policy = train_hydra(demos, config, progress=False)
    assert float(policy.loss(batch)[0].detach()) < before - 0.5
    loaded = load_policy(save_checkpoint(tmp_path / "hydra.safetensors", policy))
    assert isinstance(loaded, HydraPolicy) and loaded.config == policy.config
    policy.eval()
    policy.reset(2)
    loaded.reset(2)
    for t in range(4):
        rows = {k: np.stack([d.observations[k][t] for d in demos[:2]])  # type: ignore[index]
                for k in ("proprio", "object")}
        np.testing.assert_allclose(policy.act_batch(rows), loaded.act_batch(rows),
                                   rtol=1e-6, atol=1e-6)


def test_checkpoints_of_earlier_releases_load_as_they_were_trained() -> None:
    """0.6.1's HYDRA configs recorded no history or execution: one observation, servoing."""
    import dataclasses
    import json

    from mimetic.core.configs import from_dict

    recorded = json.loads(json.dumps(dataclasses.asdict(small(history=1))))
    for key in ("history", "execution", "rnn_hidden", "rnn_layers"):
        del recorded[key]
    config = from_dict(HydraConfig, HydraPolicy.saved_config(recorded))
    assert (config.history, config.execution) == (1, "servo")
    current = json.loads(json.dumps(dataclasses.asdict(small(history=3, execution="track"))))
    config = from_dict(HydraConfig, HydraPolicy.saved_config(current))
    assert (config.history, config.execution) == (3, "track")
