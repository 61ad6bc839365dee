"""Design as a function from spec to objects.

:func:`build` turns a scenario spec into the controller the loop runs and a
frozen :class:`DesignRecord` of everything the design computed (K, S, Q, R,
poles, L, N̄, the discrete plant, Ts, ...), each exactly once.  The summary,
the gain export, the report and the sample-time study read the record; nobody
designs again.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..conventions import PROBLEM4
from ..errors import InvpendError
from ..models.linear import linearize, matrices
from ..params import Motor, Params
from ..specs.base import ScenarioError
from ..specs.scenario_spec import ScenarioSpec, complex_poles
from . import controllers, digital, estimation, tracking
from .lqr import lqr
from .mpc import LinearMPC, mpc_design
from .nmpc import NMPCWeights, NonlinearMPC
from .pid import PID, DoublePIDGains
from .trajopt import trajopt_tvlqr


@dataclasses.dataclass(frozen=True)
class DesignRecord:
    """What a design computed (None where it does not apply).

    Attributes
    ----------
    type, label : str
        The spec's controller type; the controller's name ("LQR", "digital LQG", ...).
    design_params : Params
        The model designed on (``controller.design``, or the plant).
    motor : Motor or None
        The DC motor of the voltage input (the plant's; a design on another model keeps
        the plant's actuator): K is then in volts per state unit [V/rad, V s/rad, V/m, V s/m].
    plant : control.StateSpace or None
        The linear design model (state-feedback designs).
    Q, R, S : ndarray, float, ndarray
        LQR weights and the Riccati solution.
    K : ndarray, shape (4,)
        State-feedback gain, u = -K (z - z_ref) (problem4 state order).
    poles : ndarray
        Closed-loop poles of the state feedback: s-plane, or z-plane when ``discrete``
        (with integral action: of the augmented loop).
    placed_poles : ndarray
        The s-plane poles asked for (type "place").
    tracking, nbar, ki, qi
        Reference handling: method, precompensator N̄, integral gain and weight.
    observer, L, observer_poles, measured
        Observer kind, gain, poles (z-plane when ``discrete``), measured outputs.
    Ts, discrete, delay
        Sample time [s] (None: continuous loop), designed in discrete time, one sample of delay.
    Phi, Gamma : ndarray
        The zero-order-hold discretisation of the design model at Ts (discrete designs).
    angle_pid, cart_pid : PID
        PID gains.
    swing_up : dict
        The swing-up law's settings.
    optimiser : dict
        An optimiser's settings and what it computed once (MPC: horizon, P, the DLQR K; NMPC;
        the trajectory of ``tvlqr``).
    """

    type: str
    label: str
    design_params: Params
    motor: Motor | None = None
    plant: object | None = None
    Q: np.ndarray | None = None
    R: float | None = None
    S: np.ndarray | None = None
    K: np.ndarray | None = None
    poles: np.ndarray | None = None
    placed_poles: np.ndarray | None = None
    tracking: str | None = None
    nbar: float | None = None
    ki: float | None = None
    qi: float | None = None
    observer: str | None = None
    L: np.ndarray | None = None
    observer_poles: np.ndarray | None = None
    measured: tuple[str, ...] | None = None
    Ts: float | None = None
    discrete: bool = False
    delay: bool = False
    Phi: np.ndarray | None = None
    Gamma: np.ndarray | None = None
    angle_pid: object | None = None
    cart_pid: object | None = None
    swing_up: dict | None = None
    #: an optimiser's settings and what it computed once (MPC: horizon, P, the DLQR K; NMPC; trajectory)
    optimiser: dict | None = None

    def as_dict(self) -> dict:
        """JSON-ready: arrays as lists, complex numbers as [re, im], what does not apply left out."""
        out: dict = {"type": self.type, "label": self.label, "design_parameters": self.design_params.as_dict()}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name in ("type", "label", "design_params", "plant") or v is None:
                continue
            if f.name == "motor":
                out["motor"] = v.as_dict() | {"force_gain_N_per_V": v.force_gain, "damping_N_s_per_m": v.damping}
                continue
            if f.name in ("angle_pid", "cart_pid"):
                v = dataclasses.asdict(v)
            elif f.name.endswith("poles"):
                v = [[float(p.real), float(p.imag)] for p in np.asarray(v, dtype=complex)]
            elif isinstance(v, np.ndarray):
                v = v.tolist()
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


def build(spec: ScenarioSpec):
    """The controller of ``spec`` and its design record, designed once.

    Parameters
    ----------
    spec : ScenarioSpec
        The validated scenario.

    Returns
    -------
    (Controller, DesignRecord)
    """
    model = spec.design_model()
    params = model.params()
    try:
        ctrl, record = _build(spec, params)
    except ScenarioError:
        raise
    except InvpendError as exc:
        raise ScenarioError(f"controller: {exc}") from None
    return ctrl, dataclasses.replace(record, motor=spec.plant.motor_model())


def _build(spec: ScenarioSpec, params: Params):
    c, states = spec.controller, PROBLEM4.states
    if c.type in ("lqr", "place", "gain", "swing-up"):
        return _state_feedback(spec, params)
    if c.type in ("mpc", "nmpc", "tvlqr"):
        return _optimiser(spec, params)
    if c.type == "pid":
        pid = PID(kp=c.kp, ki=c.ki, kd=c.kd, tau=c.tau)
        return controllers.angle_pid(pid, states), DesignRecord("pid", "angle PID", params, angle_pid=pid)
    if c.type == "double-pid":
        gains = DoublePIDGains(PID(**c.angle.model_dump()), PID(**c.cart.model_dump()))
        record = DesignRecord("double-pid", "double PID", params, angle_pid=gains.angle, cart_pid=gains.cart)
        return controllers.double_pid(gains, states), record
    return controllers.none(states), DesignRecord("none", "none", params)


def _state_feedback(spec: ScenarioSpec, params: Params):
    """lqr, place, gain (and the LQR that catches a swing-up): the gain, its tracking,
    an optional observer, continuous or designed in discrete time."""
    c, states = spec.controller, PROBLEM4.states
    kind = "lqr" if c.type == "swing-up" else c.type
    track = getattr(c, "tracking", "reference-state")
    discrete = getattr(c, "discrete", False)
    obs = getattr(c, "observer", None)
    Ts = spec.sampling.time
    plant = matrices(params, input=spec.plant.input, motor=spec.plant.motor_model())
    if not (kind in ("lqr", "gain") and Ts is None and obs is None and track == "reference-state"):
        plant = plant.to_control()  # python-control's StateSpace where more than a full-state gain is designed
    base = dict(design_params=params, plant=plant, tracking=track, discrete=discrete, Ts=Ts, delay=spec.sampling.delay)
    base["swing_up"] = c.settings() if c.type == "swing-up" else None
    Q = R = None
    if kind == "lqr":
        Q, R = c.Q(), c.r
        base |= {"Q": Q, "R": R}
    if track == "integral":
        il = tracking.integral_lqr(plant, Q=Q, R=[[R]], qi=c.qi)
        record = DesignRecord(c.type, "LQR + integral", K=il.K, ki=il.ki, qi=c.qi, poles=il.closed_loop_poles, **base)
        return controllers.integral_state_feedback(il.K, il.ki, states), record
    plant_d = digital.discretize(plant, Ts) if discrete else None
    if plant_d is not None:
        base |= {"Phi": np.asarray(plant_d.A), "Gamma": np.asarray(plant_d.B)}
    S = placed = None
    if kind == "lqr":
        design = digital.dlqr(plant, Ts, Q=Q, R=[[R]]) if discrete else lqr(plant, Q=Q, R=[[R]])
        K, S = design.K, design.S
    elif kind == "place":
        placed = complex_poles(c.poles)
        K = estimation.place_state_feedback(*((plant_d, np.exp(placed * Ts)) if discrete else (plant, placed)))
    else:
        K = c.K
    K = np.asarray(K, dtype=float).reshape(1, 4)
    A, B = (plant_d.A, plant_d.B) if discrete else (plant.A, plant.B)
    poles = np.sort_complex(np.linalg.eigvals(np.asarray(A) - np.asarray(B) @ K))
    base |= {"K": K[0], "S": S, "poles": poles, "placed_poles": placed}
    label = {"lqr": "LQR", "place": "placed", "gain": "K"}[kind]
    if obs is None:
        if discrete:
            return controllers.discrete_state_feedback(K, states, Ts), DesignRecord(c.type, "digital LQR", **base)
        nb = tracking.nbar(plant, K) if track == "nbar" else None
        ctrl = controllers.state_feedback(K, states, tracking=track, nbar=nb)
        return ctrl, DesignRecord(c.type, label, nbar=nb, **base)
    # output feedback through an observer on y = [theta, x]
    if obs.type == "kalman":
        qn, rn = np.diag(obs.qn_diag), np.diag(obs.rn_diag)
        if discrete:
            L, opoles = digital.discrete_kalman(plant_d, qn, rn)
        else:
            ob = estimation.kalman(plant, qn, rn)
            L, opoles = ob.L, ob.poles
    else:
        wanted = complex_poles(obs.poles)
        if discrete:
            L, opoles = digital.place_discrete_observer(plant_d, np.exp(wanted * Ts))
        else:
            ob = estimation.place_observer(plant, wanted)
            L, opoles = ob.L, ob.poles
    base |= {"observer": obs.type, "L": np.asarray(L), "observer_poles": opoles}
    base["measured"] = tuple(plant.output_labels)
    if discrete:
        ctrl = controllers.discrete_observer_feedback(K, L, plant_d, Ts, delay=spec.sampling.delay)
        return ctrl, DesignRecord(c.type, "digital LQG", **base)
    return controllers.observer_feedback(K, L, plant), DesignRecord(c.type, "LQG", **base)


def _optimiser(spec: ScenarioSpec, params: Params):
    """The linear MPC, the NMPC or the trajectory + TVLQR tracker (run by the Python sampled loop)."""
    c, Ts, u_max = spec.controller, spec.sampling.time, spec.u_max()
    x_max = c.x_max if c.x_max is not None else spec.x_limit()
    base = dict(design_params=params, Ts=Ts, delay=spec.sampling.delay)
    if c.type == "mpc":
        Q, R = c.Q(), c.r
        lin = linearize(params, input=spec.plant.input, motor=spec.plant.motor_model())  # V or N: generic in B
        d = mpc_design(
            lin, Ts, N=c.horizon, Q=Q, R=[[R]], u_max=u_max, x_max=x_max,
            theta_max=c.theta_max if c.theta_max is not None else float("inf"),
        )  # fmt: skip
        ctrl = LinearMPC(d, eps=c.eps)
        record = DesignRecord("mpc", "linear MPC", Q=Q, R=R, S=d.P, K=d.K[0], Phi=d.Phi, Gamma=d.Gamma, **base)
    elif c.type == "nmpc":
        ctrl = NonlinearMPC(
            params, Ts, N=c.horizon, u_max=u_max, x_max=x_max, weights=NMPCWeights(**c.weights.model_dump()),
            substeps=c.substeps, max_iter=c.max_iter, input=spec.plant.input,
        )  # fmt: skip
        record = DesignRecord("nmpc", "NMPC", **base)
    else:
        Q, R = c.Q(), c.r
        ctrl = trajopt_tvlqr(
            params, Ts, objective=c.objective, duration=c.trajectory_duration, N=c.knots, u_max=u_max, x_max=x_max,
            Q=Q, R=R,
        )  # fmt: skip
        record = DesignRecord("tvlqr", "trajopt + TVLQR", Q=Q, R=R, K=ctrl.K_up, **base)
    settings = {k: v for k, v in ctrl.gains.items() if k not in ("label", "diagram")}
    return ctrl, dataclasses.replace(record, optimiser=settings)
