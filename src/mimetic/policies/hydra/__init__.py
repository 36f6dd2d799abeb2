"""HYDRA (Belkhale, Cui & Sadigh 2023): a mode head chooses between sparse waypoints, reached
by a controller, and dense actions. ``waypoints`` holds the controller and the action
relabelling, ``configuration`` the model settings, ``modeling`` the network."""

from mimetic.policies.hydra.configuration import HydraConfig
from mimetic.policies.hydra.modeling import HydraPolicy

__all__ = ["HydraConfig", "HydraPolicy"]
