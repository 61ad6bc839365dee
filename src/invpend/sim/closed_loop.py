"""The closed loop's right-hand side: the plant (nonlinear or linearised), its LTI controller
(continuous, or the held output of a sampled one), saturation, the energy swing-up, and the
bundles that carry them into the compiled run.

The plant's equations are :func:`invpend.models.nonlinear.accelerations_core` (and, for the
swing-up controller's force, its inverse
:func:`~invpend.models.nonlinear.force_for_cart_acceleration_core`), the same functions numpy
code calls, compiled here: the dynamics exist once.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from ..models.nonlinear import accelerations_trig_core, force_for_cart_acceleration_core
from .dopri5 import _INLINE

_accel_trig = njit(cache=True, inline=_INLINE)(accelerations_trig_core)
_force_for_acceleration = njit(cache=True, inline=_INLINE)(force_for_cart_acceleration_core)


@njit(cache=True, inline=_INLINE)
def _accel(M, m, b, l, I, g, c, theta, theta_dot, x_dot, u, force_input):
    """:func:`invpend.models.nonlinear.accelerations_core`, compiled (numba cannot call the
    plain function it delegates to, so the one line that takes sin and cos is here)."""
    return _accel_trig(M, m, b, l, I, g, c, np.sin(theta), np.cos(theta), theta_dot, x_dot, u, force_input)


#: the plant: parameters (M, m, b, l, I, g, c) (SI, a tuple of floats), force (True) or
#: acceleration input, linearised (True: z' = A z + B F with S = [A | B], 4 x 5) or nonlinear
PlantArgs = namedtuple("PlantArgs", "par force_input linear S")
#: the controller as system matrices S = [[A, B], [C, D]] ((nc + 1) x (nc + 5), on w = [z, r]):
#: continuous (Sc), or sampled (Sd) every Ts [s], its output optionally one sample late (delay);
#: actuator limit u_max [N].  (One matrix, not four: numba counts references to every array a
#: compiled piece receives, and the right-hand side is entered six times a step.)
ControllerArgs = namedtuple("ControllerArgs", "continuous Sc Sd Ts delay u_max")
#: energy swing-up (see :class:`invpend.sim.blocks.SwingUp`); ``enabled`` False: none
SwingUpArgs = namedtuple("SwingUpArgs", "enabled k a_max kx kv theta_switch rate_switch")
#: the closed loop's right-hand side on one integration segment: the plant, the controller, and
#: what is in force there (held force, disturbance, reference, swing-up on).  Flat: numba
#: unpacking nested bundles in the innermost loop costs reference counting on every array.
LoopRHS = namedtuple("LoopRHS", "par force_input linear Sp continuous Sc u_max swing u_hold d r swinging")


def system_matrix(A, B, C, D) -> np.ndarray:
    """[[A, B], [C, D]] of an LTI controller on w = [z, r] (nc states): (nc + 1) x (nc + 5).

    Parameters
    ----------
    A, B, C, D : array_like
        The controller's matrices, shapes (nc, nc), (nc, 5), (nc,), (5,); its output is the
        force [N] on w = [theta, theta_dot, x, x_dot, r].

    Returns
    -------
    ndarray, shape (nc + 1, nc + 5)
        The system matrix.
    """
    nc = np.shape(A)[0] if np.size(A) else 0
    S = np.zeros((nc + 1, nc + 5))
    S[:nc, :nc] = np.reshape(A, (nc, nc))
    S[:nc, nc:] = np.reshape(B, (nc, 5))
    S[nc, :nc] = np.reshape(C, nc)
    S[nc, nc:] = np.reshape(D, 5)
    return S


@njit(cache=True, inline=_INLINE)
def _plant_derivative(par, force_input, z, F, out):
    """z' of the nonlinear plant under the force (or cart acceleration) F."""
    thdd, xdd = _accel(par[0], par[1], par[2], par[3], par[4], par[5], par[6], z[0], z[1], z[3], F, force_input)
    out[0] = z[1]
    out[1] = thdd
    out[2] = z[3]
    out[3] = xdd


@njit(cache=True, inline=_INLINE)
def held_input_rhs(y, out, args):
    """The plant alone under a held input: ``args`` = (par, F, force_input).

    Parameters
    ----------
    y : ndarray, shape (4,)
        Plant state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    out : ndarray, shape (4,)
        Receives dy/dt.
    args : tuple
        Parameter row [M, m, b, l, I, g, c], the held force F [N] (or cart acceleration
        [m/s^2]) and whether it is a force.

    Returns
    -------
    float
        F.
    """
    par, F, force_input = args
    _plant_derivative(par, force_input, y, F, out)
    return F


