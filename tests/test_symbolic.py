"""The symbolic derivation against the numeric functions and the seeds' closed forms."""

import itertools
import re

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from invpend import conventions as conv
from invpend.documents import derivation as derivation_doc
from invpend.models import linear, transfer
from invpend.models import symbolic as S
from invpend.models.nonlinear import state_derivative
from invpend.params import PRESETS, with_pendulum

from .strategies import params as valid_params

COMBOS = list(
    itertools.product(["problem4", "seed000"], ["force", "acceleration"], ["inertia", "point-mass", "uniform-rod"])
)
SUBSET = [
    ("problem4", "force", "inertia"),
    ("seed000", "force", "uniform-rod"),
    ("problem4", "acceleration", "point-mass"),
    ("seed000", "acceleration", "inertia"),
]


def values(p):
    return {sym: getattr(p, name) for name, sym in S.PARAMETERS.items()}


def rel_close(a, b, rtol=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.max(np.abs(b)))) if b.size else 1.0
    np.testing.assert_allclose(a, b, rtol=rtol, atol=rtol * scale)


@pytest.fixture(scope="module")
def lambdified():
    """Numeric functions of the symbolic results, one per option combination (built once)."""
    out = {}
    for combo in SUBSET:
        d = S.derive(*combo)
        params = list(S.PARAMETERS.values())
        names = d.states
        zs = [S.STATE_SYMBOLS[n] for n in names]
        acc_keys = list(d.accelerations)
        out[combo] = dict(
            d=d,
            A=sp.lambdify(params, d.A, "numpy"),
            B=sp.lambdify(params, d.B, "numpy"),
            acc=sp.lambdify(params + zs + [d.input_symbol], [d.accelerations[k] for k in acc_keys], "numpy"),
            tf={
                k: [sp.lambdify(params, co, "numpy") for co in S.tf_coefficients(*v)[0]]
                + [None]
                + [sp.lambdify(params, co, "numpy") for co in S.tf_coefficients(*v)[1]]
                for k, v in d.transfer_functions.items()
            },
        )
    return out


@pytest.mark.parametrize("combo", COMBOS)
def test_newton_euler_and_lagrange_agree(combo):
    assert S.derive(*combo).lagrange_agrees


@settings(max_examples=25, deadline=None)
@given(
    p=valid_params(),
    combo=st.sampled_from(SUBSET),
    z=st.lists(st.floats(-2, 2), min_size=4, max_size=4),
    u=st.floats(-10, 10),
)
def test_symbolic_equals_numeric(lambdified, p, combo, z, u):
    convention, input, pendulum = combo
    p = with_pendulum(p, pendulum)
    f = lambdified[combo]
    args = [getattr(p, name) for name in S.PARAMETERS]
    # A, B
    sys = linear.linearize(p, convention=convention, input=input)
    rel_close(f["A"](*args), sys.A)
    rel_close(f["B"](*args), sys.B)
    # nonlinear accelerations, in the convention's state
    cv = conv.get(convention)
    z = np.array(z)
    dz = cv.from_canonical @ state_derivative(p, cv.to_canonical @ z, u, input=input)
    acc = f["acc"](*args, *z, u)
    angle_rate = cv.states.index(cv.angle + "_dot")
    x_rate = cv.states.index("x_dot")
    rel_close([acc[0], acc[1]], [dz[angle_rate], dz[x_rate]])
    # transfer-function coefficients, monic
    chans = {c.key: c for c in transfer.channels(sys)}
    for key, fns in f["tf"].items():
        split = fns.index(None)
        num = np.array([fn(*args) for fn in fns[:split]], dtype=float)
        den = np.array([fn(*args) for fn in fns[split + 1 :]], dtype=float)
        got_num, got_den = transfer.polys(chans[key].minimal)
        if got_den.size != den.size:  # a numeric cancellation the symbolic form has too (or not): compare values
            s0 = 0.37 + 1.1j
            assert np.polyval(num, s0) / np.polyval(den, s0) == pytest.approx(
                np.polyval(got_num, s0) / np.polyval(got_den, s0), rel=1e-9
            )
            continue
        rel_close(den / den[0], got_den / got_den[0], 1e-12)
        rel_close(num / den[0], got_num / got_den[0], 1e-12)


def test_symbolic_A_B_are_seed000_eq10():
    d = S.derive("seed000", "force", "inertia")
    D = S.I * (S.M + S.m) + S.M * S.m * S.l**2
    A = sp.Matrix(
        [
            [0, 1, 0, 0],
            [0, -(S.b * S.I + S.b * S.m * S.l**2) / D, S.m**2 * S.g * S.l**2 / D, 0],
            [0, 0, 0, 1],
            [0, -S.m * S.l * S.b / D, S.m * S.g * (S.M + S.m) * S.l / D, 0],
        ]
    )
    B = sp.Matrix([0, (S.I + S.m * S.l**2) / D, 0, S.m * S.l / D])
    c0 = {S.c: 0}
    assert sp.simplify(d.A.subs(c0) - A) == sp.zeros(4, 4)
    assert sp.simplify(d.B - B) == sp.zeros(4, 1)


