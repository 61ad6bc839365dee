"""TOML scenario files -> validated :class:`Scenario` objects.

A scenario describes one closed-loop simulation: the plant (parameters and
model options), the controller and its gains or weights, the initial state,
the reference, disturbances, noise, saturation, sampling, duration and output
rate.  Every key is checked: an unknown key, a wrong type or an out-of-range
value is a :class:`ScenarioError` naming the key.  Examples ship with the
package (``invpend simulate --list``); see ``data/scenarios/*.toml``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputFileError, InvpendError
from ..params import PARAMETER_NAMES, PENDULUMS, PRESETS, Params, build_params

CONTROLLERS = ("lqr", "place", "gain", "pid", "double-pid", "swing-up", "mpc", "nmpc", "tvlqr", "none")
DISTURBANCES = ("step", "pulse", "impulse", "series")
STATE_KEYS = ("theta", "theta_dot", "x", "x_dot", "phi", "phi_dot")
#: bounds that keep a run finite: times [s] and forces [N]
MAX_TIME, MAX_FORCE = 1e6, 1e6
#: output samples of one run (trajectory.csv rows)
MAX_SAMPLES = 2e6
DISTURBANCE_KEYS = {
    "step": {"kind", "start", "magnitude"},
    "pulse": {"kind", "start", "magnitude", "width"},
    "impulse": {"kind", "start", "area", "width"},
    "series": {"kind", "times", "values"},
}
#: the keys each controller type reads
CONTROLLER_TYPE_KEYS = {
    "lqr": {"q_diag", "q", "r", "tracking", "qi", "discrete", "observer"},
    "place": {"poles", "tracking", "discrete", "observer"},
    "gain": {"K", "tracking", "discrete", "observer"},
    "pid": {"kp", "ki", "kd", "tau"},
    "double-pid": {"angle", "cart"},
    "swing-up": {"q_diag", "q", "r", "k", "a_max", "kx", "kv", "theta_switch", "rate_switch"},
    "mpc": {"q_diag", "q", "r", "horizon", "x_max", "theta_max", "eps"},
    "nmpc": {"horizon", "x_max", "substeps", "max_iter", "weights"},
    "tvlqr": {"q_diag", "q", "r", "objective", "trajectory_duration", "knots", "x_max"},
    "none": set(),
}


def _number_like(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


class ScenarioError(InputFileError):
    """A scenario file is malformed or has an invalid value."""


class _Table:
    """One TOML table being validated; every read key is remembered."""

    def __init__(self, data, where: str, allowed: set[str]):
        if not isinstance(data, dict):
            raise ScenarioError(f"{where} must be a table")
        self.data, self.where = data, where
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ScenarioError(
                f"unknown key {self._key(unknown[0])!r}; allowed in {where}: {', '.join(sorted(allowed))}"
            )

    def _key(self, key: str) -> str:
        return key if self.where in ("the scenario", "the sweep") else f"{self.where}.{key}"

    def has(self, key: str) -> bool:
        return key in self.data

    def number(self, key, default=None, *, lo=None, lo_open=False, hi=None, required=False) -> float | None:
        if key not in self.data:
            if required:
                raise ScenarioError(f"missing key {self._key(key)!r}")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ScenarioError(f"{self._key(key)} must be a finite number, got {v!r}")
        v = float(v)
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise ScenarioError(f"{self._key(key)} must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            raise ScenarioError(f"{self._key(key)} must be <= {hi:g}, got {v:g}")
        return v

    def integer(self, key, default: int) -> int:
        v = self.data.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{self._key(key)} must be an integer, got {v!r}")
        return v

    def boolean(self, key, default: bool) -> bool:
        v = self.data.get(key, default)
        if not isinstance(v, bool):
            raise ScenarioError(f"{self._key(key)} must be true or false, got {v!r}")
        return v

    def string(self, key, default: str | None, choices=None) -> str | None:
        v = self.data.get(key, default)
        if v is None:
            return None
        if not isinstance(v, str):
            raise ScenarioError(f"{self._key(key)} must be a string, got {v!r}")
        if choices is not None and v not in choices:
            raise ScenarioError(f"{self._key(key)} must be one of {', '.join(choices)}, got {v!r}")
        return v

    def numbers(self, key, length: int | None = None) -> list[float] | None:
        if key not in self.data:
            return None
        v = self.data[key]
        if not isinstance(v, list) or not all(isinstance(e, int | float) and not isinstance(e, bool) for e in v):
            raise ScenarioError(f"{self._key(key)} must be a list of numbers")
        if length is not None and len(v) != length:
            raise ScenarioError(f"{self._key(key)} must have {length} entries, got {len(v)}")
        if not all(math.isfinite(e) for e in v):
            raise ScenarioError(f"{self._key(key)} contains a non-finite entry")
        return [float(e) for e in v]

    def matrix(self, key, shape: tuple[int, int]) -> np.ndarray | None:
        if key not in self.data:
            return None
        v = self.data[key]
        ok = isinstance(v, list) and all(
            isinstance(r, list) and all(isinstance(e, int | float) and not isinstance(e, bool) for e in r) for r in v
        )
        if not ok:
            raise ScenarioError(f"{self._key(key)} must be a list of rows of numbers")
        if len({len(r) for r in v}) > 1:
            raise ScenarioError(f"{self._key(key)} has rows of different lengths")
        arr = np.array(v, dtype=float)
        if arr.shape != shape:
            raise ScenarioError(f"{self._key(key)} must be {shape[0]}x{shape[1]}, got {len(v)} rows")
        return arr

    def table(self, key, allowed: set[str]) -> _Table:
        return _Table(self.data.get(key, {}), self._key(key), allowed)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    ``loop`` is the :class:`invpend.sim.loop.Loop` to run from ``z0`` for
    ``duration`` seconds; ``understood`` is the scenario with every default
    filled in (written to summary.json).
    """

    name: str
    description: str
    loop: object
    z0: np.ndarray
    duration: float
    output_dt: float
    rtol: float
    atol: float
    design_params: Params
    analysis: dict
    understood: dict

    def replace(self, **changes) -> Scenario:
        return dataclasses.replace(self, **changes)


