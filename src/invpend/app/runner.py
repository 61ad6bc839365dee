"""A scenario run end to end: simulation, linear comparison, metrics, summary.

``invpend simulate`` prints and saves this; the report reuses it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..analysis import response_metrics
from ..design import digital
from ..design.build import build
from ..sim.loop import largest_caught_angle, linearized, simulate
from ..sim.settings import STATES
from ..sim.trajectory import Trajectory
from .scenarios import Scenario


@dataclasses.dataclass(frozen=True)
class TrackingStudy:
    """The same LQR tracking a cart-position step by each method.

    Parameters
    ----------
    runs : dict of str to Trajectory
        The run of each method (``none``, ``nbar``, ``integral``).
    reference : float
        The cart-position step [m].
    table : dict of str to dict
        Per method: which way the cart first moves, the final x [m] and the steady-state error [m].
    """

    runs: dict  # method -> Trajectory
    reference: float
    table: dict  # method -> {"first_move": ..., "final_x": ..., "steady_state_error": ...}


@dataclasses.dataclass(frozen=True)
class SampleTimeStudy:
    """How the emulated LQR degrades as the sample time grows.

    Parameters
    ----------
    max_sample_time : float
        The smallest Ts at which the sampled-data loop is unstable [s].
    delay : bool
        With one sample of computation delay.
    sample_times : ndarray
        The sample times simulated [s].
    radius : ndarray
        Spectral radius of the sampled-data loop at each.
    settling : ndarray
        Settling time of theta at each [s] (NaN: not settled).
    cost : ndarray
        The LQR cost integral of z'Qz + u'Ru of each run (NaN where it did not complete).
    """

    max_sample_time: float
    delay: bool
    sample_times: np.ndarray
    radius: np.ndarray
    settling: np.ndarray
    cost: np.ndarray


@dataclasses.dataclass(frozen=True)
class Run:
    """A finished scenario run: the trajectory and whatever the scenario's analysis asked for.

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The scenario that ran.
    trajectory : Trajectory
        The simulated closed loop.
    linear : Trajectory or None
        The same loop around the linearised plant (``analysis.compare_linear``).
    max_caught_angle : float or None
        The largest initial angle caught from rest [rad] (``analysis.max_caught_angle``).
    caught_pair : tuple of Trajectory, optional
        Runs just inside and just outside that angle.
    tracking : TrackingStudy, optional
        The tracking comparison (``analysis.tracking_comparison``).
    sample_time : SampleTimeStudy, optional
        The sample-time study (``analysis.max_sample_time``): the critical sample time [s] and the
        performance as Ts grows.
    """

    scenario: Scenario
    trajectory: Trajectory
    linear: Trajectory | None
    max_caught_angle: float | None
    #: runs just inside and just outside the largest caught angle
    caught_pair: tuple[Trajectory, Trajectory] | None = None
    tracking: TrackingStudy | None = None
    sample_time: SampleTimeStudy | None = None

    def metrics(self) -> dict:
        """Step/impulse metrics of each state (times [s], overshoot [%]); the cart's against its final reference."""
        tr = self.trajectory
        r_final = tr.loop.final_reference()
        out = {}
        for name in STATES:
            target = r_final if name == "x" else 0.0
            settled = None if tr.event is not None else target
            col = "theta_wrapped" if name == "theta" and swings_up(tr.loop) else name
            m = response_metrics(
                tr.t, tr.column(col), kind="step" if target != 0.0 else "impulse", steady_state=settled
            )
            out[name] = m.as_dict()
        return out

    def scenario_echo(self) -> dict:
        """The scenario as understood: the spec with every default filled in, and the plant's parameters."""
        out = self.scenario.spec.model_dump(mode="json")
        out["plant"]["parameters"] = self.scenario.loop.params.as_dict()
        return out

    def summary(self) -> dict:
        """``summary.json``: the scenario echo, the design record, events, final state, peaks, metrics, studies."""
        tr = self.trajectory
        th_col = "theta_wrapped" if swings_up(tr.loop) else "theta"
        out = {
            "scenario": self.scenario_echo(),
            "design": self.scenario.design.as_dict(),
            "events": [] if tr.event is None else [{"event": tr.event, "time": tr.event_time}],
            "completed": tr.event is None,
            "final_time": float(tr.t[-1]) if tr.t.size else 0.0,
            "final_state": tr.final_state,
            "max_abs_u": tr.max_abs_u,
            "max_abs_theta": float(np.max(np.abs(tr.column(th_col)))) if tr.t.size else 0.0,
            "max_abs_x": float(np.max(np.abs(tr.column("x")))) if tr.t.size else 0.0,
            "metrics": self.metrics(),
            "integration": {"steps": tr.n_steps, "rhs_evaluations": tr.n_rhs},
        }
        if tr.loop.motor is not None:  # u is the motor voltage; what the cart feels is the motor's force
            m = tr.loop.motor
            out["input_unit"] = "V"
            out["voltage_limit"] = None if not np.isfinite(tr.loop.u_max) else tr.loop.u_max
            out["motor"] = m.as_dict() | {
                "force_gain_N_per_V": m.force_gain,
                "damping_N_s_per_m": m.damping,
                "max_abs_motor_force": float(np.max(np.abs(tr.column("F") - tr.d))) if tr.t.size else 0.0,
            }
        if hasattr(tr, "solver_report"):  # a Python-sampled controller (MPC): its solver per sample
            out["integration"] = {"stepper_calls": tr.n_steps}
            out["solver"] = tr.solver_report()
        if self.linear is not None:
            n = min(len(tr.t), len(self.linear.t))
            out["linear_comparison"] = {
                "max_abs_theta_difference": float(np.max(np.abs(tr.z[:n, 0] - self.linear.z[:n, 0]))) if n else None,
                "max_abs_x_difference": float(np.max(np.abs(tr.z[:n, 2] - self.linear.z[:n, 2]))) if n else None,
                "linear_event": self.linear.event,
            }
        if self.max_caught_angle is not None:
            out["max_caught_angle"] = self.max_caught_angle
        if swings_up(tr.loop):
            out["swing_up"] = swing_up_report(tr)
        if self.tracking is not None:
            out["tracking_comparison"] = {"reference": self.tracking.reference, "methods": self.tracking.table}
        if self.sample_time is not None:
            st = self.sample_time
            out["max_sample_time"] = {
                "seconds": st.max_sample_time,
                "one_sample_delay": st.delay,
                "definition": "smallest Ts at which the sampled-data loop with the emulated continuous K is unstable",
                "performance": [
                    {
                        "Ts": float(t),
                        "spectral_radius": float(r),
                        "theta_settling_time": None if not np.isfinite(s) else float(s),
                        "cost": None if not np.isfinite(c) else float(c),
                    }
                    for t, r, s, c in zip(st.sample_times, st.radius, st.settling, st.cost)
                ],
            }
        return out

    def csv(self) -> str:
        """``trajectory.csv``: t [s], the states [rad, rad/s, m, m/s], controller states, u and d [N]."""
        tr = self.trajectory
        names = [*STATES, *tr.loop.controller.state_names] if tr.xc.shape[1] else list(STATES)
        header = ",".join(["t", *names, "u", "d"])
        cols = [tr.t, *tr.z.T, *tr.xc.T, tr.u, tr.d]
        data = np.column_stack(cols) if tr.t.size else np.zeros((0, len(cols)))
        row = ",".join(["{:.10g}"] * len(cols)).format  # Python floats: twice as fast as numpy's scalars
        lines = [header] + [row(*values) for values in data.tolist()]
        return "\n".join(lines) + "\n"


