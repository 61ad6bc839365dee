"""The nonlinear equations of motion of the cart-pole, written once.

Every other part of invpend (linearisation checks, simulation, batch runs)
calls :func:`accelerations`.  Internally the state is in the ``problem4``
convention (see :mod:`invpend.conventions`): theta from upright, positive
towards +x.

With the pendulum's centre of mass at (x + l sin(theta), l cos(theta)) (y up)
Newton-Euler on cart and pendulum (seed 000 eqs. 1-4, seed 001's four-equation
system) eliminates the reaction forces H, V and gives

    (M + m) x'' + m l cos(theta) theta'' - m l sin(theta) theta'^2 = F - b x'
    m l cos(theta) x'' + (I + m l^2) theta'' - m g l sin(theta)     = -c theta'

(c: optional viscous friction at the pivot, not in the seeds).  With b = c = 0
this is seed 001's explicit x'', theta'' (its "另外一种传递函数").
"""

from __future__ import annotations

import numpy as np

from ..errors import ModelError
from ..params import Params

INPUTS = ("force", "acceleration")


def accelerations_core(M, m, b, l, I, g, c, theta, theta_dot, x_dot, u, force_input):
    """The equations of motion themselves: (theta'', x'').

    Plain arithmetic on floats or numpy arrays, so that the same function is
    used as it is by numpy code and compiled by numba for the simulation
    engine (:mod:`invpend.sim.engine`).  ``force_input`` selects the input: the
    force on the cart [N] (True) or the cart acceleration [m/s^2] (False).

    Parameters
    ----------
    M, m : float or ndarray
        Cart and pendulum masses [kg].
    b : float or ndarray
        Cart viscous friction [N s/m].
    l : float or ndarray
        Pivot to the pendulum's centre of mass [m].
    I : float or ndarray
        Pendulum inertia about its centre of mass [kg m^2].
    g : float or ndarray
        Gravitational acceleration [m/s^2].
    c : float or ndarray
        Pivot viscous friction [N m s/rad].
    theta : float or ndarray
        Pendulum angle from upright [rad], positive towards +x (:mod:`invpend.conventions`).
    theta_dot : float or ndarray
        Angular velocity [rad/s].
    x_dot : float or ndarray
        Cart velocity [m/s].
    u : float or ndarray
        Force on the cart [N], or the cart acceleration [m/s^2] when ``force_input`` is False.
    force_input : bool
        Which of the two ``u`` is.

    Returns
    -------
    theta_ddot, x_ddot : float or ndarray
        Angular acceleration [rad/s^2] and cart acceleration [m/s^2].
    """
    return accelerations_trig_core(M, m, b, l, I, g, c, np.sin(theta), np.cos(theta), theta_dot, x_dot, u, force_input)


def accelerations_trig_core(M, m, b, l, I, g, c, sin, cos, theta_dot, x_dot, u, force_input):
    """:func:`accelerations_core` with sin(theta) and cos(theta) given (the batch
    engine computes them for many runs at once, in SIMD).

    Parameters
    ----------
    M, m : float or ndarray
        Cart and pendulum masses [kg].
    b : float or ndarray
        Cart viscous friction [N s/m].
    l : float or ndarray
        Pivot to the pendulum's centre of mass [m].
    I : float or ndarray
        Pendulum inertia about its centre of mass [kg m^2].
    g : float or ndarray
        Gravitational acceleration [m/s^2].
    c : float or ndarray
        Pivot viscous friction [N m s/rad].
    sin, cos : float or ndarray
        sin(theta) and cos(theta) of the pendulum angle theta [rad] (dimensionless).
    theta_dot : float or ndarray
        Angular velocity [rad/s].
    x_dot : float or ndarray
        Cart velocity [m/s].
    u : float or ndarray
        Force on the cart [N], or the cart acceleration [m/s^2] when ``force_input`` is False.
    force_input : bool
        Which of the two ``u`` is.

    Returns
    -------
    theta_ddot, x_ddot : float or ndarray
        Angular acceleration [rad/s^2] and cart acceleration [m/s^2].
    """
    J = I + m * l * l
    ml = m * l
    torque = ml * g * sin - c * theta_dot  # gravity and pivot friction about the pivot
    if force_input:
        # solve [[M+m, ml cos], [ml cos, J]] [x'', theta''] = [f_cart, torque]
        f_cart = u - b * x_dot + ml * sin * theta_dot * theta_dot
        det = (M + m) * J - (ml * cos) * (ml * cos)
        x_ddot = (J * f_cart - ml * cos * torque) / det
        theta_ddot = ((M + m) * torque - ml * cos * f_cart) / det
        return theta_ddot, x_ddot
    theta_ddot = (torque - ml * cos * u) / J
    return theta_ddot, u + 0.0 * sin


