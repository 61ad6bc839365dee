"""The page's inputs as a scenario and back: :class:`~invpend.studio.fields.Settings` <-> the documented TOML tables.

:func:`scenario_data` writes the page's inputs as a scenario, which :func:`build_scenario` parses
with the library's own parser (``invpend simulate``'s designs); :func:`settings_from_scenario` reads
a scenario file into the inputs and :func:`not_shown` says what of it the page leaves out and why.
"""

from __future__ import annotations

import math

import numpy as np

from ..app import scenarios
from ..app.scenarios import spec
from ..errors import InvpendError
from ..params import MOTOR_NAMES, PARAMETER_NAMES, Params, build_params
from ..specs.defaults import PULSE_WIDTH
from ..specs.scenario_spec import LQR, MPCController, Simulation, Tracking
from .fields import CONTROLLER_TYPES, DISTURBANCES, REFERENCES, Settings

#: the energy swing-up's settings (the spec's keys)
SWING_UP_KEYS = ("k", "a_max", "kx", "kv", "theta_switch", "rate_switch")

TRACKINGS = Tracking.__args__
#: a ramp reference is a staircase of steps this far apart [s] for a continuous controller (at a sampled
#: controller's Ts, where the staircase is exactly the sampled ramp it reads): the scenario format's
#: reference is a step schedule
RAMP_DT = 0.01

#: the groups of inputs an error message is shown next to
ERROR_FIELDS = ("plant", "controller", "observer", "digital", "nonlinear")
_SETTING_GROUPS = {
    "plant": {"preset", "pendulum", "input", *PARAMETER_NAMES, *(f"motor_{k}" for k in MOTOR_NAMES)},
    "observer": {"observer", "observer_poles", "qn_diag", "rn_diag"},
    "digital": {"discrete", "ts", "delay"},
    "nonlinear": {
        "theta0",
        "f_max",
        "x_limit",
        "d_kind",
        "d_mag",
        "d_start",
        "theta_limit",
        "output_dt",
        "d_width",
        "duration",
        "ref_kind",
        "ref_x",
        "ref_start",
        "ref_ramp",
        "noise_theta",
        "noise_theta_dot",
        "noise_x",
        "noise_x_dot",
        "noise_seed",
    },
}


#: the inputs whose 0 stands for the spec's None (no limit, no bound, a continuous controller)
ZERO_IS_NONE = ("ts", "f_max", "x_limit", "theta_limit", "mpc_x_max", "mpc_theta_max")


def field_of_setting(name: str) -> str:
    """The group of inputs a :class:`Settings` field belongs to.

    Parameters
    ----------
    name : str
        A field of :class:`Settings`.

    Returns
    -------
    str
        The group (``"plant"``, ``"controller"``, ...), where the page shows an error.
    """
    return next((g for g, names in _SETTING_GROUPS.items() if name in names), "controller")


