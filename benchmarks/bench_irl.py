"""MaxEnt IRL speed and memory, sparse vs dense: ``python benchmarks/bench_irl.py [--sizes ...]``.

The same as ``mimetic bench irl``; options come from ``mimetic.bench.irl.IrlBenchConfig``.
"""

import sys

from mimetic.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "irl", *sys.argv[1:]]))
