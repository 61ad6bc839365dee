"""Events and sampling: the stop events a state is in, the hand-over region of the swing-up,
and the sampled controller's update at a sample instant (the run's segments end at every sample).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .closed_loop import _lti_output
from .dopri5 import _INLINE, copy

EVENT_NONE, EVENT_FELL, EVENT_TRACK, EVENT_DIVERGED, EVENT_STEP = 0, 1, 2, 3, 4
EVENT_NAMES = {
    EVENT_FELL: "fell",
    EVENT_TRACK: "left the track",
    EVENT_DIVERGED: "diverged",
    EVENT_STEP: "step size underflow",
}
#: a state entry beyond this is divergence (before it overflows)
DIVERGED = 1e12


@njit(cache=True, inline=_INLINE)
def sample(y, noise_row, r, ctrl, xd, xd_used, zm, xd_new):
    """The sampled controller at a sample instant: measure (state plus noise),
    compute its output from its state ``xd`` (kept in ``xd_used``), update
    ``xd``; returns the output.

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    noise_row : ndarray, shape (4,)
        The measurement noise at this sample [rad, rad/s, m, m/s].
    r : float
        The cart reference [m].
    ctrl : ControllerArgs
        The controller.
    xd : ndarray
        The sampled controller's state, updated.
    xd_used : ndarray
        Receives the state the output was computed from.
    zm : ndarray, shape (4,)
        Receives the measurement.
    xd_new : ndarray
        Work array.

    Returns
    -------
    float
        The controller's output [N], before saturation.
    """
    for i in range(4):
        zm[i] = y[i] + noise_row[i]
    Sd = ctrl.Sd
    nc = xd.shape[0]
    u_k = _lti_output(Sd, xd, 0, zm, zm[0], r)
    copy(xd_used, xd)
    for i in range(nc):
        acc = Sd[i, nc + 4] * r
        for j in range(4):
            acc += Sd[i, nc + j] * zm[j]
        for j in range(nc):
            acc += Sd[i, j] * xd[j]
        xd_new[i] = acc
    copy(xd, xd_new)
    return u_k


@njit(cache=True, inline=_INLINE)
def violation(y, theta_limit, x_limit):
    """The stop event the state is in (EVENT_NONE if none).

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    theta_limit : float
        The run stops ("fell") when ``|theta|`` exceeds this [rad].
    x_limit : float
        The run stops ("left the track") when ``|x|`` exceeds this [m].

    Returns
    -------
    int
        EVENT_NONE, EVENT_FELL, EVENT_TRACK or EVENT_DIVERGED.
    """
    for i in range(y.shape[0]):
        if not np.isfinite(y[i]) or abs(y[i]) > DIVERGED:
            return EVENT_DIVERGED
    if abs(y[0]) > theta_limit:
        return EVENT_FELL
    if abs(y[2]) > x_limit:
        return EVENT_TRACK
    return EVENT_NONE


@njit(cache=True, inline=_INLINE)
def _stopped(y, limits):
    return violation(y, limits[0], limits[1]) != EVENT_NONE


@njit(cache=True, inline=_INLINE)
def _in_catch_region(y, swing):
    th = np.arctan2(np.sin(y[0]), np.cos(y[0]))
    return abs(th) < swing.theta_switch and abs(y[1]) < swing.rate_switch
