"""The report of the whole study: one self-contained HTML file and a Markdown twin.

The HTML embeds every image (figures and formulas, rendered with matplotlib's
mathtext because MathJax is not available offline) as data URIs and asks
nothing of the network; the Markdown twin references the same images as
files in ``report_files/``.  By default it covers Problem 4 end to end plus a
few shipped scenarios on the nonlinear plant.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import re
from pathlib import Path

import numpy as np

from .. import analysis, plotting
from ..extras import install_command
from ..models import transfer
from ..writers import outputs, run_outputs

DEFAULT_SCENARIOS = ("lqr", "pid-impulse", "double-pid-step", "lqr-saturated", "swing-up")
#: with the ``mpc`` extra installed the default report also runs this one (its solver section)
MPC_SCENARIO = "mpc-constrained"


def mpc_available() -> bool:
    """Whether the ``mpc`` extra's QP solver (OSQP) is installed."""
    import importlib.util

    return importlib.util.find_spec("osqp") is not None


def default_scenarios() -> tuple[str, ...]:
    """The scenarios of a report asked for without ``--scenario``: :data:`DEFAULT_SCENARIOS`, and
    :data:`MPC_SCENARIO` when the ``mpc`` extra is installed.

    Returns
    -------
    tuple of str
    """
    return DEFAULT_SCENARIOS + ((MPC_SCENARIO,) if mpc_available() else ())


@dataclasses.dataclass
class Block:
    """One block of the report, rendered to HTML and Markdown alike.

    Parameters
    ----------
    kind : str
        ``"h"``, ``"p"``, ``"table"``, ``"img"`` or ``"formula"``.
    text : str
        Heading, paragraph, caption or LaTeX.
    level : int
        Heading level.
    header : list of str
        A table's header.
    rows : list of list of str
        A table's rows.
    png : bytes
        A figure's or formula's image.
    name : str
        The image's file name.
    """

    kind: str  # "h", "p", "table", "img", "formula"
    text: str = ""
    level: int = 2
    header: list[str] = dataclasses.field(default_factory=list)
    rows: list[list[str]] = dataclasses.field(default_factory=list)
    png: bytes = b""
    name: str = ""


