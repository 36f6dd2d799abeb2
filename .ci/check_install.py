"""CI: an installed (non-editable) mimetic finds every peer's reference script inside itself.

Run from outside the checkout with the venv's python after ``pip install mimetic-*.whl``. It
asks ``python -m mimetic.peers`` for every script, checks each lies in the installed package,
and checks that the benchmarks that import without torch refuse an interpreter lacking their
peer in two lines, exit 2, naming the installed script (no peer venv is needed for that).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import mimetic
from mimetic import peers

CHECKOUT = Path(__file__).resolve().parents[1]


def main() -> int:
    package = Path(mimetic.__file__).resolve().parent
    if package.is_relative_to(CHECKOUT / "src"):
        sys.exit(f"check_install: mimetic imports from the source tree ({package}), not from "
                 "an installed wheel")
    listed = subprocess.run([sys.executable, "-m", "mimetic.peers"], check=True, text=True,
                            capture_output=True).stdout.splitlines()
    found = dict(line.split("\t") for line in listed)
    if sorted(found) != sorted(peers.PEERS):
        sys.exit(f"check_install: python -m mimetic.peers listed {sorted(found)}")
    for name, path in found.items():
        if not (Path(path).is_file() and Path(path).resolve().is_relative_to(package)):
            sys.exit(f"check_install: peer {name}: {path} is not a file of {package}")
    missing = str(Path(tempfile.mkdtemp()) / "no-python")
    for bench, name in (("pusht", "pusht"), ("dmp", "dmp"), ("irl", "mce")):
        done = subprocess.run([sys.executable, "-m", "mimetic", "bench", bench,
                               "--reference-python", missing],
                              text=True, capture_output=True, cwd=tempfile.gettempdir())
        lines = done.stderr.strip().splitlines()
        if done.returncode != 2 or len(lines) != 2 or found[name] not in done.stderr:
            sys.exit(f"check_install: python -m mimetic bench {bench} with a missing peer: exit "
                     f"{done.returncode}, stderr:\n{done.stderr}")
    print(f"check_install: {len(found)} peer scripts found in {package}; bench pusht, dmp and "
          "irl refuse a missing peer before timing")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
