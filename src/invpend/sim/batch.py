"""Many closed-loop runs at once: initial states and/or parameter sets as arrays.

The physics is the one function of :mod:`invpend.models.nonlinear` (through
the compiled engine); each run is integrated adaptively exactly as
:func:`invpend.sim.loop.simulate` would, in parallel threads (numba
``prange``).  Only what the analyses need is kept: the final state, the
event and its time, the step count, and a decimated trajectory.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..design.controllers import Controller
from ..errors import ModelError
from ..params import Motor, Params
from . import engine
from .compiling import load_or_say
from .settings import ATOL, RTOL, STATES


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """Results of R runs.

    Attributes
    ----------
    t : ndarray (k,)
        The decimated output times [s].
    z : ndarray (R, k, 4)
        Plant states at ``t`` [rad, rad/s, m, m/s], problem4 order (NaN after a run stopped).
    u : ndarray (R, k)
        Controller output at ``t``: force [N] (voltage [V] with the motor).
    event : ndarray of str (R,)
        "", "fell", "left the track", "diverged" or "step size underflow".
    event_time : ndarray (R,)
        When the event happened [s] (NaN for a completed run).
    steps : ndarray (R,)
        Integration steps taken.
    """

    t: np.ndarray
    z: np.ndarray
    u: np.ndarray
    event: np.ndarray
    event_time: np.ndarray
    steps: np.ndarray

    @property
    def final(self) -> np.ndarray:
        """The last state of each run (the state at the last output before an event)."""
        out = np.full((self.z.shape[0], 4), np.nan)
        for i in range(self.z.shape[0]):
            ok = np.flatnonzero(np.isfinite(self.z[i, :, 0]))
            if ok.size:
                out[i] = self.z[i, ok[-1]]
        return out

    def caught(self, tol: float = 1e-2, cart_tol: float = 0.05) -> np.ndarray:
        """Runs that completed upright and at rest, the cart stopped.

        ``|theta|`` and ``|theta'|`` below ``tol`` and ``|x'|`` below ``cart_tol`` at the end (an
        angle-only PID holds the pendulum while the cart runs off).

        Parameters
        ----------
        tol : float
            Bound on ``|theta|`` [rad] and ``|theta'|`` [rad/s].
        cart_tol : float
            Bound on ``|x'|`` [m/s].

        Returns
        -------
        ndarray of bool, shape (R,)
            Which runs were caught.
        """
        f = self.z[:, -1, :]
        return (self.event == "") & (np.abs(f[:, 0]) < tol) & (np.abs(f[:, 1]) < tol) & (np.abs(f[:, 3]) < cart_tol)

    def settling_time(self, theta_band: float = 0.01, rate_band: float = 0.02) -> np.ndarray:
        """When ``|theta|`` stays below ``theta_band`` [rad] and ``|x'|`` below ``rate_band`` [m/s]
        for good (absolute bands; NaN if not within the run, or the run stopped).

        Parameters
        ----------
        theta_band : float
            Angle band [rad].
        rate_band : float
            Cart-velocity band [m/s].

        Returns
        -------
        ndarray, shape (R,)
            Settling times [s] on the decimated grid.
        """
        outside = (np.abs(self.z[:, :, 0]) > theta_band) | (np.abs(self.z[:, :, 3]) > rate_band)
        k = len(self.t)
        last_out = k - 1 - np.argmax(outside[:, ::-1], axis=1)  # the last sample outside the bands
        idx = np.minimum(last_out + 1, k - 1)
        out = np.where(~outside.any(axis=1), self.t[0], np.where(last_out < k - 1, self.t[idx], np.nan))
        out[self.event != ""] = np.nan
        return out

    @property
    def peak_force(self) -> np.ndarray:
        """Largest ``|u|`` of each run on the decimated grid [N]."""
        return np.nanmax(np.abs(self.u), axis=1)


def _stack(controllers: list[Controller]) -> np.ndarray:
    """The controllers' system matrices [[Ac, Bc], [Cc, Dc]], one per run."""
    nc = controllers[0].n_states
    if any(c.n_states != nc or c.states != STATES for c in controllers):
        raise ModelError("batch controllers must read the problem4 state and have the same number of states")
    first = controllers[0]
    if all(c is first for c in controllers):
        S = engine.system_matrix(first.Ac, first.Bc, first.Cc, first.Dc)
        # a writable copy, as np.stack gives: the voltage plant scales it in place, and one array type
        # is one compiled batch_core (a single run's broadcast is already contiguous, so
        # ascontiguousarray kept it a read-only view; order "C": a copy of a broadcast in numpy's order "K" is
        # F-ordered, another compiled variant)
        return np.array(np.broadcast_to(S, (len(controllers), *S.shape)), order="C")
    return np.stack([engine.system_matrix(c.Ac, c.Bc, c.Cc, c.Dc) for c in controllers])


