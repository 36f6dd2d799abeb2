"""The policy interface (:mod:`~mimetic.policies.base`: ``act``, ``act_batch``, ``reset``),
the neural policies (one folder each: ``bc``, ``diffusion``, ``hydra``) and checkpoints that
open as any registered policy."""
