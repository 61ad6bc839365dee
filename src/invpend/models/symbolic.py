"""Symbolic derivation of the cart-pole model with sympy, two ways.

Newton-Euler with the reaction forces H, V at the pivot (seed 000 eqs. 1-4,
seed 001's four-equation systems) and Lagrange's equations give the same
nonlinear equations of motion; linearising them about upright gives A, B
and the transfer functions of seed 000 eqs. 7-10.  The tests evaluate every
result here at random parameters and compare it with the numeric functions
the rest of invpend uses: one truth, two ways of computing it.

Internally the angle is theta (``problem4`` convention: from upright,
positive towards +x); the ``seed000`` convention substitutes theta = -phi.
"""

from __future__ import annotations

import dataclasses
import functools

import sympy as sp

from .. import conventions as conv
from ..errors import ModelError
from ..params import PENDULUMS
from .nonlinear import INPUTS

# parameters
M, m, l, g = sp.symbols("M m l g", positive=True)
b, I, c = sp.symbols("b I c", nonnegative=True)
PARAMETERS = {"M": M, "m": m, "b": b, "l": l, "I": I, "g": g, "c": c}
# inputs, Laplace variable, reactions
F, a, s = sp.symbols("F a s")
H, V = sp.symbols("H V")
#: display-only shorthand for I(M + m) + M m l^2 (seed 000's Delta, seed 001's p and q)
Delta = sp.Symbol("Delta", positive=True)
DELTA = I * (M + m) + M * m * l**2

t = sp.Symbol("t")
_x = sp.Function("x")(t)
_theta = sp.Function("theta")(t)

# plain symbols for the state and its derivatives
theta, theta_dot, theta_ddot = sp.symbols("theta theta_dot theta_ddot")
x, x_dot, x_ddot = sp.symbols("x x_dot x_ddot")
phi, phi_dot, phi_ddot = sp.symbols("phi phi_dot phi_ddot")

STATE_SYMBOLS = {
    "theta": theta,
    "theta_dot": theta_dot,
    "x": x,
    "x_dot": x_dot,
    "phi": phi,
    "phi_dot": phi_dot,
}


def _plain(expr):
    """Replace x(t), theta(t) and their derivatives by plain symbols."""
    expr = expr.subs({_x.diff(t, 2): x_ddot, _theta.diff(t, 2): theta_ddot})
    expr = expr.subs({_x.diff(t): x_dot, _theta.diff(t): theta_dot})
    return expr.subs({_x: x, _theta: theta})


def centre_of_mass():
    """(x_c, y_c) of the pendulum, y up: (x + l sin theta, l cos theta)."""
    return _x + l * sp.sin(_theta), l * sp.cos(_theta)


def newton_euler_equations(input: str = "force") -> list[sp.Eq]:
    """Free-body equations: pendulum (x, y, rotation about its centre of mass) and cart.

    H, V are the horizontal and vertical forces of the cart on the pendulum at
    the pivot.  With ``input="acceleration"`` the cart's equation is replaced
    by x'' = a (the cart is driven kinematically).

    Parameters
    ----------
    input : {"force", "acceleration"}
        The input: force F on the cart [N], or the cart acceleration a [m/s^2].

    Returns
    -------
    list of sympy.Eq
        The four equations (seed 000 eqs. 1-4, seed 001's system), with c the pivot friction.
    """
    xc, yc = centre_of_mass()
    eqs = [
        sp.Eq(m * _plain(xc.diff(t, 2)), H),
        sp.Eq(m * _plain(yc.diff(t, 2)), V - m * g),
        sp.Eq(I * theta_ddot, V * l * sp.sin(theta) - H * l * sp.cos(theta) - c * theta_dot),
    ]
    if input == "force":
        eqs.append(sp.Eq(M * x_ddot, F - b * x_dot - H))
    else:
        eqs.append(sp.Eq(x_ddot, a))
    return eqs


def lagrangian():
    """L = T - U with U = m g y_c."""
    xc, yc = centre_of_mass()
    T = (
        sp.Rational(1, 2) * M * _x.diff(t) ** 2
        + sp.Rational(1, 2) * m * (xc.diff(t) ** 2 + yc.diff(t) ** 2)
        + sp.Rational(1, 2) * I * _theta.diff(t) ** 2
    )
    return T - m * g * yc


