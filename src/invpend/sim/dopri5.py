"""The Dormand-Prince 5(4) pair: one step of any right-hand side, the step-size control and the
dense output, written once (the single runs, the plant stepper and, with the lanes' stages,
:mod:`invpend.sim.lanes` use them).

The coefficients are :mod:`invpend.sim.dopri5_tableau`'s (scipy's ``RK45``'s, written out; a test
checks them equal): one run's step loops over them, the lanes' unrolled stages are generated from
them (:mod:`invpend.sim.rkgen`), and the step-size control follows scipy's ``solve_ivp``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .dopri5_tableau import N_STAGES, RK_A, RK_B, RK_E, RK_P

#: numba inlines most pieces into their callers
_INLINE = "always"

#: the integration stops (event "step size underflow") rather than take more steps than this
MAX_STEPS = 50_000_000
#: the shortest step relative to max(1, abs(t)), 16 units in the last place of t: a shorter step proposed
#: is the event "step size underflow" (a step cut shorter, to end on a segment's end, is taken)
H_MIN_REL = 16 * 2.220446049250313e-16

SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
_EXPONENT = -1.0 / 5.0  # step-size exponent: -1 / (error estimator order 4 + 1)


@njit(cache=True, inline=_INLINE)
def copy(dst, src):
    """dst[...] = src for 1-d arrays of one length, element by element (a slice assignment
    needs numba's reference counting, which the kernels run without).

    Parameters
    ----------
    dst : ndarray
        Written.
    src : ndarray
        Read, the same length.
    """
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit(cache=True, inline=_INLINE)
def _rms(v, y_a, y_b, rtol, atol):
    acc = 0.0
    for i in range(v.shape[0]):
        sc = atol + rtol * max(abs(y_a[i]), abs(y_b[i]))
        acc += (v[i] / sc) ** 2
    return np.sqrt(acc / v.shape[0])


@njit(cache=True, inline=_INLINE)
def dp_step(f, args, y, K, h, y_new, y_tmp, err, rtol, atol):
    """One Dormand-Prince 5(4) step of size ``h`` of y' = f(y) from ``y``.

    ``K[0]`` must hold f(y); fills the stages ``K[1:]`` (``K[N_STAGES]`` is
    f(y_new), the next step's first stage), the 5th-order solution ``y_new``
    and returns the scaled RMS norm of the error estimate (1e10 if not finite).
    ``f(y, out, args)`` writes dy/dt into ``out``.

    Parameters
    ----------
    f : callable
        The right-hand side, compiled.
    args : tuple
        Its last argument.
    y : ndarray
        The state at the step's start.
    K : ndarray, shape (N_STAGES + 1, n)
        Stage derivatives; ``K[0]`` given, the rest written.
    h : float
        Step size [s].
    y_new : ndarray
        Receives the 5th-order solution.
    y_tmp, err : ndarray
        Work arrays.
    rtol, atol : float
        Integration tolerances.

    Returns
    -------
    float
        The error norm (accept the step when <= 1).
    """
    # the generic loops over the tableau: as fast as the stages written out (which numba's inlining made
    # 15-20 % slower a step); the lanes' unrolled stages are generated from the same tableau (rkgen)
    n = y.shape[0]
    for s in range(1, N_STAGES):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += RK_A[s, j] * K[j, i]
            y_tmp[i] = y[i] + h * acc
        f(y_tmp, K[s], args)
    for i in range(n):
        acc = 0.0
        for j in range(N_STAGES):
            acc += RK_B[j] * K[j, i]
        y_new[i] = y[i] + h * acc
    f(y_new, K[N_STAGES], args)
    for i in range(n):
        acc = 0.0
        for j in range(N_STAGES + 1):
            acc += RK_E[j] * K[j, i]
        err[i] = h * acc
    en = _rms(err, y, y_new, rtol, atol)
    if not np.isfinite(en):
        en = 1e10
    return en


@njit(cache=True, inline=_INLINE)
def initial_step(f, args, y, K0, rtol, atol, h0_max, h_max, y_tmp, f_tmp):
    """The first step size (Hairer, Norsett and Wanner II.4), as scipy's
    ``solve_ivp``; ``K0`` = f(y).  The trial step is at most ``h0_max``, the
    result at most ``h_max``.

    Parameters
    ----------
    f : callable
        The right-hand side, compiled.
    args : tuple
        Its last argument.
    y : ndarray
        The initial state.
    K0 : ndarray
        f(y).
    rtol, atol : float
        Integration tolerances.
    h0_max : float
        Largest trial step [s].
    h_max : float
        Largest step [s].
    y_tmp, f_tmp : ndarray
        Work arrays.

    Returns
    -------
    float
        The first step size [s].
    """
    n = y.shape[0]
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (K0[i] / sc) ** 2
    d0 = np.sqrt(d0 / n)
    d1 = np.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, h0_max)
    for i in range(n):
        y_tmp[i] = y[i] + h0 * K0[i]
    f(y_tmp, f_tmp, args)
    d2 = 0.0
    for i in range(n):
        sc = atol + abs(y[i]) * rtol
        d2 += ((f_tmp[i] - K0[i]) / sc) ** 2
    d2 = np.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** -_EXPONENT
    return min(100 * h0, h1, h_max)


@njit(cache=True, inline=_INLINE)
def shrink_factor(p):
    """The factor for the step after a rejected one, from the power ``p`` = en^(-1/5) of its error
    norm en > 1 (:func:`shrink` and the lanes compute it with libm's ``pow``).

    Parameters
    ----------
    p : float
        en ** (-1/5) of the rejected step's error norm en (dimensionless).

    Returns
    -------
    float
        The factor, in [MIN_FACTOR, 1).
    """
    return max(MIN_FACTOR, SAFETY * p)


@njit(cache=True, inline=_INLINE)
def grow_factor(p, rejected):
    """The factor for the step after an accepted one, from the power ``p`` = en^(-1/5) of its error
    norm en <= 1 (inf for en = 0); not above 1 right after a rejection.

    Parameters
    ----------
    p : float
        en ** (-1/5) of the accepted step's error norm en (dimensionless), inf if en = 0.
    rejected : bool
        Whether the step before it was rejected.

    Returns
    -------
    float
        The factor, at most MAX_FACTOR.
    """
    factor = min(MAX_FACTOR, SAFETY * p)
    return min(1.0, factor) if rejected else factor


@njit(cache=True, inline=_INLINE)
def shrink(en):
    """The factor for the step after a rejected one (error norm ``en`` > 1).

    Parameters
    ----------
    en : float
        The rejected step's error norm.

    Returns
    -------
    float
        The factor, in [MIN_FACTOR, 1).
    """
    return shrink_factor(en**_EXPONENT)


@njit(cache=True, inline=_INLINE)
def grow(en, rejected):
    """The factor for the step after an accepted one (not above 1 right after a rejection).

    Parameters
    ----------
    en : float
        The accepted step's error norm.
    rejected : bool
        Whether the step before it was rejected.

    Returns
    -------
    float
        The factor, at most MAX_FACTOR.
    """
    return grow_factor(np.inf if en == 0.0 else en**_EXPONENT, rejected)


@njit(cache=True, inline=_INLINE)
def _step_too_small(h, t):
    """Whether the step ``h`` proposed is not above the smallest step at time ``t``, H_MIN_REL max(1, |t|)
    (a NaN is too small): the event "step size underflow".  The callers pass the step proposed, not
    the one cut to a segment's or period's end (a sliver a few ulp short of the end is stepped)."""
    return not (h > H_MIN_REL * max(1.0, abs(t)))


@njit(cache=True, inline=_INLINE)
def dense(y_old, K, h, theta, out):
    """The dense output at the fraction ``theta`` of the step from ``y_old``.

    Parameters
    ----------
    y_old : ndarray
        The state at the step's start.
    K : ndarray
        The step's stage derivatives.
    h : float
        Step size [s].
    theta : float
        Fraction of the step [-], in [0, 1] (not an angle).
    out : ndarray
        Receives the state.
    """
    n = y_old.shape[0]
    t1 = theta
    t2 = t1 * theta
    t3 = t2 * theta
    t4 = t3 * theta
    for i in range(n):
        acc = 0.0
        for s in range(K.shape[0]):
            acc += K[s, i] * (RK_P[s, 0] * t1 + RK_P[s, 1] * t2 + RK_P[s, 2] * t3 + RK_P[s, 3] * t4)
        out[i] = y_old[i] + h * acc


@njit(cache=True, inline=_INLINE)
def locate(pred, pargs, y_old, K, h, y_tmp):
    """The fraction of the step at which ``pred(y, pargs)`` first holds, by
    bisection on the dense output (``pred`` holds at the step's end).

    Parameters
    ----------
    pred : callable
        ``pred(y, pargs) -> bool``, compiled.
    pargs : tuple
        Its second argument.
    y_old : ndarray
        The state at the step's start.
    K : ndarray
        The step's stage derivatives.
    h : float
        Step size [s].
    y_tmp : ndarray
        Work array.

    Returns
    -------
    float
        The fraction, in (0, 1].
    """
    lo = 0.0
    hi = 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        dense(y_old, K, h, mid, y_tmp)
        if pred(y_tmp, pargs):
            hi = mid
        else:
            lo = mid
    return hi
