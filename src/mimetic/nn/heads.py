"""Action heads (torch): each maps features to an action distribution, with the loss of the
behaviour cloning (Pomerleau 1989), ``L(theta) = -E_(s,a)~D [log pi_theta(a|s)]``.

* :class:`DeterministicHead` -- mean squared error (the Gaussian NLL with fixed variance);
* :class:`GaussianHead` -- diagonal Gaussian, negative log-likelihood;
* :class:`GMMHead` -- a mixture of diagonal Gaussians (multimodal demonstrations);
* :class:`CategoricalHead` -- discrete actions, cross-entropy.

Each has ``loss(features, actions) -> scalar`` and ``act(features, deterministic,
generator) -> actions``; sampling draws from the caller's ``torch.Generator`` (or one per
row, :mod:`mimetic.nn.random`), never from torch's global one.
"""

from __future__ import annotations

import torch
from torch import distributions as D
from torch import nn

from mimetic.nn.random import Generators, categorical, normal


class DeterministicHead(nn.Module):
    def __init__(self, in_dim: int, action_dim: int) -> None:
        super().__init__()
        self.linear = nn.Linear(in_dim, action_dim)

    def loss(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return ((self.linear(features) - actions) ** 2).sum(-1).mean()

    def act(self, features: torch.Tensor, deterministic: bool = True,
            generator: Generators = None) -> torch.Tensor:
        return self.linear(features)


class GaussianHead(nn.Module):
    def __init__(self, in_dim: int, action_dim: int, min_std: float = 1e-3) -> None:
        super().__init__()
        self.linear = nn.Linear(in_dim, 2 * action_dim)
        self.min_std = min_std

    def distribution(self, features: torch.Tensor) -> D.Distribution:
        mean, raw = self.linear(features).chunk(2, dim=-1)
        std = nn.functional.softplus(raw) + self.min_std
        return D.Independent(D.Normal(mean, std), 1)

    def loss(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return -self.distribution(features).log_prob(actions).mean()

    def act(self, features: torch.Tensor, deterministic: bool = True,
            generator: Generators = None) -> torch.Tensor:
        dist = self.distribution(features)
        if deterministic:
            return dist.mean
        noise = normal(dist.mean.shape, generator, features.device, dist.mean.dtype)
        return dist.mean + dist.stddev * noise


class GMMHead(nn.Module):
    def __init__(self, in_dim: int, action_dim: int, modes: int = 5,
                 min_std: float = 1e-3) -> None:
        super().__init__()
        self.modes, self.action_dim, self.min_std = modes, action_dim, min_std
        self.linear = nn.Linear(in_dim, modes * (1 + 2 * action_dim))

    def distribution(self, features: torch.Tensor) -> D.Distribution:
        out = self.linear(features)
        logits = out[..., : self.modes]
        rest = out[..., self.modes:].reshape(*out.shape[:-1], self.modes, 2 * self.action_dim)
        mean, raw = rest.chunk(2, dim=-1)
        std = nn.functional.softplus(raw) + self.min_std
        return D.MixtureSameFamily(D.Categorical(logits=logits),
                                   D.Independent(D.Normal(mean, std), 1))

    def loss(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return -self.distribution(features).log_prob(actions).mean()

    def act(self, features: torch.Tensor, deterministic: bool = True,
            generator: Generators = None) -> torch.Tensor:
        dist = self.distribution(features)
        logits = dist.mixture_distribution.logits  # type: ignore[attr-defined]
        components = dist.component_distribution  # type: ignore[attr-defined]
        rows = torch.arange(logits.shape[0], device=features.device)
        if deterministic:
            # the mean of the most likely mode (the mixture mean can fall between modes)
            return components.mean[rows, logits.argmax(-1)]
        if isinstance(generator, torch.Generator) or generator is None:
            mode = categorical(torch.softmax(logits, -1), generator)
            mean, std = components.mean[rows, mode], components.stddev[rows, mode]
            return mean + std * normal(mean.shape, generator, features.device, mean.dtype)
        # one generator per row: each row draws its mode, then its noise, from its own
        # generator (the order a batch of one uses), so a row's sample ignores its neighbours
        probabilities = torch.softmax(logits, -1)
        out = []
        for index, row_generator in enumerate(generator):
            mode = categorical(probabilities[index:index + 1], row_generator)
            mean = components.mean[index:index + 1, mode[0]]
            std = components.stddev[index:index + 1, mode[0]]
            out.append(mean + std * normal(mean.shape, row_generator, features.device,
                                           mean.dtype))
        return torch.cat(out) if out else components.mean[:, 0]


class CategoricalHead(nn.Module):
    def __init__(self, in_dim: int, num_actions: int) -> None:
        super().__init__()
        self.linear = nn.Linear(in_dim, num_actions)

    def loss(self, features: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return nn.functional.cross_entropy(self.linear(features), actions.long().reshape(-1))

    def act(self, features: torch.Tensor, deterministic: bool = True,
            generator: Generators = None) -> torch.Tensor:
        logits = self.linear(features)
        if deterministic:
            return logits.argmax(-1)
        return categorical(torch.softmax(logits, -1), generator)
