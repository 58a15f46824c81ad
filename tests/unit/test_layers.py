"""The README's import map is the code's: no module imports a layer above its own, no import
circle exists (imports inside functions count), and the library imports only its packages."""

import ast
import functools
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "armlib"


def _map() -> tuple[list[list[str]], dict[str, set[str]]]:
    """Layers (top first, each a list of module prefixes) and the library's allowed packages
    (package -> the module prefixes allowed to import it; empty: any library module)."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```text\nimport map \(top to bottom\)\n(.*?)```", text, re.S)
    assert block, "README.md has no import map"
    layers, allowed = [], {}
    for line in block.group(1).strip().splitlines():
        if line.startswith("library packages:"):
            for item in line.split(":", 1)[1].split():
                name, _, who = item.partition("(")
                allowed[name] = set(who.rstrip(")").split(",")) - {""}
            continue
        words = line.split()
        names = [w for w in words if w.startswith("armlib")]
        if names and names[0].count(".") == 1 and len(names) == 1 and len(words) > 1 \
                and not words[1].startswith(("armlib", "(")):
            names = [names[0]] + [f"{names[0]}.{w}" for w in words[1:]]
        layers.append(names)
    return layers, allowed


def _find_modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


MODULES: dict[str, Path] = {}


def _type_checking_only(tree: ast.AST) -> set[int]:
    """ids of the import nodes under ``if TYPE_CHECKING:`` (never executed)."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            skip |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    return skip


@functools.cache  # each file parsed once per session
def _imports(path: Path) -> frozenset[str]:
    """The modules ``path`` imports anywhere (inside functions too). ``from pkg import mod``
    counts as an import of the submodule ``pkg.mod`` (and of ``pkg`` only for names that are
    not submodules)."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_only(tree)
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            subs = {f"{node.module}.{a.name}" for a in node.names}
            modules = {s for s in subs if s in MODULES}
            found |= modules
            if len(modules) < len(subs):
                found.add(node.module)
    return frozenset(found)


MODULES.update(_find_modules())


def _layer_of(name: str, layers: list[list[str]]) -> int | None:
    best = None
    for i, prefixes in enumerate(layers):
        for p in prefixes:
            if name == p or name.startswith(p + "."):
                if best is None or len(p) > best[1]:
                    best = (i, len(p))
    return None if best is None else best[0]


def _graph() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        graph[name] = {m for m in _imports(path) if m in MODULES and m != name}
    return graph


def _upward(graph: dict[str, set[str]], layers: list[list[str]]) -> list[str]:
    """The imports ``graph`` has from a layer to one above it."""
    upward = []
    for name, targets in graph.items():
        mine = _layer_of(name, layers)
        for target in targets:
            theirs = _layer_of(target, layers)
            if mine is not None and theirs is not None and theirs < mine:
                upward.append(f"{name} -> {target}")
    return sorted(upward)


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import circles of ``graph``: its strongly connected components of two or more."""
    # Tarjan's strongly connected components
    index, low, stack, on, circles, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return circles


def _foreign(imports: dict[str, set[str]], allowed: dict[str, set[str]]) -> list[str]:
    """The library modules' imports of packages outside their lists (module -> imported)."""
    bad = []
    for name, targets in imports.items():
        if name.startswith("armlib.pipeline"):
            continue
        for target in targets:
            top = target.split(".")[0]
            if top in ("armlib", "__future__") or top in sys.stdlib_module_names:
                continue
            who = allowed.get(top)
            if who is None or (who and not any(name.startswith(w) for w in who)):
                bad.append(f"{name} imports {target}")
    return sorted(bad)


def test_every_module_has_a_layer():
    layers, _ = _map()
    missing = [m for m in MODULES if m != "armlib" and _layer_of(m, layers) is None]
    assert missing == []


def test_no_module_imports_a_layer_above_its_own():
    layers, _ = _map()
    assert _upward(_graph(), layers) == []


def test_no_import_circles():
    assert _circles(_graph()) == []


@pytest.mark.slow
def test_the_library_imports_only_its_packages():
    _, allowed = _map()
    assert _foreign({name: _imports(path) for name, path in MODULES.items()}, allowed) == []


def test_the_map_puts_the_dispatcher_above_the_backends_above_the_core():
    layers, _ = _map()
    order = ["armlib.experiment", "armlib.filters", "armlib.backends", "armlib.compiled",
             "armlib.methods", "armlib.particle", "armlib.assimilation", "armlib.analysis",
             "armlib.arm"]
    assert [_layer_of(m, layers) for m in order] == sorted(_layer_of(m, layers) for m in order)
    assert _layer_of("armlib.filters", layers) == _layer_of("armlib.scenario", layers)
    assert _layer_of("armlib.compiled.stepper", layers) == _layer_of("armlib.compiled", layers)
    assert _layer_of("armlib.pipeline.tables", layers) < _layer_of("armlib.filters", layers)
    assert _layer_of("armlib.arm", layers) == len(layers) - 1


def test_the_checks_catch_an_upward_import_a_circle_and_a_foreign_package():
    layers, allowed = _map()
    graph = _graph()
    # armlib.backends imports armlib.compiled lazily: downward, allowed ...
    assert "armlib.compiled" in graph["armlib.backends"]
    # ... the same import from armlib.methods (below armlib.compiled) would be upward
    bad = {**graph, "armlib.methods": graph["armlib.methods"] | {"armlib.compiled"}}
    assert _upward(bad, layers) == ["armlib.methods -> armlib.compiled"]
    # the core importing the dispatcher back: upward, and a circle
    bad = {**graph, "armlib.analysis": graph["armlib.analysis"] | {"armlib.filters"}}
    assert "armlib.analysis -> armlib.filters" in _upward(bad, layers)
    assert any({"armlib.analysis", "armlib.filters"} <= set(c) for c in _circles(bad))
    # numba outside armlib.compiled, and a package of no list
    imports = {"armlib.filters": {"numba", "numpy"}, "armlib.arm": {"matplotlib.pyplot"},
               "armlib.compiled.jit": {"numba.extending"}, "armlib.pipeline.tables": {"rerun"}}
    assert _foreign(imports, allowed) == ["armlib.arm imports matplotlib.pyplot",
                                          "armlib.filters imports numba"]
