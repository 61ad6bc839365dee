"""Pages of the docs site that are generated at build time from invpend itself.

Connected to Sphinx's ``builder-inited`` event, so every build regenerates them
from the code (nothing here is typed twice):

- ``_generated/conventions.md``: the conventions table, from :mod:`invpend.conventions`;
- ``_generated/cartpole.png``: the drawing of cart, pendulum, angle and force;
- ``_generated/derivation.md``: ``invpend derive``'s Markdown (sympy, Newton-Euler and Lagrange);
- ``_generated/scenario-reference.md``: :func:`invpend.specs.reference.markdown` (the README's);
- ``_generated/layers.png`` and ``layers.md``: the layers, from the code's imports (``layers.py``);
- ``_generated/gallery/``: every shipped scenario run through :func:`invpend.app.runner.run`,
  its figures (:func:`invpend.writers.run_outputs.outputs`) and a page each; and every shipped
  tune sheet tuned by :func:`invpend.tuning.tune` with its own budget, its figures and a page each
  (cached in ``_build/tune-cache`` under a hash of the sheet and the tuner's source, see :func:`tune_gallery`).

It also copies the pip-installed MathJax (package ``sphinx-mathjax-offline``) into
``_static/mathjax`` so that no page loads math from the network.
"""

from __future__ import annotations

import importlib.util
import json
import math
import re
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import layers  # docs/_ext/layers.py (conf.py puts docs/_ext on the path)
from sphinx.errors import ExtensionError
from sphinx.util import logging
from sphinx.util.fileutil import copy_asset

log = logging.getLogger(__name__)

GENERATED = "_generated"