class Report:
    """The report as a list of blocks, filled in order and rendered at the end."""

    def __init__(self):
        self.blocks: list[Block] = []
        self._figures = 0  # figures and formulas are numbered separately: figure-01 is the first figure
        self._formulas = 0

    def h(self, text: str, level: int = 2) -> None:
        """Add a heading.

        Parameters
        ----------
        text : str
            The heading.
        level : int
            1 for the title, 2 for a section, ...
        """
        self.blocks.append(Block("h", text, level))

    def p(self, text: str) -> None:
        """Add a paragraph (with the report's Markdown: backticks for code, ``**strong**``, ``*emphasis*``).

        Parameters
        ----------
        text : str
            The paragraph.
        """
        self.blocks.append(Block("p", text))

    def table(self, header, rows) -> None:
        """Add a table.

        Parameters
        ----------
        header : sequence
            Column titles.
        rows : sequence of sequence
            The cells, converted to text.
        """
        self.blocks.append(Block("table", header=[str(h) for h in header], rows=[[str(c) for c in r] for r in rows]))

    def figure(self, fig, caption: str) -> None:
        """Add a figure, rendered to PNG now.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            The figure.
        caption : str
            Its caption (and alt text).
        """
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        self._figures += 1
        self.blocks.append(Block("img", caption, png=buf.getvalue(), name=f"figure-{self._figures:02d}.png"))

    def formula(self, tex: str) -> None:
        """A display formula rendered to PNG with mathtext.

        Parameters
        ----------
        tex : str
            The formula, LaTeX without the dollars.
        """
        from matplotlib.figure import Figure

        fig = Figure(figsize=(0.01, 0.01))
        fig.text(0, 0, f"${tex}$", fontsize=13)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight", pad_inches=0.04, transparent=False)
        self._formulas += 1
        self.blocks.append(Block("formula", tex, png=buf.getvalue(), name=f"formula-{self._formulas:02d}.png"))

    # ---- renderers ---------------------------------------------------------

    def html(self, title: str) -> str:
        """The report as one self-contained HTML page (images inline).

        Parameters
        ----------
        title : str
            The page title.

        Returns
        -------
        str
            The HTML.
        """
        out = [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            f"<title>{html.escape(title)}</title>",
            "<style>body{font-family:sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;color:#222}"
            "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:.25em .6em;"
            "text-align:left}th{background:#eef}td.num{text-align:right}"
            "figure{margin:1em 0}figcaption{font-size:.9em;color:#555}img{max-width:100%}"
            ".formula{margin:.4em 0 .4em 1.5em}code{background:#f4f4f4}</style></head><body>",
        ]
        for b in self.blocks:
            if b.kind == "h":
                out.append(f"<h{b.level}>{html.escape(b.text)}</h{b.level}>")
            elif b.kind == "p":
                out.append(f"<p>{_inline_html(b.text)}</p>")
            elif b.kind == "table":
                head = "".join(f"<th>{_inline_html(h)}</th>" for h in b.header)
                body = "".join("<tr>" + "".join(_cell(c) for c in r) + "</tr>" for r in b.rows)
                out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
            elif b.kind == "img":
                data = base64.b64encode(b.png).decode()
                out.append(
                    f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(b.text)}">'
                    f"<figcaption>{html.escape(b.text)}</figcaption></figure>"
                )
            elif b.kind == "formula":
                data = base64.b64encode(b.png).decode()
                out.append(
                    f'<div class="formula"><img src="data:image/png;base64,{data}" alt="{html.escape(b.text)}"></div>'
                )
        out.append("</body></html>")
        return "\n".join(out) + "\n"

    def markdown(self, files: str = "report_files") -> tuple[str, dict[str, bytes]]:
        """The report as Markdown with its images beside it.

        Parameters
        ----------
        files : str
            The folder the images are linked from.

        Returns
        -------
        text : str
            The Markdown.
        images : dict of str to bytes
            Image file name to PNG data.
        """
        out, images = [], {}
        for b in self.blocks:
            if b.kind == "h":
                out.append("#" * b.level + " " + b.text)
            elif b.kind == "p":
                out.append(b.text)
            elif b.kind == "table":
                out.append("| " + " | ".join(h.replace("|", "\\|") for h in b.header) + " |")
                out.append("|" + "---|" * len(b.header))
                out.extend("| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in b.rows)
            elif b.kind == "img":
                images[b.name] = b.png
                out.append(f"![{b.text}]({files}/{b.name})\n\n*{b.text}*")
            elif b.kind == "formula":
                out.append(f"$$\n{b.text}\n$$")
            out.append("")
        return "\n".join(out), images


def _inline_html(text: str) -> str:
    """Escape, then the Markdown the report's text uses: `code`, **strong** and *emphasis*."""
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text))
    out = re.sub(r"\*\*(\S(?:[^*]*\S)?)\*\*", r"<strong>\1</strong>", out)
    return re.sub(r"(?<![\w*])\*(\S(?:[^*]*\S)?)\*(?![\w*])", r"<em>\1</em>", out)


#: a table cell that is one number (right-aligned); text stays left-aligned
_NUMBER = re.compile(r"[-+−]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?( ?[-+] ?\d+(\.\d*)?([eE][-+]?\d+)?j)?")


def _cell(text: str) -> str:
    css = ' class="num"' if _NUMBER.fullmatch(text.strip()) else ""
    return f"<td{css}>{_inline_html(text)}</td>"


def _fmt(v, digits: int = 5) -> str:
    if isinstance(v, complex) or np.iscomplexobj(v):
        v = complex(v)
        if abs(v.imag) < 1e-12 * max(1.0, abs(v)):
            return f"{v.real:.{digits}g}"
        return f"{v.real:.{digits}g} {'+' if v.imag >= 0 else '-'} {abs(v.imag):.{digits}g}j"
    if v is None:
        return "-"
    if isinstance(v, float | int | np.floating):
        return f"{float(v):.{digits}g}"
    return str(v)


def _matrix_rows(M, names) -> list[list[str]]:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return [[names[i] if names else str(i + 1)] + [_fmt(v) for v in row] for i, row in enumerate(M)]


def _metrics_table(rep: Report, *responses) -> None:
    """One table of the responses' metrics; with several, each row names its response."""
    rows = []
    for response in responses:
        for name, m in response.metrics().items():
            rows.append(
                [
                    name if len(responses) == 1 else f"{name} ({response.title})",
                    _fmt(m.rise_time),
                    _fmt(m.settling_time),
                    _fmt(m.overshoot),
                    _fmt(m.peak),
                    _fmt(m.peak_time),
                    _fmt(m.steady_state),
                ]
            )
    rep.table(["signal", "rise [s]", "settling (2 %) [s]", "overshoot [%]", "|peak|", "peak time [s]", "final"], rows)


