"""The layout's rules, checked on the source: layers, stage order, no import cycles, modules of
one job.

`baker` (the offline library) imports neither `scenes` nor `viewer`; its stage packages import
only the stages before them (`STAGES`: mesh input never imports rays, environments never import
meshes); `viewer`'s library modules import no application (`viewer.cli`, `viewer.figures`,
`viewer.bench`); no module imports itself back through others, counting imports inside
functions too; no module is much over 400 lines.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("baker", "viewer", "scenes", "shaders")
APPLICATIONS = ("viewer.cli", "viewer.figures", "viewer.bench")
MAX_LINES = 350
HARD_MAX_LINES = 420

#: baker's stage packages, in pipeline order, and the packages each may import
STAGES = {
    "common": set(),
    "gltf": {"common"},
    "meshes": {"common", "gltf"},
    "uvs": {"common", "meshes"},
    "texels": {"common", "gltf", "meshes", "uvs"},
    "rays": {"common"},
    "environments": {"common"},
    "bundle": {"common", "gltf", "texels"},
    "shading": {"common", "gltf", "meshes", "uvs", "texels", "rays", "environments", "bundle"},
    "pipeline": {"common", "gltf", "meshes", "uvs", "texels", "rays", "environments", "bundle"},
}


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


def _stage(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if parts[0] == "baker" and len(parts) > 2 else None


def stage_violations(graph) -> list[tuple[str, str]]:
    out = []
    for a, b in graph.edges:
        sa, sb = _stage(a), _stage(b)
        if sa and sb and sa != sb and sb not in STAGES[sa]:
            out.append((a, b))
    return sorted(out)


def test_baker_is_its_stage_packages():
    """Every baker module lives in a stage package (the top holds only the package's map)."""
    top = sorted(p.name for p in (ROOT / "baker").glob("*.py"))
    assert top == ["__init__.py"]
    packages = sorted(p.parent.name for p in (ROOT / "baker").glob("*/__init__.py"))
    assert packages == sorted(STAGES)


def test_stages_import_only_earlier_stages(graph):
    assert stage_violations(graph) == []


def test_stage_packages_say_what_they_hold():
    """Each stage package's docstring is its map: it names every module of the package."""
    missing = []
    for stage in STAGES:
        doc = ast.get_docstring(ast.parse((ROOT / "baker" / stage / "__init__.py").read_text())) or ""
        missing += [f"baker.{stage}.{p.stem}" for p in sorted((ROOT / "baker" / stage).glob("*.py"))
                    if p.stem != "__init__" and p.stem not in doc]
    assert missing == []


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
    assert graph.has_edge("baker.pipeline.bake", "baker.rays.visibility")
    assert graph.has_edge("viewer.cli.view", "viewer.scene")       # inside a function
    g = graph.copy()
    g.add_edge("baker.rays.visibility", "baker.pipeline.bake")
    assert list(nx.simple_cycles(g))
    g.add_edge("baker.meshes.load", "baker.rays.raytrace")          # mesh input importing rays
    g.add_edge("baker.environments.irradiance", "baker.meshes.mesh")
    assert stage_violations(g) == [("baker.environments.irradiance", "baker.meshes.mesh"),
                                   ("baker.meshes.load", "baker.rays.raytrace"),
                                   ("baker.rays.visibility", "baker.pipeline.bake")]


def test_no_module_is_much_over_400_lines():
    long = [f"{name} ({path.read_text().count(chr(10))} lines)" for name, path in modules().items()
            if path.read_text().count("\n") > HARD_MAX_LINES]
    assert long == []


def test_the_code_cites_only_the_repository():
    """Docstrings and comments cite docs/ (a clone has no ../shared/DESIGN.md), and say what is,
    not which issue it came from (that history is git's)."""
    pattern = re.compile(r"DESIGN\.md|\bissues? [0-9]+")
    sources = [p for pkg in PACKAGES + ("tests",) for p in sorted((ROOT / pkg).rglob("*"))
               if p.suffix in (".py", ".glsl") and "node_modules" not in p.parts]
    found = [f"{p.relative_to(ROOT)}:{i}" for p in sources
             for i, line in enumerate(p.read_text().splitlines(), 1)
             if pattern.search(line) and p.name != "test_layout.py"]
    assert found == []
    assert pattern.search("as DESIGN.md says") and pattern.search("(issue 12)")   # the pattern sees them


def test_long_modules_say_why():
    """A module above about 350 lines states the reason in its docstring ("Length: ...")."""
    long = []
    for name, path in modules().items():
        text = path.read_text()
        if text.count("\n") > MAX_LINES and "Length:" not in (ast.get_docstring(ast.parse(text)) or ""):
            long.append(f"{name} ({text.count(chr(10))} lines)")
    assert long == []