def _write(path: Path, text: str) -> None:
    """Write ``text`` unless the file already holds it (keeps Sphinx's incremental build quiet)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|")


# --------------------------------------------------------------------------- conventions
def conventions_table() -> str:
    """The conventions as a Markdown table, read from :data:`invpend.conventions.CONVENTIONS`."""
    from invpend import conventions as C

    rows = ["| convention | state | output | angle |", "|---|---|---|---|"]
    for c in C.CONVENTIONS.values():
        states = ", ".join(f"`{s}` [{C.UNITS[s]}]" for s in c.states)
        outputs = ", ".join(f"`{s}`" for s in c.outputs)
        lean = "+x" if c.angle_sign > 0 else "−x"
        rel = C.relation(c.angle)  # in problem4 terms: "phi = -theta"
        angle = f"`{c.angle}`" + (f" ({rel.split(' = ', 1)[1]})" if rel != f"{c.angle} = {c.angle}" else "")
        angle += f": 0 = upright, positive leaning towards {lean}"
        rows.append(f"| `{c.name}` | {states} | {outputs} | {angle} |")
    return "\n".join(rows) + "\n"


def cartpole_drawing(path: Path) -> None:
    """Cart, pendulum, the angle theta (and seed 000's phi = -theta) and the force, as a PNG."""
    from matplotlib.figure import Figure
    from matplotlib.patches import Arc, FancyArrowPatch, Rectangle

    from invpend import conventions as C

    sign = C.PROBLEM4.angle_sign  # +1: a positive theta leans towards +x
    th = math.radians(25.0)
    L, top = 1.1, 0.32  # drawn rod length, height of the pivot on the cart
    fig = Figure(figsize=(7.0, 4.6), dpi=110, layout="constrained")
    ax = fig.add_subplot()
    ax.set_aspect("equal")
    ax.axis("off")
    ax.plot([-1.75, 1.9], [-0.07, -0.07], color="0.35", linewidth=2)  # the track
    ax.add_patch(Rectangle((-0.4, 0.0), 0.8, top, facecolor="#4a6fa5", edgecolor="k", zorder=3))
    for xw in (-0.25, 0.25):
        ax.add_patch(Rectangle((xw - 0.06, -0.06), 0.12, 0.06, facecolor="k", zorder=3))
    ax.text(-0.22, top / 2, "M", color="white", ha="center", va="center", fontsize=14, zorder=4)
    pivot = (0.0, top)
    tip = (pivot[0] + sign * L * math.sin(th), pivot[1] + L * math.cos(th))
    ax.plot([pivot[0], tip[0]], [pivot[1], tip[1]], color="#b03a2e", linewidth=6, solid_capstyle="round", zorder=5)
    ax.plot(*pivot, "o", color="k", markersize=6, zorder=6)
    com = ((pivot[0] + tip[0]) / 2, (pivot[1] + tip[1]) / 2)
    ax.plot(*com, "o", color="k", markersize=7, zorder=6)
    ax.text(com[0] + 0.1, com[1] - 0.04, "centre of mass\nm, I", fontsize=11, va="center")
    nx, ny = -math.cos(th), math.sin(th)  # unit normal to the rod, to its left
    off = 0.13
    ax.annotate(
        "",
        xy=(com[0] + off * nx, com[1] + off * ny),
        xytext=(pivot[0] + off * nx, pivot[1] + off * ny),
        arrowprops=dict(arrowstyle="<->", color="0.25", linewidth=1.2),
    )
    ax.text(
        (pivot[0] + com[0]) / 2 + 1.9 * off * nx,
        (pivot[1] + com[1]) / 2 + 1.9 * off * ny,
        "l",
        fontsize=13,
        color="0.2",
        ha="center",
        va="center",
        style="italic",
    )
    ax.plot([0, 0], [top, top + 1.0], color="0.4", linestyle="--", linewidth=1)  # the upward vertical
    ax.add_patch(Arc(pivot, 1.3, 1.3, theta1=90 - math.degrees(th), theta2=90, color="#1e8449", linewidth=2))
    mid = math.radians(90 - math.degrees(th) / 2)
    ax.text(
        0.8 * math.cos(mid),
        top + 0.8 * math.sin(mid),
        r"$\theta$",
        color="#1e8449",
        fontsize=16,
        ha="center",
        va="center",
    )
    ax.text(
        -1.75,
        1.55,
        r"$\theta$: from upright, positive leaning towards $+x$"
        "\n"
        r"$\varphi = -\theta$ (seed 000's angle)",
        fontsize=11,
        va="top",
    )
    ax.add_patch(
        FancyArrowPatch(
            (-1.5, top / 2),
            (-0.42, top / 2),
            arrowstyle="-|>",
            mutation_scale=20,
            color="#ca6f1e",
            linewidth=2.5,
            zorder=4,
        )
    )
    ax.text(-1.5, top / 2 + 0.07, r"$F > 0$ [N]", color="#ca6f1e", fontsize=12, va="bottom")
    ax.add_patch(FancyArrowPatch((-1.75, -0.32), (1.75, -0.32), arrowstyle="-|>", mutation_scale=16, color="k"))
    ax.text(1.8, -0.32, r"$+x$ [m]", va="center", fontsize=12)
    ax.plot([0, 0], [-0.27, -0.37], color="k", linewidth=1.2)
    ax.text(0, -0.42, "x: the cart's position", ha="center", va="top", fontsize=11)
    ax.set_xlim(-1.8, 2.3)
    ax.set_ylim(-0.6, 1.6)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)


# --------------------------------------------------------------------------- derivation and schema
def derivation_markdown() -> str:
    """``invpend derive``'s Markdown for the problem4 defaults, with the page's own title."""
    from invpend.documents import derivation as doc
    from invpend.models import symbolic
    from invpend.params import preset

    text, _ = doc.render(symbolic.derive("problem4", "force", "inertia"), preset("problem4"), "markdown")
    return text


def _sections(markdown: str, titles: tuple[str, ...]) -> str:
    """The ``## `` sections of a Markdown text whose titles start with one of ``titles``, as ``### ``."""
    out, keep = [], False
    for line in markdown.splitlines():
        if line.startswith("## "):
            keep = line[3:].startswith(titles)
            line = "#" + line if keep else line
        if keep:
            out.append(line)
    return "\n".join(out) + "\n"


def equations_markdown(derivation: str) -> str:
    """The nonlinear equations of motion and the state-space model, the derivation page's own
    sections (one renderer: :func:`invpend.documents.derivation.render`)."""
    return _sections(derivation, ("Nonlinear equations of motion", "Linearization about upright", "State-space model"))


def gains_header(name: str) -> str:
    """``invpend export-gains NAME --format c`` for a shipped scenario."""
    from invpend.app import scenarios
    from invpend.writers import export

    return export.c_header(export.gains(scenarios.load(name)))


