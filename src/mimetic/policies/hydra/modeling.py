"""The HYDRA policy (Belkhale, Cui & Sadigh 2023, "HYDRA: hybrid robot actions for imitation
learning", CoRL): one shared observation encoder and three heads,

* ``pi^M(m | s)``: the mode, Bernoulli (``m = 0`` waypoint, ``m = 1`` dense);
* ``pi^W(w | s)``: the waypoint ``w = (x, y, z, rx, ry, rz, gripper_state)``, Gaussian or GMM;
* ``pi^A(a | s)``: the dense action ``a = (dx, dy, dz, drx, dry, drz, close_gripper)``,
  Gaussian or GMM;

all reading the last ``T_o`` observations (``HydraConfig.history``, 10 by default: the
paper's policy is history-conditioned; its code builds on robomimic's BC-RNN, whose trunk is
used here: the shared encoder encodes each observation, an LSTM reads the encodings in order,
the heads read its last output; ``history = 1`` is the single-observation policy), trained
with ``L = L_a + L_m``::

    L_a = -E_(s,a,w,m)~D [(1 - alpha) log pi^A(a|s) + alpha log pi^W(w|s)]
    L_m = -E_(s,a,w,m)~D [m log pi^M(m=1|s) + (1 - m) log pi^M(m=0|s)]

``pi^W`` models the waypoint relative to the current end-effector pose (translation and
rotation-vector errors, :func:`mimetic.control.waypoints.waypoint_errors`, scaled by
:data:`WAYPOINT_SCALE`): the same information as the absolute ``w`` given ``s``, without the
jump of absolute rotation vectors at ``pi`` (a gripper pointing down sits right there).
Actions and vector observations are standardised with the training data's statistics, kept
in the checkpoint.

At test time (:meth:`HydraPolicy.act`) the mode head chooses: in dense mode ``pi^A``'s action
is executed; in waypoint mode ``w`` is decoded and the waypoint controller
(:func:`~mimetic.control.waypoints.waypoint_action`) steps the arm toward it. With
``execution="track"`` (the default) the network is queried at every step, so the mode is
decided every step and the controller always steps toward the waypoint predicted now; with
``"servo"`` a predicted waypoint is chased until it is reached (position and rotation
tolerances) or ``timeout`` steps pass, and only then is the network queried again. Every
episode's history advances at every step in both. ``mode_logs[i]`` records the mode of every
executed step of episode ``i``.

Symbols: ``s`` -> ``batch.observations`` (key -> ``(B, T_o, ...)``, the current
observation last), ``a`` -> ``batch.actions`` ``(B, 1, 7)``, ``w`` ->
``batch.labels["waypoints"]`` ``(B, 1, 7)``, ``m`` -> ``batch.labels["modes"]`` ``(B, 1)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from mimetic.control.waypoints import (
    pose_to_waypoint,
    waypoint_action,
    waypoint_reached,
)
from mimetic.core.rotations import quaternion_multiply, rotvec_to_quaternion
from mimetic.data.normalization import NormalizationStats
from mimetic.data.windows import WindowBatch, WindowSpec
from mimetic.nn.encoders import ObservationEncoder
from mimetic.nn.heads import GaussianHead, GMMHead
from mimetic.nn.init import initialize, untouched_global_generator
from mimetic.nn.random import Generators, episode_generators
from mimetic.policies.base import BuiltFromData, EpisodeSeed, PolicySpec, batch_of_one, episode_rows
from mimetic.policies.bc.modeling import Standardizer, observation_standardizers
from mimetic.policies.bc_rnn.modeling import ObservationHistory, sequence_features
from mimetic.policies.hydra.configuration import HydraConfig

WAYPOINT_SCALE = (0.1, 0.1, 0.1, 0.5, 0.5, 0.5, 1.0)
"""``pi^W``'s units: 0.1 m of translation error, 0.5 rad of rotation error, the gripper state."""


# ----------------------------------------------------------------- quaternions in torch
def _qmul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz,
                        aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx,
                        aw * bz + ax * by - ay * bx + az * bw], dim=-1)


def _rotvec_to_quat(rotvec: torch.Tensor) -> torch.Tensor:
    angle = rotvec.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    scale = torch.where(angle > 1e-8, torch.sin(half) / angle.clamp_min(1e-8),
                        torch.full_like(angle, 0.5))
    return torch.cat([torch.cos(half), rotvec * scale], dim=-1)


