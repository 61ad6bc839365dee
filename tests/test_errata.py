"""One test per erratum of src/invpend/data/seed-errata.md: the printed form is wrong, the correction is right.

"Right" means equal to invpend's symbolic derivation (Newton-Euler and Lagrange,
tests/test_symbolic.py) or to a closed form; printed numbers come from
tests/reference/seed001.json.
"""

import re
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from invpend.design.lqr import lqr
from invpend.design.pid import angle_pid
from invpend.models import linear, transfer
from invpend.models import symbolic as S
from invpend.params import PRESETS

M, m, b, l, I, g, s = S.M, S.m, S.b, S.l, S.I, S.g, S.s
phi, phid, x, xd, th, thd = S.phi, S.phi_dot, S.x, S.x_dot, S.theta, S.theta_dot
NOFRICTION = {S.b: 0, S.c: 0}
P4 = {M: 1.42, m: 0.12, l: 0.188, I: 0.0014, g: 9.8, b: 0.1, S.c: 0}
ERRATA = Path(__file__).parents[1] / "src" / "invpend" / "data" / "seed-errata.md"


def zero(expr) -> bool:
    return sp.simplify(expr) == 0


def test_every_computable_erratum_has_a_test():
    text = ERRATA.read_text(encoding="utf-8")
    ids = re.findall(r"\| (E\d{3}-\d+) \|.*\| ([^|]*) \|$", text, flags=re.M)
    assert len(ids) >= 25
    names = set(globals())
    for eid, proof in ids:
        test = "test_" + eid.replace("-", "_")
        if "*text*" in proof:
            assert test not in names
        else:
            assert f"`{test}`" in proof and test in names, eid


def test_E000_1():
    # eq. 5 (seed000 convention) is the first-order (Jacobian) expansion of the nonlinear model
    d = S.derive("seed000", "force", "inertia")
    acc = d.accelerations
    z0 = {phi: 0, phid: 0, x: 0, xd: 0, S.F: 0}
    for name in ("phi_ddot", "x_ddot"):
        f = acc[name].subs(S.c, 0)
        lin = sum(sp.diff(f, v).subs(z0) * v for v in (phi, phid, xd, S.F))
        row = 3 if name == "phi_ddot" else 1
        assert zero(lin - (d.A[row, :] * sp.Matrix([x, xd, phi, phid]))[0].subs(S.c, 0) - d.B[row] * S.F)
    # eq. 5: F = (M+m) x'' - ml phi'' + b x',  (I+ml^2) phi'' = ml x'' + mgl phi
    pdd = d.A[3, :] * sp.Matrix([x, xd, phi, phid]) + d.B[3, :] * sp.Matrix([S.F])
    xdd = d.A[1, :] * sp.Matrix([x, xd, phi, phid]) + d.B[1, :] * sp.Matrix([S.F])
    pdd, xdd = pdd[0].subs(S.c, 0), xdd[0].subs(S.c, 0)
    assert zero((M + m) * xdd - m * l * pdd + b * xd - S.F)
    assert zero((I + m * l**2) * pdd - m * l * xdd - m * g * l * phi)
    # keeping cos = 1 - phi^2/2 would leave a phi^2 term: not linear
    assert sp.diff((sp.Integer(1) - phi**2 / 2) * m * l, phi, 2) != 0


def test_E000_2():
    # with A(s) = X(s) s^2 as the input, eq. 7 phi/A = ml / ((I+ml^2) s^2 - mgl) is the acceleration-input TF
    d = S.derive("seed000", "acceleration", "inertia")
    num, den = d.transfer_functions["phi/a"]
    assert zero((num / den).subs(S.c, 0) - m * l / ((I + m * l**2) * s**2 - m * g * l))