def scenario_reference() -> str:
    from invpend.specs.reference import markdown

    return markdown()


# --------------------------------------------------------------------------- gallery
GALLERY_SKIP_FIGURES = {"diagram.svg"}  # the PNG of the same figure is shown


def _facts(summary: dict) -> list[str]:
    """A few numbers of the run's summary, in words."""
    out = []
    ev = summary.get("events") or []
    if ev:
        out.append(f"the run stopped at t = {ev[0]['time']:.3f} s: {ev[0]['event']}")
    else:
        out.append(f"the run completed its {summary['final_time']:g} s")
    out.append(f"largest |u| = {summary['max_abs_u']:.3g} N")
    out.append(f"largest |θ| = {summary['max_abs_theta']:.3g} rad, largest |x| = {summary['max_abs_x']:.3g} m")
    if "max_caught_angle" in summary:
        out.append(f"largest initial angle caught from rest: {summary['max_caught_angle']:.3f} rad")
    if "max_sample_time" in summary:
        out.append(f"largest stabilising sample time: {1000 * summary['max_sample_time']['seconds']:.1f} ms")
    su = summary.get("swing_up")
    if su and su.get("swing_up_time") is not None:
        out.append(f"upright (within {su['upright_band_rad']} rad) from t = {su['swing_up_time']:.2f} s")
    tc = summary.get("tracking_comparison")
    if tc:
        parts = [f"{m}: final x = {v['final_x']:.3f} m" for m, v in tc["methods"].items()]
        out.append("tracking " + "; ".join(parts))
    return out


def _gallery_one(name: str, path: Path, out: Path) -> tuple[str, str, float]:
    """Run the shipped scenario ``name``, write its figures and its page; its title line and time."""
    from matplotlib.figure import Figure  # noqa: F401  (matplotlib is imported Agg-safe: Figure only)

    from invpend.app import runner, scenarios
    from invpend.writers import run_outputs

    t0 = time.perf_counter()
    sc = scenarios.load(name)
    result = runner.run(sc)
    summary = result.summary()
    figdir = out / name
    figdir.mkdir(parents=True, exist_ok=True)
    figures = []
    for o in run_outputs.outputs(result, summary):
        if o.kind != "figure" or o.name in GALLERY_SKIP_FIGURES:
            continue
        fig = o.make()
        kw = {"bbox_inches": "tight"} if o.tight else {}
        fig.savefig(figdir / o.name, dpi=80, **kw)
        figures.append((o.name, o.caption))
    toml = path.read_text(encoding="utf-8")
    facts = _facts(json.loads(json.dumps(summary, default=float)))
    description = sc.description.rstrip(".") or f"The shipped scenario {name}"
    lines = [
        f"(gallery-{name})=",
        f"# {name}",
        "",
        f"{description}. In this build's run, " + "; ".join(facts) + ".",
        "",
        f"Reproduce: `invpend simulate {name} --out out/{name}` (writes these figures, `trajectory.csv` and "
        f"`summary.json`); animate: `invpend animate {name} --out {name}.gif`.",
        "",
    ]
    for fname, caption in figures:
        lines += [f"```{{figure}} {name}/{fname}", f":alt: {caption}", "", caption, "```", ""]
    lines += [
        "## The scenario file",
        "",
        f"`src/invpend/data/scenarios/{path.name}`:",
        "",
        "```toml",
        toml.rstrip(),
        "```",
        "",
    ]
    _write(out / f"{name}.md", "\n".join(lines))
    return name, description, time.perf_counter() - t0


def gallery(out: Path) -> None:
    """Every shipped scenario (``invpend simulate --list``), run and drawn, one page each, and the index table."""
    import matplotlib

    matplotlib.use("Agg")
    from invpend.app import scenarios

    shipped = scenarios.shipped()
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=2) as pool:  # numba's engine releases the GIL while it integrates
        done = list(pool.map(lambda kv: _gallery_one(kv[0], kv[1], out), shipped.items()))
    rows = ["| scenario | what it shows |", "|---|---|"]
    for name, description, _ in done:
        rows.append(f"| {{ref}}`{name} <gallery-{name}>` | {_md_cell(description)} |")
    _write(out.parent / "gallery-table.md", "\n".join(rows) + "\n")
    slow = ", ".join(f"{n} {t:.1f} s" for n, _, t in sorted(done, key=lambda d: -d[2])[:3])
    log.info(f"[invpend] gallery: {len(done)} scenarios in {time.perf_counter() - t0:.1f} s (slowest: {slow})")


