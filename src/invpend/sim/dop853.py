"""The held-force plant advanced by one control period with the DOP853 pair
(Hairer, Norsett and Wanner's explicit Runge-Kutta method of order 8 with its
5th- and 3rd-order error estimators, as scipy's ``solve_ivp(method="DOP853")``),
for the environments' ``integrator="exact"``.

Why not the engine's Dormand-Prince 5(4) pair: at the engine's tolerances
(rtol 1e-10, atol 1e-12) it needs about 5.3 steps per 20 ms period (34
right-hand sides with the first step's estimate), where DOP853 takes the whole
period in one step (12 right-hand sides: its error estimators do not use f at
the new point) for every state-force pair of the benchmark's Balance and
SwingUp episodes (benchmarks/README.md, issue 13), and is closer to the exact
solution (8.7e-14 against a tight reference, DOP853 itself at rtol 1e-14).

The state is augmented with s = sin(theta) and c = cos(theta) (s' = c theta',
c' = -s theta'), so that no stage takes a sine: the right-hand side is then a
few products and two divisions, and one step of a plant is a straight line of
arithmetic that LLVM vectorises across rows (:func:`advance_rows`: every row's
first step in one loop; a row whose step is rejected goes on alone through
:func:`advance`, the same code the single environment runs, so the two agree
bit for bit).  The error norm is scipy's DOP853 norm over the six states.

The accelerations are :func:`invpend.models.nonlinear.accelerations_trig_core`
(the one copy, compiled by the engine).  States are in the ``problem4``
convention: [theta, theta_dot, x, x_dot] [rad, rad/s, m, m/s].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._compat.numba_internals import NO_REFCOUNT

# The tableau (Hairer's coefficients, as scipy writes them) is :mod:`invpend.sim.dop853_tableau`;
# the stage arithmetic is generated from it (:mod:`invpend.sim._rk_stages`, by :mod:`invpend.sim.rkgen`).
from ._rk_stages import dop853_stages
from .closed_loop import _accel_trig
from .dop853_tableau import E3, E5, EXPONENT, N_STAGES, A, B  # noqa: F401 - the method's coefficients, here too
from .dopri5 import _step_too_small, grow_factor, shrink_factor
from .trig import SINCOS_RANGE, sincos


@njit(cache=True, inline="always", error_model="numpy")
def _rhs(p, F, thd, xd, sn, cs):
    """d/dt [theta, theta_dot, x, x_dot, sin theta, cos theta] with the force F [N] held;
    p = (M, m, b, l, I, g, c) (theta and x do not enter it)."""
    thdd, xdd = _accel_trig(p[0], p[1], p[2], p[3], p[4], p[5], p[6], sn, cs, thd, xd, F, True)
    return thd, thdd, xd, xdd, cs * thd, -sn * thd


@njit(cache=True, inline="always", error_model="numpy")
def _held_rhs(args, y):
    """:func:`_rhs` on the state tuple ``y``, ``args`` = (p, F)."""
    p, F = args
    return _rhs(p, F, y[1], y[3], y[4], y[5])


@njit(cache=True, inline="always", error_model="numpy")
def _scale(y0, y1, rtol, atol):
    return atol + rtol * max(abs(y0), abs(y1))


@njit(cache=True, inline="always", error_model="numpy")
def held_step(p, y, F, h, rtol, atol):
    """One DOP853 step of size ``h`` [s] of the plant under the held force ``F`` [N].

    Straight-line arithmetic on floats (no arrays, no branches), so that a loop
    of it over rows vectorises.

    Parameters
    ----------
    p : tuple of float
        (M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]).
    y : tuple of float
        (theta [rad], theta_dot [rad/s], x [m], x_dot [m/s], sin theta, cos theta).
    F : float
        The force on the cart [N].
    h : float
        Step size [s].
    rtol, atol : float
        Tolerances of the error norm.

    Returns
    -------
    y1 : tuple of float
        The 8th-order solution after ``h``, as ``y``.
    en : float
        scipy's DOP853 error norm (accept the step when <= 1; 1e10 where not finite).
    """
    th, thd, x, xd, sn, cs = y
    y1, e5, e3 = dop853_stages(_held_rhs, (p, F), y, h)
    s = (
        _scale(th, y1[0], rtol, atol),
        _scale(thd, y1[1], rtol, atol),
        _scale(x, y1[2], rtol, atol),
        _scale(xd, y1[3], rtol, atol),
        _scale(sn, y1[4], rtol, atol),
        _scale(cs, y1[5], rtol, atol),
    )
    n5 = (e5[0] / s[0]) ** 2 + (e5[1] / s[1]) ** 2 + (e5[2] / s[2]) ** 2 + (e5[3] / s[3]) ** 2
    n5 += (e5[4] / s[4]) ** 2 + (e5[5] / s[5]) ** 2
    n3 = (e3[0] / s[0]) ** 2 + (e3[1] / s[1]) ** 2 + (e3[2] / s[2]) ** 2 + (e3[3] / s[3]) ** 2
    n3 += (e3[4] / s[4]) ** 2 + (e3[5] / s[5]) ** 2
    den = n5 + 0.01 * n3
    en = 0.0 if den == 0.0 else abs(h) * n5 / np.sqrt(den * 6.0)
    return y1, (en if np.isfinite(en) else 1e10)


@njit(cache=True, inline="always", error_model="numpy")
def _sin_cos(th):
    """(sin theta, cos theta): the engine's vectorisable :func:`~invpend.sim.engine.sincos`,
    numpy's beyond its range (the choice :func:`advance_rows` makes row by row)."""
    if abs(th) <= SINCOS_RANGE:
        return sincos(th)
    return np.sin(th), np.cos(th)


