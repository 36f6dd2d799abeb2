"""DMP speed and accuracy on LASA beside movement_primitives and pydmps:
``python benchmarks/bench_dmp.py --reference-python /path/to/venv/bin/python``.

The same as ``mimetic bench dmp``; options come from ``mimetic.bench.dmp.DmpBenchConfig``.
"""

import sys

from mimetic.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", "dmp", *sys.argv[1:]]))