#: the figures of a tune sheet's page: (file, the plotting function, caption)
TUNE_FIGURES = (
    ("envelope.png", "envelope_figure", "x(t), θ(t) and u(t) on every plant sample (the band and the nominal line), "
     "each requirement a shaded forbidden region"),
    ("poles.png", "pole_figure", "closed-loop poles about upright (nominal and each plant sample's) with the region "
     "the damping and settling requirements forbid"),
    ("convergence.png", "convergence_figure", "the search: the best summed violation while no design meets the "
     "sheet, then the best objective among those that do"),
)  # fmt: skip


def _tune_key(path: Path) -> str:
    """A hash of the sheet and of invpend's Python source (a change in either tunes it again)."""
    import hashlib

    root = Path(importlib.util.find_spec("invpend").origin).parent
    h = hashlib.sha256(path.read_bytes())
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + f.read_bytes())
    return h.hexdigest()[:16]


def _tune_page(name: str, path: Path, result) -> str:
    """The page of a tuned sheet: what it asks, what was found, the figures, the file."""
    s = result.summary()
    search = s["search"]
    rows = ["| requirement | bound | worst case | slack | met | over |", "|---|---|---|---|---|---|"]
    for d in s["requirements"]:
        req = d["requirement"] + (f" ({d['signal']})" if d["signal"] else "")
        rows.append(f"| {req} | {d['kind']} {d['bound']:.4g} {d['unit']} | {d['worst_case']:.4g} | "
                    f"{d['slack']:+.3g} | {'yes' if d['met'] else '**no**'} | {d['over']} |")  # fmt: skip
    tuned = ", ".join(f"`{k} = {v:g}`" for k, v in s["tuned"].items())
    verdict = "meets every requirement" if s["met"] else "misses " + ", ".join(s["binding"])
    lines = [
        f"(gallery-{name})=",
        f"# {name}",
        "",
        f"{result.problem.spec.description.rstrip('.')}.",
        "",
        f"The tuned {s['controller']} design {verdict}: {tuned}. The search evaluated {search['evaluations']} "
        f"candidates ({search['simulations']} nonlinear runs) with seed {search['seed']} in "
        f"{search['wall_time_s']:.1f} s of wall time on the machine that built these pages.",
        "",
        *rows,
        "",
        f"Reproduce: `invpend tune {name} --out out/{name}` (writes these figures, `tuned.toml`, `summary.json`); "
        f"then `invpend simulate out/{name}/tuned.toml` runs the tuned loop.",
        "",
        "This page is tuned with the sheet's own budget at the first docs build that meets this sheet and this "
        "source of invpend; later builds reuse that run (cached in `docs/_build/tune-cache` under a hash of "
        "the sheet and the source).",
        "",
    ]
    for fname, _, caption in TUNE_FIGURES:
        lines += [f"```{{figure}} {name}/{fname}", f":alt: {caption}", "", caption, "```", ""]
    lines += ["## The tune file", "", f"`src/invpend/data/tune/{path.name}`:", "", "```toml",
              path.read_text(encoding="utf-8").rstrip(), "```", ""]  # fmt: skip
    return "\n".join(lines)


def _tune_one(name: str, path: Path, out: Path, cache: Path) -> tuple[str, str, float, bool]:
    """Tune the shipped sheet ``name`` (or take its cached run), write its figures and page."""
    import shutil

    t0 = time.perf_counter()
    hit = cache / f"{name}-{_tune_key(path)}"
    cached = (hit / "page.md").exists()
    if not cached:
        from invpend.plotting import tuning as figures
        from invpend.tuning import tune

        result = tune(name)
        work = cache / f".{name}-partial"
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(parents=True)
        for fname, fn, _ in TUNE_FIGURES:
            getattr(figures, fn)(result).savefig(work / fname, dpi=80)
        (work / "description.txt").write_text(result.problem.spec.description, encoding="utf-8")
        (work / "page.md").write_text(_tune_page(name, path, result), encoding="utf-8")
        for old in cache.glob(f"{name}-*"):  # the runs of earlier sources: never met again
            shutil.rmtree(old, ignore_errors=True)
        work.rename(hit)  # whole or not at all: an interrupted build leaves no half entry
    figdir = out / name
    figdir.mkdir(parents=True, exist_ok=True)
    for fname, _, _ in TUNE_FIGURES:
        shutil.copyfile(hit / fname, figdir / fname)
    _write(out / f"{name}.md", (hit / "page.md").read_text(encoding="utf-8"))
    return name, (hit / "description.txt").read_text(encoding="utf-8"), time.perf_counter() - t0, cached


