"""Constrained and optimal control compared (issue 15): swing-up by energy
control vs NMPC vs trajectory optimisation + TVLQR, the region of attraction
of LQR vs linear MPC under a force and a track limit, the constraint trace and
the solve times.

Every run is a shipped scenario (``swing-up``, ``nmpc-swing-up``,
``trajopt-swing-up``, ``mpc-constrained``) or that scenario's loop with the
plant's masses scaled (the controller keeps its nominal design), so the
numbers here are the ones ``invpend simulate`` gives.  ``invpend mpc-study``
writes the tables and figures.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..design import controllers
from ..design.lqr import lqr
from ..design.mpc import linear_mpc
from ..models.linear import linearize
from ..sim.loop import caught, simulate
from ..sim.settings import STATES

SWING_UP = {"energy + LQR": "swing-up", "NMPC": "nmpc-swing-up", "trajopt + TVLQR": "trajopt-swing-up"}
MASS_SCALES = (0.8, 1.0, 1.2)


@dataclasses.dataclass(frozen=True)
class SwingUpComparison:
    """The three swing-ups compared: nominal runs and, per mass scale, caught or not.

    Parameters
    ----------
    runs : dict of str to Trajectory
        The nominal run of each method.
    table : dict of str to dict
        Per method: time to upright [s], peak force [N], cart excursion [m], control energy
        [N^2 s], and per mass scale whether it was caught and when.
    """

    runs: dict  # method -> nominal Trajectory
    table: dict  # method -> metrics (nominal) and per mass scale {"caught", "time_to_upright"}


def swing_up_report(tr) -> dict:
    """The runner's swing-up report of a run (time to upright [s], peak force [N], ...).

    Parameters
    ----------
    tr : invpend.sim.trajectory.Trajectory
        A swing-up run.

    Returns
    -------
    dict
        :func:`invpend.app.runner.swing_up_report`'s report.
    """
    from ..app import runner

    return runner.swing_up_report(tr)


def swing_up_run(name: str, scale: float = 1.0):
    """A shipped swing-up scenario's run, as ``invpend simulate`` makes it, on its plant with the
    cart and pendulum masses (and the pendulum's inertia) scaled by ``scale``.

    Parameters
    ----------
    name : str
        The scenario.
    scale : float
        Factor on M, m and I (1: the nominal plant).

    Returns
    -------
    Trajectory
        The run (the scenario's duration and output step).
    """
    from ..app import scenarios

    sc = scenarios.load(name)
    p = sc.loop.params
    loop = sc.loop if scale == 1.0 else sc.loop.replace(params=p.replace(M=p.M * scale, m=p.m * scale, I=p.I * scale))
    return simulate(loop, sc.z0, duration=sc.duration, output_dt=sc.output_dt)


def _metrics(tr) -> dict:
    """The table's row for one run: the runner's swing-up report (``invpend simulate``'s numbers)."""
    report = swing_up_report(tr)
    return {
        "time_to_upright_s": report["swing_up_time"],
        # the largest force, the catching LQR's first at the hand-over included (Trajectory.max_abs_u)
        "peak_force_N": report["peak_force"],
        "cart_excursion_m": float(np.max(np.abs(tr.z[:, 2]))),
        "control_energy_N2s": float(np.trapezoid(tr.u**2, tr.t)),
        "event": tr.event,
    }


def swing_up_comparison(scales=MASS_SCALES) -> SwingUpComparison:
    """The three swing-ups on the nominal plant and with cart and pendulum masses (and the
    pendulum's inertia) scaled by each of ``scales``.

    Parameters
    ----------
    scales : sequence of float
        Factors on M, m and I (1 is the nominal plant).

    Returns
    -------
    SwingUpComparison
        The runs and the table.
    """
    runs, table = {}, {}
    for method, name in SWING_UP.items():
        row: dict = {"scenario": name}
        for s in scales:
            tr = swing_up_run(name, s)
            if s == 1.0:
                runs[method] = tr
                row |= _metrics(tr)
            up = swing_up_report(tr)["swing_up_time"]
            row[f"mass x{s:g}"] = {"caught": up is not None, "time_to_upright_s": up}
        table[method] = row
    return SwingUpComparison(runs, table)


@dataclasses.dataclass(frozen=True)
class ROAComparison:
    """Caught or not from rest on a grid of initial angles and cart positions, per controller.

    Parameters
    ----------
    theta0 : ndarray
        Initial angles [rad].
    x0 : ndarray
        Initial cart positions [m].
    caught : dict of str to ndarray of bool
        Per controller, shape (len(x0), len(theta0)).
    u_max : float
        The force limit [N].
    x_limit : float
        The track limit [m].
    """

    theta0: np.ndarray
    x0: np.ndarray
    caught: dict  # name -> bool array (len(x0), len(theta0))
    u_max: float
    x_limit: float


def roa_comparison(theta0=None, x0=None, *, duration: float = 3.0) -> ROAComparison:
    """Caught or not from rest at (theta0, x0) for the saturated LQR, the linear MPC of
    ``mpc-constrained`` (same Q, R; 5 N; +-0.3 m track; horizon 0.2 s) and the same MPC with a
    0.6 s horizon (N = 30 at 20 ms), on the nonlinear plant.

    Parameters
    ----------
    theta0 : array_like, optional
        Initial angles [rad]; a default grid when None.
    x0 : array_like, optional
        Initial cart positions [m]; a default grid when None.
    duration : float
        Simulated time of each run [s].

    Returns
    -------
    ROAComparison
        The grid and the outcomes.
    """
    from ..app import scenarios

    sc = scenarios.load("mpc-constrained")
    c = _mpc_settings(sc)
    K = lqr(linearize(sc.design_params), Q=np.asarray(c["Q"]), R=[[c["R"]]]).K

    longer = linear_mpc(
        linearize(sc.design_params), 0.02, N=30, Q=np.asarray(c["Q"]), R=[[c["R"]]], u_max=c["u_max"], x_max=c["x_max"]
    )
    loops = {
        "LQR (saturated)": sc.loop.replace(controller=controllers.state_feedback(K, STATES), sample_time=None),
        f"linear MPC (N = {c['horizon']}, Ts = {c['Ts'] * 1e3:g} ms)": sc.loop,
        "linear MPC (N = 30, Ts = 20 ms)": sc.loop.replace(controller=longer, sample_time=0.02),
    }
    theta0 = np.linspace(-0.3, 0.3, 13) if theta0 is None else np.asarray(theta0)
    x0 = np.linspace(-0.25, 0.25, 11) if x0 is None else np.asarray(x0)
    out = {}
    for name, loop in loops.items():
        grid = np.zeros((x0.size, theta0.size), bool)
        for i, x in enumerate(x0):
            for j, th in enumerate(theta0):
                tr = simulate(loop, [th, 0.0, x, 0.0], duration=duration, output_dt=0.01)
                grid[i, j] = caught(tr, tol=0.05, cart_tol=0.1)
        out[name] = grid
    return ROAComparison(theta0, x0, out, sc.loop.u_max, sc.loop.x_limit)


def constrained_runs():
    """``mpc-constrained`` and the saturated LQR (same Q, R) from the same start: the constraint trace."""
    from ..app import scenarios

    sc = scenarios.load("mpc-constrained")
    c = _mpc_settings(sc)
    K = lqr(linearize(sc.design_params), Q=np.asarray(c["Q"]), R=[[c["R"]]]).K
    kw = dict(duration=sc.duration, output_dt=sc.output_dt)
    mpc = simulate(sc.loop, sc.z0, **kw)
    lq = simulate(sc.loop.replace(controller=controllers.state_feedback(K, STATES), sample_time=None), sc.z0, **kw)
    return {"linear MPC": mpc, "LQR (saturated)": lq}


def _mpc_settings(sc) -> dict:
    """The linear MPC scenario's weights, limits, horizon and Ts, from its spec and design record."""
    c, d = sc.spec.controller, sc.design
    x_max = c.x_max if c.x_max is not None else sc.spec.x_limit()
    return {"Q": d.Q, "R": d.R, "u_max": sc.loop.u_max, "x_max": x_max, "horizon": c.horizon, "Ts": d.Ts}


def markdown_table(cmp: SwingUpComparison) -> str:
    """The swing-up comparison as a Markdown table (times [s], force [N], excursion [m], energy [N^2 s]).

    Parameters
    ----------
    cmp : SwingUpComparison
        The comparison.

    Returns
    -------
    str
        The table.
    """

    def fmt(v, spec=".3g"):
        return "-" if v is None else format(v, spec)

    scales = [k for k in next(iter(cmp.table.values())) if k.startswith("mass x")]
    head = ["method", "time to upright [s]", "peak force [N]", "cart excursion [m]", "control energy [N² s]"]
    head += [f"{k} caught (time)" for k in scales]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for method, r in cmp.table.items():
        cells = [
            method,
            fmt(r["time_to_upright_s"]),
            fmt(r["peak_force_N"]),
            fmt(r["cart_excursion_m"]),
            fmt(r["control_energy_N2s"]),
        ]
        for k in scales:
            m = r[k]
            cells.append(
                ("yes" if m["caught"] else "no") + (f" ({m['time_to_upright_s']:.2f} s)" if m["caught"] else "")
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def roa_summary(roa: ROAComparison) -> dict:
    """The region-of-attraction comparison as JSON-ready numbers.

    Parameters
    ----------
    roa : ROAComparison
        The comparison.

    Returns
    -------
    dict
        The grid [rad, m], the limits [N, m], each controller's caught fraction and the starts only
        it catches.
    """
    return {
        "grid": {"theta0_rad": roa.theta0.tolist(), "x0_m": roa.x0.tolist(), "from_rest": True},
        "limits": {"force_N": roa.u_max, "track_m": roa.x_limit},
        "caught_fraction": {k: float(v.mean()) for k, v in roa.caught.items()},
        "caught_by_one_only": {
            k: int(np.sum(v & ~np.logical_or.reduce([w for n, w in roa.caught.items() if n != k])))
            for k, v in roa.caught.items()
        },
    }


def solve_time_summary(trajectories: dict) -> dict:
    """Per controller: median, 95th percentile and largest compute time per sample [s], against Ts.

    Parameters
    ----------
    trajectories : dict
        Sampled-loop trajectories (with ``step_time``) by controller name.

    Returns
    -------
    dict
        The statistics [s] and how many samples took longer than the sample time.
    """
    out = {}
    for name, tr in trajectories.items():
        st = tr.step_time
        out[name] = {
            "samples": int(st.size),
            "sample_time_s": tr.loop.sample_time,
            "median_s": float(np.median(st)),
            "p95_s": float(np.quantile(st, 0.95)),
            "max_s": float(np.max(st)),
            "over_sample_time": int(np.sum(st > tr.loop.sample_time)),
        }
    return out


def nan_to_none(obj):
    """``obj`` with every non-finite float in nested dicts and lists replaced by None (for strict JSON).

    Parameters
    ----------
    obj : object
        Nested dicts, lists and numbers.

    Returns
    -------
    object
        The copy.
    """
    if isinstance(obj, dict):
        return {k: nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [nan_to_none(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