class StudioInputError(InvpendError):
    """A value typed on the page is wrong; ``field`` names the group it belongs to.

    Parameters
    ----------
    field : str
        The group of inputs the value belongs to (:func:`field_of_setting`).
    message : str
        The one-line message.
    """

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def _numbers(text: str, field: str, what: str, n: int | None = None, *, complex_ok: bool = False) -> list:
    parts = [p.strip() for p in text.replace(";", ",").split(",") if p.strip()]
    try:
        vals = [complex(p.replace(" ", "")) if complex_ok else float(p) for p in parts]
    except ValueError:
        raise StudioInputError(field, f"{what}: comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise StudioInputError(field, f"{what}: needs {n} values, got {len(vals)}")
    if not all(np.isfinite(v) for v in vals):
        raise StudioInputError(field, f"{what}: every value must be finite")
    return vals


def _q_matrix(text: str) -> list[list[float]]:
    rows = [r for r in text.split(";") if r.strip()]
    Q = [_numbers(r, "controller", "Q matrix row", 4) for r in rows]
    if len(Q) != 4:
        raise StudioInputError("controller", f"Q matrix: needs 4 rows separated by ';', got {len(Q)}")
    return Q


def _pid_table(kp, ki, kd, tau) -> dict:
    return {"kp": float(kp), "ki": float(ki), "kd": float(kd), "tau": float(tau)}


def _asks_for_unstable(ctrl: dict) -> dict:
    """``allow_unstable = true`` where a placed pole lies in the right half-plane: the page studies an
    unstable design (drawn with its poles and verdict), which a scenario file must ask for."""
    poles = ctrl["poles"] + ctrl.get("observer", {}).get("poles", [])
    return {"allow_unstable": True} if any(re > 0 for re, _ in poles) else {}


def scenario_data(s: Settings) -> dict:
    """The scenario (documented TOML format, README "A scenario file") the page shows.

    Parameters
    ----------
    s : Settings
        The page's inputs.

    Returns
    -------
    dict
        The scenario's tables.
    """
    sets = {k: float(getattr(s, k)) for k in PARAMETER_NAMES if not (k == "I" and s.pendulum != "inertia")}
    plant = {"preset": s.preset, "set": sets, "pendulum": s.pendulum, "input": s.input}
    if s.input == "voltage":
        plant["motor"] = {k: float(getattr(s, f"motor_{k}")) for k in MOTOR_NAMES}
    ctrl: dict = {"type": s.controller}
    data_extra: dict = {}
    if s.controller in ("lqr", "swing-up", "mpc"):  # the LQR weights (the MPC's stage cost, the catching LQR)
        if s.q_matrix.strip():
            ctrl["q"] = _q_matrix(s.q_matrix)
        else:
            ctrl["q_diag"] = s.q_diag
        ctrl["r"] = s.r
    if s.controller == "swing-up":
        ctrl |= {k: float(getattr(s, f"su_{k}")) for k in SWING_UP_KEYS}
    elif s.controller == "mpc":
        ctrl["horizon"] = int(s.horizon)
        if s.mpc_x_max > 0:
            ctrl["x_max"] = float(s.mpc_x_max)
        if s.mpc_theta_max > 0:
            ctrl["theta_max"] = float(s.mpc_theta_max)
        # no second MPC run on the linearised plant: it would double the page's slowest redraw
        data_extra = {"analysis": {"compare_linear": False}}
    elif s.controller == "lqr":
        pass
    elif s.controller == "place":
        poles = _numbers(s.poles, "controller", "closed-loop poles", 4, complex_ok=True)
        ctrl["poles"] = [[p.real, p.imag] for p in poles]
    elif s.controller == "pid":
        ctrl |= _pid_table(s.kp, s.ki, s.kd, s.tau)
    elif s.controller == "double-pid":
        ctrl["angle"] = _pid_table(s.kp, s.ki, s.kd, s.tau)
        ctrl["cart"] = _pid_table(s.cart_kp, s.cart_ki, s.cart_kd, s.cart_tau)
    elif s.controller != "none":
        raise StudioInputError("controller", f"unknown controller {s.controller!r}")
    for name in ZERO_IS_NONE:  # 0 is the spec's None on the page; below it is no value the spec takes
        if not getattr(s, name) >= 0:
            raise StudioInputError(field_of_setting(name), f"{name} must be > 0 (0: none), got {getattr(s, name)!r}")
    sampled = s.ts > 0
    if s.controller in ("lqr", "place"):
        if s.tracking != LQR.model_fields["tracking"].default:
            ctrl["tracking"] = s.tracking
        if s.controller == "lqr" and s.tracking == "integral":
            ctrl["qi"] = float(s.qi)
        if s.discrete:
            ctrl["discrete"] = True
        if s.observer == "kalman":
            ctrl["observer"] = {
                "type": "kalman",
                "qn_diag": _numbers(s.qn_diag, "observer", "Kalman Qn diagonal", 4),
                "rn_diag": _numbers(s.rn_diag, "observer", "Kalman Rn diagonal", 2),
            }
        elif s.observer == "place":
            poles = _numbers(s.observer_poles, "observer", "observer poles", 4, complex_ok=True)
            ctrl["observer"] = {"type": "place", "poles": [[p.real, p.imag] for p in poles]}
    ctrl |= _asks_for_unstable(ctrl) if s.controller == "place" else {}
    data: dict = {
        "name": "studio",
        "description": "designed in invpend studio",
        "plant": plant,
        "controller": ctrl,
        "initial": {"theta": float(s.theta0)},
        "simulation": {"duration": float(s.duration), "output_dt": float(s.output_dt)},
        **data_extra,
    }
    if s.d_kind not in DISTURBANCES:
        raise StudioInputError("nonlinear", f"disturbance: one of {', '.join(DISTURBANCES)}, got {s.d_kind!r}")
    if s.d_mag != 0:
        size = "magnitude" if s.d_kind == "pulse" else "area"
        data["disturbance"] = [
            {"kind": s.d_kind, "start": float(s.d_start), size: float(s.d_mag), "width": float(s.d_width)}
        ]
    if s.f_max > 0:
        data["actuator"] = {"max_voltage" if s.input == "voltage" else "max_force": float(s.f_max)}
    limits = {k: float(v) for k, v in (("theta", s.theta_limit), ("x", s.x_limit)) if v > 0}
    if limits:
        data["limits"] = limits
    if s.ref_kind != "none":
        data["reference"] = {"steps": reference_steps(s)}
    std = {k: float(getattr(s, f"noise_{k}")) for k in ("theta", "theta_dot", "x", "x_dot")}
    if any(std.values()):
        data["noise"] = {"seed": int(s.noise_seed), **{k: v for k, v in std.items() if v}}
    if sampled:
        data["sampling"] = {"time": float(s.ts), "delay": bool(s.delay)}
    elif s.delay or s.discrete:
        raise StudioInputError("digital", "a discrete design or a delay needs a sample time Ts > 0")
    return data


def reference_steps(s: Settings) -> list[list[float]]:
    """The cart reference as the scenario's step schedule [[time, x], ...].

    One step, or a ramp as a staircase (every :data:`RAMP_DT`, or every Ts for a
    sampled controller) from ``ref_start`` to ``ref_start + ref_ramp``.

    Parameters
    ----------
    s : Settings
        The page's inputs (``ref_kind``, ``ref_x`` [m], ``ref_start`` [s], ``ref_ramp`` [s], ``ts`` [s]).

    Returns
    -------
    list of [float, float]
        The steps: time [s] and cart position [m].
    """
    if s.ref_kind not in REFERENCES:
        raise StudioInputError("nonlinear", f"reference: one of {', '.join(REFERENCES)}, got {s.ref_kind!r}")
    if not (math.isfinite(s.ref_x) and math.isfinite(s.ref_start) and s.ref_start >= 0):
        raise StudioInputError("nonlinear", "reference: a finite target x and a start time >= 0")
    first = [[0.0, 0.0]] if s.ref_start > 0 else []
    if s.ref_kind == "step" or s.ref_ramp <= 0:
        if s.ref_kind == "ramp":
            raise StudioInputError("nonlinear", "reference: the ramp's duration must be > 0 s")
        return first + [[float(s.ref_start), float(s.ref_x)]]
    dt = s.ts if s.ts > 0 else RAMP_DT
    n = max(1, math.ceil(s.ref_ramp / dt - 1e-9))
    if n > 10_000:
        raise StudioInputError("nonlinear", f"reference: a ramp of {n} steps; at most 10000 (shorten it or raise Ts)")
    steps = [[float(s.ref_start + i * dt), float(s.ref_x * min(1.0, (i + 1) / n))] for i in range(n)]
    return first + steps


def settings_from_scenario(data: dict, base: Settings | None = None) -> Settings:
    """The page inputs for a scenario file (what the page cannot show is left at its default).

    Parameters
    ----------
    data : dict
        A scenario as a mapping (the TOML's tables).
    base : Settings, optional
        The inputs to start from; the defaults when None.

    Returns
    -------
    Settings
        The inputs.
    """
    s = base or Settings()
    plant = data.get("plant", {})
    pendulum = plant.get("pendulum", "inertia")
    p = build_params(plant.get("preset", "problem4"), plant.get("set", {}), pendulum, plant.get("preset_file"))
    ch = {k: getattr(p, k) for k in PARAMETER_NAMES} | {
        "preset": plant.get("preset", "problem4"),
        "pendulum": pendulum,
        "input": plant.get("input", "force"),
    }
    c = data.get("controller", {})
    kind = c.get("type", "lqr")
    if kind in CONTROLLER_TYPES:
        ch["controller"] = kind
    if "q_diag" in c:
        ch |= {f"q{i + 1}": math.log10(v) for i, v in enumerate(c["q_diag"]) if v > 0}
    if "q" in c:
        ch["q_matrix"] = "; ".join(", ".join(f"{v:g}" for v in row) for row in c["q"])
    if "r" in c:
        ch["log_r"] = math.log10(c["r"])
    if "poles" in c:
        ch["poles"] = ", ".join(_complex_text(p) for p in c["poles"])
    for k in ("kp", "ki", "kd", "tau"):
        if k in c:
            ch[k] = float(c[k])
        if k in c.get("angle", {}):
            ch[k] = float(c["angle"][k])
        if k in c.get("cart", {}):
            ch[f"cart_{k}"] = float(c["cart"][k])
    ch["discrete"] = bool(c.get("discrete", False))
    ch["tracking"] = c.get("tracking", LQR.model_fields["tracking"].default)
    ch |= {f"su_{k}": float(c[k]) for k in SWING_UP_KEYS if k in c}
    if kind == "mpc":
        ch["horizon"] = int(c.get("horizon", MPCController.model_fields["horizon"].default))
        ch["mpc_x_max"] = float(c.get("x_max") or 0.0)
        ch["mpc_theta_max"] = float(c.get("theta_max") or 0.0)
    obs = c.get("observer")
    if obs:
        ch["observer"] = obs.get("type", "kalman")
        if "poles" in obs:
            ch["observer_poles"] = ", ".join(_complex_text(p) for p in obs["poles"])
        for k in ("qn_diag", "rn_diag"):
            if k in obs:
                ch[k] = ", ".join(f"{v:g}" for v in obs[k])
    samp = data.get("sampling", {})
    ch["ts"] = float(samp.get("time", 0.0))
    ch["delay"] = bool(samp.get("delay", False))
    ch["theta0"] = float(data.get("initial", {}).get("theta", 0.0))
    act = data.get("actuator", {})
    ch["f_max"] = float(act.get("max_voltage" if ch["input"] == "voltage" else "max_force") or 0.0)
    if ch["input"] == "voltage":
        motor = spec({"plant": plant, "controller": {"type": "none"}}).plant.motor_model()  # over a preset file
        ch |= {f"motor_{k}": float(getattr(motor, k)) for k in MOTOR_NAMES}
    ch["x_limit"] = float(data.get("limits", {}).get("x") or 0.0)
    ch["theta_limit"] = float(data.get("limits", {}).get("theta") or 0.0)
    if "qi" in c:
        ch["qi"] = float(c["qi"])
    ch |= _reference_settings(data.get("reference", {}))
    noise = data.get("noise", {})
    ch |= {f"noise_{k}": float(noise.get(k, 0.0)) for k in ("theta", "theta_dot", "x", "x_dot")}
    ch["noise_seed"] = int(noise.get("seed", 0))
    sim = data.get("simulation", {})
    ch["duration"] = float(sim.get("duration", s.duration))
    ch["output_dt"] = float(sim.get("output_dt", Simulation.model_fields["output_dt"].default))
    dist = data.get("disturbance", [])
    dist = [dist] if isinstance(dist, dict) else dist
    kicks = [d for d in dist if d.get("kind") in DISTURBANCES]
    if kicks:
        d = kicks[0]
        size = "magnitude" if d["kind"] == "pulse" else "area"
        ch |= {"d_kind": d["kind"], "d_mag": float(d.get(size, 0.0)), "d_start": float(d.get("start", 0.0))}
        ch["d_width"] = float(d.get("width", PULSE_WIDTH))
    return s.replace(**ch)


def _reference_settings(ref: dict) -> dict:
    """The page's reference inputs for a scenario's [reference] (one step; several are left out, see not_shown)."""
    steps = ref.get("steps") or ([[0.0, ref["x"]]] if ref.get("x") else [])
    moves = [(float(t), float(x)) for t, x in steps if x != 0.0]
    if len(moves) == 1 and all(x == 0.0 for t, x in steps if t < moves[0][0]):
        return {"ref_kind": "step", "ref_start": moves[0][0], "ref_x": moves[0][1]}
    return {"ref_kind": "none"}


#: what the page can show of a scenario file: table -> keys (None: the whole table)
SHOWN = {
    "name": None,
    "description": None,
    "plant": {"preset", "preset_file", "set", "pendulum", "input", "motor"},
    "controller": {
        "type",
        "q_diag",
        "q",
        "r",
        "poles",
        "kp",
        "ki",
        "kd",
        "tau",
        "angle",
        "cart",
        "discrete",
        "observer",
        "tracking",
        "qi",
        "horizon",
        "x_max",
        "theta_max",
        *SWING_UP_KEYS,
    },
    "initial": {"theta"},
    "actuator": None,
    "sampling": None,
    "noise": None,
    "reference": None,
    "limits": {"x", "theta"},
    "simulation": {"duration", "output_dt"},
    "analysis": {"compare_linear"},
}


def not_shown(data: dict) -> list[str]:
    """The keys of a scenario the page leaves out, each with why (the page runs without them).

    Parameters
    ----------
    data : dict
        A scenario as a mapping (the TOML's tables).

    Returns
    -------
    list of str
        Dotted keys and the reason, e.g. ``"analysis.max_sample_time (a study beside the run ...)"``.
    """
    out = []
    ctrl = data.get("controller", {}).get("type", "lqr")
    for key, value in data.items():
        if key == "analysis" and isinstance(value, dict):
            out += [
                f"analysis.{k} (a study `invpend simulate` prints beside the run; the run is the same)"
                for k, v in value.items()
                if k not in SHOWN[key] and v
            ]
        elif key not in SHOWN and key != "disturbance":
            out.append(f"{key} (the page has no input for it)")
        elif isinstance(value, dict) and SHOWN.get(key) is not None:
            if key == "controller" and ctrl not in CONTROLLER_TYPES:
                continue  # said once below
            out += [f"{key}.{k} (the page has no input for it)" for k in value if k not in SHOWN[key]]
    if ctrl not in CONTROLLER_TYPES:
        out.append(f"controller.type = {ctrl!r} (the page has no {ctrl} controller: it starts with LQR)")
    dist = data.get("disturbance", [])
    dist = [dist] if isinstance(dist, dict) else dist
    if len(dist) > 1 or any(d.get("kind") not in DISTURBANCES for d in dist):
        out.append("disturbance (the page has one pulse or one impulse; the first of them is kept)")
    if "reference" in data and _reference_settings(data["reference"])["ref_kind"] == "none":
        out.append("reference (the page has one step or a ramp)")
    return out


def settings_from_preset_file(data: dict, base: Settings) -> Settings:
    """The page inputs with a preset file's ``[parameters]`` (as ``invpend identify`` writes) over the plant's.

    Parameters
    ----------
    data : dict
        The preset file's tables.
    base : Settings
        The current inputs.

    Returns
    -------
    Settings
        The inputs with the file's parameters (SI units).
    """
    table = data.get("parameters")
    if not isinstance(table, dict) or set(table) - set(PARAMETER_NAMES):
        raise StudioInputError("plant", f"a preset file's [parameters] has only {', '.join(PARAMETER_NAMES)}")
    current = {k: getattr(base, k) for k in PARAMETER_NAMES}
    try:
        p = Params(**(current | table))  # validated: a bad value is one line naming the parameter
    except InvpendError as exc:
        raise StudioInputError("plant", f"preset file: {exc}") from None
    return base.replace(pendulum="inertia", **{k: getattr(p, k) for k in PARAMETER_NAMES})


def _complex_text(p) -> str:
    re, im = (p, 0.0) if not isinstance(p, list) else (p[0], p[1])
    return f"{re:g}" if im == 0 else f"{re:g}{im:+g}j"


def to_toml(data: dict) -> str:
    """The scenario as TOML text (tomli-w: floats written exactly, so it re-reads to the same numbers).

    Parameters
    ----------
    data : dict
        A scenario as a mapping (the TOML's tables).

    Returns
    -------
    str
        The TOML.
    """
    import tomli_w

    return tomli_w.dumps(data)


def build_scenario(s: Settings):
    """The :class:`~invpend.app.scenarios.Scenario` the page runs (the library's own parser and designs).

    Parameters
    ----------
    s : Settings
        The page's inputs.

    Returns
    -------
    tuple
        The scenario and its data (:func:`scenario_data`).

    Raises
    ------
    StudioInputError
        Naming the group of the input that is wrong.
    """
    data = scenario_data(s)
    try:
        return scenarios.parse(data, name="studio"), data
    except InvpendError as exc:
        raise StudioInputError(_field_of(str(exc)), str(exc)) from None


def design_key(data: dict) -> str:
    """What the linear views depend on: the plant, the controller and the sampling (not the nonlinear run's inputs).

    Parameters
    ----------
    data : dict
        A scenario as a mapping (the TOML's tables).

    Returns
    -------
    str
        A key: equal keys give equal linear views.
    """
    import json

    return json.dumps({k: data.get(k) for k in ("plant", "controller", "sampling")}, sort_keys=True)


def _field_of(message: str) -> str:
    """Which group of inputs an error from the library is about."""
    for key, field in (
        ("noise", "nonlinear"),
        ("reference", "nonlinear"),
        ("limits", "nonlinear"),
        ("parameter", "plant"),
        ("plant", "plant"),
        ("observer", "observer"),
        ("sampling", "digital"),
        ("discrete", "digital"),
        ("disturbance", "nonlinear"),
        ("actuator", "nonlinear"),
        ("initial", "nonlinear"),
        ("simulation", "nonlinear"),
    ):
        if key in message:
            return field
    return "controller"