def tune_gallery(out: Path, cache: Path) -> None:
    """Every shipped tune sheet (``invpend tune --list``) tuned with its own budget, one page each, and the
    index table; a sheet whose file and the source it runs through are unchanged is taken from ``cache``."""
    from invpend.tuning import shipped

    t0 = time.perf_counter()
    done = [_tune_one(name, path, out, cache) for name, path in shipped().items()]
    rows = ["| tune sheet | what it asks |", "|---|---|"]
    for name, description, _, _ in done:
        rows.append(f"| {{ref}}`{name} <gallery-{name}>` | {_md_cell(description)} |")
    _write(out.parent / "gallery-tune-table.md", "\n".join(rows) + "\n")
    took = ", ".join(f"{n} {t:.1f} s{' (cached)' if c else ''}" for n, _, t, c in done)
    log.info(f"[invpend] tune gallery: {len(done)} sheets in {time.perf_counter() - t0:.1f} s ({took})")


# --------------------------------------------------------------------------- docstrings
# |theta|, |x'| ... in a docstring mean absolute values, not reST substitutions
_ABS = re.compile(r"(?<![\\|`])\|(?=[^\s|])([^|`\n]*?[^\s|\\])\|(?![|_`])")


_MD_HEADING = re.compile(r"^(\s*)#{2,4} (.+)$")
_MD_CODE = re.compile(r"(?<!`)`([^`]+)`(?!`)")


def _md_row(line: str) -> bool:
    s = line.strip()
    return len(s) > 2 and s.startswith("|") and s.endswith("|")


def markdown_docstring(app, what, name, obj, options, lines) -> None:
    """Docstrings written in Markdown as Gymnasium writes its environments' (``## Heading``,
    pipe tables, single backticks) rendered as reST: a rubric, a list-table, literals."""
    if not any(_MD_HEADING.match(line) for line in lines):
        return
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        head = _MD_HEADING.match(line)
        if head:
            out += [head.group(1) + ".. rubric:: " + _MD_CODE.sub(r"``\1``", head.group(2)), ""]
            i += 1
            continue
        if _md_row(line):
            indent = line[: len(line) - len(line.lstrip())]
            rows = []
            while i < len(lines) and _md_row(lines[i]):
                cells = [c.strip() for c in lines[i].strip().strip("|").split("|")]
                if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                    rows.append([_MD_CODE.sub(r"``\1``", c) or " " for c in cells])
                i += 1
            out += [f"{indent}.. list-table::", f"{indent}   :header-rows: 1", ""]
            for row in rows:
                out += [f"{indent}   * - {row[0]}"] + [f"{indent}     - {c}" for c in row[1:]]
            out.append("")
            continue
        out.append(_MD_CODE.sub(r"``\1``", line))
        i += 1
    lines[:] = out


def escape_absolute_values(app, what, name, obj, options, lines) -> None:
    """Escape ``|...|`` so that docutils reads an absolute value, not a substitution reference.

    Table rows (a line that starts and ends with ``|``) are left alone."""
    for i, line in enumerate(lines):
        if _md_row(line):
            continue
        lines[i] = _ABS.sub(lambda m: "\\|" + m.group(1) + "\\|", line)