def test_E000_4():
    d = S.derive("seed000", "acceleration", "uniform-rod")
    pdd = (d.A[3, :] * sp.Matrix([x, xd, phi, phid]))[0] + d.B[3] * S.a  # phi'' with x'' = a
    printed = 3 * g / (4 * l) + 3 / (4 * l) * S.a
    corrected = 3 * g / (4 * l) * phi + 3 / (4 * l) * S.a
    assert zero(pdd.subs(S.c, 0) - corrected)
    assert not zero(pdd.subs(S.c, 0) - printed)
    assert printed.subs(S.a, 0) != 0  # the printed form accelerates an upright pendulum at rest


def test_E001_5():
    # a uniform rod of length 2l: I = m (2l)^2 / 12, which for m = 0.12, l = 0.188 is Problem 4's I = 0.0014
    rod = 0.12 * (2 * 0.188) ** 2 / 12
    assert rod == pytest.approx(0.00141376, rel=1e-6) and round(rod, 4) == 0.0014
    # and the rod model's formulas ((M+m)g/(Ml), ...) are the point-mass (I = 0) model's
    d = S.derive("problem4", "force", "point-mass")
    assert zero(d.A[1, 0] - (M + m) * g / (M * l))


def test_E001_6():
    xdd, tdd, u = sp.symbols("xdd tdd u")
    second = sp.Eq(m * l**2 * tdd + m * l * xdd, m * g * l * th)  # seed 001, with I = 0
    for first, right in ((sp.Eq((M + m) * xdd + m * tdd, u), False), (sp.Eq((M + m) * xdd + m * l * tdd, u), True)):
        sol = sp.solve([first, second], [xdd, tdd], dict=True)[0]
        printed_row = (M + m) * g / (M * l) * th - u / (M * l)  # seed 001's state matrix row
        assert zero(sol[tdd] - printed_row) is right


def test_E001_7():
    p = I * (M + m) + M * m * l**2
    printed = sp.Matrix(
        [
            [0, 1, 0, 0],
            [m * g * l * (M + m) / p, -(I + m * l**2) * b / p, 0, 0],
            [0, 0, 0, 1],
            [-(m**2) * g * l**2 / p, -m * l * b / p, 0, 0],
        ]
    )
    corrected = sp.Matrix(
        [
            [0, 1, 0, 0],
            [m * g * l * (M + m) / p, 0, 0, m * l * b / p],
            [0, 0, 0, 1],
            [-(m**2) * g * l**2 / p, 0, 0, -(I + m * l**2) * b / p],
        ]
    )
    A = S.derive("problem4", "force", "inertia").A.subs(S.c, 0)
    assert (A - corrected).applyfunc(sp.simplify) == sp.zeros(4, 4)
    assert (A - printed).applyfunc(sp.simplify) != sp.zeros(4, 4)


def test_E001_8():
    assert zero((M + m) * (I + m * l**2) - (m * l) ** 2 - (I * (M + m) + M * m * l**2))


def test_E001_9():
    # K is constant and solves the algebraic (infinite-horizon) Riccati equation
    d = lqr(linear.problem4_model())
    A, B = np.asarray(d.plant.A), np.asarray(d.plant.B)
    res = A.T @ d.S + d.S @ A - d.S @ B @ B.T @ d.S + np.eye(4)
    assert np.max(np.abs(res)) < 1e-9 * np.max(np.abs(d.S))


def test_E001_10(seed001):
    printed = np.array(seed001["lqr_K"]["value"])
    from_rounded = lqr(linear.problem4_model()).K.ravel()
    from_formulas = lqr(linear.linearize(PRESETS["problem4"].replace(b=0.0))).K.ravel()
    np.testing.assert_allclose(from_rounded, printed, atol=0.5e-4)
    assert np.max(np.abs(from_formulas - printed)) > 0.5e-4  # not what the first listing computes
    np.testing.assert_allclose(from_formulas, [-36.9686, -5.8462, -1.0000, -2.3377], atol=0.5e-4)


