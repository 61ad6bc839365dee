"""Cart-position tracking: the precompensator Nbar and integral action.

Problem 4's MATLAB applies the step input straight to u (u = -K x + r): its
cart ends at x = -1 m for a unit step, the wrong place and the wrong sign.
Two fixes:

* a precompensator, u = -K z + Nbar r with Nbar = -1 / (C_x (A - B K)^-1 B),
  the steady-state inverse of the closed loop from r to x (exact for the
  design model, off when the plant differs or a constant force acts);
* integral action, an extra state q' = x - r weighted in an augmented LQR
  (the cart then reaches r whatever the constant disturbance or model error).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DesignError
from .lqr import check_weight, lqr

if TYPE_CHECKING:
    import control


def nbar(plant: control.StateSpace, K, output: str = "x") -> float:
    """Nbar = -1 / (C_x (A - B K)^-1 B) for the output ``output``.

    Parameters
    ----------
    plant : control.StateSpace
        The linear plant, with named states.
    K : array_like, shape (1, n)
        The state-feedback gain of u = -K z.
    output : str
        The state to track (the cart position ``x`` [m]).

    Returns
    -------
    float
        Nbar [N/m] for a force input and the cart position: u = -K z + Nbar r.
    """
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    K = np.asarray(K, dtype=float).reshape(1, -1)
    states = list(plant.state_labels)
    if output not in states:
        raise DesignError(f"Nbar needs a state named {output!r}")
    c = np.zeros((1, len(states)))
    c[0, states.index(output)] = 1.0
    dc = float(-(c @ np.linalg.solve(A - B @ K, B))[0, 0])
    if abs(dc) < 1e-12:
        raise DesignError("the closed loop has no steady-state gain from u to x: Nbar is undefined")
    return 1.0 / dc


@dataclasses.dataclass(frozen=True)
class IntegralLQR:
    """Augmented LQR with q' = x - r: u = -K z - ki q.

    Parameters
    ----------
    K : ndarray, shape (1, n)
        Gain on the plant state z.
    ki : float
        Gain on the integral q of the cart position error [N/(m s)].
    closed_loop_poles : ndarray of complex
        Poles of the augmented closed loop [1/s].
    Q : ndarray, shape (n + 1, n + 1)
        The augmented state weight (``qi`` last).
    R : ndarray
        Input weight.
    """

    K: np.ndarray
    ki: float
    closed_loop_poles: np.ndarray
    Q: np.ndarray
    R: np.ndarray


def integral_lqr(plant: control.StateSpace, *, Q=None, R=None, qi: float = 1.0) -> IntegralLQR:
    """LQR on [z, q] with q' = x - r; ``qi`` weights q (Q weights z).

    Parameters
    ----------
    plant : control.StateSpace
        The linear plant, with a state named ``x``.
    Q : array_like, shape (n, n), optional
        Weight of the plant state; I by default.
    R : array_like, optional
        Input weight; I by default.
    qi : float
        Weight of the integral state q, > 0.

    Returns
    -------
    IntegralLQR
        The gains and the augmented closed-loop poles.
    """
    import control

    states = list(plant.state_labels)
    if "x" not in states:
        raise DesignError("integral action needs a state named 'x'")
    n = len(states)
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    Q = np.eye(n) if Q is None else check_weight("Q", Q, n, definite=False)
    if not np.isfinite(qi) or qi <= 0:
        raise DesignError(f"the integral weight qi must be > 0, got {qi!r}")
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, states.index("x")] = 1.0
    Ba = np.vstack([B, np.zeros((1, B.shape[1]))])
    Qa = np.zeros((n + 1, n + 1))
    Qa[:n, :n] = Q
    Qa[n, n] = qi
    aug = control.ss(Aa, Ba, np.eye(n + 1), np.zeros((n + 1, 1)), states=[*states, "int_e_x"])
    d = lqr(aug, Q=Qa, R=R)
    return IntegralLQR(d.K[0, :n].copy(), float(d.K[0, n]), d.closed_loop_poles, Qa, d.R)
