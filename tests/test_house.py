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
    """docs/_ext/layers.py (the picture on docs/guide/architecture.md, "Design of the code") reads
    the same imports: every package edge the cycle check sees is an edge of its graph, each part
    one row above all it imports; the picture is a real PNG."""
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


# --- imports written inside functions -------------------------------------------------------------
# A lazy import of one of invpend's own modules stays only where it defers something: a command's
# whole layer, or a heavy third-party library that the importing module does not load already.

#: third-party libraries whose import a command that does not use them must not pay (python-control
#: alone costs 1.3-1.7 s here; numba loads its compiler; pydantic and scipy's larger subpackages a
#: tenth of a second each; numpy itself: the CLI parses its arguments and refuses bad ones before it
#: loads numpy), matched on the first component of the module name, scipy by subpackage
HEAVY = ("numpy", "matplotlib", "panel", "bokeh", "param", "casadi", "osqp", "dask", "distributed", "pyarrow",
         "gymnasium", "pygame", "sympy", "control", "numba", "llvmlite", "pydantic", "pydantic_core", "scipy",
         "pandas", "playwright", "PIL")  # fmt: skip

#: the command layers: what one command runs and the others never load.  The CLI's handlers (and the
#: package's top, whose ``invpend.tune`` starts a whole tool) load the layer of the command they run
#: when it runs: ``invpend lqr`` does not import the sweep planner, the report, the studio, the
#: writers, the tuner or the identifier.  Below the CLI a layer imports what it uses at its top.
COMMAND_LAYERS = ("app", "documents", "studio", "writers", "tuning", "identify", "envs", "plotting", "cli")


def _is_type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _import_nodes(tree: ast.AST, *, inside: bool):
    """The import statements at module level (``inside`` False: run on import, ``if TYPE_CHECKING``
    blocks left out) or inside functions (True), each with whether it is inside a function."""

    def walk(node, in_fn):
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                if in_fn == inside:
                    yield child
            fn = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            yield from walk(child, in_fn or fn)

    yield from walk(tree, False)


def _targets(node, mod: str, is_pkg: bool, known: set[str]) -> list[str]:
    """The modules an import statement loads: invpend's (``invpend.x.y``) and third-party ones."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = node.module or ""
    if node.level:
        parts = mod.split(".") if is_pkg else mod.split(".")[:-1]
        parts = parts[: len(parts) - (node.level - 1)]
        base = ".".join(parts + ([node.module] if node.module else []))
    return [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]


class _Imports:
    """invpend's modules: what each loads when imported (module level, transitively) and its lazy imports."""

    def __init__(self, src: Path):
        self.src, self.top = src, src.name
        self.paths = {_module_name(p, src): p for p in sorted(src.rglob("*.py")) if "__pycache__" not in p.parts}
        self.trees = {m: ast.parse(p.read_text(encoding="utf-8")) for m, p in self.paths.items()}
        self._closure: dict[str, frozenset[str]] = {}

    def _own(self, name: str) -> str | None:
        while name and name not in self.paths:
            name = name.rpartition(".")[0]
        return name or None

    def _direct(self, mod: str, *, inside: bool) -> list[tuple[int, str]]:
        is_pkg = self.paths[mod].name == "__init__.py"
        known = set(self.paths)
        return [
            (node.lineno, t)
            for node in _import_nodes(self.trees[mod], inside=inside)
            for t in _targets(node, mod, is_pkg, known)
        ]

    def loads(self, name: str) -> frozenset[str]:
        """Every module importing ``name`` runs (its packages' ``__init__`` too): invpend's and third-party."""
        own = self._own(name) if name.split(".")[0] == self.top else None
        if own is None:
            return frozenset({name})
        if own in self._closure:
            return self._closure[own]
        self._closure[own] = frozenset({own})  # no cycle (test_imports_point_one_way); a guard all the same
        out = {own}
        parent = own.rpartition(".")[0]
        if parent:
            out |= self.loads(parent)
        for _, t in self._direct(own, inside=False):
            out |= self.loads(t)
        self._closure[own] = frozenset(out)
        return self._closure[own]

    def heavy(self, names) -> set[str]:
        """The heavy third-party modules among ``names`` (scipy by subpackage: scipy.linalg, scipy.optimize)."""
        out = set()
        for n in names:
            first = n.split(".")[0]
            if first in HEAVY:
                out.add(".".join(n.split(".")[:2]) if first == "scipy" else first)
        return out

    def lazy(self):
        """(module, line, target, why) for every lazy import of an invpend module; ``why`` is None
        where it defers nothing (it belongs at the top of the module)."""
        for mod in self.paths:
            for line, t in self._direct(mod, inside=True):
                if t.split(".")[0] != self.top:
                    continue
                target = self._own(t)
                new = self.heavy(self.loads(target)) - self.heavy(self.loads(mod))
                layer = target.split(".")[1] if target.count(".") else ""
                own_layer = mod.split(".")[1] if mod.count(".") else ""
                if new:
                    why = "heavy: " + ", ".join(sorted(new))
                elif layer in COMMAND_LAYERS and own_layer in ("cli", "") and layer != own_layer:
                    why = f"command layer: {layer}"
                else:
                    why = None
                yield mod, line, target, why


