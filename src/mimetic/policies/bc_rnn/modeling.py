"""BC-RNN: ``L(theta) = -E [log pi_theta(a_t | o_{t-T_o+1} ... o_t)]``, behaviour cloning
through a recurrent encoder over the last ``T_o`` observations (the BC-RNN baseline of
Mandlekar et al. 2021, "What matters in learning from offline human demonstrations for robot
manipulation", CoRL: an LSTM over a sequence of 10 with a GMM head).

Each observation is encoded by BC's :class:`~mimetic.nn.encoders.ObservationEncoder`
(vectors standardised with the training data's statistics, cameras by spatial-softmax
keypoints), the LSTM reads the ``T_o`` encodings in order, and BC's head reads its last
output. It trains on windows of ``T_o`` observations and the current action (the history
before an episode's start is its first observation repeated, as
:class:`~mimetic.data.windows.SequenceWindows` pads), and acts the same way: each episode
keeps its last ``T_o`` observations, padded at its start, and the LSTM reads them afresh
at every step, so acting matches training exactly. robomimic trains the LSTM on sequences
with a loss at every step and carries its hidden state between steps; reading a sliding
window with the loss on its last step is the variant here (stated in docs/training.md).

Symbols: ``o`` -> ``batch.observations`` (key -> ``(B, T_o, ...)``), ``a_t`` ->
``batch.actions[:, 0]``, ``t`` -> ``batch.steps``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from mimetic.data.normalization import NormalizationStats
from mimetic.data.windows import WindowBatch, WindowSpec
from mimetic.nn.encoders import ObservationEncoder
from mimetic.nn.init import initialize, untouched_global_generator
from mimetic.nn.random import episode_generators
from mimetic.policies.base import BuiltFromData, EpisodeSeed, PolicySpec, batch_of_one, episode_rows
from mimetic.policies.bc.modeling import (
    action_head,
    action_output,
    head_actions,
    observation_standardizers,
)
from mimetic.policies.bc_rnn.configuration import BCRNNConfig


class BCRNNPolicy(BuiltFromData, nn.Module):
    """Encoder, LSTM and head with the normalisation statistics; the policy interface.

    Args:
        config: the network settings.
        spec: observation keys and shapes, action shape, the longest episode ``T``.
        stats: normalisation statistics of the training data.
    """

    name: ClassVar[str] = "bc-rnn"
    config_type: ClassVar[type] = BCRNNConfig

    @classmethod
    def window_for(cls, config: BCRNNConfig) -> WindowSpec:
        """``T_o`` observations and the current action per window."""
        return WindowSpec(observation_horizon=config.sequence_length, action_horizon=1)

    @classmethod
    def discrete_actions(cls, config: BCRNNConfig) -> bool:
        return config.network.head == "categorical"

    def __init__(self, config: BCRNNConfig, spec: PolicySpec,
                 stats: NormalizationStats) -> None:
        super().__init__()
        network = config.network
        self.action_standardizer, size = action_output(network, spec, stats, "network.head")
        self.config, self.spec, self.stats = config, spec, stats
        self.shapes = dict(spec.observation_shapes)
        self.image_keys, self.vector_keys, self.standardizers = observation_standardizers(
            spec, stats)
        with untouched_global_generator():
            self.encoder = ObservationEncoder(self.shapes, network.hidden, network.features,
                                              network.keypoints,
                                              extra_inputs=1 if network.time_input else 0,
                                              strides=network.conv_strides)
            self.rnn = nn.LSTM(network.features, config.rnn_hidden, config.rnn_layers,
                               batch_first=True)
            self.head = action_head(network, config.rnn_hidden, size)
        self._generator = torch.Generator()
        self.reset()

    @property
    def window(self) -> WindowSpec:
        return self.window_for(self.config)

    @property
    def horizon(self) -> int:
        return max(self.spec.horizon, 1)

    @property
    def action_shape(self) -> tuple[int, ...]:
        return self.spec.action_shape

    def initialize(self, generator: torch.Generator) -> BCRNNPolicy:
        """Draw fresh weights from ``generator`` (torch's default distributions)."""
        for module in (self.encoder, self.rnn, self.head):
            initialize(module, generator)
        return self

    # --------------------------------------------------------------------------- network
    def _features(self, observations: Mapping[str, torch.Tensor],
                  steps: torch.Tensor | None) -> torch.Tensor:
        """``observations``: key -> ``(B, T_o, ...)`` raw tensors; ``steps``: ``(B,)`` the
        current step. Returns the LSTM's last output ``(B, rnn_hidden)``."""
        return sequence_features(self.encoder, self.rnn, self.standardizers, self.image_keys,
                                 self.vector_keys, observations, steps,
                                 self.horizon if self.config.network.time_input else None)

    def loss(self, batch: WindowBatch, generator: torch.Generator | None = None
             ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Negative log-likelihood (or MSE) of each window's current action given its
        ``T_o`` observations; ``batch`` holds tensors."""
        del generator
        try:
            observations = {key: batch.observations[key] for key in self.shapes}
        except KeyError as error:
            raise KeyError(f"batch: missing observation key {error}; the policy is built for "
                           f"{sorted(self.shapes)}") from None
        length = int(observations[next(iter(self.shapes))].shape[1])
        if length != self.config.sequence_length:
            raise ValueError(f"batch: expected windows of {self.config.sequence_length} "
                             f"observations (sequence_length), got {length}")
        actions = batch.actions[:, 0]
        if self.action_standardizer is None:
            target = actions.reshape(-1).long()
        else:
            target = self.action_standardizer.forward(actions.reshape(actions.shape[0], -1))
        loss = self.head.loss(self._features(observations, batch.steps), target)  # type: ignore[operator]
        return loss, {"loss": loss.detach()}

    # ------------------------------------------------------------------------- interface
    @torch.no_grad()
    def act_batch(self, observations: Mapping[str, np.ndarray] | np.ndarray,
                  episodes: Sequence[int] | None = None, deterministic: bool = True
                  ) -> np.ndarray:
        """``(B, *action_shape)`` actions for a batch of current observations, row ``j`` of
        episode ``episodes[j]``; each episode's history (its last ``T_o`` observations,
        padded at its start with its first) advances by one."""
        obs = observations if isinstance(observations, Mapping) else {"obs": observations}
        device: torch.device = self.head.linear.weight.device  # type: ignore[union-attr,assignment]
        checked, batch = self.spec.check_batch(obs)
        rows = episode_rows(episodes, batch, len(self._t))
        stacked = self._history.advance(checked, rows)
        inputs = {k: torch.from_numpy(v).to(device) for k, v in stacked.items()}
        steps = (torch.from_numpy(self._t[rows]).to(device)
                 if self.config.network.time_input else None)
        features = self._features(inputs, steps)
        self._t[rows] += 1
        return head_actions(self.head, self.action_standardizer, features, deterministic,
                            [self._generators[e] for e in rows], self.spec.action_shape)

    def act(self, observation: Mapping[str, np.ndarray] | np.ndarray,
            deterministic: bool = True) -> np.ndarray:
        """One action for one observation of episode 0; its history advances."""
        return self.act_batch(batch_of_one(observation), [0], deterministic)[0]

    def reset(self, n: int = 1, generators: Sequence[EpisodeSeed] | None = None, *,
              seed: int | None = None) -> None:
        """Start ``n`` episodes: histories and step counters restart; episode ``i`` samples
        from a generator seeded by ``generators[i]`` (``seed``: the one episode's)."""
        if seed is not None:
            if n != 1 or generators is not None:
                raise ValueError("seed: one episode's seed; pass generators= for n episodes")
            self._generator.manual_seed(int(seed))
        self._t = np.zeros(n, dtype=np.int64)
        self._history = ObservationHistory(n, self.config.sequence_length)
        self._generators = episode_generators(n, generators, self._generator)


def sequence_features(encoder: nn.Module, rnn: nn.Module | None,
                      standardizers: nn.ModuleDict, image_keys: Sequence[str],
                      vector_keys: Sequence[str], observations: Mapping[str, torch.Tensor],
                      steps: torch.Tensor | None, horizon: int | None) -> torch.Tensor:
    """Encode every observation of ``T_o``-long windows (key -> ``(B, T_o, ...)`` raw
    tensors: vectors standardised, cameras as they are) with ``encoder`` and read the
    encodings in order with ``rnn``, returning its last output ``(B, width)``; without an
    ``rnn`` (``T_o = 1``) the one encoding. ``horizon`` set: the step of each observation
    over ``horizon`` is an extra input (``steps`` ``(B,)``: each window's current step)."""
    first = observations[next(iter([*image_keys, *vector_keys]))]
    batch, length = int(first.shape[0]), int(first.shape[1])
    inputs = {key: observations[key].reshape(batch * length, *observations[key].shape[2:])
              for key in image_keys}
    for key in vector_keys:
        inputs[key] = standardizers[key].forward(observations[key].reshape(batch * length, -1))
    extra = None
    if horizon is not None:
        if steps is None:
            raise ValueError("steps: a time-input policy needs the step of each sample")
        offsets = torch.arange(length - 1, -1, -1, device=steps.device)
        history = torch.clamp(steps.to(torch.float32)[:, None] - offsets, min=0)
        extra = history.reshape(-1, 1) / horizon
    encoded = encoder(inputs, extra).reshape(batch, length, -1)
    if rnn is None:
        if length != 1:
            raise ValueError(f"observations: a policy without history reads windows of one "
                             f"observation, got {length}")
        return encoded[:, 0]
    output, _ = rnn(encoded)
    return output[:, -1]


class ObservationHistory:
    """The last ``length`` observations of each of ``n`` episodes, padded at an episode's
    start with its first observation (as :class:`~mimetic.data.windows.SequenceWindows` pads
    the windows a history policy trains on)."""

    def __init__(self, n: int, length: int) -> None:
        self.length = int(length)
        self._episodes: list[dict[str, list[np.ndarray]]] = [{} for _ in range(n)]

    def advance(self, observations: Mapping[str, np.ndarray], rows: Sequence[int] | np.ndarray,
                commit: bool = True) -> dict[str, np.ndarray]:
        """Append row ``j`` of every key to episode ``rows[j]``'s history; returns key ->
        ``(B, length, ...)``, each row's history ending with this observation
        (``commit=False``: the histories as they would be, left unchanged)."""
        stacked: dict[str, np.ndarray] = {}
        for key, values in observations.items():
            windows = []
            for j, episode in enumerate(rows):
                history = self._episodes[int(episode)].setdefault(key, [])
                if not commit:
                    history = list(history)
                if not history:  # the episode's first step: pad with it
                    history.extend([np.array(values[j])] * (self.length - 1))
                history.append(np.array(values[j]))
                del history[:-self.length]
                windows.append(np.stack(history))
            stacked[key] = np.stack(windows)
        return stacked