UPRIGHT_BAND = 0.05  # rad


def swings_up(loop) -> bool:
    """The loop swings the pendulum up (energy swing-up, NMPC, trajectory + TVLQR): angles are judged wrapped.

    Parameters
    ----------
    loop : invpend.sim.blocks.Loop
        The loop.

    Returns
    -------
    bool
        Whether it swings up.
    """
    return loop.swing_up is not None or getattr(loop.controller, "swings_up", False)


def swing_up_report(tr: Trajectory) -> dict:
    """Swing-up time (from then on within 0.05 rad of upright), hand-over time
    and state, peak force and peak cart excursion.

    Parameters
    ----------
    tr : Trajectory
        A swing-up run.

    Returns
    -------
    dict
        Times [s], the hand-over state [rad, rad/s, m, m/s], the peak input (``peak_force`` [N], or
        ``peak_voltage`` [V] on the motor plant, with its limit) and cart excursion [m].
    """
    th = tr.column("theta_wrapped")
    outside = np.flatnonzero(np.abs(th) >= UPRIGHT_BAND)
    upright = None
    if tr.event is None and outside.size and outside[-1] < len(th) - 1:
        upright = float(tr.t[outside[-1] + 1])
    elif tr.event is None and not outside.size:
        upright = 0.0
    handover = None
    volts = tr.loop.motor is not None
    if tr.switch_time is not None:
        z = tr.switch_state
        handover = {
            "time": tr.switch_time,
            "theta": float(np.arctan2(np.sin(z[0]), np.cos(z[0]))),
            "theta_dot": float(z[1]),
            "x": float(z[2]),
            "x_dot": float(z[3]),
        }
    return {
        "swing_up_time": upright,
        "upright_band_rad": UPRIGHT_BAND,
        "handover": handover,
        # the plant's input: a force [N], or the motor plant's voltage [V] (named so, as the summary's limit)
        ("peak_voltage" if volts else "peak_force"): tr.max_abs_u,
        ("voltage_limit" if volts else "force_limit"): None if not np.isfinite(tr.loop.u_max) else tr.loop.u_max,
        "peak_cart_excursion": float(np.max(np.abs(tr.z[:, 2]))),
        "track_limit": None if not np.isfinite(tr.loop.x_limit) else tr.loop.x_limit,
        "stayed_on_track": tr.event != "left the track",
    }


