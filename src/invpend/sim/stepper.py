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
from .closed_loop import held_input_rhs
from .dopri5 import _step_too_small, dp_step, grow, initial_step, shrink
from .dopri5_tableau import N_STAGES
from .settings import ATOL, RTOL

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
        # the step proposed, not the one cut to the period's end (as scipy): a sliver of a few ulp left
        # after an accepted step is stepped, not a step size underflow; the smallest step is the one at
        # the period's end dt throughout (the engine's is at the step's start t)
        if _step_too_small(h, dt):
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
