"""Sweeps of many closed-loop runs: region of attraction, robustness, gain grids.

A sweep spec (TOML) names a ``kind`` and a base ``[scenario]`` (any scenario
keys: plant, controller, actuator, limits, simulation), plus the table of its
kind.  Runs go through the batch engine (:mod:`invpend.batch`) in chunks, so a
progress bar can follow them, Ctrl-C keeps what finished, and the chunks can
go to Dask workers (:func:`run` with ``client``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from ..design import controllers
from ..design.pid import PID, DoublePIDGains
from ..errors import InvpendError
from ..models.linear import linearize
from ..params import PARAMETER_NAMES
from ..specs import scenarios
from ..specs.scenarios import ScenarioError, _Table
from . import batch
from .loop import STATES

KINDS = ("roa", "robustness", "gains")
CHUNK = 500


@dataclasses.dataclass(frozen=True)
class Job:
    """All the runs of a sweep, as rows: initial states, parameters, controllers, labels."""

    spec_name: str
    kind: str
    z0: np.ndarray
    params: list
    ctrls: list
    labels: list[dict]
    u_max: list[float]
    duration: float
    theta_limit: float
    x_limit: float
    extra: dict


def _grid(t: _Table, key: str, default) -> np.ndarray:
    v = t.numbers(key, 3) or default
    lo, hi, n = v
    if not (n >= 1 and n == int(n) and n <= 500 and hi >= lo):
        raise ScenarioError(f"{t._key(key)} must be [min, max, count] with 1 <= count <= 500 and max >= min")
    return np.linspace(lo, hi, int(n))


def _named_controllers(names, base) -> dict:
    """The controllers to compare: 'scenario' (the spec's own), 'lqr', 'pid', 'double-pid'."""
    from ..design.lqr import lqr

    p = base.design_params
    out = {}
    for name in names:
        if name == "scenario":
            out[name] = base.loop.controller
        elif name == "lqr":
            out[name] = controllers.state_feedback(lqr(linearize(p)).K, STATES)
        elif name == "pid":
            out[name] = controllers.angle_pid(PID(100.0, 1.0, 30.0), STATES)
        elif name == "double-pid":
            out[name] = controllers.double_pid(DoublePIDGains(), STATES)
        else:
            raise ScenarioError(f"roa.controllers: unknown controller {name!r} (scenario, lqr, pid, double-pid)")
    return out


def load_spec(path_or_name) -> tuple[dict, str]:
    """A sweep spec file, or a shipped one by name, as (data, name)."""
    data, path = scenarios.read_toml(path_or_name, shipped(), "sweep spec", "shipped")
    return data, path.stem


def shipped() -> dict[str, Path]:
    """The example sweep specs shipped with invpend, by name."""
    return scenarios.package_files("sweeps")


def plan(data: dict, name: str = "sweep") -> Job:
    """Validate a sweep spec and lay out its runs."""
    top = _Table(data, "the sweep", {"name", "description", "kind", "scenario", *KINDS})
    name = top.string("name", name)
    kind = top.string("kind", None, KINDS)
    if kind is None:
        raise ScenarioError(f"missing key 'kind' ({', '.join(KINDS)})")
    base = scenarios.parse(data.get("scenario", {}), name=name)
    if base.loop.sample_time is not None or base.loop.swing_up is not None:
        raise ScenarioError("sweeps run continuous LTI controllers (no sampling.time, no swing-up)")
    if any(base.loop.disturbances) or base.loop.plant != "nonlinear":
        raise ScenarioError("sweeps run the nonlinear plant without disturbances")
    loop = base.loop
    common = dict(duration=base.duration, theta_limit=loop.theta_limit, x_limit=loop.x_limit)
    if kind == "roa":
        t = top.table("roa", {"theta", "theta_dot", "x", "controllers", "max_force"})
        th = _grid(t, "theta", [-0.8, 0.8, 33])
        thd = _grid(t, "theta_dot", [-3.0, 3.0, 25])
        x0 = t.number("x", 0.0)
        names = t.data.get("controllers", ["scenario"])
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise ScenarioError("roa.controllers must be a list of names")
        forces = [math.inf]
        if t.has("max_force"):
            forces.append(t.number("max_force", lo=0.0, lo_open=True))
        elif math.isfinite(loop.u_max):
            forces = [loop.u_max, math.inf]
        ctrls = _named_controllers(names, base)
        rows, P, C, L, U = [], [], [], [], []
        for cname, ctrl in ctrls.items():
            for fmax in forces:
                for a in th:
                    for b in thd:
                        rows.append([a, b, x0, 0.0])
                        P.append(loop.params)
                        C.append(ctrl)
                        U.append(fmax)
                        L.append({"controller": cname, "max_force": fmax, "theta0": float(a), "theta_dot0": float(b)})
        return Job(
            name,
            kind,
            np.array(rows),
            P,
            C,
            L,
            U,
            extra={"theta": th, "theta_dot": thd, "forces": forces, "controllers": list(ctrls)},
            **common,
        )
    if kind == "robustness":
        t = top.table("robustness", {"samples", "seed", "distribution", "spread", "theta0"})
        n_raw = t.number("samples", 1000, lo=1, hi=2e5)
        if n_raw != int(n_raw):
            raise ScenarioError(f"robustness.samples must be a whole number, got {n_raw:g}")
        n = int(n_raw)
        seed = t.integer("seed", 0)
        if seed < 0:
            raise ScenarioError("robustness.seed must be >= 0")
        dist = t.string("distribution", "uniform", ("uniform", "normal"))
        sp = t.table("spread", set(PARAMETER_NAMES) - {"g", "c"})
        spread = {k: sp.number(k, lo=0.0, hi=20.0) for k in sp.data}
        limit = 1.0 if dist == "uniform" else 1.0 / 3.0
        for k in ("M", "m", "l"):
            if spread.get(k, 0.0) >= limit:
                raise ScenarioError(
                    f"robustness.spread.{k} must be below {limit:.3g} for a {dist} spread (the {k} must stay > 0)"
                )
        if not spread:
            spread = {"M": 0.2, "m": 0.2, "b": 0.5, "l": 0.1, "I": 0.5}
        rng = np.random.default_rng(seed)
        if isinstance(t.data.get("theta0"), list):
            lo, hi = t.numbers("theta0", 2)
            if not -math.pi <= lo <= hi <= math.pi:
                raise ScenarioError("robustness.theta0 = [min, max] must lie in [-pi, pi] with min <= max")
            theta0 = [lo, hi]
            th0 = rng.uniform(lo, hi, n)
        else:
            theta0 = t.number("theta0", 0.2, lo=-math.pi, hi=math.pi)
            th0 = np.full(n, theta0)
        nominal = loop.params
        draws = {}
        for k, s in spread.items():
            e = rng.uniform(-s, s, n) if dist == "uniform" else rng.normal(0.0, s, n)
            draws[k] = np.maximum(getattr(nominal, k) * (1.0 + e), 1e-9 if k in ("M", "m", "l") else 0.0)
        P = [nominal.replace(**{k: float(v[i]) for k, v in draws.items()}) for i in range(n)]
        z0 = np.column_stack([th0, np.zeros((n, 3))])
        L = [{"theta0": float(th0[i])} | {k: float(v[i]) for k, v in draws.items()} for i in range(n)]
        return Job(
            name,
            kind,
            z0,
            P,
            [loop.controller] * n,
            L,
            [loop.u_max] * n,
            extra={"spread": spread, "distribution": dist, "nominal": nominal, "theta0": theta0},
            **common,
        )
    # gains: an LQR weight grid or a PID gain grid
    t = top.table("gains", {"design", "q_theta", "r", "kp", "kd", "ki", "theta0"})
    design = t.string("design", "lqr", ("lqr", "pid"))
    theta0 = t.number("theta0", 0.2, lo=-math.pi, hi=math.pi)
    C, L = [], []
    if design == "lqr":
        from ..design.lqr import lqr

        qs = _grid(t, "q_theta", [1.0, 100.0, 12])
        rs = _grid(t, "r", [0.05, 2.0, 12])
        plant = linearize(base.design_params)
        for q in qs:
            for r in rs:
                K = lqr(plant, Q=np.diag([q, 1.0, 1.0, 1.0]), R=[[r]]).K
                C.append(controllers.state_feedback(K, STATES))
                L.append({"q_theta": float(q), "r": float(r)})
        axes = {"q_theta": qs, "r": rs}
    else:
        kps = _grid(t, "kp", [20.0, 200.0, 12])
        kds = _grid(t, "kd", [2.0, 40.0, 12])
        ki = t.number("ki", 1.0)
        for kp in kps:
            for kd in kds:
                C.append(controllers.angle_pid(PID(float(kp), ki, float(kd)), STATES))
                L.append({"kp": float(kp), "kd": float(kd), "ki": ki})
        axes = {"kp": kps, "kd": kds}
    n = len(C)
    return Job(
        name,
        kind,
        np.tile([theta0, 0.0, 0.0, 0.0], (n, 1)),
        [loop.params] * n,
        C,
        L,
        [loop.u_max] * n,
        extra={"design": design, "axes": axes, "theta0": theta0},
        **common,
    )


def _chunks(job: Job) -> list[tuple[int, int]]:
    """Row ranges with one controller shape and one force limit each (the batch engine's unit)."""
    out, start = [], 0
    R = len(job.ctrls)
    while start < R:
        end = start + 1
        while (end < R and end - start < CHUNK and job.u_max[end] == job.u_max[start]
               and job.ctrls[end].n_states == job.ctrls[start].n_states):  # fmt: skip
            end += 1
        out.append((start, end))
        start = end
    return out


def _piece(job: Job, a: int, b: int) -> tuple:
    """What one chunk needs (sent to a Dask worker instead of the whole job)."""
    return (job.ctrls[a:b], job.z0[a:b], job.params[a:b], job.u_max[a], job.duration, job.theta_limit, job.x_limit)


def slowest_motion_rate(ctrl, params) -> float:
    """The largest real part [1/s] among the modes of the linearised closed loop (about upright, cart at
    rest) that the motion (theta, theta', x') shows.

    The cart position is left out: a loop that does not feed it back may stop the cart anywhere.  The angle-only
    PID's loop has its slowest such mode at -0.00024 1/s (T2's poles): its cart is still accelerating after
    a 10 s run, and passes through rest only by chance.
    """
    plant = linearize(params)
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    nc = ctrl.n_states
    Acl = A + B @ ctrl.Dc.reshape(1, 5)[:, :4]  # u = Dc [z; r] + Cc xc, xc' = Ac xc + Bc [z; r]
    if nc:
        Ac, Bc, Cc = ctrl.Ac.reshape(nc, nc), ctrl.Bc.reshape(nc, 5)[:, :4], ctrl.Cc.reshape(1, nc)
        Acl = np.block([[Acl, B @ Cc], [Bc, Ac]])
    w, V = np.linalg.eig(Acl)
    # a mode is seen in the motion when its eigenvector has a theta, theta' or x' component
    seen = w.real[np.linalg.norm(V[[0, 1, 3]], axis=0) > 1e-8 * np.linalg.norm(V, axis=0)]
    return float(seen.max()) if seen.size else -math.inf


def _rest_reachable(ctrls, params, duration: float) -> np.ndarray:
    """Per run: the slowest mode the motion shows decays within the run (time constant <= duration)."""
    cache: dict = {}
    out = np.zeros(len(ctrls), dtype=bool)
    for i, (c, p) in enumerate(zip(ctrls, params)):
        key = (id(c), p)
        if key not in cache:
            cache[key] = slowest_motion_rate(c, p) < -1.0 / duration
        out[i] = cache[key]
    return out


def run_piece(piece: tuple) -> dict:
    ctrls, z0, params, u_max, duration, theta_limit, x_limit = piece
    res = batch.simulate_many(
        ctrls, z0, params=params, duration=duration, u_max=u_max, theta_limit=theta_limit, x_limit=x_limit, n_out=201
    )
    return {
        # at rest at the end, in a loop whose slowest visible mode has had time to decay: a run that is
        # merely passing through rest (the angle-only PID's cart) is not caught
        "caught": res.caught() & _rest_reachable(ctrls, params, duration),
        "settling": res.settling_time(),
        "peak_force": res.peak_force,
        "event": res.event,
        "event_time": res.event_time,
        "final": res.z[:, -1, :],
        "steps": res.steps,
    }


def run_chunk(job: Job, a: int, b: int) -> dict:
    return run_piece(_piece(job, a, b))


@dataclasses.dataclass
class SweepResult:
    job: Job
    rows: dict  # column -> array over the finished runs
    finished: int
    interrupted: bool


def run(job: Job, *, progress=None, client=None) -> SweepResult:
    """Run every chunk (locally, or on a Dask ``client``); Ctrl-C keeps what finished."""
    import signal
    import threading

    chunks = _chunks(job)
    parts: list[dict] = []
    stop = {"asked": False}
    previous = None
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C while a compiled chunk runs would surface as an error from inside numba:
        # note it instead and stop between chunks, keeping what finished
        def ask_to_stop(signum, frame):
            stop["asked"] = True

        previous = signal.signal(signal.SIGINT, ask_to_stop)
    futures = None
    try:
        if client is not None:
            futures = [client.submit(run_piece, _piece(job, a, b), pure=False) for a, b in chunks]
        for k, (a, b) in enumerate(chunks):
            if stop["asked"]:
                break
            parts.append(run_chunk(job, a, b) if futures is None else futures[k].result())
            if progress is not None:
                progress.update(b - a)
    except KeyboardInterrupt:
        stop["asked"] = True
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        if futures is not None and stop["asked"]:
            client.cancel(futures)
    interrupted = stop["asked"] and len(parts) < len(chunks)
    finished = sum(len(p["caught"]) for p in parts)
    rows = {k: np.concatenate([p[k] for p in parts]) if parts else np.zeros(0) for k in
            ("caught", "settling", "peak_force", "event", "event_time", "steps")}  # fmt: skip
    rows["final"] = np.concatenate([p["final"] for p in parts]) if parts else np.zeros((0, 4))
    return SweepResult(job, rows, finished, interrupted)


CAUGHT_MEANS = (
    "completed with |theta|, |theta'| < 0.01 and the cart stopped (|x'| < 0.05 m/s) at the end, in a loop whose "
    "slowest mode seen in theta, theta', x' (linearised) has a time constant no longer than the run"
)


def _time_constant(rate: float) -> float | None:
    """1/|rate| [s] of a decaying mode; None (not a number) if it does not decay."""
    return -1.0 / rate if rate < 0 else None


def _unique(items: list) -> list:
    seen, out = set(), []
    for x in items:
        if id(x) not in seen:
            seen.add(id(x))
            out.append(x)
    return out


def table(result: SweepResult) -> list[dict]:
    """One row per finished run: its labels and results."""
    out = []
    r = result.rows
    for i in range(result.finished):
        row = dict(result.job.labels[i])
        row |= {"caught": bool(r["caught"][i]), "settling_time": _num(r["settling"][i]),
                "peak_force": _num(r["peak_force"][i]), "event": r["event"][i] or "",
                "event_time": _num(r["event_time"][i]), "steps": int(r["steps"][i])}  # fmt: skip
        out.append(row)
    return out


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def summarize(result: SweepResult) -> dict:
    """The sweep's answers (what the figures show too)."""
    job, r = result.job, result.rows
    out: dict = {"name": job.spec_name, "kind": job.kind, "runs": len(job.ctrls), "finished": result.finished,
                 "interrupted": result.interrupted}  # fmt: skip
    n = result.finished
    if job.kind == "roa":
        th, thd = job.extra["theta"], job.extra["theta_dot"]
        best = {}
        k = 0
        for cname in job.extra["controllers"]:
            for fmax in job.extra["forces"]:
                block = slice(k, k + len(th) * len(thd))
                k += len(th) * len(thd)
                if block.stop > n:
                    continue
                grid = r["caught"][block].reshape(len(th), len(thd))
                j0 = int(np.argmin(np.abs(thd)))  # the theta_dot0 closest to 0
                caught_th = np.abs(th[grid[:, j0]])
                key = f"{cname}, max force {'none' if math.isinf(fmax) else f'{fmax:g} N'}"
                largest = float(caught_th.max()) if caught_th.size else 0.0
                best[key] = {
                    "largest_caught_abs_theta0_at_theta_dot_0": largest,
                    "theta_dot0_used": float(thd[j0]),
                    "at_the_grid_edge": bool(caught_th.size and largest >= float(np.max(np.abs(th))) - 1e-12),
                    "caught_fraction_of_grid": float(grid.mean()),
                }
        out["region_of_attraction"] = best
        out["caught_means"] = CAUGHT_MEANS
        out["slowest_motion_mode_time_constant_s"] = {
            cname: _time_constant(slowest_motion_rate(ctrl, job.params[job.ctrls.index(ctrl)]))
            for cname, ctrl in zip(job.extra["controllers"], _unique(job.ctrls))
        }
    elif job.kind == "robustness":
        ok = r["caught"][:n]
        out["stable_fraction"] = float(ok.mean()) if n else None
        s = r["settling"][:n][ok]
        # a caught run can still be outside the settling bands at its end: percentiles over those that settled
        out["settled_fraction_of_caught"] = float(np.isfinite(s).mean()) if s.size else None
        s = s[np.isfinite(s)]
        f = r["peak_force"][:n][ok]
        q = [5, 50, 95]
        out["settling_time_percentiles"] = (
            dict(zip(("p5", "p50", "p95"), map(float, np.percentile(s, q)))) if s.size else None
        )
        out["peak_force_percentiles"] = (
            dict(zip(("p5", "p50", "p95"), map(float, np.percentile(f, q)))) if f.size else None
        )
        out["sensitivity"] = _sensitivity(job, r, n)
        out["linear_view"] = _linear_view(job, n)
    else:
        axes = job.extra["axes"]
        names = list(axes)
        settle = np.array([_num(v) if v is not None else np.nan for v in r["settling"][:n]], dtype=float)
        ok = r["caught"][:n]
        score = np.where(ok & np.isfinite(settle), settle, np.inf)
        if np.isfinite(score).any():
            i = int(np.argmin(score))
            edge = any(job.labels[i][k] in (float(v[0]), float(v[-1])) for k, v in axes.items())
            out["best"] = job.labels[i] | {
                "settling_time": float(settle[i]),
                "peak_force": float(r["peak_force"][i]),
                "at_the_grid_edge": bool(edge),
            }
        out["stable_fraction"] = float(ok.mean()) if n else None
        out["axes"] = {k: v.tolist() for k, v in axes.items()}
        out["grid"] = names
    return out


def format_summary(summary: dict) -> str:
    """The readable summary ``invpend sweep`` prints (``--json`` prints ``summary`` itself)."""

    def num(v, fmt=".3g", unit=""):
        return "-" if v is None else f"{v:{fmt}}{unit}"

    s = summary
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
                                 ("peak_force_percentiles", "peak force", " N")):  # fmt: skip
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
                f"gain margin median {num(lv['gain_margin_median'])}, phase margin median "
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
                f"  best: {at}: settling {best['settling_time']:.3g} s, peak force {best['peak_force']:.3g} N"
                + (" (at the grid edge)" if best["at_the_grid_edge"] else "")
            )
    return "\n".join(lines)


