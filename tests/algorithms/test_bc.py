"""Behaviour cloning: learning, heads, time input, checkpoints, exact resume, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mimetic.algorithms.bc import BCConfig, load_policy, make_policy, train_bc
from mimetic.runs import RunDirectory
from mimetic.types import Trajectory


def _linear_demos(count: int = 20, length: int = 15, seed: int = 0) -> list[Trajectory]:
    """An expert a = W s on 3-D states (an exactly learnable mapping)."""
    rng = np.random.default_rng(seed)
    weights = np.array([[1.0, -2.0, 0.5], [0.0, 1.0, 1.0]])
    episodes = []
    for _ in range(count):
        states = rng.normal(size=(length + 1, 3))
        episodes.append(Trajectory(observations={"proprio": states},
                                   actions=states[:length] @ weights.T))
    return episodes


@pytest.mark.parametrize("head", ["deterministic", "gaussian", "gmm"])
def test_bc_learns_a_linear_expert(head: str) -> None:
    demos = _linear_demos()
    policy = train_bc(demos, BCConfig(head=head, steps=400, batch_size=64,  # type: ignore[arg-type]
                                      hidden=(64,), features=64), progress=False)
    test = _linear_demos(count=3, seed=1)
    errors = [np.abs(policy.act({"proprio": t.observations["proprio"][k]})  # type: ignore[index]
                     - t.actions[k]).max() for t in test for k in range(5)]
    assert np.mean(errors) < 0.25  # actions are O(2)


def test_categorical_head_learns_a_discrete_rule() -> None:
    rng = np.random.default_rng(2)
    demos = []
    for _ in range(20):
        states = rng.normal(size=(11, 2))
        demos.append(Trajectory(observations=states,
                                actions=(states[:10, 0] > 0).astype(np.int64)))
    policy = train_bc(demos, BCConfig(head="categorical", steps=300, hidden=(32,),
                                      features=32), progress=False)
    assert int(policy.act(np.array([2.0, 0.0]))) == 1
    assert int(policy.act(np.array([-2.0, 0.0]))) == 0


def test_time_input_lets_a_policy_follow_a_time_indexed_expert() -> None:
    # The expert's action depends only on t: without time the states say nothing.
    demos = [Trajectory(observations={"proprio": np.zeros((11, 1))},
                        actions=np.linspace(-1, 1, 10)[:, None]) for _ in range(5)]
    config = BCConfig(head="deterministic", steps=500, hidden=(32,), features=32,
                      time_input=True)
    policy = train_bc(demos, config, progress=False)
    policy.reset()
    actions = [float(policy.act({"proprio": np.zeros(1)})[0]) for _ in range(10)]
    assert actions[-1] - actions[0] > 1.5
    with pytest.raises(ValueError, match="needs the step"):
        policy.loss({"observations": {"proprio": np.zeros((2, 1))}, "actions": np.zeros((2, 1))})


def test_images_and_vectors_are_fused() -> None:
    rng = np.random.default_rng(3)
    demos = [Trajectory(observations={"wrist_image": rng.integers(0, 255, (6, 16, 16, 3),
                                                                   dtype=np.uint8),
                                      "proprio": rng.normal(size=(6, 4))},
                        actions=rng.normal(size=(5, 7))) for _ in range(3)]
    policy = make_policy(demos, BCConfig(keypoints=8, hidden=(32,), features=32))
    assert sum(p.numel() for p in policy.parameters()) < 1_000_000
    action = policy.act({"wrist_image": demos[0].observations["wrist_image"][0],  # type: ignore[index]
                         "proprio": demos[0].observations["proprio"][0]})  # type: ignore[index]
    assert action.shape == (7,)
    with pytest.raises(KeyError, match="missing key 'wrist_image'"):
        policy.act({"proprio": np.zeros(4)})


def test_checkpoint_round_trip_gives_identical_actions(tmp_path: Path) -> None:
    demos = _linear_demos()
    run = RunDirectory(tmp_path / "run")
    policy = train_bc(demos, BCConfig(steps=50, hidden=(32,), features=32), run_dir=run,
                      progress=False)
    loaded = load_policy(run.path / "checkpoints" / "final.safetensors")
    observation = {"proprio": np.array([0.3, -0.2, 1.0])}
    np.testing.assert_array_equal(loaded.act(observation), policy.act(observation))
    assert (run.path / "metrics.csv").is_file()


def test_resume_reproduces_an_uninterrupted_run_exactly(tmp_path: Path) -> None:
    demos = _linear_demos()
    config = BCConfig(steps=40, checkpoint_every=20, hidden=(32,), features=32)
    straight = train_bc(demos, config, run_dir=RunDirectory(tmp_path / "a"), progress=False)
    first = train_bc(demos, BCConfig(**{**config.__dict__, "steps": 20}),
                     run_dir=RunDirectory(tmp_path / "b"), progress=False)
    del first
    resumed = train_bc(demos, config, resume=tmp_path / "b" / "checkpoints" /
                       "step_0000020.safetensors", progress=False)
    for (name, a), (_, b) in zip(straight.state_dict().items(),
                                 resumed.state_dict().items(), strict=True):
        assert torch.equal(a, b), name


def test_training_is_seeded() -> None:
    demos = _linear_demos()
    config = BCConfig(steps=20, hidden=(16,), features=16, seed=5)
    a = train_bc(demos, config, progress=False)
    b = train_bc(demos, config, progress=False)
    for x, y in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(x, y)


def test_config_and_observations_are_checked() -> None:
    with pytest.raises(ValueError, match="head: expected one of"):
        BCConfig(head="flow")  # type: ignore[arg-type]
    policy = make_policy(_linear_demos(), BCConfig(hidden=(8,), features=8))
    with pytest.raises(ValueError, match=r"observation\['proprio'\]: expected per-sample "
                                         r"shape \(3,\)"):
        policy.act({"proprio": np.zeros(4)})


def test_periodic_evaluation_and_tensorboard_logs(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    calls: list[int] = []

    def evaluator(policy: object) -> dict[str, float]:
        calls.append(1)
        assert not policy.training  # type: ignore[attr-defined]
        return {"return_mean": float(len(calls))}

    run_dir = RunDirectory(tmp_path)
    train_bc(_linear_demos(count=2), BCConfig(steps=20, eval_every=8, log_every=5,
                                              hidden=(8,), features=8, batch_size=8),
             run_dir=run_dir, progress=False, evaluator=evaluator)
    run_dir.close()
    assert len(calls) == 3  # steps 8, 16 and the end (20)
    events = EventAccumulator(str(tmp_path / "tensorboard"))
    events.Reload()
    assert [e.step for e in events.Scalars("bc_eval/return_mean")] == [8, 16, 20]
    assert [e.value for e in events.Scalars("bc_eval/return_mean")] == [1.0, 2.0, 3.0]
    assert [e.step for e in events.Scalars("bc/loss")] == [0, 5, 10, 15, 19]
    assert "bc_eval" in (tmp_path / "metrics.csv").read_text()


def test_strided_encoder_trains_on_images() -> None:
    rng = np.random.default_rng(0)
    episodes = [Trajectory(observations={"camera": rng.integers(0, 255, (5, 24, 24, 3),
                                                                dtype=np.uint8)},
                           actions=rng.normal(size=(4, 2))) for _ in range(2)]
    config = BCConfig(steps=3, conv_strides=(2, 2, 1), hidden=(8,), features=8, keypoints=4,
                      batch_size=4)
    policy = train_bc(episodes, config, progress=False)
    assert policy.act({"camera": episodes[0].observations["camera"][0]}).shape == (2,)
    with pytest.raises(ValueError, match="strides"):
        from mimetic.nn.encoders import KeypointEncoder
        KeypointEncoder((24, 24, 3), 4, strides=(2, 0, 1))
