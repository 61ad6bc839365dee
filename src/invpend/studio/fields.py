"""The page's inputs, each derived from the scenario spec's field it sets (its default, bounds and unit).

One table, :data:`FIELDS`: a page input (one widget, one URL query parameter) names the
pydantic spec model and field it maps onto (``invpend.specs.scenario_spec``), a short label
and its kind of widget.  Its default is that field's default (its "none" as 0, "" or
``"none"``; a log slider's the log10 of it); its bounds are that field's (``gt``/``ge``/``le``),
which the spec checks when the page's scenario is parsed and the page shows the message
next to the field's group.  Only the fields the spec requires (placed poles, the DC motor's
constants) take a page value, :data:`REQUIRED_START`.  :class:`Settings` is built from the
table, and so are the page's widgets (:mod:`invpend.studio.app`).

What the page opens with when no scenario is given is :data:`START`: the defaults with
the shipped ``lqr`` scenario's initial angle and a shorter, coarser run (a live page).
"""

from __future__ import annotations

import dataclasses
import math
import re

from pydantic_core import PydanticUndefined

from ..params import PRESETS
from ..specs import scenario_spec as ss
from ..specs.files import package_files

#: the controller types, observers, references and disturbances the page sets
CONTROLLER_TYPES = ("lqr", "place", "pid", "double-pid", "swing-up", "mpc", "none")
OBSERVERS = ("none", "kalman", "place")
REFERENCES = ("none", "step", "ramp")
DISTURBANCES = ("pulse", "impulse")


def _shipped_motor() -> dict[str, float]:
    """The DC motor and drive of the shipped motor-lqr scenario (a Quanser IP02 cart; its sources are in that
    file): the page's starting motor for the voltage input (the spec has no default motor)."""
    import tomllib

    return tomllib.loads(package_files("scenarios")["motor-lqr"].read_text())["plant"]["motor"]


@dataclasses.dataclass(frozen=True)
class PageField:
    """One input of the page and the spec field it sets.

    Parameters
    ----------
    name : str
        The input's name (a :class:`Settings` field, a URL query parameter, the widget's ``w-NAME`` class).
    spec : type or None
        The pydantic spec model whose field it sets (None: an input of the page's own, :data:`PAGE_ONLY`).
    key : str
        That field.
    kind : str
        ``float``, ``int``, ``log`` (log10 slider), ``text``, ``select`` or ``check``.
    label : str
        The widget's label (its unit in brackets, the spec's).
    options : tuple of str
        A select's options (default: the spec field's ``Literal`` values).
    """

    name: str
    spec: type
    key: str
    kind: str
    label: str
    options: tuple[str, ...] = ()

    @property
    def info(self):
        """The spec's pydantic ``FieldInfo`` (None for an input of the page's own)."""
        return None if self.spec is None else self.spec.model_fields[self.key]

    @property
    def bounds(self) -> dict[str, float]:
        """The spec field's bounds (``gt``, ``ge``, ``lt``, ``le``) as a dict."""
        out = {}
        for m in () if self.info is None else self.info.metadata:
            for b in ("gt", "ge", "lt", "le"):
                if getattr(m, b, None) is not None:
                    out[b] = getattr(m, b)
        return out

    @property
    def choices(self) -> tuple[str, ...]:
        """A select's options: ``options``, or the spec field's ``Literal`` values."""
        if self.options:
            return self.options
        import typing

        return tuple(a for a in typing.get_args(self.info.annotation) if isinstance(a, str))

    @property
    def unit(self) -> str | None:
        """The unit in brackets in the spec field's description, if any (``[kg]``)."""
        found = re.search(r"\[([^\]]+)\]", "" if self.info is None else self.info.description or "")
        return found.group(1) if found else None


def _p(name, label):
    return PageField(name, ss.ParameterSet, name, "float", f"{name} {label}")


def _m(key, label):
    return PageField(f"motor_{key}", ss.MotorSpec, key, "float", label)


def _su(key, label):
    return PageField(f"su_{key}", ss.SwingUpController, key, "float", label)


def _pid(prefix, spec, key, label):
    return PageField(f"{prefix}{key}", spec, key, "float", label)


def _noise(key, unit):
    return PageField(f"noise_{key}", ss.Noise, key, "float", f"noise std {key} [{unit}]")


_STATES = ("theta", "theta_dot", "x", "x_dot")
_PID_LABELS = (("kp", "Kp [N/rad]"), ("ki", "Ki [N/(rad s)]"), ("kd", "Kd [N s/rad]"), ("tau", "tau [s]"))

