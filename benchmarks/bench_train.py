"""Training-core throughput vs a bare PyTorch loop, and torchrun with 2 processes vs 1:
``python benchmarks/bench_train.py [--steps 300]``.

The same as ``mimetic bench train``; options come from
``mimetic.bench.train.TrainBenchConfig``.
"""

import sys

from mimetic.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "train", *sys.argv[1:]]))
