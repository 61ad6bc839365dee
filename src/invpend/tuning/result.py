"""A finished tuning: the chosen design, each requirement's verdict, and what ``invpend tune``
writes of it (``tuned.toml``, ``summary.json``, the text summary).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np

from ..models import linear as lm
from . import linear
from .evaluate import verdicts
from .problem import Problem
from .search import Outcome


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """The outcome of :func:`invpend.tuning.tune`.

    Attributes
    ----------
    problem : Problem
        What was tuned.
    outcome : Outcome
        The search's result: the chosen point, its verdict, the history.
    seed : int
        The search's seed.
    scenario : invpend.app.scenarios.Scenario
        The tuned scenario (spec, design record, loop): what ``tuned.toml`` runs.
    responses : invpend.sim.batch.BatchResult
        The tuned loop on every plant sample (row 0 the nominal), on the scenario's output grid.
    """

    problem: Problem
    outcome: Outcome
    seed: int
    scenario: object
    responses: object

    @property
    def met(self) -> bool:
        """Whether the tuned design meets every requirement."""
        return self.outcome.feasible

    @property
    def tuned(self) -> dict[str, float]:
        """The free entries' tuned values, by name."""
        return self.problem.values(self.outcome.y)

    def verdicts(self) -> list[dict]:
        """Each requirement: its worst-case value, bound, slack (in its unit and relative), met
        (:func:`invpend.tuning.evaluate.verdicts` of the chosen design)."""
        return verdicts(self.problem, self.outcome.evaluation)

    def binding(self) -> list[str]:
        """The requirements not met (or, for a design that meets all, those within 2 % of their bound)."""
        v = self.verdicts()
        if not self.met:
            return [d["requirement"] for d in v if not d["met"]]
        return [d["requirement"] for d in v if d["relative_slack"] < 0.02]

    def summary(self) -> dict:
        """``summary.json``'s content (strict-JSON ready with :func:`invpend.writers.outputs.dumps`)."""
        p, o = self.problem, self.outcome
        e = o.evaluation
        t = p.spec.tune
        rb = p.requirements.robust
        poles = self.scenario_poles()
        return {
            "name": p.spec.name,
            "description": p.spec.description,
            "controller": p.spec.controller.type,
            "met": self.met,
            "binding": self.binding(),
            "requirements": self.verdicts(),
            "tuned": self.tuned,
            "start": p.values(p.start()) if p.start() is not None else None,  # values, not search coordinates
            "objective": {"name": t.objective, "value": float(e.objective[0]),
                          "effort_u2_integral": float(e.values["effort"][0])},
            "plants": {"samples": int(p.plants.shape[0]), "first_run": int(p.first_plants), "spread": dict(rb.spread),
                       "seed": rb.seed, "quantile": rb.quantile, "corners": rb.corners,
                       "completed_share": float(e.completed[0])},
            "closed_loop_poles": [[float(z.real), float(z.imag)] for z in np.sort_complex(poles)],
            "search": {"optimiser": "scipy.optimize.differential_evolution (vectorized, deferred updating, best1bin)",
                       "seed": self.seed, "budget": t.budget, "evaluations": o.evaluations,
                       "simulations": o.simulations, "wall_time_s": o.seconds, "message": o.message,
                       "free": [{"name": f.name, "low": f.low, "high": f.high, "scale": "log" if f.log else "linear"}
                                for f in p.free]},
            "convergence": o.history,
        }  # fmt: skip

    def scenario_poles(self) -> np.ndarray:
        """The tuned loop's closed-loop poles on the nominal plant's linear model [1/s] (those the motion shows;
        a linear MPC's unconstrained law in z, as the equivalent s-plane poles ln(z) / Ts)."""
        lin = lm.matrices(self.problem.nominal, input=self.problem.input, motor=self.problem.motor)
        Ts = self.problem.sample_time
        Aol, Bol, K = linear.loops([self.scenario.loop.controller], np.asarray(lin.A), np.asarray(lin.B), Ts)
        w, seen = linear.poles(Aol, Bol, K, Ts)
        return w[0][seen[0]]

    def text(self) -> str:
        """The readable summary ``invpend tune`` prints."""
        p, o = self.problem, self.outcome
        s = p.spec
        lines = [f"== tune {s.name} ({s.controller.type}) =="]
        if self.met:
            lines.append("met every requirement" + (f"; closest to its bound: {', '.join(self.binding())}"
                                                    if self.binding() else ""))  # fmt: skip
        else:
            lines.append(f"NOT MET: the closest design found misses {', '.join(self.binding())}")
        lines.append(f"  {'requirement':<26} {'bound':>14} {'worst case':>12} {'slack':>12}  over")
        for d in self.verdicts():
            name = d["requirement"] + (f" ({d['signal']})" if d["signal"] else "")
            bound = f"{d['kind']} {d['bound']:.4g} {d['unit']}"
            mark = "ok" if d["met"] else "MISSED"
            worst = "not settled" if "note" in d else _num(d["worst_case"])
            lines.append(f"  {name:<26} {bound:>14} {worst:>12} {_num(d['slack'], '+.3g'):>12}  "
                         f"{mark}, {d['over']}")  # fmt: skip
        lines.append("tuned: " + ", ".join(f"{k} = {v:g}" for k, v in self.tuned.items()))
        e = o.evaluation
        effort = f"{_num(float(e.values['effort'][0]))} N^2 s"
        if s.tune.objective == "effort":
            lines.append(f"objective: effort (integral of u^2) {effort}")
        elif s.tune.objective == "margin":
            lines.append(f"objective: the smallest relative slack, maximised: {_num(-float(e.objective[0]), '+.3g')}"
                         f" (effort {effort})")  # fmt: skip
        else:
            lines.append(f"objective: {s.tune.objective} {_num(float(e.objective[0]))} (effort {effort})")
        lines.append(f"search: {o.evaluations} candidates evaluated ({o.simulations} nonlinear runs) on "
                     f"{p.plants.shape[0]} plants in {o.seconds:.1f} s, seed {self.seed}; "
                     f"the optimiser: {o.message}")  # fmt: skip
        return "\n".join(lines)

    def tuned_toml(self) -> str:
        """``tuned.toml``: the scenario part of the tune file with the tuned values (runnable by
        ``invpend simulate``), the same bytes for the same file and seed."""
        p = self.problem
        verdict = "meets every requirement" if self.met else "the closest design; misses " + ", ".join(self.binding())
        head = [f"# tuned by invpend tune from {p.spec.name!r} (seed {self.seed}): {verdict}",
                "# " + ", ".join(f"{k} = {v:g}" for k, v in self.tuned.items())]  # fmt: skip
        return "\n".join(head) + "\n" + toml_text(p.scenario_data(self.outcome.y))


def _num(v, fmt: str = ".4g") -> str:
    return f"{v:{fmt}}" if math.isfinite(v) else ("inf" if v > 0 else ("-inf" if v < 0 else "nan"))


# ---- TOML out ----------------------------------------------------------------------

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(e)}" for k, e in v.items()) + " }"
    raise TypeError(f"no TOML for {v!r}")


def _array_of_tables(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(e, dict) for e in v)


def toml_text(data: dict) -> str:
    """A scenario's data as TOML: top-level keys, then a ``[table]`` per table (tables inside it
    inline), then ``[[array]]`` tables.

    Parameters
    ----------
    data : dict
        Parsed-TOML-like data (str keys; numbers, strings, booleans, lists, dicts).

    Returns
    -------
    str
        The text; :func:`tomllib.loads` gives ``data`` back.
    """
    lines = [f"{_key(k)} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict) and not _array_of_tables(v)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{_key(k)}]"] + [f"{_key(kk)} = {_value(vv)}" for kk, vv in v.items()]
    for k, v in data.items():
        if _array_of_tables(v):
            for item in v:
                lines += ["", f"[[{_key(k)}]]"] + [f"{_key(kk)} = {_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"