#: every input of the page, in the order of the widgets
FIELDS: tuple[PageField, ...] = (
    PageField("preset", ss.ModelSpec, "preset", "select", "preset"),
    _p("M", "cart mass [kg]"),
    _p("m", "pendulum mass [kg]"),
    _p("b", "cart friction [N s/m]"),
    _p("l", "pivot to centre of mass [m]"),
    _p("I", "c.o.m. inertia [kg m^2]"),
    _p("g", "gravity [m/s^2]"),
    _p("c", "pivot friction [N m s/rad]"),
    PageField("pendulum", ss.ModelSpec, "pendulum", "select", "pendulum model"),
    PageField("input", ss.PlantSpec, "input", "select", "input"),
    _m("R", "motor R armature [ohm]"),
    _m("Kt", "motor Kt torque [N m/A]"),
    _m("Ke", "motor Ke back-EMF [V s/rad]"),
    _m("N", "gear ratio N [-]"),
    _m("r", "pinion radius r [m]"),
    PageField("controller", ss.ScenarioSpec, "controller", "select", "controller", CONTROLLER_TYPES),
    *(PageField(f"q{i + 1}", ss.LQR, "q_diag", "log", f"Q {s}") for i, s in enumerate(_STATES)),
    PageField("log_r", ss.LQR, "r", "log", "R"),
    PageField("q_matrix", ss.LQR, "q", "text", "Q matrix (rows split by ';', overrides the sliders)"),
    PageField("tracking", ss.LQR, "tracking", "select", "cart reference tracking"),
    PageField("qi", ss.LQR, "qi", "float", "integral weight qi"),
    PageField("poles", ss.Placed, "poles", "text", "closed-loop poles (s-plane)"),
    *(_pid("", ss.PIDGains, k, f"angle {lab}") for k, lab in _PID_LABELS),
    *(_pid("cart_", ss.CartPIDGains, k, "cart " + lab.replace("rad", "m")) for k, lab in _PID_LABELS),
    PageField("observer", ss.LQR, "observer", "select", "observer", OBSERVERS),
    PageField("observer_poles", ss.PlacedObserver, "poles", "text", "observer poles"),
    PageField("qn_diag", ss.KalmanObserver, "qn_diag", "text", "Kalman Qn diagonal (4)"),
    PageField("rn_diag", ss.KalmanObserver, "rn_diag", "text", "Kalman Rn diagonal (theta, x)"),
    PageField("discrete", ss.LQR, "discrete", "check", "design in discrete time (dlqr)"),
    PageField("ts", ss.Sampling, "time", "float", "Ts [s] (0 = continuous)"),
    PageField("delay", ss.Sampling, "delay", "check", "one sample of computation delay"),
    _su("k", "swing-up energy gain k"),
    _su("a_max", "largest cart acceleration [m/s^2]"),
    _su("kx", "cart position gain kx [1/s^2]"),
    _su("kv", "cart velocity gain kv [1/s]"),
    _su("theta_switch", "hand over below |theta| [rad]"),
    _su("rate_switch", "and |theta_dot| [rad/s]"),
    PageField("horizon", ss.MPCController, "horizon", "int", "MPC horizon N"),
    PageField("mpc_x_max", ss.MPCController, "x_max", "float", "MPC soft |x| bound [m] (0 = track)"),
    PageField("mpc_theta_max", ss.MPCController, "theta_max", "float", "MPC soft |theta| [rad] (0 = none)"),
    PageField("theta0", ss.InitialState, "theta", "float", "initial theta [rad]"),
    PageField("f_max", ss.Actuator, "max_force", "float", "force limit [N] (0 = none)"),
    PageField("x_limit", ss.Limits, "x", "float", "track limit |x| [m] (0 = none)"),
    PageField("theta_limit", ss.Limits, "theta", "float", "fall limit |theta| [rad] (0 = pi/2)"),
    PageField("ref_kind", ss.ScenarioSpec, "reference", "select", "cart reference", REFERENCES),
    PageField("ref_x", ss.Reference, "x", "float", "reference x [m]"),
    PageField("ref_start", ss.Step, "start", "float", "reference from t [s]"),
    PageField("ref_ramp", None, "", "float", "ramp duration [s]"),
    *(_noise(k, u) for k, u in (("theta", "rad"), ("theta_dot", "rad/s"), ("x", "m"), ("x_dot", "m/s"))),
    PageField("noise_seed", ss.Noise, "seed", "int", "noise seed"),
    PageField("d_kind", ss.ScenarioSpec, "disturbance", "select", "disturbance", DISTURBANCES),
    PageField("d_mag", ss.Pulse, "magnitude", "float", "disturbance pulse [N]"),
    PageField("d_start", ss.Pulse, "start", "float", "pulse start [s]"),
    PageField("d_width", ss.Pulse, "width", "float", "pulse width [s]"),
    PageField("duration", ss.Simulation, "duration", "float", "duration [s]"),
    PageField("output_dt", ss.Simulation, "output_dt", "float", "output step [s]"),
)

BY_NAME = {f.name: f for f in FIELDS}

