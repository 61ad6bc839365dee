"""The tune file as a typed spec: a scenario plus ``[tune]`` (what is free, within which bounds,
for how many evaluations, minimising what) and ``[requirements]`` (what the tuned loop must do).

A tune file is a scenario file (every scenario table and key) with two more tables::

    [tune]
    budget = 600                    # candidate designs evaluated
    objective = "effort"            # among the designs meeting every requirement
    bounds.angle = { kp = [20, 400], kd = [2, 80] }   # mirrors [controller]: its free keys
    bounds.q_diag = [[1, 1000], 1, [1, 1000], 1]      # a vector: a bound per free entry, a number fixed

    [requirements]
    settling_time = { signal = "x", max = 3.0 }       # 2 % band
    max_abs = { theta = 0.1, u = 10.0 }
    phase_margin_deg = 45.0
    robust = { spread = { M = 0.2, m = 0.2 }, samples = 200, seed = 1 }

:mod:`invpend.tuning` reads it; ``invpend tune --schema`` prints :func:`json_schema`.  Which
controller keys can be free is checked against the controller by :func:`free_paths` (the
controller type is only known once the scenario part is validated).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from .base import HERE, Int, Num, ScenarioError, Spec, Vec2, fail, schema_of
from .scenario_spec import ScenarioSpec

SpreadName = Literal["M", "m", "b", "l", "I", "c"]
Signal = Literal["x", "theta"]
#: a search interval [low, high]: searched in log scale when both ends have one sign (a gain, a weight)
Bound = Vec2
#: a free vector entry is an interval; a fixed one a number
BoundOrFixed = Bound | Num
#: what a free key takes: an interval, or (a vector key) an interval or a fixed number per entry
Leaf = Bound | tuple[BoundOrFixed, ...]
#: the time-domain requirements (checked on the nonlinear runs, every plant sample)
TIME_DOMAIN = ("settling_time", "rise_time", "overshoot", "steady_state_error", "max_abs", "catch")
#: the requirements of the linear model about upright (the nominal plant: checked first, they prune)
LINEAR = ("gain_margin_db", "phase_margin_deg", "delay_margin", "damping")
OBJECTIVES = ("effort", "margin", "settling_time", "rise_time", "overshoot", "steady_state_error")


class SignalBound(Spec):
    """An upper bound on a response measure of one signal (the cart x, or the angle theta)."""

    max: Num = Field(gt=0.0, description="the bound, in the measure's unit")
    signal: Signal = Field("x", description="x: the cart's response to the reference; theta: the angle's return to 0")


class MaxAbs(Spec):
    """Bounds on the largest absolute value over the run (nonlinear plant, saturation included)."""

    theta: Num | None = Field(None, gt=0.0, description="largest |theta| [rad]")
    x: Num | None = Field(None, gt=0.0, description="largest |x| [m]")
    u: Num | None = Field(None, gt=0.0, description="largest |u| applied [N] (volts for the voltage input)")

    def bounds(self) -> dict[str, float]:
        """The bounds given, by signal ([rad], [m], [N])."""
        return {k: v for k, v in self if v is not None}


class Robust(Spec):
    """The plants the time-domain requirements must hold on: samples around the nominal one."""

    spread: dict[SpreadName, Annotated[Num, Field(ge=0.0, lt=1.0)]] = Field(
        {}, description="relative half-width of each parameter's uniform spread, e.g. {M = 0.2} for +-20 %"
    )
    samples: Int = Field(200, ge=1, le=100_000, description="plants: the nominal, the box's corners, then random")
    seed: Int = Field(1, ge=0, description="random seed of the samples")
    quantile: Num = Field(1.0, gt=0.0, le=1.0, description="the share of the plants each requirement must hold on")
    corners: bool = Field(True, description="the 2^k corners of the spread box are among the samples")


class Requirements(Spec):
    """What the tuned loop must do.  Time-domain requirements hold on the nonlinear plant with its
    saturation, on every plant of ``robust`` (or its quantile); margins and damping on the linear
    model of the nominal plant about upright, the loop broken at the plant input."""

    settling_time: SignalBound | None = Field(
        None, description="{max [s], signal}: from then on within 2 % of the step (x) or theta0 (theta) of the target"
    )
    rise_time: SignalBound | None = Field(None, description="{max [s]}: 10 % to 90 % of the cart's step")
    overshoot: SignalBound | None = Field(None, description="{max [%], signal}: past the target, in % of the step")
    steady_state_error: SignalBound | None = Field(
        None, description="{max, signal}: |signal - target| at the end of the run [m] or [rad]"
    )
    max_abs: MaxAbs | None = Field(None, description="{theta [rad], x [m], u [N]}: the largest |value| over the run")
    gain_margin_db: Num | None = Field(
        None, gt=0.0, description="[dB]: |20 log10| of the loop-gain factor at the real-axis crossing nearest 1"
    )
    phase_margin_deg: Num | None = Field(None, gt=0.0, lt=180.0, description="[deg] at every gain crossover")
    delay_margin: Num | None = Field(None, gt=0.0, description="[s]: stable with this input delay")
    damping: Num | None = Field(None, gt=0.0, le=1.0, description="every closed-loop pole's damping ratio zeta >=")
    catch: Num | None = Field(
        None, gt=0.0, lt=math.pi / 2, description="[rad]: caught from rest at this initial angle (and below)"
    )
    robust: Robust = Field(Robust(), description="the plant samples of the time-domain requirements")

    @field_validator("rise_time")
    @classmethod
    def _rise_on_x(cls, v):
        if v is not None and v.signal != "x":
            raise fail(f"{HERE}: a rise time is measured on the cart's step (signal = 'x')")
        return v

    @model_validator(mode="after")
    def _some(self):
        if not self.names():
            raise fail(f"{HERE} names no requirement; give at least one of {', '.join(TIME_DOMAIN + LINEAR)}")
        return self

    def names(self) -> list[str]:
        """The requirements given, in the table's order."""
        out = [k for k in (*TIME_DOMAIN, *LINEAR) if getattr(self, k) is not None]
        if self.max_abs is not None and not self.max_abs.bounds():
            out.remove("max_abs")
        return out


