"""The tests of src/invpend/data/seed-errata.md, one per computable entry, named after its id.

For an *error* (sections 1 and 2 of the document) the test computes the form the seed prints and the
correct one, asserts that they differ (for numbers: by more than half a unit of the last printed digit)
and that the correct one is right. For a *remark* (section 3) it checks the reason the document gives
for the point not being an error.

"Right" is checked against a derivation written here, independently of invpend's models: Lagrange's
equations of the cart-pole with sympy (``EX``, ``ETH``). Numbers the seed prints come from
tests/reference/seed001.json; numbers its MATLAB code prints are reproduced with MATLAB's rules for
``tf`` arithmetic (``Mtf``), which reproduce every printed coefficient to its 4 digits.
"""

import functools
import math
import re
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

from .conftest import unavailable

ROOT = Path(__file__).parents[1]
ERRATA = ROOT / "src" / "invpend" / "data" / "seed-errata.md"
# the seeds are not part of the repository; the quote check runs where they are (the project's workspace)
SEEDS = {"E000": "000_aa07aa7d6f6bf878.txt", "E001": "001_b151412634725401.txt"}
SEED_DIR = ROOT.parent / "shared" / "seeds"

# ---------------------------------------------------------------------------------------------------
# The independent derivation: seed 001's convention, theta from the upward vertical, positive towards +x;
# centre of mass at distance l from the pivot, inertia I about it, viscous friction b on the cart.
M, m, b, l, I, g, u, s = sp.symbols("M m b l I g u s")
x, xd, xdd, th, thd, thdd = sp.symbols("x xd xdd theta thetad thetadd")
phi, phid, phidd = sp.symbols("phi phid phidd")  # seed 000's angle, phi = -theta
J = I + m * l**2  # inertia about the pivot
DELTA = I * (M + m) + M * m * l**2  # seed 000's Delta, seed 001's p and q
P4 = {M: sp.Rational("1.42"), m: sp.Rational("0.12"), b: sp.Rational("0.1"), l: sp.Rational("0.188")}
P4 |= {I: sp.Rational("0.0014"), g: sp.Rational("9.8")}  # Problem 4's statement (SI)


def _lagrange():
    vx, vy = xd + l * thd * sp.cos(th), -l * thd * sp.sin(th)  # centre of mass: (x + l sin th, l cos th)
    lag = M * xd**2 / 2 + m * (vx**2 + vy**2) / 2 + I * thd**2 / 2 - m * g * l * sp.cos(th)

    def ddt(f):
        return sum(sp.diff(f, q) * dq for q, dq in ((x, xd), (xd, xdd), (th, thd), (thd, thdd)))

    ex = ddt(sp.diff(lag, xd)) - sp.diff(lag, x) - (u - b * xd)
    eth = ddt(sp.diff(lag, thd)) - sp.diff(lag, th)
    return (sp.expand(sp.trigsimp(sp.expand(e))) for e in (ex, eth))  # m l^2 (sin^2 + cos^2) -> m l^2


EX, ETH = _lagrange()  # both = 0: the cart's and the pendulum's equation
ACC = sp.solve([EX, ETH], [xdd, thdd], dict=True)[0]  # the nonlinear accelerations
TO_PHI = {th: -phi, thd: -phid, thdd: -phidd}


def zero(expr) -> bool:
    """Identically zero (rational functions of sin, cos: cancelled exactly)."""
    trig = {f(v): sp.Symbol(f"{f.__name__}_{v}") for v in (th, phi) for f in (sp.sin, sp.cos)}
    return sp.cancel(sp.together(expr.subs(trig))) == 0 or sp.simplify(expr) == 0


def nonzero(expr) -> bool:
    """Not identically zero: its value at a generic point (30 digits) is not 0 (a proof, not a tolerance)."""
    free = sorted(expr.free_symbols, key=str)
    assert len(free) <= 12
    point = {v: sp.Rational(p, 7) for v, p in zip(free, (11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53), strict=False)}
    return abs(sp.N(expr.subs(point), 30)) > 1e-20


def linear_part(expr, variables):
    at0 = {v: 0 for v in variables}
    return sum(sp.diff(expr, v).subs(at0) * v for v in variables)


@functools.cache
def linear_AB():
    """A, B of the linearisation about the upright rest, state [theta, theta', x, x'] (seed 001's order)."""
    z = [th, thd, x, xd]
    f = sp.Matrix([thd, ACC[thdd], xd, ACC[xdd]])
    at0 = {th: 0, thd: 0, x: 0, xd: 0, u: 0}
    return f.jacobian(z).subs(at0).applyfunc(sp.simplify), f.diff(u).subs(at0).applyfunc(sp.simplify)


