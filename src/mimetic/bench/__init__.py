"""The benchmarks behind ``mimetic bench NAME``: speed and memory figures printed beside the
machine load, never timed tests. Peers' reference scripts live in :mod:`mimetic.peers`."""