def _params(t: _Table) -> tuple[Params, dict]:
    preset = t.string("preset", "problem4", tuple(PRESETS))
    sets = t.table("set", set(PARAMETER_NAMES))
    overrides = {k: sets.number(k) for k in sets.data}
    pendulum = t.string("pendulum", "inertia", PENDULUMS)
    preset_file = t.string("preset_file", None)  # a preset TOML (invpend identify writes one), path as given
    try:
        params = build_params(preset, overrides, pendulum, preset_file)
    except InvpendError as exc:
        raise ScenarioError(f"{t.where}: {exc}") from None
    info = {"preset": preset, "set": overrides, "pendulum": pendulum}
    return params, info | ({"preset_file": preset_file} if preset_file is not None else {})


def _pid(t: _Table, defaults: tuple[float, float, float]):
    from ..design.pid import PID

    return PID(
        kp=t.number("kp", defaults[0]),
        ki=t.number("ki", defaults[1]),
        kd=t.number("kd", defaults[2]),
        tau=t.number("tau", 0.0, lo=0.0),
    )


def _poles_list(t: _Table, key: str, n: int) -> list[complex] | None:
    """Poles as numbers or [re, im] pairs."""
    if not t.has(key):
        return None
    v = t.data[key]
    out = []
    if isinstance(v, list):
        for e in v:
            if _number_like(e):
                out.append(complex(e))
            elif isinstance(e, list) and len(e) == 2 and all(_number_like(x) for x in e):
                out.append(complex(e[0], e[1]))
            else:
                out = None
                break
    if not out or len(out) != n:
        raise ScenarioError(f"{t._key(key)} must be {n} poles, each a number or [re, im]")
    return out


def _weights(t: _Table, info: dict) -> tuple[np.ndarray, float]:
    """The LQR (and MPC) weights Q (q_diag or q, default the identity) and r (default 1)."""
    q_diag = t.numbers("q_diag", 4)
    Qm = t.matrix("q", (4, 4))
    if q_diag is not None and Qm is not None:
        raise ScenarioError(f"{t.where}: give q_diag or q, not both")
    Q = np.diag(q_diag) if q_diag is not None else (Qm if Qm is not None else np.eye(4))
    R = t.number("r", 1.0, lo=0.0, lo_open=True)
    info |= {"Q": Q.tolist(), "R": R}
    return Q, R


