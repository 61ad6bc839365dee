"""A sampled closed loop run from Python: for controllers the compiled engine
cannot run (the MPC, the NMPC, the time-varying LQR: an optimiser or a
schedule, not an LTI block).

At t_k = k Ts the controller gets the measured state z(t_k) + noise_k and the
cart reference r(t_k) and returns a command with its solver status; the
command is clipped to the motor limit and held (zero-order hold; one sample
late with ``loop.delay``).  Between samples the plant is advanced by the
plant stepper (:mod:`invpend.sim.stepper`: the nonlinear equations
integrated with the force held, the engine's Dormand-Prince pair and
tolerances; its one-plant kernel, as :func:`~invpend.sim.stepper.step`
runs it) in sub-steps that end at every output point and every disturbance
breakpoint, so a pulse is never stepped over; with
``loop.plant = "linear"`` the linearisation is advanced exactly (matrix
exponential).

Events, located where they happen, not at the next output point:

* the stop events (fell, left the track, diverged: the engine's
  :func:`~invpend.sim.engine.violation`) are checked at the end of every
  sub-step; when one holds, its time inside that held-force sub-step is
  found by bisection to 2^-52 of the sub-step, each trial state integrated
  from the sub-step's start by the same stepper (the engine bisects its dense
  output the same way).  As in the engine, the run stops there and its output
  rows end at the last output point before the event;
* disturbance edges and reference steps are sub-step ends (exact);
* the force limit is applied to each held command (clipping at the sample);
* a tracker's hand-over to the upright LQR is a change of the sampled law, so
  it happens at a sample instant: the first one at or after the trajectory's
  end (``switch_time`` reports it).

A controller with a ``prepare(z, r)`` method (the NMPC) gets it called once
after ``reset()``, with the measured state and reference at t = 0, before the
loop starts: the solver's initialisation (a cold solve), which a rig does
before switching on; its time is reported apart from the samples'.

A controller is any object with ``Ts`` [s], ``reset()`` and
``__call__(t, z, r)`` returning an object with ``u``, ``status``,
``solve_time`` (and optionally ``max_slack`` and ``iterations``): :class:`invpend.design.mpc.LinearMPC`,
:class:`invpend.design.nmpc.NonlinearMPC`, :class:`invpend.design.trajopt.TVLQRTracker`.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..errors import ModelError
from ..models.linear import linearize
from . import engine, stepper
from .blocks import Loop
from .settings import ATOL, MAX_POINTS, RTOL, STATES
from .stepper import _N_STAGES, _force_input, param_rows
from .trajectory import Trajectory, _initial


@dataclasses.dataclass(frozen=True)
class SampledTrajectory(Trajectory):
    """A :class:`~invpend.sim.trajectory.Trajectory` of a Python-sampled loop, with the
    solver's record per sample (the attributes below, besides the trajectory's).

    The attributes below come besides the trajectory's.

    Attributes
    ----------
    sample_t : ndarray
        Sample instants [s].
    sample_u : ndarray
        The command at each sample, after clipping to the motor limit, in the plant's input
        unit ([N] for the force).
    status : tuple of str
        The solver's status per sample.
    solve_time : ndarray
        The solver's own time per sample [s].
    step_time : ndarray
        Wall time of the whole controller call per sample [s].
    max_slack : ndarray
        Largest soft-constraint violation the plan accepted per sample (NaN
        when the controller has no soft constraints).
    iterations : ndarray of int
        The solver's iterations per sample (-1 for a controller that does not iterate).
    prepared : dict or None
        The solver's initialisation before t = 0 (a controller's ``prepare``: the NMPC's cold
        solve at the initial state): its status, wall time [s] and iterations; None without one.
    """

    sample_t: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    sample_u: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    status: tuple[str, ...] = ()
    solve_time: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    step_time: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    max_slack: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    iterations: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, int))
    prepared: dict | None = None

    @property
    def final_state(self) -> dict[str, float]:
        """The last state; the angle wrapped to (-pi, pi] for a controller that swings up."""
        out = {name: float(self.z[-1, i]) for i, name in enumerate(STATES)}
        if getattr(self.loop.controller, "swings_up", False):
            out["theta"] = float(np.arctan2(np.sin(out["theta"]), np.cos(out["theta"])))
        return out

    def solver_csv(self) -> str:
        """One row per sample: time, command, status, solve and step times, slack, iterations."""
        lines = ["t,u,status,solve_time_s,step_time_s,max_slack,iterations"]
        rows = zip(self.sample_t, self.sample_u, self.status, self.solve_time, self.step_time, self.max_slack)
        for (t, u, st, solve, step, slack), it in zip(rows, self._iterations()):
            sl = "" if math.isnan(slack) else f"{slack:.6g}"
            lines.append(f"{t:.10g},{u:.10g},{st},{solve:.6g},{step:.6g},{sl},{'' if it < 0 else it}")
        return "\n".join(lines) + "\n"

    def _iterations(self) -> np.ndarray:
        it = np.asarray(self.iterations, dtype=int)
        return it if it.size == len(self.status) else np.full(len(self.status), -1)

    def solver_report(self) -> dict:
        """Status counts, solve-time and iteration statistics and the real-time margin (for the summary).

        Returns
        -------
        dict
            ``samples``; ``sample_time`` [s]; ``status`` (count per status string);
            ``solve_time_s`` and ``step_time_s`` (median, p95, max [s]: the solver's own time and
            the whole controller call); ``iterations`` (median, max, total; None for a controller
            that does not iterate); ``real_time`` (true when every whole call, the cold first one
            included, took less than Ts); ``real_time_margin`` (``worst_s`` = Ts minus the longest
            call [s], ``median_fraction_of_Ts``, ``samples_over_Ts``); ``max_slack`` (largest
            soft-constraint slack of a plan, None without soft constraints);
            ``prepared_before_start`` (the solver's initialisation before t = 0, or None).
        """
        counts: dict[str, int] = {}
        for s in self.status:
            counts[s] = counts.get(s, 0) + 1
        st, wt, Ts = self.solve_time, self.step_time, self.loop.sample_time
        finite = self.max_slack[np.isfinite(self.max_slack)]
        it = self._iterations()
        it = it[it >= 0]

        def stats(a):
            if not a.size:
                return None
            return {"median": float(np.median(a)), "p95": float(np.quantile(a, 0.95)), "max": float(np.max(a))}

        return {
            "samples": len(self.status),
            "sample_time": Ts,
            "status": counts,
            "solve_time_s": stats(st),
            "step_time_s": stats(wt),
            "iterations": None
            if not it.size
            else {"median": float(np.median(it)), "max": int(np.max(it)), "total": int(np.sum(it))},
            "real_time": bool(wt.size and np.max(wt) < Ts),
            "real_time_margin": None
            if not wt.size
            else {
                "worst_s": float(Ts - np.max(wt)),
                "median_fraction_of_Ts": float(np.median(wt) / Ts),
                "samples_over_Ts": int(np.sum(wt >= Ts)),
            },
            "max_slack": float(np.max(finite)) if finite.size else None,
            "prepared_before_start": self.prepared,
        }


def _linear_stepper(params, input: str):
    """Exact ZOH step of the linearisation, the matrix exponential cached per step length."""
    import scipy.linalg

    lin = linearize(params, input=input)
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}

    def step(z, F, h):
        key = round(h, 14)
        hit = cache.get(key)
        if hit is None:
            E = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 5))]]) * h)
            hit = (E[:4, :4], E[:4, 4])
            if len(cache) < 64:  # the grid's few step lengths; not every trial point of an event search
                cache[key] = hit
        Phi, Gam = hit
        return Phi @ z + Gam * F

    return step


def _plant_advance(loop: Loop, rtol: float, atol: float):
    """``advance(z, F, h)``: the plant state after ``h`` [s] with the force ``F`` [N] held (the
    voltage-driven plant as its force plant, :meth:`~invpend.sim.blocks.Loop.force_plant`)."""
    # the voltage input runs as the force plant (back-EMF in b) driven by force_gain * V
    plant_params, plant_input, _ = loop.force_plant()
    if loop.plant == "linear":
        return _linear_stepper(plant_params, plant_input)

    # the stepper's own compiled kernel for one plant (what step() runs for each row): step() itself
    # goes through the threaded N-plant kernel, whose thread start-up costs milliseconds per call on a
    # loaded machine, against microseconds for the kernel
    par = param_rows(plant_params)[0]
    work, y_tmp = np.empty((_N_STAGES + 1, 4)), np.empty(4)
    force = _force_input(plant_input)

    def advance(zc, F, h):
        out = np.empty(4)
        stepper.advance(par, zc, F, h, force, rtol, atol, work, y_tmp, out)
        return out

    return advance


_EVENT_NAMES = engine.EVENT_NAMES


def _violation(z: np.ndarray, loop: Loop) -> int:
    """The engine's stop event the state is in (:func:`invpend.sim.engine.violation`: diverged,
    fell, left the track; 0 for none)."""
    return int(engine.violation(z, float(loop.theta_limit), float(loop.x_limit)))


def _locate(stopped) -> tuple[float, int]:
    """The fraction of a held-force segment at which ``stopped(fraction)`` first holds, by
    bisection (``stopped(1)`` holds), each trial state integrated afresh from the segment's
    start; as the engine's :func:`~invpend.sim.engine.locate` on its dense output.

    Returns
    -------
    fraction : float
        The event's place in the segment, in (0, 1], to 2^-52.
    calls : int
        Plant integrations it took.
    """
    lo, hi, n = 0.0, 1.0, 0
    while hi - lo > 2.0**-52:
        mid = 0.5 * (lo + hi)
        n += 1
        if stopped(mid):
            hi = mid
        else:
            lo = mid
    return hi, n


def simulate_sampled(
    loop: Loop,
    z0,
    *,
    duration: float,
    output_dt: float = 1e-3,
    rtol: float = RTOL,
    atol: float = ATOL,
) -> SampledTrajectory:
    """Run ``loop`` (whose controller is a Python sampled controller) from ``z0``.

    Parameters as :func:`invpend.sim.loop.simulate`; ``loop.sample_time``
    must equal the controller's ``Ts``.

    Parameters
    ----------
    loop : Loop
        The closed loop, with a sampled controller.
    z0 : array_like or dict
        Initial plant state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], or by name.
    duration : float
        Simulated time [s].
    output_dt : float
        Output sample interval [s].
    rtol, atol : float
        Integration tolerances of the stepper.

    Returns
    -------
    SampledTrajectory
        The run with the solver's record per sample.
    """
    z = _initial(z0).copy()
    ctrl = loop.controller
    _check(loop, duration, output_dt)
    Ts = loop.sample_time
    n_samples = int(math.ceil(duration / Ts - 1e-9))
    bp_t, bp_d, bp_r = loop.schedule(duration)
    grid, kind_sample, kind_out = _instants(duration, output_dt, Ts, n_samples, bp_t)
    rng = np.random.default_rng(loop.noise_seed)
    noise = rng.standard_normal((n_samples + 2, 4)) * np.asarray(loop.noise_std)
    advance = _plant_advance(loop, rtol, atol)
    gain = loop.force_plant()[2]  # plant input per controller output: [N/V] for the voltage input, else 1

    def schedule_at(t):
        i = np.searchsorted(bp_t, t + 1e-12 * max(1.0, duration), side="right") - 1
        return (float(bp_d[i]), float(bp_r[i])) if i >= 0 else (0.0, 0.0)

    ctrl.reset()
    prepared = _prepare(ctrl, z + noise[0], schedule_at(0.0)[1])
    rows = ([], [], [], [])  # output rows: t, z, u, d
    log = _SampleLog()
    u_hold = 0.0
    u_prev = 0.0  # the delayed command (one sample late)
    k = 0
    event = event_time = None
    n_calls = 0
    for gi, t in enumerate(grid):
        d_now, r_now = schedule_at(t)
        if kind_sample[gi] and k < n_samples:
            w = time.perf_counter()
            res = ctrl(float(t), z + noise[k], r_now)
            wall = time.perf_counter() - w
            u_new = float(np.clip(res.u, -loop.u_max, loop.u_max)) if math.isfinite(res.u) else 0.0
            if loop.delay:
                u_hold, u_prev = u_prev, u_new
            else:
                u_hold = u_new
            log.add(float(t), u_new, res, wall)
            k += 1
        if kind_out[gi]:
            _emit(rows, t, z, u_hold, d_now)
        if gi + 1 == grid.size:
            break
        h = float(grid[gi + 1] - t)
        F = gain * u_hold + d_now  # the force on the cart [N]
        z_new = advance(z, F, h)
        n_calls += 1
        code = _violation(z_new, loop)
        if code:
            # the event inside this held-force segment, as the engine locates it inside a step
            frac, n_more = _locate(lambda s, z=z, F=F, h=h: _violation(advance(z, F, s * h), loop) != 0)
            n_calls += n_more + 1
            code = _violation(advance(z, F, frac * h), loop) or code  # the first of the events that happened
            event, event_time = _EVENT_NAMES[code], float(t + frac * h)
            if kind_out[gi + 1] and grid[gi + 1] - event_time <= 1e-13 * max(1.0, event_time):
                _emit(rows, grid[gi + 1], z_new, u_hold, d_now)  # an output point at the event (right-closed)
            break
        z = z_new
    return _trajectory(loop, rows, event, event_time, n_calls, prepared, log)


def _prepare(ctrl, z_measured: np.ndarray, r: float) -> dict | None:
    """The solver's initialisation before the loop starts (not a sample), for a controller that has one."""
    if not hasattr(ctrl, "prepare"):
        return None
    w = time.perf_counter()
    res = ctrl.prepare(z_measured, r)
    return {"status": str(res.status), "time_s": time.perf_counter() - w, "iterations": res.iterations}


