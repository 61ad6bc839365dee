"""What the studio page computes, without any web code.

The page state is :class:`Settings` (flat, one field per input, each also a
URL query parameter).  :func:`scenario_data` turns it into a scenario in the
documented TOML format, which :func:`invpend.specs.scenarios.parse` designs
exactly as ``invpend simulate`` does; every view below reads that scenario's
controller and loop (nobody re-derives a gain here).  :func:`linear_views`
and :func:`nonlinear_view` return plain results the page draws.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from ..errors import InvpendError
from ..params import PARAMETER_NAMES, PRESETS
from ..specs.scenario_spec import CartPIDGains, PIDGains

# the PID defaults are the scenario file's (typed once, in its spec)
_ANGLE, _CART = PIDGains(), CartPIDGains()

#: the loop-gain frequency grid [rad/s] and the linear response window [s]
OMEGA = np.logspace(-2, 3, 400)
T_LINEAR = np.linspace(0.0, 8.0, 801)
#: gain factors k of the root locus of 1 + k L(s)
LOCUS_GAINS = np.concatenate([[0.0], np.logspace(-2, 1, 150)])
CONTROLLER_TYPES = ("lqr", "place", "pid", "double-pid", "none")
OBSERVERS = ("none", "kalman", "place")
#: the groups of inputs an error message is shown next to
ERROR_FIELDS = ("plant", "controller", "observer", "digital", "nonlinear")
_SETTING_GROUPS = {
    "plant": {"preset", "pendulum", "input", *PARAMETER_NAMES},
    "observer": {"observer", "observer_poles", "qn_diag", "rn_diag"},
    "digital": {"discrete", "ts", "delay"},
    "nonlinear": {"theta0", "f_max", "d_mag", "d_start", "d_width", "duration"},
}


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


@dataclasses.dataclass(frozen=True)
class Settings:
    """Every input of the page (SI units; angles [rad]).

    ``q1``..``q4`` and ``log_r`` are log10 of the LQR weights (the log
    sliders); ``q_matrix`` (rows separated by ``;``) overrides the diagonal
    when not empty.  ``ts = 0`` is a continuous controller, ``f_max = 0`` no
    force limit, ``d_mag = 0`` no disturbance pulse.

    Parameters
    ----------
    preset : str
        Parameter preset.
    M, m : float
        Cart and pendulum masses [kg].
    b : float
        Cart friction [N s/m].
    l : float
        Pivot to the pendulum's centre of mass [m].
    I : float
        Pendulum inertia about its centre of mass [kg m^2].
    g : float
        Gravitational acceleration [m/s^2].
    c : float
        Pivot friction [N m s/rad].
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod``.
    input : str
        ``force`` [N] or ``acceleration`` [m/s^2].
    controller : str
        The scenario's controller type (``lqr``, ``place``, ``pid``, ``double-pid``, ...).
    q1, q2, q3, q4 : float
        log10 of the LQR state weights.
    log_r : float
        log10 of the LQR input weight.
    q_matrix : str
        A full Q, rows separated by ``;`` (overrides the diagonal when not empty).
    poles : str
        Closed-loop poles for placement [1/s], comma-separated (``-4+1j``).
    kp, ki, kd : float
        Angle PID gains on phi [N/rad, N/(rad s), N s/rad].
    tau : float
        Its derivative filter time constant [s].
    cart_kp, cart_ki, cart_kd : float
        Cart PID gains on r - x [N/m, N/(m s), N s/m].
    cart_tau : float
        Its derivative filter time constant [s].
    observer : str
        ``none``, ``kalman`` or ``place``.
    observer_poles : str
        Observer poles [1/s], comma-separated.
    qn_diag : str
        Diagonal of the Kalman filter's process noise intensity.
    rn_diag : str
        Diagonal of its measurement noise intensity, theta [rad^2 s] and x [m^2 s].
    discrete : bool
        Design in discrete time.
    ts : float
        Sample time [s] (0: continuous controller).
    delay : bool
        One sample of computation delay.
    theta0 : float
        Initial angle [rad].
    f_max : float
        Force limit [N] (0: none).
    d_mag : float
        Disturbance pulse [N] (0: none).
    d_start : float
        When the pulse starts [s].
    d_width : float
        How long it lasts [s].
    duration : float
        Simulated time [s].
    """

    preset: str = "problem4"
    M: float = PRESETS["problem4"].M
    m: float = PRESETS["problem4"].m
    b: float = PRESETS["problem4"].b
    l: float = PRESETS["problem4"].l  # noqa: E741 - the seeds' name
    I: float = PRESETS["problem4"].I  # noqa: E741 - the seeds' name
    g: float = PRESETS["problem4"].g
    c: float = PRESETS["problem4"].c
    pendulum: str = "inertia"
    input: str = "force"
    controller: str = "lqr"
    q1: float = 0.0
    q2: float = 0.0
    q3: float = 0.0
    q4: float = 0.0
    log_r: float = 0.0
    q_matrix: str = ""
    poles: str = "-2, -3, -4+1j, -4-1j"
    kp: float = _ANGLE.kp
    ki: float = _ANGLE.ki
    kd: float = _ANGLE.kd
    tau: float = _ANGLE.tau
    cart_kp: float = _CART.kp
    cart_ki: float = _CART.ki
    cart_kd: float = _CART.kd
    cart_tau: float = _CART.tau
    observer: str = "none"
    observer_poles: str = "-10, -11, -12, -13"
    qn_diag: str = "1, 1, 1, 1"
    rn_diag: str = "1e-4, 1e-4"
    discrete: bool = False
    ts: float = 0.0
    delay: bool = False
    theta0: float = 0.2
    f_max: float = 0.0
    d_mag: float = 0.0
    d_start: float = 1.0
    d_width: float = 0.1
    duration: float = 5.0

    def replace(self, **changes) -> Settings:
        """A copy with some inputs changed.

        Parameters
        ----------
        **changes : object
            New values by field name, in the fields' units.

        Returns
        -------
        Settings
            The copy.
        """
        return dataclasses.replace(self, **changes)

    @property
    def q_diag(self) -> list[float]:
        """The LQR state weights, 10 to the power of ``q1``..``q4``."""
        return [10.0**v for v in (self.q1, self.q2, self.q3, self.q4)]

    @property
    def r(self) -> float:
        """The LQR input weight, 10 to the power of ``log_r`` [1/N^2]."""
        return 10.0**self.log_r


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
    ctrl: dict = {"type": s.controller}
    if s.controller == "lqr":
        if s.q_matrix.strip():
            ctrl["q"] = _q_matrix(s.q_matrix)
        else:
            ctrl["q_diag"] = s.q_diag
        ctrl["r"] = s.r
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
    sampled = s.ts > 0
    if s.controller in ("lqr", "place"):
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
    data: dict = {
        "name": "studio",
        "description": "designed in invpend studio",
        "plant": plant,
        "controller": ctrl,
        "initial": {"theta": float(s.theta0)},
        "simulation": {"duration": float(s.duration), "output_dt": 0.01},
    }
    if s.d_mag != 0:
        data["disturbance"] = [
            {"kind": "pulse", "start": float(s.d_start), "magnitude": float(s.d_mag), "width": float(s.d_width)}
        ]
    if s.f_max > 0:
        data["actuator"] = {"max_force": float(s.f_max)}
    if sampled:
        data["sampling"] = {"time": float(s.ts), "delay": bool(s.delay)}
    elif s.delay or s.discrete:
        raise StudioInputError("digital", "a discrete design or a delay needs a sample time Ts > 0")
    return data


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
    from ..params import build_params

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
    ch["f_max"] = float(data.get("actuator", {}).get("max_force", 0.0))
    ch["duration"] = float(data.get("simulation", {}).get("duration", s.duration))
    dist = data.get("disturbance", [])
    dist = [dist] if isinstance(dist, dict) else dist
    pulses = [d for d in dist if d.get("kind") == "pulse"]
    if pulses:
        d = pulses[0]
        ch |= {"d_mag": float(d.get("magnitude", 0.0)), "d_start": float(d.get("start", 0.0))}
        ch["d_width"] = float(d.get("width", 1e-3))
    return s.replace(**ch)


#: what the page can show of a scenario file: table -> keys (None: the whole table)
SHOWN = {
    "name": None,
    "description": None,
    "plant": {"preset", "preset_file", "set", "pendulum", "input"},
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
    },
    "initial": {"theta"},
    "actuator": None,
    "sampling": None,
    "simulation": {"duration"},
}


def not_shown(data: dict) -> list[str]:
    """The keys of a scenario the page leaves out (it runs without them).

    Parameters
    ----------
    data : dict
        A scenario as a mapping (the TOML's tables).

    Returns
    -------
    list of str
        Dotted keys, e.g. ``"noise.theta"``.
    """
    out = []
    for key, value in data.items():
        if key not in SHOWN and key != "disturbance":
            out.append(key)
        elif isinstance(value, dict) and SHOWN.get(key) is not None:
            out += [f"{key}.{k}" for k in value if k not in SHOWN[key]]
    ctrl = data.get("controller", {}).get("type", "lqr")
    if ctrl not in CONTROLLER_TYPES:
        out.append(f"controller.type = {ctrl!r} (the page starts with LQR)")
    dist = data.get("disturbance", [])
    dist = [dist] if isinstance(dist, dict) else dist
    if len(dist) > 1 or any(d.get("kind") != "pulse" for d in dist):
        out.append("disturbance (the page has one pulse)")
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
    from ..params import Params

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
    """The :class:`~invpend.specs.scenarios.Scenario` the page runs (the library's own parser and designs).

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
    from ..specs import scenarios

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


# ----------------------------------------------------------------------------
# plant


@dataclasses.dataclass(frozen=True)
class PlantView:
    """The linearised plant's open loop, as the page shows it.

    Parameters
    ----------
    poles : ndarray of complex
        Open-loop poles [1/s].
    stability : str
        Their verdict.
    controllability_rank : int
        Rank of the controllability matrix.
    n_states : int
        Number of states.
    """

    poles: np.ndarray
    stability: str
    controllability_rank: int
    n_states: int


def plant_view(scenario) -> PlantView:
    """Open-loop poles and controllability of the linearised plant (the loop's own parameters).

    Parameters
    ----------
    scenario : invpend.specs.scenarios.Scenario
        The page's scenario.

    Returns
    -------
    PlantView
        Poles, verdict and rank.
    """
    from ..analysis import structure
    from ..models.linear import linearize

    st = structure(linearize(scenario.loop.params, input=scenario.loop.input))
    return PlantView(st.poles, st.stability, st.controllability_rank, st.n_states)


# ----------------------------------------------------------------------------
# linear views


@dataclasses.dataclass(frozen=True)
class LinearViews:
    """The linear analysis of the page's design.

    ``step`` and ``impulse`` are :class:`invpend.analysis.responses.Response`
    (step in the cart reference r [m], impulse in the force disturbance d
    [N s]); ``loop_gain`` is L(s) with the loop broken at the plant input
    (closed loop 1 + L = 0), None for a sampled controller.

    Parameters
    ----------
    design : dict
        The design record as data.
    closed_loop_poles : ndarray of complex
        Closed-loop poles [1/s] (z-plane for a sampled controller).
    verdicts : dict of str to str
        Stability verdicts, by what they judge.
    unstable : bool
        Whether the closed loop is unstable.
    step, impulse : invpend.analysis.responses.Response
        The linear responses.
    loop_gain : control.StateSpace or None
        L(s).
    bode : tuple of ndarray or None
        Frequencies [rad/s], magnitude and phase [deg] of L.
    margins : dict or None
        Gain margin, phase margin [deg] and their crossover frequencies [rad/s].
    locus : tuple of ndarray or None
        Gains and the closed-loop poles at each (:func:`root_locus`).
    loop_zeros : ndarray of complex
        Zeros of L [1/s].
    discrete_note : str
        What the views of a sampled controller mean.
    """

    design: dict
    closed_loop_poles: np.ndarray
    verdicts: dict[str, str]
    unstable: bool
    step: object
    impulse: object
    loop_gain: object | None
    bode: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    margins: dict | None
    locus: tuple[np.ndarray, np.ndarray] | None
    loop_zeros: np.ndarray
    discrete_note: str = ""


def _design_plant(scenario):
    from ..models.linear import linearize

    return linearize(scenario.design_params, input=scenario.loop.input)


def loop_gain(plant, ctrl):
    """L(s) = -C(s) P(s) with the loop broken at the plant input (u in, minus the controller's u out).

    ``plant`` is the design model (states the controller reads), ``ctrl`` a
    continuous :class:`~invpend.design.controllers.Controller` with r = 0.

    Parameters
    ----------
    plant : control.StateSpace
        The design model.
    ctrl : invpend.design.controllers.Controller
        A continuous controller.

    Returns
    -------
    control.StateSpace
        L(s), input u [N], output minus the controller's u [N].
    """
    import control

    A, B = np.asarray(plant.A), np.asarray(plant.B)
    n, nc = A.shape[0], ctrl.n_states
    AL = np.zeros((n + nc, n + nc))
    AL[:n, :n] = A
    AL[n:, :n] = ctrl.Bc[:, :n]
    AL[n:, n:] = ctrl.Ac
    BL = np.vstack([B, np.zeros((nc, 1))])
    CL = -np.concatenate([ctrl.Dc[:n], ctrl.Cc]).reshape(1, -1)
    return control.ss(AL, BL, CL, np.zeros((1, 1)), inputs=["u"], outputs=["-u_controller"], name="L")


def frequency_response(L, omega) -> np.ndarray:
    """L(j omega) = C (j omega I - A)^-1 B of a SISO state-space system, all frequencies in one batched solve
    (python-control's ``frequency_response`` gives the same numbers, tested, at ten times the cost here).

    Parameters
    ----------
    L : control.StateSpace
        A SISO system.
    omega : ndarray
        Frequencies [rad/s].

    Returns
    -------
    ndarray of complex
        L(j omega) at each frequency.
    """
    A, B, C = (np.asarray(M) for M in (L.A, L.B, L.C))
    n = A.shape[0]
    M = 1j * omega[:, None, None] * np.eye(n)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(omega), n, 1)))
    return (C @ X)[:, 0, 0] + np.asarray(L.D)[0, 0]


