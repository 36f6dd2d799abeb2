"""BC trainer throughput vs a bare PyTorch loop: ``python benchmarks/bench_bc.py [--image 32]``.

The same as ``mimetic bench bc``; options come from ``mimetic.bench.bc.BcBenchConfig``.
"""

import sys

from mimetic.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "bc", *sys.argv[1:]]))