def _trajectory(loop: Loop, rows, event, event_time, n_calls: int, prepared, log) -> SampledTrajectory:
    """The run's output rows and the controller's record as a :class:`SampledTrajectory`."""
    ctrl = loop.controller
    T, Z, U, D = rows
    return SampledTrajectory(
        loop=loop,
        t=np.array(T),
        z=np.array(Z).reshape(-1, 4),
        xc=np.zeros((len(T), 0)),
        u=np.array(U),
        d=np.array(D),
        event=event,
        event_time=event_time,
        n_steps=n_calls,
        n_rhs=0,
        switch_time=getattr(ctrl, "handover_time", None),  # a tracker's hand-over to the upright LQR
        switch_state=getattr(ctrl, "handover_state", None),
        prepared=prepared,
        **log.columns(),
    )


def _check(loop: Loop, duration: float, output_dt: float) -> None:
    """The run's arguments against its loop: one-line errors."""
    for name, v in (("duration", duration), ("output_dt", output_dt)):
        if not (math.isfinite(v) and v > 0):
            raise ModelError(f"{name} must be a finite number > 0, got {v!r}")
    Ts, ctrl = loop.sample_time, loop.controller
    if Ts is None or not np.isclose(Ts, ctrl.Ts, rtol=1e-12, atol=0.0):
        raise ModelError(f"the loop's sample time ({Ts}) must be the controller's Ts = {ctrl.Ts:g} s")
    if duration / output_dt > MAX_POINTS or duration / Ts > MAX_POINTS:
        raise ModelError(f"too many output points or samples (more than {MAX_POINTS:.0e}); use a larger step")
    if loop.swing_up is not None:
        raise ModelError("the energy swing-up runs in the compiled engine with an LTI catching controller")