@functools.cache
def transfer_functions():
    """Theta/U and X/U of the linearised equations (Laplace transform, zero initial state)."""
    X, TH, U = sp.symbols("X Theta U")
    lap = {xdd: s**2 * X, xd: s * X, x: X, thdd: s**2 * TH, thd: s * TH, th: TH, u: U}
    eqs = [linear_part(e, [x, xd, xdd, th, thd, thdd, u]).subs(lap) for e in (EX, ETH)]
    sol = sp.solve(eqs, [X, TH], dict=True)[0]
    return sp.cancel(sol[TH] / U), sp.cancel(sol[X] / U)


def num(expr, values=P4) -> float:
    return float(expr.subs(values))


def half_unit(decimals: int) -> float:
    """Half a unit in the last printed decimal: the printed number's own precision."""
    return 0.5 * 10.0**-decimals


def sig_close(printed, values, digits=4) -> bool:
    """Every printed coefficient (``digits`` significant digits) agrees with the value to its precision."""
    values = np.asarray(values, float)
    if len(printed) != len(values):
        return False
    scale = np.max(np.abs(values))
    for p, v in zip(printed, values):
        if p == 0:
            if abs(v) > 1e-9 * scale:
                return False
        elif abs(p - v) > 0.5 * 10.0 ** (math.floor(math.log10(abs(p))) - digits + 1):
            return False
    return True


# ---------------------------------------------------------------------------------------------------
# MATLAB's tf arithmetic, as the seed's PID code uses it: SISO transfer functions as coefficient arrays
# (highest power first), never cancelled; a number k is tf(k, 1), so "expr/q" puts q into the
# denominator; a + b = (na db + nb da) / (da db); feedback(G, C) = nG dC / (dG dC + nG nC).
class Mtf:
    def __init__(self, num, den=(1.0,)):
        self.num, self.den = np.atleast_1d(np.asarray(num, float)), np.atleast_1d(np.asarray(den, float))

    @staticmethod
    def of(v):
        return v if isinstance(v, Mtf) else Mtf([v])

    def __add__(self, o):
        o = Mtf.of(o)
        return Mtf(np.polyadd(np.polymul(self.num, o.den), np.polymul(o.num, self.den)), np.polymul(self.den, o.den))

    __radd__ = __add__

    def __neg__(self):
        return Mtf(-self.num, self.den)

    def __sub__(self, o):
        return self + -Mtf.of(o)

    def __mul__(self, o):
        o = Mtf.of(o)
        return Mtf(np.polymul(self.num, o.num), np.polymul(self.den, o.den))

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = Mtf.of(o)
        return Mtf(np.polymul(self.num, o.den), np.polymul(self.den, o.num))

    def __pow__(self, n):
        out = Mtf([1.0])
        for _ in range(n):
            out = out * self
        return out


def feedback(G, C):
    G, C = Mtf.of(G), Mtf.of(C)
    return Mtf(np.polymul(G.num, C.den), np.polyadd(np.polymul(G.den, C.den), np.polymul(G.num, C.num)))


SEED_PID = Mtf([30.0, 100.0, 1.0], [1.0, 0.0])  # pid(Kp=100, Ki=1, Kd=30) = (Kd s^2 + Kp s + Ki) / s


def seed_pid_code(I=0.014):
    """The seed's PID listing, line for line (its parameters; I = 0.014 as printed)."""
    mCart, mPend, b, g, L = 1.42, 0.12, 0.1, 9.8, 0.188
    q = (mCart + mPend) * (I + mPend * L**2) - (mPend * L) ** 2
    s = Mtf([1.0, 0.0])
    # the listing's two statements, each broken over two lines in the seed (E001-20)
    cart_den = s**4 + (b * (I + mPend * L**2)) * s**3 / q - ((mCart + mPend) * mPend * g * L) * s**2 / q
    P_cart = (((I + mPend * L**2) / q) * s**2 - (mPend * g * L / q)) / (cart_den - b * mPend * g * L * s / q)
    pend_den = s**3 + (b * (I + mPend * L**2)) * s**2 / q - ((mCart + mPend) * mPend * g * L) * s / q
    P_pend = (mPend * L * s / q) / (pend_den - b * mPend * g * L / q)
    T1 = feedback(P_pend, SEED_PID)
    T2 = feedback(1, P_pend * SEED_PID) * P_cart
    return {"P_cart": P_cart, "P_pend": P_pend, "T1": T1, "T2": T2, "q": q}