def root_locus(L, gains) -> tuple[np.ndarray, np.ndarray]:
    """(gains, loci): the closed-loop poles of 1 + k L(s) = 0 for each k, as eigenvalues of A - k B C.

    The same map as python-control's ``root_locus_map`` (tested), which spends
    ~60 ms here in polynomial arithmetic, too slow for a live page; loci are
    matched from one gain to the next by nearest neighbour so the lines do not jump.

    Parameters
    ----------
    L : control.StateSpace
        The loop gain.
    gains : array_like
        The gains k.

    Returns
    -------
    gains : ndarray
        The gains.
    loci : ndarray of complex, shape (len(gains), n)
        The closed-loop poles [1/s] at each gain.
    """
    A, B, C = (np.asarray(M) for M in (L.A, L.B, L.C))
    loci = np.empty((len(gains), A.shape[0]), dtype=complex)
    prev = None
    for i, k in enumerate(gains):
        ev = np.linalg.eigvals(A - k * B @ C)
        if prev is not None:
            order, free = [], list(range(len(ev)))
            for p in prev:
                j = min(free, key=lambda j: abs(ev[j] - p))
                order.append(j)
                free.remove(j)
            ev = ev[order]
        loci[i] = prev = ev
    return np.asarray(gains, dtype=float), loci