def test_symbolic_transfer_functions_are_seed000_eqs_7_and_8():
    d = S.derive("seed000", "force", "inertia")
    M, m, b, l, I, g, s = S.M, S.m, S.b, S.l, S.I, S.g, S.s
    den4 = (
        ((I + m * l**2) * (M + m) - m**2 * l**2) * s**4
        + b * (I + m * l**2) * s**3
        - (M + m) * m * g * l * s**2
        - b * m * g * l * s
    )
    phi = sp.cancel((m * l * s**2) / den4)
    xf = sp.cancel(((I + m * l**2) * s**2 - m * g * l) / den4)
    num, den = d.transfer_functions["phi/F"]
    assert sp.simplify((num / den).subs(S.c, 0) - phi) == 0
    num, den = d.transfer_functions["x/F"]
    assert sp.simplify((num / den).subs(S.c, 0) - xf) == 0
    d = S.derive("seed000", "acceleration", "inertia")
    num, den = d.transfer_functions["phi/a"]
    assert sp.simplify((num / den).subs(S.c, 0) - m * l / ((I + m * l**2) * s**2 - m * g * l)) == 0


def test_symbolic_seed001_ball_and_rod_models():
    # seed 001 倒立摆球质量模型 (b = 0): p = I(M+m) + M m l^2
    M, m, l, I, g = S.M, S.m, S.l, S.I, S.g
    p = I * (M + m) + M * m * l**2
    d = S.derive("problem4", "force", "inertia")
    zero = {S.b: 0, S.c: 0}
    A = sp.Matrix([[0, 1, 0, 0], [m * g * l * (M + m) / p, 0, 0, 0], [0, 0, 0, 1], [-(m**2) * g * l**2 / p, 0, 0, 0]])
    B = sp.Matrix([0, -m * l / p, 0, (I + m * l**2) / p])
    assert sp.simplify(d.A.subs(zero) - A) == sp.zeros(4, 4)
    assert sp.simplify(d.B - B) == sp.zeros(4, 1)
    # seed 001 倒立摆杆质量模型 (I = 0)
    d = S.derive("problem4", "force", "point-mass")
    A = sp.Matrix([[0, 1, 0, 0], [(M + m) * g / (M * l), 0, 0, 0], [0, 0, 0, 1], [-m * g / M, 0, 0, 0]])
    assert sp.simplify(d.A.subs(zero) - A) == sp.zeros(4, 4)
    assert sp.simplify(d.B - sp.Matrix([0, -1 / (M * l), 0, 1 / M])) == sp.zeros(4, 1)


def test_symbolic_seed000_eq13():
    d = S.derive("seed000", "acceleration", "uniform-rod")
    A = sp.Matrix([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 3 * S.g / (4 * S.l), 0]])
    assert sp.simplify(d.A.subs(S.c, 0) - A) == sp.zeros(4, 4)
    assert sp.simplify(d.B - sp.Matrix([0, 1, 0, 3 / (4 * S.l)])) == sp.zeros(4, 1)


# ---- the document ----------------------------------------------------------

_PARSER = None


def mathtext_check(tex: str) -> None:
    """Parse a formula with matplotlib's mathtext (matrices entry by entry)."""
    global _PARSER
    from matplotlib.mathtext import MathTextParser

    _PARSER = _PARSER or MathTextParser("path")
    match = re.search(r"\\begin\{bmatrix\}(.*)\\end\{bmatrix\}", tex)
    pieces = [tex]
    if match:
        rows = match.group(1).split(r"\\")
        widths = {len(r.split("&")) for r in rows}
        assert len(widths) == 1, f"ragged matrix in {tex}"
        pieces = [tex[: match.start()] + "Z" + tex[match.end() :]] + [e for r in rows for e in r.split("&")]
    for piece in pieces:
        _PARSER.parse(f"${piece.strip()}$")


@pytest.mark.parametrize("combo", SUBSET)
def test_every_latex_formula_renders(combo):
    text, formulas = derivation_doc.render(S.derive(*combo), PRESETS["problem4"], "latex")
    assert len(formulas) > 15
    for tex in formulas:
        mathtext_check(tex)
    assert text.startswith(r"\documentclass") and text.rstrip().endswith(r"\end{document}")
    assert text.count(r"\[") == text.count(r"\]") == len(formulas)


def test_markdown_and_text_formats():
    d = S.derive()
    md, formulas = derivation_doc.render(d, PRESETS["problem4"], "markdown")
    assert md.count("$$") == 2 * len(formulas)
    for heading in (
        "## Assumptions",
        "## Free-body equations",
        "## Nonlinear equations of motion",
        "## Linearization about upright",
        "## State-space model",
        "## Transfer functions",
    ):
        assert heading in md
    assert "41.63" in md and "-2.7584" in md  # numeric A, B for Problem 4
    txt, _ = derivation_doc.render(d, PRESETS["problem4"], "text")
    assert "\\frac" not in txt and "θ''" in txt
