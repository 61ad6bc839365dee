"""State estimation from the measured outputs, and pole placement.

Problem 4 measures y = [theta, x] only (C of seed 001), while its LQR feeds
back all four states.  An observer rebuilds the state:

    xhat' = A xhat + B u + L (y - C xhat)

with L from pole placement (the eigenvalues of A - L C where asked) or from
the steady-state Kalman filter (python-control ``lqe``) for process noise
covariance Qn (on the states, or through G) and measurement noise covariance Rn.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..errors import DesignError
from .lqr import check_weight

if TYPE_CHECKING:
    import control


@dataclasses.dataclass(frozen=True)
class Observer:
    """An observer gain L and the estimator's poles (eigenvalues of A - L C).

    ``P`` is the Kalman filter's error covariance (None for pole placement).

    Parameters
    ----------
    kind : str
        ``placement`` or ``kalman``.
    L : ndarray, shape (n, q)
        Observer gain, in the units of state over output (e.g. [1/s] from theta [rad] to
        theta [rad]).
    poles : ndarray of complex
        Eigenvalues of A - L C [1/s], sorted.
    P : ndarray, shape (n, n), optional
        Steady-state error covariance of the Kalman filter, in the states' units squared.
    """

    kind: str
    L: np.ndarray
    poles: np.ndarray
    P: np.ndarray | None = None


def _poles(poles, n: int, what: str) -> np.ndarray:
    try:
        p = np.asarray(poles, dtype=complex).reshape(-1)
    except (TypeError, ValueError):
        raise DesignError(f"{what} poles must be numbers") from None
    if p.size != n:
        raise DesignError(f"{what} needs {n} poles, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise DesignError(f"{what} poles must be finite")
    for v in p[np.abs(p.imag) > 0]:
        if not np.any(np.isclose(p, np.conj(v))):
            raise DesignError(f"{what} poles must come in complex-conjugate pairs ({v} has no partner)")
    return p


def place_state_feedback(plant: control.StateSpace, poles) -> np.ndarray:
    """K with eig(A - B K) = ``poles`` (python-control ``place``).

    Parameters
    ----------
    plant : control.StateSpace
        The linear plant (A, B, C).
    poles : array_like of complex
        The n closed-loop poles [1/s], complex ones in conjugate pairs.

    Returns
    -------
    ndarray, shape (m, n)
        The gain for u = -K x.
    """
    import control

    A, B = np.asarray(plant.A), np.asarray(plant.B)
    p = _poles(poles, A.shape[0], "state feedback")
    try:
        return np.atleast_2d(control.place(A, B, p))
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"pole placement failed: {exc}") from None


def place_observer(plant: control.StateSpace, poles) -> Observer:
    """L with eig(A - L C) = ``poles`` (by duality: place on A', C').

    Parameters
    ----------
    plant : control.StateSpace
        The linear plant (A, B, C).
    poles : array_like of complex
        The n observer poles [1/s], complex ones in conjugate pairs.

    Returns
    -------
    Observer
        The gain and the poles obtained.
    """
    import control

    A, C = np.asarray(plant.A), np.asarray(plant.C)
    p = _poles(poles, A.shape[0], "the observer")
    try:
        L = np.asarray(control.place(A.T, C.T, p)).T
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"observer pole placement failed: {exc}") from None
    return Observer("placement", L, np.sort_complex(np.linalg.eigvals(A - L @ C)))


def kalman(plant: control.StateSpace, Qn, Rn, G=None) -> Observer:
    """Steady-state Kalman filter: process noise w (covariance Qn, entering as
    G w; G = I by default) and measurement noise v (covariance Rn).

    Parameters
    ----------
    plant : control.StateSpace
        The linear plant (A, B, C).
    Qn : array_like
        Process noise intensity (the covariance of continuous white noise), symmetric PSD, size of
        G's columns.
    Rn : array_like, shape (q, q)
        Measurement noise intensity, symmetric PD (for theta [rad] and x [m]: [rad^2 s], [m^2 s]).
    G : array_like, shape (n, k), optional
        How the process noise enters the state derivative; I by default.

    Returns
    -------
    Observer
        L, the poles of A - L C and the error covariance P (python-control ``lqe``).
    """
    import control

    A, C = np.asarray(plant.A), np.asarray(plant.C)
    n, p = A.shape[0], C.shape[0]
    G = np.eye(n) if G is None else np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[0] != n:
        raise DesignError(f"G must have {n} rows")
    Qn = check_weight("Qn", Qn, G.shape[1], definite=False)
    Rn = check_weight("Rn", Rn, p, definite=True)
    try:
        L, P, E = control.lqe(A, G, C, Qn, Rn)
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise DesignError(f"the Kalman filter has no stabilising solution ({exc})") from None
    return Observer("kalman", np.asarray(L), np.sort_complex(np.asarray(E)), np.asarray(P))