def _sampled_closed_loop(scenario) -> np.ndarray:
    """Eigenvalues (z-plane) of the sampled-data loop around the ZOH design model, controller as the engine runs it."""
    from ..design.digital import discretize

    loop = scenario.loop
    Ts = float(loop.sample_time)
    d = discretize(_design_plant(scenario), Ts)
    Phi, Gam = np.asarray(d.A), np.asarray(d.B)
    Ad, Bd, Cd, Dd = loop.controller.discretize(Ts)
    n, nc = Phi.shape[0], Ad.shape[0]
    # u[k] = Cd xc[k] + Dd z[k]; xc[k+1] = Ad xc + Bd z; with a delay u[k-1] is applied (one more state)
    Bz, Dz = Bd[:, :n], Dd[:n]
    if not loop.delay:
        top = np.hstack([Phi + np.outer(Gam[:, 0], Dz), np.outer(Gam[:, 0], Cd)])
        bot = np.hstack([Bz, Ad])
        M = np.vstack([top, bot])
    else:
        M = np.zeros((n + nc + 1, n + nc + 1))
        M[:n, :n] = Phi
        M[:n, -1] = Gam[:, 0]
        M[n : n + nc, :n] = Bz
        M[n : n + nc, n : n + nc] = Ad
        M[-1, :n] = Dz
        M[-1, n : n + nc] = Cd
    return np.linalg.eigvals(M)