def errata_text() -> str:
    """The errata document, shipped as package data (``invpend/data/seed-errata.md``)."""
    from importlib import resources

    return resources.files("invpend").joinpath("data", "seed-errata.md").read_text(encoding="utf-8")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def errata_sections(text: str | None = None) -> list[tuple[str, list[str], list[list[str]]]]:
    """The errata document's sections with entries, as (title without its number, table header, rows).

    Parameters
    ----------
    text : str, optional
        The document; :func:`errata_text` by default.

    Returns
    -------
    list of tuple
        ``(title, header, rows)`` per section that has a table.
    """
    text = errata_text() if text is None else text
    out = []
    for section in re.split(r"^## ", text, flags=re.M)[1:]:
        title, _, body = section.partition("\n")
        lines = [line for line in body.splitlines() if line.startswith("|")]
        rows = [_cells(line) for line in lines if line.startswith("| E")]
        if rows:
            out.append((re.sub(r"^\d+\.\s*", "", title.strip()), _cells(lines[0]), rows))
    return out


def errata_counts() -> dict[str, int]:
    """How many entries each section of the errata document has, counted in the document."""
    return {title: len(rows) for title, _, rows in errata_sections()}


def errata_summary() -> str:
    """The counts as one sentence (the README carries it between errata-counts markers; a test compares)."""
    return "; ".join(f"{n} {title[0].lower()}{title[1:]}" for title, n in errata_counts().items()) + "."


def _errata(rep: Report) -> None:
    rep.h("What the seeds get wrong")
    rep.p(
        f"From the package's seed-errata.md: {errata_summary()} Each entry names the place, what is printed and "
        "the correction (for a remark, why it is not an error); tests/test_errata.py proves every computable one."
    )
    for title, header, rows in errata_sections():
        rep.h(title, 3)
        rep.table(header, rows)


def _ms(v) -> str:
    return "-" if v is None else f"{v * 1e3:.3g}"


def _solver_section(rep: Report, tr, sv: dict) -> None:
    """The solver record of a sampled (optimising) controller: status counts, solve-time and
    iteration statistics, the real-time margin and the constraints against their limits (the
    run's solver and constraint figures follow, from :mod:`invpend.writers.run_outputs`)."""
    n = sv["samples"]
    Ts = sv["sample_time"]
    rep.h("Solver", 4)
    rep.p(
        f"The controller is an optimiser (or a schedule) run by the Python sampled loop: {n} samples at "
        f"Ts = {Ts * 1e3:g} ms, each with the solver's status, its own solve time and the whole call's wall time "
        "on this machine (shared, so the times are noisy)."
    )
    rep.table(
        ["status", "samples", "share [%]"],
        [[k, str(v), f"{100 * v / n:.1f}"] for k, v in sorted(sv["status"].items(), key=lambda kv: -kv[1])],
    )
    rows = []
    for label, key in (("solver's own time [ms]", "solve_time_s"), ("whole controller call [ms]", "step_time_s")):
        st = sv[key]
        if st is not None:
            rows.append([label, _ms(st["median"]), _ms(st["p95"]), _ms(st["max"])])
    it = sv.get("iterations")
    if it is not None:
        rows.append(["iterations", _fmt(it["median"]), "-", str(it["max"])])
    rep.table(["per sample", "median", "p95", "max"], rows)
    m = sv.get("real_time_margin")
    if m is not None:
        rep.table(
            ["real time at Ts", "value"],
            [
                ["Ts [ms]", f"{Ts * 1e3:g}"],
                ["worst margin, Ts − longest call [ms]", f"{m['worst_s'] * 1e3:.3g}"],
                ["median call / Ts [%]", f"{m['median_fraction_of_Ts'] * 100:.2g}"],
                ["samples over Ts", str(m["samples_over_Ts"])],
                ["every sample within Ts", "yes" if sv["real_time"] else "no"],
            ]
            + (
                [["solver initialisation before t = 0 [ms] (cold solve, not a sample)", _ms(pre["time_s"])]]
                if (pre := sv.get("prepared_before_start"))
                else []
            ),
        )
    loop = tr.loop
    rows = [["max |u| [N]", _fmt(tr.max_abs_u), _fmt(loop.u_max), "yes" if tr.max_abs_u <= loop.u_max else "NO"]]
    x = float(np.max(np.abs(tr.z[:, 2]))) if tr.t.size else 0.0
    rows.append(["max |x| [m] (track)", _fmt(x), _fmt(loop.x_limit), "yes" if x <= loop.x_limit else "NO"])
    soft = getattr(getattr(loop.controller, "design", None), "x_max", None)
    if soft is not None and np.isfinite(soft) and soft != loop.x_limit:
        rows.append(["max |x| [m] (MPC soft bound)", _fmt(x), _fmt(soft), "yes" if x <= soft else "no (soft)"])
    if sv.get("max_slack") is not None:
        rows.append(["largest slack of a plan", _fmt(sv["max_slack"]), "0", "-"])
    rep.table(["constraint", "largest", "limit", "held"], rows)


