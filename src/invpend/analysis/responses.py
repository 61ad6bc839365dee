"""Linear time responses (step, impulse, forced) as result objects.

A :class:`Response` holds named signals on one time grid with their units and
the metrics of each; plotting functions take it.
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np

from ..conventions import UNITS
from ..models import transfer
from . import Metrics, response_metrics, stability


@dataclasses.dataclass(frozen=True)
class Response:
    """Signals of one time response.

    Attributes
    ----------
    title : str
        Title of the response (for figures and summaries).
    kind : {"step", "impulse", "forced"}
        The input that made it.
    t : ndarray
        Time [s].
    signals : dict of str -> ndarray
        Each signal on ``t``, in its unit (:meth:`unit`: ``theta`` [rad], ``x`` [m], ...).
    final_values : dict of str -> float or None
        True final value of each signal (None where it does not settle).
    """

    title: str
    kind: str
    t: np.ndarray
    signals: dict[str, np.ndarray]
    final_values: dict[str, float | None]

    def unit(self, name: str) -> str:
        """The unit of a signal (``"rad"``, ``"m"``, ...; ``""`` if unknown).

        Parameters
        ----------
        name : str
            A key of :attr:`signals`.

        Returns
        -------
        str
            The unit from :data:`invpend.conventions.UNITS`.
        """
        return UNITS.get(name, "")

    def metrics(self) -> dict[str, Metrics]:
        """The metrics of every signal (:func:`invpend.analysis.response_metrics`), by name."""
        return {
            name: response_metrics(self.t, y, kind=self.kind, steady_state=self.final_values[name])
            for name, y in self.signals.items()
        }


def _final_values(sys: control.StateSpace, kind: str, input: int) -> list[float | None]:
    """True final value of each output for a unit step / impulse on ``input``,
    from the minimal transfer function of each channel (so that a mode the
    input cannot reach does not hide a final value), None where the channel
    is not asymptotically stable."""
    out: list[float | None] = []
    for i in range(sys.noutputs):
        g = transfer.minimal(transfer.siso(sys, i, input))
        num, den = transfer.polys(g)
        if stability(g.poles()) != "stable":
            out.append(None)
        elif kind == "impulse":
            out.append(0.0 if len(num) < len(den) else None)
        else:
            out.append(float(num[-1] / den[-1]))
    return out


def step(sys, t, *, title: str, names=None, input: int = 0) -> Response:
    """Unit step on input ``input`` (python-control ``step_response``).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        The linear system.
    t : array_like
        Time grid [s].
    title : str
        Title of the response.
    names : list of str, optional
        Output names; the system's output labels by default.
    input : int
        Index of the input that steps (a unit step: 1 N for a force input).

    Returns
    -------
    Response
        The outputs with their final values.
    """
    sys = control.ss(sys)[:, input]
    t = np.asarray(t, dtype=float)
    r = control.step_response(sys, timepts=t)
    return _collect(sys, r, t, "step", title, names)


def impulse(sys, t, *, title: str, names=None, input: int = 0) -> Response:
    """Unit impulse on input ``input`` (python-control ``impulse_response``).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        The linear system.
    t : array_like
        Time grid [s].
    title : str
        Title of the response.
    names : list of str, optional
        Output names; the system's output labels by default.
    input : int
        Index of the input (a unit impulse: 1 N s for a force input).

    Returns
    -------
    Response
        The outputs with their final values.
    """
    sys = control.ss(sys)[:, input]
    t = np.asarray(t, dtype=float)
    r = control.impulse_response(sys, timepts=t)
    return _collect(sys, r, t, "impulse", title, names)


def _collect(sys, r, t, kind, title, names) -> Response:
    y = np.atleast_2d(np.squeeze(r.outputs))
    if y.shape[-1] != t.size:
        y = y.reshape(sys.noutputs, t.size)
    names = list(names or sys.output_labels)
    finals = _final_values(sys, kind, 0)
    return Response(
        title=title,
        kind=kind,
        t=t,
        signals={n: y[i] for i, n in enumerate(names)},
        final_values=dict(zip(names, finals)),
    )
