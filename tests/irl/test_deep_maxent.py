"""Maximum Entropy Deep IRL (Wulfmeier et al. 2015).

The backpropagated gradient against the linear MaxEnt gradient (a linear module is linear
MaxEnt), seeding without global state, the returned iterate, bad inputs, and a seconds-long
learning run on ObjectWorld's continuous features, where the true reward is not linear.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
import torch
from torch import nn

from mimetic.irl.deep_maxent import (
    DeepMaxEntConfig,
    backpropagate_maxent,
    build_reward_network,
    deep_maxent_irl,
    maxent_surrogate_loss,
    network_reward,
    reward_network,
    standardisation,
)
from mimetic.irl.maxent import (
    MaxEntConfig,
    demonstration_statistics,
    maxent_irl,
    maxent_reward_step,
    maxent_step,
)
from mimetic.irl.metrics import expected_value_difference
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.objectworld import ObjectWorldConfig, objectworld
from mimetic.tabular.planning import soft_value_iteration
from mimetic.tabular.sampling import demonstrations, sample_trajectories

Grid = Callable[..., TabularMDP]
THETA = np.array([0.3, -0.7, 0.5, 0.1])


def _demos(mdp: TabularMDP, count: int = 30, seed: int = 41) -> object:
    policy = soft_value_iteration(mdp, mdp.features @ np.array([0.0, 1.0, -1.0, 2.0])).policy
    return sample_trajectories(mdp, policy, count, np.random.default_rng(seed))


def _linear_module(theta: np.ndarray) -> nn.Linear:
    module = nn.Linear(theta.size, 1, bias=False).double()
    with torch.no_grad():
        module.weight.copy_(torch.as_tensor(theta)[None, :])
    return module


# ------------------------------------------------------------- the gradient through a network
@pytest.mark.parametrize("variant", ["trajectory", "causal"])
def test_linear_module_gets_exactly_the_linear_maxent_gradient(small_grid: Grid,
                                                               variant: str) -> None:
    mdp = small_grid(slip=0.3, horizon=5, discount=0.9, terminal=(6,))
    statistics = demonstration_statistics(mdp, _demos(mdp))  # type: ignore[arg-type]
    module = _linear_module(THETA)
    inputs = torch.tensor(np.array(mdp.features))
    backpropagate_maxent(mdp, module, inputs, statistics, variant)  # type: ignore[arg-type]
    assert module.weight.grad is not None
    linear = maxent_step(mdp, THETA, statistics, variant).gradient  # type: ignore[arg-type]
    # the surrogate loss is -L_D, so its gradient is minus the ascent direction
    np.testing.assert_allclose(-module.weight.grad.numpy()[0], linear, rtol=1e-10,
                               atol=1e-12)


def test_surrogate_loss_gradient_is_minus_the_reward_gradient_for_any_network(
        small_grid: Grid) -> None:
    # dL/dtheta = (dL/dr)^T dr/dtheta: compare with the Jacobian of an MLP computed apart.
    mdp = small_grid(slip=0.3, horizon=5)
    statistics = demonstration_statistics(mdp, _demos(mdp))  # type: ignore[arg-type]
    network = build_reward_network(4, DeepMaxEntConfig(hidden=(5,), activation="tanh"),
                                   torch.Generator().manual_seed(0))
    inputs = torch.tensor(np.array(mdp.features))
    step = backpropagate_maxent(mdp, network, inputs, statistics, "causal")
    gradient = network[0].weight.grad
    assert gradient is not None
    jacobian = torch.autograd.functional.jacobian(
        lambda weight: torch.tanh(inputs @ weight.T + network[0].bias) @ network[2].weight[0]
        + network[2].bias[0], network[0].weight.detach())
    expected = -torch.einsum("s,sij->ij", torch.as_tensor(step.reward_gradient), jacobian)
    np.testing.assert_allclose(gradient.numpy(), expected.numpy(), rtol=1e-9, atol=1e-12)


def test_a_run_with_a_linear_module_reports_the_linear_objective(small_grid: Grid) -> None:
    mdp = small_grid(slip=0.3, horizon=5)
    demos = _demos(mdp)
    statistics = demonstration_statistics(mdp, demos)  # type: ignore[arg-type]
    config = DeepMaxEntConfig(standardise=False, weight_decay=0.0, max_iterations=1,
                              keep="last")
    result = deep_maxent_irl(mdp, demos, config, reward_module=_linear_module(THETA),  # type: ignore[arg-type]
                             progress=False)
    linear = maxent_step(mdp, THETA, statistics, "causal")
    assert result.objective[0] == pytest.approx(linear.objective, abs=1e-10)
    assert result.log_likelihood[0] == pytest.approx(linear.log_likelihood, abs=1e-10)


# ------------------------------------------------------------------------- the learner
def test_returned_reward_is_the_iterate_of_highest_log_likelihood(small_grid: Grid) -> None:
    mdp = small_grid(slip=0.3, horizon=5)
    demos = _demos(mdp, count=5)
    statistics = demonstration_statistics(mdp, demos)  # type: ignore[arg-type]
    result = deep_maxent_irl(mdp, demos, DeepMaxEntConfig(max_iterations=60),  # type: ignore[arg-type]
                             progress=False)
    again = maxent_reward_step(mdp, result.reward, statistics, "causal")
    assert again.log_likelihood == pytest.approx(max(result.log_likelihood), abs=1e-9)
    np.testing.assert_allclose(again.policy, result.policy)
    last = deep_maxent_irl(mdp, demos, DeepMaxEntConfig(max_iterations=60, keep="last"),  # type: ignore[arg-type]
                           progress=False)
    np.testing.assert_array_equal(last.log_likelihood, result.log_likelihood)
    assert not np.allclose(last.reward, result.reward)  # 5 demonstrations: it overfits


def test_seeded_runs_repeat_and_leave_torch_global_state_alone(small_grid: Grid) -> None:
    mdp = small_grid(slip=0.3, horizon=5)
    demos = _demos(mdp)
    config = DeepMaxEntConfig(max_iterations=5, threads=1)
    torch.manual_seed(123)
    state = torch.random.get_rng_state()
    threads = torch.get_num_threads()
    first = deep_maxent_irl(mdp, demos, config, progress=False)  # type: ignore[arg-type]
    assert torch.equal(torch.random.get_rng_state(), state)
    assert torch.get_num_threads() == threads
    second = deep_maxent_irl(mdp, demos, config, progress=False)  # type: ignore[arg-type]
    other = deep_maxent_irl(mdp, demos, DeepMaxEntConfig(max_iterations=5, seed=1),  # type: ignore[arg-type]
                            progress=False)
    outer = deep_maxent_irl(mdp, demos, config, seed=np.random.SeedSequence(9),  # type: ignore[arg-type]
                            progress=False)
    np.testing.assert_array_equal(first.reward, second.reward)
    assert not np.allclose(first.reward, other.reward)
    assert not np.allclose(first.reward, outer.reward)


def test_a_given_module_is_trained_in_place_and_its_stats_travel(small_grid: Grid) -> None:
    mdp = small_grid(slip=0.3, horizon=5)
    module = nn.Sequential(nn.Linear(4, 3), nn.Softplus(), nn.Linear(3, 1))  # float32
    before = [p.detach().clone() for p in module.parameters()]
    result = deep_maxent_irl(mdp, _demos(mdp), DeepMaxEntConfig(max_iterations=5),  # type: ignore[arg-type]
                             reward_module=module, progress=False)
    assert result.module is module
    assert any(not torch.equal(a, b) for a, b in zip(before, module.parameters(), strict=True))
    mean, scale = standardisation(mdp.features)
    np.testing.assert_array_equal(result.feature_mean, mean)
    np.testing.assert_array_equal(result.feature_scale, scale)
    np.testing.assert_allclose(result.reward_of(mdp.features), result.reward, rtol=1e-6)
    assert set(result.state_dict()) == {"0.weight", "0.bias", "2.weight", "2.bias"}


def test_standardisation_gives_a_constant_feature_scale_one() -> None:
    features = np.array([[1.0, 5.0], [3.0, 5.0]])
    mean, scale = standardisation(features)
    np.testing.assert_array_equal(mean, [2.0, 5.0])
    np.testing.assert_array_equal(scale, [1.0, 1.0])


def test_deep_maxent_beats_linear_maxent_on_continuous_objectworld() -> None:
    # Four 12 x 12 worlds, 32 optimal demonstrations each; the true reward is an AND of two
    # distance thresholds, which no linear function of the 4 distances expresses. Measured:
    # mean value difference about 0.5 (deep, over network seeds 0-3) vs 3.3 (linear) vs 16.7
    # (zero reward).
    deep, linear, zero = [], [], []
    for world in range(4):
        mdp = objectworld(ObjectWorldConfig(size=12, num_objects=12, features="continuous",
                                            horizon=20, seed=world))
        assert mdp.reward is not None
        demos = demonstrations(mdp, 32, 0)
        learned = deep_maxent_irl(mdp, demos, DeepMaxEntConfig(max_iterations=100),
                                  progress=False).reward
        fitted = maxent_irl(mdp, demos, MaxEntConfig(variant="causal"), progress=False).reward
        deep.append(expected_value_difference(mdp, mdp.reward, learned))
        linear.append(expected_value_difference(mdp, mdp.reward, fitted))
        zero.append(expected_value_difference(mdp, mdp.reward, np.zeros(mdp.num_states)))
    assert np.mean(deep) < 0.5 * np.mean(linear)
    assert np.mean(deep) < 0.1 * np.mean(zero)


# ---------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(("changes", "message"), [
    ({"hidden": (8, 0)}, r"hidden: expected positive layer widths, got \(8, 0\)"),
    ({"activation": "sigmoid"}, "activation: expected one of .* got 'sigmoid'"),
    ({"learning_rate": 0.0}, "learning_rate: expected > 0, got 0.0"),
    ({"weight_decay": -1.0}, "weight_decay: expected >= 0, got -1.0"),
    ({"max_iterations": 0}, "max_iterations: expected >= 1, got 0"),
    ({"tolerance": -0.1}, "tolerance: expected >= 0"),
    ({"variant": "causl"}, "variant: expected one of .* got 'causl'"),
    ({"keep": "best"}, "keep: expected one of .* got 'best'"),
    ({"seed": -1}, "seed: expected a non-negative integer"),
    ({"threads": 0}, "threads: expected >= 1, got 0")])
def test_config_rejects_bad_values_naming_the_field(changes: dict[str, object],
                                                    message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DeepMaxEntConfig(**changes)  # type: ignore[arg-type]


def test_modules_of_the_wrong_shape_or_without_parameters_are_rejected(
        small_grid: Grid) -> None:
    mdp = small_grid(slip=0.3, horizon=5)
    demos = _demos(mdp)
    config = DeepMaxEntConfig(max_iterations=2)
    with pytest.raises(ValueError, match=r"reward_module: expected an output of shape \(S,\)"):
        deep_maxent_irl(mdp, demos, config, reward_module=nn.Linear(4, 2).double(),  # type: ignore[arg-type]
                        progress=False)
    with pytest.raises(ValueError, match="reward_module: expected a module with trainable"):
        deep_maxent_irl(mdp, demos, config, reward_module=nn.Tanh(), progress=False)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"reward_gradient: expected shape \(3,\)"):
        maxent_surrogate_loss(torch.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="num_features: expected >= 1"):
        reward_network(0)
    flat = network_reward(nn.Linear(4, 1), torch.zeros(7, 4))
    assert flat.shape == (7,)
