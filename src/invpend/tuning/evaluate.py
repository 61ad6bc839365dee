"""Judging candidate designs against the requirements: the linear ones first (they prune), then
the nonlinear runs of every surviving candidate on every plant sample, as batches.

A population of P candidates and S plant samples is P x S runs of the batch engine
(:func:`invpend.sim.batch.simulate_many`), cut into chunks of whole candidates; the chunks run
here or on a Dask client (:func:`_run_chunk` and :func:`_catch_chunk` are what a worker runs), and
each run's numbers are the same wherever it ran.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InvpendError
from ..models import linear as linear_models
from ..params import Motor
from ..sim import batch
from . import linear, sampled
from .measures import measures
from .problem import Problem, require_local

#: the search's output grid: at least SEARCH_OUTPUTS samples a run, SEARCH_DT [s] apart or closer
#: (never finer than the scenario's own); the finalists are checked on the scenario's grid
SEARCH_OUTPUTS, SEARCH_DT = 301, 0.02
#: runs per chunk (a little more than the engine's two blocks of threads)
CHUNK_RUNS = 2048
#: one requirement's violation counts at most this (a run that stopped is violation CAP)
CAP = 10.0
#: bisection steps of the largest caught angle: in the search (above the required angle, up to
#: CATCH_SPAN times it: a lower bound, enough to rank designs), and for the report (up to the limit)
CATCH_STEPS = (6, 14)
CATCH_SPAN = 1.5


@dataclasses.dataclass(frozen=True)
class Requirement:
    """One bound of the sheet.

    Parameters
    ----------
    key : str
        ``settling_time``, ``max_abs.theta``, ``phase_margin_deg``, ...
    bound : float
        The bound, in the measure's unit.
    at_least : bool
        The value must be >= the bound (margins, damping, catch); else <=.
    linear : bool
        Checked on the nominal linear model (else on the nonlinear runs of every plant sample).
    unit : str
        The measure's unit.
    """

    key: str
    bound: float
    at_least: bool
    linear: bool
    unit: str

    def slack(self, value) -> np.ndarray:
        """Relative slack (value - bound) / bound for a lower bound, (bound - value) / bound for an upper.

        Parameters
        ----------
        value : array_like
            Values of the measure, in its unit.

        Returns
        -------
        ndarray
            The slacks (>= 0: met).
        """
        v = np.asarray(value, dtype=float)
        with np.errstate(invalid="ignore"):
            return (v - self.bound) / self.bound if self.at_least else (self.bound - v) / self.bound


UNITS = {"settling_time": "s", "rise_time": "s", "overshoot": "%", "max_abs.theta": "rad", "max_abs.x": "m",
         "max_abs.u": "N", "gain_margin_db": "dB", "phase_margin_deg": "deg", "delay_margin": "s", "damping": "-",
         "catch": "rad"}  # fmt: skip


def requirements(req) -> list[Requirement]:
    """The bounds of a ``[requirements]`` table, time-domain first.

    Parameters
    ----------
    req : invpend.specs.tune_spec.Requirements
        The table.

    Returns
    -------
    list of Requirement
    """
    out = []
    for name in req.names():
        v = getattr(req, name)
        if name == "max_abs":
            for sig, b in v.bounds().items():
                out.append(Requirement(f"max_abs.{sig}", b, False, False, UNITS[f"max_abs.{sig}"]))
        elif name in ("settling_time", "rise_time", "overshoot", "steady_state_error"):
            unit = UNITS.get(name, "m" if v.signal == "x" else "rad")
            out.append(Requirement(name, v.max, False, False, unit))
        elif name == "catch":
            out.append(Requirement(name, v, True, False, "rad"))
        else:
            out.append(Requirement(name, v, True, True, UNITS[name]))
    return out


@dataclasses.dataclass(frozen=True)
class Runs:
    """How each nonlinear run is made (what a chunk needs besides its controllers and plants).

    Parameters
    ----------
    duration : float
        Simulated time [s].
    n_out : int
        Output samples of each run.
    u_max : float
        Saturation, in the input's unit ([N], or [V] for the voltage input).
    theta_limit : float
        The run stops beyond this angle [rad].
    x_limit : float
        The run stops beyond this cart position [m].
    input : str
        The plant's input.
    motor : Motor or None
        The voltage input's motor.
    rtol, atol : float
        Integration tolerances.
    reference : float
        The constant cart reference [m].
    z0 : ndarray (4,)
        The scenario's initial state [rad, rad/s, m, m/s].
    names : tuple of str
        The time-domain requirements measured on the scenario's runs.
    req : invpend.specs.tune_spec.Requirements
        Their signals.
    sample_time : float or None
        A sampled controller's Ts [s] (the linear MPC: its runs go through the Python sampled
        loop, :mod:`invpend.tuning.sampled`); None for the batch engine.
    cache : dict
        The sampled runs already made (the finalists' check on the search's own grid repeats them).
    """

    duration: float
    n_out: int
    u_max: float
    theta_limit: float
    x_limit: float
    input: str
    motor: Motor | None
    rtol: float
    atol: float
    reference: float
    z0: np.ndarray
    names: tuple
    req: object
    sample_time: float | None = None
    cache: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def simulate(self, ctrls, plants, z0, n_out=None):
        """The runs of ``ctrls``, each on every plant row.

        Parameters
        ----------
        ctrls : list of Controller
            Continuous controllers, one number of states.
        plants : ndarray (S, 7)
            Plant rows [M, m, b, l, I, g, c] (SI units).
        z0 : array_like
            Initial states [rad, rad/s, m, m/s]: (4,) for all, or one row per run.
        n_out : int, optional
            Output samples (default ``self.n_out``).

        Returns
        -------
        invpend.sim.batch.BatchResult
            Runs ordered controller by controller, plants inside.
        """
        if self.sample_time is not None:
            return sampled.simulate(self, ctrls, plants, z0, n_out or self.n_out)
        S = plants.shape[0]
        return batch.simulate_many(
            [c for c in ctrls for _ in range(S)],
            z0,
            params=np.tile(plants, (len(ctrls), 1)),
            duration=self.duration,
            n_out=n_out or self.n_out,
            u_max=self.u_max,
            reference=self.reference,
            theta_limit=self.theta_limit,
            x_limit=self.x_limit,
            input=self.input,
            rtol=self.rtol,
            atol=self.atol,
            motor=self.motor,
        )


def _run_chunk(runs: Runs, ctrls: list, plants: np.ndarray, n_out: int | None = None) -> dict:
    """The measures of ``ctrls`` on every plant row, each (len(ctrls), S); what a worker runs."""
    res = runs.simulate(ctrls, plants, runs.z0, n_out)
    m = measures(res, list(runs.names), runs.z0, runs.reference, runs.req)
    return {k: v.reshape(len(ctrls), plants.shape[0]) for k, v in m.items()}


def _catch_chunk(runs: Runs, ctrls: list, plants: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Whether each (controller, plant) catches from rest at its angle (len(ctrls), S) [rad]."""
    z0 = np.zeros((angles.size, 4))
    z0[:, 0] = angles.reshape(-1)
    res = runs.simulate(ctrls, plants, z0, 11)
    return res.caught().reshape(angles.shape)


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """The verdicts on P candidates.

    Attributes
    ----------
    values : dict of str to ndarray (P,)
        Each requirement's worst-case value over the plants (NaN: not computed, the candidate
        pruned); ``effort`` [N^2 s] likewise.
    slack : dict of str to ndarray (P,)
        Relative slacks (>= 0: met).
    feasible, simulated, stable : ndarray of bool (P,)
    completed : ndarray (P,)
        The share of plant runs that completed (no fall, no track exit).
    violation, objective, score : ndarray (P,)
        Summed relative violation (capped per requirement), the objective, and what the search
        minimises: arctan(objective) / pi - 1/2 in (-1, 0) if feasible, the violation (> 0) if not.
    """

    values: dict
    slack: dict
    feasible: np.ndarray
    simulated: np.ndarray
    stable: np.ndarray
    completed: np.ndarray
    violation: np.ndarray
    objective: np.ndarray
    score: np.ndarray