def coeffs(expr):
    """Numerator and denominator coefficients of a rational function of s, made monic in the denominator."""
    n, d = sp.fraction(sp.cancel(sp.together(expr)))
    n, d = sp.Poly(n, s).all_coeffs(), sp.Poly(d, s).all_coeffs()
    lead = d[0]
    return [float(c / lead) for c in n], [float(c / lead) for c in d]


# ---------------------------------------------------------------------------------------------------
# The document itself


def _entries():
    """{section number: [(id, columns)]} from the document's three numbered sections."""
    out = {}
    for part in re.split(r"^## ", ERRATA.read_text(encoding="utf-8"), flags=re.M)[1:]:
        head, _, body = part.partition("\n")
        number = re.match(r"(\d)\. ", head)
        rows = [[c.strip() for c in r.strip().strip("|").split("|")] for r in body.splitlines() if r.startswith("| E")]
        if rows:
            assert number, f"a table outside the numbered sections: {head!r}"
            out[int(number.group(1))] = [(r[0], r) for r in rows]
    return out


def test_every_entry_is_classified_and_tested():
    sections = _entries()
    assert sorted(sections) == [1, 2, 3]
    ids = [eid for rows in sections.values() for eid, _ in rows]
    assert len(ids) == len(set(ids)), "an id appears twice"
    named = {name for name in globals() if re.fullmatch(r"test_E\d{3}_\d+", name)}
    cited = set()
    for number, rows in sections.items():
        for eid, cols in rows:
            assert len(cols) == 5, eid
            test = "test_" + eid.replace("-", "_")
            proof = cols[4]
            if number == 1:  # an error that changes results can be computed: it must be
                assert f"`{test}`" in proof and test in named, eid
            elif "*text*" in proof:
                assert test not in named, f"{eid} is marked *text* but has {test}"
            else:
                assert f"`{test}`" in proof and test in named, eid
            if number == 3:  # a remark says why it is not an error (or that it cannot be settled)
                assert re.match(r"(Not an error|Unsettled)\b", cols[3]), eid
            if test in named:
                cited.add(test)
    assert named == cited, f"tests that no entry names: {sorted(named - cited)}"


def _normal(text: str) -> str:
    return re.sub(r"[\s$]", "", re.sub(r"\\text\{([^}]*)\}", r"\1", text))  # \text{从输入 } -> 从输入


def test_quotes_are_verbatim():
    # every "quoted" Chinese text in the 'place' and 'printed' columns is the seed's, up to spaces and the $
    # of its formulas (the 'correct' column quotes corrections too, so it is not checked here)
    if not SEED_DIR.is_dir():
        unavailable(f"the seed documents are not beside the clone ({SEED_DIR})")
    seeds = {k: _normal((SEED_DIR / name).read_text(encoding="utf-8")) for k, name in SEEDS.items()}
    checked = 0
    for rows in _entries().values():
        for eid, cols in rows:
            for quote in re.findall(r'"([^"]+)"', cols[1] + " " + cols[2]):
                if not re.search(r"[\u4e00-\u9fff]", quote):
                    continue
                for piece in quote.split("…"):
                    assert _normal(piece) in seeds[eid[:4]], f"{eid}: {piece!r} is not in seed {eid[1:4]}"
                    checked += 1
    assert checked >= 20


def test_counts_in_report_and_readme():
    from invpend.documents import report

    sections = _entries()
    counts = report.errata_counts()
    assert list(counts.values()) == [len(sections[k]) for k in (1, 2, 3)]
    summary = report.errata_summary()
    for k in (1, 2, 3):
        assert str(len(sections[k])) in summary
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- errata-counts -->(.*?)<!-- /errata-counts -->", readme, flags=re.S)
    assert block, "README.md lost its <!-- errata-counts --> block"
    assert " ".join(block.group(1).split()) == summary, (
        "README.md's errata counts disagree with seed-errata.md; put this between the errata-counts markers:\n"
        + summary
    )


# ---------------------------------------------------------------------------------------------------
# Section 1: errors that change results


def test_E000_1():
    # seed 000's nonlinear equations (phi = -theta) and its eq. 5
    ex, ep = EX.subs(TO_PHI), -ETH.subs(TO_PHI)
    eq5 = [(M + m) * xdd - m * l * phidd + b * xd - u, J * phidd - m * l * xdd - m * g * l * phi]
    printed = {sp.sin(phi): phi, sp.cos(phi): 1 - phi**2 / 2}  # "sin x = x, cos x = 1 - x^2/2", nothing else
    first_order = {sp.sin(phi): phi, sp.cos(phi): 1, phid: 0}  # phi'^2 ~ 0: phi' enters only squared
    assert sp.expand(ex).has(phid**2)  # so phid -> 0 drops exactly the phi'^2 terms
    for nonlinear, target in zip((ex, ep), eq5):
        assert zero(nonlinear.subs(first_order) - target)
        rest = sp.expand(nonlinear.subs(printed) - target)
        assert rest != 0 and sp.Poly(rest, phi, phidd, xdd).total_degree() == 3  # phi^2 phi'', phi^2 x''


