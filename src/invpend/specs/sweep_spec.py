"""The sweep file as a typed spec: a kind, a base scenario and the table of that kind.

:func:`invpend.app.sweeps.plan` lays out the runs of a validated
:class:`SweepSpec`; the defaults here are the ones a sweep file leaves out.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from .base import HERE, Int, Num, Spec, Str, Vec2, fail, schema_of
from .scenario_spec import PIDGains, ScenarioSpec

KINDS = ("roa", "robustness", "gains")
Grid = Annotated[tuple[Num, ...], Field(min_length=3, max_length=3, description="[min, max, count]")]
Angle = Annotated[Num, Field(ge=-math.pi, le=math.pi)]
SpreadName = Literal["M", "m", "b", "l", "I"]


def _grid(v):
    if not isinstance(v, tuple) or len(v) != 3:
        return v
    lo, hi, n = v
    if not (n >= 1 and n == int(n) and hi >= lo):
        raise fail(f"{HERE} must be [min, max, count] with a whole count >= 1 and max >= min")
    return v


class RegionOfAttraction(Spec):
    """Which initial states each controller catches, on a (theta0, theta_dot0) grid."""

    theta: Grid = Field((-0.8, 0.8, 33), description="initial angles [rad]: [min, max, count]")
    theta_dot: Grid = Field((-3.0, 3.0, 25), description="initial rates [rad/s]: [min, max, count]")
    x: Num = Field(0.0, description="initial cart position [m]")
    controllers: Annotated[tuple[Literal["scenario", "lqr", "pid", "double-pid"], ...], Field(min_length=1)] = Field(
        ("scenario",), description="the scenario's controller, a default LQR, angle PID, double PID"
    )
    max_force: Num | None = Field(None, gt=0.0, description="also run with this motor limit [N]")

    @field_validator("theta", "theta_dot")
    @classmethod
    def _grids(cls, v):
        return _grid(v)

    @field_validator("controllers", mode="before")
    @classmethod
    def _names(cls, v):
        if not isinstance(v, list) or not v or not all(isinstance(n, str) for n in v):
            raise fail("roa.controllers must be a list of names")
        for n in v:
            if n not in ("scenario", "lqr", "pid", "double-pid"):
                raise fail(f"roa.controllers: unknown controller {n!r} (scenario, lqr, pid, double-pid)")
        return v


class Robustness(Spec):
    """The scenario's controller on plants drawn around the nominal one."""

    samples: Num = Field(1000, ge=1, description="how many plants")
    seed: Int = Field(0, ge=0, description="random seed")
    distribution: Literal["uniform", "normal"] = Field("uniform", description="relative errors: uniform or normal")
    spread: dict[SpreadName, Annotated[Num, Field(ge=0.0, le=20.0)]] = Field(
        {"M": 0.2, "m": 0.2, "b": 0.5, "l": 0.1, "I": 0.5},
        description="relative spread of each parameter (uniform half-width or normal sigma)",
    )
    theta0: Angle | Vec2 = Field(0.2, description="initial angle [rad], or [min, max] drawn uniformly")

    @model_validator(mode="after")
    def _ranges(self):
        if self.samples != int(self.samples):
            raise fail(f"robustness.samples must be a whole number, got {self.samples:g}")
        limit = 1.0 if self.distribution == "uniform" else 1.0 / 3.0
        for k in ("M", "m", "l"):
            if self.spread.get(k, 0.0) >= limit:
                raise fail(
                    f"robustness.spread.{k} must be below {limit:.3g} for a {self.distribution} spread "
                    f"(the {k} must stay > 0)"
                )
        if isinstance(self.theta0, tuple):
            lo, hi = self.theta0
            if not -math.pi <= lo <= hi <= math.pi:
                raise fail("robustness.theta0 = [min, max] must lie in [-pi, pi] with min <= max")
        return self


class Gains(Spec):
    """A grid of LQR weights or PID gains, scored from one initial angle."""

    design: Literal["lqr", "pid"] = Field("lqr", description="LQR weight grid or PID gain grid")
    q_theta: Grid = Field((1.0, 100.0, 12), description="LQR angle weight Q[0, 0]: [min, max, count]")
    r: Grid = Field((0.05, 2.0, 12), description="LQR input weight R: [min, max, count]")
    kp: Grid = Field((20.0, 200.0, 12), description="PID kp: [min, max, count]")
    kd: Grid = Field((2.0, 40.0, 12), description="PID kd: [min, max, count]")
    ki: Num = Field(PIDGains.model_fields["ki"].default, description="PID ki, the same for every run")
    theta0: Angle = Field(0.2, description="initial angle [rad]")

    @field_validator("q_theta", "r", "kp", "kd")
    @classmethod
    def _grids(cls, v):
        return _grid(v)


class SweepSpec(Spec):
    """A sweep file."""

    name: Str = Field("sweep", description="the sweep's name (default: the file's)")
    description: Str = Field("", description="one line on what it shows")
    kind: Literal[KINDS] = Field(description=", ".join(KINDS))
    scenario: ScenarioSpec = Field(ScenarioSpec(), description="the base scenario (any scenario keys)")
    roa: RegionOfAttraction = Field(RegionOfAttraction(), description="kind = 'roa'")
    robustness: Robustness = Field(Robustness(), description="kind = 'robustness'")
    gains: Gains = Field(Gains(), description="kind = 'gains'")

    @model_validator(mode="before")
    @classmethod
    def _base_name(cls, data):
        if isinstance(data, dict) and isinstance(data.get("scenario", {}), dict) and "name" in data:
            data = {**data, "scenario": {"name": data["name"], **data.get("scenario", {})}}
        return data

    @model_validator(mode="after")
    def _continuous(self):
        s = self.scenario
        if s.sampling.time is not None or s.controller.type == "swing-up":
            raise fail("sweeps run continuous LTI controllers (no sampling.time, no swing-up)")
        if s.disturbance or s.plant.model != "nonlinear":
            raise fail("sweeps run the nonlinear plant without disturbances")
        if s.plant.input == "voltage" and self.roa.max_force is not None:
            raise fail("roa.max_force is a force: the voltage plant is limited by scenario.actuator.max_voltage")
        return self


def json_schema() -> dict:
    """The JSON Schema of a sweep file (draft 2020-12), for editors and ``invpend sweep --schema``."""
    return schema_of(SweepSpec, "invpend sweep file")
