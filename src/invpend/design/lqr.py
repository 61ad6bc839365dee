"""Continuous-time LQR: u = -K x minimising the integral of x'Qx + u'Ru."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..analysis import is_hurwitz
from ..errors import DesignError
from ..models.linear import Matrices

if TYPE_CHECKING:
    import control

#: relative tolerance for the symmetry and semidefiniteness checks
WEIGHT_RTOL = 1e-10


@dataclasses.dataclass(frozen=True)
class LQRDesign:
    """An LQR design and its closed loop.

    Attributes
    ----------
    plant : control.StateSpace or invpend.models.linear.Matrices
        The linear plant designed for.
    Q, R : ndarray
        Weights.
    K : ndarray, shape (inputs, states)
        Gain for u = -K x; on the problem4 state and force input its entries are in
        [N/rad, N s/rad, N/m, N s/m].
    S : ndarray
        Stabilising solution of the Riccati equation
        A'S + SA - S B R^-1 B' S + Q = 0.
    closed_loop_poles : ndarray
        Eigenvalues of A - B K [1/s].
    """

    plant: control.StateSpace | Matrices
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    S: np.ndarray
    closed_loop_poles: np.ndarray

    def closed_loop(self, *, all_states: bool = False) -> control.StateSpace:
        """ss(A - BK, B, C, D), as the seed's MATLAB builds ``Gclose``; with
        ``all_states`` the outputs are the states instead.

        Parameters
        ----------
        all_states : bool
            Output every state (C = I) instead of the plant's outputs.

        Returns
        -------
        control.StateSpace
            The closed loop, input the plant's (a reference added to -K x).
        """
        import control

        p = self.plant
        A = np.asarray(p.A) - np.asarray(p.B) @ self.K
        if all_states:
            n = A.shape[0]
            return control.ss(
                A,
                p.B,
                np.eye(n),
                np.zeros((n, p.ninputs)),
                states=p.state_labels,
                inputs=p.input_labels,
                outputs=p.state_labels,
                name="lqr_closed_loop_states",
            )
        return control.ss(
            A,
            p.B,
            p.C,
            p.D,
            states=p.state_labels,
            inputs=p.input_labels,
            outputs=p.output_labels,
            name="lqr_closed_loop",
        )


def check_weight(name: str, W, n: int, *, definite: bool) -> np.ndarray:
    """Validate a weight matrix: n x n, finite, symmetric, PSD (or PD).

    Parameters
    ----------
    name : str
        The matrix's name, for error messages (``"Q"``, ``"R"``).
    W : array_like
        The matrix (a scalar is a 1 x 1 matrix).
    n : int
        Its required size.
    definite : bool
        Require positive definite (R) rather than semidefinite (Q).

    Returns
    -------
    ndarray, shape (n, n)
        The matrix as floats.

    Raises
    ------
    DesignError
        Naming what is wrong.
    """
    try:
        W = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise DesignError(f"{name} must be a matrix of numbers") from None
    if W.ndim == 0:
        W = W.reshape(1, 1)
    if W.shape != (n, n):
        raise DesignError(f"{name} must be {n}x{n}, got shape {'x'.join(map(str, W.shape))}")
    if not np.all(np.isfinite(W)):
        raise DesignError(f"{name} contains a non-finite entry")
    scale = max(1.0, float(np.max(np.abs(W))))
    if np.max(np.abs(W - W.T)) > WEIGHT_RTOL * scale:
        raise DesignError(f"{name} must be symmetric")
    low = float(np.min(np.linalg.eigvalsh(W)))
    if definite and low <= 0:
        raise DesignError(f"{name} must be positive definite (smallest eigenvalue {low:.3g})")
    if not definite and low < -WEIGHT_RTOL * scale:
        raise DesignError(f"{name} must be positive semidefinite (smallest eigenvalue {low:.3g})")
    return W


def lqr(plant: control.StateSpace | Matrices, *, Q=None, R=None) -> LQRDesign:
    """LQR design for ``plant`` (defaults Q = I, R = I, as seed 001).

    The stabilising solution S of A'S + SA - S B R^-1 B' S + Q = 0 comes from
    ``scipy.linalg.solve_continuous_are`` and K = R^-1 B' S: the same equations
    ``control.lqr`` solves (the tests hold the two together), without importing
    python-control.

    Parameters
    ----------
    plant : control.StateSpace or invpend.models.linear.Matrices
        The linear plant.
    Q : array_like, shape (n, n), optional
        State weight, symmetric positive semidefinite.
    R : array_like, shape (m, m), optional
        Input weight, symmetric positive definite.

    Returns
    -------
    LQRDesign
        K, S and the closed-loop poles.

    Raises
    ------
    DesignError
        Bad weights, or no stabilising solution ((A, B) not stabilisable or
        (Q, A) not detectable).
    """
    n, m = plant.nstates, plant.ninputs
    Q = np.eye(n) if Q is None else check_weight("Q", Q, n, definite=False)
    R = np.eye(m) if R is None else check_weight("R", R, m, definite=True)
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    from scipy.linalg import solve_continuous_are

    try:
        S = solve_continuous_are(A, B, Q, R)
        K = np.linalg.solve(R, B.T @ S)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(
            f"LQR has no stabilising solution for these weights ({exc}); "
            "check that (A, B) is stabilisable and (Q, A) detectable"
        ) from None
    K = np.asarray(K, dtype=float)
    poles = np.sort_complex(np.linalg.eigvals(A - B @ K))
    if not is_hurwitz(poles):
        raise DesignError(
            "LQR gives no stabilising gain for these weights (closed-loop pole with Re >= 0); "
            "(Q, A) must be detectable: weight every unstable or marginal mode"
        )
    return LQRDesign(plant, Q, R, K, np.asarray(S, dtype=float), poles)