@njit(cache=True, inline=_INLINE)
def _lti_output(S, x, x0, z, theta, r):
    """C x[x0:] + D [theta, z[1:4], r]: the output of the LTI controller S = [[A, B], [C, D]]
    (``theta`` in place of z[0])."""
    nc = S.shape[0] - 1
    u = 0.0
    for i in range(nc):
        u += S[nc, i] * x[x0 + i]
    u += S[nc, nc] * theta
    for i in range(1, 4):
        u += S[nc, nc + i] * z[i]
    return u + S[nc, nc + 4] * r


@njit(cache=True, inline=_INLINE)
def swing_up_force(z, par, swing, force_input):
    """Energy control (Astrom and Furuta 2000) of the cart acceleration, plus a
    weak spring keeping the cart near x = 0, turned into a force through the
    model's own cart equation (:func:`force_for_cart_acceleration_core`).

    E = 1/2 J theta'^2 + m g l (cos theta - 1) is 0 upright at rest; with
    J theta'' = m g l sin theta - m l cos theta x'' - c theta' the energy
    changes as dE/dt = -m l cos(theta) theta' x'' - c theta'^2, so
    x'' = k E sign(theta' cos theta) drives E to 0 from either side.

    Parameters
    ----------
    z : ndarray
        Plant state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    par : ndarray, shape (7,)
        Parameter row [M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]].
    swing : SwingUpArgs
        The swing-up gains.
    force_input : bool
        Return the force [N] (True) or the cart acceleration [m/s^2].

    Returns
    -------
    float
        The force [N], or the cart acceleration [m/s^2].
    """
    M, m, b, l, I, g, c = par[0], par[1], par[2], par[3], par[4], par[5], par[6]
    J = I + m * l * l
    th, thd, x, xd = z[0], z[1], z[2], z[3]
    cos = np.cos(th)
    E = 0.5 * J * thd * thd + m * g * l * (cos - 1.0)
    sgn = 1.0 if thd * cos >= 0.0 else -1.0
    a = swing.k * E * sgn
    if a > swing.a_max:
        a = swing.a_max
    elif a < -swing.a_max:
        a = -swing.a_max
    a = a - swing.kx * x - swing.kv * xd
    if not force_input:
        return a
    return _force_for_acceleration(M, m, b, l, I, g, c, th, thd, xd, a)


@njit(cache=True, inline=_INLINE)
def control_force(y, a):
    """The force the controller applies at the loop state ``y`` (after saturation).

    While the swing-up is on it drives the cart; afterwards (latched) the LTI
    controller does, on the angle wrapped to (-pi, pi].

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    a : LoopRHS
        The segment's loop.

    Returns
    -------
    float
        The force [N] (or cart acceleration [m/s^2]), saturated.
    """
    if a.swinging:
        u = swing_up_force(y, a.par, a.swing, a.force_input)
    elif a.continuous:
        theta = np.arctan2(np.sin(y[0]), np.cos(y[0])) if a.swing.enabled else y[0]
        u = _lti_output(a.Sc, y, 4, y, theta, a.r)
    else:
        u = a.u_hold
    if u > a.u_max:
        u = a.u_max
    elif u < -a.u_max:
        u = -a.u_max
    return u


@njit(cache=True, inline=_INLINE)
def loop_rhs(y, out, a):
    """dy/dt of the closed loop (``a``: a :class:`LoopRHS`); returns the plant force F.

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    out : ndarray
        Receives dy/dt.
    a : LoopRHS
        The segment's loop.

    Returns
    -------
    float
        The plant force F = u + d [N].
    """
    F = control_force(y, a) + a.d
    if a.linear:
        Sp = a.Sp
        for i in range(4):
            acc = Sp[i, 4] * F
            for j in range(4):
                acc += Sp[i, j] * y[j]
            out[i] = acc
    else:
        _plant_derivative(a.par, a.force_input, y, F, out)
    if a.continuous:
        Sc, r = a.Sc, a.r
        nc = y.shape[0] - 4
        for i in range(nc):
            acc = Sc[i, nc + 4] * r
            for j in range(4):
                acc += Sc[i, nc + j] * y[j]
            for j in range(nc):
                acc += Sc[i, j] * y[4 + j]
            out[4 + i] = acc
    return F