def test_E000_4():
    # eq. 5 with I = m (2l)^2 / 12 solved for phi''
    pdd = sp.solve((J * phidd - m * l * xdd - m * g * l * phi).subs(I, m * (2 * l) ** 2 / 12), phidd)[0]
    printed = 3 * g / (4 * l) + 3 / (4 * l) * xdd
    corrected = 3 * g / (4 * l) * phi + 3 / (4 * l) * xdd
    assert zero(pdd - corrected) and nonzero(pdd - printed)
    # as printed, an upright pendulum at rest (phi = 0, x'' = 0) accelerates at 3g/(4l) = 39.1 rad/s^2
    assert num(printed.subs(xdd, 0)) == pytest.approx(39.0957, abs=1e-4) and pdd.subs({phi: 0, xdd: 0}) == 0


def test_E001_5(seed001):
    A, _ = linear_AB()
    # the rod model's printed row (M+m)g/(Ml) is the point mass's (I = 0) ...
    assert zero(A[1, 0].subs(I, 0) - (M + m) * g / (M * l))
    printed_rod = num((M + m) * g / (M * l))
    rod = A[1, 0].subs(I, m * (2 * l) ** 2 / 12)  # ... a uniform rod of length 2l has I = m (2l)^2 / 12
    assert printed_rod == pytest.approx(56.5328, abs=1e-4) and num(rod) == pytest.approx(41.5224, abs=1e-4)
    assert abs(printed_rod - num(rod)) > 10
    # and that I is Problem 4's 0.0014, whose A is the printed one (the ball model keeps I: the swap)
    assert num(m * (2 * l) ** 2 / 12) == pytest.approx(0.00141376, abs=1e-12) and round(0.00141376, 4) == 0.0014
    assert abs(num(A[1, 0]) - seed001["problem4_A"]["value"][1][0]) < half_unit(2)


def test_E001_6():
    second = m * l**2 * thdd + m * l * xdd - m * g * l * th  # the rod model's second equation (I = 0)
    printed_row = (M + m) * g / (M * l) * th - u / (M * l)  # its printed state-matrix row for theta''
    for first, right in (((M + m) * xdd + m * thdd - u, False), ((M + m) * xdd + m * l * thdd - u, True)):
        sol = sp.solve([first, second], [xdd, thdd], dict=True)[0]
        assert zero(sol[thdd] - printed_row) is right


def test_E001_7():
    p = DELTA
    printed = sp.Matrix(
        [
            [0, 1, 0, 0],
            [m * g * l * (M + m) / p, -J * b / p, 0, 0],
            [0, 0, 0, 1],
            [-(m**2) * g * l**2 / p, -m * l * b / p, 0, 0],
        ]
    )
    corrected = sp.Matrix(
        [
            [0, 1, 0, 0],
            [m * g * l * (M + m) / p, 0, 0, m * l * b / p],
            [0, 0, 0, 1],
            [-(m**2) * g * l**2 / p, 0, 0, -J * b / p],
        ]
    )
    A, _ = linear_AB()
    assert (A - corrected).applyfunc(sp.simplify) == sp.zeros(4, 4)
    # for Problem 4 the printed matrix differs in four entries, by up to m l b / p = 0.2758
    diff = np.array((printed - corrected).subs(P4), dtype=float)
    assert np.count_nonzero(np.abs(diff) > 1e-12) == 4 and np.max(np.abs(diff)) == pytest.approx(0.27584, abs=1e-5)


def _seed_listing_AB(values=P4):
    """A and B as the first LQR listing writes them (b not used)."""
    p = I * (M + m) + M * m * l**2
    A = sp.Matrix([[0, 1, 0, 0], [(M + m) * m * g * l / p, 0, 0, 0], [0, 0, 0, 1], [-(m**2) * g * l**2 / p, 0, 0, 0]])
    B = sp.Matrix([0, -m * l / p, 0, (I + m * l**2) / p])
    return np.array(A.subs(values), dtype=float), np.array(B.subs(values), dtype=float)