def _mpc(t: _Table, design_params: Params, input: str, Ts: float, u_max: float, x_limit: float, info: dict):
    """The linear MPC (OSQP): weights as the LQR's, the force bound from actuator.max_force,
    the cart bound from controller.x_max (default limits.x)."""
    from ..design.mpc import LinearMPC, mpc_design
    from ..models.linear import linearize

    Q, R = _weights(t, info)
    x_max = t.number("x_max", x_limit, lo=0.0, lo_open=True)
    theta_max = t.number("theta_max", math.inf, lo=0.0, lo_open=True)
    horizon = t.integer("horizon", 20)
    eps = t.number("eps", 1e-5, lo=1e-14, hi=1e-1)
    try:
        design = mpc_design(
            linearize(design_params, input=input),
            Ts,
            N=horizon,
            Q=Q,
            R=[[R]],
            u_max=u_max,
            x_max=x_max,
            theta_max=theta_max,
        )
    except InvpendError as exc:
        raise ScenarioError(f"{t.where}: {exc}") from None
    info |= design.as_dict() | {"eps": eps, "solver": "OSQP"}
    return LinearMPC(design, eps=eps)


def _nmpc(t: _Table, design_params: Params, input: str, Ts: float, u_max: float, x_limit: float, info: dict):
    """The nonlinear MPC (CasADi, IPOPT): force bound actuator.max_force, cart bound x_max (default limits.x)."""
    from ..design.nmpc import NMPCWeights, NonlinearMPC

    if not math.isfinite(u_max) or not math.isfinite(x_limit) and not t.has("x_max"):
        raise ScenarioError("controller type 'nmpc' needs actuator.max_force and limits.x (or controller.x_max)")
    d0 = NMPCWeights()
    wt = t.table("weights", set(dataclasses.asdict(d0)))
    weights = NMPCWeights(**{k: wt.number(k, v, lo=0.0, hi=1e6) for k, v in dataclasses.asdict(d0).items()})
    horizon, substeps, max_iter = t.integer("horizon", 30), t.integer("substeps", 1), t.integer("max_iter", 15)
    if not 1 <= substeps <= 20 or not 1 <= max_iter <= 1000:
        raise ScenarioError(f"{t.where}: substeps must be in [1, 20] and max_iter in [1, 1000]")
    try:
        ctrl = NonlinearMPC(
            design_params, Ts, N=horizon, u_max=u_max, x_max=t.number("x_max", x_limit, lo=0.0, lo_open=True),
            weights=weights, substeps=substeps, max_iter=max_iter, input=input,
        )  # fmt: skip
    except InvpendError as exc:
        raise ScenarioError(f"{t.where}: {exc}") from None
    info |= {k: v for k, v in ctrl.gains.items() if k not in ("label", "diagram")}
    return ctrl


def _tvlqr(t: _Table, design_params: Params, input: str, Ts: float, u_max: float, x_limit: float, info: dict):
    """A collocated swing-up on the design model tracked by TVLQR, then the upright LQR (same Q, r)."""
    from ..design.trajopt import trajopt_tvlqr

    if input != "force":
        raise ScenarioError("controller type 'tvlqr' needs the force input (plant.input = 'force')")
    if not math.isfinite(u_max) or not math.isfinite(x_limit) and not t.has("x_max"):
        raise ScenarioError("controller type 'tvlqr' needs actuator.max_force and limits.x (or controller.x_max)")
    Q, R = _weights(t, info)
    try:
        ctrl = trajopt_tvlqr(
            design_params, Ts, objective=t.string("objective", "effort", ("effort", "time")),
            duration=t.number("trajectory_duration", 2.0, lo=0.0, lo_open=True, hi=60.0),
            N=t.integer("knots", 60), u_max=u_max, x_max=t.number("x_max", x_limit, lo=0.0, lo_open=True),
            Q=Q, R=R,
        )  # fmt: skip
    except InvpendError as exc:
        raise ScenarioError(f"{t.where}: {exc}") from None
    info |= {k: v for k, v in ctrl.gains.items() if k not in ("label", "diagram")}
    return ctrl


