"""The layout's rules, checked on the source: layers, no import cycles, modules of one job.

`baker` (the offline library) imports neither `scenes` nor `viewer`; `viewer`'s library modules
import no application (`viewer.cli`, `viewer.figures`, `viewer.bench`); no module imports
itself back through others, counting imports inside functions too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("baker", "viewer", "scenes", "shaders")
APPLICATIONS = ("viewer.cli", "viewer.figures", "viewer.bench")
MAX_LINES = 350


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """Project modules that `name` imports anywhere in its source (module level or in functions)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


@pytest.fixture(scope="module")
def graph() -> nx.DiGraph:
    mods = modules()
    g = nx.DiGraph()
    g.add_nodes_from(mods)
    for name, path in mods.items():
        for target in imports_of(name, path, set(mods)):
            g.add_edge(name, target)
    return g


def _top(name: str) -> str:
    return name.split(".")[0]


def test_baker_imports_nothing_above_it(graph):
    bad = [(a, b) for a, b in graph.edges if _top(a) == "baker" and _top(b) in ("scenes", "viewer")]
    assert bad == []


def test_library_imports_no_application(graph):
    def is_app(m):
        return any(m == a or m.startswith(a + ".") for a in APPLICATIONS)

    bad = [(a, b) for a, b in graph.edges if not is_app(a) and is_app(b)]
    assert bad == []


def test_no_import_cycles(graph):
    # a package's __init__ importing its own submodules is not a cycle of modules
    g = graph.copy()
    g.remove_edges_from([(a, b) for a, b in graph.edges if b.startswith(a + ".")])
    assert list(nx.simple_cycles(g)) == []


def test_the_graph_sees_imports(graph):
    """Negative control: the checks above would see a real edge and a real cycle."""
    assert graph.has_edge("baker.bake", "baker.visibility")
    assert graph.has_edge("viewer.cli.view", "viewer.scene")       # inside a function
    g = graph.copy()
    g.add_edge("baker.visibility", "baker.bake")
    assert list(nx.simple_cycles(g))


def test_long_modules_say_why():
    """A module above about 350 lines states the reason in its docstring ("Length: ...")."""
    long = []
    for name, path in modules().items():
        text = path.read_text()
        if text.count("\n") > MAX_LINES and "Length:" not in (ast.get_docstring(ast.parse(text)) or ""):
            long.append(f"{name} ({text.count(chr(10))} lines)")
    assert long == []
