"""Sweeps of many closed-loop runs: region of attraction, robustness, gain grids.

A sweep spec (TOML) names a ``kind`` and a base ``[scenario]`` (any scenario
keys: plant, controller, actuator, limits, simulation), plus the table of its
kind.  Runs go through the batch engine (:mod:`invpend.sim.batch`) in chunks, so a
progress bar can follow them, Ctrl-C keeps what finished, and the chunks can
go to Dask workers (:func:`run` with ``client``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np

from ..design import controllers
from ..design.pid import PID
from ..errors import InvpendError
from ..models import linear
from ..params import PARAMETER_NAMES, Motor, Params
from ..sim import batch
from ..sim.loop import STATES
from ..specs.base import validate
from ..specs.files import package_files, read_toml
from ..specs.scenario_spec import ModelSpec, ScenarioSpec
from ..specs.sweep_spec import KINDS, SweepSpec
from . import scenarios

__all__ = ["KINDS", "Job", "SweepResult", "csv", "load_spec", "plan", "run", "shipped", "spec", "summarize", "table"]
CHUNK = 500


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
            from ..design.lqr import lqr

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
    from ..design.build import build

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
#: a sweep with more runs than this writes Parquet (a CSV of them is held in memory first)
CSV_MAX = 200_000
RESULTS = "results"  # the dataset folder of a Parquet sweep: one file per chunk
COLUMNS = ("caught", "settling_time", "peak_force", "event", "event_time", "steps")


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


def slowest_motion_rate(ctrl, params, *, input: str = "force", motor: Motor | None = None) -> float:
    """The largest real part [1/s] among the modes of the linearised closed loop (about upright, cart at
    rest) that the motion (theta, theta', x') shows.

    The cart position is left out: a loop that does not feed it back may stop the cart anywhere.  The angle-only
    PID's loop has its slowest such mode at -0.00024 1/s (T2's poles): its cart is still accelerating after
    a 10 s run, and passes through rest only by chance.
    """
    plant = linear.matrices(params, input=input, motor=motor)
    A, B = plant.A, plant.B
    nc = ctrl.n_states
    Acl = A + B @ ctrl.Dc.reshape(1, 5)[:, :4]  # u = Dc [z; r] + Cc xc, xc' = Ac xc + Bc [z; r]
    if nc:
        Ac, Bc, Cc = ctrl.Ac.reshape(nc, nc), ctrl.Bc.reshape(nc, 5)[:, :4], ctrl.Cc.reshape(1, nc)
        Acl = np.block([[Acl, B @ Cc], [Bc, Ac]])
    w, V = np.linalg.eig(Acl)
    # a mode is seen in the motion when its eigenvector has a theta, theta' or x' component
    seen = w.real[np.linalg.norm(V[[0, 1, 3]], axis=0) > 1e-8 * np.linalg.norm(V, axis=0)]
    return float(seen.max()) if seen.size else -math.inf


def _plant_matrices(pars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A (n, 4, 4) and B (n, 4, 1) of the force-input plant about upright, one per parameter row
    [M, m, b, l, I, g, c]: the complex-step Jacobian of :func:`accelerations_core` (exact to
    rounding; tests/test_sweep_scale.py compares it with :func:`invpend.models.linear.matrices`)."""
    from ..models.nonlinear import accelerations_core

    n = pars.shape[0]
    A = np.zeros((n, 4, 4))
    B = np.zeros((n, 4, 1))
    A[:, 0, 1] = A[:, 2, 3] = 1.0
    h = 1e-30
    cols = pars.T.astype(complex)
    zero, step = np.zeros(n, dtype=complex), np.full(n, 1j * h)
    # (theta, theta', x', F) perturbed one at a time; the column of A (or B) each gives
    for k, (target, col) in enumerate(((A, 0), (A, 1), (A, 3), (B, 0))):
        th, thd, xd, u = (step if k == j else zero for j in range(4))
        thdd, xdd = accelerations_core(*cols, th, thd, xd, u, True)
        target[:, 1, col] = thdd.imag / h
        target[:, 3, col] = xdd.imag / h
    return A, B


