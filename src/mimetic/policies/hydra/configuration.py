"""Model settings of the HYDRA policy (training settings live in
:class:`mimetic.training.config.TrainerConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from mimetic.control.waypoints import WaypointControllerConfig
from mimetic.core.configs import check_choices, check_ranges
from mimetic.policies.bc.configuration import BCConfig


@dataclass(frozen=True)
class HydraConfig:
    """HYDRA's network (the shared encoder, the history it reads, the three heads), its
    loss weight alpha, and how it executes waypoints at test time."""

    network: BCConfig = field(default_factory=lambda: BCConfig(head="gmm"))
    """Shared encoder (hidden, features, keypoints, conv_strides) and the
    family of pi^A and pi^W (head: gaussian or gmm, with gmm_modes)."""
    history: int = 10
    """T_o, the observations each prediction reads (the current one included): above 1 an
    LSTM reads the shared encoder's encodings of the last T_o observations (the paper's
    history-conditioned policy, robomimic's BC-RNN trunk, sequence 10); 1 is the
    single-observation policy (the encoder's features feed the heads)."""
    rnn_hidden: int = 400
    """Width of the LSTM's hidden state (history > 1)."""
    rnn_layers: int = 2
    """Stacked LSTM layers (history > 1)."""
    execution: Literal["track", "servo"] = "track"
    """Test time: "track" queries the network at every step, so the mode is decided every
    step and the waypoint controller steps toward the waypoint predicted now; "servo"
    chases a predicted waypoint until it is reached (controller tolerances) or
    controller.timeout steps pass, and only then queries again."""
    alpha: float = 0.5
    """alpha in L_a = -E[(1 - alpha) log pi^A(a|s) + alpha log pi^W(w|s)]."""
    mode_threshold: float = 0.5
    """Dense mode when pi^M(m = 1 | s) exceeds this."""
    pose_key: str = "proprio"
    """Observation key whose first 7 entries are the end-effector position and its
    (w, x, y, z) orientation (the waypoint controller's feedback)."""
    controller: WaypointControllerConfig = field(
        default_factory=lambda: WaypointControllerConfig(timeout=30))
    """The waypoint controller of waypoint mode: gains and speed limits; with execution
    "servo" also the tolerances and the timeout (steps) after which the policy re-queries."""

    def __post_init__(self) -> None:
        if self.network.head not in ("gaussian", "gmm"):
            raise ValueError(f"network.head: HYDRA's heads are 'gaussian' or 'gmm', got "
                             f"{self.network.head!r}")
        if not 0.0 <= self.alpha <= 1.0:
            raise ValueError(f"alpha: expected a weight in [0, 1], got {self.alpha}")
        check_choices(self)
        check_ranges(self, counts=("history", "rnn_hidden", "rnn_layers"))
        if not 0.0 < self.mode_threshold < 1.0:
            raise ValueError(f"mode_threshold: expected in (0, 1), got {self.mode_threshold}")