def _verdicts(scenario, plant, poles) -> dict[str, str]:
    from ..analysis import stability
    from ..design.pid import DoublePIDGains, angle_pid, double_pid, impulse_final_value

    d = scenario.design  # the design record: what the design computed
    out: dict[str, str] = {}
    if scenario.loop.sample_time is not None:
        rho = float(np.max(np.abs(poles)))
        out["sampled loop"] = (
            f"stable: spectral radius {rho:.4f} < 1 at Ts = {scenario.loop.sample_time:g} s"
            if rho < 1
            else f"unstable: spectral radius {rho:.4f} >= 1 at Ts = {scenario.loop.sample_time:g} s"
        )
        return out
    if d.type == "pid":
        res = angle_pid(plant, d.angle_pid)
        out |= res.verdicts()
        offset = impulse_final_value(res.T2_min)
        if offset is not None and offset != 0.0:
            unit = "1 N s of force" if scenario.loop.input == "force" else "1 m/s of cart velocity"
            out["T2"] += f"; after a unit impulse ({unit}) the cart finally comes to rest at x = {offset:.4g} m"
        return out
    if d.type == "double-pid":
        dp = double_pid(plant, DoublePIDGains(d.angle_pid, d.cart_pid))
        fc = ", ".join(_fmt_c(p) for p in dp.reachable_poles)
        out["closed loop"] = f"poles reached by r and d ({fc}): {dp.stability}"
        if dp.hidden_modes:
            hidden = ", ".join(_fmt_c(m.pole) for m in dp.hidden_modes)
            moves = dp.hidden_mode_in_plant()
            out["hidden pole"] = f"{hidden}: r and d cannot excite it; " + (
                "it moves the plant states" if moves else "integrator offset only, it never moves theta or x"
            )
        return out
    verdict = stability(poles)
    out["closed loop"] = f"{verdict}: closed-loop poles {', '.join(_fmt_c(p) for p in poles)}"
    if d.observer_poles is not None and not d.discrete:
        out["observer"] = "poles " + ", ".join(_fmt_c(p) for p in d.observer_poles)
    return out