def slowest_motion_rates(ctrls, pars: np.ndarray) -> np.ndarray:
    """:func:`slowest_motion_rate` of many runs of the force-input plant at once, by one stacked
    eigen-decomposition of the distinct (controller, plant) pairs.

    Parameters
    ----------
    ctrls : list of Controller
        One per run, all with the same number of states.
    pars : ndarray (n, 7)
        Parameter rows [M, m, b, l, I, g, c] (SI: [kg], [kg], [N s/m], [m], [kg m^2], [m/s^2], [N m s/rad]).

    Returns
    -------
    ndarray (n,)
        The largest real part [1/s] among the modes the motion shows, per run.
    """
    keys = {}
    idx = np.empty(len(ctrls), dtype=np.int64)
    for i, (c, par) in enumerate(zip(ctrls, pars)):
        idx[i] = keys.setdefault((id(c), par.tobytes()), len(keys))
    first = np.zeros(len(keys), dtype=np.int64)
    first[idx[::-1]] = np.arange(len(ctrls))[::-1]
    cs = [ctrls[i] for i in first]
    A, B = _plant_matrices(np.asarray(pars, dtype=float)[first])
    nc = cs[0].n_states
    Dc = np.stack([c.Dc.reshape(1, 5)[:, :4] for c in cs])
    Acl = A + B @ Dc  # u = Dc [z; r] + Cc xc, xc' = Ac xc + Bc [z; r]
    if nc:
        Ac = np.stack([c.Ac.reshape(nc, nc) for c in cs])
        Bc = np.stack([c.Bc.reshape(nc, 5)[:, :4] for c in cs])
        Cc = np.stack([c.Cc.reshape(1, nc) for c in cs])
        Acl = np.concatenate([np.concatenate([Acl, B @ Cc], axis=2), np.concatenate([Bc, Ac], axis=2)], axis=1)
    w, V = np.linalg.eig(Acl)
    seen = np.linalg.norm(V[:, [0, 1, 3]], axis=1) > 1e-8 * np.linalg.norm(V, axis=1)
    rates = np.where(seen, w.real, -np.inf).max(axis=1)
    return rates[idx]


def _rest_reachable(rows: Rows, job: Job) -> np.ndarray:
    """Per run: the slowest mode the motion shows decays within the run (time constant <= duration).
    The force plant (the usual sweep) in one stacked eigen-decomposition, the other inputs run by run."""
    if job.input == "force" and job.motor is None:
        return slowest_motion_rates(rows.ctrls, rows.pars) < -1.0 / job.duration
    cache: dict = {}
    out = np.zeros(len(rows.ctrls), dtype=bool)
    for i, (c, par) in enumerate(zip(rows.ctrls, rows.pars)):
        key = (id(c), par.tobytes())
        if key not in cache:
            p = Params(**dict(zip(PARAMETER_NAMES, map(float, par))))
            cache[key] = slowest_motion_rate(c, p, input=job.input, motor=job.motor) < -1.0 / job.duration
        out[i] = cache[key]
    return out


def run_chunk(job: Job, a: int, b: int) -> dict:
    """Runs a..b-1 as result columns: their labels, then COLUMNS."""
    parts = []
    for c in range(a, b, BATCH):
        r = job.rows(c, min(c + BATCH, b))
        res = batch.simulate_many(r.ctrls, r.z0, params=r.pars, duration=job.duration, u_max=r.u_max,
                                  theta_limit=job.theta_limit, x_limit=job.x_limit, n_out=201,
                                  input=job.input, motor=job.motor)  # fmt: skip
        # at rest at the end, in a loop whose slowest visible mode has had time to decay: a run that is
        # merely passing through rest (the angle-only PID's cart) is not caught
        caught = res.caught() & _rest_reachable(r, job)
        parts.append(r.labels | {"caught": caught, "settling_time": res.settling_time(),
                                 "peak_force": res.peak_force, "event": res.event.astype(str),
                                 "event_time": res.event_time, "steps": res.steps.astype(np.int64)})  # fmt: skip
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _part(folder: Path, k: int) -> Path:
    return folder / f"part-{k:06d}.parquet"