def build(scenario_names=None, *, progress=None) -> Report:
    """The report as blocks (figures rendered).

    Parameters
    ----------
    scenario_names : list of str, optional
        Shipped scenarios to run and show; :data:`DEFAULT_SCENARIOS` by default.
    progress : tqdm.tqdm, optional
        A progress bar to advance per section.

    Returns
    -------
    Report
        Problem 4, the derivation, the scenarios, the MPC study and the errata.
    """
    import matplotlib

    matplotlib.use("Agg")
    from . import problem4

    tick = progress.update if progress is not None else (lambda n=1: None)
    rep = Report()
    study = problem4.reproduce()
    for section in (_introduction, _derivation, _linear_models, _lqr, _pid, _double_pid):
        section(rep, study)
        tick()
    rep.h("Nonlinear closed loops")
    if not scenario_names and not mpc_available():
        rep.p(
            f"The linear MPC scenario ({MPC_SCENARIO}) and its solver section are left out: they need the "
            f"optional extra, `{install_command('mpc')}`."
        )
    for name in scenario_names or default_scenarios():
        _scenario(rep, name)
        tick()
    _errata(rep)
    tick()
    return rep


def _introduction(rep: Report, study) -> None:
    """The title, what the report is, the parameters and the conventions."""
    p, pp = study.params, study.pid_params
    rep.h("invpend report: the cart-pole inverted pendulum, Problem 4", 1)
    rep.p(
        "Problem 4 of seed 001 asks for PID and LQR controllers of a cart-pole; seed 000 derives its model. "
        "This report redoes both with invpend: the derivation, the models, the designs, their responses, the "
        "nonlinear closed loops, and what the seeds get wrong. Every number below is computed."
    )
    rep.h("Parameters and conventions")
    rep.table(
        ["parameter", "meaning", "problem4", "problem4-pid"],
        [
            [k, m, _fmt(getattr(p, k)), _fmt(getattr(pp, k))]
            for k, m in (
                ("M", "cart mass [kg]"),
                ("m", "pendulum mass [kg]"),
                ("b", "cart friction [N s/m]"),
                ("l", "pivot to centre of mass [m]"),
                ("I", "inertia about the centre of mass [kg m^2]"),
                ("g", "gravity [m/s^2]"),
                ("c", "pivot friction [N m s/rad]"),
            )
        ],
    )
    rep.p(
        "State [θ, θ', x, x'] with θ from upright, positive towards +x; output y = [θ, x]. The PID acts on "
        "φ = −θ (seed 000's sign). problem4-pid uses I = 0.014, the value of seed 001's PID code."
    )


def _derivation(rep: Report, study) -> None:
    """The assumptions and the equations of motion (from :mod:`invpend.documents.derivation`)."""
    from ..models import symbolic
    from . import derivation as derivation_doc

    p = study.params
    rep.h("Derivation")
    rep.p(
        "Assumptions: a rigid pendulum with its centre of mass at l from the pivot and inertia I about it, a cart "
        "on a horizontal track with viscous friction b, viscous friction c at the pivot (a torque −c θ' that the "
        f"equations keep; the seeds, and the parameters here, have c = {p.c:g}), a horizontal force F on the cart, "
        "gravity g. "
        "Newton-Euler on cart and pendulum with the pivot forces H, V, and Lagrange's equations give "
        "the same equations of motion (checked symbolically). The reaction forces H, V are too wide to show "
        "here (`invpend derive` prints them); the matrices are the tables of the next section."
    )
    md, _ = derivation_doc.render(symbolic.derive(), p, "markdown")
    skip = {"Assumptions", "State-space model"}  # prose above; the matrices are the tables below
    heading = None
    for part in re.split(r"(^## [^\n]*$|\$\$\n.*?\n\$\$)", md, flags=re.M | re.S):
        if part.startswith("## "):
            heading = part[3:].strip()
            if heading not in skip:
                rep.h(heading, 3)
        elif part.startswith("$$") and heading not in skip:
            tex = part.strip("$\n ")
            if r"\begin{bmatrix}" not in tex and len(tex) <= 420:  # mathtext has no matrices; long ones overflow
                rep.formula(tex)