def _instants(duration: float, output_dt: float, Ts: float, n_samples: int, bp_t: np.ndarray):
    """Every instant where something happens (output points, samples, disturbance and reference
    breakpoints, the end), merged within a relative 1e-12, with which of them are samples and
    which output points."""
    tol = 1e-12 * max(1.0, duration)
    t_out = np.arange(int(math.floor(duration / output_dt + 1e-9)) + 1) * output_dt
    t_samp = np.arange(n_samples) * Ts
    grid = np.unique(np.concatenate([t_out, t_samp, bp_t[(bp_t > 0) & (bp_t < duration)], [duration]]))
    grid = grid[np.concatenate([[True], np.diff(grid) > tol])]
    kind_sample = np.zeros(grid.size, bool)
    kind_out = np.zeros(grid.size, bool)
    kind_sample[np.minimum(np.searchsorted(grid, t_samp - tol), grid.size - 1)] = True
    kind_out[np.minimum(np.searchsorted(grid, t_out - tol), grid.size - 1)] = True
    return grid, kind_sample, kind_out


def _emit(rows, t, z, u, d) -> None:
    """Append one output row (t [s], z, the held command, the disturbance force [N])."""
    for col, v in zip(rows, (float(t), z.copy(), u, d)):
        col.append(v)


class _SampleLog:
    """The controller's record, one entry per sample: the SampledTrajectory's solver columns."""

    def __init__(self):
        self.t, self.u, self.status, self.solve, self.wall, self.slack, self.iters = [], [], [], [], [], [], []

    def add(self, t: float, u: float, res, wall: float) -> None:
        self.t.append(t)
        self.u.append(u)
        self.status.append(str(res.status))
        self.solve.append(float(res.solve_time))
        self.wall.append(wall)
        self.slack.append(float(getattr(res, "max_slack", math.nan)))
        self.iters.append(int(getattr(res, "iterations", -1)))

    def columns(self) -> dict:
        return dict(sample_t=np.array(self.t), sample_u=np.array(self.u), status=tuple(self.status),
                    solve_time=np.array(self.solve), step_time=np.array(self.wall),
                    max_slack=np.array(self.slack), iterations=np.array(self.iters, dtype=int))  # fmt: skip


__all__ = ["SampledTrajectory", "simulate_sampled", "STATES"]
