"""Diffusion Policy (Chi et al. 2023, "Diffusion Policy: visuomotor policy learning via action
diffusion", RSS; IJRR 2024): a conditional denoising model of action chunks.

Symbols -> code:

* ``O_t = (o_{t-T_o+1} .. o_t)`` -> ``batch.observations`` (key -> ``(B, T_o, ...)``), encoded
  to the condition ``c`` ``(B, C)`` by :meth:`DiffusionPolicy.condition` (vectors scaled to
  ``[-1, 1]``, cameras through :class:`~mimetic.nn.encoders.KeypointEncoder`, all ``T_o``
  frames concatenated);
* ``A_t^0 = (a_t .. a_{t+T_p-1})`` -> ``batch.actions`` ``(B, T_p, A)``, scaled to ``[-1, 1]``
  with the training data's min/max (saved in the checkpoint);
* ``k`` ~ U{0 .. K-1}, ``eps`` ~ N(0, I), ``A_t^k = sqrt(alpha_bar_k) A_t^0 +
  sqrt(1 - alpha_bar_k) eps`` (:func:`~mimetic.policies.diffusion.schedulers.add_noise`);
* the loss (the paper's eq. 5): ``L = MSE(eps, eps_theta(O_t, A_t^k, k))``;
* sampling: ``A_t^K ~ N(0, I)`` denoised by DDPM, DDIM or DPM-Solver++
  (:func:`~mimetic.policies.diffusion.schedulers.denoise`).

Receding horizon, with the queue inside the policy::

    step:        t    t+1  ...  t+T_a-1 | t+T_a ...
    observe:  O_t (T_o frames)          | O_{t+T_a}
    predict:  a_t  a_{t+1} ... a_{t+T_p-1}
    execute:  a_t  ...  a_{t+T_a-1}      | replan

Differences from the paper's code, on purpose: a chunk starts at the current step (the paper
also predicts, and discards, the ``T_o - 1`` past actions); windows past an episode's end
repeat its last action (as the paper's) and the loss covers them (as the paper's).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from mimetic.data.normalization import NormalizationStats
from mimetic.data.windows import WindowBatch, WindowSpec
from mimetic.nn.encoders import KeypointEncoder
from mimetic.nn.init import initialize, untouched_global_generator
from mimetic.nn.random import Generators, episode_generators, normal
from mimetic.policies.base import BuiltFromData, EpisodeSeed, PolicySpec, batch_of_one, episode_rows
from mimetic.policies.diffusion.configuration import DiffusionConfig
from mimetic.policies.diffusion.networks import ConditionalUnet1D, MLPDenoiser
from mimetic.policies.diffusion.schedulers import (
    Sampler,
    add_noise,
    cumulative_alphas,
    denoise,
    squared_cosine_betas,
)

TRACE_MAX_BATCH = 16
"""Largest batch sampled through a TorchScript trace (larger ones run the eager network)."""
TRACE_AFTER = 3
"""A batch size is traced on its third sampling (see ``_sampling_denoiser``)."""


class RangeScaler(nn.Module):
    """``x -> 2 (x - min) / (max - min) - 1`` and back, with the statistics as buffers; a
    dimension whose range is below ``eps`` maps to 0 (a constant input carries nothing)."""

    low: torch.Tensor
    span: torch.Tensor

    def __init__(self, low: np.ndarray, high: np.ndarray, eps: float = 1e-6) -> None:
        super().__init__()
        low = np.asarray(low, dtype=np.float64).reshape(-1)
        span = np.asarray(high, dtype=np.float64).reshape(-1) - low
        constant = span < eps
        low = np.where(constant, low - 1.0, low)  # maps the constant value to 0
        span = np.where(constant, 2.0, span)
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32), persistent=False)
        self.register_buffer("span", torch.as_tensor(span, dtype=torch.float32),
                             persistent=False)

    def forward(self, values: torch.Tensor) -> torch.Tensor:
        return 2.0 * (values.float() - self.low) / self.span - 1.0

    def inverse(self, values: torch.Tensor) -> torch.Tensor:
        return (values + 1.0) / 2.0 * self.span + self.low


def diffusion_loss(denoiser: nn.Module, actions: torch.Tensor, condition: torch.Tensor,
                   alpha_bar: torch.Tensor, generator: torch.Generator | None
                   ) -> torch.Tensor:
    """``E_{k, eps} ||eps - eps_theta(A^k, k, c)||^2`` (mean over elements) for normalised
    chunks ``actions`` ``(B, T_p, A)`` and conditions ``(B, C)``; ``k`` and ``eps`` are
    drawn from ``generator``."""
    batch = actions.shape[0]
    steps = torch.randint(0, int(alpha_bar.shape[0]), (batch,), generator=generator,
                          device=actions.device)
    noise = torch.randn(actions.shape, generator=generator, device=actions.device)
    noisy = add_noise(actions, noise, steps, alpha_bar)
    return nn.functional.mse_loss(denoiser(noisy, steps, condition), noise)


class DiffusionPolicy(BuiltFromData, nn.Module):
    """Observation encoder + noise-prediction network + schedule; the policy interface.

    Args:
        config: horizons, network, schedule and sampler.
        spec: observation keys and shapes, the (continuous) action shape.
        stats: normalisation statistics of the training data (min/max of every vector key and
            of the actions).
    """

    name = "diffusion"
    config_type = DiffusionConfig

    alpha_bar: torch.Tensor

    def __init__(self, config: DiffusionConfig, spec: PolicySpec,
                 stats: NormalizationStats) -> None:
        super().__init__()
        if spec.action_kind != "continuous":
            raise ValueError("action_kind: Diffusion Policy denoises continuous actions; use "
                             "BC with a categorical head for action ids")
        self.config, self.spec, self.stats = config, spec, stats
        self.shapes = dict(spec.observation_shapes)
        self.image_keys = spec.image_keys()
        self.vector_keys = sorted(k for k in self.shapes if k not in self.image_keys)
        self.scalers = nn.ModuleDict({
            key: RangeScaler(stats.stats_of(key)["min"], stats.stats_of(key)["max"])
            for key in self.vector_keys})
        self.action_scaler = RangeScaler(stats.stats_of("actions")["min"],
                                         stats.stats_of("actions")["max"])
        self.action_dim = int(np.prod(spec.action_shape, dtype=int))
        self.register_buffer("alpha_bar", cumulative_alphas(squared_cosine_betas(
            config.train_steps)), persistent=False)
        keypoints, strides = config.keypoints, config.conv_strides  # cameras only
        with untouched_global_generator():
            self.cameras = nn.ModuleDict({
                key: KeypointEncoder(self.shapes[key], keypoints, strides)
                for key in self.image_keys})
            frame = sum(int(self.shapes[k][0]) for k in self.vector_keys) + sum(
                2 * keypoints for _ in self.image_keys)
            width = frame * config.observation_horizon
            self.denoiser: nn.Module = (
                ConditionalUnet1D(self.action_dim, width, config.down_dims, config.kernel_size,
                                  config.groups, config.step_embedding)
                if config.denoiser == "unet" else
                MLPDenoiser(self.action_dim, config.prediction_horizon, width,
                            config.mlp_hidden, config.step_embedding))
        self.sampler: Sampler = config.sampler
        self.inference_steps = config.inference_steps
        self._generator = torch.Generator()
        self.__dict__["_traced"] = {}  # batch size -> trace; not a sub-module, not saved
        self.reset()

    @property
    def window(self) -> WindowSpec:
        """The windows it trains on: ``T_o`` observations, ``T_p`` actions."""
        return self.window_for(self.config)

    @classmethod
    def window_for(cls, config: DiffusionConfig) -> WindowSpec:
        """``T_o`` observations and ``T_p`` actions per window."""
        return WindowSpec(config.observation_horizon, config.prediction_horizon)

    @property
    def action_shape(self) -> tuple[int, ...]:
        return self.spec.action_shape

    def initialize(self, generator: torch.Generator) -> DiffusionPolicy:
        """Draw fresh weights from ``generator``."""
        initialize(self.cameras, generator)
        initialize(self.denoiser, generator)
        return self

    def set_sampler(self, sampler: Sampler, steps: int | None = None) -> DiffusionPolicy:
        """Sample chunks with ``sampler`` and ``steps`` denoising steps from now on (the same
        trained network serves DDPM, DDIM and DPM-Solver++); ``steps`` defaults to the
        config's ``inference_steps`` (DDPM with ``K`` steps is the full ancestral chain)."""
        steps = steps or self.config.inference_steps
        if sampler not in ("ddpm", "ddim", "dpm-solver++"):
            raise ValueError(f"sampler: expected 'ddpm', 'ddim' or 'dpm-solver++', got "
                             f"{sampler!r}")
        if not 1 <= steps <= self.config.train_steps:
            raise ValueError(f"steps: expected 1 .. {self.config.train_steps}, got {steps}")
        self.sampler, self.inference_steps = sampler, steps
        for queue in self._queues:
            queue.clear()
        return self

    def train(self, mode: bool = True) -> DiffusionPolicy:
        self.__dict__["_traced"] = {}  # rebuilt lazily for the next sampling
        self.__dict__["_trace_uses"] = {}
        return super().train(mode)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_traced"] = {}  # a TorchScript trace does not pickle; it is rebuilt
        return state

    def _sampling_denoiser(self, sample: torch.Tensor, steps: torch.Tensor,
                           condition: torch.Tensor) -> Any:
        """The denoiser, or (in evaluation mode, with ``trace_sampling``) its trace for this
        batch size, which shares the parameters (so EMA updates and loaded weights reach it).

        A trace removes Python's per-operation overhead, which dominates small batches (a
        batch of one: ~3x faster); from :data:`TRACE_MAX_BATCH` rows on the arithmetic
        dominates and the eager network is as fast. Tracing costs about a second, so a batch
        size is traced only once it has been sampled :data:`TRACE_AFTER` times (episodes
        leaving a batch pass through many sizes once). Trace and eager network give the same
        numbers."""
        if self.training or not self.config.trace_sampling:
            return self.denoiser
        batch = int(sample.shape[0])
        if batch > TRACE_MAX_BATCH:
            return self.denoiser
        traces = self.__dict__["_traced"]
        if batch not in traces:
            uses = self.__dict__.setdefault("_trace_uses", {})
            uses[batch] = uses.get(batch, 0) + 1
            if uses[batch] < TRACE_AFTER:
                return self.denoiser
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.13 (pinned)
                traces[batch] = torch.jit.trace(
                    self.denoiser, (sample, steps, condition), check_trace=False)
        return traces[batch]

    # --------------------------------------------------------------------------- network
    def condition(self, observations: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """``c`` ``(B, C)`` from raw observations, key -> ``(B, T_o, ...)`` (images uint8,
        vectors in data units)."""
        parts = []
        for key in self.image_keys:
            images = observations[key]
            batch, frames = images.shape[:2]
            parts.append(self.cameras[key](images.reshape(batch * frames, *images.shape[2:]))
                         .reshape(batch, frames, -1))
        for key in self.vector_keys:
            parts.append(self.scalers[key](observations[key]))
        return torch.cat(parts, dim=-1).flatten(1)

    def loss(self, batch: WindowBatch, generator: torch.Generator | None = None
             ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The denoising loss on a batch of windows (tensors, :meth:`WindowBatch.to_torch`);
        the steps ``k`` and the noise are drawn from ``generator``."""
        try:
            observations = {key: batch.observations[key] for key in self.shapes}
        except KeyError as error:
            raise KeyError(f"batch: missing observation key {error}; the policy is built for "
                           f"{sorted(self.shapes)}") from None
        horizon = self.config.observation_horizon
        if observations[next(iter(self.shapes))].shape[1] != horizon or \
                batch.actions.shape[1] != self.config.prediction_horizon:
            raise ValueError(f"batch: expected windows of {horizon} observations and "
                             f"{self.config.prediction_horizon} actions (policy.window), got "
                             f"{observations[next(iter(self.shapes))].shape[1]} and "
                             f"{batch.actions.shape[1]}")
        actions = batch.actions.reshape(*batch.actions.shape[:2], self.action_dim)
        loss = diffusion_loss(self.denoiser, self.action_scaler(actions),
                              self.condition(observations), self.alpha_bar, generator)
        return loss, {"loss": loss.detach()}

    @torch.no_grad()
    def sample_chunks(self, observations: Mapping[str, torch.Tensor],
                      generator: Generators = None) -> torch.Tensor:
        """Action chunks ``(B, T_p, *action_shape)`` in data units for raw observation
        histories (key -> ``(B, T_o, ...)`` tensors), denoised from ``x_K`` drawn from
        ``generator`` (or row ``i`` from ``generator[i]``) by the current sampler."""
        condition = self.condition(observations)
        batch = condition.shape[0]
        noise = normal((batch, self.config.prediction_horizon, self.action_dim), generator,
                       condition.device)

        first = torch.zeros(batch, dtype=torch.long, device=condition.device)
        denoiser = self._sampling_denoiser(noise, first, condition)

        def predict(sample: torch.Tensor, step: int) -> torch.Tensor:
            steps = torch.full((batch,), step, dtype=torch.long, device=condition.device)
            return denoiser(sample, steps, condition)

        clip = self.config.clip_sample or None
        chunks = denoise(predict, noise, self.alpha_bar, self.sampler, self.inference_steps,
                         generator, clip)
        chunks = self.action_scaler.inverse(chunks)
        return chunks.reshape(batch, self.config.prediction_horizon, *self.spec.action_shape)

    # ------------------------------------------------------------------------- interface
    @torch.no_grad()
    def act_batch(self, observations: Mapping[str, np.ndarray] | np.ndarray,
                  episodes: Sequence[int] | None = None) -> np.ndarray:
        """``(B, *action_shape)``: for each row (of episode ``episodes[j]``) the next action of
        its episode's current chunk. The rows whose queue is empty get new chunks in one
        batched denoising, each from its episode's generator (see :meth:`reset`); the first
        observation of an episode stands in for the ``T_o - 1`` before it (as the training
        windows do)."""
        obs = observations if isinstance(observations, Mapping) else {"obs": observations}
        checked, batch = self.spec.check_batch(obs)
        rows = episode_rows(episodes, batch, len(self._queues))
        horizon = self.config.observation_horizon
        for j, episode in enumerate(rows):
            frame = {key: value[j] for key, value in checked.items()}
            history = self._histories[episode]
            if not history:
                history.extend([frame] * horizon)
            else:
                history.append(frame)
        need = [j for j, episode in enumerate(rows) if not self._queues[episode]]
        if need:
            device = self.alpha_bar.device
            generators = [self._generators[rows[j]] for j in need]
            padded = list(need)
            if self.config.trace_sampling and not self.training and \
                    1 < len(need) <= TRACE_MAX_BATCH:
                # a trace per batch size: pad to a power of two (rows of a throwaway stream)
                # so that episodes leaving the batch do not trace every size from 16 down
                size = 1 << (len(need) - 1).bit_length()
                padded += [need[0]] * (size - len(need))
                generators += [torch.Generator() for _ in range(size - len(need))]
            inputs = {key: torch.from_numpy(np.stack([
                np.stack([h[key] for h in self._histories[rows[j]]]) for j in padded])
                ).to(device) for key in self.shapes}
            chunks = self.sample_chunks(inputs, generators)[:len(need)]
            chunks_np = chunks.cpu().numpy().astype(np.float64)
            for j, chunk in zip(need, chunks_np, strict=True):
                self._queues[rows[j]].extend(chunk[: self.config.action_horizon])
        return np.stack([self._queues[episode].popleft() for episode in rows])

    def act(self, observation: Mapping[str, np.ndarray] | np.ndarray) -> np.ndarray:
        """The next action of episode 0's current chunk (:meth:`act_batch` of one row)."""
        return self.act_batch(batch_of_one(observation), [0])[0]

    def reset(self, n: int = 1, generators: Sequence[EpisodeSeed] | None = None, *,
              seed: int | None = None) -> None:
        """Start ``n`` episodes: action queues and observation histories are cleared;
        episode ``i`` samples its chunks from a generator seeded by ``generators[i]``
        (``seed``: the one episode's). Without either, every episode draws from the policy's
        own generator, continuing its stream."""
        if seed is not None:
            if n != 1 or generators is not None:
                raise ValueError("seed: one episode's seed; pass generators= for n episodes")
            self._generator.manual_seed(int(seed))
        horizon = self.config.observation_horizon
        self._histories: list[deque[dict[str, np.ndarray]]] = [
            deque(maxlen=horizon) for _ in range(n)]
        self._queues: list[deque[np.ndarray]] = [deque() for _ in range(n)]
        self._generators = episode_generators(n, generators, self._generator)