def _sensitivity(job: Job, r: dict, n: int) -> dict:
    """Spearman rank correlation of each parameter's relative error (and of |theta0| when it varies)
    with the settling time (a failed run counts as the slowest); the one that matters most has the
    largest |rho|."""
    from scipy.stats import spearmanr

    nominal = job.extra["nominal"]
    badness = np.where(r["caught"][:n], np.nan_to_num(r["settling"][:n], nan=job.duration), 2 * job.duration)
    out = {}
    keys = list(job.extra["spread"]) + (["theta0"] if isinstance(job.extra["theta0"], list) else [])
    for k in keys:
        values = np.array([lab[k] for lab in job.labels[:n]])
        rel = np.abs(values) if k == "theta0" else values / max(getattr(nominal, k), 1e-12) - 1.0
        rho = spearmanr(rel, badness).statistic if n > 2 and np.ptp(rel) > 0 else float("nan")
        out[k] = None if not np.isfinite(rho) else float(rho)
    # the parameter that matters most (the initial angle, when it varies, is reported but not ranked)
    ranked = [k for k, v in sorted(out.items(), key=lambda kv: -abs(kv[1] or 0.0)) if v is not None and k != "theta0"]
    return {"spearman_rho_with_settling_time": out, "matters_most": ranked[0] if ranked else None}