def _state_feedback(t: _Table, kind: str, design, states, Ts, info: dict, delay: bool = False):
    """State feedback (lqr, place, gain), its tracking, an optional observer,
    continuous or designed in discrete time."""
    from ..design import controllers, digital, estimation, tracking
    from ..design.lqr import lqr

    track = t.string("tracking", "reference-state", ("reference-state", "nbar", "none", "integral"))
    discrete = t.boolean("discrete", False)
    if discrete and Ts is None:
        raise ScenarioError(f"{t.where}.discrete needs sampling.time")
    obs_t = t.table("observer", {"type", "qn_diag", "rn_diag", "poles"}) if t.has("observer") else None
    if obs_t is not None:
        otype = obs_t.string("type", "kalman", ("kalman", "place"))
        wrong = sorted(set(obs_t.data) & ({"poles"} if otype == "kalman" else {"qn_diag", "rn_diag"}))
        if wrong:
            raise ScenarioError(f"key {obs_t._key(wrong[0])!r} does not apply to observer type {otype!r}")
    if t.has("qi") and track != "integral":
        raise ScenarioError(f"{t.where}.qi is the integral weight: it needs tracking = 'integral'")
    Q = R = None
    if kind == "lqr":
        Q, R = _weights(t, info)
    if track == "integral":
        if discrete or obs_t is not None:
            raise ScenarioError(f"{t.where}: integral tracking is available for continuous full-state feedback only")
        if kind != "lqr":
            raise ScenarioError(f"{t.where}: integral tracking needs type = 'lqr' (an augmented LQR design)")
        il = tracking.integral_lqr(design, Q=Q, R=[[R]], qi=t.number("qi", 1.0, lo=0.0, lo_open=True))
        info |= {
            "K": il.K.tolist(),
            "ki": il.ki,
            "tracking": "integral",
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in il.closed_loop_poles],
        }
        return controllers.integral_state_feedback(il.K, il.ki, states)
    # the state-feedback gain
    plant_d = digital.discretize(design, Ts) if discrete else None
    if kind == "lqr":
        K = digital.dlqr(design, Ts, Q=Q, R=[[R]]).K if discrete else lqr(design, Q=Q, R=[[R]]).K
    elif kind == "place":
        poles = _poles_list(t, "poles", 4)
        if poles is None:
            raise ScenarioError(f"missing key '{t.where}.poles' (4 closed-loop poles, s-plane)")
        if discrete:
            K = estimation.place_state_feedback(plant_d, np.exp(np.asarray(poles) * Ts))
        else:
            K = estimation.place_state_feedback(design, poles)
        info["poles"] = [[p.real, p.imag] for p in poles]
    else:
        K = t.numbers("K", 4)
        if K is None:
            raise ScenarioError(f"missing key '{t.where}.K' (the state-feedback gain, u = -K (z - z_ref))")
    K = np.asarray(K, dtype=float).reshape(1, 4)
    info |= {"K": K[0].tolist(), "tracking": track, "discrete": discrete}
    if obs_t is None:
        if discrete:
            if track != "reference-state":
                raise ScenarioError(f"{t.where}: a discrete design uses tracking = 'reference-state'")
            A_cl = np.asarray(plant_d.A) - np.asarray(plant_d.B) @ K
            info["closed_loop_poles_z"] = [[float(p.real), float(p.imag)] for p in np.linalg.eigvals(A_cl)]
            return controllers.discrete_state_feedback(K, states, Ts)
        A_cl = np.asarray(design.A) - np.asarray(design.B) @ K
        info["closed_loop_poles"] = [[float(p.real), float(p.imag)] for p in np.sort_complex(np.linalg.eigvals(A_cl))]
        nb = tracking.nbar(design, K) if track == "nbar" else None
        if nb is not None:
            info["nbar"] = nb
        label = {"lqr": "LQR", "place": "placed", "gain": "K"}[kind]
        return controllers.state_feedback(K, states, kind_label=label, tracking=track, nbar=nb)
    # output feedback through an observer on y = [theta, x]
    if track != "reference-state":
        raise ScenarioError(f"{t.where}: with an observer, tracking is 'reference-state'")
    otype = obs_t.string("type", "kalman", ("kalman", "place"))
    if otype == "kalman":
        qn = obs_t.numbers("qn_diag", 4) or [1.0, 1.0, 1.0, 1.0]
        rn = obs_t.numbers("rn_diag", 2) or [1e-4, 1e-4]
        info["observer"] = {"type": "kalman", "qn_diag": qn, "rn_diag": rn}
        if discrete:
            L, opoles = digital.discrete_kalman(plant_d, np.diag(qn), np.diag(rn))
        else:
            ob = estimation.kalman(design, np.diag(qn), np.diag(rn))
            L, opoles = ob.L, ob.poles
    else:
        poles = _poles_list(obs_t, "poles", 4)
        if poles is None:
            raise ScenarioError(f"missing key '{obs_t.where}.poles' (4 observer poles, s-plane)")
        info["observer"] = {"type": "place", "poles": [[p.real, p.imag] for p in poles]}
        if discrete:
            L, opoles = digital.place_discrete_observer(plant_d, np.exp(np.asarray(poles) * Ts))
        else:
            ob = estimation.place_observer(design, poles)
            L, opoles = ob.L, ob.poles
    info["L"] = np.asarray(L).tolist()
    info["observer_poles" + ("_z" if discrete else "")] = [[float(p.real), float(p.imag)] for p in opoles]
    if discrete:
        return controllers.discrete_observer_feedback(K, L, plant_d, Ts, delay=delay)
    return controllers.observer_feedback(K, L, design)


