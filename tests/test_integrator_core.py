"""The integrator core: each tableau written once, the unrolled stage code generated from it,
and the lanes' Dormand-Prince step the single run's arithmetic."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from invpend.sim import _rk_stages, dop853_tableau, dopri5, dopri5_tableau, lanes, rkgen


def test_generated_stage_code_is_current():
    """src/invpend/sim/_rk_stages.py is what ``python -m invpend.sim.rkgen`` writes from the tableaux."""
    assert rkgen.TARGET.read_text() == rkgen.module_source()


def _tableau_step(f, y, h):
    """One DOP853 step by the tableau's matrix form (numpy, independent of the generated code)."""
    t = dop853_tableau
    K = np.zeros((t.N_STAGES, y.size))
    for s in range(t.N_STAGES):
        K[s] = f(y + h * (t.A[s, :s] @ K[:s]))
    return y + h * (t.B[: t.N_STAGES] @ K), t.E5[: t.N_STAGES] @ K, t.E3[: t.N_STAGES] @ K


@pytest.mark.parametrize("h", [1e-3, 0.02, 0.3])
def test_generated_dop853_stages_are_the_tableau(h):
    """The generated stages (run as Python) equal the tableau's matrix form on a nonlinear system."""
    M = np.random.default_rng(3).standard_normal((6, 6)) / 3

    def f(y):
        return M @ np.sin(y) + 0.1 * y**2

    y = np.linspace(-1, 1, 6)
    got = _rk_stages.dop853_stages.py_func(lambda args, yy: tuple(f(np.array(yy))), None, tuple(y), h)
    want = _tableau_step(f, y, h)
    for g, w in zip(got, want):
        np.testing.assert_allclose(np.array(g), w, rtol=1e-13, atol=1e-15)


def test_generated_sums_skip_exactly_the_zero_coefficients():
    """Each stage's sum has one term per non-zero a_sj (the hand-written stages' terms)."""
    src = rkgen.module_source()
    A = dop853_tableau.A
    for s in range(1, dop853_tableau.N_STAGES):
        line = next(ln for ln in src.splitlines() if ln.strip().startswith(f"k{s} = "))
        first = line.split("y[0] + h * (", 1)[1].split(")", 1)[0]
        assert first.count("*") == np.count_nonzero(A[s, :s]), s


@njit
def _decay(y, out, a):
    for i in range(y.shape[0]):
        out[i] = -a * y[i] + np.sin(y[(i + 1) % y.shape[0]])


@njit
def _decay_lanes(Y, OUT, a):
    for i in range(Y.shape[0]):
        for l in range(Y.shape[1]):
            OUT[i, l] = -a * Y[i, l] + np.sin(Y[(i + 1) % Y.shape[0], l])


@njit
def _one(y, K, h, rtol, atol):
    n = y.shape[0]
    _decay(y, K[0], 0.7)
    y_new, y_tmp, err = np.empty(n), np.empty(n), np.empty(n)
    en = dopri5.dp_step(_decay, 0.7, y, K, h, y_new, y_tmp, err, rtol, atol)
    return y_new, en


@njit
def _lanes(Y, K, H, rtol, atol):
    n, L = Y.shape
    _decay_lanes(Y, K[0], 0.7)
    Y_new, Y_tmp, EN = np.empty((n, L)), np.empty((n, L)), np.empty(L)
    lanes.lanes_dp_step(_decay_lanes, 0.7, Y, K, H, Y_new, Y_tmp, EN, 1e-8, 1e-10, L)
    return Y_new, EN


@pytest.mark.parametrize("n", [4, 6, 7])
def test_lanes_step_is_the_single_step_bit_for_bit(n):
    """lanes_dp_step on L lanes, each with its own step size, gives each lane dp_step's numbers exactly
    (the plant's four rows alone, and with controller states)."""
    rng = np.random.default_rng(4)
    L = 9
    Y = rng.uniform(-2, 2, (n, L))
    H = rng.uniform(1e-3, 0.5, L)
    Y_new, EN = _lanes(Y, np.zeros((dopri5_tableau.N_STAGES + 1, n, L)), H, 1e-8, 1e-10)
    for l in range(L):
        y_new, en = _one(Y[:, l].copy(), np.zeros((dopri5_tableau.N_STAGES + 1, n)), H[l], 1e-8, 1e-10)
        np.testing.assert_array_equal(Y_new[:, l], y_new)
        assert EN[l] == en


_T = dopri5_tableau


@njit
def _loop_step(y, h, a):
    """One Dormand-Prince 5(4) step written plainly from the tableau's arrays (the loops over the stages
    and their coefficients the generated code unrolls): the stages, the solution, the error estimate."""
    n = y.shape[0]
    K = np.zeros((_T.N_STAGES + 1, n))
    _decay(y, K[0], a)
    y_tmp = np.empty(n)
    for s in range(1, _T.N_STAGES + 1):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += (_T.RK_A[s, j] if s < _T.N_STAGES else _T.RK_B[j]) * K[j, i]
            y_tmp[i] = y[i] + h * acc
        if s == _T.N_STAGES:
            y_new = y_tmp.copy()
        _decay(y_tmp, K[s], a)
    err = np.empty(n)
    for i in range(n):
        acc = 0.0
        for j in range(_T.N_STAGES + 1):
            acc += _T.RK_E[j] * K[j, i]
        err[i] = h * acc
    return K, y_new, err


@njit
def _generated_lanes(Y, H, a):
    n, L = Y.shape
    K = np.zeros((_T.N_STAGES + 1, n, L))
    _decay_lanes(Y, K[0], a)
    Y_new, Y_tmp = np.empty((n, L)), np.empty((n, L))
    _rk_stages.dp5_lanes_stages(_decay_lanes, a, Y, K, H, Y_new, Y_tmp, L)
    return K, Y_new, Y_tmp


@pytest.mark.parametrize("n", [4, 5, 8])
def test_generated_dp5_stages_are_the_plain_loops_bit_for_bit(n):
    """The generated Dormand-Prince 5(4) stages of lanes give the plainly written loops' stages, solution
    and error estimate exactly, lane by lane (the summation the engine's results were recorded with)."""
    rng = np.random.default_rng(n)
    L = 5
    Y = rng.uniform(-2, 2, (n, L))
    H = rng.uniform(1e-3, 0.5, L)
    K_lanes, Y_new, ERR = _generated_lanes(Y, H, 0.7)
    for l in range(L):
        want = _loop_step(Y[:, l].copy(), H[l], 0.7)
        for g, w in zip((K_lanes[:, :, l], Y_new[:, l], ERR[:, l]), want):
            np.testing.assert_array_equal(g, w)
            assert np.array_equal(np.signbit(g), np.signbit(w))


def test_generated_dp5_sums_are_every_weight_from_zero():
    """Each DP5 lane sum is 0.0 plus one term per weight of its tableau row, zeros included, in order."""
    src = rkgen.dp5_lanes_source()
    lines = [ln.strip() for ln in src.splitlines() if ln.strip().startswith("o0[l] = ")]
    rows = [_T.RK_A[s, :s] for s in range(1, _T.N_STAGES)] + [_T.RK_B, _T.RK_E]
    assert len(lines) == len(rows)
    for line, w in zip(lines, rows):
        terms = line.split("H[l] * (", 1)[1].rsplit(")", 1)[0].split(" + ")
        assert terms[0] == "0.0"
        assert [float(t.split(" * ")[0]) for t in terms[1:]] == list(w)
