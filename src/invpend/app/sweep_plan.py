"""A sweep's plan: the spec file read and validated, and its runs laid out lazily (:class:`Job`),
in blocks of one controller shape and input limit, cut into chunks (:func:`chunks`)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..design import controllers
from ..design.build import build
from ..design.lqr import lqr
from ..design.pid import PID
from ..models import linear
from ..params import PARAMETER_NAMES, Motor
from ..sim.settings import STATES
from ..specs.base import validate
from ..specs.files import package_files, read_toml
from ..specs.scenario_spec import ModelSpec, ScenarioSpec
from ..specs.sweep_spec import SweepSpec
from . import scenarios


@dataclasses.dataclass(frozen=True)
class Rows:
    """Runs ``a:b`` of a sweep, laid out for the batch engine: one controller shape and force limit."""

    ctrls: list
    z0: np.ndarray  # (n, 4)
    pars: np.ndarray  # (n, 7) parameter rows [M, m, b, l, I, g, c]
    u_max: float
    labels: dict  # column -> array (n,)


@dataclasses.dataclass(frozen=True)
class Job:
    """All the runs of a sweep, laid out lazily: ``rows(a, b)`` makes runs a..b-1 from the plan
    alone (the robustness samples from the seed and their block number), so no list of all runs
    is ever held and a chunk can be made anywhere (a Dask worker, a resumed run).

    Parameters
    ----------
    spec_name : str
        The sweep's name.
    kind : {"roa", "robustness", "gains"}
        What it sweeps.
    runs : int
        Number of runs.
    blocks : tuple
        ``(start, stop, controller, u_max, labels)`` per block of runs with one controller shape
        and force limit u_max [N].
    duration : float
        Simulated time of each run [s].
    theta_limit : float
        A run stops ("fell") beyond this angle [rad].
    x_limit : float
        A run stops ("left the track") beyond this cart position [m].
    extra : dict
        What :meth:`rows` needs of the plan (grids of initial angles [rad], rates [rad/s], seeds).
    input : {"force", "acceleration", "voltage"}
        The base scenario's input; forces, limits and peaks are in its unit ([N], [m/s^2], [V]).
    motor : Motor, optional
        The motor of the voltage input.
    """

    spec_name: str
    kind: str
    runs: int
    blocks: tuple  # (start, stop, controller or None (one per run), u_max, labels): one shape and force
    duration: float
    theta_limit: float
    x_limit: float
    extra: dict
    #: the base scenario's input ("force", "acceleration" or "voltage") and, for the voltage, its motor:
    #: forces, limits and peak values are then volts, the sampled b the mechanical friction
    input: str = "force"
    motor: Motor | None = None

    @property
    def input_unit(self) -> str:
        """The unit of the controller output, the limits and the peak values: N, m/s^2 or V."""
        return {"force": "N", "acceleration": "m/s^2", "voltage": "V"}[self.input]

    def rows(self, a: int, b: int) -> Rows:
        """Runs ``a`` to ``b - 1``, made from the plan alone (within one block).

        Parameters
        ----------
        a, b : int
            The first run and one past the last.

        Returns
        -------
        Rows
            Controllers, initial states [rad, rad/s, m, m/s], parameter rows and labels.
        """
        start, stop, ctrl, u_max, fixed = next(blk for blk in self.blocks if blk[0] <= a < blk[1])
        if b > stop:
            raise ValueError("a chunk must not cross a block")
        n = b - a
        if self.kind == "roa":
            th, thd = self.extra["theta"], self.extra["theta_dot"]
            k = np.arange(a - start, b - start)
            i, j = k // thd.size, k % thd.size
            z0 = np.column_stack([th[i], thd[j], np.full(n, self.extra["x"]), np.zeros(n)])
            labels = {"controller": np.full(n, fixed["controller"], dtype=object), "max_force": np.full(n, u_max),
                      "theta0": th[i], "theta_dot0": thd[j]}  # fmt: skip
            return Rows([ctrl] * n, z0, np.tile(_row(self.extra["params"]), (n, 1)), u_max, labels)
        if self.kind == "robustness":
            return self._samples(a, b)
        return self._gains(a, b)

    def _samples(self, a: int, b: int) -> Rows:
        x = self.extra
        nominal, spread, n = x["nominal"], x["spread"], b - a
        th0 = np.empty(n)
        draws = {k: np.empty(n) for k in spread}
        for blk in range(a // SAMPLE_BLOCK, (b - 1) // SAMPLE_BLOCK + 1):
            lo, hi = blk * SAMPLE_BLOCK, min((blk + 1) * SAMPLE_BLOCK, self.runs)
            rng = np.random.default_rng([x["seed"], blk])  # block blk's samples: from the seed and blk only
            m = hi - lo
            t = rng.uniform(*x["theta0"], m) if isinstance(x["theta0"], list) else np.full(m, x["theta0"])
            d = {}
            for k, sd in spread.items():
                e = rng.uniform(-sd, sd, m) if x["distribution"] == "uniform" else rng.normal(0.0, sd, m)
                d[k] = np.maximum(getattr(nominal, k) * (1.0 + e), 1e-9 if k in ("M", "m", "l") else 0.0)
            s0, s1 = max(lo, a), min(hi, b)
            th0[s0 - a : s1 - a] = t[s0 - lo : s1 - lo]
            for k in spread:
                draws[k][s0 - a : s1 - a] = d[k][s0 - lo : s1 - lo]
        pars = np.tile(_row(nominal), (n, 1))
        for k, v in draws.items():
            pars[:, PARAMETER_NAMES.index(k)] = v
        z0 = np.column_stack([th0, np.zeros((n, 3))])
        return Rows([self.blocks[0][2]] * n, z0, pars, self.blocks[0][3], {"theta0": th0} | draws)

    def _gains(self, a: int, b: int) -> Rows:
        x = self.extra
        (n0, v0), (n1, v1) = x["axes"].items()
        k = np.arange(a, b)
        g0, g1 = v0[k // v1.size], v1[k % v1.size]
        C = []
        if x["design"] == "lqr":
            for q, r in zip(g0, g1):
                K = lqr(x["plant"], Q=np.diag([q, 1.0, 1.0, 1.0]), R=[[r]]).K
                C.append(controllers.state_feedback(K, STATES))
            labels = {n0: g0, n1: g1}
        else:
            for kp, kd in zip(g0, g1):
                C.append(controllers.angle_pid(PID(float(kp), x["ki"], float(kd)), STATES))
            labels = {n0: g0, n1: g1, "ki": np.full(b - a, x["ki"])}
        z0 = np.tile([x["theta0"], 0.0, 0.0, 0.0], (b - a, 1))
        return Rows(C, z0, np.tile(_row(x["params"]), (b - a, 1)), self.blocks[0][3], labels)


#: robustness samples are drawn in blocks of this many, block k from the generator seeded [seed, k]
SAMPLE_BLOCK = 4096


def _row(p) -> np.ndarray:
    return np.array([getattr(p, k) for k in PARAMETER_NAMES], dtype=float)


def _named_controllers(names, base) -> dict:
    """The controllers to compare: 'scenario' (the spec's own), and 'lqr', 'pid', 'double-pid' with
    their spec defaults, designed on the scenario's design model."""
    out = {}
    for name in names:
        if name == "scenario":
            out[name] = base.loop.controller
            continue
        design = base.spec.design_model().model_dump(include=set(ModelSpec.model_fields))
        controller = {"type": name, "design": design}
        out[name] = build(
            ScenarioSpec.model_validate({"plant": base.spec.plant.model_dump(), "controller": controller})
        )[0]
    return out


def load_spec(path_or_name) -> tuple[dict, str]:
    """A sweep spec file, or a shipped one by name, as (data, name).

    Parameters
    ----------
    path_or_name : str or pathlib.Path
        A TOML file or a shipped sweep's name.

    Returns
    -------
    tuple of (dict, str)
        The parsed TOML and the sweep's name.
    """
    data, path = read_toml(path_or_name, shipped(), "sweep spec", "shipped")
    return data, path.stem


def shipped() -> dict[str, Path]:
    """The example sweep specs shipped with invpend, by name."""
    return package_files("sweeps")


def spec(data: dict, name: str = "sweep") -> SweepSpec:
    """The validated sweep spec of ``data`` (the parsed TOML); ``name`` if the file names none.

    Parameters
    ----------
    data : dict
        The parsed TOML.
    name : str
        The name if ``data`` has none.

    Returns
    -------
    SweepSpec
        The validated spec.
    """
    if isinstance(data, dict) and "name" not in data:
        data = {"name": name, **data}
    return validate(SweepSpec, data, top="the sweep")


def _axis(grid) -> np.ndarray:
    lo, hi, n = grid
    return np.linspace(lo, hi, int(n))


def plan(data: dict, name: str = "sweep") -> Job:
    """Validate a sweep spec and lay out its runs.

    Parameters
    ----------
    data : dict
        The parsed TOML.
    name : str
        The name if ``data`` has none.

    Returns
    -------
    Job
        The plan (no run made yet).
    """
    s = spec(data, name)
    name, kind = s.name, s.kind
    base = scenarios.from_spec(s.scenario)
    loop = base.loop
    common = dict(
        duration=base.duration, theta_limit=loop.theta_limit, x_limit=loop.x_limit, input=loop.input, motor=loop.motor
    )
    if kind == "roa":
        t = s.roa
        th, thd, x0 = _axis(t.theta), _axis(t.theta_dot), t.x
        forces = [math.inf]
        if t.max_force is not None:
            forces.append(t.max_force)
        elif math.isfinite(loop.u_max):
            forces = [loop.u_max, math.inf]
        ctrls = _named_controllers(t.controllers, base)
        blocks, per = [], th.size * thd.size
        for cname, ctrl in ctrls.items():
            for fmax in forces:
                blocks.append((len(blocks) * per, (len(blocks) + 1) * per, ctrl, fmax, {"controller": cname}))
        extra = {"theta": th, "theta_dot": thd, "x": x0, "forces": forces, "controllers": list(ctrls),
                 "params": loop.params}  # fmt: skip
        return Job(name, kind, len(blocks) * per, tuple(blocks), extra=extra, **common)
    if kind == "robustness":
        t = s.robustness
        n, seed, dist, spread = int(t.samples), int(t.seed), t.distribution, dict(t.spread)
        theta0 = list(t.theta0) if isinstance(t.theta0, tuple) else t.theta0
        extra = {"spread": spread, "distribution": dist, "nominal": loop.params, "theta0": theta0, "seed": seed}
        return Job(name, kind, n, ((0, n, loop.controller, loop.u_max, {}),), extra=extra, **common)
    # gains: an LQR weight grid or a PID gain grid
    t = s.gains
    extra = {"design": t.design, "theta0": t.theta0, "params": loop.params}
    if t.design == "lqr":
        extra["axes"] = {"q_theta": _axis(t.q_theta), "r": _axis(t.r)}
        extra["plant"] = linear.matrices(base.design_params, input=loop.input, motor=loop.motor)
    else:
        extra["axes"] = {"kp": _axis(t.kp), "kd": _axis(t.kd)}
        extra["ki"] = t.ki
    n = math.prod(v.size for v in extra["axes"].values())
    return Job(name, kind, n, ((0, n, None, loop.u_max, {}),), extra=extra, **common)


#: the most runs one chunk (one task, one Parquet file) holds; BATCH of them go to the engine at a time
CHUNK = 20_000
BATCH = 2_000


def chunks(job: Job, size: int | None = None) -> list[tuple[int, int]]:
    """Row ranges within one block each (one controller shape and force limit: the batch engine's unit).

    ``size`` runs each, by default about 64 chunks for a small sweep (so Dask workers share it)
    and at most ``CHUNK`` runs each."""
    size = size or max(1, min(CHUNK, max(500, -(-job.runs // 64))))
    out = []
    for start, stop, *_ in job.blocks:
        out += [(a, min(a + size, stop)) for a in range(start, stop, size)]
    return out


def limit_label(job: Job, limit: float) -> str:
    """How a block's input limit is named: "max force 10 N" (force input), "input limit 6 V" (others).

    Parameters
    ----------
    job : Job
        The sweep.
    limit : float
        The limit in the input's unit (inf: none).

    Returns
    -------
    str
    """
    value = "none" if math.isinf(limit) else f"{limit:g} {job.input_unit}"
    return f"{'max force' if job.input == 'force' else 'input limit'} {value}"


__all__ = ["Job", "load_spec", "plan", "shipped", "spec"]
