"""The package layout is the architecture: an import from a lower layer into a higher one
fails this test.

Layers, highest first (a module may import its own layer and any layer below it):

    cli
    analysis | reporting | mock     (independent of each other)
    worlds                           (simulation, ur_rtde, the OptoForce drivers)
    trial                            (ports, the one trial loop, recorder, metrics)
    models                           (environment, robot, sensor: what the worlds simulate)
    core                             (control law, supervisor, per-cycle pipeline, timing)
    estimation                       (optimiser, estimators, set point)
    config                           (schema and loader)
    numeric                          (elementwise operations for one trial or many)

Every import counts, also one inside a function: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "semiactive"
LAYERS: list[set[str]] = [
    {"cli"},
    {"analysis", "reporting", "mock"},
    {"worlds"},
    {"trial"},
    {"models"},
    {"core"},
    {"estimation"},
    {"config"},
    {"numeric"},
]
MAX_LINES = 500
# modules still over the limit, with the line count they may not grow past; each entry goes
# when its module is split (issue "One trial loop for every world")
OVERSIZE = {
}

# wrong-way imports still to remove, each by name (goes with the runner's split into the one
# trial loop and its ports)
UPWARD_DEBT = {
}


def _rank(top: str) -> int:
    for i, layer in enumerate(LAYERS):
        if top in layer:
            return i
    raise KeyError(top)


def _top(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "semiactive" or len(parts) < 2:
        return None
    return parts[1]


def _modules() -> list[Path]:
    return sorted(p for p in SRC.rglob("*.py") if p.name != "__init__.py" or p.parent != SRC)


def _imports(path: Path) -> list[tuple[int, str]]:
    rel = path.relative_to(SRC.parent).with_suffix("")
    package = list(rel.parts[:-1]) if path.name != "__init__.py" else list(rel.parts[:-1])
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            if mod == "semiactive":  # from semiactive import config
                out += [(node.lineno, f"semiactive.{a.name}") for a in node.names
                        if (SRC / a.name).is_dir() or (SRC / f"{a.name}.py").exists()]
    return out


def test_every_top_level_package_has_a_layer():
    tops = {p.relative_to(SRC).parts[0].removesuffix(".py") for p in SRC.iterdir()
            if not p.name.startswith("__") and (p.suffix == ".py" or p.is_dir())}
    tops.discard("__pycache__")
    assert tops == set().union(*LAYERS)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_imports_point_down_the_layers(path: Path):
    own = _top(".".join(path.relative_to(SRC.parent).with_suffix("").parts))
    wrong = []
    for line, mod in _imports(path):
        top = _top(mod)
        if top is None or own is None or top == own:
            continue
        if _rank(top) < _rank(own) and (str(path.relative_to(SRC)), mod) not in UPWARD_DEBT:
            wrong.append(f"line {line}: {mod}")
    assert not wrong, f"{path.relative_to(SRC)} ({own}) imports upward: {wrong}"


def test_the_checker_sees_a_wrong_way_import(tmp_path):
    """The contract check itself: a core module importing a world is caught."""
    bad = tmp_path / "bad.py"
    bad.write_text("from semiactive.worlds.sim import simulate\n")
    mods = [m for _, m in _imports_from_text(bad.read_text())]
    assert _rank(_top(mods[0])) < _rank("core")


def _imports_from_text(text: str) -> list[tuple[int, str]]:
    return [(n.lineno, n.module) for n in ast.walk(ast.parse(text))
            if isinstance(n, ast.ImportFrom)]


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_no_module_is_a_monolith(path: Path):
    rel = str(path.relative_to(SRC))
    limit = OVERSIZE.get(rel, MAX_LINES)
    n = len(path.read_text().splitlines())
    assert n <= limit, f"{rel} has {n} lines (limit {limit})"


def test_the_oversize_list_holds_only_oversize_modules():
    for rel in OVERSIZE:
        n = len((SRC / rel).read_text().splitlines())
        assert n > MAX_LINES, f"{rel} is {n} lines now: remove it from OVERSIZE"
