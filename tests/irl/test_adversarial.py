"""GAIL's and AIRL's discriminator math: the shaped reward's form, the logits, the rewards."""

from __future__ import annotations

import math

import pytest
import torch

from mimetic.irl.adversarial import (
    AdversarialConfig,
    AIRLRewardNetwork,
    DiscriminatorNetwork,
    airl_logits,
    airl_shaped_reward,
    discriminator_accuracy,
    discriminator_loss,
    gail_reward,
)


def test_airl_shaped_reward_form() -> None:
    g = torch.tensor([1.0, 2.0])
    h = torch.tensor([0.5, -1.0])
    h_next = torch.tensor([3.0, 4.0])
    f = airl_shaped_reward(g, h, h_next, 0.9, torch.tensor([False, True]))
    # f = g + gamma (1 - done) h(s') - h(s); the potential of a terminal s' is dropped
    assert f.tolist() == pytest.approx([1.0 + 0.9 * 3.0 - 0.5, 2.0 + 1.0])


def test_shaping_telescopes_along_a_trajectory() -> None:
    """sum_t gamma^t f_t = sum_t gamma^t g_t + gamma^T h(s_T) - h(s_0): the shaping term
    changes returns by a start-state constant only (Ng et al. 1999)."""
    generator = torch.Generator().manual_seed(0)
    steps, gamma = 7, 0.95
    g = torch.randn(steps, generator=generator)
    potentials = torch.randn(steps + 1, generator=generator)
    f = airl_shaped_reward(g, potentials[:-1], potentials[1:], gamma, torch.zeros(steps))
    discounts = gamma ** torch.arange(steps, dtype=torch.float32)
    left = float((discounts * f).sum())
    right = float((discounts * g).sum() + gamma ** steps * potentials[-1] - potentials[0])
    assert left == pytest.approx(right, abs=1e-5)


def test_airl_logits_give_the_papers_discriminator() -> None:
    f = torch.tensor([0.3, -1.2])
    log_pi = torch.tensor([-0.7, 0.4])
    d = torch.sigmoid(airl_logits(f, log_pi))
    expected = torch.exp(f) / (torch.exp(f) + torch.exp(log_pi))
    assert torch.allclose(d, expected)


def test_gail_reward_is_minus_log_one_minus_d() -> None:
    logits = torch.tensor([-3.0, 0.0, 2.5])
    expected = -torch.log(1 - torch.sigmoid(logits))
    assert torch.allclose(gail_reward(logits), expected, atol=1e-6)


def test_discriminator_loss_and_accuracy() -> None:
    zeros = torch.zeros(5)
    assert float(discriminator_loss(zeros, zeros)) == pytest.approx(2 * math.log(2))
    assert discriminator_accuracy(torch.ones(4), -torch.ones(4)) == 1.0
    assert discriminator_accuracy(-torch.ones(4), torch.ones(4)) == 0.0


def test_networks() -> None:
    torch.manual_seed(0)
    config = AdversarialConfig(hidden=(8,))
    states, actions = torch.randn(6, 3), torch.randn(6, 2)
    assert DiscriminatorNetwork(3, 2, config)(states, actions).shape == (6,)
    airl = AIRLRewardNetwork(3, 2, config, gamma=0.9)
    assert torch.allclose(airl.reward(states, actions), airl.reward(states, -actions))
    both = AIRLRewardNetwork(3, 2, AdversarialConfig(hidden=(8,), state_only=False), 0.9)
    assert not torch.allclose(both.reward(states, actions), both.reward(states, -actions))
    with pytest.raises(ValueError, match="actions"):
        both.reward(states)
    done = torch.ones(6)
    expected = airl.reward(states, actions) - airl.potential(states)
    assert torch.allclose(airl.shaped(states, actions, states + 1, done), expected)
    with pytest.raises(ValueError, match="gamma"):
        AIRLRewardNetwork(3, 2, config, gamma=0.0)


@pytest.mark.parametrize(("field", "value"), [("hidden", ()), ("learning_rate", -1.0),
                                              ("batch_size", 0), ("weight_decay", -0.1)])
def test_config_errors(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        AdversarialConfig(**{field: value})  # type: ignore[arg-type]