def _fmt_c(p) -> str:
    p = complex(p)
    if abs(p.imag) < 1e-12 * max(1.0, abs(p)):
        return f"{p.real:.4g}"
    return f"{p.real:.4g}{p.imag:+.4g}j"


def linear_views(scenario) -> LinearViews:
    """Step, impulse, poles, loop gain, Bode, margins, root locus and verdicts of the scenario's design.

    Parameters
    ----------
    scenario : invpend.specs.scenarios.Scenario
        The page's scenario.

    Returns
    -------
    LinearViews
        The linear views.
    """
    import control

    from ..analysis import responses, stability
    from ..design import controllers
    from ..sim.loop import linearized, simulate

    loop = scenario.loop
    ctrl = loop.controller
    plant = _design_plant(scenario)
    record = scenario.design.as_dict()
    design = {k: record[k] for k in ("type", "K", "Q", "R", "L", "nbar") if k in record}
    rows = {"theta": np.array([1.0, 0, 0, 0]), "x": np.array([0, 0, 1.0, 0])}
    if loop.sample_time is None:
        cl = controllers.close_loop(plant, ctrl, outputs=rows)[:2, :]  # theta, x
        poles = np.sort_complex(np.linalg.eigvals(np.asarray(cl.A)))
        step = responses.step(cl, T_LINEAR, title="step in the cart reference r", input=0)
        imp = responses.impulse(cl, T_LINEAR, title="impulse in the disturbance force d", input=1)
        L = loop_gain(plant, ctrl)
        H = frequency_response(L, OMEGA)
        with warnings.catch_warnings():  # python-control compares NaNs when a margin does not exist
            warnings.simplefilter("ignore", RuntimeWarning)
            gm, pm, wpc, wgc = control.margin(L)
        margins = {
            "gain_margin": float(gm),
            "phase_margin_deg": float(pm),
            "phase_crossover": float(wpc),
            "gain_crossover": float(wgc),
        }
        zeros = np.asarray(L.zeros()) if ctrl.kind != "none" else np.zeros(0)
        locus = None
        if ctrl.kind in ("pid", "double-pid"):
            locus = root_locus(L, LOCUS_GAINS)
        bode = (OMEGA, np.abs(H), np.unwrap(np.angle(H)))
        design["closed_loop_poles"] = [[float(p.real), float(p.imag)] for p in poles]
        # the closed loop is judged on the poles r and d reach (PBH): the double PID's hidden pole at 0 is no fault
        from ..analysis import modes

        reach = [m.pole for m in modes(cl) if m.controllable]
        unstable = stability(reach) == "unstable"
        note = ""
    else:
        poles = _sampled_closed_loop(scenario)
        kw = dict(duration=float(T_LINEAR[-1]), output_dt=float(T_LINEAR[1] - T_LINEAR[0]))
        lin = linearized(loop).replace(u_max=math.inf, theta_limit=math.inf, disturbances=())
        step = _engine_response(simulate(lin.replace(reference=((0.0, 1.0),)), np.zeros(4), **kw), "step")
        from ..sim.loop import Disturbance

        kick = (Disturbance(kind="impulse", start=0.0, area=1.0, width=1e-3),)
        imp = _engine_response(simulate(lin.replace(disturbances=kick), np.zeros(4), **kw), "impulse")
        L = bode = margins = locus = None
        zeros = np.zeros(0)
        design["closed_loop_poles_z"] = [[float(p.real), float(p.imag)] for p in poles]
        unstable = float(np.max(np.abs(poles))) >= 1
        note = "sampled loop: responses from the engine on the linearised plant, poles in the z-plane"
    verdicts = _verdicts(scenario, plant, poles)
    return LinearViews(design, poles, verdicts, unstable, step, imp, L, bode, margins, locus, zeros, note)