def run(scenario: Scenario, *, duration: float | None = None) -> Run:
    """Simulate a scenario (optionally shortened to ``duration``).

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The scenario.
    duration : float, optional
        Simulate at most this long [s] (the tests shorten long scenarios).

    Returns
    -------
    Run
        The run and the studies its analysis asks for.
    """
    T = scenario.duration if duration is None else min(duration, scenario.duration)
    kw = dict(duration=T, output_dt=scenario.output_dt, rtol=scenario.rtol, atol=scenario.atol)
    tr = simulate(scenario.loop, scenario.z0, **kw)
    lin = None
    if scenario.analysis.compare_linear and scenario.loop.plant == "nonlinear" and not swings_up(scenario.loop):
        lin = simulate(linearized(scenario.loop), scenario.z0, **kw)
    angle = pair = None
    if scenario.analysis.max_caught_angle:
        angle = largest_caught_angle(scenario.loop, duration=T, rtol=1e-8, atol=1e-10)
        eps = 5e-3
        pair = tuple(simulate(scenario.loop, [a, 0, 0, 0], **kw) for a in (max(angle - eps, 0.0), angle + eps))
    track = tracking_study(scenario, T) if scenario.analysis.tracking_comparison else None
    ts = sample_time_study(scenario, T) if scenario.analysis.max_sample_time else None
    return Run(scenario, tr, lin, angle, pair, track, ts)


def with_controller(spec, **changes):
    """The same scenario spec with some controller keys changed (not validated again: for
    variants of a design that was).

    Parameters
    ----------
    spec : ScenarioSpec
        A validated scenario spec.
    **changes : object
        Controller keys and their new values.

    Returns
    -------
    ScenarioSpec
        The copy.
    """
    return spec.model_copy(update={"controller": spec.controller.model_copy(update=changes)})


def first_move(t: np.ndarray, x: np.ndarray, t_step: float, direction: float, tol: float = 1e-4) -> str:
    """Which way the cart goes first after the reference step: "towards" or "away".

    Parameters
    ----------
    t : ndarray
        Times [s].
    x : ndarray
        Cart position [m] on ``t``.
    t_step : float
        When the reference steps [s].
    direction : float
        The sign of the step.
    tol : float
        Movement smaller than this is no movement [m].

    Returns
    -------
    str
        ``"towards"``, ``"away"`` or ``"does not move"``.
    """
    i = int(np.searchsorted(t, t_step))
    if i >= len(t):  # the run ended (or stopped) before the step
        return "does not move"
    after = np.flatnonzero((t >= t_step) & (np.abs(x - x[i]) > tol))
    if after.size == 0:
        return "does not move"
    dx = x[after[0]] - x[i]
    return "towards the target" if dx * direction > 0 else "away from the target"


def tracking_study(scenario: Scenario, T: float) -> TrackingStudy:
    """Run the scenario's LQR, as a continuous full-state design, with no tracking (the seed's
    u = -K x + r), Nbar and integral action: three designs of the same spec with another tracking.

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The scenario.
    T : float
        Simulated time of each run [s].

    Returns
    -------
    TrackingStudy
        The three runs and their table.
    """
    r_final = scenario.loop.final_reference()
    steps = [t for t, v in scenario.loop.reference if v != 0.0]
    t_step = min(steps) if steps else 0.0
    methods = {
        "none (u = -K z + r, as seed 001)": "none",
        "precompensator Nbar": "nbar",
        "integral action (augmented LQR)": "integral",
    }
    ctrls = {name: build(with_controller(scenario.spec, tracking=how, discrete=False, observer=None))[0]
             for name, how in methods.items()}  # fmt: skip
    runs, table = {}, {}
    for name, ctrl in ctrls.items():
        tr = simulate(
            scenario.loop.replace(controller=ctrl),
            scenario.z0,
            duration=T,
            output_dt=scenario.output_dt,
            rtol=scenario.rtol,
            atol=scenario.atol,
        )
        runs[name] = tr
        x = tr.column("x")
        table[name] = {
            "first_move": first_move(tr.t, x, t_step, np.sign(r_final) or 1.0),
            "final_x": float(x[-1]),
            "steady_state_error": float(r_final - x[-1]),
            "upright": bool(tr.event is None and abs(tr.z[-1, 0]) < 1e-2),
        }
    return TrackingStudy(runs, r_final, table)


