"""The small policy interface every mimetic policy implements.

``act(obs) -> action`` chooses an action for one observation, ``reset()`` starts a new episode
(clearing step counters, observation histories or action-chunk queues, which live inside the
policy). Trainable policies add ``loss(batch) -> (loss, metrics)``. Distributed training and
logging stay outside the policy.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Policy(Protocol):
    """Anything that acts in an environment, one observation at a time."""

    def act(self, observation: Any) -> Any:
        """Return the action for ``observation`` at the current step of the episode."""
        ...

    def reset(self, *, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` re-seeds the policy's own random generator."""
        ...


@runtime_checkable
class TrainablePolicy(Policy, Protocol):
    """A policy learned by gradient descent on a loss."""

    def loss(self, batch: Any) -> tuple[Any, dict[str, float]]:
        """Return ``(loss, metrics)`` for a batch of training data."""
        ...