def force_for_cart_acceleration_core(M, m, b, l, I, g, c, theta, theta_dot, x_dot, a):
    """The force [N] that gives the cart the acceleration ``a`` [m/s^2]: the
    cart equation above solved for F, with theta'' from the pendulum equation.

    The inverse of :func:`accelerations_core` in its x'' output; plain
    arithmetic (numpy or numba), like it.  With theta'' = (torque - m l cos(theta) a) / J
    substituted, F = (M + m - (m l cos)^2 / J) a + m l cos torque / J - m l sin theta'^2 + b x'
    (written in this order, the swing-up controller's force is the one the engine used
    before it called this function, to the last bit).

    Parameters
    ----------
    M, m : float or ndarray
        Cart and pendulum masses [kg].
    b : float or ndarray
        Cart viscous friction [N s/m].
    l : float or ndarray
        Pivot to the pendulum's centre of mass [m].
    I : float or ndarray
        Pendulum inertia about its centre of mass [kg m^2].
    g : float or ndarray
        Gravitational acceleration [m/s^2].
    c : float or ndarray
        Pivot viscous friction [N m s/rad].
    theta : float or ndarray
        Pendulum angle from upright [rad], positive towards +x.
    theta_dot : float or ndarray
        Angular velocity [rad/s].
    x_dot : float or ndarray
        Cart velocity [m/s].
    a : float or ndarray
        The cart acceleration wanted [m/s^2].

    Returns
    -------
    float or ndarray
        The force on the cart [N].
    """
    J = I + m * l * l
    ml = m * l
    sin = np.sin(theta)
    cos = np.cos(theta)
    torque = ml * g * sin - c * theta_dot
    return (M + m - ml * ml * cos * cos / J) * a + ml * cos * torque / J - ml * sin * theta_dot * theta_dot + b * x_dot


def accelerations(params: Params, theta, theta_dot, x_dot, u, *, input: str = "force"):
    """Angular and cart accelerations (theta'', x'').

    Parameters
    ----------
    params : Params
        The cart-pole (SI units).
    theta : array_like
        Pendulum angle from upright [rad], positive towards +x.
    theta_dot : array_like
        Angular velocity [rad/s].
    x_dot : array_like
        Cart velocity [m/s].
    u : array_like
        Input: horizontal force on the cart [N] (``input="force"``) or the cart
        acceleration itself [m/s^2] (``input="acceleration"``, seed 000 eq. 13).
    input : {"force", "acceleration"}
        What ``u`` is.

    Returns
    -------
    theta_ddot, x_ddot : ndarray
        [rad/s^2], [m/s^2]; arrays broadcast like the inputs.
    """
    if input not in INPUTS:
        raise ModelError(f"unknown input {input!r}; known: {', '.join(INPUTS)}")
    p = params
    theta, theta_dot, x_dot, u = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (theta, theta_dot, x_dot, u))
    )
    return accelerations_core(p.M, p.m, p.b, p.l, p.I, p.g, p.c, theta, theta_dot, x_dot, u, input == "force")


def state_derivative(params: Params, z, u, *, input: str = "force") -> np.ndarray:
    """dz/dt for the ``problem4`` state z = [theta, theta_dot, x, x_dot].

    ``z`` may have leading batch axes (``z[..., 4]``); ``u`` broadcasts.

    Parameters
    ----------
    params : Params
        The cart-pole (SI units).
    z : array_like, shape (..., 4)
        State [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]] (problem4 convention).
    u : array_like
        Force on the cart [N], or the cart acceleration [m/s^2] with ``input="acceleration"``.
    input : {"force", "acceleration"}
        What ``u`` is.

    Returns
    -------
    ndarray, shape (..., 4)
        [theta_dot [rad/s], theta_ddot [rad/s^2], x_dot [m/s], x_ddot [m/s^2]].
    """
    z = np.asarray(z, dtype=float)
    theta, theta_dot, x_dot = z[..., 0], z[..., 1], z[..., 3]
    theta_ddot, x_ddot = accelerations(params, theta, theta_dot, x_dot, u, input=input)
    return np.stack([theta_dot, theta_ddot, x_dot, x_ddot], axis=-1)


def pendulum_energy(params: Params, z) -> np.ndarray:
    """Total mechanical energy [J] of cart and pendulum, zero potential at the pivot.

    Conserved when b = c = 0 and u = 0 (force input); a check for integrators.

    Parameters
    ----------
    params : Params
        The cart-pole (SI units).
    z : array_like, shape (..., 4)
        State [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]] (problem4 convention).

    Returns
    -------
    ndarray, shape (...)
        Kinetic plus potential energy [J].
    """
    z = np.asarray(z, dtype=float)
    theta, theta_dot, x_dot = z[..., 0], z[..., 1], z[..., 3]
    M, m, l, g = params.M, params.m, params.l, params.g
    kinetic = (
        0.5 * (M + m) * x_dot**2 + m * l * x_dot * theta_dot * np.cos(theta) + 0.5 * params.pivot_inertia * theta_dot**2
    )
    return kinetic + m * g * l * np.cos(theta)