def lagrange_equations(input: str = "force") -> list[sp.Expr]:
    """Euler-Lagrange residuals d/dt dL/dq' - dL/dq - Q_q (= 0) for q = x, theta,
    with generalized forces Q_x = F - b x', Q_theta = -c theta'.

    Parameters
    ----------
    input : {"force", "acceleration"}
        The input: force F on the cart [N], or the cart acceleration a [m/s^2].

    Returns
    -------
    list of sympy.Expr
        The residuals for x and theta (for the acceleration input, x'' - a and theta's).
    """
    L = lagrangian()
    ex = _plain(L.diff(_x.diff(t)).diff(t) - L.diff(_x)) - (F - b * x_dot)
    eth = _plain(L.diff(_theta.diff(t)).diff(t) - L.diff(_theta)) - (-c * theta_dot)
    if input == "acceleration":
        ex = x_ddot - a
    return [sp.expand(ex), sp.expand(eth)]


@dataclasses.dataclass(frozen=True)
class Derivation:
    """Every step of the derivation for one set of model options.

    Parameters
    ----------
    convention : str
        State convention (:mod:`invpend.conventions`).
    input : str
        ``force`` (F [N]) or ``acceleration`` (a [m/s^2]).
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod``.
    newton_euler : list of sympy.Eq
        The free-body equations.
    reactions : dict of sympy.Symbol to sympy.Expr
        The pivot forces H, V [N] solved from them.
    lagrange_agrees : bool
        Whether Lagrange's equations give the same accelerations.
    accelerations : dict of str to sympy.Expr
        The nonlinear accelerations [rad/s^2], [m/s^2], in the convention's angle.
    linear_equations : list of sympy.Eq
        The equations linearised about upright.
    states : tuple of str
        The convention's state names.
    input_symbol : sympy.Symbol
        F or a.
    A, B, C, D : sympy.Matrix
        The linear model, symbolic in M, m, b, l, I, g, c.
    transfer_functions : dict of str to tuple of sympy.Expr
        ``"output/input"`` to minimal (num, den), polynomials in s.
    substitutions : dict of sympy.Symbol to sympy.Expr
        What the pendulum choice substituted (I = 0, I = m (2l)^2/12).
    """

    convention: str
    input: str
    pendulum: str
    newton_euler: list[sp.Eq]
    reactions: dict[sp.Symbol, sp.Expr]
    lagrange_agrees: bool
    accelerations: dict[str, sp.Expr]  # nonlinear, in the convention's angle
    linear_equations: list[sp.Eq]
    states: tuple[str, ...]
    input_symbol: sp.Symbol
    A: sp.Matrix
    B: sp.Matrix
    C: sp.Matrix
    D: sp.Matrix
    transfer_functions: dict[str, tuple[sp.Expr, sp.Expr]]  # key -> (num, den), minimal, polynomials in s
    substitutions: dict[sp.Symbol, sp.Expr]

    def numeric(self, expr, params) -> sp.Expr:
        """``expr`` with the parameter values of ``params`` substituted.

        Parameters
        ----------
        expr : sympy.Expr or object sympy can sympify
            An expression in the parameter symbols M, m, b, l, I, g, c.
        params : Params
            The values (SI units).

        Returns
        -------
        sympy.Expr
            The expression with the numbers substituted.
        """
        values = {sym: getattr(params, name) for name, sym in PARAMETERS.items()}
        return sp.sympify(expr).subs(values)


def _pendulum_subs(pendulum: str) -> dict:
    if pendulum == "inertia":
        return {}
    if pendulum == "point-mass":
        return {I: sp.Integer(0)}
    if pendulum == "uniform-rod":
        return {I: m * (2 * l) ** 2 / 12}
    raise ModelError(f"unknown pendulum {pendulum!r}; known: {', '.join(PENDULUMS)}")


def _tidy(expr):
    """A rational function of sin and cos with sin^2 written as 1 - cos^2,
    numerator and denominator cancelled: zero iff the expression is zero."""
    sn, cs = sp.Symbol("_sin"), sp.Symbol("_cos")
    angles = sorted(expr.atoms(sp.sin, sp.cos) and {a.args[0] for a in expr.atoms(sp.sin, sp.cos)}, key=str)
    if len(angles) != 1:
        return sp.factor(sp.cancel(expr))
    ang = angles[0]
    e = sp.cancel(expr.subs({sp.sin(ang): sn, sp.cos(ang): cs}))
    num, den = sp.fraction(e)
    num = sp.rem(sp.expand(num), sn**2 + cs**2 - 1, sn) if num.has(sn) else num
    den = sp.rem(sp.expand(den), sn**2 + cs**2 - 1, sn) if den.has(sn) else den
    out = sp.factor(sp.cancel(num / den))
    return out.subs({sn: sp.sin(ang), cs: sp.cos(ang)})