def test_E001_12():
    xdd, tdd = sp.symbols("xdd tdd")
    printed = [
        (M + m) * xdd + m * tdd * sp.cos(th) - m * thd**2 * sp.sin(th) + b * xd - S.F,
        m * xdd * sp.cos(th) + (I + m * l**2) * tdd - m * g * l * sp.sin(th),
    ]
    corrected = [
        (M + m) * xdd + m * l * tdd * sp.cos(th) - m * l * thd**2 * sp.sin(th) + b * xd - S.F,
        m * l * xdd * sp.cos(th) + (I + m * l**2) * tdd - m * g * l * sp.sin(th),
    ]
    lag = [e.subs({S.x_ddot: xdd, S.theta_ddot: tdd, S.c: 0}) for e in S.lagrange_equations("force")]
    for got, wrong, right in zip(lag, printed, corrected):
        assert zero(got - right)
        assert not zero(got - wrong)


def test_E001_13():
    X, P, U = sp.symbols("X Phi U")
    eq1 = sp.Eq((I + m * l**2) * P * s**2 - m * g * l * P, m * l * X * s**2)
    eq2 = sp.Eq((M + m) * X * s**2 + b * X * s - m * l * P * s**2, U)
    sol = sp.solve([eq1, eq2], [X, P], dict=True)[0]
    d = S.derive("seed000", "force", "inertia")
    num, den = d.transfer_functions["phi/F"]
    assert zero(sol[P] / U - (num / den).subs(S.c, 0))
    # the printed chain would force (I+ml^2)Phi s^2 - mgl Phi = U: phi/U = 1/((I+ml^2)s^2 - mgl), not the model's
    assert not zero(1 / ((I + m * l**2) * s**2 - m * g * l) - (num / den).subs(S.c, 0))


def _den3():
    num, den = S.derive("seed000", "force", "inertia").transfer_functions["phi/F"]
    return sp.Poly(sp.expand(den.subs(S.c, 0)), s)


def test_E001_14():
    q = (M + m) * (I + m * l**2) - (m * l) ** 2
    correct = q * s**3 + b * (I + m * l**2) * s**2 - (M + m) * m * g * l * s - b * m * g * l
    printed = q * s**3 + b * (I + m * l**2) * s**2 - (M + m) * m * g * l * s - b * m * g
    num, den = S.derive("seed000", "force", "inertia").transfer_functions["phi/F"]
    assert zero((num / den).subs(S.c, 0) - m * l * s / correct)
    assert not zero((num / den).subs(S.c, 0) - m * l * s / printed)


def test_E001_15():
    q = (M + m) * (I + m * l**2) - (m * l) ** 2
    correct = q * s**4 + b * (I + m * l**2) * s**3 - (M + m) * m * g * l * s**2 - b * m * g * l * s
    printed = q * s**4 + b * (I + m * l**2) * s**3 - (M + m) * m * g * l * s**2 - b * m * g
    num, den = S.derive("seed000", "force", "inertia").transfer_functions["x/F"]
    G = (num / den).subs(S.c, 0)
    assert zero(G - ((I + m * l**2) * s**2 - m * g * l) / correct)
    assert not zero(G - ((I + m * l**2) * s**2 - m * g * l) / printed)


def test_E001_16():
    # the seed's explicit x'' (b dropped) equals the derived one at b = 0 and differs for b > 0
    J = I + m * l**2
    u = S.F
    seed_xdd = (J * u + m * l * J * thd**2 * sp.sin(th) - m**2 * l**2 * g * sp.sin(th) * sp.cos(th)) / (
        J * (M + m) - m**2 * l**2 * sp.cos(th) ** 2
    )
    ours = S.derive("problem4", "force", "inertia").accelerations["x_ddot"].subs(S.c, 0)
    assert zero(ours.subs(b, 0) - seed_xdd)
    assert not zero(ours - seed_xdd)


