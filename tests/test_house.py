"""The house rules the suite can hold: imports point one way (no cycle between modules or between
packages, imports written inside functions counted).

The measure is ``house_check.py`` (``../shared/tools/`` from the project root, where CI has it
too); when it is absent, the same cycle rule runs from the small copy below, which is checked
against the tool whenever both are there.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "invpend"
TOOL = ROOT.parent / "shared" / "tools" / "house_check.py"


def _tool():
    if not TOOL.is_file():
        return None
    spec = importlib.util.spec_from_file_location("house_check", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph(src: Path) -> dict[str, set[str]]:
    """Module -> the project's modules it imports, anywhere in the file (functions included)."""
    top = src.name
    mods = {_module_name(p, src): p for p in sorted(src.rglob("*.py")) if "__pycache__" not in p.parts}
    known = set(mods)
    graph = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                if node.level > 1:
                    base = base[: len(base) - (node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else [])) if node.level else (node.module or "")
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
            for t in names:
                if not (t == top or t.startswith(top + ".")):
                    continue
                t = (
                    t
                    if t in known
                    else next((k for k in sorted(known, key=len, reverse=True) if t.startswith(k + ".")), t)
                )
                if t in known and t != mod and not mod.startswith(t + "."):
                    graph[mod].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), each sorted."""
    index, low, on, stack, out = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in list(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _own_check(src: Path) -> dict:
    graph = _graph(src)
    top = src.name
    pkg = lambda m: m.split(".")[1] if "." in m else top  # noqa: E731
    packages: dict[str, set[str]] = {}
    for a, bs in graph.items():
        for b in bs:
            if pkg(a) != pkg(b) and top not in (pkg(a), pkg(b)):
                packages.setdefault(pkg(a), set()).add(pkg(b))
    return {"modules": _cycles(graph), "packages": _cycles(packages)}


def cycles(src: Path) -> dict:
    """Module and package cycles of the package at ``src``: the tool's, else the copy's."""
    tool = _tool()
    if tool is None:
        return _own_check(src)
    c = tool.check(src, 100, 800)["cycles"]
    return {"modules": sorted(c["modules"]), "packages": sorted(c["packages"])}


def test_imports_point_one_way():
    c = cycles(SRC)
    assert c["modules"] == [], f"module import cycles: {c['modules']}"
    assert c["packages"] == [], f"package import cycles: {c['packages']}"


def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        p = root / "pkg" / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    return root / "pkg"


def test_a_lazy_import_that_closes_a_cycle_is_found(tmp_path):
    """The check can fail: an import inside a function that points back up is a package cycle,
    and a module pair importing each other is a module cycle."""
    src = _write(
        tmp_path,
        {
            "__init__.py": "",
            "low/__init__.py": "",
            "low/a.py": "def f():\n    from ..high import b\n",
            "high/__init__.py": "",
            "high/b.py": "from ..low import a\n",
            "sim/__init__.py": "",
            "sim/x.py": "from .y import Y\nX = 1\n",
            "sim/y.py": "from . import x\nY = 2\n",
        },
    )
    c = cycles(src)
    assert c["packages"] == [["high", "low"]]
    assert ["pkg.high.b", "pkg.low.a"] in c["modules"] and ["pkg.sim.x", "pkg.sim.y"] in c["modules"]
    clean = _write(
        tmp_path / "clean",
        {
            "__init__.py": "",
            "low/__init__.py": "",
            "low/a.py": "",
            "high/__init__.py": "",
            "high/b.py": "from ..low import a\n",
        },
    )
    assert cycles(clean) == {"modules": [], "packages": []}


@pytest.mark.skipif(not TOOL.is_file(), reason="house_check.py is not beside the project (../shared/tools)")
def test_the_copy_finds_what_the_tool_finds(tmp_path):
    """The fallback copy and the tool agree, on the project and on a package with cycles."""
    assert _own_check(SRC) == cycles(SRC)
    src = _write(
        tmp_path,
        {
            "__init__.py": "",
            "a/__init__.py": "",
            "a/m.py": "def f():\n    import pkg.b.n\n",
            "b/__init__.py": "",
            "b/n.py": "from ..a import m\n",
        },
    )
    assert _own_check(src) == cycles(src) != {"modules": [], "packages": []}


def test_the_design_page_draws_the_layers_from_the_imports(tmp_path):
    """docs/_ext/layers.py (the picture on the docs' design page) reads the same imports: every
    package edge the cycle check sees is an edge of its graph, each part one row above all it
    imports; the picture is a real PNG."""
    spec = importlib.util.spec_from_file_location("layers", ROOT / "docs" / "_ext" / "layers.py")
    layers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layers)
    graph = layers.write(SRC, tmp_path)
    rows = layers.levels(graph)
    assert all(rows[a] > rows[b] for a, bs in graph.items() for b in bs)
    for a, bs in _graph(SRC).items():
        for b in bs:
            pa, pb = a.split(".")[1:2], b.split(".")[1:2]
            if pa and pb and pa != pb and "data" not in (pa[0], pb[0]):
                assert pb[0] in graph[pa[0]], f"{a} imports {b}"
    assert (tmp_path / "layers.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert all(f"`{p}" in (tmp_path / "layers.md").read_text() for p in graph)


def _imports_from(module: str, roots) -> list[tuple[str, int, str]]:
    """(file, line, name) of every ``from <module> import name`` under ``roots`` (relative imports
    inside the package resolved)."""
    out = []
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            inside = SRC in path.parents
            mod = _module_name(path, SRC) if inside else ""
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if not isinstance(node, ast.ImportFrom):
                    continue
                target = node.module or ""
                if node.level and inside:
                    base = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                out += [(str(path.relative_to(ROOT)), node.lineno, a.name) for a in node.names if target == module]
    return out


def _top_level_names(path: Path) -> set[str]:
    """The names a module defines itself (functions, classes, assignments), not those it imports."""
    names = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                names |= {n.id for n in ast.walk(t) if isinstance(n, ast.Name)}
    return names


def test_the_loop_is_no_re_export():
    """``sim.loop`` runs a loop; the loop's parts are imported from where they are defined
    (``sim.blocks``, ``sim.settings``, ``sim.trajectory``), by the library, the tests, the
    benchmarks and the examples alike, and ``__all__`` lists only what it defines."""
    loop = SRC / "sim" / "loop.py"
    own = _top_level_names(loop)
    roots = [ROOT / d for d in ("src", "tests", "benchmarks", "examples") if (ROOT / d).is_dir()]
    wrong = [f"{f}:{line} {name}" for f, line, name in _imports_from("invpend.sim.loop", roots) if name not in own]
    assert wrong == [], f"imported from invpend.sim.loop, defined elsewhere: {wrong}"
    from invpend.sim import loop as module

    assert set(module.__all__) <= own