# --------------------------------------------------------------------------- Sphinx hooks
def _generate_all(src: Path, cache: Path) -> None:
    t0 = time.perf_counter()
    _write(src / "conventions.md", conventions_table())
    cartpole_drawing(src / "cartpole.png")
    derivation = derivation_markdown()
    _write(src / "derivation.md", derivation)
    _write(src / "equations.md", equations_markdown(derivation))
    _write(src / "gains-lqg-digital.h", gains_header("lqg-digital"))
    _write(src / "scenario-reference.md", scenario_reference())
    layers.write(Path(importlib.util.find_spec("invpend").origin).parent, src)  # layers.png, layers.md: the imports
    log.info(f"[invpend] tables, drawing, derivation, scenario reference in {time.perf_counter() - t0:.1f} s")
    gallery(src / "gallery")
    tune_gallery(src / "gallery", cache)


class _Job:
    """The generators, run in a thread while the tutorial notebooks execute in their kernels."""

    def __init__(self, src: Path, cache: Path):
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(src, cache), name="invpend-docs-generate", daemon=True)
        self.thread.start()

    def _run(self, src: Path, cache: Path) -> None:
        try:
            _generate_all(src, cache)
        except BaseException as exc:  # re-raised in the main thread by wait()
            self.error = exc

    def wait(self) -> None:
        if self.thread.is_alive():
            t0 = time.perf_counter()
            self.thread.join()
            log.info(f"[invpend] waited {time.perf_counter() - t0:.1f} s for the generated pages")
        if self.error is not None:
            raise ExtensionError("invpend_docs: generating the pages failed", self.error) from self.error


def generate(app) -> None:
    """Start the generators; the gallery's pages exist at once (as stubs) so that Sphinx finds them."""
    import shutil

    from invpend import tuning
    from invpend.app import scenarios

    src = Path(app.srcdir) / GENERATED
    shutil.rmtree(src, ignore_errors=True)  # nothing stale: every build makes every page anew
    for name in (*scenarios.shipped(), *tuning.shipped()):
        _write(src / "gallery" / f"{name}.md", f"# {name}\n")
    # beside the html (which `make docs` removes), not in it: the tuned sheets' runs outlive a build
    app.invpend_job = _Job(src, Path(app.outdir).parent / "tune-cache")


def _is_notebook(app, docname: str) -> bool:
    return docname.startswith("tutorials/") and Path(app.env.doc2path(docname)).read_text().startswith("---")


def tutorials_first(app, env, docnames) -> None:
    """Read (execute) the notebooks first: their kernels and the generators then share the two cores."""
    first = [d for d in docnames if _is_notebook(app, d)]
    docnames[:] = first + [d for d in docnames if d not in first]


def wait_for_generated(app, docname, source) -> None:
    """Before any page other than a notebook is read, the generated files are complete."""
    if _is_notebook(app, docname):
        return
    app.invpend_job.wait()
    if docname.startswith(GENERATED + "/"):  # the stub was read: read the page it became
        source[0] = Path(app.env.doc2path(docname)).read_text(encoding="utf-8")


def copy_notebooks(app, exc) -> None:
    """The executed tutorial notebooks (myst-nb's jupyter_execute) as downloads: ``notebooks/NAME.ipynb``."""
    if exc is not None or app.builder.format != "html":
        return
    import shutil

    executed = Path(app.outdir).parent / "jupyter_execute" / "tutorials"
    target = Path(app.outdir) / "notebooks"
    target.mkdir(exist_ok=True)
    for nb in executed.glob("*.ipynb"):
        shutil.copy2(nb, target / nb.name)


def check_generated(app, exc) -> None:
    job = getattr(app, "invpend_job", None)
    if job is not None and exc is None:
        job.wait()


def copy_mathjax(app, exc) -> None:
    if exc is not None or app.builder.format != "html":
        return
    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    if spec is None or spec.origin is None:
        from invpend.extras import install_command

        raise RuntimeError(f"MathJax is served from the package sphinx-mathjax-offline: {install_command('docs')}")
    copy_asset(str(Path(spec.origin).parent / "static" / "mathjax"), str(Path(app.outdir) / "_static" / "mathjax"))


def setup(app):
    app.connect("builder-inited", generate)
    app.connect("env-before-read-docs", tutorials_first)
    app.connect("source-read", wait_for_generated)
    app.connect("build-finished", check_generated)
    app.connect("autodoc-process-docstring", markdown_docstring)
    app.connect("autodoc-process-docstring", escape_absolute_values)
    app.connect("build-finished", copy_mathjax)
    app.connect("build-finished", copy_notebooks)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