def sample_time_study(scenario: Scenario, T: float, n: int = 12) -> SampleTimeStudy:
    """Largest stabilising Ts for the emulated K, and performance on the nonlinear plant as Ts grows.

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The scenario.
    T : float
        Simulated time of each run [s].
    n : int
        How many sample times to simulate, up to 0.98 times the largest.

    Returns
    -------
    SampleTimeStudy
        The critical Ts and the performance at each Ts.
    """
    d = scenario.design  # a continuous full-state LQR (the spec checks it)
    design, Q, R, K = d.plant, d.Q, d.R, d.K.reshape(1, -1)
    delay = scenario.loop.delay
    ts_max = digital.max_sample_time(design, K, delay=delay)
    grid = np.linspace(0.002, 0.98 * ts_max, n)
    radius, settling, cost = [], [], []
    for Ts in grid:
        radius.append(digital.sampled_radius(design, K, Ts, delay=delay))
        tr = simulate(
            scenario.loop.replace(sample_time=float(Ts)), scenario.z0, duration=T, output_dt=scenario.output_dt
        )
        if tr.event is not None:
            settling.append(np.nan)
            cost.append(np.nan)
            continue
        m = response_metrics(tr.t, tr.column("theta"), kind="impulse", steady_state=0.0)
        settling.append(np.nan if m.settling_time is None else m.settling_time)
        integrand = np.einsum("ij,jk,ik->i", tr.z, Q, tr.z) + R * tr.u**2
        cost.append(float(np.trapezoid(integrand, tr.t)))
    return SampleTimeStudy(ts_max, delay, grid, np.array(radius), np.array(settling), np.array(cost))


def describe_controller(summary: dict) -> str:
    """The controller as the spec gives it, with the gains the design found.

    Parameters
    ----------
    summary : dict
        A run's summary (:meth:`Run.summary`).

    Returns
    -------
    str
        ``"type=lqr, r=0.1, ..., K=[...]"``.
    """
    c, d = summary["scenario"]["controller"], summary["design"]
    parts = [f"type={c['type']}"]
    parts += [f"{k}={_g6(v)}" for k, v in c.items() if v is not None and k not in ("type", "design")]
    parts += [f"{k}={_g6(d[k])}" for k in ("label", "K", "nbar", "ki", "L", "Ts") if k in d]
    return ", ".join(parts)


def _g6(v):
    """A value as printed: numbers (in lists too) to 6 significant digits."""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_g6(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}={_g6(x)}" for k, x in v.items()) + "}"
    return str(v)


def swing_up_lines(su: dict, controller_kind: str = "") -> list[str]:
    """The summary's "swing_up" report in words (``invpend simulate`` and the studio print these lines).

    Parameters
    ----------
    su : dict
        The summary's ``"swing_up"`` entry (times [s], peak input: ``peak_force`` [N], or
        ``peak_voltage`` [V] on the motor plant, cart excursion [m], hand-over state).
    controller_kind : str
        The loop's controller kind (``"nmpc"`` balances without a hand-over).

    Returns
    -------
    list of str
        The lines, without newlines.
    """
    ho = su["handover"]
    up = "never" if su["swing_up_time"] is None else f"{su['swing_up_time']:.3f} s"
    peak = (
        f"peak voltage {su['peak_voltage']:.3g} V (limit {su['voltage_limit']} V), "
        if "peak_voltage" in su
        else f"peak force {su['peak_force']:.3g} N (limit {su['force_limit']}), "
    )
    lines = [
        f"swing-up: upright (within {su['upright_band_rad']} rad for good) at {up}; "
        + peak
        + f"peak cart excursion {su['peak_cart_excursion']:.3g} m (track ±{su['track_limit']})"
    ]
    if ho:
        lines.append(
            f"hand-over to LQR at t = {ho['time']:.4f} s: theta={ho['theta']:.4f}, "
            f"theta_dot={ho['theta_dot']:.4f}, x={ho['x']:.4f}, x_dot={ho['x_dot']:.4f}"
        )
    elif controller_kind == "nmpc":
        lines.append("no hand-over: the NMPC swings up and balances")
    else:
        lines.append("no hand-over: the pendulum never reached the catching region")
    return lines