def _lqr(A, B, R=1.0):
    S = solve_continuous_are(A, B, np.eye(4), np.array([[R]]))
    return (B.T @ S / R).ravel(), S


def test_E001_9():
    # the printed cost has a finite horizon T; its optimal gain comes from the Riccati *differential*
    # equation with S(T) = 0, so K(t) = B' S(t) varies and is 0 at t = T: not the constant K the seed prints
    A, B = _seed_listing_AB()
    K_inf, _ = _lqr(A, B)

    def riccati(_tau, y):  # in reverse time tau = T - t
        S = y.reshape(4, 4)
        return (A.T @ S + S @ A - S @ B @ B.T @ S + np.eye(4)).ravel()

    tau = 40.0  # the gain at time t depends on the time to go, T - t
    sol = solve_ivp(riccati, (0.0, tau), np.zeros(16), rtol=1e-10, atol=1e-12, dense_output=True)
    K_to_go = {togo: (B.T @ sol.sol(togo).reshape(4, 4)).ravel() for togo in (0.0, 1.0, 5.0, tau)}
    assert np.max(np.abs(K_to_go[0.0])) == 0  # at the horizon
    assert np.max(np.abs(K_to_go[1.0] - K_inf)) > 1.0  # one second before it: far from the printed K
    np.testing.assert_allclose(K_to_go[1.0], [-31.75, -5.03, -0.14, -0.52], atol=5e-3)  # the document's numbers
    assert np.max(np.abs(K_to_go[5.0] - K_inf)) > half_unit(4)  # five seconds before: still not it
    np.testing.assert_allclose(K_to_go[tau], K_inf, atol=1e-8)  # the printed K is the T -> infinity limit


def test_E001_34(seed001):
    # the cost weighs u, the plant receives u_hat = u - K X; regulating (u = 0) the printed cost is
    # the integral of X'QX alone, which the printed K does not minimise: a higher gain lowers it
    A, B = np.array(seed001["problem4_A"]["value"]), np.array(seed001["problem4_B"]["value"]).reshape(4, 1)
    Q = np.eye(4)

    def cost(K, R):  # trace of the cost matrix: the cost summed over unit initial states
        Acl = A - B @ K.reshape(1, 4)
        return np.trace(solve_continuous_lyapunov(Acl.T, -(Q + R * np.outer(K, K))))

    K, _ = _lqr(A, B)
    np.testing.assert_allclose(K, seed001["lqr_K"]["value"], atol=half_unit(4))
    K_high, _ = _lqr(A, B, R=0.01)
    assert cost(K_high, 0.0) < 0.9 * cost(K, 0.0)  # printed cost: the printed K is beaten
    assert cost(K, 1.0) < cost(K_high, 1.0)  # cost on the applied input: the printed K wins
    assert [cost(K_high, 0.0), cost(K, 0.0), cost(K, 1.0), cost(K_high, 1.0)] == pytest.approx(
        [9.99, 20.20, 117.8, 184.2], abs=0.05
    )  # the document's numbers
    rng = np.random.default_rng(0)
    for _ in range(20):
        other = K + 0.05 * rng.standard_normal(4) * np.abs(K)
        if np.max(np.linalg.eigvals(A - B @ other.reshape(1, 4)).real) < 0:
            assert cost(K, 1.0) <= cost(other, 1.0)


def test_E001_10(seed001):
    printed = np.array(seed001["lqr_K"]["value"])
    from_formulas, _ = _lqr(*_seed_listing_AB())  # what the first listing computes
    A_r, B_r = np.array(seed001["problem4_A"]["value"]), np.array(seed001["problem4_B"]["value"]).reshape(4, 1)
    from_rounded, _ = _lqr(A_r, B_r)  # the "完整代码" listing's rounded matrices
    tol = half_unit(seed001["lqr_K"]["printed_decimals"])
    assert np.max(np.abs(from_rounded - printed)) < tol
    assert np.max(np.abs(from_formulas - printed)) > 8 * tol
    assert abs(from_formulas[0] - printed[0]) == pytest.approx(4.1e-4, abs=0.05e-4)
    np.testing.assert_allclose(from_formulas, [-36.9686, -5.8462, -1.0000, -2.3377], atol=tol)


def test_E001_12():
    printed = [
        (M + m) * xdd + m * thdd * sp.cos(th) - m * thd**2 * sp.sin(th) + b * xd - u,
        m * xdd * sp.cos(th) + J * thdd - m * g * l * sp.sin(th),
    ]
    corrected = [
        (M + m) * xdd + m * l * thdd * sp.cos(th) - m * l * thd**2 * sp.sin(th) + b * xd - u,
        m * l * xdd * sp.cos(th) + J * thdd - m * g * l * sp.sin(th),
    ]
    for got, wrong, right in zip((EX, ETH), printed, corrected):
        assert zero(got - right) and nonzero(got - wrong)


