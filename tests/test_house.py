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
