"""Digital control: zero-order-hold discretisation, discrete LQR and
observers, and the sample time at which a given design stops stabilising.

The sampled-data loop (continuous plant, controller sampling at Ts and
holding its output) is, at the sample instants, the discrete system
Phi = e^{A Ts}, Gamma = int_0^Ts e^{A s} ds B.  With state feedback K it is
stable iff the spectral radius of Phi - Gamma K is below 1; with one sample of
computation delay the state is [z[k], u[k-1]] and the matrix is
[[Phi, Gamma], [-K, 0]].
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DesignError
from .estimation import place_observer
from .lqr import check_weight

if TYPE_CHECKING:
    import control


def discretize(plant: control.StateSpace, Ts: float) -> control.StateSpace:
    """Zero-order-hold discretisation (python-control ``c2d``).

    Parameters
    ----------
    plant : control.StateSpace
        The continuous-time plant.
    Ts : float
        Sample time [s], > 0.

    Returns
    -------
    control.StateSpace
        The discrete plant Phi, Gamma, C, D with sample time ``Ts``.
    """
    if not np.isfinite(Ts) or Ts <= 0:
        raise DesignError(f"the sample time must be > 0, got {Ts!r}")
    import control

    return control.c2d(plant, Ts, method="zoh")


@dataclasses.dataclass(frozen=True)
class DiscreteLQR:
    """A discrete LQR design on the zero-order-hold model (what :func:`dlqr` returns).

    Parameters
    ----------
    Ts : float
        Sample time [s].
    K : ndarray, shape (m, n)
        Gain of u[k] = -K z[k].
    S : ndarray, shape (n, n)
        Solution of the discrete Riccati equation.
    closed_loop_poles : ndarray of complex
        Eigenvalues of Phi - Gamma K (z-plane, dimensionless), sorted.
    """

    Ts: float
    K: np.ndarray
    S: np.ndarray
    closed_loop_poles: np.ndarray


def dlqr(plant: control.StateSpace, Ts: float, *, Q=None, R=None) -> DiscreteLQR:
    """Discrete LQR on the ZOH model: minimises sum z'Qz + u'Ru over samples.

    Parameters
    ----------
    plant : control.StateSpace
        The continuous-time plant.
    Ts : float
        Sample time [s].
    Q : array_like, shape (n, n), optional
        State weight, symmetric PSD; I by default.
    R : array_like, shape (m, m), optional
        Input weight, symmetric PD; I by default.

    Returns
    -------
    DiscreteLQR
        The gain, the Riccati solution and the z-plane poles.
    """
    import control

    d = discretize(plant, Ts)
    n, m = plant.nstates, plant.ninputs
    Q = np.eye(n) if Q is None else check_weight("Q", Q, n, definite=False)
    R = np.eye(m) if R is None else check_weight("R", R, m, definite=True)
    try:
        K, S, E = control.dlqr(np.asarray(d.A), np.asarray(d.B), Q, R)
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise DesignError(f"discrete LQR has no stabilising solution ({exc})") from None
    poles = np.linalg.eigvals(np.asarray(d.A) - np.asarray(d.B) @ K)
    if np.max(np.abs(poles)) >= 1:
        raise DesignError("discrete LQR gives no stabilising gain for these weights")
    return DiscreteLQR(Ts, np.asarray(K), np.asarray(S), np.sort_complex(poles))


def discrete_kalman(plant_d: control.StateSpace, Qn, Rn) -> tuple[np.ndarray, np.ndarray]:
    """Predictive steady-state Kalman gain L for x[k+1] = Phi x + Gamma u + w,
    y = C x + v (covariances Qn, Rn): L = Phi P C' (C P C' + Rn)^-1 with P from
    the discrete Riccati equation (python-control ``dlqe``, whose gain is this
    predictor form).

    Parameters
    ----------
    plant_d : control.StateSpace
        The discrete plant (:func:`discretize`).
    Qn : array_like, shape (n, n)
        Process noise covariance per sample, symmetric PSD.
    Rn : array_like, shape (q, q)
        Measurement noise covariance, symmetric PD, in the outputs' units squared.

    Returns
    -------
    L : ndarray, shape (n, q)
        The predictor gain.
    poles : ndarray of complex
        Eigenvalues of Phi - L C (z-plane), sorted.
    """
    import control

    Phi, C = np.asarray(plant_d.A), np.asarray(plant_d.C)
    n, p = Phi.shape[0], C.shape[0]
    Qn = check_weight("Qn", Qn, n, definite=False)
    Rn = check_weight("Rn", Rn, p, definite=True)
    try:
        Lf, P, E = control.dlqe(Phi, np.eye(n), C, Qn, Rn)
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise DesignError(f"the discrete Kalman filter has no stabilising solution ({exc})") from None
    L = np.asarray(Lf)
    return L, np.sort_complex(np.linalg.eigvals(Phi - L @ C))


def place_discrete_observer(plant_d: control.StateSpace, poles_z) -> tuple[np.ndarray, np.ndarray]:
    """L with eig(Phi - L C) = ``poles_z`` (z-plane): the same duality as the
    continuous observer, on the discrete model's Phi.

    Parameters
    ----------
    plant_d : control.StateSpace
        The discrete plant (:func:`discretize`).
    poles_z : array_like of complex
        The n observer poles in the z-plane (inside the unit circle to be stable).

    Returns
    -------
    L : ndarray, shape (n, q)
        The gain.
    poles : ndarray of complex
        The eigenvalues of Phi - L C obtained, sorted.
    """
    ob = place_observer(plant_d, poles_z)
    return ob.L, ob.poles


def sampled_radius(plant: control.StateSpace, K, Ts: float, *, delay: bool = False) -> float:
    """Spectral radius of the sampled-data loop with state feedback K at Ts.

    Parameters
    ----------
    plant : control.StateSpace
        The continuous-time plant.
    K : array_like, shape (1, n)
        State-feedback gain of u = -K z.
    Ts : float
        Sample time [s].
    delay : bool
        One sample of computation delay (u[k] applied at k + 1).

    Returns
    -------
    float
        The largest eigenvalue magnitude; the loop is stable below 1.
    """
    d = discretize(plant, Ts)
    Phi, Gam = np.asarray(d.A), np.asarray(d.B)
    K = np.asarray(K, dtype=float).reshape(1, -1)
    if delay:
        n = Phi.shape[0]
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = Phi
        M[:n, n:] = Gam
        M[n, :n] = -K
        return float(np.max(np.abs(np.linalg.eigvals(M))))
    return float(np.max(np.abs(np.linalg.eigvals(Phi - Gam @ K))))


def max_sample_time(
    plant: control.StateSpace, K, *, delay: bool = False, ts_min: float = 1e-4, ts_max: float = 2.0, rtol: float = 1e-6
) -> float:
    """The smallest Ts at which the sampled-data loop with gain K stops being
    stable (spectral radius reaches 1): every Ts below it stabilises.

    Scans a geometric grid from ``ts_min`` and refines the first crossing by
    bisection.  Raises if the loop is unstable already at ``ts_min`` or still
    stable at ``ts_max``.

    Parameters
    ----------
    plant : control.StateSpace
        The continuous-time plant.
    K : array_like, shape (1, n)
        State-feedback gain of u = -K z.
    delay : bool
        One sample of computation delay.
    ts_min, ts_max : float
        The range of sample times searched [s].
    rtol : float
        Relative width of the final bisection bracket.

    Returns
    -------
    float
        The critical sample time [s].

    Raises
    ------
    DesignError
        If the loop is unstable at ``ts_min`` or still stable at ``ts_max``.
    """
    grid = np.geomspace(ts_min, ts_max, 400)
    radii = [sampled_radius(plant, K, t, delay=delay) for t in grid[:1]]
    if radii[0] >= 1:
        raise DesignError(f"the loop is not stable even at Ts = {ts_min:g} s")
    lo = grid[0]
    for t in grid[1:]:
        if sampled_radius(plant, K, t, delay=delay) >= 1:
            hi = t
            break
        lo = t
    else:
        raise DesignError(f"the loop is still stable at Ts = {ts_max:g} s")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if sampled_radius(plant, K, mid, delay=delay) < 1:
            lo = mid
        else:
            hi = mid
    return float(hi)