def _quat_to_rotvec(q: torch.Tensor) -> torch.Tensor:
    q = torch.where(q[..., :1] < 0, -q, q)
    u = q[..., 1:]
    norm = u.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(norm, q[..., :1])
    return u * torch.where(norm > 1e-8, angle / norm.clamp_min(1e-8), torch.full_like(norm, 2.0))


def relative_waypoints(pose: torch.Tensor, waypoints: torch.Tensor) -> torch.Tensor:
    """``(..., 7)`` waypoints relative to ``pose`` ``(..., 7)`` (position, ``(w, x, y, z)``):
    ``(p_w - p, 2 log(q_w q^-1), g)`` divided by :data:`WAYPOINT_SCALE`."""
    scale = torch.as_tensor(WAYPOINT_SCALE, dtype=waypoints.dtype, device=waypoints.device)
    current = nn.functional.normalize(pose[..., 3:7], dim=-1)
    rotation = _quat_to_rotvec(_qmul(_rotvec_to_quat(waypoints[..., 3:6]),
                                     current * current.new_tensor([1.0, -1.0, -1.0, -1.0])))
    relative = torch.cat([waypoints[..., :3] - pose[..., :3], rotation, waypoints[..., 6:7]], -1)
    return relative / scale


def absolute_waypoint(pose: np.ndarray, relative: np.ndarray) -> np.ndarray:
    """The inverse of :func:`relative_waypoints` for one pose (NumPy): the absolute ``w``."""
    relative = np.asarray(relative, dtype=np.float64) * np.asarray(WAYPOINT_SCALE)
    current = np.asarray(pose[3:7], dtype=np.float64)
    target = quaternion_multiply(rotvec_to_quaternion(relative[3:6]),
                                 current / np.linalg.norm(current))
    return np.asarray(pose_to_waypoint(pose[:3] + relative[:3], target,
                                       1.0 if relative[6] > 0 else -1.0))