def solver_lines(sv: dict) -> list[str]:
    """The summary's "solver" report (an optimising controller's status counts and times) in words.

    Parameters
    ----------
    sv : dict
        The summary's ``"solver"`` entry: status counts, solve and step times [s], sample time [s].

    Returns
    -------
    list of str
        The lines, without newlines.
    """
    st, wt = sv["solve_time_s"], sv["step_time_s"]
    status = ", ".join(f"{k}: {v}" for k, v in sv["status"].items())
    lines = [f"solver: {sv['samples']} samples ({status})"]
    if st is not None:
        lines.append(
            f"  solve time median {st['median'] * 1e3:.3g} ms, p95 {st['p95'] * 1e3:.3g} ms, max "
            f"{st['max'] * 1e3:.3g} ms; whole step max {wt['max'] * 1e3:.3g} ms "
            f"({'within' if sv['real_time'] else 'NOT within'} Ts = {sv['sample_time'] * 1e3:g} ms)"
        )
    if sv["max_slack"] is not None:
        lines.append(f"  largest soft-constraint slack in a plan: {sv['max_slack']:.3g}")
    return lines


def format_summary(result: Run, summary: dict | None = None) -> str:
    """The readable summary ``invpend simulate`` prints (of ``summary`` if already computed).

    Parameters
    ----------
    result : Run
        The run.
    summary : dict, optional
        Its summary, if already computed.

    Returns
    -------
    str
        The text.
    """
    sc, tr = result.scenario, result.trajectory
    s = summary if summary is not None else result.summary()
    lines = [f"== scenario {sc.name} ==", sc.description, f"plant: {sc.loop.params.describe()} ({sc.loop.plant})"]
    if sc.loop.motor is not None:
        lim = s["voltage_limit"]
        lines.append(
            f"motor: {sc.loop.motor.describe()}; input V [V]" + (f", limit ±{lim:g} V" if lim is not None else "")
        )
    lines.append("controller: " + describe_controller(s))
    if tr.event is None:
        lines.append(f"completed {tr.t[-1]:g} s")
    else:
        lines.append(
            f"EVENT: the pendulum {tr.event} at t = {tr.event_time:.4f} s"
            if tr.event == "fell"
            else f"EVENT: {tr.event} at t = {tr.event_time:.4f} s"
        )
    fs = s["final_state"]
    lines.append("final state: " + ", ".join(f"{k}={v:.4g}" for k, v in fs.items()))
    lines.append(
        f"max |u| = {s['max_abs_u']:.4g} {s.get('input_unit', 'N')}, max |theta| = {s['max_abs_theta']:.4g} rad, "
        f"max |x| = {s['max_abs_x']:.4g} m"
    )
    for name, m in s["metrics"].items():
        st = "-" if m["settling_time"] is None else f"{m['settling_time']:.4g} s"
        lines.append(f"  {name:<10} |peak| {m['peak']:.4g} at {m['peak_time']:.4g} s, settling (2 %) {st}")
    if "linear_comparison" in s:
        lc = s["linear_comparison"]
        lines.append(
            f"linear vs nonlinear: largest |theta| difference {lc['max_abs_theta_difference']:.3g} rad, "
            f"|x| difference {lc['max_abs_x_difference']:.3g} m"
        )
    if "max_caught_angle" in s:
        lines.append(
            f"largest initial angle still caught (from rest): {s['max_caught_angle']:.4f} rad "
            f"({s['max_caught_angle'] * 57.29578:.2f} deg)"
        )
    if "swing_up" in s:
        lines += swing_up_lines(s["swing_up"], sc.loop.controller.kind)
    if "tracking_comparison" in s:
        tc = s["tracking_comparison"]
        lines.append(f"tracking a cart step to {tc['reference']:g} m:")
        for name, row in tc["methods"].items():
            lines.append(
                f"  {name:<36} cart first moves {row['first_move']}, final x = {row['final_x']:.4g} m, "
                f"steady-state error {row['steady_state_error']:.3g} m"
            )
    if "max_sample_time" in s:
        ms = s["max_sample_time"]
        lines.append(
            f"largest stabilising sample time for the emulated K: {ms['seconds'] * 1000:.2f} ms"
            + (" (with one sample of delay)" if ms["one_sample_delay"] else "")
        )
    if "solver" in s:
        lines += solver_lines(s["solver"])
        lines.append(f"integration: {tr.n_steps} plant-stepper calls")
    else:
        lines.append(f"integration: {tr.n_steps} steps, {tr.n_rhs} right-hand-side evaluations")
    return "\n".join(lines)
