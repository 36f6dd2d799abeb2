"""Behaviour cloning on the training core: learning, heads, time input, images, seeding,
periodic evaluation, and `mimetic train bc` from a store."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.core.types import Trajectory
from mimetic.policies.bc import BCConfig, BCPolicy
from mimetic.reporting.runs import RunDirectory
from mimetic.training.config import TrainerConfig
from mimetic.training.policy import build_policy


def _learner(steps: int, batch_size: int = 256, log_every: int = 50, eval_every: int = 0,
             seed: int = 0, **policy: object) -> LearnerConfig:
    return LearnerConfig(BCConfig(**policy),  # type: ignore[arg-type]
                         TrainerConfig(steps=steps, batch_size=batch_size, log_every=log_every,
                                       eval_every=eval_every, seed=seed, checkpoint_every=0))


def make_policy(demos: list[Trajectory], config: BCConfig) -> object:
    return build_policy("bc", demos, config)[0]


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
    policy = train_bc(demos, _learner(400, 64, head=head, hidden=(64,), features=64),
                      progress=False)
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
    policy = train_bc(demos, _learner(300, head="categorical", hidden=(32,), features=32),
                      progress=False)
    assert int(policy.act(np.array([2.0, 0.0]))) == 1
    assert int(policy.act(np.array([-2.0, 0.0]))) == 0


def test_time_input_lets_a_policy_follow_a_time_indexed_expert() -> None:
    # The expert's action depends only on t: without time the states say nothing.
    demos = [Trajectory(observations={"proprio": np.zeros((11, 1))},
                        actions=np.linspace(-1, 1, 10)[:, None]) for _ in range(5)]
    config = _learner(500, head="deterministic", hidden=(32,), features=32, time_input=True)
    policy = train_bc(demos, config, progress=False)
    policy.reset()
    actions = [float(policy.act({"proprio": np.zeros(1)})[0]) for _ in range(10)]
    assert actions[-1] - actions[0] > 1.5
    batch = BCPolicy.windows_of(demos, BCConfig()).batch(np.arange(2)).to_torch()
    with pytest.raises(ValueError, match="needs the step"):
        policy.loss(batch._replace(steps=None))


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


def test_float_images_are_refused_instead_of_divided_by_255(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mimetic.data.store import DemonstrationStore, StoreWindows
    from mimetic.policies.bc import BCPolicy

    rng = np.random.default_rng(4)
    images = rng.random((6, 16, 16, 3))  # in [0, 1]: the encoder would divide them by 255
    demos = [Trajectory(observations={"wrist_image": images, "proprio": rng.normal(size=(6, 4))},
                        actions=rng.normal(size=(5, 7)))]
    with pytest.raises(ValueError, match=r"observations\['wrist_image'\]: per-sample shape "
                                         r"\(16, 16, 3\) is a camera image .* must be uint8 "
                                         r"\(0-255\), got float"):
        train_bc(demos, LearnerConfig(trainer=TrainerConfig(steps=1)), progress=False)
    # a store refuses them when they are appended, and a file that holds them (written by
    # another tool) is refused when training opens it
    store = DemonstrationStore.create(tmp_path / "d.hdf5", "x")
    with pytest.raises(ValueError, match=r"new episode 0, key obs/wrist_image: .* must be "
                                         r"uint8"):
        store.append(demos)
    import mimetic.data.store as module

    monkeypatch.setattr(module.DemonstrationStore, "_check_compatible", lambda *args: None)
    store.append(demos)
    with pytest.raises(ValueError, match="must be uint8"):
        train_bc(StoreWindows(store.path, BCPolicy.window),
                 LearnerConfig(trainer=TrainerConfig(steps=1)), progress=False)


def test_training_is_seeded_and_the_trainer_seed_takes_effect() -> None:
    demos = _linear_demos()
    a = train_bc(demos, _learner(20, hidden=(16,), features=16, seed=5), progress=False)
    b = train_bc(demos, _learner(20, hidden=(16,), features=16, seed=5), progress=False)
    c = train_bc(demos, _learner(20, hidden=(16,), features=16, seed=6), progress=False)
    for x, y in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.equal(x, y)
    assert not all(torch.equal(x, z) for x, z in zip(a.parameters(), c.parameters(),
                                                      strict=True))


def test_building_and_training_leave_the_global_generators_alone() -> None:
    demos = _linear_demos()
    torch.manual_seed(123)
    before = torch.random.get_rng_state()
    numpy_before = np.random.get_state()[1].copy()  # noqa: NPY002  (the legacy global state)
    policy = train_bc(demos, _learner(5, hidden=(8,), features=8, head="gaussian"),
                      progress=False)
    policy.reset(seed=3)
    first = [policy.act({"proprio": np.ones(3)}, deterministic=False) for _ in range(3)]
    policy.reset(seed=3)
    again = [policy.act({"proprio": np.ones(3)}, deterministic=False) for _ in range(3)]
    np.testing.assert_array_equal(first, again)  # the policy's own sampling generator
    assert torch.equal(torch.random.get_rng_state(), before)
    np.testing.assert_array_equal(np.random.get_state()[1], numpy_before)  # noqa: NPY002


def test_config_and_observations_are_checked() -> None:
    with pytest.raises(ValueError, match="head: expected one of"):
        BCConfig(head="flow")  # type: ignore[arg-type]
    policy = make_policy(_linear_demos(), BCConfig(hidden=(8,), features=8))
    with pytest.raises(ValueError, match=r"observation\['proprio'\]: expected per-sample "
                                         r"shape \(3,\)"):
        policy.act({"proprio": np.zeros(4)})  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="NaN"):
        policy.act({"proprio": np.array([0.0, np.nan, 1.0])})  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="action ids"):
        build_policy("bc", [Trajectory(observations=np.zeros((3, 2)),
                                       actions=np.array([0.5, 1.0]))],
                     BCConfig(head="categorical"))


def test_periodic_evaluation_and_tensorboard_logs(tmp_path: Path) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    calls: list[int] = []

    def evaluator(policy: object) -> dict[str, float]:
        calls.append(1)
        assert not policy.training  # type: ignore[attr-defined]
        return {"return_mean": float(len(calls))}

    run_dir = RunDirectory(tmp_path)
    train_bc(_linear_demos(count=2), _learner(20, 8, log_every=5, eval_every=8, hidden=(8,),
                                              features=8),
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
    config = _learner(3, 4, conv_strides=(2, 2, 1), hidden=(8,), features=8, keypoints=4)
    policy = train_bc(episodes, config, progress=False)
    assert policy.act({"camera": episodes[0].observations["camera"][0]}).shape == (2,)
    with pytest.raises(ValueError, match="expected a uint8 image"):
        policy.act({"camera": episodes[0].observations["camera"][0] / 255.0})
    with pytest.raises(ValueError, match="strides"):
        from mimetic.nn.encoders import KeypointEncoder
        KeypointEncoder((24, 24, 3), 4, strides=(2, 0, 1))


def test_mimetic_train_bc_trains_from_a_store_and_its_checkpoint_loads(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mimetic.cli import main
    from mimetic.data.store import DemonstrationStore
    from mimetic.policies.checkpoint import load_policy

    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "synthetic")
    demos = _linear_demos()
    store.append(demos)
    code = main(["train", "bc", "--data", str(store.path), "--trainer.steps", "300",
                 "--trainer.batch-size", "64", "--policy.hidden", "32",
                 "--policy.features", "32", "--policy.head", "deterministic",
                 "--no-progress", "--out-root", str(tmp_path / "runs")])
    assert code == 0
    (run,) = (tmp_path / "runs").iterdir()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["windows"] == sum(len(t) for t in demos) and summary["world_size"] == 1
    policy = load_policy(run / "checkpoints" / "final.safetensors")
    test = _linear_demos(count=2, seed=7)[0]
    errors = [np.abs(policy.act({"proprio": test.observations["proprio"][k]})  # type: ignore[index]
                     - test.actions[k]).max() for k in range(5)]
    assert np.mean(errors) < 0.3
    assert "train-bc" in str(run) and "loss" in (run / "metrics.csv").read_text()
    assert main(["train", "bc", "--trainer.steps", "1"]) == 2  # no --data: a clear error
    assert "data: expected a demonstration store" in capsys.readouterr().err
