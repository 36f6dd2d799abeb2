"""Guided Cost Learning's math: the importance-sampled log Z, the mixture density, the lcr and
mono regularisers (against hand-computed values) and the cost network."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch

from mimetic.irl.gcl import (
    CostNetwork,
    GCLConfig,
    effective_sample_size,
    gcl_loss,
    importance_log_partition,
    importance_weights,
    lcr_penalty,
    mixture_log_density,
    mono_penalty,
)

# An enumerable trajectory space: a deterministic chain of 4 states, 3 steps, actions
# {-1, 0, +1} (clipped at the ends); the cost of a trajectory is the sum of its state costs.
STATE_COST = np.array([0.3, 1.2, -0.4, 2.0])
STEPS = 3


def _trajectories() -> tuple[np.ndarray, np.ndarray]:
    """All 27 action sequences from state 1 and their costs."""
    sequences = np.array(list(itertools.product((-1, 0, 1), repeat=STEPS)))
    costs = []
    for actions in sequences:
        state, cost = 1, 0.0
        for action in actions:
            state = int(np.clip(state + action, 0, 3))
            cost += STATE_COST[state]
        costs.append(cost)
    return sequences, np.array(costs)


def _standard_error(costs: np.ndarray, log_q: np.ndarray) -> float:
    """Delta-method standard error of log(mean w), w = exp(-c) / q."""
    weights = np.exp(-costs - log_q)
    return float(weights.std() / weights.mean() / np.sqrt(weights.size))


def _log_q(sequences: np.ndarray, probabilities: np.ndarray) -> np.ndarray:
    """log q(tau) of a state-independent policy over {-1, 0, 1}."""
    return np.log(probabilities[sequences + 1]).sum(axis=1)


def test_importance_sampled_log_partition_matches_enumeration() -> None:
    sequences, costs = _trajectories()
    exact = math.log(np.exp(-costs).sum())
    generator = np.random.default_rng(0)
    probabilities = np.array([0.5, 0.3, 0.2])
    draws = generator.choice(len(sequences), size=200_000,
                             p=np.exp(_log_q(sequences, probabilities)))
    log_q = _log_q(sequences, probabilities)[draws]
    estimate = importance_log_partition(torch.as_tensor(costs[draws]), torch.as_tensor(log_q))
    error = _standard_error(costs[draws], log_q)
    assert error < 0.01
    assert float(estimate) == pytest.approx(exact, abs=4 * error)
    # the estimator is exact (not only unbiased) when q is the model itself
    model = np.exp(-costs - exact)
    exact_q = importance_log_partition(torch.as_tensor(costs), torch.as_tensor(np.log(model)))
    assert float(exact_q) == pytest.approx(exact, abs=1e-9)


def test_mixture_density_makes_a_mixed_sample_unbiased() -> None:
    sequences, costs = _trajectories()
    exact = math.log(np.exp(-costs).sum())
    generator = np.random.default_rng(1)
    components = [np.array([0.8, 0.1, 0.1]), np.array([0.1, 0.1, 0.8])]
    counts = [60_000, 140_000]
    draws = np.concatenate([generator.choice(len(sequences), size=n,
                                             p=np.exp(_log_q(sequences, p)))
                            for p, n in zip(components, counts, strict=True)])
    logs = torch.as_tensor(np.stack([_log_q(sequences, p)[draws] for p in components]))
    mixture = mixture_log_density(logs, torch.tensor(counts, dtype=torch.float64))
    estimate = importance_log_partition(torch.as_tensor(costs[draws]), mixture)
    error = _standard_error(costs[draws], mixture.numpy())
    assert float(estimate) == pytest.approx(exact, abs=4 * error)
    # weighting every draw by one component's density instead is badly biased
    wrong = importance_log_partition(torch.as_tensor(costs[draws]), logs[0])
    assert abs(float(wrong) - exact) > 10 * error


def test_mixture_density_rejects_bad_counts() -> None:
    with pytest.raises(ValueError, match="counts"):
        mixture_log_density(torch.zeros(2, 3), torch.tensor([1.0]))
    with pytest.raises(ValueError, match="counts"):
        mixture_log_density(torch.zeros(2, 3), torch.tensor([1.0, -1.0]))


def test_gcl_loss_is_demo_cost_plus_log_partition() -> None:
    demo = torch.tensor([1.0, 3.0])
    samples = torch.tensor([0.5, 2.0, 4.0])
    log_q = torch.tensor([-1.0, -2.0, -0.5])
    expected = 2.0 + math.log(np.mean(np.exp([-0.5 + 1.0, -2.0 + 2.0, -4.0 + 0.5])))
    assert float(gcl_loss(demo, samples, log_q)) == pytest.approx(expected)
    with pytest.raises(ValueError, match="shapes"):
        importance_log_partition(samples, log_q[:2])


def test_importance_weights_and_effective_sample_size() -> None:
    weights = importance_weights(torch.zeros(4), torch.zeros(4))
    assert torch.allclose(weights, torch.full((4,), 0.25))
    assert effective_sample_size(weights) == pytest.approx(4.0)
    peaked = importance_weights(torch.tensor([0.0, 50.0, 50.0]), torch.zeros(3))
    assert effective_sample_size(peaked) == pytest.approx(1.0, abs=1e-6)


def test_lcr_and_mono_against_hand_computed_values() -> None:
    costs = torch.tensor([[1.0, 3.0, 2.0, 5.0]])
    # second differences: (2 - 3) - (3 - 1) = -3 and (5 - 2) - (2 - 3) = 4 -> 9 + 16
    assert float(lcr_penalty(costs)[0]) == pytest.approx(25.0)
    # increases 2, -1, 3 -> max(0, increase - 1)^2 = 1, 0, 4
    assert float(mono_penalty(costs)[0]) == pytest.approx(5.0)
    assert float(lcr_penalty(torch.tensor([[0.0, 1.0, 2.0, 3.0]]))[0]) == 0.0  # constant rate
    assert float(mono_penalty(torch.tensor([[3.0, 2.0, 1.0]]))[0]) == 0.0  # decreasing
    assert lcr_penalty(torch.ones(2, 2)).tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match="step_costs"):
        lcr_penalty(torch.ones(3))
    with pytest.raises(ValueError, match="step_costs"):
        mono_penalty(torch.ones(3))


def test_cost_network_forms() -> None:
    torch.manual_seed(0)
    states = torch.randn(16, 3)
    squared = CostNetwork(3, GCLConfig(form="squared"))
    assert squared(states).shape == (16,)
    assert bool((squared(states) >= 0).all())
    linear = CostNetwork(3, GCLConfig(form="linear"))
    with torch.no_grad():
        y = linear.features(states)
        assert torch.allclose(linear(states), y @ linear.readout.weight[0]
                              + linear.readout.bias[0])
    weighted = CostNetwork(3, GCLConfig(action_weight=2.0))
    weighted.load_state_dict(squared.state_dict())
    actions = torch.ones(16, 2)
    assert torch.allclose(weighted(states, actions), squared(states) + 4.0)


@pytest.mark.parametrize(("field", "value"), [("form", "cubic"), ("feature_dim", 0),
                                              ("learning_rate", 0.0), ("retained_rounds", 0),
                                              ("lcr", -1.0), ("demo_density", "kde")])
def test_config_errors(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        GCLConfig(**{field: value})  # type: ignore[arg-type]


def test_a_straddling_trajectory_gets_the_density_of_the_policies_that_produced_it() -> None:
    from mimetic.irl.gcl import schedule_log_densities

    generator = torch.Generator().manual_seed(0)
    steps = torch.randn(3, 12, generator=generator, dtype=torch.float64)  # 3 policies
    starts, lengths = torch.tensor([0, 5]), torch.tensor([5, 7])
    schedules = [[(0, 0)], [(0, 0), (1, 3)], [(1, 0), (2, 2), (0, 6)]]
    found = schedule_log_densities(steps, starts, lengths, schedules)
    for j, schedule in enumerate(schedules):
        for m in range(2):
            expected = 0.0
            for t in range(int(lengths[m])):  # brute force: the policy of step t
                policy = [k for k, s in schedule if s <= t][-1]
                expected += float(steps[policy, int(starts[m]) + t])
            assert float(found[j, m]) == pytest.approx(expected)
    # one policy throughout: the plain product of its densities (the unstraddled case)
    np.testing.assert_allclose(found[0], [steps[0, :5].sum(), steps[0, 5:].sum()])
    with pytest.raises(ValueError, match="schedules"):
        schedule_log_densities(steps, starts, lengths, [[(0, 1)]])
    with pytest.raises(ValueError, match="schedules"):
        schedule_log_densities(steps, starts, lengths, [[(0, 0), (1, 0)]])


def test_the_step_densities_of_a_schedule_are_zero_beyond_a_trajectory_end() -> None:
    from mimetic.irl.gcl import schedule_step_log_probs

    steps = torch.arange(10, dtype=torch.float64)[None].repeat(2, 1)
    steps[1] *= -1.0
    found = schedule_step_log_probs(steps, torch.tensor([0, 4]), torch.tensor([4, 6]),
                                    [[(0, 0), (1, 2)]])
    assert found.shape == (1, 2, 6)
    np.testing.assert_allclose(found[0], [[0, 1, -2, -3, 0, 0], [4, 5, -6, -7, -8, -9]])


def _prefix_log_q(sequences: np.ndarray, probabilities: np.ndarray) -> np.ndarray:
    """(M, T) log q(tau_{1:t}) of a state-independent policy over {-1, 0, 1}."""
    return np.cumsum(np.log(probabilities[sequences + 1]), axis=1)


def _step_costs(sequences: np.ndarray) -> np.ndarray:
    """(M, T) the chain's state costs along each action sequence."""
    out = np.zeros(sequences.shape)
    for m, actions in enumerate(sequences):
        state = 1
        for t, action in enumerate(actions):
            state = int(np.clip(state + action, 0, 3))
            out[m, t] = STATE_COST[state]
    return out