def test_E001_13():
    X, P, U = sp.symbols("X Phi U")
    theta_u, _ = transfer_functions()
    # the two equations meant (seed 000 eq. 6) give the model's Phi/U = -Theta/U
    eq1 = J * P * s**2 - m * g * l * P - m * l * X * s**2
    eq2 = (M + m) * X * s**2 + b * X * s - m * l * P * s**2 - U
    sol = sp.solve([eq1, eq2], [X, P], dict=True)[0]
    assert zero(sol[P] / U + theta_u)
    # the printed chain A = B = U sets (I+ml^2) Phi s^2 - mgl Phi = U: a different Phi/U
    assert nonzero(1 / (J * s**2 - m * g * l) + theta_u)


def test_E001_14():
    theta_u, _ = transfer_functions()
    q = (M + m) * J - (m * l) ** 2
    correct = m * l * s / (q * s**3 + b * J * s**2 - (M + m) * m * g * l * s - b * m * g * l)
    printed = m * l * s / (q * s**3 + b * J * s**2 - (M + m) * m * g * l * s - b * m * g)
    assert zero(-theta_u - correct) and nonzero(-theta_u - printed)  # P_pend is in phi = -theta (E001-32)
    # for Problem 4 the last coefficient is b m g l = 0.02211, printed b m g = 0.1176
    assert (num(b * m * g * l), num(b * m * g)) == pytest.approx((0.0221, 0.1176), abs=5e-5)


def test_E001_15():
    _, x_u = transfer_functions()
    q = (M + m) * J - (m * l) ** 2
    numer = J * s**2 - m * g * l
    correct = numer / (q * s**4 + b * J * s**3 - (M + m) * m * g * l * s**2 - b * m * g * l * s)
    printed = numer / (q * s**4 + b * J * s**3 - (M + m) * m * g * l * s**2 - b * m * g)
    assert zero(x_u - correct) and nonzero(x_u - printed)


def test_E001_16():
    # the seed's explicit x'', theta'' (its "other transfer function": no s anywhere, nonlinear in theta)
    seed_xdd = (J * u + m * l * J * thd**2 * sp.sin(th) - m**2 * l**2 * g * sp.sin(th) * sp.cos(th)) / (
        J * (M + m) - m**2 * l**2 * sp.cos(th) ** 2
    )
    seed_thdd = (
        m * l * u * sp.cos(th) + m**2 * l**2 * thd**2 * sp.sin(th) * sp.cos(th) - (M + m) * m * g * l * sp.sin(th)
    ) / (m**2 * l**2 * sp.cos(th) ** 2 - J * (M + m))
    for seed, ours in ((seed_xdd, ACC[xdd]), (seed_thdd, ACC[thdd])):
        assert zero(ours.subs(b, 0) - seed)  # right without friction ...
        assert zero(ours - seed.subs(u, u - b * xd))  # ... the section's b x' is what is missing
    # Problem 4 moving at 1 m/s: the printed x'' is 0.07 m/s^2 off, theta'' 0.27 rad/s^2
    state = P4 | {th: 0.1, thd: 0.5, xd: 1.0, u: 0.5}
    off = [abs(num(ours - seed, state)) for seed, ours in ((seed_xdd, ACC[xdd]), (seed_thdd, ACC[thdd]))]
    assert off == pytest.approx([0.07, 0.27], abs=0.005)


def test_E001_17():
    v = {k: float(val) for k, val in P4.items()}
    tol = half_unit(4)
    # the printed steps: (0.0022u - 0.005θ)/0.0082 and (0.0226u - 0.3405θ)/(-0.0082)
    printed = {"xdd_u": 0.0022 / 0.0082, "thdd_u": -0.0226 / 0.0082, "thdd_th": 0.3405 / 0.0082}
    assert printed == pytest.approx({"xdd_u": 0.2683, "thdd_u": -2.7561, "thdd_th": 41.5244}, abs=tol)
    A, B = linear_AB()
    correct = {"xdd_u": num(B[3]), "thdd_u": num(B[1]), "thdd_th": num(A[1, 0])}
    assert correct == pytest.approx({"xdd_u": 0.6898, "thdd_u": -2.7584, "thdd_th": 41.6300}, abs=tol)
    for key in printed:
        assert abs(printed[key] - correct[key]) > 20 * tol, key
    off = [abs(printed[k] - correct[k]) for k in ("thdd_u", "thdd_th")]
    assert off == pytest.approx([0.0023, 0.106], abs=5e-4)  # the document's numbers
    # where the 0.0022 comes from: I (M+m), not the u coefficient I + m l^2
    assert round(v[I] * (v[M] + v[m]), 4) == 0.0022 and round(num(J), 4) == 0.0056
    # the printed theta coefficient of x'' (0.6098) is the correct one rounded: m^2 l^2 g / Delta = 0.60985
    assert num(-A[3, 0]) == pytest.approx(0.6098, abs=1e-4)


