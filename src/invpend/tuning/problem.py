"""A tune file made ready to search: the free entries and their scales, the plant samples, the
runs every candidate is judged by.

:func:`problem` validates what the batch engine and the requirements need of the scenario (a
continuous controller or the linear MPC, a constant reference, no disturbance; a step for a step
measure) and
lays out the plant samples once; :meth:`Problem.design` turns a point of the search into the
scenario spec, the controller and its design record, through :func:`invpend.design.build.build`
as every other command does.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from ..design.build import build
from ..design.mpc import require
from ..errors import InvpendError
from ..params import PARAMETER_NAMES, Motor, Params
from ..specs.base import validate
from ..specs.scenario_spec import ScenarioSpec
from ..specs.tune_spec import TuneSpec, free_paths

#: the controllers the batch engine runs (continuous LTI blocks on the full state)
CONTINUOUS = ("pid", "double-pid", "lqr", "place", "gain")
#: the sampled controllers the Python sampled loop runs (:mod:`invpend.tuning.sampled`)
SAMPLED = ("mpc",)
TUNABLE = CONTINUOUS + SAMPLED
#: significant digits of a tuned value (what tuned.toml writes, and what is verified)
DIGITS = 6


class RequirementError(InvpendError, ValueError):
    """A requirement that cannot be computed for this scenario or controller."""


@dataclasses.dataclass(frozen=True)
class Free:
    """One free entry of the controller table.

    Parameters
    ----------
    name : str
        As the summary names it (``angle.kp``, ``q_diag[0]``).
    path : tuple
        Keys (and a vector index) into the controller table.
    low, high : float
        The search interval, in the key's unit.
    log : bool
        Searched on the log10 of the absolute value (both ends of one sign).
    integer : bool
        An integer key (the MPC's horizon): searched linearly on whole numbers.
    """

    name: str
    path: tuple
    low: float
    high: float
    log: bool
    integer: bool = False

    @property
    def sign(self) -> float:
        """The sign of the interval's values (1 for a linear interval)."""
        return -1.0 if self.high < 0 else 1.0

    def unit_bounds(self) -> tuple[float, float]:
        """The interval in search coordinates (log10 of the absolute value, or the value)."""
        if not self.log:
            return self.low, self.high
        a, b = math.log10(abs(self.low)), math.log10(abs(self.high))
        return min(a, b), max(a, b)

    def value(self, y: float) -> float:
        """The key's value at search coordinate ``y``, to :data:`DIGITS` significant digits.

        Parameters
        ----------
        y : float
            The search coordinate.
        """
        if self.integer:
            return int(round(float(y)))
        v = self.sign * 10.0**y if self.log else float(y)
        return float(f"{v:.{DIGITS}g}")


@dataclasses.dataclass(frozen=True)
class Problem:
    """What every candidate is judged by.

    Parameters
    ----------
    spec : TuneSpec
        The tune file.
    data : dict
        The scenario part of the file as written (tuned.toml is this with the tuned values).
    free : tuple of Free
        The search's coordinates.
    plants : ndarray (S, 7)
        Plant samples, rows [M, m, b, l, I, g, c] (SI units); row 0 is the nominal plant.
    nominal : Params
        The scenario's plant.
    z0 : ndarray (4,)
        Initial state [rad, rad/s, m, m/s].
    reference : float
        The constant cart reference [m].
    first_plants : int
        How many plants (the nominal and the box's corners) the search runs a candidate on first.
    """

    spec: TuneSpec
    data: dict
    free: tuple[Free, ...]
    plants: np.ndarray
    nominal: Params
    z0: np.ndarray
    reference: float
    #: the plants run first in the search (the nominal and the box's corners)
    first_plants: int = 1

    @property
    def sample_time(self) -> float | None:
        """The sampled controller's Ts [s] (the linear MPC), None for a continuous one."""
        return self.spec.sampling.time if self.spec.controller.type in SAMPLED else None

    @property
    def requirements(self):
        """The ``[requirements]`` table."""
        return self.spec.requirements

    @property
    def input(self) -> str:
        """The plant's input (force, acceleration, voltage)."""
        return self.spec.plant.input

    @property
    def motor(self) -> Motor | None:
        """The voltage input's motor."""
        return self.spec.plant.motor_model()

    def bounds(self) -> list[tuple[float, float]]:
        """The search box, in search coordinates."""
        return [f.unit_bounds() for f in self.free]

    def start(self) -> np.ndarray | None:
        """The file's own values of the free entries, in search coordinates (a member of the first
        population), or None if one is missing or outside its interval."""
        c = self.spec.controller.model_dump()
        y = []
        for f in self.free:
            v = c
            for key in f.path:
                v = v[key] if v is not None else None
            if f.path[0] == "q_diag" and c.get("q_diag") is None:
                v = 1.0  # Q = I
            if not isinstance(v, int | float) or not min(f.low, f.high) <= v <= max(f.low, f.high):
                return None
            y.append(math.log10(abs(v)) if f.log else float(v))
        return np.array(y)

    def values(self, y) -> dict[str, float]:
        """The free entries' values at search point ``y``, by name.

        Parameters
        ----------
        y : array_like, shape (d,)
            A point of the search (per free entry: the log10 of the absolute value, or the value).
        """
        return {f.name: f.value(v) for f, v in zip(self.free, y)}

    def controller_table(self, y) -> dict:
        """The scenario's [controller] table with the free entries at ``y`` (as written to tuned.toml).

        Parameters
        ----------
        y : array_like, shape (d,)
            A point of the search (per free entry: the log10 of the absolute value, or the value).
        """
        table = _deep_copy(self.data.get("controller", {}))
        for f, v in zip(self.free, y):
            _set(table, f.path, f.value(v), self.spec.controller)
        return table

    def scenario_data(self, y) -> dict:
        """The scenario file's data with the free entries at ``y``.

        Parameters
        ----------
        y : array_like, shape (d,)
            A point of the search (per free entry: the log10 of the absolute value, or the value).
        """
        return {**self.data, "controller": self.controller_table(y)}

    def table_with(self, fields: dict) -> dict:
        """The scenario's [controller] table with ``fields`` set in it.

        Parameters
        ----------
        fields : dict
            Values by the free entries' names (``kp``, ``angle.kd``, ``q_diag[2]``: the keys of
            ``summary.json``'s ``tuned``), or [controller] keys (a table such as ``angle`` merged key by key).

        Returns
        -------
        dict
            The table (the file's own left as it is).
        """
        table = _deep_copy(self.data.get("controller", {}))
        free = {f.name: f for f in self.free}
        for name, v in fields.items():
            if name in free:
                _set(table, free[name].path, v, self.spec.controller)
            else:
                _merge(table, name, _deep_copy(v))
        return table

    def design(self, y):
        """(ScenarioSpec, Controller, DesignRecord) at search point ``y``.

        Parameters
        ----------
        y : array_like, shape (d,)
            A point of the search (per free entry: the log10 of the absolute value, or the value).

        Raises
        ------
        ScenarioError
            For a point whose design fails (an LQR weight that makes Q indefinite, ...).
        """
        s = validate(ScenarioSpec, self.scenario_data(y), top="the tuned scenario")
        ctrl, record = build(s)
        return s, ctrl, record


def require_local(problem: Problem) -> None:
    """A one-line error for running ``problem`` on Dask when its runs cannot go there (the linear MPC's).

    Parameters
    ----------
    problem : Problem
        The laid-out tune file.

    Raises
    ------
    RequirementError
        For a sampled controller.
    """
    if problem.sample_time is not None:
        raise RequirementError(
            "--scheduler: the linear MPC's runs are Python sampled loops (an OSQP workspace each) and run "
            "here, not on Dask; drop --scheduler"
        )


def _deep_copy(v):
    if isinstance(v, dict):
        return {k: _deep_copy(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_deep_copy(x) for x in v]
    return v


def _merge(table: dict, key: str, value) -> None:
    """``table[key] = value``, a table merged into the one there key by key."""
    if isinstance(value, dict) and isinstance(table.get(key), dict):
        for k, v in value.items():
            _merge(table[key], k, v)
    else:
        table[key] = value


def _set(table: dict, path: tuple, value: float, controller) -> None:
    """Put ``value`` at ``path`` in the (raw) controller table, filling what the file left to defaults."""
    node, spec_node = table, controller
    for i, key in enumerate(path[:-1]):
        nxt = path[i + 1]
        if isinstance(nxt, int):  # a vector entry: the vector as the spec holds it (q_diag: Q = I by default)
            current = getattr(spec_node, key, None)
            node.setdefault(key, list(current) if current is not None else [1.0, 1.0, 1.0, 1.0])
            node[key][nxt] = value
            return
        node = node.setdefault(key, {})
        spec_node = getattr(spec_node, key, None)
    node[path[-1]] = value


def _sample(nominal: Params, robust) -> tuple[np.ndarray, int]:
    """Plant rows: the nominal, the corners of the spread box (``robust.corners``), then uniform
    draws; and how many rows come before the draws.  Without a spread every sample would be the
    nominal plant: one row, not ``robust.samples`` copies of it."""
    row = np.array([getattr(nominal, k) for k in PARAMETER_NAMES], dtype=float)
    n, spread = robust.samples, dict(robust.spread)
    names = [k for k, v in spread.items() if v > 0]
    if not names:
        n = 1
    rows = [row]
    if robust.corners and names and 1 + 2 ** len(names) <= n:
        for signs in itertools.product((-1.0, 1.0), repeat=len(names)):
            r = row.copy()
            for k, s in zip(names, signs):
                r[PARAMETER_NAMES.index(k)] *= 1.0 + s * spread[k]
            rows.append(r)
    first = min(n, len(rows))
    rng = np.random.default_rng(robust.seed)
    more = n - len(rows)
    if more > 0:
        draws = np.tile(row, (more, 1))
        for k in names:
            draws[:, PARAMETER_NAMES.index(k)] *= 1.0 + rng.uniform(-spread[k], spread[k], more)
        rows += list(draws)
    return np.array(rows[:n]), first


def problem(spec: TuneSpec, data: dict) -> Problem:
    """The tune file ``spec`` (and its raw ``data``) laid out for the search.

    Parameters
    ----------
    spec : TuneSpec
        The validated tune file.
    data : dict
        The file as parsed (its scenario tables are what tuned.toml keeps).

    Returns
    -------
    Problem

    Raises
    ------
    ScenarioError
        For a free key the controller does not have.
    RequirementError
        For a scenario the tuner cannot run, or a requirement it cannot compute here.
    """
    kind = spec.controller.type
    if kind not in TUNABLE:
        raise RequirementError(
            f"controller type {kind!r} cannot be tuned here: the batch engine runs continuous LTI controllers "
            f"({', '.join(CONTINUOUS)}) and the Python sampled loop the linear MPC ('mpc')"
        )
    sampled = kind in SAMPLED
    if not sampled and (spec.sampling.time is not None or getattr(spec.controller, "discrete", False)):
        raise RequirementError("tune runs continuous controllers on the batch engine: drop sampling.time")
    if sampled and spec.sampling.delay:
        raise RequirementError("tune runs the linear MPC without a computation delay: drop sampling.delay")
    if sampled:
        require("osqp")  # the extra missing: one line now, not a search of designs that all fail
    if spec.disturbance or any(spec.noise.std()):
        raise RequirementError("tune runs without disturbances and noise: drop the [[disturbance]] and [noise] tables")
    if spec.plant.model != "nonlinear":
        raise RequirementError("tune checks the requirements on the nonlinear plant: plant.model = 'nonlinear'")
    steps = spec.reference.schedule()
    if len(steps) != 1 or steps[0][0] != 0.0:
        raise RequirementError("tune runs a constant reference: reference.x (a step at t = 0 from initial.x)")
    free = []
    c = spec.controller.model_dump()
    for name, path, lo, hi in free_paths(spec):
        current = c
        for key in path:
            current = current[key] if isinstance(current, dict) else None
        if isinstance(current, int) and not isinstance(current, bool):  # an integer key: whole numbers
            if lo != round(lo) or hi != round(hi):
                raise RequirementError(f"tune.bounds.{name}: controller.{name} is an integer: give whole-number bounds")
            free.append(Free(name, path, lo, hi, False, True))
            continue
        log = (lo > 0 and hi > 0) or (lo < 0 and hi < 0)
        free.append(Free(name, path, lo, hi, log))
    nominal = spec.plant.params()
    z0 = spec.initial.z0()
    reference = float(steps[0][1])
    req = spec.requirements
    for name in ("settling_time", "rise_time", "overshoot", "steady_state_error"):
        r = getattr(req, name)
        if r is None:
            continue
        step = reference - z0[2] if r.signal == "x" else -z0[0]
        if step == 0.0 and name != "steady_state_error":
            where = "reference.x different from initial.x" if r.signal == "x" else "a nonzero initial.theta"
            raise RequirementError(f"requirements.{name} on {r.signal} measures a step: it needs {where}")
    scenario_data = {k: v for k, v in data.items() if k not in ("tune", "requirements")}
    plants, first = _sample(nominal, req.robust)
    return Problem(spec, scenario_data, tuple(free), plants, nominal, z0, reference, first)


def parse(data: dict, name: str = "tune") -> tuple[TuneSpec, dict]:
    """The validated tune spec of ``data`` (the parsed TOML), and the data with its name filled in.

    Parameters
    ----------
    data : dict
        The parsed TOML.
    name : str
        The name if ``data`` has none.

    Returns
    -------
    tuple of (TuneSpec, dict)
    """
    if isinstance(data, dict) and "name" not in data:
        data = {"name": name, **data}
    return validate(TuneSpec, data, top="the tune file"), data