def write_chunk(job: Job, k: int, a: int, b: int, folder: str) -> int:
    """Run chunk ``k`` and write it as ``part-k.parquet`` (written beside, then renamed: a chunk
    file is complete or absent).  What a Dask worker runs: the rows never travel back."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = run_chunk(job, a, b)
    path = _part(Path(folder), k)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)
    return b - a


@dataclasses.dataclass
class SweepResult:
    """The finished runs of a sweep: chunks in memory, or the chunk files of a Parquet dataset.

    Parameters
    ----------
    job : Job
        The plan.
    finished : int
        Runs finished.
    interrupted : bool
        Whether Ctrl-C stopped it.
    parts : list, optional
        In memory: ``(first run, columns)`` per finished chunk, in order.
    folder : pathlib.Path, optional
        On disk: the Parquet dataset's folder.
    size : int, optional
        The chunk size asked for.
    """

    job: Job
    finished: int
    interrupted: bool
    parts: list | None = None  # in memory: (a, columns) per finished chunk, in order
    folder: Path | None = None  # on disk: the dataset folder
    size: int | None = None  # the chunk size asked for

    def chunks(self, columns=None):
        """(first run, {column: array}) of each finished chunk in run order, one chunk at a time.

        Parameters
        ----------
        columns : iterable of str, optional
            Only these columns (all when None).

        Yields
        ------
        tuple of (int, dict of str to ndarray)
            The chunk's first run and its columns.
        """
        if self.parts is not None:
            for a, cols in self.parts:
                yield a, cols if columns is None else {k: cols[k] for k in columns}
            return
        import pyarrow.parquet as pq

        for k, (a, _) in enumerate(chunks(self.job, self.size)):
            path = _part(self.folder, k)
            if path.exists():
                t = pq.read_table(path, columns=None if columns is None else list(columns))
                yield a, {n: t.column(n).to_numpy(zero_copy_only=False) for n in t.column_names}

    def column(self, name: str, where=None):
        """A factory of one column's finite values chunk by chunk (``where = (columns, pick)`` picks
        rows), for the streaming statistics.

        Parameters
        ----------
        name : str
            The column.
        where : tuple of (list of str, callable), optional
            Columns to read and a function of them returning the rows to keep.

        Returns
        -------
        callable
            ``values()``, a generator of the finite values chunk by chunk.
        """
        need = [name] + ([] if where is None else list(where[0]))

        def values():
            for _, cols in self.chunks(need):
                v = cols[name].astype(float)
                v = v if where is None else v[where[1](cols)]
                yield v[np.isfinite(v)]  # a caught run that never settled has no settling time

        return values


def _manifest(job: Job, spec_data, size) -> dict:
    import hashlib

    digest = hashlib.sha256(json.dumps(spec_data, sort_keys=True, default=str).encode()).hexdigest()
    return {"spec_sha256": digest, "runs": job.runs, "chunks": [list(c) for c in chunks(job, size)]}


def run(
    job: Job, *, progress=None, client=None, folder=None, resume: bool = False, spec_data=None, chunk: int | None = None
) -> SweepResult:
    """Run every chunk (locally, or on a Dask ``client``); Ctrl-C keeps what finished.

    With ``folder`` each chunk is written to ``folder/part-k.parquet`` as it finishes (by the
    worker that ran it, under Dask) and nothing is held in memory; ``resume`` keeps the chunk
    files a killed run of the same spec left there and runs only the missing ones.

    Parameters
    ----------
    job : Job
        The plan.
    progress : tqdm.tqdm, optional
        Advanced by the runs of each finished chunk.
    client : distributed.Client, optional
        A Dask client to run the chunks on.
    folder : str or pathlib.Path, optional
        Write the chunks there as a Parquet dataset (extra ``parquet``).
    resume : bool
        Keep the chunk files a killed run of the same spec left in ``folder``.
    spec_data : dict, optional
        The spec as parsed, to recognise the same spec on resume.
    chunk : int, optional
        Runs per chunk.

    Returns
    -------
    SweepResult
        What finished.
    """
    import signal
    import threading

    todo = todo_all = list(enumerate(chunks(job, chunk)))
    parts: list = []
    if folder is not None:
        folder = Path(folder)
        manifest = _manifest(job, spec_data, chunk)
        mpath = folder / "_sweep.json"
        if resume:
            old = json.loads(mpath.read_text()) if mpath.exists() else None
            if old != manifest:
                raise InvpendError(
                    f"--resume: {str(folder)!r} holds no run of this sweep spec with these chunks (spec, --chunk)"
                )
        else:
            shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True, exist_ok=True)
        mpath.write_text(json.dumps(manifest) + "\n")
        done = [k for k, _ in todo if _part(folder, k).exists()]
        if progress is not None and done:
            progress.update(sum(b - a for k, (a, b) in todo if k in set(done)))
        todo = [(k, c) for k, c in todo if k not in set(done)]
    stop = {"asked": False}
    previous = None
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C while a compiled chunk runs would surface as an error from inside numba:
        # note it instead and stop between chunks, keeping what finished
        def ask_to_stop(signum, frame):
            stop["asked"] = True

        previous = signal.signal(signal.SIGINT, ask_to_stop)
    pending: list = []
    try:
        if client is None:
            for k, (a, b) in todo:
                if stop["asked"]:
                    break
                if folder is None:
                    parts.append((a, run_chunk(job, a, b)))
                else:
                    write_chunk(job, k, a, b, str(folder))
                if progress is not None:
                    progress.update(b - a)
        else:
            parts += _run_dask(job, todo, client, folder, progress, stop, pending)
    except KeyboardInterrupt:
        stop["asked"] = True
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        if pending and stop["asked"]:
            client.cancel(pending)
    if folder is not None:
        finished = sum(b - a for k, (a, b) in todo_all if _part(folder, k).exists())
    else:
        parts.sort(key=lambda p: p[0])
        finished = sum(len(p[1]["caught"]) for p in parts)
        # in memory, only the leading finished chunks count (as before: a prefix of the runs)
        keep, nxt = [], 0
        for a, cols in parts:
            if a != nxt:
                break
            keep.append((a, cols))
            nxt = a + len(cols["caught"])
        parts, finished = keep, nxt
    return SweepResult(job, finished, finished < job.runs, parts if folder is None else None, folder, chunk)


def _run_dask(job, todo, client, folder, progress, stop, pending) -> list:
    """At most a few chunks per worker in flight (the scheduler holds no list of all chunks)."""
    from dask.distributed import as_completed

    remote = client.scatter(job, broadcast=True, hash=False)  # the plan, sent once to every worker
    width = 2 * max(1, len(client.scheduler_info().get("workers", {})) or 1)
    queue, parts = list(todo), []

    def submit(k, a, b):
        if folder is None:
            return client.submit(run_chunk, remote, a, b, pure=False)
        return client.submit(write_chunk, remote, k, a, b, str(folder), pure=False)

    bounds = {}
    for k, (a, b) in queue[:width]:
        f = submit(k, a, b)
        bounds[f.key] = (a, b)
        pending.append(f)
    queue = queue[width:]
    seq = as_completed(pending)
    for f in seq:
        a, b = bounds.pop(f.key)
        out = f.result()
        pending.remove(f)
        if folder is None:
            parts.append((a, out))
        if progress is not None:
            progress.update(b - a)
        if stop["asked"]:
            break
        if queue:
            (k, (a2, b2)), queue = queue[0], queue[1:]
            g = submit(k, a2, b2)
            bounds[g.key] = (a2, b2)
            pending.append(g)
            seq.add(g)
    return parts


CAUGHT_MEANS = (
    "completed with |theta|, |theta'| < 0.01 and the cart stopped (|x'| < 0.05 m/s) at the end, in a loop whose "
    "slowest mode seen in theta, theta', x' (linearised) has a time constant no longer than the run"
)


def _time_constant(rate: float) -> float | None:
    """1/|rate| [s] of a decaying mode; None (not a number) if it does not decay."""
    return -1.0 / rate if rate < 0 else None


def table(result: SweepResult) -> list[dict]:
    """One row per finished run: its labels and results (for small sweeps).

    Parameters
    ----------
    result : SweepResult
        A finished (or interrupted) sweep.

    Returns
    -------
    list of dict
        Column name to value, per run.
    """
    out = []
    for _, cols in result.chunks():
        keys = list(cols)
        for i in range(len(cols["caught"])):
            row = {}
            for k in keys:
                v = cols[k][i]
                if k == "caught":
                    v = bool(v)
                elif k == "steps":
                    v = int(v)
                elif k in ("controller", "event"):
                    v = str(v)
                else:
                    v = _num(v) if k in COLUMNS else float(v)  # a label as it is (max_force = inf)
                row["settling_time" if k == "settling" else k] = v
            out.append(row)
    return out


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def percentiles(values, q) -> list[float] | None:
    """``np.percentile`` (linear) of every value ``values()`` yields, in bounded memory.

    ``values`` is a factory of chunk iterators (the column is read back chunk-wise, never whole):
    each order statistic is bracketed by histogram passes (1024 bins a pass) until its bracket
    holds at most 2^16 values, which are then sorted: the result is exact, as np.percentile's.
    """
    n, lo, hi = 0, math.inf, -math.inf
    for v in values():
        if v.size:
            n, lo, hi = n + v.size, min(lo, float(v.min())), max(hi, float(v.max()))
    if n == 0:
        return None
    out = []
    for p in q:
        h = (n - 1) * p / 100.0
        k = int(math.floor(h))
        a = _kth(values, k, lo, hi)
        b = _kth(values, min(k + 1, n - 1), lo, hi) if h > k else a
        t = h - k
        out.append(float(b - (b - a) * (1 - t) if t >= 0.5 else a + (b - a) * t))  # numpy's _lerp
    return out


#: a bracket with at most this many values is sorted (bounds the memory of percentiles())
EXACT = 1 << 16


def _kth(values, k: int, lo: float, hi: float) -> float:
    """The k-th smallest value (0-based): bracket [lo, hi] (or [lo, hi)) narrowed by histograms."""
    below, closed = 0, True  # values < lo already counted
    while True:

        def inside(v, lo=lo, hi=hi, closed=closed):
            return v[(v >= lo) & ((v < hi) | (closed & (v == hi)))]

        count, vmin, vmax = 0, math.inf, -math.inf
        for v in values():
            w = inside(v)
            if w.size:
                count, vmin, vmax = count + w.size, min(vmin, float(w.min())), max(vmax, float(w.max()))
        if vmin == vmax:
            return vmin
        lo, hi, closed = vmin, vmax, True
        edges = np.linspace(lo, hi, 1025)
        if count <= EXACT or not np.all(np.diff(edges) > 0):
            if count > EXACT:  # a range of a few floats: count the distinct values
                uniq: dict = {}
                for v in values():
                    u, c = np.unique(inside(v), return_counts=True)
                    for x, n in zip(u.tolist(), c.tolist()):
                        uniq[x] = uniq.get(x, 0) + n
                keys = sorted(uniq)
                cum = np.cumsum([uniq[x] for x in keys])
                return float(keys[int(np.searchsorted(cum, k - below, side="right"))])
            got = np.sort(np.concatenate([inside(v) for v in values()]))
            return float(got[k - below])
        counts = np.zeros(1024, dtype=np.int64)
        for v in values():
            counts += np.histogram(inside(v), bins=edges)[0]
        cum = np.cumsum(counts)
        i = int(np.searchsorted(cum, k - below, side="right"))
        below += int(cum[i - 1]) if i else 0
        lo, hi, closed = float(edges[i]), float(edges[i + 1]), i == 1023


def summarize(result: SweepResult) -> dict:
    """The sweep's answers (what the figures show too), read back chunk by chunk.

    Parameters
    ----------
    result : SweepResult
        A finished (or interrupted) sweep.

    Returns
    -------
    dict
        Per kind: caught fractions, largest caught angles [rad], settling-time percentiles [s],
        sensitivities; strict-JSON ready.
    """
    job, n = result.job, result.finished
    out: dict = {"name": job.spec_name, "kind": job.kind, "runs": job.runs, "finished": n,
                 "interrupted": result.interrupted}  # fmt: skip
    if job.input != "force":  # peak_force and the limits are then the input's (volts for the motor)
        out["input_unit"] = job.input_unit
    if job.kind == "roa":
        th, thd = job.extra["theta"], job.extra["theta_dot"]
        j0 = int(np.argmin(np.abs(thd)))  # the theta_dot0 closest to 0
        per = th.size * thd.size
        stats = {}
        for a, cols in result.chunks(("caught", "theta0", "theta_dot0")):
            blk = a // per
            s = stats.setdefault(blk, {"n": 0, "caught": 0, "largest": 0.0, "any": False})
            c = cols["caught"].astype(bool)
            s["n"] += c.size
            s["caught"] += int(c.sum())
            at0 = c & (cols["theta_dot0"] == thd[j0])
            if at0.any():
                s["largest"] = max(s["largest"], float(np.abs(cols["theta0"][at0]).max()))
                s["any"] = True
        best = {}
        for blk, (_, _, _, fmax, fixed) in enumerate(job.blocks):
            s = stats.get(blk)
            if s is None or s["n"] < per:
                continue
            key = f"{fixed['controller']}, {limit_label(job, fmax)}"
            best[key] = {
                "largest_caught_abs_theta0_at_theta_dot_0": s["largest"],
                "theta_dot0_used": float(thd[j0]),
                "at_the_grid_edge": bool(s["any"] and s["largest"] >= float(np.max(np.abs(th))) - 1e-12),
                "caught_fraction_of_grid": s["caught"] / per,
            }
        out["region_of_attraction"] = best
        out["caught_means"] = CAUGHT_MEANS
        out["slowest_motion_mode_time_constant_s"] = {
            fixed["controller"]: _time_constant(
                slowest_motion_rate(ctrl, job.extra["params"], input=job.input, motor=job.motor)
            )
            for _, _, ctrl, _, fixed in job.blocks
        }
    elif job.kind == "robustness":
        caught = sum(int(c["caught"].sum()) for _, c in result.chunks(("caught",)))
        out["stable_fraction"] = caught / n if n else None
        # a caught run can still be outside the settling bands at its end: percentiles over those that settled
        settled = sum(int((c["caught"].astype(bool) & np.isfinite(c["settling_time"].astype(float))).sum())
                      for _, c in result.chunks(("caught", "settling_time")))  # fmt: skip
        out["settled_fraction_of_caught"] = settled / caught if caught else None
        ok = (("caught",), lambda c: c["caught"].astype(bool))
        for key, col in (("settling_time_percentiles", "settling_time"), ("peak_force_percentiles", "peak_force")):
            p = percentiles(result.column(col, ok), [5, 50, 95])
            out[key] = dict(zip(("p5", "p50", "p95"), p)) if p else None
        out["sensitivity"] = _sensitivity(result)
        out["linear_view"] = _linear_view(job, n)
    else:
        axes = job.extra["axes"]
        names = list(axes)
        best, caught = None, 0
        for _, cols in result.chunks():
            ok = cols["caught"].astype(bool)
            caught += int(ok.sum())
            settle = cols["settling_time"].astype(float)
            score = np.where(ok & np.isfinite(settle), settle, np.inf)
            if np.isfinite(score).any():
                i = int(np.argmin(score))
                if best is None or score[i] < best[0]:
                    best = (float(score[i]), {k: float(cols[k][i]) for k in names}, float(cols["peak_force"][i]),
                            {k: float(cols[k][i]) for k in cols if k not in COLUMNS})  # fmt: skip
        if best is not None:
            score, point, force, labels = best
            edge = any(point[k] in (float(v[0]), float(v[-1])) for k, v in axes.items())
            out["best"] = labels | {"settling_time": score, "peak_force": force, "at_the_grid_edge": bool(edge)}
        out["stable_fraction"] = caught / n if n else None
        out["axes"] = {k: v.tolist() for k, v in axes.items()}
        out["grid"] = names
    return out


def format_summary(summary: dict) -> str:
    """The readable summary ``invpend sweep`` prints (``--json`` prints ``summary`` itself)."""

    def num(v, fmt=".3g", unit=""):
        return "-" if v is None else f"{v:{fmt}}{unit}"

    s = summary
    in_unit = s.get("input_unit", "N")
    peak = "peak force" if in_unit == "N" else "peak input"
    lines = [f"== sweep {s['name']} ({s['kind']}) ==", f"runs: {s['finished']} of {s['runs']} finished"]
    if s["interrupted"]:
        lines[-1] += " (interrupted)"
    if s["kind"] == "roa":
        lines.append(f"caught means: {s['caught_means']}")
        for key, v in s["region_of_attraction"].items():
            edge = " (at the grid edge: the region is larger)" if v["at_the_grid_edge"] else ""
            lines.append(
                f"  {key:<30} caught {v['caught_fraction_of_grid']:6.1%} of the grid; largest caught |theta0| "
                f"at theta_dot0 = {v['theta_dot0_used']:g}: {v['largest_caught_abs_theta0_at_theta_dot_0']:.3g} rad"
                + edge
            )
    elif s["kind"] == "robustness":
        lines.append(f"caught (upright, cart stopped): {num(s['stable_fraction'], '.1%')}")
        for key, label, unit in (("settling_time_percentiles", "settling time", " s"),
                                 ("peak_force_percentiles", peak, f" {in_unit}")):  # fmt: skip
            q = s.get(key)
            if q:
                lines.append(
                    f"  {label:<14} p5 {q['p5']:.3g}{unit}, median {q['p50']:.3g}{unit}, p95 {q['p95']:.3g}{unit}"
                )
        sens = s["sensitivity"]
        rho = ", ".join(f"{k} {num(v, '+.2f')}" for k, v in sens["spearman_rho_with_settling_time"].items())
        lines.append(f"  rank correlation with settling time: {rho}; matters most: {sens['matters_most'] or '-'}")
        lv = s["linear_view"]
        if "samples" in lv:
            lines.append(
                f"  linear view ({lv['samples']} samples): stable {num(lv['linearly_stable_fraction'], '.1%')}, "
                f"{_median_gain_margin(lv['gain_margin_median'])}, phase margin median "
                f"{num(lv['phase_margin_deg_median'], '.3g', ' deg')} "
                f"(min {num(lv['phase_margin_deg_min'], '.3g', ' deg')})"
            )
        else:
            lines.append(f"  linear view: {lv['note']}")
    else:
        lines.append(f"grid: {' x '.join(f'{k} ({len(v)})' for k, v in s['axes'].items())}; "
                     f"caught {num(s['stable_fraction'], '.1%')}")  # fmt: skip
        best = s.get("best")
        if best is None:
            lines.append("  best: none (no caught run settled within the bands)")
        else:
            at = ", ".join(f"{k} = {best[k]:g}" for k in s["grid"])
            lines.append(
                f"  best: {at}: settling {best['settling_time']:.3g} s, {peak} {best['peak_force']:.3g} {in_unit}"
                + (" (at the grid edge)" if best["at_the_grid_edge"] else "")
            )
    return "\n".join(lines)


#: the rank correlations of a robustness sweep use its first runs (a bounded sample)
SENSITIVITY_RUNS = 200_000


def _sensitivity(result: SweepResult) -> dict:
    """Spearman rank correlation of each parameter's relative error (and of |theta0| when it varies)
    with the settling time (a failed run counts as the slowest), over the first SENSITIVITY_RUNS
    runs; the one that matters most has the largest |rho|."""
    from scipy.stats import spearmanr

    job = result.job
    nominal = job.extra["nominal"]
    keys = list(job.extra["spread"]) + (["theta0"] if isinstance(job.extra["theta0"], list) else [])
    got: dict = {k: [] for k in [*keys, "caught", "settling_time"]}
    have = 0
    for _, cols in result.chunks(list(got)):
        if have >= SENSITIVITY_RUNS:
            break
        take = min(SENSITIVITY_RUNS - have, len(cols["caught"]))
        for k in got:
            got[k].append(cols[k][:take])
        have += take
    cols = {k: np.concatenate(v) if v else np.zeros(0) for k, v in got.items()}
    n = have
    badness = np.where(cols["caught"].astype(bool), np.nan_to_num(cols["settling_time"].astype(float),
                       nan=job.duration), 2 * job.duration)  # fmt: skip
    out = {}
    for k in keys:
        values = cols[k].astype(float)
        rel = np.abs(values) if k == "theta0" else values / max(getattr(nominal, k), 1e-12) - 1.0
        varies = n > 2 and np.ptp(rel) > 0 and np.ptp(badness) > 0  # else rho is undefined
        rho = spearmanr(rel, badness).statistic if varies else float("nan")
        out[k] = None if not np.isfinite(rho) else float(rho)
    # the parameter that matters most (the initial angle, when it varies, is reported but not ranked)
    ranked = [k for k, v in sorted(out.items(), key=lambda kv: -abs(kv[1] or 0.0)) if v is not None and k != "theta0"]
    return {"spearman_rho_with_settling_time": out, "matters_most": ranked[0] if ranked else None,
            "runs_used": n}  # fmt: skip


def _median_gain_margin(gm) -> str:
    """The median gain margin in words and dB ("lower gain margin median 0.479 (-6.39 dB)"), or "-"."""
    from ..analysis.margins import gain_margin_text

    if gm is None or gm == float("inf"):
        return "gain margin median -" if gm is None else "gain margin median inf (no phase crossover)"
    return gain_margin_text(gm).replace(" margin ", " margin median ", 1)


def _linear_view(job: Job, n: int, limit: int = 300) -> dict:
    """Closed-loop eigenvalues and the margins of the loop broken at the plant input, for the first samples."""
    import control

    ctrl = job.blocks[0][2]
    if ctrl.n_states or ctrl.kind != "state-feedback":
        return {"note": "margins computed for static state feedback only"}
    K = -ctrl.Dc[:4].reshape(1, 4)
    gm, pm, slowest = [], [], []
    rows = job.rows(0, min(n, limit)) if n else None
    for par in [] if rows is None else rows.pars:
        p = job.extra["nominal"].replace(**dict(zip(PARAMETER_NAMES, map(float, par))))
        lin = linear.matrices(p, input=job.input, motor=job.motor)
        A, B = lin.A, lin.B
        slowest.append(float(np.max(np.linalg.eigvals(A - B @ K).real)))
        if slowest[-1] >= 0:
            continue  # margins only mean something for a loop that is stable
        g, ph, _, _ = control.margin(control.ss(A, B, K, 0.0))
        gm.append(float(g))
        pm.append(float(ph))
    gm_a, pm_a = np.array(gm), np.array(pm)
    if not slowest:
        return {"samples": 0}
    return {
        "samples": len(slowest),
        "linearly_stable_fraction": float(np.mean(np.array(slowest) < 0)),
        "slowest_closed_loop_pole_real_part": {"max": max(slowest), "median": float(np.median(slowest))},
        "loop_broken_at_plant_input": "L(s) = K (sI - A)^-1 B",
        "gain_margin_note": "over the linearly stable samples; the open loop is unstable, so the loop stays stable "
        "for gain factors above the lower gain margin (below 1): gain_margin is that lower factor",
        "gain_margin_median": float(np.median(gm_a[np.isfinite(gm_a)])) if np.isfinite(gm_a).any() else None,
        "phase_margin_deg_median": float(np.median(pm_a[np.isfinite(pm_a)])) if np.isfinite(pm_a).any() else None,
        "phase_margin_deg_min": float(np.min(pm_a[np.isfinite(pm_a)])) if np.isfinite(pm_a).any() else None,
    }


def figure_grid(result: SweepResult, block: int, columns, limit: int = 400, partial: bool = False) -> dict | None:
    """A block's grid of ``columns`` for a figure, at most ``limit`` points a side (every k-th point
    of a finer grid): bounded whatever the grid's size.  None if the block is not finished, unless
    ``partial`` (then unfinished points are NaN)."""
    x = result.job.extra
    ax0, ax1 = (x["theta"], x["theta_dot"]) if result.job.kind == "roa" else tuple(x["axes"].values())
    s0, s1 = -(-ax0.size // limit), -(-ax1.size // limit)
    i0, i1 = np.arange(0, ax0.size, s0), np.arange(0, ax1.size, s1)
    start, stop = result.job.blocks[block][:2]
    grids = {c: np.full((i0.size, i1.size), np.nan) for c in columns}
    seen = 0
    for a, cols in result.chunks(columns):
        if a >= stop or a + len(cols[columns[0]]) <= start:
            continue
        k = np.arange(a, a + len(cols[columns[0]])) - start
        i, j = k // ax1.size, k % ax1.size
        pick = (i % s0 == 0) & (j % s1 == 0)
        seen += len(k)
        for c in columns:
            grids[c][i[pick] // s0, j[pick] // s1] = cols[c][pick].astype(float)
    if seen < stop - start and not partial:
        return None
    return {"axes": (ax0[i0], ax1[i1]), **grids}


def histogram(result: SweepResult, column: str, bins: int = 30):
    """(counts, edges) of a column over the caught runs, in two passes (range, then counts)."""
    values = result.column(column, (("caught",), lambda c: c["caught"].astype(bool)))
    lo, hi = math.inf, -math.inf
    for v in values():
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    if lo > hi:
        return np.zeros(bins), np.linspace(0.0, 1.0, bins + 1)
    counts = np.zeros(bins)
    edges = None
    for v in values():
        c, edges = np.histogram(v[np.isfinite(v)], bins=bins, range=(lo, hi))
        counts += c
    return counts, edges


def write_csv(result: SweepResult, path: Path) -> None:
    """The finished runs as CSV, written chunk by chunk."""
    with open(path, "w", encoding="utf-8") as fh:
        first = True
        for _, cols in result.chunks():
            keys = list(cols)
            if first:
                fh.write(",".join(keys) + "\n")
                first = False
            for i in range(len(cols["caught"])):
                fh.write(",".join(_cell(k, cols[k][i]) for k in keys) + "\n")
        if first:
            fh.write("\n")


def _cell(k: str, v) -> str:
    if k == "caught":
        return str(bool(v))
    if k == "steps":
        return str(int(v))
    if isinstance(v, str):
        return v
    v = float(v)
    return f"{v:.10g}" if math.isfinite(v) or k not in COLUMNS else ""


def csv(result: SweepResult) -> str:
    """The finished runs as CSV text (:func:`write_csv` through a temporary file).

    Parameters
    ----------
    result : SweepResult
        A finished (or interrupted) sweep.

    Returns
    -------
    str
        The CSV.
    """
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        write_csv(result, Path(tmp) / "r.csv")
        return (Path(tmp) / "r.csv").read_text()


def check_client_args(workers: int | None, scheduler: str | None) -> None:
    if workers is not None and scheduler is not None:
        raise InvpendError("give --workers or --scheduler, not both")
    if workers is not None and workers < 1:
        raise InvpendError(f"--workers must be >= 1, got {workers}")