_MOTOR = _shipped_motor()
#: the page's inputs of its own, with their defaults: a ramp's duration (the page writes a ramp as the
#: reference's steps, :func:`invpend.studio.scenario.reference_steps`)
PAGE_ONLY = {"ref_ramp": 2.0}
#: the page's values of the fields the spec requires (no default there)
REQUIRED_START = {
    "poles": "-2, -3, -4+1j, -4-1j",
    "observer_poles": "-10, -11, -12, -13",
    **{f"motor_{k}": float(v) for k, v in _MOTOR.items()},
}
#: the selects whose spec field is a table (or none): the page's value when the scenario has none (a pulse: the
#: disturbance kind the page offers first, of magnitude 0, so none)
_TABLE_DEFAULTS = {
    "controller": ss.ScenarioSpec.model_fields["controller"].default.type,
    "observer": "none",
    "ref_kind": "none",
    "d_kind": "pulse",
}
#: values the spec writes as a "none" (None: no bound, no limit) become this on the page
_NONE = {"float": 0.0, "int": 0, "text": ""}


def page_default(f: PageField):
    """The page's default of ``f``: the spec field's default, as the page writes it.

    Parameters
    ----------
    f : PageField
        The input.

    Returns
    -------
    object
        The value.
    """
    if f.name in PAGE_ONLY:
        return PAGE_ONLY[f.name]
    if f.name in REQUIRED_START:
        return REQUIRED_START[f.name]
    if f.name in _TABLE_DEFAULTS:
        return _TABLE_DEFAULTS[f.name]
    d = f.info.default
    if d is PydanticUndefined:
        raise ValueError(f"{f.name}: the spec field {f.spec.__name__}.{f.key} has no default")
    if f.spec is ss.ParameterSet:  # none given: the default preset's value
        return float(getattr(PRESETS[ss.ModelSpec.model_fields["preset"].default], f.key))
    if f.kind == "log":  # log10 of the weight (a diagonal of none: Q = I)
        return 0.0 if d is None else math.log10(d)
    if f.kind == "text" and isinstance(d, tuple):
        return ", ".join(f"{v:g}" for v in d)
    if d is None:
        return _NONE[f.kind]
    return {"float": float, "int": int, "check": bool}.get(f.kind, lambda v: v)(d)


_TYPES = {"float": float, "int": int, "log": float, "text": str, "select": str, "check": bool}


def replace_inputs(self, **changes):
    """A copy with some inputs changed (the ``replace`` method of the page's input dataclasses,
    :class:`Settings` and the requirement sheet's ``Sheet``).

    Parameters
    ----------
    **changes : object
        New values by field name, in the fields' units.

    Returns
    -------
    Settings or Sheet
        The copy.
    """
    return dataclasses.replace(self, **changes)


def _q_diag(self) -> list[float]:
    """The LQR state weights, 10 to the power of ``q1``..``q4``."""
    return [10.0**v for v in (self.q1, self.q2, self.q3, self.q4)]


def _r(self) -> float:
    """The LQR input weight, 10 to the power of ``log_r`` [1/N^2]."""
    return 10.0**self.log_r


Settings = dataclasses.make_dataclass(
    "Settings",
    [(f.name, _TYPES[f.kind], dataclasses.field(default=page_default(f))) for f in FIELDS],
    frozen=True,
    namespace={"replace": replace_inputs, "q_diag": property(_q_diag), "r": property(_r)},
)
Settings.__module__ = __name__
Settings.__doc__ = (
    "Every input of the page (SI units; angles [rad]), one field per :data:`FIELDS` entry, with its spec field's "
    "default.\n\n``q1``..``q4`` and ``log_r`` are log10 of the LQR weights; ``ts = 0`` is a continuous controller, "
    "``f_max = 0`` no force limit, ``x_limit = 0`` no track, ``theta_limit = 0`` the format's pi/2, ``d_mag = 0`` "
    "no disturbance; ``d_kind`` makes ``d_mag`` a pulse's force [N] or an impulse's area [N s].  With ``input = "
    '"voltage"`` the ``motor_*`` constants are the DC motor\'s and ``f_max`` is the voltage limit [V].\n\n'
    "Parameters\n----------\n"
    + "\n".join(
        f"{f.name} : {_TYPES[f.kind].__name__}\n    ``{f.label}`` "
        f"({f.spec.__name__ + '.' + f.key if f.spec else 'the page own'})"
        for f in FIELDS
    )
    + "\n"
)

#: what the page opens with when no scenario is given: the defaults, the shipped lqr scenario's initial angle,
#: a 5 s run sampled every 10 ms (a live page: the run is a tenth of the points), a pulse of 0.1 s from 1 s and a
#: reference of 0.2 m from 1 s, when one is chosen
START = Settings(theta0=0.2, duration=5.0, output_dt=0.01, d_start=1.0, d_width=0.1, ref_x=0.2, ref_start=1.0)