def test_per_step_log_partition_matches_the_enumerated_prefix_partitions() -> None:
    """log Z_t over the prefixes of length t, estimated from full trajectories of q with
    weights 1 / q(tau_{1:t}), matches the enumeration at every t; at t = T it is the
    trajectory-level estimate on the same draws, number for number."""
    from mimetic.irl.gcl import prefix_log_partition

    sequences, _ = _trajectories()
    step_costs = _step_costs(sequences)
    generator = np.random.default_rng(2)
    probabilities = np.array([0.5, 0.3, 0.2])
    draws = generator.choice(len(sequences), size=200_000,
                             p=np.exp(_log_q(sequences, probabilities)))
    prefix_log_q = _prefix_log_q(sequences, probabilities)[draws]
    costs = step_costs[draws]
    estimate = prefix_log_partition(torch.as_tensor(costs), torch.as_tensor(prefix_log_q))
    for t in range(STEPS):
        prefixes = {tuple(s[:t + 1]): c[:t + 1].sum() for s, c in zip(sequences, step_costs,
                                                                       strict=True)}
        exact = math.log(sum(math.exp(-c) for c in prefixes.values()))
        error = _standard_error(costs[:, :t + 1].sum(1), prefix_log_q[:, t])
        assert float(estimate[t]) == pytest.approx(exact, abs=4 * error), t
    whole = importance_log_partition(torch.as_tensor(costs.sum(1)),
                                     torch.as_tensor(prefix_log_q[:, -1]))
    assert float(estimate[-1]) == pytest.approx(float(whole), abs=1e-9)


