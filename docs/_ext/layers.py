"""The layers of invpend as a picture and a table, read from the code's imports at build time.

Every ``import`` of invpend's own modules counts, those written inside functions too (as
``house_check.py`` counts them). Each part (a package, or a module at the top) belongs to a tier
(:data:`ROLE`, in the order of :data:`TIERS`); a part imports only parts of its own tier or of
tiers below it (:func:`levels` refuses anything else), and within its tier it sits one row above
the highest part of the tier it imports. The arrows are the imports that no longer path already
implies (the transitive reduction), each pointing down from the importer to what it imports.
"""

from __future__ import annotations

import ast
from pathlib import Path

#: what each part is, in a few words (the picture's colour; a part not named here is "other")
ROLE = {
    "errors": "ground floor",
    "conventions": "ground floor",
    "params": "ground floor",
    "readers": "ground floor",
    "extras": "ground floor",
    "_compat": "ground floor",
    "models": "core",
    "specs": "core",
    "analysis": "core",
    "design": "core",
    "sim": "core",
    "app": "application",
    "tuning": "application",
    "envs": "users",
    "identify": "users",
    "plotting": "users",
    # what a command delivers: result folders (writers), the report and the studies (documents,
    # which write their folders through writers), the studio (which exports gains through
    # writers), and the command line: one tier, the top
    "writers": "top",
    "documents": "top",
    "studio": "top",
    "cli": "top",
    "__main__": "top",
}
#: the tiers from the bottom up: an import points to its own tier or one below
TIERS = ("ground floor", "core", "application", "users", "top")
COLOUR = {
    "ground floor": "#eaeded",
    "core": "#d6eaf8",
    "application": "#fdebd0",
    "users": "#e8f8f5",
    "top": "#f5eef8",
    "other": "#ffffff",
}