def test_E001_18():
    # from the linearised pendulum equation m l x'' + J theta'' = m g l theta: X = (g - (J/(ml)) s^2)/s^2 Theta
    theta_u, x_u = transfer_functions()
    assert zero(x_u / theta_u - (g - J / (m * l) * s**2) / s**2)
    correct = (num(J / (m * l)), num(g))
    assert correct == pytest.approx((0.2501, 9.8), abs=5e-5)
    # the printed -0.0973 s^2 + 3.4325 eliminates u from the printed x'' = 0.2683u - 0.6098θ, θ'' = -2.7561u + 41.5244θ
    printed = (0.2683 / 2.7561, -0.6098 + 0.2683 * 41.5244 / 2.7561)
    assert printed == pytest.approx((0.0973, 3.4325), abs=5e-5)
    assert abs(printed[0] - correct[0]) > 0.1 and abs(printed[1] - correct[1]) > 6


def test_E001_19(seed001):
    # the printed P_cart, T1, T2 are the listing's with I = 0.014 to every printed digit; with the problem's
    # I = 0.0014 not one leading coefficient agrees
    for I_value, agrees in ((0.014, True), (0.0014, False)):
        code = seed_pid_code(I_value)
        for name in ("P_cart", "T1", "T2"):
            tf, ref = code[name], seed001[name]
            assert (sig_close(ref["num"], tf.num) and sig_close(ref["den"], tf.den)) is agrees, (I_value, name)
            if not agrees:
                assert abs(tf.den[0] / ref["den"][0] - 1) > 0.3


def test_E001_21(seed001):
    code, printed = seed_pid_code(0.014), seed001["P_pend_printed"]
    # the printed denominator is P_cart's, to every digit, not the listing's cubic P_pend denominator
    assert sig_close(printed["den"], code["P_cart"].den)
    assert code["P_pend"].den.size == 4 and not sig_close(printed["den"], code["P_pend"].den)
    assert sig_close(printed["num"], code["P_pend"].num)  # the numerator is P_pend's
    # the printed T1 = feedback(P_pend, C) is that of the cubic; with the printed P_pend it would not be
    assert sig_close(seed001["T1"]["den"], code["T1"].den)
    wrong = feedback(Mtf(printed["num"], printed["den"]), SEED_PID)
    assert wrong.den.size == 6 and len(seed001["T1"]["den"]) == 5


def _closed_loop_poles(plant_num, plant_den):
    """Poles of feedback(P, C) with the seed's PID (Kp 100, Ki 1, Kd 30)."""
    return np.roots(np.polyadd(np.polymul(plant_den, SEED_PID.den), np.polymul(plant_num, SEED_PID.num)))


def test_E001_32():
    # in the PID section the same Phi is theta in Phi(s) = -2.7561/(s^2 - 41.5244) U(s) and phi = -theta
    # in the Laplace line and in P_pend = m l s / (...): the two printed Phi/U have opposite signs
    q = (M + m) * J - (m * l) ** 2
    pend_formula = (m * l * s / (q * s**3 + b * J * s**2 - (M + m) * m * g * l * s - b * m * g * l)).subs(b, 0)
    printed_numeric = -2.7561 / (s**2 - 41.5244)
    theta_u, _ = transfer_functions()
    for at in (0.5, 1.0, 10.0):
        a, c = num(pend_formula.subs(s, at)), float(printed_numeric.subs(s, at))
        assert a * c < 0 and abs(a + c) < 0.01 * abs(a)  # the same size, the opposite sign
        assert num(theta_u.subs(b, 0).subs(s, at)) * c > 0  # the numeric Phi is the problem's theta
    # the printed Laplace line's left side is the pendulum equation in phi: J Phi s^2 - m g l Phi = m l X s^2
    X, TH = sp.symbols("X Theta")
    lap = {xdd: s**2 * X, thdd: s**2 * TH, th: TH}
    pendulum = linear_part(ETH, [xdd, thdd, th]).subs(lap)  # in theta: J Θ s^2 - m g l Θ + m l X s^2
    assert zero(pendulum - (J * TH * s**2 - m * g * l * TH + m * l * X * s**2))
    assert zero(pendulum.subs(TH, -sp.Symbol("Phi")) + (J * s**2 - m * g * l) * sp.Symbol("Phi") - m * l * X * s**2)
    # a reader closing the seed's PID loop on the printed Phi(s) of the numeric part gets an unstable loop;
    # on P_pend (the code's angle) a stable one
    assert np.max(_closed_loop_poles([-2.7561], [1.0, 0.0, -41.5244]).real) > 0
    assert np.max(_closed_loop_poles([2.7561], [1.0, 0.0, -41.5244]).real) < 0


