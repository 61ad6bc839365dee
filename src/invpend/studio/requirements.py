"""The page's requirement sheet and tuning inputs: ``[requirements]`` and ``[tune]`` of a tune file.

One table, :data:`SHEET_FIELDS`, as :data:`invpend.studio.fields.FIELDS` is for the scenario: each
input names the tune spec's pydantic model and field it sets (``invpend.specs.tune_spec``), whose
default and bounds it takes (a requirement's "none" is 0).  :class:`Sheet` is built from it.
:func:`tune_data` writes the page's scenario with the two tables (the file ``invpend tune`` runs),
:func:`status` judges the page's design against the sheet with :func:`invpend.tuning.judge` (the tuner's own
final check: what the page says and what ``invpend tune`` says agree), and
:func:`settings_from_tuned` puts a tuned design back into the page's inputs.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np

from ..errors import InvpendError
from ..specs import tune_spec as ts
from ..tuning import judge
from .fields import PageField, Settings, page_default, replace_inputs
from .scenario import StudioInputError, scenario_data

#: the plant parameters a page's spread applies to (the shipped tune files' choice: not g, not the pivot friction)
SPREAD_NAMES = ("M", "m", "b", "l", "I")

#: every input of the sheet, in the order of the widgets
SHEET_FIELDS: tuple[PageField, ...] = (
    PageField("req_settling_time", ts.Requirements, "settling_time", "float", "settling time 2 % [s] (0 = none)"),
    PageField("req_settling_signal", ts.SignalBound, "signal", "select", "settling of"),
    PageField("req_overshoot", ts.Requirements, "overshoot", "float", "overshoot [%] (0 = none)"),
    PageField("req_overshoot_signal", ts.SignalBound, "signal", "select", "overshoot of"),
    PageField("req_rise_time", ts.Requirements, "rise_time", "float", "rise time of x [s] (0 = none)"),
    PageField("req_max_theta", ts.MaxAbs, "theta", "float", "max |theta| [rad] (0 = none)"),
    PageField("req_max_x", ts.MaxAbs, "x", "float", "max |x| [m] (0 = none)"),
    PageField("req_max_u", ts.MaxAbs, "u", "float", "max |u| [N] (0 = none)"),
    PageField("req_gain_margin_db", ts.Requirements, "gain_margin_db", "float", "gain margin [dB] (0 = none)"),
    PageField("req_phase_margin_deg", ts.Requirements, "phase_margin_deg", "float", "phase margin [deg] (0 = none)"),
    PageField("req_delay_margin", ts.Requirements, "delay_margin", "float", "delay margin [s] (0 = none)"),
    PageField("req_damping", ts.Requirements, "damping", "float", "damping zeta >= (0 = none)"),
    PageField("rob_spread", None, "", "float", "spread +- M, m, b, l, I [-]"),
    PageField("rob_samples", ts.Robust, "samples", "int", "plant samples"),
    PageField("rob_seed", ts.Robust, "seed", "int", "plant samples' seed"),
    PageField("tune_bounds", ts.TuneTable, "bounds", "text", "free keys, as [tune].bounds (empty: around the gains)"),
    PageField("tune_budget", ts.TuneTable, "budget", "int", "budget (designs)"),
    PageField("tune_objective", ts.TuneTable, "objective", "select", "objective"),
    PageField("tune_seed", ts.TuneTable, "seed", "int", "search seed"),
)  # fmt: skip

SHEET_BY_NAME = {f.name: f for f in SHEET_FIELDS}
#: the sheet's inputs of its own or that the spec requires (no default there): their page values
_PAGE_VALUES = {"rob_spread": 0.0, "tune_bounds": ""}
_TYPES = {"float": float, "int": int, "text": str, "select": str}


def sheet_default(f: PageField):
    """The page's default of a sheet input: its spec field's (a requirement's None as 0).

    Parameters
    ----------
    f : PageField
        An entry of :data:`SHEET_FIELDS`.

    Returns
    -------
    object
        The value.
    """
    return _PAGE_VALUES[f.name] if f.name in _PAGE_VALUES else page_default(f)


Sheet = dataclasses.make_dataclass(
    "Sheet",
    [(f.name, _TYPES[f.kind], dataclasses.field(default=sheet_default(f))) for f in SHEET_FIELDS],
    frozen=True,
    namespace={"replace": replace_inputs},
)
Sheet.__module__ = __name__
Sheet.__doc__ = (
    "The page's requirement sheet and tuning inputs (one field per :data:`SHEET_FIELDS` entry, with its spec field's "
    "default; 0 is no requirement).\n\nParameters\n----------\n"
    + "\n".join(f"{f.name} : {_TYPES[f.kind].__name__}\n    ``{f.label}``" for f in SHEET_FIELDS)
    + "\n"
)


def requirements_table(sh: Sheet) -> dict:
    """The ``[requirements]`` table of the sheet (only the requirements given; the robust plants).

    Parameters
    ----------
    sh : Sheet
        The sheet.

    Returns
    -------
    dict
        The table, as a tune file writes it.
    """
    req: dict = {}
    for key, sig in (("settling_time", sh.req_settling_signal), ("overshoot", sh.req_overshoot_signal)):
        if getattr(sh, f"req_{key}"):
            req[key] = {"signal": sig, "max": float(getattr(sh, f"req_{key}"))}
    if sh.req_rise_time:
        req["rise_time"] = {"signal": "x", "max": float(sh.req_rise_time)}
    bounds = {k: float(getattr(sh, f"req_max_{k}")) for k in ("theta", "x", "u") if getattr(sh, f"req_max_{k}")}
    if bounds:
        req["max_abs"] = bounds
    for key in ("gain_margin_db", "phase_margin_deg", "delay_margin", "damping"):
        if getattr(sh, f"req_{key}"):
            req[key] = float(getattr(sh, f"req_{key}"))
    if req:  # with no spread every sample is the nominal plant: one is enough
        spread = {k: float(sh.rob_spread) for k in SPREAD_NAMES} if sh.rob_spread else {}
        req["robust"] = {"spread": spread, "samples": int(sh.rob_samples) if spread else 1, "seed": int(sh.rob_seed)}
    return req


def default_bounds(s: Settings) -> str:
    """Bounds around the page's gains (a decade each way, sign kept) as ``[tune].bounds`` writes them.

    The angle PID's and the double PID's kp, ki, kd; the LQR's Q diagonal within the page's sliders
    (1e-3 to 1e3, R fixed: only their ratio matters).

    Parameters
    ----------
    s : Settings
        The page's inputs.

    Returns
    -------
    str
        The text of the bounds box ("" for a controller the page offers no default for).
    """

    def around(v: float) -> str:
        lo, hi = sorted((v / 10.0, v * 10.0))
        return f"[{lo:.4g}, {hi:.4g}]"

    def gains(prefix: str) -> str:
        keys = [k for k in ("kp", "ki", "kd") if getattr(s, prefix + k)]
        return ", ".join(f"{k} = {around(getattr(s, prefix + k))}" for k in keys)

    if s.controller == "pid":
        return gains("")
    if s.controller == "double-pid":
        return f"angle = {{ {gains('')} }}, cart = {{ {gains('cart_')} }}"
    if s.controller == "lqr":
        return "q_diag = [" + ", ".join(["[0.001, 1000.0]"] * 4) + "]"
    return ""


def parse_bounds(text: str) -> dict:
    """The bounds box's text (the keys of an inline TOML table: ``kp = [10, 500], kd = [1, 80]``) as a table.

    Parameters
    ----------
    text : str
        The box's text.

    Returns
    -------
    dict
        ``[tune].bounds``.

    Raises
    ------
    StudioInputError
        For text that is not such a table (one line, on the tuning inputs).
    """
    try:
        return tomllib.loads(f"bounds = {{ {text} }}")["bounds"]
    except tomllib.TOMLDecodeError as exc:
        raise StudioInputError("tune", f"tune bounds: not a TOML table's keys ({exc}), got {text!r}") from None


def tune_data(s: Settings, sh: Sheet) -> dict:
    """The page's scenario with ``[tune]`` and ``[requirements]``: a tune file ``invpend tune`` runs.

    Parameters
    ----------
    s : Settings
        The page's inputs.
    sh : Sheet
        Its requirement sheet and tuning inputs.

    Returns
    -------
    dict
        The tune file's tables.

    Raises
    ------
    StudioInputError
        When the sheet names no requirement or no free key.
    """
    req = requirements_table(sh)
    if not req:
        raise StudioInputError("tune", "the sheet names no requirement: give at least one bound above")
    text = sh.tune_bounds.strip() or default_bounds(s)
    if not text:
        raise StudioInputError("tune", f"no default bounds for a {s.controller} controller: type them")
    tune = {"budget": int(sh.tune_budget), "objective": sh.tune_objective, "seed": int(sh.tune_seed)}
    return scenario_data(s) | {"tune": tune | {"bounds": parse_bounds(text)}, "requirements": req}


def _inline(v) -> str:
    """A value of ``[tune].bounds`` as inline TOML (what the bounds box holds)."""
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_inline(e)}" for k, e in v.items()) + " }"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_inline(e) for e in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def sheet_from_tune(data: dict, base: Sheet | None = None) -> Sheet:
    """The sheet of a tune file's ``[requirements]`` and ``[tune]`` (a file the page downloaded, or any): what it
    has no input for is left at ``base`` (a spread that differs between parameters: its largest).

    Parameters
    ----------
    data : dict
        A tune file's tables.
    base : Sheet, optional
        The sheet to start from; the defaults when None.

    Returns
    -------
    Sheet
        The sheet.
    """
    req, tune = data.get("requirements", {}), data.get("tune", {})
    linear = ("gain_margin_db", "phase_margin_deg", "delay_margin", "damping")
    ch: dict = {f"req_{k}": 0.0 for k in ("settling_time", "overshoot", "rise_time", "max_theta", "max_x", "max_u")}
    ch |= {f"req_{k}": 0.0 for k in linear}
    for key in ("settling_time", "overshoot", "rise_time"):
        if key in req:
            ch[f"req_{key}"] = float(req[key]["max"])
            if key != "rise_time":
                ch[f"req_{key.split('_')[0]}_signal"] = req[key].get("signal", "x")
    ch |= {f"req_max_{k}": float(v) for k, v in req.get("max_abs", {}).items()}
    ch |= {
        f"req_{k}": float(req[k]) for k in ("gain_margin_db", "phase_margin_deg", "delay_margin", "damping") if k in req
    }
    robust = req.get("robust", {})
    ch["rob_spread"] = float(max(robust.get("spread", {}).values(), default=0.0))
    ch |= {f"rob_{k}": int(robust[k]) for k in ("samples", "seed") if k in robust}
    ch |= {f"tune_{k}": tune[k] for k in ("budget", "objective", "seed") if k in tune}
    if "bounds" in tune:
        ch["tune_bounds"] = _inline(tune["bounds"])[2:-2]
    return (base or Sheet()).replace(**ch)


@dataclasses.dataclass(frozen=True)
class Status:
    """The page's design judged against the sheet, as ``invpend tune`` judges its tuned design.

    Parameters
    ----------
    rows : list of dict
        Each requirement's verdict (:func:`invpend.tuning.judge`'s, as ``summary.json`` lists them: ``requirement``,
        ``signal``, ``kind``, ``bound``, ``unit``, ``worst_case``, ``slack``, ``met``, ``over``).
    met : bool
        Every requirement met.
    message : str
        Why there is no verdict (a sheet the tuner cannot run on this scenario), else "".
    """

    rows: list
    met: bool
    message: str = ""


def status(data: dict) -> Status:
    """Each requirement of a tune file's sheet on the page's design, by :func:`invpend.tuning.judge` (the tuner's
    final check: every plant, the scenario's output grid, the linear ones on the nominal plant).

    Parameters
    ----------
    data : dict
        :func:`tune_data` of the page (its [controller] table is the page's design).

    Returns
    -------
    Status
        The verdicts, or the one line saying why the tuner cannot judge this scenario.
    """
    try:
        j = judge(data)
    except InvpendError as exc:
        return Status([], False, str(exc))
    return Status(j.requirements, j.met)


def settings_from_tuned(s: Settings, tuned: dict[str, float]) -> Settings:
    """The page's inputs with a tuning's values (``angle.kp``, ``cart.kd``, ``q_diag[2]``, ``r`` ... as the
    tuner names them).

    Parameters
    ----------
    s : Settings
        The page's inputs.
    tuned : dict of str to float
        :attr:`invpend.tuning.result.TuneResult.tuned`.

    Returns
    -------
    Settings
        The inputs with the tuned values (the LQR weights as the log sliders hold them).

    Raises
    ------
    StudioInputError
        For a tuned key the page has no input for.
    """
    ch = {}
    for name, v in tuned.items():
        if name.startswith("q_diag["):
            ch[f"q{int(name[7:-1]) + 1}"] = math.log10(v)
        elif name == "r":
            ch["log_r"] = math.log10(v)
        elif name.startswith("angle."):
            ch[name[6:]] = float(v)
        elif name.startswith("cart."):
            ch[f"cart_{name[5:]}"] = float(v)
        else:
            ch[name] = float(v)
    unknown = [k for k in ch if k not in Settings.__dataclass_fields__]
    if unknown:
        raise StudioInputError("tune", f"the page has no input for the tuned {', '.join(unknown)}")
    return s.replace(**ch)


def result_line(result) -> str:
    """The one line ``invpend tune`` prints of a finished tuning's verdict (met, or which requirements it misses).

    Parameters
    ----------
    result : invpend.tuning.result.TuneResult
        The tuning.

    Returns
    -------
    str
        The line, with the evaluations it took.
    """
    verdict = result.text().splitlines()[1]
    o = result.outcome
    return f"{verdict} ({o.evaluations} designs in {o.seconds:.1f} s, seed {result.seed})"


#: the settling boundary of the pole map: a pole at Re s = -sigma decays by e^(-sigma t), to 2 % at
#: t = ln(50) / sigma ~ 4 / sigma (Control System Designer's and the textbooks' 4 / Ts)
SETTLING_SIGMA_TS = 4.0


def _step(signal: str, z0, reference: float) -> tuple[float, float, float]:
    """(start, target, step) of a signal's response, as the tuner measures it (``tuning.measures``)."""
    if signal == "x":
        return float(z0[2]), float(reference), float(reference - z0[2])
    return float(z0[0]), 0.0, float(-z0[0])


def first_crossing(t: np.ndarray, y: np.ndarray, level: float, rising: bool) -> float:
    """When ``y`` first reaches ``level`` [s], linearly interpolated between samples; inf if it never does.

    Parameters
    ----------
    t : ndarray
        Sample times [s].
    y : ndarray
        The signal at those times (any unit).
    level : float
        The level, in the signal's unit.
    rising : bool
        Reached from below (``y >= level``), else from above (``y <= level``).

    Returns
    -------
    float
        The time [s].
    """
    hit = y >= level if rising else y <= level
    if not hit.any():
        return math.inf
    j = int(np.argmax(hit))
    if j == 0:
        return float(t[0])
    a, b = y[j - 1], y[j]
    return float(t[j - 1] + (level - a) / (b - a) * (t[j] - t[j - 1]))


def time_regions(sh: Sheet, scenario, t=None, x=None) -> dict[str, list]:
    """The forbidden regions of the sheet's time-domain requirements, as Control System Designer shades them.

    On the run's plot (theta [rad] and x [m]): outside the 2 % band after the settling time, above the
    overshoot ceiling, below 90 % of the cart's step after the rise time (counted from the run's 10 %
    crossing, as the tuner measures a rise time), beyond each bound on ``abs(theta)`` and ``abs(x)``; on the u
    plot beyond the bound on ``abs(u)``.  Each region is (left, right, bottom, top, signal), unbounded sides as +-inf.

    Parameters
    ----------
    sh : Sheet
        The sheet.
    scenario : invpend.app.scenarios.Scenario
        The page's scenario (its initial state, reference and duration).
    t, x : ndarray, optional
        The run's time [s] and cart position [m] (for the rise time's 10 % crossing; without them, from t = 0).

    Returns
    -------
    dict
        ``"nl"`` and ``"u"``: lists of regions.
    """
    inf, z0 = math.inf, scenario.z0
    end = float(scenario.spec.simulation.duration)
    reference = float(scenario.spec.reference.schedule()[-1][1])
    nl, u = [], []

    def beyond(level: float, above: bool, left: float, sig: str):
        nl.append((left, end, level, inf, sig) if above else (left, end, -inf, level, sig))

    if sh.req_settling_time:
        start, target, step = _step(sh.req_settling_signal, z0, reference)
        if step:
            band = 0.02 * abs(step)
            beyond(target + band, True, sh.req_settling_time, sh.req_settling_signal)
            beyond(target - band, False, sh.req_settling_time, sh.req_settling_signal)
    if sh.req_overshoot:
        start, target, step = _step(sh.req_overshoot_signal, z0, reference)
        if step:
            ceiling = target + math.copysign(sh.req_overshoot / 100.0 * abs(step), step)
            beyond(ceiling, step > 0, 0.0, sh.req_overshoot_signal)
    if sh.req_rise_time:
        start, target, step = _step("x", z0, reference)
        if step:
            t10 = 0.0 if t is None else first_crossing(t, (x - start) / step, 0.1, True)
            if math.isfinite(t10):
                beyond(start + 0.9 * step, step < 0, t10 + sh.req_rise_time, "x")
    for sig in ("theta", "x"):
        b = getattr(sh, f"req_max_{sig}")
        if b:
            beyond(b, True, 0.0, sig)
            beyond(-b, False, 0.0, sig)
    if sh.req_max_u:
        u += [(0.0, end, sh.req_max_u, inf, "u"), (0.0, end, -inf, -sh.req_max_u, "u")]
    return {"nl": nl, "u": u}


def pole_regions(sh: Sheet, reach: float) -> list[tuple[list, list, str]]:
    """The s-plane's forbidden regions of the sheet: damping below zeta (the wedge about the imaginary axis
    beyond the lines zeta = const, and the right half-plane) and poles slower than the settling time
    (Re s > -4 / Ts), each a polygon (xs, ys, name) reaching ``reach`` from the origin.

    Parameters
    ----------
    sh : Sheet
        The sheet.
    reach : float
        How far the polygons reach [1/s] (beyond the map's view).

    Returns
    -------
    list of tuple
        The polygons.
    """
    R, out = float(reach), []
    if sh.req_damping:
        z = sh.req_damping
        w = math.sqrt(max(0.0, 1.0 - z * z))  # the zeta line's direction (-zeta, +-sqrt(1 - zeta^2))
        out.append(([0.0, -z * R, R, R, -z * R], [0.0, w * R, w * R, -w * R, -w * R], "damping"))
    if sh.req_settling_time:
        s = -SETTLING_SIGMA_TS / sh.req_settling_time
        out.append(([s, R, R, s], [-R, -R, R, R], "settling"))
    return out
