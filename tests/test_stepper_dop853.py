"""The environments' exact integrator (invpend.sim.dop853) against scipy's DOP853,
the plant stepper, and itself row by row."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.integrate._ivp import dop853_coefficients as ref

from invpend.models.nonlinear import accelerations_core, accelerations_trig_core
from invpend.params import PRESETS
from invpend.sim import dop853
from invpend.sim.engine import H_MIN_REL, SAFETY
from invpend.sim.settings import ATOL, RTOL
from invpend.sim.stepper import step

P4 = PRESETS["problem4"]
ROW = np.array([P4.M, P4.m, P4.b, P4.l, P4.I, P4.g, P4.c])


def test_tableau_is_scipys():
    """The literals give scipy's floats, bit for bit."""
    n = dop853.N_STAGES
    assert n == ref.N_STAGES
    np.testing.assert_array_equal(dop853.A[:n], ref.A[:n, :n])
    np.testing.assert_array_equal(dop853.B, ref.B)
    np.testing.assert_array_equal(dop853.E3, ref.E3)
    np.testing.assert_array_equal(dop853.E5, ref.E5)
    assert dop853.EXPONENT == -1 / (ref.N_STAGES - 5 + 1) == -1 / 8  # error estimator order 7


def _scipy_dop853(p, z, u, dt):
    """scipy's DOP853 on the same augmented system [theta, theta', x, x', sin, cos], first step dt."""

    def f(t, y):
        thdd, xdd = accelerations_trig_core(*p, y[4], y[5], y[1], y[3], u, True)
        return [y[1], thdd, y[3], xdd, y[5] * y[1], -y[4] * y[1]]

    y0 = np.r_[z, np.sin(z[0]), np.cos(z[0])]
    sol = solve_ivp(f, (0, dt), y0, method="DOP853", rtol=RTOL, atol=ATOL, first_step=dt)
    return sol.y[:4, -1], len(sol.t) - 1


@pytest.mark.parametrize("dt", [0.02, 0.01, 0.3])
def test_advance_is_scipys_dop853(dt):
    """The same steps (count and result) as scipy's DOP853 with first_step = dt; at 0.3 s the first
    step is rejected and the step-size control takes over."""
    rng = np.random.default_rng(5)
    for _ in range(12):
        p = tuple(ROW * rng.uniform(0.7, 1.3, 7))
        z = np.array([rng.uniform(-3, 3), rng.uniform(-6, 6), rng.uniform(-1, 1), rng.uniform(-2, 2)])
        u = rng.uniform(-20, 20)
        *ours, steps = dop853.advance(p, *z, u, dt, RTOL, ATOL)
        theirs, n_steps = _scipy_dop853(p, z, u, dt)
        assert steps == n_steps and (steps == 1) == (dt < 0.1)
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)


def test_advance_is_the_exact_solution_and_the_stepper():
    """Against a tight independent reference (scipy DOP853 at rtol 1e-13 on the plain 4-state
    system) and against the plant stepper (the engine's Dormand-Prince pair at the same
    tolerances)."""
    rng = np.random.default_rng(8)
    for _ in range(20):
        z = np.array([rng.uniform(-3, 3), rng.uniform(-6, 6), rng.uniform(-1, 1), rng.uniform(-2, 2)])
        u = rng.uniform(-20, 20)
        *ours, _ = dop853.advance(tuple(ROW), *z, u, 0.02, RTOL, ATOL)

        def f(t, y, u=u):
            thdd, xdd = accelerations_core(*ROW, y[0], y[1], y[3], u, True)
            return [y[1], thdd, y[3], xdd]

        tight = solve_ivp(f, (0, 0.02), z, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
        np.testing.assert_allclose(ours, tight, rtol=0, atol=1e-11)
        np.testing.assert_allclose(ours, step(z, u, 0.02, P4), rtol=0, atol=1e-10)


def test_advance_rows_is_advance_row_by_row():
    """Every row bit for bit :func:`advance`: per-row parameters, rows whose first step is
    rejected (large speeds and dt), an angle beyond the polynomial sine's range, skipped rows
    left alone, a NaN row, a sub-range of rows."""
    rng = np.random.default_rng(12)
    n = 101
    PT = np.ascontiguousarray((ROW * rng.uniform(0.7, 1.3, (n, 7))).T)
    S = np.vstack([rng.uniform(-3, 3, n), rng.uniform(-30, 30, n), rng.uniform(-1, 1, n), rng.uniform(-2, 2, n)])
    S[0, 4] = 2e5  # numpy's sin and cos in that row only
    S[1, 7] = np.nan
    F = rng.uniform(-20, 20, n)
    skip = rng.uniform(size=n) < 0.2
    skip[[4, 7]] = False
    dt = 0.1
    W = np.zeros((3, n))
    S0 = S.copy()
    more = dop853.advance_rows(PT, S, F, skip, dt, RTOL, ATOL, W, 3, n - 2)
    multi = 0
    for r in range(n):
        if skip[r] or not 3 <= r < n - 2:
            np.testing.assert_array_equal(S[:, r], S0[:, r])
            continue
        *one, steps = dop853.advance(tuple(PT[:, r]), *S0[:, r], F[r], dt, RTOL, ATOL)
        np.testing.assert_array_equal(S[:, r], one)
        multi += steps != 1
    assert np.isnan(S[:, 7]).all() and np.isfinite(S[:, 4]).all()
    assert more == multi > 5  # the rows whose first step was rejected (the NaN row too) went on alone


def test_a_sliver_left_of_the_period_is_stepped_not_an_underflow(monkeypatch):
    """scipy's step control tests the step it proposes against the smallest step, not the step
    cut to the end of the interval: a period whose last accepted step ends a few ulp short of
    ``dt`` takes that sliver as one more step (its state finite), rather than reporting a step
    size underflow (NaN).  The step-size control run as Python (``advance.py_func``) on a stand-in
    ``held_step`` whose error norms steer it there: a rejected first step (h -> 0.2 dt), an
    error-free one (h kept), then one whose factor (about 3) lands its end near ``dt``."""
    dt = 0.02
    nominal = (3.0 / SAFETY) ** (1 / dop853.EXPONENT)
    slivers = 0
    for k in range(-600, 600):
        norms, sizes = [1e10, 0.0, nominal * (1 + k * 1e-13)], []

        def stand_in(p, y, F, h, rtol, atol, norms=norms, sizes=sizes):
            sizes.append(h)
            return y, (norms[len(sizes) - 1] if len(sizes) <= len(norms) else 0.0)

        monkeypatch.setattr(dop853, "held_step", stand_in)
        *z, steps = dop853.advance.py_func(tuple(ROW), 0.1, 0.0, 0.0, 0.0, 0.0, dt, RTOL, ATOL)
        assert np.isfinite(z).all() and steps > 0, (k, sizes)
        assert sum(sizes[1:]) == pytest.approx(dt, rel=1e-13)  # the accepted steps cover the period
        slivers += sizes[-1] <= H_MIN_REL * max(1.0, dt)  # shorter than the smallest step
    assert slivers > 10  # the case did occur