def test_lazy_imports_defer_something():
    """Every import of an invpend module written inside a function defers a heavy library the
    importing module does not load already, or (in the CLI's handlers and the package's top) a
    command's layer; the rest are at the top of their module.  ``python tests/test_house.py``
    prints the classification."""
    idle = [f"{m}:{line} imports {t}" for m, line, t, why in _Imports(SRC).lazy() if why is None]
    assert idle == [], "lazy imports that defer nothing (move them to the module's top):\n" + "\n".join(idle)


def test_a_lazy_import_that_defers_nothing_is_found(tmp_path):
    """The check can fail: a lazy import of a light module is found; one of a module that imports
    numpy (from a module that does not), and a CLI handler's of a command layer, are not."""
    src = _write(
        tmp_path,
        {
            "__init__.py": "",
            "errors.py": "",
            "numeric.py": "import numpy as np\n",
            "cli/__init__.py": "def cmd():\n    from ..writers import out\n",
            "writers/__init__.py": "",
            "writers/out.py": "",
            "model.py": "def f():\n    from .errors import E\n\ndef g():\n    from . import numeric\n",
        },
    )
    found = {(m, t): why for m, _, t, why in _Imports(src).lazy()}
    assert found == {
        ("pkg.model", "pkg.errors"): None,
        ("pkg.model", "pkg.numeric"): "heavy: numpy",
        ("pkg.cli", "pkg.writers.out"): "command layer: writers",
    }


if __name__ == "__main__":  # the classification of every lazy import of an invpend module
    import collections

    rows = list(_Imports(SRC).lazy())
    for why, n in collections.Counter(why or "defers nothing" for *_, why in rows).most_common():
        print(f"{n:4d}  {why}")
    print(f"{len(rows):4d}  in all")


def _layers():
    spec = importlib.util.spec_from_file_location("layers", ROOT / "docs" / "_ext" / "layers.py")
    layers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layers)
    return layers


def test_the_tiers_point_down():
    """The picture's tiers hold in the code: every package imports only its own tier or tiers
    below; the writers sit at the top with what writes through them (documents, studio) and the
    command line; every part has a tier."""
    layers = _layers()
    graph = layers.package_graph(SRC)
    assert set(graph) <= set(layers.ROLE), f"parts without a tier: {sorted(set(graph) - set(layers.ROLE))}"
    up = [(a, b) for a, bs in graph.items() for b in bs if layers.tier(b) > layers.tier(a)]
    assert up == [], f"imports up to a higher tier: {up}"
    assert {p for p in graph if layers.ROLE[p] == "top"} >= {"writers", "documents", "studio", "cli"}
    assert layers.TIERS[-1] == "top"
    with pytest.raises(ValueError, match="plotting .users. imports writers from a higher tier"):
        layers.levels(graph | {"plotting": graph["plotting"] | {"writers"}})