def _linear_models(rep: Report, study) -> None:
    """The printed and parametric A, B, C, D, the structure, the transfer functions, the open loop."""
    p, pp = study.params, study.pid_params
    rep.h("Linear models")
    names = list(study.printed.state_labels)
    for title, sys in (
        ("As printed in Problem 4", study.printed),
        ("From the parameters, friction dropped (b = 0)", study.parametric_b0),
        (f"From the parameters with friction b = {p.b:g}", study.parametric),
    ):
        rep.h(title, 3)
        rep.table(["A", *names], _matrix_rows(sys.A, names))
        rep.table(["B", "F"], _matrix_rows(sys.B, names))
        rep.table(["C", *names], _matrix_rows(sys.C, list(sys.output_labels)))
        rep.table(["D", "F"], _matrix_rows(sys.D, list(sys.output_labels)))
    st = analysis.structure(study.printed)
    rep.p(
        f"Controllability rank {st.controllability_rank} of 4, observability rank {st.observability_rank} of 4 "
        f"(from y = [θ, x]); open-loop poles {', '.join(_fmt(v) for v in st.poles)}. "
        f"Largest difference between the printed and the parametric b = 0 matrices: {study.printed_vs_b0:.2g}."
    )
    rep.table(
        ["channel", "minimal transfer function", "poles", "zeros"],
        [
            [
                ch.key,
                transfer.format_tf(ch.minimal),
                ", ".join(_fmt(v) for v in ch.poles),
                ", ".join(_fmt(v) for v in ch.zeros) or "-",
            ]
            for ch in transfer.channels(study.parametric)
        ],
    )
    r = study.responses
    rep.h("Open loop", 3)
    rep.p(
        "Without a controller the upright pendulum falls: the step response of [P_cart; P_pend], the plant of the "
        f"PID section below (problem4-pid, I = {pp.I:g}), shown while the linear model holds (small angles)."
    )
    rep.figure(plotting.open_loop_figure(r["open_loop_step"]), "Open-loop step response of [P_cart; P_pend]")


def _lqr(rep: Report, study) -> None:
    """The LQR gains on each model against the seed's, and the closed-loop step response."""
    from . import problem4

    p, r = study.params, study.responses
    rep.h("LQR")
    rows = [
        [name, *(_fmt(v, 6) for v in dd.K[0]), ", ".join(_fmt(v) for v in dd.closed_loop_poles)]
        for name, dd in (
            ("printed matrices", study.lqr_printed),
            ("parametric, b = 0", study.lqr_b0),
            (f"parametric, b = {p.b:g}", study.lqr_friction),
        )
    ]
    rows.append(["seed 001 prints", *(_fmt(v, 6) for v in problem4.SEED_K), "-"])
    rep.table(["model", "K θ", "K θ'", "K x", "K x'", "closed-loop poles"], rows)
    rep.figure(plotting.lqr_step_figure(r["lqr_step"]), "LQR closed-loop step response (seed layout)")
    _metrics_table(rep, r["lqr_step"])


def _pid(rep: Report, study) -> None:
    """Seed 001's angle PID: the transfer functions, their verdicts, the impulse responses."""
    r = study.responses
    rep.h("PID on the angle")
    pid = study.pid
    v = pid.verdicts()
    rep.table(
        ["transfer function", "unreduced (as the seed's MATLAB)", "minimal", "verdict"],
        [
            ["P_pend", transfer.format_tf(pid.P_pend), "", ""],
            ["P_cart", transfer.format_tf(pid.P_cart), "", ""],
            ["T1 = feedback(P_pend, C)", transfer.format_tf(pid.T1), transfer.format_tf(pid.T1_min), v["T1"]],
            ["T2 = feedback(1, P_pend C) P_cart", transfer.format_tf(pid.T2), transfer.format_tf(pid.T2_min), v["T2"]],
        ],
    )
    rep.figure(plotting.pid_impulse_figure(r["T1_impulse"], r["T2_impulse"], v), "T1 and T2 impulse responses")
    _metrics_table(rep, r["T1_impulse"], r["T2_impulse"])


