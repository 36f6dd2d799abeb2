"""The one training loop of every neural policy (:mod:`~mimetic.training.trainer`), its
settings, the window sampler and multi-process training with ``torch.distributed``."""
