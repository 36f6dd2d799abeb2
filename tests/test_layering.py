"""The package imports downward only: each subpackage may import its own modules and those of
lower layers (lazy imports inside functions included), never a sibling of its own layer, so
the tree shows the architecture."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import mimetic

LAYERS: list[set[str]] = [
    {"core", "peers"},                    # data types, configs, seeds; peers' scripts
    {"data", "tabular", "nn", "reporting", "control"},         # storage, MDPs, nets, reports
    {"envs", "dmp", "irl", "routes", "policies"},               # worlds, experts, models
    {"collection", "evaluation", "training"},                   # rollouts, scoring, training
    {"algorithms"},                                             # BC, DAgger (compose the above)
    {"bench", "experiments"},                                   # never import one another
    {"registry"},                                               # the edges: names -> code,
    {"cli"},                                                    # the command,
    {"__main__"},                                               # python -m mimetic
]
ALLOWED: set[tuple[str, str]] = set()  # no import points up


def _layer(package: str) -> int:
    for index, members in enumerate(LAYERS):
        if package in members:
            return index
    raise AssertionError(f"mimetic.{package} is in no layer of tests/test_layering.py")


def _imports() -> dict[tuple[str, str], list[str]]:
    root = Path(mimetic.__file__).parent
    found: dict[tuple[str, str], list[str]] = {}
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root)
        if relative.name == "__init__.py" and len(relative.parts) == 1:
            continue
        package = relative.parts[0] if len(relative.parts) > 1 else relative.stem
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([f"mimetic.{a.name}" for a in node.names]  # from mimetic import peers
                     if isinstance(node, ast.ImportFrom) and node.module == "mimetic"
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.module
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            for name in names:
                parts = name.split(".")
                if (parts[0] == "mimetic" and len(parts) > 1 and parts[1] != package
                        and not parts[1].startswith("__")):  # __version__ is no package
                    found.setdefault((package, parts[1]), []).append(str(relative))
    return found


def test_every_subpackage_has_a_layer() -> None:
    root = Path(mimetic.__file__).parent
    for entry in root.iterdir():
        if entry.is_dir() and (entry / "__init__.py").exists():
            _layer(entry.name)


def test_imports_point_downward() -> None:
    wrong = [f"{files[0]} imports mimetic.{target} (layer {_layer(target)} >= its own "
             f"{_layer(source)})"
             for (source, target), files in _imports().items()
             if (source, target) not in ALLOWED and _layer(target) >= _layer(source)]
    assert not wrong, "\n".join(wrong)


def test_the_check_sees_lazy_imports() -> None:
    imports = _imports()
    assert ("cli", "reporting") in imports  # imported inside a function
    assert ("bench", "experiments") not in imports
    assert ("bench", "peers") in imports  # from mimetic import peers


def test_the_architecture_page_shows_this_layer_map() -> None:
    page = (Path(__file__).parents[1] / "docs" / "architecture.md").read_text()
    rows = [line for line in page.splitlines() if re.match(r"\| \d+ \|", line)]
    shown = [set(re.findall(r"`(\w+)`", row.split("|")[2])) for row in rows]
    assert shown == LAYERS, "docs/architecture.md's table differs from LAYERS"


def test_every_folder_says_what_it_is_for() -> None:
    root = Path(mimetic.__file__).parent
    silent = [str(init.relative_to(root)) for init in sorted(root.rglob("__init__.py"))
              if not ast.get_docstring(ast.parse(init.read_text()))]
    assert not silent, f"__init__.py without a docstring: {silent}"
