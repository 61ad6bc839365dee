"""The plant stepper: advance the nonlinear cart-pole by ``dt`` under a force
held constant (zero-order hold), integrated exactly (to the engine's
tolerances) by the engine's Dormand-Prince 5(4) pair.

For code that owns its own loop (Gymnasium environments, the studio, MPC):

    z1 = step(z0, u, dt)                      # one plant, problem4 convention
    Z1 = step_many(Z0, U, dt, params=P)       # N plants at once, compiled, threads

States are in the ``problem4`` convention (:mod:`invpend.conventions`):
z = [theta, theta_dot, x, x_dot] with theta [rad] from upright, positive
towards +x; u is the force on the cart [N] (or the cart acceleration [m/s^2]
with ``input="acceleration"``).  The dynamics are
:func:`invpend.models.nonlinear.accelerations_core`, the one copy.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..errors import ModelError
from ..params import PROBLEM4, Params
from .engine import (
    _EXPONENT,
    H_MIN_REL,
    MAX_FACTOR,
    MIN_FACTOR,
    N_STAGES,
    SAFETY,
    SINCOS_RANGE,
    _accel_trig,
    dp_step,
    grow,
    held_input_rhs,
    initial_step,
    lanes_dp_step,
    shrink,
    sincos,
)
from .loop import ATOL, RTOL

_N_STAGES = N_STAGES  # work arrays K are (_N_STAGES + 1, 4) (sim/series.py sizes its own)


@njit(cache=True)
def advance(par, z, F, dt, force_input, rtol, atol, K, y_tmp, out):
    """Integrate z' = f(z, F) over [0, dt] into ``out``; returns the step count
    (negative when the step size underflowed and ``out`` is NaN).

    The engine's pieces (:func:`invpend.sim.engine.dp_step` and its step-size
    control) on the plant alone.  ``K`` (stages + 1, 4) and ``y_tmp`` (4,) are
    work arrays.  The first step size is chosen as scipy's ``solve_ivp`` does
    (Hairer, Norsett and Wanner II.4), so the result depends only on
    (z, F, dt), never on earlier calls.

    Parameters
    ----------
    par : ndarray, shape (7,)
        Parameter row [M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]].
    z : ndarray, shape (4,)
        State [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    F : float
        The held input: force [N], or cart acceleration [m/s^2] when ``force_input`` is False.
    dt : float
        How long it is held [s].
    force_input : bool
        Which of the two ``F`` is.
    rtol, atol : float
        Integration tolerances.
    K : ndarray, shape (stages + 1, 4)
        Work array (stage derivatives).
    y_tmp : ndarray, shape (4,)
        Work array.
    out : ndarray, shape (4,)
        Receives the state after ``dt``.

    Returns
    -------
    int
        Steps taken; negative when the step size underflowed.
    """
    n = 4
    args = (par, F, force_input)
    y = out
    for i in range(n):
        y[i] = z[i]
    held_input_rhs(y, K[0], args)
    h = initial_step(held_input_rhs, args, y, K[0], rtol, atol, dt, dt, y_tmp, K[N_STAGES])
    t = 0.0
    steps = 0
    rejected = False
    y_new = np.empty(n)
    err = np.empty(n)
    while t < dt:
        h_step = min(h, dt - t)
        if not (h_step > H_MIN_REL * max(1.0, dt)):
            for i in range(n):
                y[i] = np.nan
            return -steps - 1
        en = dp_step(held_input_rhs, args, y, K, h_step, y_new, y_tmp, err, rtol, atol)
        if en > 1.0:
            h = h_step * shrink(en)
            rejected = True
            continue
        steps += 1
        h = h_step * grow(en, rejected)
        rejected = False
        for i in range(n):
            y[i] = y_new[i]
            K[0, i] = K[N_STAGES, i]
        t = dt if h_step >= dt - t else t + h_step
    return steps


# ---------------------------------------------------------------- many plants in SIMD lockstep

#: plants :func:`advance_lanes` integrates side by side in the vector environments (structure
#: of arrays, the lane index last, so that LLVM vectorises every lane loop).  32 rather than 8:
#: the exact vector step at N = 1024 took 380 us against 520 us (64: 370 us; load 11), a block's
#: wait for its slowest lane costing less than the shorter loops saved
LANES = 32


@njit(cache=True, inline="always", error_model="numpy")
def _lanes_rhs(Y, OUT, P, F, force_input, sn, cs):
    """z' of L plants: Y, OUT (4, L), P (7, L) parameter columns, F (L,) held
    inputs; sn, cs (L,) work.  Lane by lane the sums of :func:`held_input_rhs`, with the
    engine's vectorisable :func:`~invpend.sim.engine.sincos`."""
    L = Y.shape[1]  # a trip count known only at run time: LLVM vectorises these loops, unrolled ones it did not
    for l in range(L):
        sn[l], cs[l] = sincos(Y[0, l])
    big = False
    for l in range(L):  # (a separate loop: the test inside the one above kept it scalar)
        if not abs(Y[0, l]) <= SINCOS_RANGE:
            big = True
    if big:  # numpy's sin and cos where the reduction would lose accuracy (lane by lane: no lane sees another)
        for l in range(L):
            if not abs(Y[0, l]) <= SINCOS_RANGE:
                sn[l] = np.sin(Y[0, l])
                cs[l] = np.cos(Y[0, l])
    # the rows as 1-d arrays: LLVM then vectorises this loop, divisions included (the engine's finding:
    # with 2-d indexing it cannot identify the array bounds and leaves the loop scalar)
    M, m, b, lp, I, g, c = P[0], P[1], P[2], P[3], P[4], P[5], P[6]
    thd, xd, out_thdd, out_xdd = Y[1], Y[3], OUT[1], OUT[3]
    for l in range(L):
        thdd, xdd = _accel_trig(M[l], m[l], b[l], lp[l], I[l], g[l], c[l], sn[l], cs[l], thd[l], xd[l], F[l],
                                force_input)  # fmt: skip
        out_thdd[l] = thdd
        out_xdd[l] = xdd
    for l in range(L):
        OUT[0, l] = Y[1, l]
        OUT[2, l] = Y[3, l]


@njit(cache=True, inline="always", error_model="numpy")
def _held_lanes_rhs(Y, OUT, a):
    """:func:`_lanes_rhs` as :func:`~invpend.sim.engine.lanes_dp_step` calls it: ``a`` = (P, F, force_input, sn, cs)."""
    P, F, force_input, sn, cs = a
    _lanes_rhs(Y, OUT, P, F, force_input, sn, cs)


@njit(cache=True, inline="always", error_model="numpy")
def advance_lanes(P, Y, F, dt, force_input, rtol, atol, act, K, W, S):
    """:func:`advance` for L plants at once (SIMD lockstep), in place.

    Each lane takes the steps :func:`advance` takes (the same first step size,
    the same step-size controller, its own step sizes); only sin and cos are
    the engine's :func:`~invpend.sim.engine.sincos` (within 1.2e-16 of numpy's),
    so a lane equals :func:`advance` to rounding, not bit for bit.

    Parameters
    ----------
    P : ndarray (7, L)
        Parameter rows [M, m, b, l, I, g, c] as columns [kg, kg, N s/m, m, kg m^2, m/s^2, N m s/rad].
    Y : ndarray (4, L)
        States [theta, theta_dot, x, x_dot] (problem4 convention) [rad, rad/s, m, m/s];
        overwritten with the states after ``dt``.
    F : ndarray (L,)
        Held inputs: force [N] (or cart acceleration [m/s^2] with ``force_input`` False).
    dt : float
        Interval [s].
    force_input : bool
        True: ``F`` is a force.
    rtol, atol : float
        The engine's tolerances.
    act : ndarray (L,)
        Lanes to integrate; the others are left as they are.
    K, W, S : ndarray
        Work arrays from :func:`lane_work`: stages (stages + 1, 4, L), states (2, 4, L)
        and per-lane scalars (10, L).

    Returns
    -------
    int
        How many lanes broke down (step-size underflow; their state is NaN).
    """
    Y_new, Y_tmp = W[0], W[1]
    H, HN, T, EN, acc, sn, cs, live, rej, last = S[0], S[1], S[2], S[3], S[4], S[5], S[6], S[7], S[8], S[9]
    n = 4
    L = Y.shape[1]
    _lanes_rhs(Y, K[0], P, F, force_input, sn, cs)
    # the first step size of each lane (engine.initial_step, lane by lane)
    for l in range(L):
        EN[l] = 0.0
        acc[l] = 0.0
    for i in range(n):
        for l in range(L):
            sc = atol + abs(Y[i, l]) * rtol
            EN[l] += (Y[i, l] / sc) ** 2
            acc[l] += (K[0, i, l] / sc) ** 2
    for l in range(L):
        d0 = np.sqrt(EN[l] / n)
        d1 = np.sqrt(acc[l] / n)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        H[l] = min(h0, dt)
        acc[l] = d1
    for i in range(n):
        for l in range(L):
            Y_tmp[i, l] = Y[i, l] + H[l] * K[0, i, l]
    _lanes_rhs(Y_tmp, K[N_STAGES], P, F, force_input, sn, cs)
    for l in range(L):
        EN[l] = 0.0
    for i in range(n):
        for l in range(L):
            sc = atol + abs(Y[i, l]) * rtol
            EN[l] += ((K[N_STAGES, i, l] - K[0, i, l]) / sc) ** 2
    for l in range(L):
        h0 = H[l]
        d1 = acc[l]
        d2 = np.sqrt(EN[l] / n) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** -_EXPONENT
        HN[l] = min(100 * h0, h1, dt)
        T[l] = 0.0
        rej[l] = 0.0
        live[l] = 1.0 if act[l] else 0.0
    failed = 0
    while True:
        n_live = 0
        for l in range(L):
            if live[l] > 0.0:
                n_live += 1
        if n_live == 0:
            return failed
        for l in range(L):
            rest = dt - T[l]
            h_step = min(HN[l], rest)
            last[l] = 1.0 if h_step >= rest else 0.0
            H[l] = h_step if live[l] > 0.0 else 0.0
        # one Dormand-Prince step of every lane: the engine's lane step, on the plants' right-hand side
        lanes_dp_step(_held_lanes_rhs, (P, F, force_input, sn, cs), Y, K, H, Y_new, Y_tmp, EN, rtol, atol, acc, L)
        # each lane's own step-size control (advance's, lane by lane)
        for l in range(L):
            if live[l] <= 0.0:
                continue
            h_step = H[l]
            if not (h_step > H_MIN_REL * max(1.0, dt)):
                for i in range(n):
                    Y[i, l] = np.nan
                live[l] = 0.0
                failed += 1
                continue
            en = EN[l]
            if en > 1.0:
                HN[l] = h_step * max(MIN_FACTOR, SAFETY * en**_EXPONENT)
                rej[l] = 1.0
                continue
            factor = MAX_FACTOR if en == 0.0 else min(MAX_FACTOR, SAFETY * en**_EXPONENT)
            HN[l] = h_step * (min(1.0, factor) if rej[l] > 0.0 else factor)
            rej[l] = 0.0
            for i in range(n):
                Y[i, l] = Y_new[i, l]
                K[0, i, l] = K[N_STAGES, i, l]
            if last[l] > 0.0:
                T[l] = dt
                live[l] = 0.0
            else:
                T[l] = T[l] + h_step


@njit(cache=True, inline="always", error_model="numpy")
def lane_work(L):
    """The work arrays of :func:`advance_lanes`.

    Parameters
    ----------
    L : int
        Lanes.  It must reach compiled code as a run-time value (an argument):
        with the trip count known at compile time LLVM unrolled the lane loops
        and then vectorised none of them.

    Returns
    -------
    tuple of ndarray
        (Y (4, L), P (7, L), F (L,), act (L,) bool, K, W, V), zeros.
    """
    Y = np.zeros((4, L))
    P = np.zeros((7, L))
    F = np.zeros(L)
    act = np.zeros(L, dtype=np.bool_)
    K = np.zeros((N_STAGES + 1, 4, L))
    W = np.zeros((2, 4, L))
    V = np.zeros((10, L))
    return Y, P, F, act, K, W, V


#: kernels that allocate nothing run without numba's reference counting (as the engine's: counting
#: the references of every row and work array an inlined piece re-binds costs more than the arithmetic)
_NO_REFCOUNT = dict(cache=True, error_model="numpy", _nrt=False)


@njit(**_NO_REFCOUNT)
def _lanes_chunk(P_all, Z, U, dt, force_input, rtol, atol, out, b0, b1, work):
    """Blocks b0..b1-1 of :func:`_step_lanes` on the work arrays of :func:`lane_work`."""
    Y, P, F, act, K, W, V = work
    N = Z.shape[0]
    L = Y.shape[1]
    shared = P_all.shape[0] == 1
    for b in range(b0, b1):
        for l in range(L):
            r = min(b * L + l, N - 1)  # lanes past the end integrate the last plant, unused
            act[l] = b * L + l < N
            for i in range(4):
                Y[i, l] = Z[r, i]
            for q in range(7):
                P[q, l] = P_all[0 if shared else r, q]
            F[l] = U[r]
        advance_lanes(P, Y, F, dt, force_input, rtol, atol, act, K, W, V)
        for l in range(L):
            if act[l]:
                for i in range(4):
                    out[b * L + l, i] = Y[i, l]


@njit(cache=True, parallel=True)
def _step_lanes(P_all, Z, U, dt, force_input, rtol, atol, out, L, n_chunks):
    """:func:`_step_many` in SIMD lockstep: blocks of L plants (:data:`LANES`),
    the blocks split into ``n_chunks`` contiguous chunks, one per thread."""
    n_blocks = (Z.shape[0] + L - 1) // L
    n_chunks = max(1, min(n_blocks, n_chunks))
    for c in prange(n_chunks):
        work = lane_work(L)
        _lanes_chunk(P_all, Z, U, dt, force_input, rtol, atol, out, c * n_blocks // n_chunks,
                     (c + 1) * n_blocks // n_chunks, work)  # fmt: skip


@njit(cache=True, parallel=True)
def _step_many(P, Z, U, dt, force_input, rtol, atol, out):
    N = Z.shape[0]
    shared = P.shape[0] == 1
    for r in prange(N):
        K = np.empty((N_STAGES + 1, 4))
        y_tmp = np.empty(4)
        advance(P[0] if shared else P[r], Z[r], U[r], dt, force_input, rtol, atol, K, y_tmp, out[r])


def param_rows(params: Params | np.ndarray | None, n: int | None = None) -> np.ndarray:
    """Parameters as rows [M, m, b, l, I, g, c] (SI): one row for a
    :class:`~invpend.params.Params`, or an (n, 7) array as given.

    Parameters
    ----------
    params : Params, ndarray or None
        One plant, or rows [M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2],
        c [N m s/rad]]; None for Problem 4's.
    n : int, optional
        The number of plants an array must have rows for (1 or n).

    Returns
    -------
    ndarray, shape (1, 7) or (n, 7)
        The rows, contiguous floats.
    """
    if params is None:
        params = PROBLEM4
    if isinstance(params, Params):
        return np.array([[params.M, params.m, params.b, params.l, params.I, params.g, params.c]])
    P = np.ascontiguousarray(params, dtype=float)
    if P.ndim != 2 or P.shape[1] != 7 or (n is not None and P.shape[0] not in (1, n)):
        raise ModelError(
            f"params must be Params or an array of shape ({n or 'N'}, 7) [M, m, b, l, I, g, c], got {P.shape}"
        )
    return P


def _force_input(input: str) -> bool:
    if input not in ("force", "acceleration"):
        raise ModelError(f"input must be 'force' or 'acceleration', got {input!r}")
    return input == "force"


def step(
    z,
    u: float,
    dt: float,
    params: Params | None = None,
    *,
    input: str = "force",
    rtol: float = RTOL,
    atol: float = ATOL,
) -> np.ndarray:
    """The state after ``dt`` [s] with the input ``u`` held (force [N] or cart
    acceleration [m/s^2]), from ``z`` = [theta, theta_dot, x, x_dot]
    (problem4 convention).  NaN where the integration broke down.

    Parameters
    ----------
    z : array_like, shape (4,)
        State [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    u : float
        The held input: force [N] (or cart acceleration [m/s^2]).
    dt : float
        How long it is held [s], > 0.
    params : Params, optional
        The plant; Problem 4's by default.
    input : {"force", "acceleration"}
        What the input is: force [N] or cart acceleration [m/s^2].
    rtol, atol : float
        Integration tolerances (atol in the states' units).

    Returns
    -------
    ndarray, shape (4,)
        The state after ``dt`` [rad, rad/s, m, m/s].
    """
    if not dt > 0:
        raise ModelError(f"dt must be > 0 s, got {dt}")
    z = np.ascontiguousarray(z, dtype=float)
    if z.shape != (4,):
        raise ModelError(f"z must have 4 entries [theta, theta_dot, x, x_dot], got shape {z.shape}")
    out = np.empty((1, 4))
    _step_many(param_rows(params), z[None, :], np.array([float(u)]), float(dt), _force_input(input), rtol, atol, out)
    return out[0]


def step_many(
    Z,
    U,
    dt: float,
    params: Params | np.ndarray | None = None,
    *,
    input: str = "force",
    rtol: float = RTOL,
    atol: float = ATOL,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`step` for N plants at once, in one compiled call on threads.

    ``Z`` (N, 4) states, ``U`` (N,) held inputs, ``params`` one
    :class:`~invpend.params.Params` for all or an (N, 7) array of rows
    [M, m, b, l, I, g, c] (per-plant parameters).  Writes into ``out`` (N, 4)
    when given (it may be ``Z`` itself).

    Parameters
    ----------
    Z : array_like, shape (N, 4)
        States [rad, rad/s, m, m/s], problem4 order.
    U : array_like, shape (N,)
        Held inputs: forces [N] (or cart accelerations [m/s^2]).
    dt : float
        How long they are held [s], > 0.
    params : Params or ndarray, shape (N, 7), optional
        The plants (rows as :func:`param_rows`); Problem 4's by default.
    input : {"force", "acceleration"}
        What the input is: force [N] or cart acceleration [m/s^2].
    rtol, atol : float
        Integration tolerances (atol in the states' units).
    out : ndarray, shape (N, 4), optional
        Where to write the result.

    Returns
    -------
    ndarray, shape (N, 4)
        The states after ``dt``.
    """
    if not dt > 0:
        raise ModelError(f"dt must be > 0 s, got {dt}")
    Z = np.ascontiguousarray(Z, dtype=float)
    if Z.ndim != 2 or Z.shape[1] != 4:
        raise ModelError(f"Z must have shape (N, 4), got {Z.shape}")
    U = np.ascontiguousarray(np.broadcast_to(np.asarray(U, dtype=float), (Z.shape[0],)))
    P = param_rows(params, Z.shape[0])
    if out is None:
        out = np.empty_like(Z)
    _step_many(P, Z, U, float(dt), _force_input(input), rtol, atol, out)
    return out