@functools.lru_cache(maxsize=16)
def derive(convention: str = "problem4", input: str = "force", pendulum: str = "inertia") -> Derivation:
    """Derive the model symbolically (cached: the result is immutable).

    Parameters
    ----------
    convention : str
        State convention (:mod:`invpend.conventions`).
    input : {"force", "acceleration"}
        Force F [N] or cart acceleration a [m/s^2].
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod``.

    Returns
    -------
    Derivation
        Every step, from the free-body equations to the transfer functions.
    """
    if input not in INPUTS:
        raise ModelError(f"unknown input {input!r}; known: {', '.join(INPUTS)}")
    cv = conv.get(convention)
    sub = _pendulum_subs(pendulum)
    u = F if input == "force" else a

    ne = newton_euler_equations(input)
    sol = sp.solve(ne, [H, V, x_ddot, theta_ddot], dict=True)[0]
    lag = sp.solve(lagrange_equations(input), [x_ddot, theta_ddot], dict=True)[0]
    agrees = all(_tidy(sol[k] - lag[k]) == 0 for k in (x_ddot, theta_ddot))

    thdd = _tidy(sol[theta_ddot].subs(sub))
    xdd = _tidy(sol[x_ddot].subs(sub))
    reactions = {H: _tidy(sol[H].subs(sub)), V: _tidy(sol[V].subs(sub))}

    # state derivative in the problem4 convention, then a change of variables
    f = sp.Matrix([theta_dot, thdd, x_dot, xdd])
    z = sp.Matrix([theta, theta_dot, x, x_dot])
    at_rest = {theta: 0, theta_dot: 0, x: 0, x_dot: 0, u: 0}
    A0 = f.jacobian(z).subs(at_rest)
    B0 = f.jacobian(sp.Matrix([u])).subs(at_rest)
    T = sp.Matrix(cv.from_canonical.astype(int))
    A = (T * A0 * T.T).applyfunc(sp.factor)
    B = (T * B0).applyfunc(sp.factor)
    C = sp.Matrix(cv.output_matrix.astype(int))
    D = sp.zeros(C.rows, 1)

    if cv.angle == "phi":
        sg = int(conv.sign_between("theta", "phi"))  # theta = -phi
        flip = {theta: sg * phi, theta_dot: sg * phi_dot}
        accelerations = {"phi_ddot": _tidy(sg * thdd.subs(flip)), "x_ddot": _tidy(xdd.subs(flip))}
    else:
        accelerations = {"theta_ddot": thdd, "x_ddot": xdd}

    names = cv.states
    zsym = sp.Matrix([STATE_SYMBOLS[n] for n in names])
    rhs = A * zsym + B * u
    linear_eqs = [
        sp.Eq(sp.Symbol(names[1] + "'"), sp.factor(rhs[1])),
        sp.Eq(sp.Symbol(names[3] + "'"), sp.factor(rhs[3])),
    ]

    resolvent = (s * sp.eye(4) - A).adjugate()
    char = sp.expand((s * sp.eye(4) - A).det())
    tfs = {}
    for i, out in enumerate(cv.outputs):
        num = sp.expand((C[i, :] * resolvent * B)[0])
        # cancel() leaves polynomial numerator and denominator: seed 000 eq. 8's form,
        # the denominator led by Delta (or I + m l^2 for the acceleration input)
        n_, d_ = sp.fraction(sp.cancel(num / char))
        if sp.Poly(d_, s).LC().could_extract_minus_sign():
            n_, d_ = -n_, -d_
        n_, d_ = sp.collect(sp.expand(n_), s), sp.collect(sp.expand(d_), s)
        tfs[f"{out}/{'F' if input == 'force' else 'a'}"] = (n_, d_)
    return Derivation(
        convention=convention,
        input=input,
        pendulum=pendulum,
        newton_euler=ne,
        reactions=reactions,
        lagrange_agrees=agrees,
        accelerations=accelerations,
        linear_equations=linear_eqs,
        states=names,
        input_symbol=u,
        A=A,
        B=B,
        C=C,
        D=D,
        transfer_functions=tfs,
        substitutions=sub,
    )


def tf_coefficients(num: sp.Expr, den: sp.Expr) -> tuple[list[sp.Expr], list[sp.Expr]]:
    """Coefficient lists (highest power first) of a transfer function in s.

    Parameters
    ----------
    num, den : sympy.Expr
        Numerator and denominator, polynomials in s.

    Returns
    -------
    tuple of (list of sympy.Expr, list of sympy.Expr)
        The coefficients of num and den.
    """
    return sp.Poly(num, s).all_coeffs(), sp.Poly(den, s).all_coeffs()


def with_delta(expr):
    """Display helper: write I(M+m) + M m l^2 as Delta.

    Parameters
    ----------
    expr : sympy.Expr
        An expression in the parameter symbols.

    Returns
    -------
    sympy.Expr
        The same with every occurrence of I(M+m) + M m l^2 [kg^2 m^2] written as Delta.
    """
    expanded = sp.expand(DELTA)
    return sp.sympify(expr).subs(expanded, Delta)
