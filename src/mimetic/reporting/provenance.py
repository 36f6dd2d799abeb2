"""Where a run came from: what ``provenance.json`` in every run directory records.

mimetic's version, the git commit of the source (and whether it had uncommitted changes)
when it runs from a checkout, the command line, Python, the platform, the versions of the
packages results depend on (those installed), and every seed in the run's configuration.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

PACKAGES = ("numpy", "scipy", "torch", "gymnasium", "h5py", "stable-baselines3", "mujoco",
            "cvxpy", "matplotlib", "safetensors", "metaworld", "robosuite", "diffusers",
            "pymunk")
"""Distributions whose versions are recorded when installed."""


def git_state(folder: Path) -> dict[str, Any] | None:
    """``{"commit": sha, "dirty": bool}`` of the git checkout holding ``folder``, or None
    when it is not in one (or git is missing)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(folder), *args], capture_output=True,
                              text=True, check=True, timeout=10).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": dirty}


def seeds_of(config: Any, prefix: str = "") -> dict[str, Any]:
    """Every field named ``seed`` or ``seeds`` (or ending in ``_seed`` or ``_seeds``) of a config
    dataclass and its nested configs, by dotted path."""
    found: dict[str, Any] = {}
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        return found
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        name = f"{prefix}{field.name}"
        if field.name in ("seed", "seeds") or field.name.endswith(("_seed", "_seeds")):
            found[name] = list(value) if isinstance(value, tuple) else value
        found.update(seeds_of(value, f"{name}."))
    return found


def provenance(config: Any = None) -> dict[str, Any]:
    """The provenance record of a run configured by ``config``."""
    from mimetic import __version__

    packages = {}
    for name in PACKAGES:
        try:
            packages[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return {"mimetic": __version__,
            "git": git_state(Path(__file__).resolve().parent),
            "command_line": list(sys.argv),
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "machine": platform.machine(),
            "packages": packages,
            "seeds": seeds_of(config),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
