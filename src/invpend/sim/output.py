"""The output rows: the loop state, force, disturbance and sampled controller state at the
output times inside a step, on the Dormand-Prince dense output.
"""

from __future__ import annotations

from numba import njit

from .closed_loop import control_force
from .dopri5 import _INLINE, copy
from .dopri5_tableau import RK_P


@njit(cache=True, inline=_INLINE)
def emit_row(Y, U, D, XD, i, y, u, d, xd_used):
    """Write output row ``i``: loop state, controller force, disturbance, sampled controller state.

    Parameters
    ----------
    Y, U, D, XD : ndarray
        The output arrays (states, force [N], disturbance [N], sampled controller states).
    i : int
        The row.
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    u : float
        The controller's force [N].
    d : float
        The disturbance force [N].
    xd_used : ndarray
        The sampled controller's state.
    """
    for j in range(y.shape[0]):
        Y[i, j] = y[j]
    U[i] = u
    D[i] = d
    for j in range(xd_used.shape[0]):
        XD[i, j] = xd_used[j]


@njit(cache=True, inline=_INLINE)
def _dense_coefficients(K, h, Q):
    """Q[i, k] = h sum_s K[s, i] P[s, k]: the dense output y_old + sum_k Q[:, k] theta^(k+1)."""
    for i in range(K.shape[1]):
        for k in range(4):
            acc = 0.0
            for s in range(K.shape[0]):
                acc += K[s, i] * RK_P[s, k]
            Q[i, k] = h * acc


@njit(cache=True, inline=_INLINE)
def emit(Y, U, D, XD, i_out, t_out, t, h, t_stop, inner, y, y_new, K, args, xd_used, y_tmp, Q):
    """The output rows at the times in (t, t_stop] of the step [t, t + h] from
    ``y`` to ``y_new``, on the dense output; with ``inner`` a time exactly at
    ``t_stop`` is left to the next segment (it shows the values that start
    there: right-continuous).  Returns the next row index.  ``Q`` (n, 4) is
    work space for the dense-output polynomial, formed once per step (a step
    holds up to dozens of rows).

    Parameters
    ----------
    Y, U, D, XD : ndarray
        The output arrays.
    i_out : int
        The next row to write.
    t_out : ndarray
        Output times [s].
    t : float
        The step's start [s].
    h : float
        Step size [s].
    t_stop : float
        End of the segment [s].
    inner : bool
        The segment ends at a breakpoint inside the run.
    y, y_new : ndarray
        The loop state at the step's start and end.
    K : ndarray
        The step's stage derivatives.
    args : LoopRHS
        The segment's loop.
    xd_used : ndarray
        The sampled controller's state.
    y_tmp : ndarray
        Work array.
    Q : ndarray, shape (n, 4)
        Work array.

    Returns
    -------
    int
        The next row index.
    """
    n_out = t_out.shape[0]
    t_tol = 1e-13 * max(1.0, t_stop)
    formed = False
    while i_out < n_out and (t_out[i_out] < t_stop - t_tol if inner else t_out[i_out] <= t_stop + t_tol):
        th = (t_out[i_out] - t) / h
        if th >= 1.0:
            copy(y_tmp, y_new)
        else:
            if not formed:
                _dense_coefficients(K, h, Q)
                formed = True
            for i in range(y.shape[0]):
                y_tmp[i] = y[i] + th * (Q[i, 0] + th * (Q[i, 1] + th * (Q[i, 2] + th * Q[i, 3])))
        emit_row(Y, U, D, XD, i_out, y_tmp, control_force(y_tmp, args), args.d, xd_used)
        i_out += 1
    return i_out