def _controller(t: _Table, plant_params: Params, input: str, Ts: float | None, delay: bool = False):
    """(Controller, design parameters, understood dict)."""
    from ..conventions import PROBLEM4
    from ..design import controllers
    from ..design.pid import DoublePIDGains
    from ..models.linear import matrices

    kind = t.string("type", "lqr", CONTROLLERS)
    extra = sorted(set(t.data) - {"type", "design"} - CONTROLLER_TYPE_KEYS[kind])
    if extra:
        raise ScenarioError(
            f"key {t._key(extra[0])!r} does not apply to controller type {kind!r} "
            f"(its keys: {', '.join(sorted(CONTROLLER_TYPE_KEYS[kind])) or 'none'})"
        )
    states = PROBLEM4.states
    design_params, design_info = plant_params, "the plant"
    if t.has("design"):
        design_params, design_info = _params(t.table("design", {"preset", "set", "pendulum"}))
    out: dict = {"type": kind, "design_model": design_info}

    def linearize(params, input):  # plain arrays where a continuous full-state gain is all that is designed
        lin = matrices(params, input=input)
        light = kind in ("lqr", "gain") and Ts is None and not t.has("observer")
        return lin if light and t.data.get("tracking", "reference-state") == "reference-state" else lin.to_control()

    try:
        if kind in ("lqr", "place", "gain"):
            ctrl = _state_feedback(t, kind, linearize(design_params, input=input), states, Ts, out, delay)
        elif kind == "swing-up":
            if Ts is not None:
                raise ScenarioError("swing-up runs with a continuous controller: drop sampling.time")
            # the catching controller is an LQR designed like type = "lqr"
            ctrl = _state_feedback(t, "lqr", linearize(design_params, input=input), states, None, out)
        elif kind in ("mpc", "nmpc", "tvlqr"):
            if Ts is None:
                raise ScenarioError(f"controller type {kind!r} needs sampling.time (the MPC's sample time)")
            ctrl = None  # built in parse(), once the force and track limits are known
        elif kind == "pid":
            pid = _pid(t, (100.0, 1.0, 30.0))
            ctrl = controllers.angle_pid(pid, states)
            out |= {"kp": pid.kp, "ki": pid.ki, "kd": pid.kd, "tau": pid.tau, "acts_on": "phi = -theta"}
        elif kind == "double-pid":
            defaults = DoublePIDGains()
            keys = {"kp", "ki", "kd", "tau"}
            a, c = defaults.angle, defaults.cart
            angle = _pid(t.table("angle", keys), (a.kp, a.ki, a.kd))
            cart = _pid(t.table("cart", keys), (c.kp, c.ki, c.kd))
            ctrl = controllers.double_pid(DoublePIDGains(angle, cart), states)
            out |= {"angle": dataclasses.asdict(angle), "cart": dataclasses.asdict(cart)}
        else:
            ctrl = controllers.none(states)
    except ScenarioError:
        raise
    except InvpendError as exc:
        raise ScenarioError(f"{t.where}: {exc}") from None
    return ctrl, design_params, out


CONTROLLER_KEYS = {
    "type",
    "design",
    "q_diag",
    "q",
    "r",
    "K",
    "kp",
    "ki",
    "kd",
    "tau",
    "angle",
    "cart",
    "poles",
    "tracking",
    "qi",
    "discrete",
    "observer",
    "k",
    "a_max",
    "kx",
    "kv",
    "theta_switch",
    "rate_switch",
    "horizon",
    "x_max",
    "theta_max",
    "eps",
    "substeps",
    "max_iter",
    "weights",
    "objective",
    "trajectory_duration",
    "knots",
}
TOP_KEYS = {
    "name",
    "description",
    "plant",
    "controller",
    "initial",
    "reference",
    "disturbance",
    "noise",
    "actuator",
    "sampling",
    "simulation",
    "limits",
    "analysis",
}


