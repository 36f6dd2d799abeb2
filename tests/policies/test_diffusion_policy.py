"""Diffusion Policy: it recovers both modes of a two-mode distribution (where a squared loss
averages them), the EMA recursion, the action queue across resets, images, checks, samplers,
the checkpoint round trip and `mimetic train diffusion` from a store."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from mimetic.algorithms.bc import LearnerConfig, train_bc
from mimetic.algorithms.diffusion import DiffusionLearnerConfig, train_diffusion
from mimetic.core.types import Trajectory
from mimetic.policies.bc import BCConfig
from mimetic.policies.checkpoint import load_policy, save_checkpoint
from mimetic.policies.diffusion import DiffusionConfig, DiffusionPolicy
from mimetic.training.config import OptimizerConfig, TrainerConfig
from mimetic.training.policy import build_policy

SMALL = DiffusionConfig(observation_horizon=1, prediction_horizon=4, action_horizon=2,
                        denoiser="mlp", mlp_hidden=(128, 128), step_embedding=32)


def _trainer(steps: int, learning_rate: float = 2e-3, ema: float = 0.0) -> TrainerConfig:
    return TrainerConfig(steps=steps, batch_size=128, checkpoint_every=0, log_every=100,
                         optim=OptimizerConfig(learning_rate=learning_rate, ema_decay=ema))


def _two_mode_demos(count: int = 60, length: int = 8, seed: int = 0) -> list[Trajectory]:
    """From the same observation, half the episodes act +0.7 throughout and half -0.7: a
    two-mode action distribution whose mean (0) no demonstrator ever takes."""
    rng = np.random.default_rng(seed)
    episodes = []
    for index in range(count):
        sign = 1.0 if index % 2 else -1.0
        observations = np.zeros((length + 1, 1)) + rng.normal(0, 0.01, (length + 1, 1))
        actions = sign * 0.7 + rng.normal(0, 0.02, (length, 1))
        episodes.append(Trajectory(observations={"obs": observations}, actions=actions))
    return episodes


def test_a_denoiser_recovers_both_modes_where_mse_averages_them() -> None:
    demos = _two_mode_demos()
    policy = train_diffusion(demos, DiffusionLearnerConfig(SMALL, _trainer(2000)),
                             progress=False)
    chunks = policy.sample_chunks({"obs": torch.zeros(400, 1, 1)},
                                  torch.Generator().manual_seed(0)).numpy()
    first = chunks[:, 0, 0]
    assert 0.3 < np.mean(first > 0) < 0.7  # both modes, in about equal shares
    assert np.mean(np.abs(np.abs(first) - 0.7) < 0.15) > 0.85  # samples sit on the modes
    assert np.mean(np.abs(first) < 0.3) < 0.08  # and not between them
    # a chunk stays in its mode (the modes are whole trajectories, not per-step coin flips)
    assert np.mean(np.sign(chunks[:, :, 0]) == np.sign(first)[:, None]) > 0.97
    mse = train_bc(demos, LearnerConfig(BCConfig(head="deterministic", hidden=(64,),
                                                 features=32), _trainer(300)),
                   progress=False)
    assert abs(float(mse.act({"obs": np.zeros(1)})[0])) < 0.2  # the average of the modes


def test_ema_is_the_exponential_recursion_of_the_raw_weights() -> None:
    from mimetic.training.trainer import _ema_model

    model = torch.nn.Linear(1, 1, bias=False)
    ema = _ema_model(model, 0.9)
    history = [1.0, 2.0, 4.0]
    for value in history:
        with torch.no_grad():
            model.weight.fill_(value)
        ema.update_parameters(model)
    expected = history[0]  # the first update copies, later ones average
    for value in history[1:]:
        expected = 0.9 * expected + 0.1 * value
    assert ema.module.weight.item() == pytest.approx(expected)


def test_trained_policy_is_the_ema_one_and_differs_from_the_raw_weights() -> None:
    from mimetic.training.policy import train_policy

    result = train_policy("diffusion", _two_mode_demos(count=10), SMALL, _trainer(20, ema=0.9),
                          progress=False)
    assert result.policy is not result.raw_policy
    trained = dict(result.policy.named_parameters())
    raw = dict(result.raw_policy.named_parameters())
    assert any(not torch.equal(trained[k], raw[k]) for k in raw)


def _untrained(config: DiffusionConfig = SMALL) -> DiffusionPolicy:
    return build_policy("diffusion", _two_mode_demos(count=4), config)[0]  # type: ignore[no-any-return]


def test_the_action_queue_replans_every_action_horizon_and_reset_clears_it() -> None:
    config = replace(SMALL, observation_horizon=2, action_horizon=3)
    policy = _untrained(config)
    calls: list[torch.Tensor] = []
    original = policy.sample_chunks

    def counting(observations, generator=None):  # type: ignore[no-untyped-def]
        calls.append(observations["obs"].clone())
        chunk = original(observations, generator)
        counting.last = chunk  # type: ignore[attr-defined]
        return chunk

    policy.sample_chunks = counting  # type: ignore[method-assign]
    policy.reset(seed=1)
    actions = [policy.act(np.array([float(t)])) for t in range(4)]
    assert len(calls) == 2  # a chunk at t = 0 and at t = T_a = 3
    # the first history repeats the first observation; the second holds t = 2 and 3
    assert calls[0][0, :, 0].tolist() == [0.0, 0.0] and calls[1][0, :, 0].tolist() == [2.0, 3.0]
    np.testing.assert_allclose(actions[3], counting.last[0, 0].numpy(), rtol=1e-6)  # type: ignore[attr-defined]
    policy.act(np.array([4.0]))
    assert len(calls) == 2  # still the second chunk
    policy.reset()
    policy.act(np.array([9.0]))
    assert len(calls) == 3 and calls[2][0, :, 0].tolist() == [9.0, 9.0]
    # the same seed gives the same episode
    policy.reset(seed=5)
    first = [policy.act(np.array([0.0])) for _ in range(4)]
    policy.reset(seed=5)
    np.testing.assert_array_equal(first, [policy.act(np.array([0.0])) for _ in range(4)])


@pytest.mark.parametrize(("sampler", "steps"), [("ddpm", None), ("ddim", 5),
                                                ("dpm-solver++", 3)])
def test_every_sampler_returns_chunks_in_the_action_range(sampler: str, steps: int | None
                                                          ) -> None:
    policy = _untrained().set_sampler(sampler, steps)  # type: ignore[arg-type]
    chunks = policy.sample_chunks({"obs": torch.zeros(8, 1, 1)},
                                  torch.Generator().manual_seed(0))
    low, high = policy.stats.stats_of("actions")["min"], policy.stats.stats_of("actions")["max"]
    assert chunks.shape == (8, 4, 1) and torch.isfinite(chunks).all()
    assert chunks.min() >= low[0] - 1e-5 and chunks.max() <= high[0] + 1e-5  # clipped x_0


def test_unet_with_cameras_and_proprioception_trains_and_acts() -> None:
    rng = np.random.default_rng(0)
    demos = [Trajectory(observations={"camera": rng.integers(0, 255, (7, 16, 16, 3),
                                                             dtype=np.uint8),
                                      "proprio": rng.normal(size=(7, 3))},
                        actions=rng.uniform(-1, 1, (6, 2))) for _ in range(3)]
    config = DiffusionConfig(observation_horizon=2, prediction_horizon=8, action_horizon=4,
                             down_dims=(16, 32), groups=4, step_embedding=16, keypoints=4)
    policy = train_diffusion(demos, DiffusionLearnerConfig(config, _trainer(3)),
                             progress=False)
    action = policy.act({"camera": demos[0].observations["camera"][0],  # type: ignore[index]
                         "proprio": demos[0].observations["proprio"][0]})  # type: ignore[index]
    assert action.shape == (2,) and np.all(np.isfinite(action))
    assert sum(p.numel() for p in policy.cameras.parameters()) > 0


def test_checkpoint_round_trip_gives_identical_samples(tmp_path: Path) -> None:
    policy = train_diffusion(_two_mode_demos(count=6), DiffusionLearnerConfig(
        SMALL, _trainer(5, ema=0.5)), progress=False)
    path = save_checkpoint(tmp_path / "policy.safetensors", policy)
    loaded = load_policy(path)
    assert isinstance(loaded, DiffusionPolicy) and loaded.config == SMALL
    observations = {"obs": torch.zeros(5, 1, 1)}
    for sampler in ("ddim", "dpm-solver++", "ddpm"):
        policy.set_sampler(sampler)  # type: ignore[arg-type]
        loaded.set_sampler(sampler)  # type: ignore[arg-type]
        torch.testing.assert_close(
            policy.sample_chunks(observations, torch.Generator().manual_seed(3)),
            loaded.sample_chunks(observations, torch.Generator().manual_seed(3)),
            rtol=0, atol=0)


def test_config_spec_and_observations_are_checked() -> None:
    with pytest.raises(ValueError, match="action_horizon: expected <= prediction_horizon"):
        DiffusionConfig(prediction_horizon=4, action_horizon=8)
    with pytest.raises(ValueError, match="prediction_horizon: a U-Net with 3 levels"):
        DiffusionConfig(prediction_horizon=6, action_horizon=2)
    with pytest.raises(ValueError, match="down_dims: expected positive widths divisible"):
        DiffusionConfig(down_dims=(12, 24))
    with pytest.raises(ValueError, match="sampler"):
        DiffusionConfig(sampler="euler")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="inference_steps: expected <= train_steps"):
        DiffusionConfig(train_steps=10, inference_steps=20)
    policy = _untrained()
    with pytest.raises(KeyError, match="missing key 'obs'"):
        policy.act({"state": np.zeros(1)})
    with pytest.raises(ValueError, match="NaN"):
        policy.act(np.array([np.nan]))
    with pytest.raises(ValueError, match="per-sample shape"):
        policy.act(np.zeros(3))
    with pytest.raises(ValueError, match=r"steps: expected 1 \.\. 100"):
        policy.set_sampler("ddim", 101)
    with pytest.raises(ValueError, match="trains on windows"):
        from mimetic.data.windows import SequenceWindows

        DiffusionPolicy.windows_of(SequenceWindows(_two_mode_demos(count=2)), SMALL)


def test_mimetic_train_diffusion_trains_from_a_store_and_its_checkpoint_loads(
        tmp_path: Path) -> None:
    from mimetic.cli import main
    from mimetic.data.store import DemonstrationStore

    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "synthetic")
    store.append(_two_mode_demos(count=6))
    code = main(["train", "diffusion", "--data", str(store.path), "--trainer.steps", "5",
                 "--trainer.batch-size", "16", "--policy.denoiser", "mlp",
                 "--policy.mlp-hidden", "16", "--policy.prediction-horizon", "4",
                 "--policy.action-horizon", "2", "--no-progress",
                 "--out-root", str(tmp_path / "runs")])
    assert code == 0
    (run,) = (tmp_path / "runs").iterdir()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["algorithm"] == "diffusion" and summary["windows"] == 6 * 8
    policy = load_policy(run / "checkpoints" / "final.safetensors")
    assert isinstance(policy, DiffusionPolicy) and policy.config.prediction_horizon == 4
    assert policy.act(np.zeros(1)).shape == (1,)


def test_traced_sampling_gives_the_eager_numbers_and_follows_weight_changes() -> None:
    policy = _untrained().eval()
    eager = _untrained(replace(SMALL, trace_sampling=False)).eval()
    eager.load_state_dict(policy.state_dict())
    observations = {"obs": torch.zeros(3, 1, 1)}

    def sample(p: DiffusionPolicy) -> torch.Tensor:
        return p.sample_chunks(observations, torch.Generator().manual_seed(2))

    for use in range(3):  # eager twice, traced from the third sampling of a batch size on
        torch.testing.assert_close(sample(policy), sample(eager), rtol=0, atol=0)
        assert (3 in policy.__dict__["_traced"]) == (use == 2)
    big = {"obs": torch.zeros(17, 1, 1)}
    for _ in range(3):  # beyond 16 rows the eager network is as fast: never traced
        policy.sample_chunks(big, torch.Generator().manual_seed(2))
    assert 17 not in policy.__dict__["_traced"]
    shifted = {k: v + 0.01 for k, v in policy.state_dict().items()}
    policy.load_state_dict(shifted)
    eager.load_state_dict(shifted)
    torch.testing.assert_close(sample(policy), sample(eager), rtol=0, atol=0)
    policy.train()
    assert policy.__dict__["_traced"] == {}  # training drops the trace
    import copy
    import pickle

    policy.eval()
    for _ in range(3):
        sample(policy)
    clone = pickle.loads(pickle.dumps(policy))
    torch.testing.assert_close(sample(clone), sample(policy), rtol=0, atol=0)
    assert copy.deepcopy(policy).__dict__["_traced"] == {}
