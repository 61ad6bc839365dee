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

from .errors import InputFileError, InvpendError
from .params import PARAMETER_NAMES, PENDULUMS, PRESETS, Params, build_params

CONTROLLERS = ("lqr", "gain", "pid", "double-pid", "none")
DISTURBANCES = ("step", "pulse", "impulse", "series")
STATE_KEYS = ("theta", "theta_dot", "x", "x_dot", "phi", "phi_dot")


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
        return key if self.where == "the scenario" else f"{self.where}.{key}"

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
        arr = np.array(v, dtype=float)
        if arr.shape != shape:
            raise ScenarioError(f"{self._key(key)} must be {shape[0]}x{shape[1]}, got {len(v)} rows")
        return arr

    def table(self, key, allowed: set[str]) -> _Table:
        return _Table(self.data.get(key, {}), self._key(key), allowed)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    ``loop`` is the :class:`invpend.simulate.Loop` to run from ``z0`` for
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
    try:
        params = build_params(preset, overrides, pendulum)
    except InvpendError as exc:
        raise ScenarioError(f"{t.where}: {exc}") from None
    return params, {"preset": preset, "set": overrides, "pendulum": pendulum}


def _pid(t: _Table, defaults: tuple[float, float, float]):
    from .design.pid import PID

    return PID(
        kp=t.number("kp", defaults[0]),
        ki=t.number("ki", defaults[1]),
        kd=t.number("kd", defaults[2]),
        tau=t.number("tau", 0.0, lo=0.0),
    )


def _controller(t: _Table, plant_params: Params, input: str):
    """(Controller, design parameters, understood dict)."""
    from .conventions import PROBLEM4
    from .design import controllers
    from .design.lqr import lqr
    from .design.pid import DoublePIDGains
    from .models.linear import linearize

    kind = t.string("type", "lqr", CONTROLLERS)
    states = PROBLEM4.states
    design_params, design_info = plant_params, "the plant"
    if t.has("design"):
        design_params, design_info = _params(t.table("design", {"preset", "set", "pendulum"}))
    out: dict = {"type": kind, "design_model": design_info}
    if kind == "lqr":
        q_diag = t.numbers("q_diag", 4)
        Q = t.matrix("q", (4, 4))
        if q_diag is not None and Q is not None:
            raise ScenarioError(f"{t.where}: give q_diag or q, not both")
        Q = np.diag(q_diag) if q_diag is not None else (Q if Q is not None else np.eye(4))
        R = t.number("r", 1.0, lo=0.0, lo_open=True)
        try:
            design = lqr(linearize(design_params, input=input), Q=Q, R=[[R]])
        except InvpendError as exc:
            raise ScenarioError(f"{t.where}: {exc}") from None
        ctrl = controllers.state_feedback(design.K, states)
        out |= {
            "Q": Q.tolist(),
            "R": R,
            "K": design.K[0].tolist(),
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in design.closed_loop_poles],
        }
    elif kind == "gain":
        K = t.numbers("K", 4)
        if K is None:
            raise ScenarioError(f"missing key '{t.where}.K' (the state-feedback gain, u = -K (z - z_ref))")
        ctrl = controllers.state_feedback(K, states, kind_label="K")
        out |= {"K": K}
    elif kind == "pid":
        pid = _pid(t, (100.0, 1.0, 30.0))
        ctrl = controllers.angle_pid(pid, states)
        out |= {"kp": pid.kp, "ki": pid.ki, "kd": pid.kd, "tau": pid.tau, "acts_on": "phi = -theta"}
    elif kind == "double-pid":
        defaults = DoublePIDGains()
        keys = {"kp", "ki", "kd", "tau"}
        a = defaults.angle
        c = defaults.cart
        angle = _pid(t.table("angle", keys), (a.kp, a.ki, a.kd))
        cart = _pid(t.table("cart", keys), (c.kp, c.ki, c.kd))
        ctrl = controllers.double_pid(DoublePIDGains(angle, cart), states)
        out |= {"angle": dataclasses.asdict(angle), "cart": dataclasses.asdict(cart)}
    else:
        ctrl = controllers.none(states)
    return ctrl, design_params, out