def _module(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_graph(src: Path) -> dict[str, set[str]]:
    """Part -> the parts it imports (a part: a package, or a module at the top), invpend's own only."""
    top = src.name
    mods = {_module(p, src): p for p in sorted(src.rglob("*.py")) if "__pycache__" not in p.parts}
    part = {m: (m.split(".")[1] if "." in m else None) for m in mods}
    graph = {p: set() for p in part.values() if p is not None and p != "data"}
    for mod, path in mods.items():
        a = part[mod]
        if a is None or a == "data":
            continue
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [n.name for n in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                if node.level > 1:
                    base = base[: len(base) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else [])) if node.level else node.module or ""
                targets = [f"{name}.{n.name}" for n in node.names] if name == top else [name]
            for t in targets:
                bits = t.split(".")
                if bits[0] == top and len(bits) > 1 and bits[1] in graph and bits[1] != a:
                    graph[a].add(bits[1])
    return graph


def tier(p: str) -> int:
    """The tier of a part, 0 the ground floor (a part :data:`ROLE` does not name: with the users)."""
    return TIERS.index(ROLE.get(p, "users"))


def levels(graph: dict[str, set[str]]) -> dict[str, int]:
    """Row of each part: the tiers stacked from the ground floor up, each as many rows high as it
    needs; in its tier a part sits one row above the highest part of the tier it imports.

    Raises
    ------
    ValueError
        For an import cycle, or an import of a part in a higher tier.
    """
    for p, qs in graph.items():
        up = sorted(q for q in qs if tier(q) > tier(p))
        if up:
            raise ValueError(f"{p} ({TIERS[tier(p)]}) imports {', '.join(up)} from a higher tier")
    inner: dict[str, int] = {}

    def level(p, seen=()):
        if p in seen:
            raise ValueError(f"import cycle through {' -> '.join((*seen, p))}")
        if p not in inner:
            same = [q for q in graph[p] if tier(q) == tier(p)]
            inner[p] = 1 + max((level(q, (*seen, p)) for q in same), default=-1)
        return inner[p]

    for p in graph:
        level(p)
    height = [1 + max((inner[p] for p in graph if tier(p) == k), default=-1) for k in range(len(TIERS))]
    return {p: sum(height[: tier(p)]) + inner[p] for p in graph}


def reduction(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The imports no longer path implies (the graph is acyclic: :func:`levels` says so if not)."""

    def reach(p):
        seen, todo = set(), list(graph[p])
        while todo:
            q = todo.pop()
            if q not in seen:
                seen.add(q)
                todo.extend(graph[q])
        return seen

    return {p: {q for q in qs if not any(q in reach(r) for r in qs if r != q)} for p, qs in graph.items()}


def table(graph: dict[str, set[str]]) -> str:
    """Markdown: each part, its row and what it imports, top row first."""
    lv = levels(graph)
    rows = ["| part | row | what it is | imports (invpend's own) |", "|---|---|---|---|"]
    for p in sorted(graph, key=lambda p: (-lv[p], p)):
        name = (
            f"`{p}/`"
            if p not in ("errors", "conventions", "params", "readers", "extras", "__main__")
            else f"`{p}.py`"
        )
        rows.append(f"| {name} | {lv[p]} | {ROLE.get(p, 'other')} | {', '.join(sorted(graph[p])) or '-'} |")
    return "\n".join(rows) + "\n"


def picture(graph: dict[str, set[str]], path: Path) -> None:
    """The parts in rows (the ground floor at the bottom), an arrow per import of the reduction."""
    from matplotlib.figure import Figure
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Rectangle

    lv, red = levels(graph), reduction(graph)
    rows: dict[int, list[str]] = {}
    for p in sorted(graph, key=lambda p: (ROLE.get(p, "other"), p)):
        rows.setdefault(lv[p], []).append(p)
    rows = {y: rows.get(y, []) for y in range(max(rows) + 1)}
    width = max(len(r) for r in rows.values())
    fig = Figure(figsize=(1.55 * width + 2.3, 1.05 * len(rows) + 0.8), dpi=110)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-1.3, width + 0.2)
    ax.set_ylim(-0.6, len(rows) - 0.1)
    ax.axis("off")
    where, w, h = {}, 0.9, 0.42
    for y, parts in rows.items():
        x0 = (width - len(parts)) / 2
        for i, p in enumerate(parts):
            where[p] = (x0 + i + 0.5, y)
    for p, qs in red.items():
        for q in qs:
            (x1, y1), (x2, y2) = where[p], where[q]
            # an import that skips rows bends around the boxes between (right if it goes right, else left)
            bend = 0.0 if y1 - y2 == 1 else (0.35 if x2 >= x1 else -0.35)
            ax.add_patch(FancyArrowPatch((x1, y1 - h / 2), (x2, y2 + h / 2), arrowstyle="-|>", mutation_scale=9,
                                         connectionstyle=f"arc3,rad={bend}", color="#7f8c8d", linewidth=0.8,
                                         shrinkA=0, shrinkB=1, zorder=1))  # fmt: skip
    for p, (x, y) in where.items():
        colour = COLOUR[ROLE.get(p, "other")]
        box = FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.02", zorder=2, alpha=0.85,
                             facecolor=colour, edgecolor="#34495e", linewidth=0.9)  # fmt: skip
        ax.add_patch(box)
        ax.text(x, y, p, ha="center", va="center", fontsize=9, family="monospace", zorder=3)
    for role in TIERS:  # each tier a band behind its rows, named at the left
        ys = [y for p, (_, y) in where.items() if ROLE.get(p, "users") == role]
        if not ys:
            continue
        lo, hi = min(ys) - 0.45, max(ys) + 0.45
        ax.add_patch(Rectangle((-1.28, lo), width + 1.45, hi - lo, facecolor=COLOUR[role], alpha=0.35,
                               edgecolor="none", zorder=0))  # fmt: skip
        ax.text(-1.22, hi - 0.08, role, va="top", fontsize=8, style="italic", color="#34495e")
    fig.savefig(path, metadata={"Software": None})


def write(src: Path, out: Path) -> dict[str, set[str]]:
    """``out/layers.png`` and ``out/layers.md`` for the package at ``src``; the graph."""
    graph = package_graph(src)
    out.mkdir(parents=True, exist_ok=True)
    picture(graph, out / "layers.png")
    (out / "layers.md").write_text(table(graph), encoding="utf-8")
    return graph
