"""Behaviour cloning (Pomerleau 1989): a policy ``pi_theta(a|s)`` fitted by maximum
likelihood. ``configuration`` holds its model settings, ``modeling`` the network."""

from mimetic.policies.bc.configuration import BCConfig
from mimetic.policies.bc.modeling import BCPolicy

__all__ = ["BCConfig", "BCPolicy"]