def test_per_step_loss_against_a_hand_computation() -> None:
    from mimetic.irl.gcl import per_step_gcl_loss, prefix_importance_weights

    demo = torch.tensor([[1.0, 2.0]])
    samples = torch.tensor([[0.5, 1.0], [2.0, 0.0]])
    prefix_log_q = torch.tensor([[-1.0, -1.5], [-0.5, -2.0]])
    # t = 1: demo 1, log mean(exp(-0.5 + 1), exp(-2 + 0.5)); t = 2: demo 3,
    # log mean(exp(-1.5 + 1.5), exp(-2 + 2))
    z1 = math.log(np.mean([math.exp(0.5), math.exp(-1.5)]))
    z2 = math.log(np.mean([1.0, 1.0]))
    expected = ((1.0 + z1) + (3.0 + z2)) / 2
    assert float(per_step_gcl_loss(demo, samples, prefix_log_q)) == pytest.approx(expected)
    weights = prefix_importance_weights(samples, prefix_log_q)
    np.testing.assert_allclose(weights[:, 0], np.exp([0.5, -1.5]) / np.exp([0.5, -1.5]).sum(),
                               rtol=1e-6)
    np.testing.assert_allclose(weights[:, 1], [0.5, 0.5], rtol=1e-6)
    with pytest.raises(ValueError, match="demo_step_costs"):
        per_step_gcl_loss(demo[:, :1], samples, prefix_log_q)
    with pytest.raises(ValueError, match="shapes"):
        per_step_gcl_loss(demo, samples, prefix_log_q[:, :1])


