"""``python -m mimetic.peers [NAME]``: the path of a peer's reference script (all with none)."""

from __future__ import annotations

import sys

from mimetic.peers import PEERS, script


def main(argv: list[str]) -> int:
    names = argv or sorted(PEERS)
    unknown = [n for n in names if n not in PEERS]
    if unknown:
        print(f"python -m mimetic.peers: no peer {unknown[0]!r}; known: "
              f"{', '.join(sorted(PEERS))}", file=sys.stderr)
        return 2
    for name in names:
        print(script(name) if argv else f"{name}\t{script(name)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
