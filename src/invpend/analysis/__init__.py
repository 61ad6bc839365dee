"""Stability, controllability, observability and time-response metrics.

No plotting here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import control

#: real parts within this of zero count as on the imaginary axis
AXIS_TOL = 1e-12


def stability(poles, *, tol: float = AXIS_TOL) -> str:
    """``"stable"`` (all Re < 0), ``"marginally stable"`` (simple poles on the
    imaginary axis, none to the right) or ``"unstable"``.

    Parameters
    ----------
    poles : array_like of complex
        Continuous-time poles [1/s].
    tol : float
        Real parts within ``tol`` times max(1, largest ``|pole|``) of zero count as on the
        imaginary axis.

    Returns
    -------
    str
        The verdict.
    """
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    if poles.size == 0:
        return "stable"
    scale = max(1.0, float(np.max(np.abs(poles))))
    re = poles.real
    if np.any(re > tol * scale):
        return "unstable"
    on_axis = poles[np.abs(re) <= tol * scale]
    if on_axis.size == 0:
        return "stable"
    for i, p in enumerate(on_axis):
        others = np.delete(on_axis, i)
        if np.any(np.abs(others - p) <= 1e-6 * scale):
            return "unstable"  # repeated pole on the axis: t^k growth
    return "marginally stable"


def is_hurwitz(poles, *, tol: float = AXIS_TOL) -> bool:
    """True if every pole lies strictly in the left half plane (:func:`stability` is ``"stable"``).

    Parameters
    ----------
    poles : array_like of complex
        Continuous-time poles [1/s].
    tol : float
        Relative tolerance of the imaginary axis, as in :func:`stability`.

    Returns
    -------
    bool
        Whether the poles are Hurwitz.
    """
    return stability(poles, tol=tol) == "stable"


@dataclasses.dataclass(frozen=True)
class Structure:
    """Open-loop structure of a state-space model (what :func:`structure` returns).

    Parameters
    ----------
    poles : ndarray of complex
        Eigenvalues of A [1/s], sorted.
    stability : str
        :func:`stability` of the poles.
    controllability_rank : int
        Rank of [B, AB, ..., A^(n-1) B].
    observability_rank : int
        Rank of [C; CA; ...; CA^(n-1)].
    n_states : int
        Number of states n.
    """

    poles: np.ndarray
    stability: str
    controllability_rank: int
    observability_rank: int
    n_states: int

    @property
    def controllable(self) -> bool:
        """True if the controllability matrix has full rank n."""
        return self.controllability_rank == self.n_states

    @property
    def observable(self) -> bool:
        """True if the observability matrix has full rank n."""
        return self.observability_rank == self.n_states


def _krylov(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """[B, AB, ..., A^(n-1) B]: ``control.ctrb(A, B)``, and ``control.obsv(A, C)`` transposed
    for (A', C')."""
    blocks = [B]
    for _ in range(A.shape[0] - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


def structure(sys: control.StateSpace) -> Structure:
    """Poles, stability verdict and the ranks of the controllability and
    observability matrices.

    Parameters
    ----------
    sys : control.StateSpace
        A continuous-time state-space model.

    Returns
    -------
    Structure
        Its open-loop structure.
    """
    A, B, C = (np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C))
    poles = np.sort_complex(np.linalg.eigvals(A))
    return Structure(
        poles=poles,
        stability=stability(poles),
        controllability_rank=int(np.linalg.matrix_rank(_krylov(A, B))),
        observability_rank=int(np.linalg.matrix_rank(_krylov(A.T, C.T))),
        n_states=A.shape[0],
    )


@dataclasses.dataclass(frozen=True)
class Mode:
    """One eigenvalue of a realization and whether the inputs reach it and
    the outputs see it (PBH rank tests).

    Parameters
    ----------
    pole : complex
        The eigenvalue lambda [1/s].
    controllable : bool
        rank [A - lambda I, B] = n.
    observable : bool
        rank [A - lambda I; C] = n.
    vector : ndarray
        The right eigenvector (unit norm, in the model's state order).
    """

    pole: complex
    controllable: bool
    observable: bool
    vector: np.ndarray


def modes(sys: control.StateSpace, *, tol: float = 1e-8) -> list[Mode]:
    """Every eigenvalue of ``sys.A`` with its PBH controllability and
    observability (rank of [A - lambda I, B] and [A - lambda I; C]).

    Parameters
    ----------
    sys : control.StateSpace
        A state-space model.
    tol : float
        Relative rank tolerance, scaled by max(1, ``|lambda|``).

    Returns
    -------
    list of Mode
        The modes, sorted by real then imaginary part.
    """
    A, B, C = (np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C))
    n = A.shape[0]
    w, V = np.linalg.eig(A)
    out = []
    for lam, v in zip(w, V.T):
        shifted = A - lam * np.eye(n)
        ctrb = np.linalg.matrix_rank(np.hstack([shifted, B]), tol=tol * max(1.0, abs(lam))) == n
        obsv = np.linalg.matrix_rank(np.vstack([shifted, C]), tol=tol * max(1.0, abs(lam))) == n
        out.append(Mode(complex(lam), bool(ctrb), bool(obsv), v))
    return sorted(out, key=lambda m: (m.pole.real, m.pole.imag))


@dataclasses.dataclass(frozen=True)
class Metrics:
    """Metrics of one response signal.  ``None`` where a metric is undefined
    (``note`` says why).

    Parameters
    ----------
    rise_time : float or None
        10-90 % rise time [s].
    settling_time : float or None
        2 % (or the chosen band) settling time [s].
    overshoot : float or None
        Overshoot [%] of the final value.
    peak : float
        Largest ``|y|``, in the signal's unit.
    peak_time : float
        Time of the peak [s].
    steady_state : float or None
        The final value the metrics refer to, in the signal's unit.
    note : str
        Why a metric is None, or empty.
    """

    rise_time: float | None
    settling_time: float | None
    overshoot: float | None
    peak: float
    peak_time: float
    steady_state: float | None
    note: str = ""

    def as_dict(self) -> dict:
        """The metrics as a mapping of field name to value (times [s], overshoot [%])."""
        return dataclasses.asdict(self)


def _settling_time(t: np.ndarray, y: np.ndarray, final: float, band: float) -> float | None:
    outside = np.flatnonzero(np.abs(y - final) > band)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return None  # not settled within the window
    return float(t[outside[-1] + 1])


def response_metrics(t, y, *, kind: str, steady_state: float | None, threshold: float = 0.02) -> Metrics:
    """Metrics of a step or impulse response.

    Parameters
    ----------
    t, y : array_like
        Time [s] and the signal.
    kind : {"step", "impulse"}
        Which response ``y`` is.
    steady_state : float or None
        The true final value (e.g. the DC gain for a stable step response, 0
        for the impulse response of a stable strictly proper system), or None
        if the response does not settle (unstable or marginally stable system).
    threshold : float
        Settling band, as a fraction (2 %).

    Returns
    -------
    Metrics
        The metrics; None where undefined, with the reason in ``note``.

    Notes
    -----
    Where the final value is non-zero, rise time (10-90 %), settling time,
    overshoot (%), peak and peak time are python-control's ``step_info``
    definitions, computed by ``step_info`` itself.  Where the final value is 0
    (an impulse response, or an output that returns to zero) rise time and
    overshoot are undefined; settling time is then when ``|y|`` stays within
    ``threshold`` of its peak ``|y|``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    ipeak = int(np.argmax(np.abs(y)))
    peak, peak_time = float(np.abs(y[ipeak])), float(t[ipeak])
    if steady_state is None:
        return Metrics(None, None, None, peak, peak_time, None, "does not settle (not asymptotically stable)")
    final = float(steady_state)
    if kind == "step" and abs(final) > 1e-9 * max(1.0, peak):
        levels = [f"{frac:.0%}" for frac in (0.1, 0.9) if not np.any(np.sign(final) * (y - frac * final) >= 0)]
        if levels:  # step_info needs both rise-time levels crossed (it fails with an IndexError otherwise)
            return Metrics(
                rise_time=None,
                settling_time=None,
                overshoot=None,
                peak=peak,
                peak_time=peak_time,
                steady_state=final,
                note=f"not reached: the response does not reach {levels[-1]} of the final value {final:g} "
                f"by t = {t[-1]:g} s (rise time, settling time and overshoot undefined)",
            )
        import control

        info = control.step_info(y, timepts=t, final_output=final, SettlingTimeThreshold=threshold)
        settling = info["SettlingTime"]
        settled = _settling_time(t, y, final, threshold * abs(final)) is not None
        return Metrics(
            rise_time=_finite(info["RiseTime"]),
            settling_time=_finite(settling) if settled else None,
            overshoot=_finite(info["Overshoot"]),
            peak=float(info["Peak"]),
            peak_time=float(info["PeakTime"]),
            steady_state=final,
            note="" if settled else f"not within {threshold:.0%} of the final value by t = {t[-1]:g} s",
        )
    settling = _settling_time(t, y, final, threshold * peak) if peak > 0 else float(t[0])
    note = "final value 0: rise time and overshoot undefined; settling band is " + f"{threshold:.0%} of the peak"
    if settling is None:
        note += f"; not settled by t = {t[-1]:g} s"
    return Metrics(None, settling, None, peak, peak_time, final, note)


def _finite(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None