def _worst(v: np.ndarray, q: float, at_least: bool) -> np.ndarray:
    """Per row, the value the share ``q`` of the plants meets (q = 1: the worst of all)."""
    k = max(0, math.ceil(q * v.shape[1]) - 1)
    return -np.sort(-v, axis=1)[:, k] if at_least else np.sort(v, axis=1)[:, k]


class Evaluator:
    """Evaluates populations of search points (counting candidates and runs).

    Parameters
    ----------
    problem : Problem
        The tune problem.
    client : distributed.Client, optional
        Run the chunks there.
    """

    def __init__(self, problem: Problem, client=None):
        s = problem.spec
        self.problem, self.client = problem, client
        self.reqs = requirements(s.requirements)
        names = [n for n in s.requirements.names() if n not in ("catch",) and n not in _LINEAR_NAMES]
        T = s.simulation.duration
        self.fine_n_out = int(round(T / s.simulation.output_dt) + 1)
        # the search's output grid (SEARCH_OUTPUTS, SEARCH_DT), never finer than the scenario's own; a
        # sampled controller's runs pay per sub-step, not per output: they search on the scenario's own
        n_out = int(min(self.fine_n_out, max(SEARCH_OUTPUTS, round(T / SEARCH_DT) + 1)))
        if problem.sample_time is not None:
            n_out = self.fine_n_out
            if client is not None:
                require_local(problem)
        self.runs = Runs(T, n_out, s.u_max(), s.theta_limit(), s.x_limit(), s.plant.input, problem.motor,
                         s.simulation.rtol, s.simulation.atol, problem.reference, problem.z0, tuple(names),
                         s.requirements, problem.sample_time)  # fmt: skip
        lin = linear_models.matrices(problem.nominal, input=s.plant.input, motor=problem.motor)
        self.A, self.B = np.asarray(lin.A), np.asarray(lin.B)
        self.evaluations = 0
        self.stable = 0  # designs whose nominal linear closed loop is stable (the others are never run)
        self.simulations = 0

    # ---- designs and the linear checks ----

    def _controllers(self, Y) -> list:
        """The controller of each search point (None where its design fails)."""
        out = []
        for y in Y:
            try:
                out.append(self.problem.design(y)[1])
            except InvpendError:
                out.append(None)
        return out

    def _linear_values(self, ctrls) -> dict:
        """Closed-loop stability and the linear requirements' values of each controller (NaN: none)."""
        P = len(ctrls)
        out = {"stable": np.zeros(P, dtype=bool), "poles": [None] * P, "rate": np.full(P, np.inf)}
        lin = [r.key for r in self.reqs if r.linear]
        for k in lin:
            out[k] = np.full(P, np.nan)
        for nc in sorted({c.n_states for c in ctrls if c is not None}):
            idx = [i for i, c in enumerate(ctrls) if c is not None and c.n_states == nc]
            Ts = self.problem.sample_time
            Aol, Bol, K = linear.loops([ctrls[i] for i in idx], self.A, self.B, Ts)
            p, seen = linear.poles(Aol, Bol, K, Ts)
            rate = np.where(seen, p.real, -np.inf).max(axis=1)
            stable = rate < 0
            out["rate"][idx] = rate
            for j, i in enumerate(idx):
                out["poles"][i] = p[j][seen[j]]
            out["stable"][idx] = stable
            self.stable += int(stable.sum())
            if "damping" in lin:
                out["damping"][idx] = linear.damping(p, seen)
            if {"gain_margin_db", "phase_margin_deg", "delay_margin"} & set(lin) and stable.any():
                s = np.flatnonzero(stable)
                m = linear.margins(Aol[s], Bol[s], K[s], Ts)
                for k in ("gain_margin_db", "phase_margin_deg", "delay_margin"):
                    if k in lin:
                        out[k][np.asarray(idx)[s]] = m[k]
        return out

    # ---- the nonlinear runs ----

    def _map(self, fn, ctrls, plants, sliced=(), extra=()):
        """fn(runs, ctrls[a:b], plants, *(x[a:b] for x in sliced), *extra) over chunks of whole
        candidates, here or on the client, in order."""
        per = max(1, CHUNK_RUNS // plants.shape[0])
        parts = [(a, min(a + per, len(ctrls))) for a in range(0, len(ctrls), per)]
        self.simulations += len(ctrls) * plants.shape[0]
        calls = [(self.runs, ctrls[a:b], plants, *(x[a:b] for x in sliced), *extra) for a, b in parts]
        if self.client is None:
            return [fn(*c) for c in calls]
        return self.client.gather([self.client.submit(fn, *c, pure=False) for c in calls])

    def _largest_caught(self, ctrls, plants, final: bool) -> np.ndarray:
        """The largest initial angle each controller catches from rest on each plant (P, S) [rad], by
        bisection from the required angle (a caught set [0, theta_max) in theta0, as lqr-saturated)."""
        need = self.problem.requirements.catch
        top = min(self.runs.theta_limit, math.pi / 2) * (1.0 - 1e-3)
        top = top if final else min(top, CATCH_SPAN * need)
        steps = CATCH_STEPS[1 if final else 0]
        shape = (len(ctrls), plants.shape[0])
        first = np.concatenate(self._map(_catch_chunk, ctrls, plants, (np.full(shape, need),)))
        lo, hi = np.where(first, need, 0.0), np.where(first, top, need)
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            ok = np.concatenate(self._map(_catch_chunk, ctrls, plants, (mid,)))
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        return lo

    def _per_plant(self, ctrls, plants, final: bool) -> dict:
        """Each time-domain measure of each controller on each plant row, (P, S), and ``completed``."""
        parts = self._map(_run_chunk, ctrls, plants, extra=(self.fine_n_out if final else None,))
        m = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        if self.problem.requirements.catch is not None:
            m["catch"] = self._largest_caught(ctrls, plants, final)
        return m

    def _aggregate(self, m: dict) -> dict:
        """Per controller: each requirement's value the quantile of the plants meets, effort, completed share."""
        q = self.problem.requirements.robust.quantile
        out = {r.key: _worst(m[r.key], q, r.at_least) for r in self.reqs if r.key in m}
        out["effort"] = _worst(m["effort"], q, False)
        out["completed"] = m["completed"].mean(axis=1)
        return out

    def _passes(self, agg: dict) -> np.ndarray:
        ok = agg["completed"] == 1.0
        for r in self.reqs:
            if r.key in agg:
                ok &= r.slack(agg[r.key]) >= 0
        return ok

    def _time_domain(self, ctrls, final: bool) -> dict:
        """Aggregated time-domain values of ``ctrls`` (one number of controller states).

        In the search, with the quantile 1, the first plants (the nominal and the box's corners, where
        a worst case usually is) are run first: a candidate that fails there fails on all of them
        and is not run on the rest (its values are those of the plants it ran on).  A sampled
        controller's runs (the MPC's, a QP a sample) go one plant at a time, each candidate stopping at
        its first failure."""
        plants = self.problem.plants
        S, r = plants.shape[0], self.problem.requirements.robust
        if final or r.quantile < 1.0:
            stages = [S]
        elif self.problem.sample_time is not None:
            stages = list(range(1, S + 1))
        else:
            stages = sorted({min(S, self.problem.first_plants), S})
        m = self._per_plant(ctrls, plants[: stages[0]], final)
        agg = self._aggregate(m)
        go = np.arange(len(ctrls))
        for lo, hi in zip(stages[:-1], stages[1:]):
            keep = self._passes({k: v[go] for k, v in agg.items()})
            go = go[keep]
            if not go.size:
                break
            rest = self._per_plant([ctrls[i] for i in go], plants[lo:hi], final)
            m = {k: np.concatenate([m[k][keep], rest[k]], axis=1) for k in rest}
            both = self._aggregate(m)
            for k in agg:
                agg[k][go] = both[k]
        return agg

    # ---- the verdicts ----

    def __call__(self, Y, *, final: bool = False) -> Evaluation:
        """Evaluate the search points ``Y`` (P, d); ``final``: on the scenario's own output grid,
        the largest caught angle to its fine bisection, every plant, nothing pruned by the linear checks."""
        return self.judge(self._controllers(np.atleast_2d(Y)), final=final)

    def judge(self, ctrls: list, *, final: bool = False) -> Evaluation:
        """Evaluate the controllers ``ctrls`` (None: a design that failed), as :meth:`__call__` does
        the search points' (``final``: the tuned design's check, :func:`judge_design`).

        Parameters
        ----------
        ctrls : list of Controller or None
            The designs.
        final : bool
            On the scenario's output grid, every plant, the catch to its fine bisection, nothing pruned.

        Returns
        -------
        Evaluation
        """
        P = len(ctrls)
        self.evaluations += P
        lin = self._linear_values(ctrls)
        values = {r.key: np.full(P, np.nan) for r in self.reqs}
        values["effort"] = np.full(P, np.nan)
        for r in self.reqs:
            if r.linear:
                values[r.key] = lin[r.key]
        designed = np.array([c is not None for c in ctrls])
        lin_ok = designed & lin["stable"]
        for r in self.reqs:
            if r.linear:
                lin_ok &= np.nan_to_num(r.slack(values[r.key]), nan=-1.0) >= 0
        run = (designed & lin["stable"]) if final else lin_ok
        completed = np.zeros(P)
        groups: dict = {}
        for i in np.flatnonzero(run):
            groups.setdefault(ctrls[i].n_states, []).append(i)
        for members in groups.values():
            agg = self._time_domain([ctrls[i] for i in members], final)
            completed[members] = agg.pop("completed")
            for k, v in agg.items():
                values[k][members] = v
        return self._verdicts(values, designed, lin, run, completed)

    def _verdicts(self, values, designed, lin, simulated, completed) -> Evaluation:
        P, stable = designed.size, lin["stable"]
        slack = {r.key: r.slack(values[r.key]) for r in self.reqs}
        viol = np.zeros(P)
        for r in self.reqs:
            s = np.nan_to_num(slack[r.key], nan=0.0, neginf=-CAP)
            viol += np.minimum(CAP, np.maximum(0.0, -s))
        n_time = sum(not r.linear for r in self.reqs)
        viol += np.where(simulated, CAP * (1.0 - completed), CAP * n_time)  # pruned: as if every run stopped
        feasible = simulated & np.all([np.nan_to_num(slack[r.key], nan=-1.0) >= 0 for r in self.reqs], axis=0)
        objective = self._objective(values, slack)
        # feasible: the objective squashed into (-1, 0), below every infeasible score (the violation, > 0)
        score = np.where(feasible, np.arctan(np.nan_to_num(objective, nan=np.inf)) / np.pi - 0.5, viol)
        # unstable about upright: worse than any stable design, less so the nearer to stable
        score = np.where(stable, score, 100 * CAP * (1 + n_time) + np.arctan(np.nan_to_num(lin["rate"])))
        score = np.where(designed, score, 200 * CAP * (1 + n_time))
        return Evaluation(values, slack, feasible, simulated, stable, completed, viol, objective, score)

    def _objective(self, values, slack) -> np.ndarray:
        o = self.problem.spec.tune.objective
        if o == "effort":
            return values["effort"]
        if o == "margin":
            return -np.min([slack[r.key] for r in self.reqs], axis=0)
        return values[o]


_LINEAR_NAMES = ("gain_margin_db", "phase_margin_deg", "delay_margin", "damping")


@dataclasses.dataclass(frozen=True)
class Judgement:
    """A design judged against the sheet: what ``summary.json`` reports of it.

    Attributes
    ----------
    requirements : list of dict
        Each requirement's verdict (:func:`verdicts`), as ``summary.json``'s ``requirements``.
    met : bool
        Every requirement met (every run completed).
    evaluation : Evaluation
        The one design's evaluation (its effort, completed share, objective ...).
    """

    requirements: list
    met: bool
    evaluation: Evaluation


def verdicts(problem: Problem, e: Evaluation, k: int = 0) -> list[dict]:
    """Each requirement of candidate ``k`` of ``e``: its worst-case value, bound, slack (in its unit and
    relative), met, and what it was measured over.

    Parameters
    ----------
    problem : Problem
        The tune problem.
    e : Evaluation
        Its evaluation of some candidates (:meth:`Evaluator.judge` with ``final``).
    k : int
        Which candidate.

    Returns
    -------
    list of dict
        ``requirement``, ``signal``, ``kind``, ``bound``, ``unit``, ``worst_case``, ``slack``,
        ``relative_slack``, ``met``, ``over``; time-domain requirements first.
    """
    r = problem.requirements.robust
    n = problem.plants.shape[0]
    over = f"{n} plant sample{'s' * (n != 1)}" + (f" (quantile {r.quantile:g})" if r.quantile < 1 else "")
    out = []
    for q in requirements(problem.requirements):
        v = float(e.values[q.key][k])
        slack = (v - q.bound) if q.at_least else (q.bound - v)
        out.append({"requirement": q.key, "signal": _signal(problem, q), "kind": ">=" if q.at_least else "<=",
                    "bound": q.bound, "unit": q.unit, "worst_case": v, "slack": slack,
                    "relative_slack": slack / q.bound, "met": bool(slack >= 0 and math.isfinite(v)),
                    "over": "the nominal plant's linear model" if q.linear else over})  # fmt: skip
        T = problem.spec.simulation.duration
        if q.key == "settling_time" and math.isfinite(v) and v > T:  # the search's ranking value, not a time
            out[-1]["note"] = f"not settled within the {T:g} s run (the value ranks how far outside the band it ended)"
    return out


def _signal(p: Problem, q: Requirement) -> str:
    r = getattr(p.requirements, q.key, None)
    return getattr(r, "signal", "") if r is not None and not isinstance(r, float) else ""


def judge_design(problem: Problem, controller) -> Judgement:
    """One design's verdict as the tuner gives its tuned design's: every plant sample, the scenario's
    output grid, the catch to its fine bisection, the linear requirements on the nominal plant.

    Parameters
    ----------
    problem : Problem
        The tune problem (its sheet, plants and scenario).
    controller : Controller
        The design to judge (continuous, or the linear MPC of a sampled problem).

    Returns
    -------
    Judgement
    """
    e = Evaluator(problem).judge([controller], final=True)
    return Judgement(verdicts(problem, e), bool(e.feasible[0]), e)
