"""The derivation as a document: Markdown (``$...$`` math), LaTeX or plain text.

Every formula is produced by sympy from :mod:`invpend.models.symbolic`; nothing is
typed in by hand except the prose.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from .. import conventions as conv
from ..errors import ModelError
from ..models import symbolic as S
from ..params import Params

FORMATS = ("markdown", "latex", "text")

LATEX_NAMES = {
    S.theta: r"\theta",
    S.theta_dot: r"\dot{\theta}",
    S.theta_ddot: r"\ddot{\theta}",
    S.phi: r"\varphi",
    S.phi_dot: r"\dot{\varphi}",
    S.phi_ddot: r"\ddot{\varphi}",
    S.x: "x",
    S.x_dot: r"\dot{x}",
    S.x_ddot: r"\ddot{x}",
    S.Delta: r"\Delta",
}

TEXT_NAMES = {
    S.theta: "θ",
    S.theta_dot: "θ'",
    S.theta_ddot: "θ''",
    S.phi: "φ",
    S.phi_dot: "φ'",
    S.phi_ddot: "φ''",
    S.x: "x",
    S.x_dot: "x'",
    S.x_ddot: "x''",
    S.Delta: "Δ",
}


@dataclasses.dataclass
class _Doc:
    fmt: str
    parts: list[str] = dataclasses.field(default_factory=list)
    formulas: list[str] = dataclasses.field(default_factory=list)  # every LaTeX formula, for checks

    def heading(self, text: str, level: int = 2) -> None:
        if self.fmt == "markdown":
            self.parts.append("#" * level + " " + text + "\n")
        elif self.fmt == "latex":
            cmd = {1: "section*", 2: "subsection*", 3: "subsubsection*"}[level]
            self.parts.append(f"\\{cmd}{{{_tex_escape(text)}}}\n")
        else:
            self.parts.append(text + "\n" + ("=" if level == 1 else "-") * len(text) + "\n")

    def para(self, text: str) -> None:
        self.parts.append((_tex_escape(text) if self.fmt == "latex" else text) + "\n")

    def bullets(self, items: list[str]) -> None:
        if self.fmt == "latex":
            body = "\n".join(f"  \\item {_tex_escape(i)}" for i in items)
            self.parts.append(f"\\begin{{itemize}}\n{body}\n\\end{{itemize}}\n")
        else:
            self.parts.append("\n".join(f"- {i}" for i in items) + "\n")

    def math(self, lhs, rhs=None, *, rel: str = "=") -> None:
        """A displayed formula ``lhs rel rhs`` (or just ``lhs``)."""
        if self.fmt == "text":
            body = _pretty(lhs) if rhs is None else _pretty_eq(lhs, rhs, rel)
            self.parts.append(body + "\n")
            return
        tex = _tex(lhs) if rhs is None else f"{_tex(lhs)} {rel} {_tex(rhs)}"
        self.formulas.append(tex)
        self.parts.append(f"$$\n{tex}\n$$\n" if self.fmt == "markdown" else f"\\[\n{tex}\n\\]\n")

    def text(self) -> str:
        body = "\n".join(self.parts)
        if self.fmt != "latex":
            return body
        return (
            "\\documentclass{article}\n\\usepackage{amsmath}\n\\usepackage[utf8]{inputenc}\n"
            "\\begin{document}\n" + body + "\\end{document}\n"
        )


def _tex_escape(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#")):
        text = text.replace(a, b)
    return text


@dataclasses.dataclass(frozen=True)
class _Frac:
    """num/den displayed as written (no re-normalisation by the printer)."""

    num: object
    den: object


@dataclasses.dataclass(frozen=True)
class _Poly:
    """A polynomial in s, highest power first, each coefficient factored."""

    expr: object


def _poly_terms(expr):
    poly = sp.Poly(sp.expand(expr), S.s)
    out = []
    for (k,), co in sorted(poly.terms(), key=lambda kv: -kv[0][0]):
        if not co.is_Number:
            co = S.with_delta(sp.collect(sp.expand(co), [S.b, S.c, S.g], func=sp.factor))
        out.append((k, co))
    return out


def _tex(obj) -> str:
    if isinstance(obj, str):
        return obj
    if isinstance(obj, _Frac):
        return rf"\frac{{{_tex(obj.num)}}}{{{_tex(obj.den)}}}"
    if isinstance(obj, _Poly):
        text = ""
        for k, co in _poly_terms(obj.expr):
            power = "" if k == 0 else " s" if k == 1 else f" s^{{{k}}}"
            c = _tex(co)
            if co.is_Add:
                c = rf"\left({c}\right)"
            if k and co == 1:
                c = ""
            elif k and co == -1:
                c = "-"
            term = (c + power).strip()
            text += term if not text else (f" - {term[1:].strip()}" if term.startswith("-") else f" + {term}")
        return text or "0"
    if isinstance(obj, sp.MatrixBase):
        rows = [" & ".join(_tex(v) for v in obj.row(i)) for i in range(obj.rows)]
        return r"\begin{bmatrix}" + r" \\ ".join(rows) + r"\end{bmatrix}"
    return sp.latex(obj, symbol_names=LATEX_NAMES)


def _text_subs(obj):
    return obj.subs({k: sp.Symbol(v) for k, v in TEXT_NAMES.items()})


def _pretty(obj) -> str:
    if isinstance(obj, str):
        return obj
    if isinstance(obj, _Frac):
        num, den = _pretty_line(obj.num), _pretty_line(obj.den)
        width = max(len(num), len(den))
        return f"{num.center(width)}\n{'-' * width}\n{den.center(width)}"
    return sp.pretty(_text_subs(sp.sympify(obj)), use_unicode=True)


def _pretty_line(obj) -> str:
    if isinstance(obj, _Poly):
        terms = []
        for k, co in _poly_terms(obj.expr):
            c = sp.sstr(_text_subs(co))
            if co.is_Add:
                c = f"({c})"
            terms.append(c + ("" if k == 0 else " s" if k == 1 else f" s^{k}"))
        return " + ".join(terms).replace("+ -", "- ")
    return sp.sstr(_text_subs(sp.sympify(obj)))


def _pretty_eq(lhs, rhs, rel: str) -> str:
    if isinstance(rhs, _Frac):
        left = lhs if isinstance(lhs, str) else _pretty_line(lhs)
        return f"{left} {rel}\n{_pretty(rhs)}"
    if isinstance(lhs, str):
        return f"{lhs} {rel}\n{_pretty(rhs)}"
    return sp.pretty(sp.Eq(_text_subs(sp.sympify(lhs)), _text_subs(sp.sympify(rhs)), evaluate=False), use_unicode=True)


def _mass_determinant(d: S.Derivation, angle):
    """The denominator of the explicit accelerations: (M+m)(I+ml^2) - m^2 l^2 cos^2, or I + ml^2."""
    if d.input == "acceleration":
        return (S.I + S.m * S.l**2).subs(d.substitutions)
    return ((S.M + S.m) * (S.I + S.m * S.l**2) - S.m**2 * S.l**2 * sp.cos(angle) ** 2).subs(d.substitutions)


def _over(expr, den):
    """``expr`` written as (polynomial numerator) / ``den`` (display only)."""
    num = sp.factor_terms(sp.collect(sp.expand(sp.cancel(expr * den)), [S.F, S.a, S.H, S.V]))
    if sp.simplify(num / den - expr) != 0:  # pragma: no cover - a display bug, never silently wrong
        raise AssertionError("display form differs from the derived expression")
    return _Frac(num, den)


def _number(v, digits: int = 5):
    v = float(v)
    return sp.Integer(int(v)) if v == int(v) else sp.Float(v, digits)


def _numeric_matrix(d: S.Derivation, mat: sp.Matrix, params: Params) -> sp.Matrix:
    return d.numeric(mat, params).applyfunc(_number)


def _numeric_poly(d: S.Derivation, poly, params: Params):
    p = sp.Poly(d.numeric(poly, params), S.s)
    return sum(_number(co) * S.s**k for (k,), co in p.terms())


def render(derivation: S.Derivation, params: Params | None, fmt: str = "markdown") -> tuple[str, list[str]]:
    """The document text and the list of LaTeX formulas in it.

    Parameters
    ----------
    derivation : invpend.models.symbolic.Derivation
        The symbolic derivation (:func:`invpend.models.symbolic.derive`).
    params : Params or None
        Parameters for the numeric A, B, C, D and transfer functions (SI units); None for the
        symbolic results only.
    fmt : {"markdown", "latex", "text"}
        The output format.

    Returns
    -------
    text : str
        The document.
    formulas : list of str
        Every LaTeX formula in it (the tests parse each with matplotlib's mathtext).
    """
    if fmt not in FORMATS:
        raise ModelError(f"unknown format {fmt!r}; known: {', '.join(FORMATS)}")
    d = derivation
    cv = conv.get(d.convention)
    doc = _Doc(fmt)
    doc.heading("Derivation of the cart-pole model", 1)
    _assumptions(doc, d, cv)
    _equations_of_motion(doc, d, cv)
    _linear_model(doc, d, cv, params, fmt)
    return doc.text(), doc.formulas


def _assumptions(doc: _Doc, d: S.Derivation, cv) -> None:
    doc.heading("Assumptions")
    doc.bullets(
        [
            "A cart of mass M on a horizontal track with viscous friction b; a rigid pendulum of mass m on a "
            "frictionless-or-viscous pivot (friction torque -c times the angular velocity; c = 0 in the seeds).",
            "The pendulum's centre of mass lies at distance l from the pivot; I is its inertia about the centre of mass"
            + {
                "inertia": " (as given).",
                "point-mass": "; here a point mass, I = 0 (seed 001's 'rod' formulas).",
                "uniform-rod": "; here a uniform rod of length 2l, I = m(2l)^2/12 (seed 000 eq. 11).",
            }[d.pendulum],
            "Gravity g acts downwards; the input is "
            + (
                "a horizontal force F on the cart."
                if d.input == "force"
                else "the cart's acceleration a itself (the cart is driven kinematically; seed 000 eq. 13)."
            ),
            f"Convention {cv.name}: {cv.description}. The derivation is written with theta (from upright, "
            "positive towards +x, centre of mass at (x + l sin theta, l cos theta), y up)"
            + ("; the seed000 results then substitute theta = -phi." if cv.angle == "phi" else "."),
        ]
    )


def _equations_of_motion(doc: _Doc, d: S.Derivation, cv) -> None:
    """Newton-Euler, the nonlinear accelerations, and the same from Lagrange's equations."""
    doc.heading("Free-body equations (Newton-Euler)")
    doc.para(
        "H and V are the horizontal and vertical forces of the cart on the pendulum at the pivot: "
        "the pendulum's centre of mass in x and y, its rotation about the centre of mass, and the cart:"
    )
    for eq in d.newton_euler:
        doc.math(eq.lhs, eq.rhs)
    doc.para("Solving these four equations for H, V and the two accelerations gives the reaction forces")
    th = S.theta
    for sym, expr in d.reactions.items():
        doc.math(sym, _over(expr, _mass_determinant(d, th)) if d.input == "force" else sp.factor(expr))
    doc.heading("Nonlinear equations of motion")
    angle = cv.angle
    acc_name = f"{angle}_ddot"
    lhs = {"theta_ddot": S.theta_ddot, "phi_ddot": S.phi_ddot}[acc_name]
    ang = S.STATE_SYMBOLS[angle]
    doc.math(lhs, _over(d.accelerations[acc_name], _mass_determinant(d, ang)))
    if d.input == "force":
        doc.math(S.x_ddot, _over(d.accelerations["x_ddot"], _mass_determinant(d, ang)))
    else:
        doc.math(S.x_ddot, S.a)
        doc.para("The force that produces this motion follows from the cart's equation, F = M a + b x' + H.")
    doc.heading("The same from Lagrange's equations")
    doc.para(
        "With T = kinetic energy of cart and pendulum, U = m g l cos(theta), L = T - U and generalized forces "
        "Q_x = F - b x', Q_theta = -c theta', the Euler-Lagrange equations d/dt(dL/dq') - dL/dq = Q_q read"
    )
    for res in S.lagrange_equations(d.input):
        res = sp.collect(sp.trigsimp(res.subs(d.substitutions)), [S.x_ddot, S.theta_ddot])
        doc.math(res, sp.Integer(0))
    doc.para(
        "Newton-Euler and Lagrange agree: the difference of their accelerations simplifies to 0: "
        + ("yes." if d.lagrange_agrees else "NO (this is a bug).")
    )


def _linear_model(doc: _Doc, d: S.Derivation, cv, params: Params | None, fmt: str) -> None:
    """The linearisation about upright, the state-space model and the transfer functions."""
    angle, u = cv.angle, d.input_symbol
    doc.heading("Linearization about upright")
    doc.para(
        f"For small angles sin({angle}) = {angle}, cos({angle}) = 1 and {angle}'^2 = 0; "
        f"the Jacobian at the upright rest state ({angle} = 0, all rates 0, input 0) gives"
    )
    zsyms = [S.STATE_SYMBOLS[n] for n in d.states]
    for row in (1, 3):
        dd = {"theta_dot": S.theta_ddot, "phi_dot": S.phi_ddot, "x_dot": S.x_ddot}[d.states[row]]
        terms = [S.with_delta(d.A[row, j]) * zsyms[j] for j in range(4) if d.A[row, j] != 0]
        terms.append(S.with_delta(d.B[row, 0]) * u)
        doc.math(dd, sp.Add(*terms, evaluate=False))
    if d.input == "force":
        doc.para("with Delta = I(M+m) + M m l^2 (seed 000's Delta; seed 001's p and q are the same number).")
        doc.math(S.Delta, S.DELTA)
    doc.heading("State-space model")
    doc.para(
        f"State z = [{', '.join(d.states)}], input {u}, output y = [{', '.join(cv.outputs)}]: "
        "z' = A z + B u, y = C z + D u, with"
    )
    doc.math("A", d.A.applyfunc(S.with_delta))
    doc.math("B", d.B.applyfunc(S.with_delta))
    doc.math("C", d.C)
    doc.math("D", d.D)
    if params is not None:
        doc.para(f"Numerically, for {params.describe()}:")
        doc.math("A", _numeric_matrix(d, d.A, params))
        doc.math("B", _numeric_matrix(d, d.B, params))
    doc.heading("Transfer functions")
    doc.para("G(s) = C (sI - A)^-1 B, common factors cancelled (seed 000 eqs. 7 and 8):")
    for key, (num, den) in d.transfer_functions.items():
        out, inp = key.split("/")
        name = rf"\frac{{{_tex(S.STATE_SYMBOLS[out])}(s)}}{{{inp}(s)}}" if fmt != "text" else f"{key}(s)"
        doc.math(name, _Frac(_Poly(num), _Poly(den)))
        if params is not None:
            doc.math(name, _Frac(_Poly(_numeric_poly(d, num, params)), _Poly(_numeric_poly(d, den, params))))