class HydraPolicy(BuiltFromData, nn.Module):
    """Encoder + mode, waypoint and dense-action heads; the mimetic policy interface.

    Args:
        config: the network, ``alpha``, the controller.
        spec: observation keys and shapes (must include ``config.pose_key`` with at least 7
            entries), the action shape ``(7,)``.
        stats: normalisation statistics of the training data (vector keys and actions).
    """

    name: ClassVar[str] = "hydra"
    config_type: ClassVar[type] = HydraConfig

    @classmethod
    def window_for(cls, config: HydraConfig) -> WindowSpec:
        """``history`` observations and the current action (and its labels) per window."""
        return WindowSpec(observation_horizon=config.history, action_horizon=1)

    @property
    def window(self) -> WindowSpec:
        return self.window_for(self.config)

    @classmethod
    def saved_config(cls, data: dict[str, Any]) -> dict[str, Any]:
        """Checkpoints of mimetic 0.6.1 and earlier recorded no history or execution: they
        read one observation and servoed, and load so."""
        return {"history": 1, "execution": "servo", **data}

    def __init__(self, config: HydraConfig, spec: PolicySpec, stats: NormalizationStats
                 ) -> None:
        super().__init__()
        if spec.action_kind != "continuous" or spec.action_shape != (7,):
            raise ValueError(f"spec: HYDRA acts with 7-D delta-pose + gripper actions, got "
                             f"{spec.action_kind} actions of shape {spec.action_shape}")
        pose_shape = spec.observation_shapes.get(config.pose_key)
        if pose_shape is None or len(pose_shape) != 1 or pose_shape[0] < 7:
            raise ValueError(f"pose_key: observation {config.pose_key!r} must be a vector whose "
                             f"first 7 entries are the end-effector pose; the data has "
                             f"{ {k: v for k, v in spec.observation_shapes.items()} }")
        self.config, self.spec, self.stats = config, spec, stats
        self.shapes = dict(spec.observation_shapes)
        self.image_keys, self.vector_keys, self.standardizers = observation_standardizers(
            spec, stats)
        self.action_standardizer = Standardizer(
            np.reshape(stats.stats_of("actions")["mean"], -1),
            np.reshape(stats.stats_of("actions")["std"], -1))
        net = config.network
        with untouched_global_generator():
            self.encoder = ObservationEncoder(self.shapes, net.hidden, net.features,
                                              net.keypoints,
                                              extra_inputs=1 if net.time_input else 0,
                                              strides=net.conv_strides)

            self.rnn = (nn.LSTM(net.features, config.rnn_hidden, config.rnn_layers,
                                batch_first=True) if config.history > 1 else None)
            width = config.rnn_hidden if config.history > 1 else net.features

            def head() -> nn.Module:
                if net.head == "gmm":
                    return GMMHead(width, 7, net.gmm_modes)
                return GaussianHead(width, 7)

            self.action_head = head()
            self.waypoint_head = head()
            self.mode_head = nn.Linear(width, 1)
        self._generator = torch.Generator()
        self.reset()

    @property
    def action_shape(self) -> tuple[int, ...]:
        return self.spec.action_shape

    def initialize(self, generator: torch.Generator) -> HydraPolicy:
        for module in (self.encoder, self.rnn, self.action_head, self.waypoint_head,
                       self.mode_head):
            if module is not None:
                initialize(module, generator)
        return self

    # --------------------------------------------------------------------------- network
    def _features(self, observations: Mapping[str, torch.Tensor],
                  steps: torch.Tensor | None = None) -> torch.Tensor:
        """``observations``: key -> ``(B, T_o, ...)`` raw tensors (the current observation
        last); ``steps`` ``(B,)``: each window's current step (time-input policies)."""
        return sequence_features(self.encoder, self.rnn, self.standardizers, self.image_keys,
                                 self.vector_keys, observations, steps,
                                 max(self.spec.horizon, 1)
                                 if self.config.network.time_input else None)

    def loss_terms(self, batch: WindowBatch) -> dict[str, torch.Tensor]:
        """``nll_action = -log pi^A(a|s)``, ``nll_waypoint = -log pi^W(w|s)``, ``nll_mode``
        (the Bernoulli cross-entropy), batch means; and ``mode_accuracy``."""
        try:
            observations = {key: batch.observations[key] for key in self.shapes}
        except KeyError as error:
            raise KeyError(f"batch: missing observation key {error}; the policy is built for "
                           f"{sorted(self.shapes)}") from None
        length = int(observations[self.config.pose_key].shape[1])
        if length != self.config.history:
            raise ValueError(f"batch: expected windows of {self.config.history} observations "
                             f"(history), got {length}")
        for key in ("waypoints", "modes"):
            if key not in batch.labels:
                raise KeyError(f"batch: missing label {key!r}; HYDRA trains on demonstrations "
                               "with (w, m) labels (mimetic.envs.robosuite_experts records "
                               "them; `mimetic data info FILE` lists a store's labels)")
        features = self._features(observations, batch.steps)
        actions = self.action_standardizer.forward(batch.actions[:, 0].reshape(-1, 7))
        pose = observations[self.config.pose_key][:, -1, :7].float()
        waypoints = relative_waypoints(pose, batch.labels["waypoints"][:, 0].float())
        modes = batch.labels["modes"][:, 0].float().reshape(-1)
        logits = self.mode_head(features).reshape(-1)
        return {"nll_action": self.action_head.loss(features, actions),  # type: ignore[operator]
                "nll_waypoint": self.waypoint_head.loss(  # type: ignore[operator]
                    features, waypoints),
                "nll_mode": nn.functional.binary_cross_entropy_with_logits(logits, modes),
                "mode_accuracy": ((logits > 0).float() == modes).float().mean()}

    def loss(self, batch: WindowBatch, generator: torch.Generator | None = None
             ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """``L_a + L_m`` (module docstring); draws no noise."""
        del generator
        terms = self.loss_terms(batch)
        alpha = self.config.alpha
        loss_action = (1 - alpha) * terms["nll_action"] + alpha * terms["nll_waypoint"]
        loss = loss_action + terms["nll_mode"]
        return loss, {"loss": loss.detach(), "loss_action": loss_action.detach(),
                      **{k: v.detach() for k, v in terms.items()}}

    # ------------------------------------------------------------------------- interface
    @torch.no_grad()
    def query_batch(self, observations: Mapping[str, np.ndarray], steps: np.ndarray,
                    generators: Generators, deterministic: bool = True
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One network query for a batch of histories (key -> ``(B, T_o, ...)``, checked,
        the current observation last): ``pi^M(m = 1 | s)`` ``(B,)``, absolute waypoints ``w``
        ``(B, 7)`` and dense actions ``a`` ``(B, 7)``;
        ``steps`` ``(B,)`` is each row's step (for time-input policies), and samples are
        drawn from ``generators`` (one per row, or one for all)."""
        inputs = {k: torch.from_numpy(np.array(v)) for k, v in observations.items()}
        features = self._features(inputs, torch.from_numpy(np.asarray(steps, dtype=np.int64)))
        dense = torch.sigmoid(self.mode_head(features))[:, 0].numpy().astype(np.float64)
        actions = self.action_standardizer.inverse(
            self.action_head.act(features, deterministic, generators))  # type: ignore[operator]
        relative = self.waypoint_head.act(features, deterministic,  # type: ignore[operator]
                                          generators).numpy()
        poses = np.asarray(observations[self.config.pose_key], dtype=np.float64)[:, -1, :7]
        waypoints = np.stack([absolute_waypoint(pose, r)
                              for pose, r in zip(poses, relative, strict=True)])
        return dense, waypoints, actions.numpy().astype(np.float64)

    def query(self, observation: Mapping[str, np.ndarray], deterministic: bool = True,
              step: int | None = None) -> tuple[float, np.ndarray, np.ndarray]:
        """:meth:`query_batch` for one observation following episode 0's history (which is
        not advanced), at ``step`` (default episode 0's current step), sampling from episode
        0's generator."""
        checked, _ = self.spec.check_batch(batch_of_one(observation))
        dense, waypoints, actions = self.query_batch(
            self._history.advance(checked, [0], commit=False),
            np.array([self._t[0] if step is None else step]), [self._generators[0]],
            deterministic)
        return float(dense[0]), waypoints[0], actions[0]

    def act_batch(self, observations: Mapping[str, np.ndarray],
                  episodes: Sequence[int] | None = None, deterministic: bool = True
                  ) -> np.ndarray:
        """``(B, 7)`` actions, row ``j`` of episode ``episodes[j]`` (module docstring): with
        ``execution="track"`` every row queries the network (in one batch) and steps toward
        the waypoint it predicts now or acts densely; with ``"servo"`` a row chasing a
        waypoint steps toward it, and the others query. Every episode's history advances."""
        checked, batch = self.spec.check_batch(observations)
        rows = episode_rows(episodes, batch, len(self._t))
        controller = self.config.controller
        histories = self._history.advance(checked, rows)
        poses = np.asarray(checked[self.config.pose_key], dtype=np.float64)[:, :7]
        steps = self._t[rows].copy()
        self._t[rows] += 1
        servo = self.config.execution == "servo"
        need = []
        for j, episode in enumerate(rows):
            waypoint = self._waypoints[episode]
            if not servo or (waypoint is not None and (
                    bool(waypoint_reached(poses[j, :3], poses[j, 3:7], waypoint, controller))
                    or self._chases[episode] >= controller.timeout)):
                self._waypoints[episode] = None
            if self._waypoints[episode] is None:
                need.append(j)
        out = np.zeros((batch, 7))
        dense_rows = set()
        if need:
            dense, waypoints, actions = self.query_batch(
                {k: v[need] for k, v in histories.items()}, steps[need],
                [self._generators[rows[j]] for j in need], deterministic)
            for position, j in enumerate(need):
                episode = rows[j]
                if dense[position] > self.config.mode_threshold:
                    self.mode_logs[episode].append(1)
                    out[j] = np.clip(actions[position], -1.0, 1.0)
                    dense_rows.add(j)
                else:
                    self._waypoints[episode], self._chases[episode] = waypoints[position], 0
        for j, episode in enumerate(rows):
            if j in dense_rows:
                continue
            self._chases[episode] += 1
            self.mode_logs[episode].append(0)
            out[j] = waypoint_action(poses[j, :3], poses[j, 3:7], self._waypoints[episode],
                                     controller)
        return out

    def act(self, observation: Mapping[str, np.ndarray], deterministic: bool = True
            ) -> np.ndarray:
        """The action for one observation of episode 0 (:meth:`act_batch` of one row)."""
        return self.act_batch(batch_of_one(observation), [0], deterministic)[0]

    @property
    def mode_log(self) -> list[int]:
        """The mode of every executed step of episode 0 (1 dense, 0 waypoint)."""
        return self.mode_logs[0]

    def reset(self, n: int = 1, generators: Sequence[EpisodeSeed] | None = None, *,
              seed: int | None = None) -> None:
        """Start ``n`` episodes: histories restart, no waypoint is being chased, the mode
        logs restart;
        episode ``i`` samples from a generator seeded by ``generators[i]`` (``seed``: the one
        episode's; neither: the policy's own generator, continuing its stream)."""
        if seed is not None:
            if n != 1 or generators is not None:
                raise ValueError("seed: one episode's seed; pass generators= for n episodes")
            self._generator.manual_seed(int(seed))
        self._history = ObservationHistory(n, self.config.history)
        self._waypoints: list[np.ndarray | None] = [None] * n
        self._chases = [0] * n
        self._t = np.zeros(n, dtype=np.int64)
        self.mode_logs: list[list[int]] = [[] for _ in range(n)]
        self._generators = episode_generators(n, generators, self._generator)