def parse(data: dict, *, name: str = "scenario") -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML)."""
    from ..sim.loop import Disturbance, Loop

    top = _Table(data, "the scenario", TOP_KEYS)
    name = top.string("name", name)
    description = top.string("description", "")
    plant_t = top.table("plant", {"preset", "preset_file", "set", "pendulum", "input", "model"})
    params, plant_info = _params(plant_t)
    input = plant_t.string("input", "force", ("force", "acceleration"))
    model = plant_t.string("model", "nonlinear", ("nonlinear", "linear"))
    plant_info |= {"input": input, "model": model, "parameters": params.as_dict()}

    samp = top.table("sampling", {"time", "delay"})
    Ts = samp.number("time", None, lo=0.0, lo_open=True)
    delay = samp.boolean("delay", False)
    if delay and Ts is None:
        raise ScenarioError("sampling.delay needs sampling.time")
    ctrl, design_params, ctrl_info = _controller(top.table("controller", CONTROLLER_KEYS), params, input, Ts, delay)

    init = top.table("initial", set(STATE_KEYS))
    if init.has("theta") and init.has("phi"):
        raise ScenarioError("initial: give theta or phi, not both")
    if init.has("theta_dot") and init.has("phi_dot"):
        raise ScenarioError("initial: give theta_dot or phi_dot, not both")
    z0 = np.zeros(4)
    for key in STATE_KEYS:
        v = init.number(key, lo=-1e3, hi=1e3)
        if v is None:
            continue
        idx = {"theta": 0, "phi": 0, "theta_dot": 1, "phi_dot": 1, "x": 2, "x_dot": 3}[key]
        z0[idx] = -v if key.startswith("phi") else v

    ref_t = top.table("reference", {"x", "steps"})
    if ref_t.has("x") and ref_t.has("steps"):
        raise ScenarioError("reference: give x or steps, not both")
    reference = ((0.0, ref_t.number("x", 0.0)),)
    if ref_t.has("steps"):
        steps = ref_t.data["steps"]
        ok = (
            isinstance(steps, list)
            and steps
            and all(isinstance(s, list) and len(s) == 2 and all(_number_like(v) for v in s) for s in steps)
        )
        if not ok:
            raise ScenarioError("reference.steps must be a list of [time, x] pairs")
        reference = tuple((float(a), float(b)) for a, b in steps)
        if not all(0 <= a <= MAX_TIME and math.isfinite(b) for a, b in reference):
            # a step at infinity never acts: there is no run in which it means something
            raise ScenarioError(f"reference.steps: times must be in [0, {MAX_TIME:g}] s and positions finite")
        times = [a for a, _ in reference]
        if any(t < 0 for t in times) or any(b <= a for a, b in zip(times, times[1:])):
            raise ScenarioError("reference.steps times must be >= 0 and strictly increasing")

    dist_data = data.get("disturbance", [])
    if isinstance(dist_data, dict):
        dist_data = [dist_data]
    if not isinstance(dist_data, list):
        raise ScenarioError("disturbance must be a table or an array of tables ([[disturbance]])")
    disturbances = []
    for i, d in enumerate(dist_data):
        if not isinstance(d, dict):
            raise ScenarioError(f"disturbance[{i}] must be a table")
        kind = _Table(d, f"disturbance[{i}]", set(d)).string("kind", None, DISTURBANCES)
        if kind is None:
            raise ScenarioError(f"missing key 'disturbance[{i}].kind' ({', '.join(DISTURBANCES)})")
        dt = _Table(d, f"disturbance[{i}]", DISTURBANCE_KEYS[kind])
        if input != "force":
            raise ScenarioError("disturbance forces need the force input (plant.input = 'force')")
        width_default = 1e-3
        dist = Disturbance(
            kind=kind,
            start=dt.number("start", 0.0, lo=0.0, hi=MAX_TIME),
            magnitude=dt.number("magnitude", 0.0, lo=-MAX_FORCE, hi=MAX_FORCE),
            width=dt.number("width", width_default, lo=0.0, lo_open=True, hi=MAX_TIME),
            area=dt.number("area", 0.0, lo=-MAX_FORCE, hi=MAX_FORCE),
            times=tuple(dt.numbers("times") or ()),
            values=tuple(dt.numbers("values") or ()),
        )
        if kind in ("pulse", "impulse") and not dist.start + dist.width > dist.start:
            raise ScenarioError(f"disturbance[{i}].width is too short to represent at start = {dist.start:g} s")
        if kind == "impulse" and abs(dist.area / dist.width) > MAX_FORCE:
            raise ScenarioError(f"disturbance[{i}]: area / width exceeds {MAX_FORCE:g} N; widen the pulse")
        if kind == "series" and (
            any(abs(v) > MAX_FORCE for v in dist.values) or any(not 0 <= t <= MAX_TIME for t in dist.times)
        ):
            raise ScenarioError(
                f"disturbance[{i}]: series times must be in [0, {MAX_TIME:g}] s, |values| <= {MAX_FORCE:g} N"
            )
        if kind == "series":
            if not dist.times or len(dist.times) != len(dist.values):
                raise ScenarioError(f"disturbance[{i}]: a series needs times and values of the same length")
            if any(b <= a for a, b in zip(dist.times, dist.times[1:])):
                raise ScenarioError(f"disturbance[{i}].times must increase")
        disturbances.append(dist)

    act = top.table("actuator", {"max_force"})
    u_max = act.number("max_force", math.inf, lo=0.0, lo_open=True)
    noise_t = top.table("noise", {"seed", "theta", "theta_dot", "x", "x_dot"})
    noise_std = tuple(noise_t.number(k, 0.0, lo=0.0) for k in ("theta", "theta_dot", "x", "x_dot"))
    seed = noise_t.integer("seed", 0)
    if seed < 0:
        raise ScenarioError(f"noise.seed must be >= 0, got {seed}")
    if any(noise_std) and Ts is None:
        raise ScenarioError("noise needs a sampled controller (sampling.time): it is added at the sample instants")
    sim = top.table("simulation", {"duration", "output_dt", "rtol", "atol"})
    duration = sim.number("duration", 10.0, lo=0.0, lo_open=True, hi=MAX_TIME)
    output_dt = sim.number("output_dt", 1e-3, lo=0.0, lo_open=True)
    if output_dt > duration:
        raise ScenarioError("simulation.output_dt must not exceed simulation.duration")
    if duration / output_dt > MAX_SAMPLES:  # 1e6 s at 1 ms would be 1e9 rows of trajectory.csv
        raise ScenarioError(
            f"simulation.duration / simulation.output_dt = {duration / output_dt:.3g} output samples; "
            f"at most {MAX_SAMPLES:g}: raise output_dt"
        )
    rtol = sim.number("rtol", 1e-10, lo=1e-14, hi=1e-2)
    atol = sim.number("atol", 1e-12, lo=1e-16, hi=1.0)
    lim = top.table("limits", {"theta", "x"})
    theta_limit = lim.number("theta", math.pi / 2, lo=0.0, lo_open=True)
    x_limit = lim.number("x", math.inf, lo=0.0, lo_open=True)
    if ctrl_info["type"] == "mpc":
        ctrl = _mpc(top.table("controller", CONTROLLER_KEYS), design_params, input, Ts, u_max, x_limit, ctrl_info)
    if ctrl_info["type"] in ("nmpc", "tvlqr"):
        build = _nmpc if ctrl_info["type"] == "nmpc" else _tvlqr
        ctrl = build(top.table("controller", CONTROLLER_KEYS), design_params, input, Ts, u_max, x_limit, ctrl_info)
        if model != "nonlinear":
            raise ScenarioError(f"controller type {ctrl_info['type']!r} runs on the nonlinear plant (plant.model)")
        if not lim.has("theta"):
            theta_limit = math.inf  # it swings up from anywhere
    swing = None
    if ctrl_info["type"] == "swing-up":
        from ..sim.loop import SwingUp

        ct = top.table("controller", CONTROLLER_KEYS)
        d0 = SwingUp()
        swing = SwingUp(
            k=ct.number("k", d0.k, lo=0.0, lo_open=True, hi=1e4),
            a_max=ct.number("a_max", d0.a_max, lo=0.0, lo_open=True, hi=1e3),
            kx=ct.number("kx", d0.kx, lo=0.0, hi=1e4),
            kv=ct.number("kv", d0.kv, lo=0.0, hi=1e4),
            theta_switch=ct.number("theta_switch", d0.theta_switch, lo=0.0, lo_open=True, hi=math.pi / 2),
            rate_switch=ct.number("rate_switch", d0.rate_switch, lo=0.0, lo_open=True, hi=1e3),
        )
        ctrl_info["swing_up"] = dataclasses.asdict(swing)
        if model != "nonlinear":
            raise ScenarioError("swing-up needs the nonlinear plant (plant.model = 'nonlinear')")
        if not lim.has("theta"):
            theta_limit = math.inf  # the pendulum starts hanging down
        elif theta_limit < math.pi + abs(z0[0]):
            raise ScenarioError("limits.theta must let the pendulum swing: at least pi plus the initial angle")
    analysis_t = top.table("analysis", {"max_caught_angle", "compare_linear", "tracking_comparison", "max_sample_time"})
    analysis = {
        "max_caught_angle": analysis_t.boolean("max_caught_angle", False),
        "compare_linear": analysis_t.boolean("compare_linear", True),
        "tracking_comparison": analysis_t.boolean("tracking_comparison", False),
        "max_sample_time": analysis_t.boolean("max_sample_time", False),
    }
    if (analysis["tracking_comparison"] or analysis["max_sample_time"]) and ctrl_info["type"] != "lqr":
        raise ScenarioError("analysis.tracking_comparison and analysis.max_sample_time need controller.type = 'lqr'")
    if analysis["max_sample_time"] and (
        ctrl_info.get("discrete") or "observer" in ctrl_info or ctrl_info.get("tracking") != "reference-state"
    ):
        raise ScenarioError(
            "analysis.max_sample_time studies a continuous full-state LQR "
            "(tracking 'reference-state') run at growing Ts"
        )
    if delay and "observer" in ctrl_info and not ctrl_info.get("discrete"):
        raise ScenarioError(
            "sampling.delay with a continuous observer is not supported (its estimator would use u[k] while the "
            "plant gets u[k-1]): set controller.discrete = true for a delay-compensating digital design"
        )
    loop = Loop(
        params=params,
        controller=ctrl,
        input=input,
        plant=model,
        u_max=u_max,
        sample_time=Ts,
        delay=delay,
        disturbances=tuple(disturbances),
        reference=reference,
        noise_std=noise_std,
        noise_seed=seed,
        theta_limit=theta_limit,
        x_limit=x_limit,
        swing_up=swing,
    )
    understood = {
        "name": name,
        "description": description,
        "plant": plant_info,
        "controller": ctrl_info,
        "initial": dict(zip(("theta", "theta_dot", "x", "x_dot"), map(float, z0))),
        "reference": [list(r) for r in reference],
        "disturbance": [dataclasses.asdict(d) for d in disturbances],
        "noise": {"seed": seed, **dict(zip(("theta", "theta_dot", "x", "x_dot"), noise_std))},
        "actuator": {"max_force": None if math.isinf(u_max) else u_max},
        "sampling": {"time": Ts, "delay": delay},
        "simulation": {"duration": duration, "output_dt": output_dt, "rtol": rtol, "atol": atol},
        "limits": {
            "theta": None if math.isinf(theta_limit) else theta_limit,  # None: no limit (strict JSON has no inf)
            "x": None if math.isinf(x_limit) else x_limit,
        },
        "analysis": analysis,
    }
    return Scenario(name, description, loop, z0, duration, output_dt, rtol, atol, design_params, analysis, understood)


def package_files(folder: str) -> dict[str, Path]:
    """The TOML files shipped in ``invpend/data/<folder>``, by name."""
    root = resources.files("invpend") / "data" / folder
    return {
        Path(p.name).stem: Path(str(p))
        for p in sorted(root.iterdir(), key=lambda p: p.name)
        if p.name.endswith(".toml")
    }


def read_toml(path_or_name, shipped_files: dict[str, Path], noun: str, listing: str) -> tuple[dict, Path]:
    """A TOML file, or a shipped one by name, as (data, path); one-line errors."""
    path = Path(path_or_name)
    if not path.is_file() and str(path_or_name) in shipped_files:
        path = shipped_files[str(path_or_name)]
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        missing = "scenario file" if noun == "scenario" else noun
        raise ScenarioError(f"no {missing} {str(path)!r} ({listing}: {', '.join(shipped_files)})") from None
    except IsADirectoryError:
        raise ScenarioError(f"{str(path)!r} is a folder: give a {noun} TOML file or a shipped name") from None
    except OSError as exc:
        raise ScenarioError(f"cannot read {noun} {str(path)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"cannot read {noun} {str(path)!r}: {exc}") from None
    try:
        return tomllib.loads(text), path
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{noun} {str(path)!r} is not valid TOML: {exc}") from None


def shipped() -> dict[str, Path]:
    """The example scenarios shipped with invpend, by name."""
    return package_files("scenarios")


def load(path_or_name: str | Path) -> Scenario:
    """Load a scenario file, or a shipped scenario by name."""
    data, path = read_toml(path_or_name, shipped(), "scenario", "shipped scenarios")
    if not isinstance(data.get("controller"), dict) or "type" not in data["controller"]:
        # an empty file (or one with only a name) would otherwise run a default LQR from rest
        raise ScenarioError(
            f"{path.name}: a scenario must say at least its controller: [controller] type = "
            f"one of {', '.join(CONTROLLERS)}"
        )
    try:
        return parse(data, name=path.stem)
    except ScenarioError as exc:
        raise ScenarioError(f"{path.name}: {exc}") from None