def _double_pid(rep: Report, study) -> None:
    """The angle and cart PIDs together: gains, poles, responses."""
    r = study.responses
    rep.h("Double PID")
    g = study.double.gains
    rep.p(
        f"u = −C_φ(s) φ + C_x(s) (r − x): angle PID ({g.angle.kp:g}, {g.angle.ki:g}, {g.angle.kd:g}), cart PID "
        f"({g.cart.kp:g}, {g.cart.ki:g}, {g.cart.kd:g}); closed-loop poles "
        f"{', '.join(_fmt(x) for x in study.double.reachable_poles)}: {study.double.stability}."
    )
    rep.figure(plotting.double_pid_figure(r["double_pid_impulse"], r["double_pid_step"]), "Double PID responses")
    _metrics_table(rep, r["double_pid_impulse"], r["double_pid_step"])


def _scenario(rep: Report, name: str) -> None:
    """One shipped scenario on the nonlinear plant: its outcome table, solver section and figures."""
    from ..app import runner, scenarios

    sc = scenarios.load(name)
    run = runner.run(sc)
    s = run.summary()
    rep.h(f"Scenario {sc.name}", 3)
    rep.p(sc.description)
    ev = "; ".join(f"{e['event']} at {e['time']:.3f} s" for e in s["events"]) or "completed"
    d = sc.design  # the design record: what the design computed, once
    rows = [["controller", d.label]]
    if d.K is not None:
        rows.append(["K (u = −K (z − z_ref))", ", ".join(_fmt(k) for k in d.K)])
    rows += [
        ["outcome", ev],
        ["max |u| [N]", _fmt(s["max_abs_u"])],
        ["max |θ| [rad]", _fmt(s["max_abs_theta"])],
        ["max |x| [m]", _fmt(s["max_abs_x"])],
    ]
    rows += [[f"final {k}", _fmt(val)] for k, val in s["final_state"].items()]
    if "max_caught_angle" in s:
        rows.append(["largest caught initial angle [rad]", _fmt(s["max_caught_angle"])])
    if "swing_up" in s and s["swing_up"]["handover"]:
        rows.append(["hand-over to LQR [s]", _fmt(s["swing_up"]["handover"]["time"])])
        rows.append(["upright for good from [s]", _fmt(s["swing_up"]["swing_up_time"])])
    if "linear_comparison" in s:
        rows.append(
            ["largest |θ| gap, linear vs nonlinear [rad]", _fmt(s["linear_comparison"]["max_abs_theta_difference"])]
        )
    rep.table(["quantity", "value"], rows)
    if "solver" in s:
        _solver_section(rep, run.trajectory, s["solver"])
    for out in run_outputs.outputs(run, s):  # the figures simulate writes, those meant for the report
        if out.in_report:
            rep.figure(out.make(), out.caption)


def write(out: Path, scenario_names=None, *, quiet: bool = False) -> list[Path]:
    """Write report.html, report.md and report_files/ into ``out`` (all or nothing).

    Parameters
    ----------
    out : pathlib.Path
        The result folder.
    scenario_names : list of str, optional
        Shipped scenarios to include; :data:`DEFAULT_SCENARIOS` by default.
    quiet : bool
        No progress bar on stderr.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    import sys

    from tqdm import tqdm

    names = list(scenario_names or default_scenarios())
    with tqdm(
        total=7 + len(names), unit="section", desc="report", file=sys.stderr, disable=quiet or not sys.stderr.isatty()
    ) as bar:
        rep = build(names, progress=bar)
    title = "invpend report: Problem 4"
    md, images = rep.markdown()

    def write_files(folder: Path) -> None:
        folder.mkdir()
        for name, data in images.items():
            (folder / name).write_bytes(data)

    return outputs.write_all(
        Path(out),
        {
            "report.html": outputs.text_writer(rep.html(title)),
            "report.md": outputs.text_writer(md),
            "report_files": write_files,
        },
    )
