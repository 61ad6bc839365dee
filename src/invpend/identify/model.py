"""How the identified parameters enter the simulation.

The equations of motion (:func:`invpend.models.nonlinear.accelerations_core`)
use M, m, l, I only through M + m, m l and I + m l^2; a motor's five constants
enter only through the force gain N Kt/(R r) and the damping they add to b.
So the simulator is handed these *physical arguments*

    q = [M + m, m l, I + m l^2, b (+ N^2 Kt Ke/(R r^2)), c, (N Kt/(R r))]

and the Jacobian with respect to the user's parameters p is the product of the
simulated outputs' finite-difference Jacobian in q and the exact dq/dp below.
That is the Jacobian the fit uses and whose rank the identifiability check
reads: nothing here says which parameters are identifiable; the rank says it.
"""

from __future__ import annotations

import numpy as np

from ..errors import IdentifiabilityError
from ..params import MOTOR_NAMES, Motor, Params

MECHANICAL = ("M", "m", "b", "l", "I", "c", "g")
#: parameters `--fit` accepts (g is known: it may be fixed, not fitted)
FITTABLE = ("M", "m", "b", "l", "I", "c") + MOTOR_NAMES
UNITS = {
    "M": "kg",
    "m": "kg",
    "b": "N s/m",
    "l": "m",
    "I": "kg m^2",
    "c": "N m s/rad",
    "g": "m/s^2",
    "R": "ohm",
    "Kt": "N m/A",
    "Ke": "V s/rad",
    "N": "-",
    "r": "m",
}
#: I = rho m l^2 for the pendulums that tie I to m and l (invpend.params.with_pendulum)
RHO = {"point-mass": 0.0, "uniform-rod": 1.0 / 3.0}
#: which parameters must stay > 0 (the others >= 0)
POSITIVE = {"M", "m", "l", "R", "Kt", "N", "r"}


def physical_names(motor: bool) -> tuple[str, ...]:
    """Names of the physical arguments q the simulation depends on (see the module doc).

    Parameters
    ----------
    motor : bool
        Whether the input is a motor voltage (adds the motor's constants).

    Returns
    -------
    tuple of str
        ``("M + m", "m l", "I + m l^2", "b", "c")``, with the motor's damping in b and its gain.
    """
    b = "b + N^2 Kt Ke/(R r^2)" if motor else "b"
    return ("M + m", "m l", "I + m l^2", b, "c") + (("N Kt/(R r)",) if motor else ())


def values(params: Params, motor: Motor | None) -> dict[str, float]:
    """Every parameter value by name.

    Parameters
    ----------
    params : Params
        The cart-pole (SI units).
    motor : Motor or None
        The DC motor.

    Returns
    -------
    dict of str to float
        M m b l I g c, and R Kt Ke N r with a motor.
    """
    out = params.as_dict()
    if motor is not None:
        out |= motor.as_dict()
    return out


def split(v: dict[str, float], motor: bool) -> tuple[Params, Motor | None]:
    """The parameter values back as a :class:`Params` and a :class:`Motor` (validated).

    Parameters
    ----------
    v : dict of str to float
        Parameter values by name (M m b l I g c, and R Kt Ke N r with a motor), SI units.
    motor : bool
        Whether the input is a motor voltage (adds the motor's constants).

    Returns
    -------
    tuple of (Params, Motor or None)
        The plant and the motor.
    """
    p = Params(**{k: v[k] for k in MECHANICAL})
    return p, (Motor(**{k: v[k] for k in MOTOR_NAMES}) if motor else None)


def physical(v: dict[str, float], pendulum: str, motor: bool) -> np.ndarray:
    """q (see the module doc) from parameter values ``v``.

    Parameters
    ----------
    v : dict of str to float
        Parameter values by name (M m b l I g c, and R Kt Ke N r with a motor), SI units.
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod`` (whether I is tied to m and l).
    motor : bool
        Whether the input is a motor voltage (adds the motor's constants).

    Returns
    -------
    ndarray
        q = [M + m [kg], m l [kg m], I + m l^2 [kg m^2], b [N s/m], c [N m s/rad]] and the motor's
        force gain [N/V].
    """
    I = RHO[pendulum] * v["m"] * v["l"] ** 2 if pendulum in RHO else v["I"]
    q = [v["M"] + v["m"], v["m"] * v["l"], I + v["m"] * v["l"] ** 2, v["b"], v["c"]]
    if motor:
        a = v["N"] * v["Kt"] / (v["R"] * v["r"])
        q[3] += a * v["N"] * v["Ke"] / v["r"]
        q.append(a)
    return np.array(q)


def physical_jacobian(v: dict[str, float], free: tuple[str, ...], pendulum: str, motor: bool) -> np.ndarray:
    """dq/dp (len(q), len(free)), exact.

    Parameters
    ----------
    v : dict of str to float
        Parameter values by name (M m b l I g c, and R Kt Ke N r with a motor), SI units.
    free : tuple of str
        The parameters p being fitted.
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod`` (whether I is tied to m and l).
    motor : bool
        Whether the input is a motor voltage (adds the motor's constants).

    Returns
    -------
    ndarray, shape (len(q), len(free))
        The Jacobian.
    """
    m, l = v["m"], v["l"]
    rho = RHO.get(pendulum)
    nq = 6 if motor else 5
    D = np.zeros((nq, len(free)))
    if motor:
        a = v["N"] * v["Kt"] / (v["R"] * v["r"])
        beta = a * v["N"] * v["Ke"] / v["r"]
        # log-derivatives of a = N Kt/(R r) and beta = N^2 Kt Ke/(R r^2)
        da = {"N": 1, "Kt": 1, "R": -1, "r": -1}
        dbeta = {"N": 2, "Kt": 1, "Ke": 1, "R": -1, "r": -2}
    for j, name in enumerate(free):
        if name == "M":
            D[0, j] = 1.0
        elif name == "m":
            D[0, j] = 1.0
            D[1, j] = l
            D[2, j] = (1.0 + (rho or 0.0)) * l * l
        elif name == "l":
            D[1, j] = m
            D[2, j] = 2.0 * (1.0 + (rho or 0.0)) * m * l
        elif name == "I":
            if rho is not None:
                raise IdentifiabilityError(f"--pendulum {pendulum} sets I from m and l; I cannot be fitted")
            D[2, j] = 1.0
        elif name == "b":
            D[3, j] = 1.0
        elif name == "c":
            D[4, j] = 1.0
        elif motor and name in MOTOR_NAMES:
            D[3, j] = dbeta.get(name, 0) * beta / v[name]
            D[5, j] = da.get(name, 0) * a / v[name]
        else:
            raise IdentifiabilityError(f"cannot fit {name!r}; fittable: {', '.join(FITTABLE)}")
    return D


def plant_row(q: np.ndarray, g: float) -> tuple[np.ndarray, float]:
    """A stepper parameter row [M, m, b, l, I, g, c] with the physical arguments
    q (l = 1, so m = m l and I = (I + m l^2) - m l) and the input gain.

    Parameters
    ----------
    q : ndarray
        The physical arguments (:func:`physical`).
    g : float
        Gravitational acceleration [m/s^2].

    Returns
    -------
    row : ndarray, shape (7,)
        The stepper row (a plant with the same dynamics, not the same M, m, l, I).
    gain : float
        The input gain (1 for a force input, [N/V] for a voltage).
    """
    Mt, ml, J, b, c = q[:5]
    gain = q[5] if q.shape[0] > 5 else 1.0
    return np.array([Mt - ml, ml, b, 1.0, J - ml, g, c]), float(gain)
