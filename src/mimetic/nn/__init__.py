"""Torch building blocks of the neural policies: observation encoders, action heads with their
losses, seeded initialisation, and per-row random draws (one generator per episode)."""