class TuneTable(Spec):
    """The search: the free controller keys with their bounds, the budget, the objective."""

    bounds: dict[str, Leaf | dict[str, Leaf]] = Field(
        description="the free keys of [controller], as that table nests them, each [low, high]; a vector key "
        "(q_diag) takes a [low, high] or a fixed number per entry"
    )
    budget: Int = Field(600, ge=10, le=1_000_000, description="candidate designs to evaluate, at most")
    objective: Literal[OBJECTIVES] = Field(
        "effort",
        description="minimised among the designs that meet every requirement: effort (integral of u^2), "
        "margin (the smallest relative slack, maximised), or a requirement's worst-case value",
    )
    popsize: Int = Field(10, ge=4, le=200, description="differential evolution: candidates per free key")
    seed: Int = Field(0, ge=0, description="the search's random seed (--seed replaces it)")
    tol: Num = Field(1e-3, ge=0.0, le=1.0, description="stop when the population's spread of scores is below")

    @field_validator("bounds")
    @classmethod
    def _intervals(cls, v):
        if not v:
            raise fail(f"{HERE} names no free key")
        for path, lo, hi in _leaves(v):
            if not (lo < hi):
                raise fail(f"{HERE}.{path} must be [low, high] with low < high, got [{lo:g}, {hi:g}]")
        return v


class TuneSpec(ScenarioSpec):
    """A tune file: a scenario, what of its controller is free, and the requirements."""

    tune: TuneTable = Field(description="the search")
    requirements: Requirements = Field(description="what the tuned loop must do")

    @model_validator(mode="after")
    def _objective(self):
        o = self.tune.objective
        if o in OBJECTIVES[2:] and getattr(self.requirements, o) is None:
            raise fail(f"tune.objective = {o!r} minimises that requirement's value: give requirements.{o}")
        return self

    def scenario(self) -> ScenarioSpec:
        """The scenario part alone (what ``tuned.toml`` holds)."""
        return ScenarioSpec.model_validate(self.model_dump(exclude={"tune", "requirements"}))


