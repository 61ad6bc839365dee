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


def accelerations(params: Params, theta, theta_dot, x_dot, u, *, input: str = "force"):
    """Angular and cart accelerations (theta'', x'').

    Parameters
    ----------
    params : Params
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

    Returns
    -------
    theta_ddot, x_ddot : ndarray
        [rad/s^2], [m/s^2]; arrays broadcast like the inputs.
    """
    M, m, b, l, g = params.M, params.m, params.b, params.l, params.g
    J = params.pivot_inertia
    ml = m * l
    sin = np.sin(theta)
    cos = np.cos(theta)
    torque = ml * g * sin - params.c * theta_dot  # gravity and pivot friction about the pivot
    if input == "force":
        # solve [[M+m, ml cos], [ml cos, J]] [x'', theta''] = [f_cart, torque]
        f_cart = u - b * x_dot + ml * sin * theta_dot**2
        det = (M + m) * J - (ml * cos) ** 2
        x_ddot = (J * f_cart - ml * cos * torque) / det
        theta_ddot = ((M + m) * torque - ml * cos * f_cart) / det
        return theta_ddot, x_ddot
    if input == "acceleration":
        x_ddot = np.asarray(u, dtype=float) + 0.0 * np.asarray(theta)
        theta_ddot = (torque - ml * cos * u) / J
        return theta_ddot, x_ddot
    raise ModelError(f"unknown input {input!r}; known: {', '.join(INPUTS)}")


def state_derivative(params: Params, z, u, *, input: str = "force") -> np.ndarray:
    """dz/dt for the ``problem4`` state z = [theta, theta_dot, x, x_dot].

    ``z`` may have leading batch axes (``z[..., 4]``); ``u`` broadcasts.
    """
    z = np.asarray(z, dtype=float)
    theta, theta_dot, x_dot = z[..., 0], z[..., 1], z[..., 3]
    theta_ddot, x_ddot = accelerations(params, theta, theta_dot, x_dot, u, input=input)
    return np.stack([theta_dot, theta_ddot, x_dot, x_ddot], axis=-1)


def pendulum_energy(params: Params, z) -> np.ndarray:
    """Total mechanical energy [J] of cart and pendulum, zero potential at the pivot.

    Conserved when b = c = 0 and u = 0 (force input); a check for integrators.
    """
    z = np.asarray(z, dtype=float)
    theta, theta_dot, x_dot = z[..., 0], z[..., 1], z[..., 3]
    M, m, l, g = params.M, params.m, params.l, params.g
    kinetic = (
        0.5 * (M + m) * x_dot**2 + m * l * x_dot * theta_dot * np.cos(theta) + 0.5 * params.pivot_inertia * theta_dot**2
    )
    return kinetic + m * g * l * np.cos(theta)
