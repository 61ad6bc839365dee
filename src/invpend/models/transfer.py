"""Transfer functions of linear models: the unreduced form and the minimal one.

python-control (without slycot) converts through scipy, which leaves
round-off of order 1e-16 in coefficients that are exactly zero; coefficients
below 1e-12 of the largest one are removed as round-off, and the common
factor s^k (seed 000 eq. 8's s in numerator and denominator) is cancelled
exactly before any other cancellation.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import control

#: coefficients smaller than this times the polynomial's largest one are round-off
COEFF_RTOL = 1e-12


def _trim(poly: np.ndarray, scale: float, rtol: float = COEFF_RTOL) -> np.ndarray:
    poly = np.atleast_1d(np.asarray(poly, dtype=float)).copy()
    poly[np.abs(poly) <= rtol * scale] = 0.0
    nz = np.flatnonzero(poly)
    return poly[nz[0] :] if nz.size else np.zeros(1)


def polys(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of a SISO transfer function, highest power first.

    Parameters
    ----------
    tf : control.TransferFunction
        A SISO transfer function.

    Returns
    -------
    num, den : ndarray
        The coefficients.
    """
    return np.asarray(tf.num[0][0], dtype=float), np.asarray(tf.den[0][0], dtype=float)


def _make(num, den, like: control.TransferFunction | None = None, name=None) -> control.TransferFunction:
    import control

    kwargs = {}
    if like is not None:
        kwargs = dict(inputs=like.input_labels, outputs=like.output_labels)
    return control.tf(num, den, name=name, **kwargs)


def clean(tf: control.TransferFunction, *, monic: bool = True) -> control.TransferFunction:
    """Remove round-off coefficients; optionally scale to a monic denominator.

    Parameters
    ----------
    tf : control.TransferFunction
        A SISO transfer function.
    monic : bool
        Scale numerator and denominator so that the denominator's leading coefficient is 1.

    Returns
    -------
    control.TransferFunction
        The cleaned transfer function.
    """
    num, den = polys(tf)
    # scipy forms the numerator as a difference of characteristic polynomials, so
    # its round-off is relative to the larger of the two polynomials
    big_den = float(np.max(np.abs(den)))
    num = _trim(num, max(big_den, float(np.max(np.abs(num)))))
    den = _trim(den, big_den)
    if monic:
        num, den = num / den[0], den / den[0]
    return _make(num, den, tf)


def minimal(tf: control.TransferFunction, *, tol: float = 1e-9) -> control.TransferFunction:
    """The minimal (coprime) form: common s^k cancelled exactly, then other
    common pole-zero pairs closer than ``tol`` (python-control ``minreal``).

    ``tol`` is small so that a pole near, but not at, a zero is kept: with
    PID gain Ki = 0.979999 (just below b g) T1 has a real pole at +1.2e-8
    next to P_pend's zero at 0, and it must not be cancelled away.

    Parameters
    ----------
    tf : control.TransferFunction
        A SISO transfer function.
    tol : float
        Distance below which a pole and a zero cancel (``minreal``'s tolerance).

    Returns
    -------
    control.TransferFunction
        The minimal form, cleaned and monic.
    """
    import control

    num, den = polys(clean(tf, monic=False))
    while num.size > 1 and den.size > 1 and num[-1] == 0.0 and den[-1] == 0.0:
        num, den = num[:-1], den[:-1]
    reduced = control.minreal(_make(num, den, tf), tol=tol, verbose=False)
    return clean(_make(*polys(reduced), tf))


def siso(sys: control.StateSpace, output: str | int, input: str | int = 0) -> control.TransferFunction:
    """The unreduced transfer function output/input of a state-space model.

    Its denominator is det(sI - A), the form MATLAB's ``tf(ss)`` prints.

    Parameters
    ----------
    sys : control.StateSpace
        The model.
    output : str or int
        Output name or index.
    input : str or int
        Input name or index.

    Returns
    -------
    control.TransferFunction
        output/input, in the signals' units (e.g. [rad/N] for theta/F).
    """
    import control

    sub = sys[output, input] if isinstance(output, str) else sys[output, input]
    return clean(control.ss2tf(sub))


@dataclasses.dataclass(frozen=True)
class Channel:
    """One input-output channel: unreduced and minimal forms with poles and zeros.

    Parameters
    ----------
    output, input : str
        The channel's output and input names.
    unreduced : control.TransferFunction
        Denominator det(sI - A), as MATLAB prints it.
    minimal : control.TransferFunction
        The coprime form (:func:`minimal`).
    """

    output: str
    input: str
    unreduced: control.TransferFunction
    minimal: control.TransferFunction

    @property
    def key(self) -> str:
        """``"output/input"``, e.g. ``"theta/F"``."""
        return f"{self.output}/{self.input}"

    @property
    def poles(self) -> np.ndarray:
        """Poles of the minimal form [1/s], sorted."""
        return np.sort_complex(self.minimal.poles())

    @property
    def zeros(self) -> np.ndarray:
        """Zeros of the minimal form [1/s], sorted."""
        return np.sort_complex(self.minimal.zeros())


def channels(sys: control.StateSpace) -> list[Channel]:
    """Every output/input channel of ``sys``.

    Parameters
    ----------
    sys : control.StateSpace
        The model.

    Returns
    -------
    list of Channel
        Input by input, output by output.
    """
    out = []
    for j, inp in enumerate(sys.input_labels):
        for i, outp in enumerate(sys.output_labels):
            full = siso(sys, i, j)
            out.append(Channel(outp, inp, full, minimal(full)))
    return out


def coefficients(tf: control.TransferFunction) -> dict[str, list[float]]:
    """{"num": [...], "den": [...]}, highest power first (for JSON).

    Parameters
    ----------
    tf : control.TransferFunction
        A SISO transfer function.

    Returns
    -------
    dict of str to list of float
        The coefficients.
    """
    num, den = polys(tf)
    return {"num": [float(v) for v in num], "den": [float(v) for v in den]}


def format_tf(tf: control.TransferFunction, var: str = "s", digits: int = 4) -> str:
    """One-line ``(num) / (den)`` with ``digits`` significant figures.

    Parameters
    ----------
    tf : control.TransferFunction
        A SISO transfer function.
    var : str
        The variable's name.
    digits : int
        Significant figures of each coefficient.

    Returns
    -------
    str
        The transfer function as text.
    """
    num, den = polys(tf)
    return f"({format_poly(num, var, digits)}) / ({format_poly(den, var, digits)})"


def format_poly(poly, var: str = "s", digits: int = 4) -> str:
    """A polynomial as text, ``"s^2 + 0.1 s - 41.63"``.

    Parameters
    ----------
    poly : array_like
        Coefficients, highest power first.
    var : str
        The variable's name.
    digits : int
        Significant figures of each coefficient.

    Returns
    -------
    str
        The polynomial, zero terms left out (``"0"`` when all are zero).
    """
    poly = np.asarray(poly, dtype=float)
    n = len(poly) - 1
    terms = []
    for k, c in enumerate(poly):
        if c == 0.0:
            continue
        power = n - k
        mag = f"{abs(c):.{digits}g}"
        if power > 0 and mag == "1":
            mag = ""
        elif power > 0:
            mag += " "
        body = mag + (f"{var}^{power}" if power > 1 else var if power == 1 else "")
        sign = "-" if c < 0 else "+"
        terms.append((sign, body))
    if not terms:
        return "0"
    first_sign, first = terms[0]
    text = ("-" if first_sign == "-" else "") + first
    for sign, body in terms[1:]:
        text += f" {sign} {body}"
    return text
