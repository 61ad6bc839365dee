import numpy as np
import pytest
import sympy
from hypothesis import given, settings
from hypothesis import strategies as st

from invpend import DesignError
from invpend.analysis import is_hurwitz
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.params import PRESETS

from .strategies import params as valid_params


def test_printed_matrices_give_the_seeds_K(seed001):
    # seed 001: K = [-36.9690, -5.8463, -1.0000, -2.3376] for Q = I, R = 1, to 4 decimals
    d = lqr(linear.problem4_model())
    np.testing.assert_allclose(d.K.ravel(), seed001["lqr_K"]["value"], rtol=0, atol=0.5e-4)


def test_parametric_b0_model_is_within_1e3_of_the_seeds_K(seed001):
    d = lqr(linear.linearize(PRESETS["problem4"].replace(b=0.0)))
    np.testing.assert_allclose(d.K.ravel(), seed001["lqr_K"]["value"], rtol=0, atol=1e-3)


def test_closed_loop_eigenvalues_are_the_roots_of_the_seeds_closed_loop(seed001):
    # independent computation: sympy's characteristic polynomial of A - B K with the
    # printed A, B and the printed K, its roots found by mpmath
    A = sympy.Matrix(seed001["problem4_A"]["value"]).applyfunc(sympy.nsimplify)
    B = sympy.Matrix(seed001["problem4_B"]["value"]).applyfunc(sympy.nsimplify)
    K = sympy.Matrix([seed001["lqr_K"]["value"]]).applyfunc(sympy.nsimplify)
    s = sympy.Symbol("s")
    roots = sympy.Poly((A - B * K).charpoly(s).as_expr(), s).nroots(n=15)
    want = np.sort_complex(np.array([complex(r) for r in roots]))
    got = lqr(linear.problem4_model()).closed_loop_poles
    # K is printed to 4 decimals; the eigenvalues move by about that much
    np.testing.assert_allclose(got, want, atol=2e-3)


def test_riccati_residual_is_zero():
    d = lqr(linear.problem4_model())
    A, B = np.asarray(d.plant.A), np.asarray(d.plant.B)
    S = d.S
    res = A.T @ S + S @ A - S @ B @ np.linalg.solve(d.R, B.T) @ S + d.Q
    assert np.max(np.abs(res)) < 1e-9 * np.max(np.abs(S))
    np.testing.assert_allclose(d.K, np.linalg.solve(d.R, B.T @ S), rtol=1e-10)
    assert np.all(np.linalg.eigvalsh(S) > 0)


@pytest.mark.parametrize(
    "a,b,q,r", [(0.0, 1.0, 1.0, 1.0), (0.0, 2.0, 9.0, 4.0), (1.5, 0.5, 2.0, 0.3), (-2.0, 1.0, 1.0, 1.0)]
)
def test_scalar_lqr_closed_form(a, b, q, r):
    # x' = a x + b u: S = r (a + sqrt(a^2 + b^2 q / r)) / b^2, K = b S / r; a = 0, b = 1: S = sqrt(qr)
    sys = linear.from_matrices([[a]], [[b]], [[1.0]])
    d = lqr(sys, Q=[[q]], R=[[r]])
    S = r * (a + np.sqrt(a**2 + b**2 * q / r)) / b**2
    assert d.S[0, 0] == pytest.approx(S, rel=1e-12)
    assert d.K[0, 0] == pytest.approx(b * S / r, rel=1e-12)
    if a == 0 and b == 1:
        assert d.S[0, 0] == pytest.approx(np.sqrt(q * r), rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(
    p=valid_params(),
    q=st.lists(st.floats(0.01, 100), min_size=4, max_size=4),
    r=st.floats(0.01, 100),
    convention=st.sampled_from(["problem4", "seed000"]),
)
def test_lqr_closed_loops_are_hurwitz(p, q, r, convention):
    d = lqr(linear.linearize(p, convention=convention), Q=np.diag(q), R=[[r]])
    assert is_hurwitz(d.closed_loop_poles)


def test_closed_loop_matches_seed_construction():
    d = lqr(linear.problem4_model())
    cl = d.closed_loop()
    A, B = linear.PROBLEM4_A, linear.PROBLEM4_B
    np.testing.assert_allclose(cl.A, A - B @ d.K)
    np.testing.assert_array_equal(cl.C, linear.PROBLEM4_C)


@pytest.mark.parametrize(
    "Q,R,match",
    [
        (np.array([[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), [[1]], "Q must be symmetric"),
        (np.diag([1, -1, 1, 1]), [[1]], "Q must be positive semidefinite"),
        (np.eye(3), [[1]], "Q must be 4x4"),
        (np.eye(4), [[0]], "R must be positive definite"),
        (np.eye(4), [[-1]], "R must be positive definite"),
        (np.full((4, 4), np.nan), [[1]], "non-finite"),
    ],
)
def test_bad_weights(Q, R, match):
    with pytest.raises(DesignError, match=match):
        lqr(linear.problem4_model(), Q=Q, R=R)


def test_undetectable_weights_are_a_design_error():
    # Q = 0 leaves the unstable pendulum mode unweighted: the Riccati solution does not stabilise
    with pytest.raises(DesignError, match="no stabilising"):
        lqr(linear.problem4_model(), Q=np.zeros((4, 4)))


def test_unstabilisable_plant_is_a_design_error():
    sys = linear.from_matrices([[1.0, 0.0], [0.0, 2.0]], [[1.0], [0.0]], [[1.0, 1.0]])
    with pytest.raises(DesignError, match="no stabilising solution"):
        lqr(sys)
