"""Gain and phase margins of a loop gain L (continuous or sampled), and how they read in words.

The margins are python-control's and MATLAB's ``allmargin``: every phase crossover
(L real and negative) gives a gain margin 1/abs(L), every gain crossover (abs(L) = 1) a
phase margin; as python-control's ``stability_margins`` does, the gain margin reported is
the one closest to 1 (in log) and the phase margin the smallest in magnitude.  A gain
margin below 1 is a *lower* gain margin: the loop of an unstable plant stays stable for gain
factors above it (down to it), "lower gain margin 0.48 (-6.4 dB)".
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from .loops import discrete_frequency_response

#: crossings below this frequency [rad/s] are not margins: a loop whose L(0) is real (a PID's integrator
#: cancelled by P_pend's zero at s = 0) "crosses" -180 deg at omega -> 0, which polynomial root-finding
#: reports at ~1e-9 rad/s (python-control's ``margin`` of the seed PID: 0.98 at 7.07e-10 rad/s)
W_MIN = 1e-6


@dataclasses.dataclass(frozen=True)
class Margins:
    """The stability margins of a loop gain.

    Parameters
    ----------
    gain_margin : float
        1/abs(L) at the phase crossover closest to 1 in log [-] (inf: no phase crossover).
    phase_margin_deg : float
        180 deg + arg L at the gain crossover of the smallest margin [deg] (NaN: no gain crossover).
    phase_crossover : float
        Its frequency [rad/s] (NaN: none).
    gain_crossover : float
        Its frequency [rad/s] (NaN: none).
    """

    gain_margin: float = math.inf
    phase_margin_deg: float = math.nan
    phase_crossover: float = math.nan
    gain_crossover: float = math.nan

    def as_dict(self) -> dict:
        """The four numbers by name (``gain_margin``, ``phase_margin_deg``, ...)."""
        return dataclasses.asdict(self)

    @property
    def lower(self) -> bool:
        """Whether the gain margin is a lower one (below 1: the gain may drop to it, not rise)."""
        return self.gain_margin < 1.0

    def text(self) -> str:
        """Both margins in words, e.g. ``lower gain margin 0.483 (-6.32 dB) at 2.1 rad/s, phase margin ...``."""
        return f"{gain_margin_text(self.gain_margin, self.phase_crossover)}, {phase_margin_text(self)}"


def gain_margin_text(gm: float, w: float = math.nan) -> str:
    """A gain margin in words and dB, as ``allmargin`` users read it: "lower gain margin 0.483 (-6.32 dB)".

    Parameters
    ----------
    gm : float
        The gain margin [-] (inf: none; NaN: not computed).
    w : float
        Its phase-crossover frequency [rad/s] (NaN: not said).

    Returns
    -------
    str
        The words.
    """
    if gm is None or math.isnan(gm):
        return "gain margin -"
    if math.isinf(gm) or gm <= 0:
        return f"no gain margin (no phase crossover above {W_MIN:g} rad/s)"
    words = "lower gain margin" if gm < 1 else "gain margin"
    at = "" if w is None or math.isnan(w) else f" at {w:.4g} rad/s"
    return f"{words} {gm:.3g} ({20 * math.log10(gm):+.3g} dB){at}"


def phase_margin_text(margins: Margins) -> str:
    """The phase margin in words: ``phase margin 60.1 deg at 1.2 rad/s`` (or that there is no gain crossover).

    Parameters
    ----------
    margins : Margins
        The margins (its phase margin [deg] and gain crossover [rad/s]).

    Returns
    -------
    str
        The words.
    """
    if math.isnan(margins.phase_margin_deg):
        return "no phase margin (no gain crossover)"
    return f"phase margin {margins.phase_margin_deg:.4g} deg at {margins.gain_crossover:.4g} rad/s"


def _pick(gms, pms) -> Margins:
    """python-control's choice: the gain margin closest to 1 in log, the phase margin smallest in magnitude."""
    out = {}
    if gms:
        gm, w = min(gms, key=lambda g: abs(math.log(g[0])))
        out |= {"gain_margin": float(gm), "phase_crossover": float(w)}
    if pms:
        pm, w = min(pms, key=lambda p: abs(p[0]))
        out |= {"phase_margin_deg": float(pm), "gain_crossover": float(w)}
    return Margins(**out)


def continuous_margins(L) -> Margins:
    """The margins of a continuous SISO loop gain, from python-control's ``stability_margins`` (all crossings),
    without the crossings below :data:`W_MIN` (the omega -> 0 limit, not a margin).

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        The loop gain.

    Returns
    -------
    Margins
        The margins.
    """
    import control

    with warnings.catch_warnings():  # python-control compares NaNs where a margin does not exist
        warnings.simplefilter("ignore", RuntimeWarning)
        gm, pm, _, w180, wc, _ = control.stability_margins(L, returnall=True)
    gms = [(float(g), float(w)) for g, w in zip(np.atleast_1d(gm), np.atleast_1d(w180)) if w >= W_MIN and g > 0]
    pms = [(float(p), float(w)) for p, w in zip(np.atleast_1d(pm), np.atleast_1d(wc)) if w >= W_MIN]
    return _pick(gms, pms)


def sampled_margins(L, omega: np.ndarray, H: np.ndarray) -> Margins:
    """Gain and phase margins of a discrete loop gain from its frequency response, each crossing refined
    by Brent's method on the exact ``L(e^{j omega Ts})``.

    python-control's ``margin`` finds the crossings as roots of polynomials in
    z; for a sampled pendulum loop (poles near z = 1) that arithmetic yields crossings
    that are not there (``abs(L)`` = 3.3 at its "gain crossover", tested), so the sampled
    loop is judged here on the response itself, with python-control's choice among the
    crossings (:class:`Margins`).

    Parameters
    ----------
    L : control.StateSpace
        The discrete loop gain (dt = Ts [s]).
    omega : ndarray
        Frequencies [rad/s] of ``H``, increasing.
    H : ndarray of complex
        L at those frequencies (:func:`invpend.analysis.loops.discrete_frequency_response`).

    Returns
    -------
    Margins
        The margins.
    """
    from scipy.optimize import brentq

    def at(w):
        return complex(discrete_frequency_response(L, np.array([w]))[0])

    def roots(f, vals):
        idx = np.flatnonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)
        return [brentq(f, omega[i], omega[i + 1], xtol=1e-14, rtol=4 * np.finfo(float).eps) for i in idx]

    wgc = roots(lambda w: abs(at(w)) - 1.0, np.abs(H) - 1.0)
    wpc = [w for w in roots(lambda w: at(w).imag, H.imag) if at(w).real < 0 and w >= W_MIN]
    gms = [(1.0 / abs(at(w)), w) for w in wpc]
    pms = [((math.degrees(np.angle(at(w))) % 360.0) - 180.0, w) for w in wgc if w >= W_MIN]
    return _pick(gms, pms)