# ---------------------------------------------------------------------------------------------------
# Section 2: errors of wording with something to compute


def test_E000_2():
    # eq. 6's pendulum line: (J s^2 - m g l) Phi = m l X s^2; eq. 7 is Phi over the cart's acceleration
    # A = X s^2, not over a velocity V = X s (a cart has no angular velocity; its velocity is the nearest reading)
    X, P = sp.symbols("X Phi")
    pendulum = linear_part(-ETH.subs(TO_PHI), [xdd, phidd, phi]).subs({xdd: s**2 * X, phidd: s**2 * P, phi: P})
    phi_over_x = sp.solve(pendulum, P)[0] / X
    eq7 = m * l / (J * s**2 - m * g * l)
    assert zero(phi_over_x / s**2 - eq7)  # Phi / A
    assert nonzero(phi_over_x / s - eq7)  # Phi / V


# ---------------------------------------------------------------------------------------------------
# Section 3: remarks, each test checks the reason the point is not an error


def test_E001_8():
    # p and q are one quantity written two ways: redundant, not wrong
    p, q = I * (M + m) + M * m * l**2, (M + m) * (I + m * l**2) - (m * l) ** 2
    assert sp.expand(q - p) == 0
    assert num(p) == pytest.approx(0.0081786176, rel=1e-12)  # both, for Problem 4


def test_E001_11(seed001):
    # "we defined b" is true (the problem statement's b = 0.1); the printed A, B are the frictionless model's,
    # as the sentence says: with b = 0.1 the x' column of A would not be zero
    A, B = linear_AB()
    printed = np.array(seed001["problem4_A"]["value"])
    at = {"b=0": np.array(A.subs(P4 | {b: 0}), dtype=float), "b=0.1": np.array(A.subs(P4), dtype=float)}
    assert np.max(np.abs(at["b=0"] - printed)) < half_unit(2)
    assert np.max(np.abs(at["b=0.1"] - printed)) > 0.2
    np.testing.assert_allclose(np.array(B.subs(P4), dtype=float).ravel(), seed001["problem4_B"]["value"], atol=1e-4)


def test_E001_23():
    # the PID code is consistently in phi = -theta: its P_pend is -Theta/U of the model with the code's
    # parameters, and the seed's positive gains stabilise it
    code = seed_pid_code(0.014)
    theta_u, _ = transfer_functions()
    n, d = coeffs(-theta_u.subs(P4 | {I: sp.Rational("0.014")}))
    lead = code["P_pend"].den[0]
    np.testing.assert_allclose(code["P_pend"].num / lead, n, rtol=1e-12)
    np.testing.assert_allclose(code["P_pend"].den / lead, d, rtol=1e-12)
    T1 = code["T1"]
    assert T1.num[-1] == 0 and T1.den[-1] == 0  # a common s, which MATLAB keeps
    assert np.max(np.roots(T1.den[:-1]).real) < 0  # stable on phi
    assert np.max(_closed_loop_poles(-code["P_pend"].num, code["P_pend"].den).real) > 0  # on theta: not


def test_E001_24(seed001):
    # the printed leading coefficients 2.098e-05 and 4.404e-10 are q^3 and q^6 of the code's q (I = 0.014):
    # MATLAB keeps the factors its tf arithmetic introduces; divided out, the transfer function is the model's
    code = seed_pid_code(0.014)
    q = code["q"]
    assert sig_close([seed001["P_cart"]["den"][0]], [q**3]) and sig_close([seed001["T2"]["den"][0]], [q**6])
    assert q**3 == pytest.approx(2.0985e-05, abs=0.5e-9)
    _, x_u = transfer_functions()
    n, d = coeffs(x_u.subs(P4 | {I: sp.Rational("0.014")}))
    ref = seed001["P_cart"]
    assert sig_close(ref["num"], np.array(n) * q**3) and sig_close(ref["den"], np.array(d) * q**3)