CONTROLLER_KEYS = {"type", "design", "q_diag", "q", "r", "K", "kp", "ki", "kd", "tau", "angle", "cart"}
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
    from .simulate import Disturbance, Loop

    top = _Table(data, "the scenario", TOP_KEYS)
    name = top.string("name", name)
    description = top.string("description", "")
    plant_t = top.table("plant", {"preset", "set", "pendulum", "input", "model"})
    params, plant_info = _params(plant_t)
    input = plant_t.string("input", "force", ("force", "acceleration"))
    model = plant_t.string("model", "nonlinear", ("nonlinear", "linear"))
    plant_info |= {"input": input, "model": model, "parameters": params.as_dict()}

    ctrl, design_params, ctrl_info = _controller(top.table("controller", CONTROLLER_KEYS), params, input)

    init = top.table("initial", set(STATE_KEYS))
    if init.has("theta") and init.has("phi"):
        raise ScenarioError("initial: give theta or phi, not both")
    z0 = np.zeros(4)
    for key in STATE_KEYS:
        v = init.number(key)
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

    dist_data = data.get("disturbance", [])
    if isinstance(dist_data, dict):
        dist_data = [dist_data]
    if not isinstance(dist_data, list):
        raise ScenarioError("disturbance must be a table or an array of tables ([[disturbance]])")
    disturbances = []
    for i, d in enumerate(dist_data):
        dt = _Table(d, f"disturbance[{i}]", {"kind", "start", "magnitude", "width", "area", "times", "values"})
        kind = dt.string("kind", None, DISTURBANCES)
        if kind is None:
            raise ScenarioError(f"missing key 'disturbance[{i}].kind' ({', '.join(DISTURBANCES)})")
        if input != "force":
            raise ScenarioError("disturbance forces need the force input (plant.input = 'force')")
        width_default = 1e-3
        dist = Disturbance(
            kind=kind,
            start=dt.number("start", 0.0, lo=0.0),
            magnitude=dt.number("magnitude", 0.0),
            width=dt.number("width", width_default, lo=0.0, lo_open=True),
            area=dt.number("area", 0.0),
            times=tuple(dt.numbers("times") or ()),
            values=tuple(dt.numbers("values") or ()),
        )
        if kind == "series":
            if not dist.times or len(dist.times) != len(dist.values):
                raise ScenarioError(f"disturbance[{i}]: a series needs times and values of the same length")
            if any(b <= a for a, b in zip(dist.times, dist.times[1:])):
                raise ScenarioError(f"disturbance[{i}].times must increase")
        disturbances.append(dist)

    act = top.table("actuator", {"max_force"})
    u_max = act.number("max_force", math.inf, lo=0.0, lo_open=True)
    samp = top.table("sampling", {"time", "delay"})
    Ts = samp.number("time", None, lo=0.0, lo_open=True)
    delay = samp.boolean("delay", False)
    if delay and Ts is None:
        raise ScenarioError("sampling.delay needs sampling.time")
    noise_t = top.table("noise", {"seed", "theta", "theta_dot", "x", "x_dot"})
    noise_std = tuple(noise_t.number(k, 0.0, lo=0.0) for k in ("theta", "theta_dot", "x", "x_dot"))
    seed = noise_t.integer("seed", 0)
    if any(noise_std) and Ts is None:
        raise ScenarioError("noise needs a sampled controller (sampling.time): it is added at the sample instants")
    sim = top.table("simulation", {"duration", "output_dt", "rtol", "atol"})
    duration = sim.number("duration", 10.0, lo=0.0, lo_open=True)
    output_dt = sim.number("output_dt", 1e-3, lo=0.0, lo_open=True)
    if output_dt > duration:
        raise ScenarioError("simulation.output_dt must not exceed simulation.duration")
    rtol = sim.number("rtol", 1e-10, lo=1e-14, hi=1e-2)
    atol = sim.number("atol", 1e-12, lo=1e-16, hi=1.0)
    lim = top.table("limits", {"theta", "x"})
    theta_limit = lim.number("theta", math.pi / 2, lo=0.0, lo_open=True)
    x_limit = lim.number("x", math.inf, lo=0.0, lo_open=True)
    analysis_t = top.table("analysis", {"max_caught_angle", "compare_linear"})
    analysis = {
        "max_caught_angle": analysis_t.boolean("max_caught_angle", False),
        "compare_linear": analysis_t.boolean("compare_linear", True),
    }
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
        "limits": {"theta": theta_limit, "x": None if math.isinf(x_limit) else x_limit},
        "analysis": analysis,
    }
    return Scenario(name, description, loop, z0, duration, output_dt, rtol, atol, design_params, analysis, understood)


def shipped() -> dict[str, Path]:
    """The example scenarios shipped with invpend, by name."""
    folder = resources.files("invpend") / "data" / "scenarios"
    return {
        Path(p.name).stem: Path(str(p))
        for p in sorted(folder.iterdir(), key=lambda p: p.name)
        if p.name.endswith(".toml")
    }


def load(path_or_name: str | Path) -> Scenario:
    """Load a scenario file, or a shipped scenario by name."""
    path = Path(path_or_name)
    if not path.exists() and str(path_or_name) in shipped():
        path = shipped()[str(path_or_name)]
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"no scenario file {str(path)!r} (shipped scenarios: {', '.join(shipped())})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read scenario {str(path)!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario {str(path)!r} is not valid TOML: {exc}") from None
    try:
        return parse(data, name=path.stem)
    except ScenarioError as exc:
        raise ScenarioError(f"{path.name}: {exc}") from None