def _linear_view(job: Job, n: int, limit: int = 300) -> dict:
    """Closed-loop eigenvalues and the margins of the loop broken at the plant input, for the first samples."""
    import control

    ctrl = job.ctrls[0]
    if ctrl.n_states or ctrl.kind != "state-feedback":
        return {"note": "margins computed for static state feedback only"}
    K = -ctrl.Dc[:4].reshape(1, 4)
    gm, pm, slowest = [], [], []
    for p in job.params[: min(n, limit)]:
        sys = linearize(p)
        A, B = np.asarray(sys.A), np.asarray(sys.B)
        slowest.append(float(np.max(np.linalg.eigvals(A - B @ K).real)))
        if slowest[-1] >= 0:
            continue  # margins only mean something for a loop that is stable
        g, ph, _, _ = control.margin(control.ss(A, B, K, 0.0))
        gm.append(float(g))
        pm.append(float(ph))
    gm_a, pm_a = np.array(gm), np.array(pm)
    return {
        "samples": len(slowest),
        "linearly_stable_fraction": float(np.mean(np.array(slowest) < 0)) if slowest else None,
        "slowest_closed_loop_pole_real_part": {"max": max(slowest), "median": float(np.median(slowest))},
        "loop_broken_at_plant_input": "L(s) = K (sI - A)^-1 B",
        "gain_margin_note": "over the linearly stable samples; the open loop is unstable, so the loop stays stable "
        "for gain factors above the lower gain margin (below 1): gain_margin is that lower factor",
        "gain_margin_median": float(np.median(gm_a[np.isfinite(gm_a)])) if np.isfinite(gm_a).any() else None,
        "phase_margin_deg_median": float(np.median(pm_a[np.isfinite(pm_a)])) if np.isfinite(pm_a).any() else None,
        "phase_margin_deg_min": float(np.min(pm_a[np.isfinite(pm_a)])) if np.isfinite(pm_a).any() else None,
    }


def csv(result: SweepResult) -> str:
    rows = table(result)
    if not rows:
        return "\n"
    keys = list(rows[0])
    lines = [",".join(keys)]
    for row in rows:
        lines.append(",".join("" if row[k] is None else (f"{row[k]:.10g}" if isinstance(row[k], float) else str(row[k]))
                              for k in keys))  # fmt: skip
    return "\n".join(lines) + "\n"


def check_client_args(workers: int | None, scheduler: str | None) -> None:
    if workers is not None and scheduler is not None:
        raise InvpendError("give --workers or --scheduler, not both")
    if workers is not None and workers < 1:
        raise InvpendError(f"--workers must be >= 1, got {workers}")