def simulate_many(
    controller: Controller | list[Controller],
    z0,
    *,
    params: Params | list[Params] | np.ndarray,
    duration: float,
    n_out: int = 101,
    u_max: float = math.inf,
    reference: float = 0.0,
    theta_limit: float = math.pi / 2,
    x_limit: float = math.inf,
    input: str = "force",
    rtol: float = RTOL,
    atol: float = ATOL,
    motor: Motor | None = None,
) -> BatchResult:
    """Simulate R closed loops (continuous controllers).

    ``z0`` is (R, 4) or (4,); ``params`` and ``controller`` are one for all
    runs or a list of R (``params`` may also be an (R, 7) array of rows
    [M, m, b, l, I, g, c], the stepper's layout).  Returns a :class:`BatchResult` with ``n_out``
    decimated samples per run.  ``input="voltage"`` needs the ``motor``: then ``u_max`` and the
    result's ``u`` are volts, and each plant's b is its mechanical friction (the back-EMF's
    damping is added here, :meth:`invpend.params.Motor.effective`).

    Parameters
    ----------
    controller : Controller or list of Controller
        Continuous controllers reading the problem4 state, all with the same number of states.
    z0 : array_like, shape (R, 4) or (4,)
        Initial states [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    params : Params, list of Params or ndarray, shape (R, 7)
        The plants (SI units; rows [M, m, b, l, I, g, c]).
    duration : float
        Simulated time [s].
    n_out : int
        Decimated output samples per run.
    u_max : float
        Input saturation, force [N] (voltage [V] for the motor).
    reference : float
        Cart-position reference [m], the same for every run.
    theta_limit : float
        A run stops ("fell") when ``|theta|`` exceeds this [rad].
    x_limit : float
        A run stops ("left the track") when ``|x|`` exceeds this [m].
    input : {"force", "acceleration", "voltage"}
        What the controller commands: force [N], cart acceleration [m/s^2] or motor voltage [V].
    rtol, atol : float
        Integration tolerances.
    motor : Motor, optional
        The DC motor of the voltage input.

    Returns
    -------
    BatchResult
        The decimated runs.
    """
    if input not in ("force", "acceleration", "voltage"):
        raise ModelError(f"input must be force, acceleration or voltage, got {input!r}")
    if (input == "voltage") != (motor is not None):
        raise ModelError("the voltage input needs the motor, and the motor the voltage input")
    z0 = np.atleast_2d(np.asarray(z0, dtype=float))
    rows = None
    if isinstance(params, np.ndarray):
        rows, params = np.ascontiguousarray(params, dtype=float), [None] * len(params)
    R = max(z0.shape[0], len(params) if isinstance(params, list) else 1,
            len(controller) if isinstance(controller, list) else 1)  # fmt: skip
    if z0.shape[1] != 4:
        raise ModelError("initial states must be rows of [theta, theta_dot, x, x_dot]")
    if z0.shape[0] == 1:
        z0 = np.repeat(z0, R, axis=0)
    plist = params if isinstance(params, list) else [params] * R
    clist = controller if isinstance(controller, list) else [controller] * R
    if not (len(plist) == len(clist) == z0.shape[0] == R):
        raise ModelError("initial states, parameters and controllers must come one per run (or one for all)")
    if any(c.discrete is not None for c in clist):
        raise ModelError("the batch engine runs continuous controllers")
    pars = rows if rows is not None else np.array([[p.M, p.m, p.b, p.l, p.I, p.g, p.c] for p in plist])
    S = _stack(clist)
    gain = 1.0
    if motor is not None:  # the force plant with the back-EMF in b, driven by force_gain V
        gain = motor.force_gain
        pars = pars.copy()
        pars[:, 2] += motor.damping
        S[:, -1, :] *= gain
    nc = S.shape[1] - 1
    Z0 = np.hstack([z0, np.zeros((R, nc))])
    t_out = np.linspace(0.0, duration, n_out)
    limits = (float(theta_limit), float(x_limit))
    opts = engine.Options(float(duration), t_out, float(rtol), float(atol), math.inf, *limits)
    args = (pars, S, Z0, input != "acceleration", float(gain * u_max), float(reference), opts)
    load_or_say(engine.batch_core, args)  # the first call: from numba's cache, or say that it compiles
    Y, U, ev, ev_t, steps = engine.batch_core(*args)
    names = np.array([""] + [engine.EVENT_NAMES[k] for k in sorted(engine.EVENT_NAMES)], dtype=object)
    return BatchResult(t_out, Y[:, :, :4], U / gain if gain != 1.0 else U, names[ev], ev_t, steps)