def test_E001_17():
    v = {k: float(val) for k, val in P4.items()}
    J = v[I] + v[m] * v[l] ** 2
    delta = v[I] * (v[M] + v[m]) + v[M] * v[m] * v[l] ** 2
    assert J == pytest.approx(0.005641, abs=5e-7)  # the u coefficient of x'' numerator
    assert abs(J - 0.0022) > 1e-3  # printed 0.0022 is wrong
    assert v[I] * (v[M] + v[m]) == pytest.approx(0.0022, abs=5e-5)  # ... it is I(M+m)
    assert 0.0022 / 0.0082 == pytest.approx(0.2683, abs=5e-5)  # the printed 0.2683 follows from it
    assert J / delta == pytest.approx(0.6898, abs=5e-5)  # correct: Problem 4's B4
    assert v[m] ** 2 * v[l] ** 2 * v[g] / delta == pytest.approx(0.6099, abs=5e-5)
    # the printed theta'' numbers are the right ones divided by the rounded 0.0082
    assert 0.0226 / 0.0082 == pytest.approx(2.7561, abs=5e-5)
    assert 0.3405 / 0.0082 == pytest.approx(41.5244, abs=5e-5)
    assert v[m] * v[l] / delta == pytest.approx(2.7584, abs=5e-5)
    assert (v[M] + v[m]) * v[m] * v[g] * v[l] / delta == pytest.approx(41.63, abs=5e-3)


def test_E001_18():
    # from the linearised pendulum equation ml x'' + J theta'' = mgl theta: X = (g - (J/ml) s^2)/s^2 Theta
    d = S.derive("problem4", "force", "inertia")
    (nt, dt), (nx, dx) = d.transfer_functions["theta/F"], d.transfer_functions["x/F"]
    ratio = sp.cancel(((nx / dx) / (nt / dt)).subs(S.c, 0))
    J = I + m * l**2
    assert zero(ratio - (g - J / (m * l) * s**2) / s**2)
    v = dict(P4)
    assert float((J / (m * l)).subs(v)) == pytest.approx(0.2501, abs=5e-5)
    # the printed -0.0973 and 3.4325 follow from the wrong 0.2683: 0.2683/-2.7561 and -0.6098 + 0.2683*41.5244/2.7561
    assert 0.2683 / 2.7561 == pytest.approx(0.0973, abs=5e-5)
    assert -0.6098 + 0.2683 * 41.5244 / 2.7561 == pytest.approx(3.4325, abs=5e-4)


def test_E001_19(seed001):
    # the printed P_cart's s^2 / s^4 coefficient ratio is J/Delta: 0.6613 for I = 0.014, 0.6898 for I = 0.0014
    ref = seed001["P_cart"]
    ratio = ref["num"][0] / ref["den"][0]
    for preset, expected in (("problem4-pid", True), ("problem4", False)):
        p = PRESETS[preset]
        assert (abs(ratio - p.pivot_inertia / p.delta) < 2e-3) is expected


def test_E001_21(seed001):
    # the code's P_pend is cubic; the printed T1 = feedback(P_pend, C) has the quartic denominator it implies
    r = angle_pid(linear.linearize(PRESETS["problem4-pid"]))
    num, den = transfer.polys(r.P_pend)
    assert den.size == 4 and len(seed001["P_pend_printed"]["den"]) == 5
    assert len(seed001["T1"]["den"]) == den.size + 1  # s * cubic + n (Kd s^2 + Kp s + Ki)


def test_E001_23():
    p = PRESETS["problem4-pid"]
    theta = {c.key: c for c in transfer.channels(linear.linearize(p))}["theta/F"].minimal
    num, _ = transfer.polys(theta)
    assert num[0] < 0  # theta/F in the problem's own convention: -ml s / q
    assert transfer.polys(angle_pid(linear.linearize(p)).P_pend)[0][0] > 0  # the code's P_pend: phi = -theta
    # positive seed gains on theta instead of phi: the loop is unstable
    import control

    T = control.feedback(theta, angle_pid(linear.linearize(p)).pid.tf())
    assert np.max(transfer.minimal(T).poles().real) > 0


def test_E001_24(seed001):
    p = PRESETS["problem4-pid"]
    q = p.delta
    assert seed001["P_cart"]["den"][0] == pytest.approx(q**3, rel=1e-3)
    assert seed001["T2"]["den"][0] == pytest.approx(q**6, rel=1e-3)
