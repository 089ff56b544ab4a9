"""The import graph of the package points downward only (docs/architecture.md).

Every module's imports, the ones inside functions included, are read with ast; each module belongs
to one layer; a module may import its own layer and the layers below it, never one above. So the
equations never reach for a run directory, the run loop never for a command, and only the
commands (cli/) sit on top.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "animata"

# bottom to top: a unit is a subpackage of animata (its folder) or a top-level module
LAYERS = [
    {"errors"},
    {"config", "config_docs", "storage", "trajectory", "progress", "quaternion"},
    {"creature", "sensors", "fitness"},  # the equations and the body
    {"world"},  # scenarios -> compiled worlds, fluids
    {"control"},  # genome -> controller, the policy step
    {"evaluate", "evolve"},  # simulations of a population; the optimizers
    {"run", "api"},  # the generations loop and its run directory; the same pieces in memory
    {"analysis"},  # measurements of stored runs, and studies over several (compare)
    {"render"},  # products of stored runs
    {"study", "zoo"},  # studies over several runs; the shipped results
    {"cli", "__main__"},  # commands: argparse and printing
]
LAYER = {unit: i for i, units in enumerate(LAYERS) for unit in units}


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _unit(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "animata" else None


def _imports(source: str, module: str, package: bool = False) -> list[tuple[int, str]]:
    """(line, imported module) for every import of animata code in the source of `module`
    (package: it is a package's __init__)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = module.split(".")[: len(module.split(".")) - node.level + package]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name == "animata":  # from animata import config, ...: each name is a module
                out += [(node.lineno, f"animata.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, name))
    return [(line, name) for line, name in out if name.startswith("animata.")]


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if "node_modules" not in p.parts)


def test_every_module_has_a_layer():
    units = {_unit(_module(p)) for p in MODULES} - {None}
    assert units <= set(LAYER), f"place these in LAYERS: {sorted(units - set(LAYER))}"


def test_no_import_points_upward():
    upward = []
    for path in MODULES:
        src = _unit(_module(path))
        if src is None:  # animata/__init__.py
            continue
        for line, name in _imports(path.read_text(), _module(path), path.name == "__init__.py"):
            dst = _unit(name)
            if dst in LAYER and LAYER[dst] > LAYER[src]:
                upward.append(f"{path.relative_to(PACKAGE.parent)}:{line} ({src}, layer {LAYER[src]}) imports "
                              f"{name} ({dst}, layer {LAYER[dst]})")
    assert not upward, "imports pointing upward:\n" + "\n".join(upward)


@pytest.mark.parametrize("top", ["cli", "run", "render"])
def test_the_check_sees_an_upward_import(top):
    """The parser finds lazy imports inside functions, `from animata import x` and relative ones."""
    source = f"import numpy\ndef f():\n    from animata import {top}\n    from ..{top} import x\n"
    found = [name for _, name in _imports(source, "animata.world.probe")]
    assert found == [f"animata.{top}", f"animata.{top}"]
    assert LAYER[_unit(found[0])] > LAYER["world"]


def test_the_tests_mirror_the_package():
    tests = PACKAGE.parent / "tests"
    rooms = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    rooms |= {p.stem for p in PACKAGE.glob("*.py") if not p.stem.startswith("_")}  # e.g. sensors.py
    allowed = rooms | {"core", "project"}  # the small top-level modules; the project as a whole
    assert not sorted(tests.glob("test_*.py")), "a test file at the top of tests/: put it in its room"
    files = sorted(tests.glob("*/test_*.py"))
    assert len(files) > 50
    for f in files:
        assert f.parent.name in allowed, f"{f.relative_to(tests)}: tests/{f.parent.name} names no room of animata"
    # every room the tests use is a room of the package (or core / project), and the rooms with logic have tests
    used = {f.parent.name for f in files}
    assert {"world", "control", "evaluate", "evolve", "fitness", "render", "run", "cli"} <= used