def _engine_response(tr, kind: str):
    """A :class:`~invpend.analysis.responses.Response` from an engine run (sampled loops)."""
    from ..analysis.responses import Response

    sig = {"theta": tr.column("theta"), "x": tr.column("x")}
    return Response(f"{kind} (sampled loop)", kind, tr.t, sig, {k: None for k in sig})


# ----------------------------------------------------------------------------
# the nonlinear run


@dataclasses.dataclass(frozen=True)
class NonlinearView:
    """The scenario's nonlinear run and its summary, as the page shows them.

    Parameters
    ----------
    run : invpend.sim.runner.Run
        The run.
    summary : dict
        Its summary.
    """

    run: object  # invpend.sim.runner.Run
    summary: dict


def nonlinear_view(scenario) -> NonlinearView:
    """The scenario's run on the nonlinear plant with the linear loop beside it (``invpend simulate``'s runner).

    Parameters
    ----------
    scenario : invpend.specs.scenarios.Scenario
        The page's scenario.

    Returns
    -------
    NonlinearView
        The run and its summary.
    """
    from ..sim import runner

    run = runner.run(scenario)
    return NonlinearView(run, run.summary())


def gains_text(scenario, fmt: str) -> str:
    """The design as ``invpend export-gains`` writes it (``fmt`` "c" or "json").

    Parameters
    ----------
    scenario : invpend.specs.scenarios.Scenario
        The page's scenario.
    fmt : {"c", "json"}
        A C header or JSON.

    Returns
    -------
    str
        The text.
    """
    import json

    from ..files import export

    data = export.gains(scenario)
    return export.c_header(data) if fmt == "c" else json.dumps(data, indent=2) + "\n"


def warm(settings: Settings) -> None:
    """Load python-control and the compiled engine once, so the first page opens quickly.

    Parameters
    ----------
    settings : Settings
        The inputs of the first page.
    """
    try:
        sc, _ = build_scenario(settings)
    except StudioInputError:
        return  # the page will say what is wrong
    plant_view(sc)
    linear_views(sc)
    nonlinear_view(sc)