def test_prefix_mixture_density_is_the_mixture_of_each_prefix() -> None:
    from mimetic.irl.gcl import prefix_mixture_log_density

    steps = torch.randn(2, 3, 4, generator=torch.Generator().manual_seed(3),
                        dtype=torch.float64)
    counts = torch.tensor([1.0, 3.0], dtype=torch.float64)
    found = prefix_mixture_log_density(steps, counts)
    prefixes = torch.cumsum(steps, -1).exp()
    expected = torch.log(0.25 * prefixes[0] + 0.75 * prefixes[1])
    assert torch.allclose(found, expected)
    # not the sum of per-step mixtures
    per_step = torch.log(0.25 * steps[0].exp() + 0.75 * steps[1].exp()).cumsum(-1)
    assert not torch.allclose(found[:, 1:], per_step[:, 1:])


def test_per_step_weights_keep_a_sample_where_trajectory_weights_collapse() -> None:
    """60 steps of a sampler whose per-step density ratio to the model varies a little
    (log-ratio noise 0.4 per step): the trajectory weights, products of 60 ratios, leave a
    few of 128 samples; the per-step weights keep far more, averaged over the steps."""
    from mimetic.irl.gcl import per_step_effective_sample_size, prefix_importance_weights

    generator = torch.Generator().manual_seed(4)
    step_costs = torch.zeros(128, 60)
    prefix_log_q = torch.cumsum(0.4 * torch.randn(128, 60, generator=generator), dim=1)
    trajectory = effective_sample_size(importance_weights(step_costs.sum(1),
                                                          prefix_log_q[:, -1])) / 128
    per_step = per_step_effective_sample_size(prefix_importance_weights(
        step_costs, prefix_log_q)) / 128
    assert trajectory < 0.1
    assert per_step > 3 * trajectory
    # with a constant ratio nothing collapses: every sample counts at every step
    flat = prefix_importance_weights(step_costs, torch.zeros(128, 60))
    assert per_step_effective_sample_size(flat) == pytest.approx(128.0)


def test_masked_regularisers_ignore_the_padding() -> None:
    costs = torch.tensor([[1.0, 3.0, 2.0, 5.0, 0.0, 0.0]])
    mask = torch.tensor([[True, True, True, True, False, False]])
    assert float(lcr_penalty(costs, mask)[0]) == pytest.approx(25.0)  # as unpadded
    assert float(lcr_penalty(costs)[0]) > 25.0  # the padding's drop would count
    padded = torch.tensor([[1.0, 3.0, 0.0, 9.0]])
    assert float(mono_penalty(padded, torch.tensor([[True, True, True, False]]))[0]) == 1.0
    assert float(mono_penalty(padded)[0]) == pytest.approx(1.0 + 64.0)