@njit(cache=True, error_model="numpy")
def advance(p, th, thd, x, xd, F, dt, rtol, atol):
    """The plant's state after ``dt`` [s] under the held force ``F`` [N]: DOP853
    steps with scipy's step-size control, the first of size ``dt``.

    The result depends only on the arguments, never on earlier calls.

    Parameters
    ----------
    p : tuple of float
        (M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]).
    th, thd, x, xd : float
        The state: theta [rad], theta_dot [rad/s], x [m], x_dot [m/s] (problem4 convention).
    F : float
        The force on the cart [N].
    dt : float
        How long it is held [s].
    rtol, atol : float
        Integration tolerances.

    Returns
    -------
    th, thd, x, xd : float
        The state after ``dt`` [rad, rad/s, m, m/s] (NaN when the step size underflowed).
    steps : int
        Accepted steps; negative when the step size underflowed.
    """
    sn, cs = _sin_cos(th)
    y = (th, thd, x, xd, sn, cs)
    t = 0.0
    h = dt
    rejected = False
    steps = 0
    while True:
        rest = dt - t
        h_step = min(h, rest)
        # the step proposed, not the one cut to the period's end (as scipy): a sliver of a few ulp left
        # after an accepted step is stepped, not a step size underflow; the smallest step is the one at
        # the period's end dt throughout (the engine's is at the step's start t)
        if _step_too_small(h, dt):
            return np.nan, np.nan, np.nan, np.nan, -steps - 1
        y1, en = held_step(p, y, F, h_step, rtol, atol)
        if en > 1.0:
            h = h_step * shrink_factor(en**EXPONENT)
            rejected = True
            continue
        steps += 1
        y = y1
        if h_step >= rest:
            return y[0], y[1], y[2], y[3], steps
        t += h_step
        h = h_step * grow_factor(np.inf if en == 0.0 else en**EXPONENT, rejected)
        rejected = False


@njit(cache=True, error_model="numpy", **NO_REFCOUNT)
def advance_rows(PT, S, F, skip, dt, rtol, atol, W, r0, r1):
    """:func:`advance` for the rows r0..r1-1 of structure-of-arrays states, in place.

    Every row's first step (of size ``dt``) in one loop that LLVM vectorises;
    a row whose first step is rejected then runs :func:`advance` alone, so each
    row equals :func:`advance` bit for bit.

    Parameters
    ----------
    PT : ndarray, shape (7, n)
        Parameter columns [M, m, b, l, I, g, c] [kg, kg, N s/m, m, kg m^2, m/s^2, N m s/rad].
    S : ndarray, shape (4, n)
        States [theta, theta_dot, x, x_dot] [rad, rad/s, m, m/s] (problem4 convention); the
        rows r0..r1-1 not skipped are overwritten with the states after ``dt``.
    F : ndarray, shape (n,)
        Held forces [N].
    skip : ndarray of bool, shape (>= r1,)
        Rows to leave as they are.
    dt : float
        How long the forces are held [s].
    rtol, atol : float
        Integration tolerances.
    W : ndarray, shape (3, n)
        Work (sin and cos of theta, the first steps' error norms).
    r0, r1 : int
        The rows.

    Returns
    -------
    int
        How many rows took more than the one step.
    """
    n = r1 - r0
    # 1-d slices indexed from 0: loops over them vectorise (a loop from r0 stayed scalar)
    th, thd, x, xd = S[0, r0:r1], S[1, r0:r1], S[2, r0:r1], S[3, r0:r1]
    M, m, b, lp, I, g, c = (
        PT[0, r0:r1],
        PT[1, r0:r1],
        PT[2, r0:r1],
        PT[3, r0:r1],
        PT[4, r0:r1],
        PT[5, r0:r1],
        PT[6, r0:r1],
    )
    f, sk = F[r0:r1], skip[r0:r1]
    sn, cs, en = W[0, r0:r1], W[1, r0:r1], W[2, r0:r1]
    for r in range(n):
        sn[r], cs[r] = sincos(th[r])
    big = False
    for r in range(n):  # (a loop of its own: the test inside the one above kept it scalar)
        if not abs(th[r]) <= SINCOS_RANGE:
            big = True
    if big:
        for r in range(n):
            sn[r], cs[r] = _sin_cos(th[r])
    for r in range(n):
        p = (M[r], m[r], b[r], lp[r], I[r], g[r], c[r])
        y1, e = held_step(p, (th[r], thd[r], x[r], xd[r], sn[r], cs[r]), f[r], dt, rtol, atol)
        ok = (e <= 1.0) & (not sk[r])
        th[r] = y1[0] if ok else th[r]
        thd[r] = y1[1] if ok else thd[r]
        x[r] = y1[2] if ok else x[r]
        xd[r] = y1[3] if ok else xd[r]
        en[r] = e
    more = 0
    for r in range(n):
        if en[r] > 1.0 and not sk[r]:
            p = (M[r], m[r], b[r], lp[r], I[r], g[r], c[r])
            th[r], thd[r], x[r], xd[r], _ = advance(p, th[r], thd[r], x[r], xd[r], f[r], dt, rtol, atol)
            more += 1
    return more