def _leaves(bounds: dict, prefix: str = ""):
    """(dotted path, low, high) of every interval of ``bounds`` (vector entries as ``key[i]``)."""
    for key, v in bounds.items():
        path = f"{prefix}{key}"
        if isinstance(v, dict):
            yield from _leaves(v, f"{path}.")
        elif all(isinstance(e, int | float) for e in v):
            if len(v) == 2:  # an interval (numbers only, other lengths: free_paths names the problem)
                yield path, *v
        else:
            for i, e in enumerate(v):
                if isinstance(e, tuple):
                    yield f"{path}[{i}]", *e


def free_paths(spec: TuneSpec) -> list[tuple[str, tuple[str | int, ...], float, float]]:
    """The free controller entries: (dotted name, path into the controller table, low, high).

    ``bounds`` mirrors the controller table: ``{angle = {kp = [lo, hi]}}`` frees
    ``controller.angle.kp``; a vector key (``q_diag = [[1, 100], 1, [1, 100], 1]``) frees the
    entries given as intervals.  A pair of numbers is an interval for a scalar key and two fixed
    entries for a vector key of length 2 (none is tunable).

    Parameters
    ----------
    spec : TuneSpec
        The validated tune file.

    Returns
    -------
    list of tuple
        One per free entry, in the file's order.

    Raises
    ------
    invpend.specs.base.ScenarioError
        Naming a key the controller has not, or one that is not a number.
    """
    c = spec.controller.model_dump()
    out = []

    def walk(bounds: dict, table: dict, prefix: tuple):
        for key, v in bounds.items():
            name = ".".join(map(str, (*prefix, key)))
            where = f"tune.bounds.{name}"
            if key not in table or key in ("type", "design"):
                keys = ", ".join(k for k in table if k not in ("type", "design"))
                raise ScenarioError(
                    f"{where}: controller type {spec.controller.type!r} has no key {name!r} to tune (its keys: {keys})"
                )
            current = table[key]
            if isinstance(current, dict):
                if not isinstance(v, dict):
                    raise ScenarioError(f"{where}: controller.{name} is a table; bound its keys: {{kp = [lo, hi]}}")
                walk(v, current, (*prefix, key))
                continue
            if key == "q_diag" and current is None:
                current = [1.0, 1.0, 1.0, 1.0]  # Q = I, the default, as a vector to free entries of
            if isinstance(current, list | tuple):
                entries = list(v) if isinstance(v, tuple) and len(v) == len(current) else None
                if entries is None or not any(isinstance(e, tuple) for e in entries):
                    raise ScenarioError(
                        f"{where}: controller.{name} has {len(current)} entries: give a [low, high] or a fixed "
                        f"number for each, at least one an interval"
                    )
                for i, e in enumerate(entries):
                    if isinstance(e, tuple):
                        out.append((f"{name}[{i}]", (*prefix, key, i), float(e[0]), float(e[1])))
                continue
            if not isinstance(current, int | float) or isinstance(current, bool):
                if not (current is None and isinstance(v, tuple) and len(v) == 2):
                    raise ScenarioError(f"{where}: controller.{name} is not a number to tune")
            if not (isinstance(v, tuple) and len(v) == 2 and all(isinstance(e, int | float) for e in v)):
                raise ScenarioError(f"{where} must be [low, high]")
            out.append((name, (*prefix, key), float(v[0]), float(v[1])))

    walk(spec.tune.bounds, c, ())
    return out


def json_schema() -> dict:
    """The JSON Schema of a tune file (draft 2020-12), for editors and ``invpend tune --schema``."""
    return schema_of(TuneSpec, "invpend tune file")
