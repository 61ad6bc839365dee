"""Controllers as linear time-invariant blocks acting on w = [z, r].

z is the plant state (named, in any convention whose state names are known:
theta/phi, their rates, x, x_dot) and r the cart-position reference.  A
controller is

    xc' = Ac xc + Bc w,    u = Cc xc + Dc w,

which is all the simulation engine, the python-control interconnection, the
linear closed-loop analysis and the block diagrams need.  The PIDs act on
phi = -theta (see :mod:`invpend.design.pid`); their derivative terms read the
rate states directly (the ideal derivative of a position-level measurement),
or go through a first-order filter when tau > 0.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..conventions import sign_between
from ..errors import DesignError

if TYPE_CHECKING:
    import control


@dataclasses.dataclass(frozen=True)
class Controller:
    """An LTI controller u = C(s) [z; r] with its description.

    Attributes
    ----------
    kind : str
        "state-feedback", "pid", "double-pid" or "none".
    states : tuple of str
        The plant states it reads (order of w's first entries).
    Ac, Bc, Cc, Dc : ndarray
        Shapes (nc, nc), (nc, n + 1), (nc,), (n + 1,).
    state_names : tuple of str
        Names of the controller's own states.
    discrete : tuple or None
        For a controller designed in discrete time, ``(Ts, Ad, Bd, Cd, Dd)`` with Ts [s], run as
        they are; None for a continuous controller.

    Notes
    -----
    u is the force on the cart [N]; w = [z, r] with z in the states' units ([rad], [rad/s],
    [m], [m/s]) and r the cart-position reference [m].  What was designed (K, L, the PID gains,
    the design's name) is the design record's (:class:`invpend.design.build.DesignRecord`),
    not the controller's: the controller holds what the loop runs.
    """

    kind: str
    states: tuple[str, ...]
    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    state_names: tuple[str, ...]
    #: a controller designed in discrete time: (Ts, Ad, Bd, Cd, Dd) used as they are
    discrete: tuple | None = None

    @property
    def n_states(self) -> int:
        """Number of the controller's own states nc."""
        return self.Ac.shape[0]

    def as_statespace(self) -> control.StateSpace:
        """The controller as a python-control system, inputs ``[*states, r]``, output u [N]
        (continuous controllers; a discrete design is run by the engine at its Ts).

        Returns
        -------
        control.StateSpace
            The controller.

        Raises
        ------
        DesignError
            For a controller designed in discrete time.
        """
        import control

        if self.discrete is not None:
            raise DesignError("this controller was designed in discrete time; it has no continuous realisation")
        n = len(self.states)
        return control.ss(
            self.Ac,
            self.Bc,
            self.Cc.reshape(1, -1),
            self.Dc.reshape(1, n + 1),
            inputs=[*self.states, "r"],
            outputs=["u"],
            states=list(self.state_names) or None,
            name=f"{self.kind}_controller",
        )

    def discretize(self, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The controller at sample time Ts: its own discrete matrices if it was
        designed in discrete time, else the zero-order-hold discretisation of
        its dynamics (exact for the integrators given held samples of w).

        Parameters
        ----------
        Ts : float
            Sample time [s].

        Returns
        -------
        Ad, Bd, Cd, Dd : ndarray
            Shapes (nc, nc), (nc, n + 1), (nc,), (n + 1,).

        Raises
        ------
        DesignError
            If the controller was designed for another sample time.
        """
        if self.discrete is not None:
            if not np.isclose(self.discrete[0], Ts, rtol=1e-12, atol=0.0):
                raise DesignError(
                    f"the controller was designed for Ts = {self.discrete[0]:g} s, the loop samples at {Ts:g} s"
                )
            return tuple(np.asarray(m, dtype=float) for m in self.discrete[1:])
        if self.n_states == 0:
            n = len(self.states)
            return np.zeros((0, 0)), np.zeros((0, n + 1)), np.zeros(0), self.Dc.copy()
        import control

        d = control.c2d(self.as_statespace(), Ts, method="zoh")
        return np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)[0], np.asarray(d.D)[0]


def _index(states, names: tuple[str, ...], what: str) -> tuple[int, str]:
    for name in names:
        if name in states:
            return states.index(name), name
    raise DesignError(f"the controller needs a state named {' or '.join(names)} ({what}); states: {', '.join(states)}")


def phi_row(states) -> np.ndarray:
    """phi as a row over the plant state.

    Parameters
    ----------
    states : sequence of str
        The plant state names, in order (any convention: ``theta`` or ``phi``, their rates,
        ``x``, ``x_dot``).

    Returns
    -------
    ndarray, shape (n,)
        The row giving phi = -theta [rad] from the state.
    """
    return _phi_rows(tuple(states))[0][:-1]


def _phi_rows(states) -> tuple[np.ndarray, np.ndarray]:
    """Rows of w giving phi and phi_dot (phi = -theta)."""
    n = len(states)
    i, name = _index(states, ("phi", "theta"), "the pendulum angle")
    j, _ = _index(states, (f"{name}_dot",), "the angular rate")
    sign = sign_between("phi", name)
    phi = np.zeros(n + 1)
    phi_dot = np.zeros(n + 1)
    phi[i] = sign
    phi_dot[j] = sign
    return phi, phi_dot


def _x_rows(states) -> tuple[np.ndarray, np.ndarray]:
    n = len(states)
    i, _ = _index(states, ("x",), "the cart position")
    j, _ = _index(states, ("x_dot",), "the cart velocity")
    x = np.zeros(n + 1)
    x_dot = np.zeros(n + 1)
    x[i] = 1.0
    x_dot[j] = 1.0
    return x, x_dot


TRACKING = ("reference-state", "nbar", "none")


def _gain_vector(K, n: int) -> np.ndarray:
    K = np.asarray(K, dtype=float).reshape(-1)
    if K.size != n:
        raise DesignError(f"K must have {n} entries (one per state), got {K.size}")
    if not np.all(np.isfinite(K)):
        raise DesignError("K contains a non-finite entry")
    return K


def state_feedback(K, states, *, tracking: str = "reference-state", nbar=None) -> Controller:
    """Full-state feedback with a cart-position reference r.

    tracking "reference-state": u = -K (z - z_ref), z_ref the upright state at
    x = r; "nbar": u = -K z + Nbar r (``nbar`` from
    :func:`invpend.design.tracking.nbar`); "none": u = -K z + r, the input
    seed 001's step response applies (its cart ends at the wrong place).

    Parameters
    ----------
    K : array_like, shape (n,)
        The gain, one entry per state (on the problem4 state [N/rad, N s/rad, N/m, N s/m]).
    states : sequence of str
        The plant state names, in order (any convention: ``theta`` or ``phi``, their rates,
        ``x``, ``x_dot``).
    tracking : {"reference-state", "nbar", "none"}
        How the reference r [m] enters.
    nbar : float, optional
        The precompensator gain [N/m], for ``tracking="nbar"``.

    Returns
    -------
    Controller
        A static controller (no states).
    """
    states = tuple(states)
    n = len(states)
    K = _gain_vector(K, n)
    Dc = np.concatenate([-K, [0.0]])
    if tracking == "reference-state":
        x_row = _x_rows(states)[0] if "x" in states else np.zeros(n + 1)
        Dc[-1] = float(K @ x_row[:-1])  # -K (z - r e_x) = -K z + (K e_x) r
    elif tracking == "nbar":
        if nbar is None:
            raise DesignError("tracking 'nbar' needs the precompensator gain")
        Dc[-1] = float(nbar)
    elif tracking == "none":
        Dc[-1] = 1.0
    else:
        raise DesignError(f"unknown tracking {tracking!r}; known: {', '.join(TRACKING)}, integral")
    return Controller("state-feedback", states, np.zeros((0, 0)), np.zeros((0, n + 1)), np.zeros(0), Dc, ())


def integral_state_feedback(K, ki: float, states) -> Controller:
    """u = -K (z - z_ref) - ki q with q' = x - r (integral action on the cart position).

    Parameters
    ----------
    K : array_like, shape (n,)
        The state gain.
    ki : float
        The integral gain [N/(m s)].
    states : sequence of str
        The plant state names, in order (any convention: ``theta`` or ``phi``, their rates,
        ``x``, ``x_dot``).

    Returns
    -------
    Controller
        A controller with one state, ``int_e_x`` [m s].
    """
    states = tuple(states)
    n = len(states)
    K = _gain_vector(K, n)
    x_row = _x_rows(states)[0]
    r = np.zeros(n + 1)
    r[-1] = 1.0
    Dc = np.concatenate([-K, [float(K @ x_row[:-1])]])
    Bc = (x_row - r).reshape(1, -1)
    return Controller("state-feedback", states, np.zeros((1, 1)), Bc, np.array([-float(ki)]), Dc, ("int_e_x",))


def _estimator(F, G, C, K, L, states):
    """The observer-based controller's matrices, continuous (F, G = A, B) or
    discrete (F, G = Phi, Gamma): state matrix F - G K - L C, input matrix
    [L C, G K e_x] acting on [z, r], output u = -K xhat + (K e_x) r."""
    n = len(states)
    K = _gain_vector(K, n).reshape(1, n)
    L = np.asarray(L, dtype=float).reshape(n, C.shape[0])
    kx = float(K[0] @ _x_rows(states)[0][:-1])
    Dc = np.zeros(n + 1)
    Dc[-1] = kx
    return F - G @ K - L @ C, np.hstack([L @ C, G * kx]), -K[0], Dc, K, L


def observer_feedback(K, L, plant: control.StateSpace) -> Controller:
    """Output feedback through a full-order observer (continuous time).

    The controller is

        xhat' = A xhat + B u + L (y - C xhat),  u = -K (xhat - z_ref),

    with y = C z the plant's measured outputs.  (The observer assumes the
    commanded u is applied; under saturation it is not.)

    Parameters
    ----------
    K : array_like, shape (n,)
        The state-feedback gain.
    L : array_like, shape (n, q)
        The observer gain.
    plant : control.StateSpace
        The design model (A, B, C; its state names are the controller's ``states``).

    Returns
    -------
    Controller
        A controller whose states are the estimates ``<state>_hat``.
    """
    states = tuple(plant.state_labels)
    A, B, C = np.asarray(plant.A), np.asarray(plant.B), np.asarray(plant.C)
    Ac, Bc, Cc, Dc, K, L = _estimator(A, B, C, K, L, states)
    names = tuple(f"{s}_hat" for s in states)
    return Controller("observer-feedback", states, Ac, Bc, Cc, Dc, names)


def discrete_observer_feedback(Kd, Ld, plant_d: control.StateSpace, Ts: float, *, delay: bool = False):
    """Output feedback designed in discrete time (predictive estimator).

    The controller is

        xhat[k+1] = Phi xhat[k] + Gamma u[k] + L (y[k] - C xhat[k]),  u[k] = -K (xhat[k] - z_ref),

    with Phi, Gamma the zero-order-hold discretisation at Ts.

    With ``delay`` (the force computed at sample k is applied from k+1 on) the
    estimator predicts with the force the plant really gets, u[k-1], kept as a
    controller state, and the command uses the prediction of the state when it
    will act:

        xhat[k+1] = Phi xhat[k] + Gamma u[k-1] + L (y[k] - C xhat[k]),  u[k] = -K (xhat[k+1] - z_ref).

    For the design model the closed-loop eigenvalues are then those of
    Phi - Gamma K, of Phi - L C, and zeros.

    Parameters
    ----------
    Kd : array_like, shape (n,)
        The discrete state-feedback gain.
    Ld : array_like, shape (n, q)
        The predictor gain.
    plant_d : control.StateSpace
        The discrete design model (Phi, Gamma, C).
    Ts : float
        Sample time [s].
    delay : bool
        Compensate one sample of computation delay.

    Returns
    -------
    Controller
        A controller run in discrete time at Ts.
    """
    states = tuple(plant_d.state_labels)
    n = len(states)
    Phi, Gam, C = np.asarray(plant_d.A), np.asarray(plant_d.B), np.asarray(plant_d.C)
    Ad, Bd, Cd, Dd, K, L = _estimator(Phi, Gam, C, Kd, Ld, states)
    names = tuple(f"{s}_hat" for s in states)
    if delay:
        F = Phi - L @ C
        kx = Dd[-1]
        Cd = -K[0] @ np.hstack([F, Gam])  # u[k] = -K (F xhat + Gamma u_prev + L C z) + kx r
        Dd = np.concatenate([-(K @ L @ C)[0], [kx]])
        Ad = np.vstack([np.hstack([F, Gam]), Cd])
        Bd = np.vstack([np.hstack([L @ C, np.zeros((n, 1))]), Dd])
        names = (*names, "u_prev")
    empty = (np.zeros((0, 0)), np.zeros((0, n + 1)), np.zeros(0))
    return Controller("observer-feedback", states, *empty, Dd, names, discrete=(Ts, Ad, Bd, Cd, Dd))


def discrete_state_feedback(Kd, states, Ts: float) -> Controller:
    """u[k] = -K (z[k] - z_ref), K designed in discrete time at Ts.

    Parameters
    ----------
    Kd : array_like, shape (n,)
        The discrete gain.
    states : sequence of str
        The plant state names, in order (any convention: ``theta`` or ``phi``, their rates,
        ``x``, ``x_dot``).
    Ts : float
        Sample time [s].

    Returns
    -------
    Controller
        A static controller run in discrete time at Ts.
    """
    c = state_feedback(Kd, states)
    n = len(c.states)
    empty = (np.zeros((0, 0)), np.zeros((0, n + 1)), np.zeros(0))
    return dataclasses.replace(c, discrete=(Ts, *empty, c.Dc))


def none(states) -> Controller:
    """No control: u = 0 (an open-loop run).

    Parameters
    ----------
    states : sequence of str
        The plant state names, in order (any convention: ``theta`` or ``phi``, their rates,
        ``x``, ``x_dot``).

    Returns
    -------
    Controller
        The zero controller.
    """
    n = len(tuple(states))
    return Controller("none", tuple(states), np.zeros((0, 0)), np.zeros((0, n + 1)), np.zeros(0), np.zeros(n + 1), ())


class _Builder:
    """Accumulates integrator and filter states of PID loops."""

    def __init__(self, n: int):
        self.n = n
        self.A: list[list[float]] = []
        self.B: list[np.ndarray] = []
        self.C: list[float] = []
        self.D = np.zeros(n + 1)
        self.names: list[str] = []

    def add_state(self, name: str, b_row: np.ndarray, self_coeff: float, c_coeff: float) -> None:
        for row in self.A:
            row.append(0.0)
        self.A.append([0.0] * (len(self.names)) + [self_coeff])
        self.B.append(b_row)
        self.C.append(c_coeff)
        self.names.append(name)

    def pid(self, pid, signal: np.ndarray, rate: np.ndarray, sign: float, suffix: str, int_row: np.ndarray) -> None:
        """u += sign * (kp e + ki int + kd de/dt) for e = signal (integral input int_row)."""
        self.D += sign * pid.kp * signal
        if pid.ki != 0.0:
            self.add_state(f"int_{suffix}", int_row, 0.0, sign * pid.ki)
        if pid.tau == 0.0:
            self.D += sign * pid.kd * rate
        else:
            # kd (e - w)/tau with tau w' = e - w
            self.D += sign * pid.kd / pid.tau * signal
            self.add_state(f"filt_{suffix}", signal / pid.tau, -1.0 / pid.tau, -sign * pid.kd / pid.tau)

    def build(self, kind: str, states) -> Controller:
        nc = len(self.names)
        A = np.array(self.A, dtype=float).reshape(nc, nc)
        B = np.array(self.B, dtype=float).reshape(nc, self.n + 1)
        return Controller(kind, tuple(states), A, B, np.array(self.C, dtype=float), self.D, tuple(self.names))


def angle_pid(pid, states) -> Controller:
    """u = -C(s) phi (seed 001's angle PID).

    Parameters
    ----------
    pid : invpend.design.pid.PID
        kp [N/rad], ki [N/(rad s)], kd [N s/rad], derivative filter tau [s].
    states : sequence of str
        The plant state names, in order (any convention: ``theta`` or ``phi``, their rates,
        ``x``, ``x_dot``).

    Returns
    -------
    Controller
        With an integrator state ``int_phi`` where ki != 0 and a filter state where tau > 0.
    """
    states = tuple(states)
    phi, phi_dot = _phi_rows(states)
    b = _Builder(len(states))
    b.pid(pid, phi, phi_dot, -1.0, "phi", phi)
    return b.build("pid", states)


def double_pid(gains, states) -> Controller:
    """u = -C_phi(s) phi + C_x(s) (r - x), derivative of the cart loop on the measurement.

    Parameters
    ----------
    gains : invpend.design.pid.DoublePIDGains
        The angle loop's and the cart loop's PID gains.
    states : sequence of str
        The plant state names, in order (any convention: ``theta`` or ``phi``, their rates,
        ``x``, ``x_dot``).

    Returns
    -------
    Controller
        The double PID as one LTI block.
    """
    states = tuple(states)
    phi, phi_dot = _phi_rows(states)
    x, x_dot = _x_rows(states)
    r = np.zeros(len(states) + 1)
    r[-1] = 1.0
    b = _Builder(len(states))
    b.pid(gains.angle, phi, phi_dot, -1.0, "phi", phi)
    # cart loop: kp (r - x) + ki int(r - x) - kd x_dot (or filtered -x)
    cart = gains.cart
    b.D += cart.kp * (r - x)
    if cart.ki != 0.0:
        b.add_state("int_e_x", r - x, 0.0, cart.ki)
    if cart.tau == 0.0:
        b.D += -cart.kd * x_dot
    else:
        b.D += -cart.kd / cart.tau * x
        b.add_state("filt_x", x / cart.tau, -1.0 / cart.tau, cart.kd / cart.tau)
    return b.build("double-pid", states)


def close_loop(plant: control.StateSpace, ctrl: Controller, outputs: dict | None = None) -> control.StateSpace:
    """The linear closed loop, inputs r (reference) and d (force disturbance at
    the plant input), outputs the plant's outputs (or ``outputs``: name -> row
    over the plant state) and u (controller force).

    Parameters
    ----------
    plant : control.StateSpace
        The continuous single-input plant, states named as ``ctrl.states``.
    ctrl : Controller
        A continuous controller.
    outputs : dict of str to array_like, optional
        Outputs to use instead of the plant's, name to row over the plant state.

    Returns
    -------
    control.StateSpace
        Inputs r [m] and d [N], outputs the chosen outputs and u [N].
    """
    import control

    A, B, C = np.asarray(plant.A), np.asarray(plant.B), np.asarray(plant.C)
    out_names = list(plant.output_labels)
    if outputs is not None:
        out_names = list(outputs)
        C = np.array([outputs[k] for k in out_names], dtype=float).reshape(len(out_names), -1)
    if plant.ninputs != 1:
        raise DesignError("closing the loop needs a single-input plant")
    if tuple(plant.state_labels) != ctrl.states:
        raise DesignError("the controller was built for other states than the plant's")
    if ctrl.discrete is not None:
        raise DesignError("close_loop is for continuous controllers; this one was designed in discrete time")
    n, nc = A.shape[0], ctrl.n_states
    b = B[:, 0]
    Dz, Dr = ctrl.Dc[:n], ctrl.Dc[n]
    Acl = np.zeros((n + nc, n + nc))
    Acl[:n, :n] = A + np.outer(b, Dz)
    Acl[:n, n:] = np.outer(b, ctrl.Cc)
    Acl[n:, :n] = ctrl.Bc[:, :n]
    Acl[n:, n:] = ctrl.Ac
    Bcl = np.zeros((n + nc, 2))
    Bcl[:n, 0] = b * Dr
    Bcl[n:, 0] = ctrl.Bc[:, n]
    Bcl[:n, 1] = b
    Ccl = np.zeros((C.shape[0] + 1, n + nc))
    Ccl[: C.shape[0], :n] = C
    Ccl[-1, :n] = Dz
    Ccl[-1, n:] = ctrl.Cc
    Dcl = np.zeros((C.shape[0] + 1, 2))
    Dcl[-1, 0] = Dr
    return control.ss(
        Acl,
        Bcl,
        Ccl,
        Dcl,
        states=[*plant.state_labels, *ctrl.state_names],
        inputs=["r", "d"],
        outputs=[*out_names, "u"],
        name=f"{ctrl.kind}_closed_loop",
    )
