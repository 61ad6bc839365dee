"""Figures of simulated trajectories."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from ..conventions import UNITS
from .responses import _label

if TYPE_CHECKING:  # the figure process draws trajectories without importing the engine (numba)
    from ..sim.trajectory import Trajectory


def _label_room(axis) -> float:
    """Width [in] of an axis's tick labels and label: 0.09 in a character at matplotlib's default
    10 pt (a digit is 0.088 in), plus the ticks, the pads and the rotated label."""
    labels = axis.major.formatter.format_ticks(axis.get_majorticklocs())
    return 0.45 + 0.09 * max((len(s) for s in labels), default=1)


def _stack(fig, axes, title: str, *, gap: float, right_axis=None) -> None:
    """Stacked panels placed with fixed margins [in] and ``gap`` [in] between them, and the title.

    Not constrained layout: it measures every text twice more and costs about a third of
    drawing the figure (benchmarks/bench_startup.py's command).  The left margin follows the
    longest tick label (and the right one a right-hand axis's), counted in characters.
    """
    w, h = fig.get_size_inches()
    left = max(_label_room(ax.yaxis) for ax in axes)
    right = 0.15 if right_axis is None else _label_room(right_axis.yaxis)
    top, bottom = 0.62, 0.48  # the title and the first panel's heading; the time axis
    height = (h - top - bottom - (len(axes) - 1) * gap) / len(axes)
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h, hspace=gap / height)
    fig.suptitle(title, y=1 - 0.08 / h, va="top")
    _fix_titles([*axes, *([right_axis] if right_axis is not None else [])])


def _fix_titles(axes) -> None:
    """Put the panels' headings where matplotlib's automatic placement puts them: just above each panel.

    The automatic placement lifts a heading over a y axis's offset text (a "1e-5" or "+1" above
    the tick labels) and lays the tick labels out once more to find out, a tenth of drawing the
    figure.  Without an offset text on any axis of the figure the headings stay where they are,
    so they are placed there at once; with one, matplotlib places them.
    """
    for ax in axes:
        formatter = ax.yaxis.get_major_formatter()
        formatter.format_ticks(ax.yaxis.get_majorticklocs())  # the ticks as drawn, in the final layout
        if formatter.get_offset():
            return
    for ax in axes:
        if ax.get_title():
            t = ax.title  # set_title resets size, weight and colour to matplotlib's defaults: keep the heading's
            ax.set_title(
                t.get_text(), y=1.0, fontsize=t.get_fontsize(), fontweight=t.get_fontweight(), color=t.get_color()
            )


def _occupied(ax, lo: float, hi: float) -> list[tuple[float, float]]:
    """The heights (axes fractions) the axes' curves cover between x = lo and x = hi (axes fractions)."""
    out = []
    to_axes = ax.transAxes.inverted()
    for line in ax.get_lines():
        xy = line.get_xydata()
        if len(xy) == 0:
            continue
        xy = (line.get_transform() + to_axes).transform(xy)
        x, y = xy[:, 0], xy[:, 1]
        ok = np.isfinite(x) & np.isfinite(y)
        x, y = x[ok], y[ok]
        if x.size == 0 or np.ptp(x) == 0 or np.any(np.diff(x) < 0):  # a vertical line, or not a curve in x
            continue
        if x[-1] < lo or x[0] > hi:
            continue
        inside = y[(x >= lo) & (x <= hi)]
        ends = np.interp([max(lo, x[0]), min(hi, x[-1])], x, y)
        ys = np.concatenate([inside, ends])
        out.append((float(ys.min()), float(ys.max())))
    return out


def _largest_gap(covered, height: float) -> tuple[float, float]:
    """The largest free stretch of [0, 1] (axes fractions) between ``covered`` intervals: (size, centre)."""
    edges = sorted((max(a, 0.0), min(b, 1.0)) for a, b in covered if b > 0.0 and a < 1.0)
    best, top = (0.0, 0.5), 0.02  # a margin off the frame
    for a, b in [*edges, (0.98, 1.0)]:
        if a - top > best[0]:
            best = (a - top, (a + top) / 2)
        top = max(top, b)
    return best if best[0] > 0 else (0.0, 0.5)


def _mark(ax, t: float, text: str, *, color: str, linestyle: str) -> None:
    """A vertical line at t and its label written across where no curve is drawn: beside the
    line if there is room there (right, then left), else as near to it as there is."""
    x0, x1 = ax.get_xlim()
    xf = (t - x0) / (x1 - x0)
    fig_w, fig_h = ax.figure.get_size_inches()
    box = ax.get_position()
    width = (0.062 * len(text) + 0.1) / (fig_w * box.width)  # 8 pt characters [in], and the padding
    height = 0.3 / (fig_h * box.height)  # 8 pt text and a clearance above and below
    pad = 0.008
    spots = []
    for shift in (0.0, 0.5, 1.0, 1.5, 2.0):  # label widths away from the line
        for side in (1, -1):
            near = xf + side * (pad + shift * width)
            lo, hi = (near, near + width) if side > 0 else (near - width, near)
            if lo >= 0.0 and hi <= 1.0:
                covered = _occupied(ax, lo, hi) + [
                    (b[2], b[3]) for b in getattr(ax, "_invpend_labels", []) if b[0] < hi and b[1] > lo
                ]
                spots.append((*_largest_gap(covered, height), side, lo, hi))
    fits = [s for s in spots if s[0] >= height]
    if fits:
        room, y, side, lo, hi = fits[0]
    elif spots:
        room, y, side, lo, hi = max(spots, key=lambda s: s[0])
    else:  # a label wider than the panel
        y, side, lo, hi = 0.9, 1 if xf < 0.5 else -1, xf, xf
    ax.axvline(t, color=color, linestyle=linestyle, linewidth=1)
    ax.annotate(
        text,
        xy=(lo if side > 0 else hi, y),
        xycoords="axes fraction",
        ha="left" if side > 0 else "right",
        va="center",
        fontsize=8,
        color=color,
        bbox={"boxstyle": "square,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.85},
    )
    ax._invpend_labels = [*getattr(ax, "_invpend_labels", []), (lo, hi, y - height / 2, y + height / 2)]


def _event(ax, traj: Trajectory) -> None:
    """Mark the hand-over (swing-up) and the event that stopped the run (after the layout: the
    labels are placed where the curves leave room)."""
    if traj.switch_time is not None:
        _mark(ax, traj.switch_time, f"hand-over to LQR at {traj.switch_time:.2f} s", color="tab:purple", linestyle="--")
    if traj.event is not None:
        _mark(ax, traj.event_time, f"{traj.event} at t = {traj.event_time:.3f} s", color="k", linestyle=":")


def trajectory_figure(traj: Trajectory, title: str) -> Figure:
    """The seed's layout (theta, theta_dot above; x, x_dot below) plus the force.

    Parameters
    ----------
    traj : invpend.sim.trajectory.Trajectory
        The simulated run.
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(3, 1, sharex=True)
    right = None
    for ax, names, styles, head in (
        (axes[0], ["theta", "theta_dot"], ["b-", "r--"], "Pendulum angle and angular velocity"),
        (axes[1], ["x", "x_dot"], ["g-", "m--"], "Cart position and velocity"),
    ):
        for name, style in zip(names, styles):
            ax.plot(traj.t, traj.column(name), style, linewidth=2, label=_label(name))
        ax.set_title(head + (" (θ unwrapped: 2π is upright too)" if traj.loop.swing_up and "theta" in names else ""))
        ax.set_ylabel(", ".join(_label(n) for n in names))
        ax.grid(True)
        ax.legend(loc="best")
    ax = axes[2]
    volts = traj.loop.motor is not None  # u is the motor voltage; d stays a force
    unit = "V" if volts else "N"
    ax.plot(traj.t, traj.u, "k-", linewidth=1.5, label=f"controller {'voltage' if volts else 'force'} u [{unit}]")
    d_peak = float(abs(traj.d).max()) if traj.d.size else 0.0
    u_peak = float(abs(traj.u).max()) if traj.u.size else 0.0
    if d_peak > 0 and (volts or d_peak > 3 * max(u_peak, 1e-12)):
        # a short hard push (1000 N for 1 ms) would flatten the controller's force: its own axis
        right = ax.twinx()
        right.plot(traj.t, traj.d, "c-", linewidth=1)
        right.set_ylabel("disturbance d [N]", color="c")
        right.tick_params(axis="y", colors="c")
        ax.plot([], [], "c-", linewidth=1, label=f"disturbance d [N] (right axis, peak {d_peak:.4g} N)")
    elif d_peak > 0:
        ax.plot(traj.t, traj.d, "c-", linewidth=1, label="disturbance d [N]")
    if traj.loop.u_max != float("inf"):
        for s in (1, -1):
            ax.axhline(s * traj.loop.u_max, color="tab:red", linestyle="--", linewidth=1)
        ax.plot([], [], "--", color="tab:red", label=f"saturation ±{traj.loop.u_max:g} {unit}")
    ax.set_title("Motor voltage" if volts else "Force on the cart")
    ax.set_ylabel("voltage [V]" if volts else "force [N]")
    ax.set_xlabel("time [s]")
    ax.grid(True)
    ax.legend(loc="best")
    _stack(fig, axes, title, gap=0.36, right_axis=right)
    for ax in axes:
        _event(ax, traj)
    return fig


def comparison_figure(nonlinear: Trajectory, linear: Trajectory, title: str) -> Figure:
    """Nonlinear plant versus its linearisation under the same controller.

    Parameters
    ----------
    nonlinear, linear : invpend.sim.trajectory.Trajectory
        The same loop around the nonlinear plant and around its linearisation.
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, name in zip(axes, ["theta", "x", "u"]):
        ax.plot(nonlinear.t, nonlinear.column(name), "b-", linewidth=2, label="nonlinear plant")
        ax.plot(linear.t, linear.column(name), "r--", linewidth=1.5, label="linearised plant")
        ax.set_ylabel(_label(name) if name != "u" else "controller force u [N]")
        ax.grid(True)
        ax.legend(loc="best")
    n = min(len(nonlinear.t), len(linear.t))
    gap = abs(nonlinear.column("theta")[:n] - linear.column("theta")[:n]).max() if n else float("nan")
    axes[0].set_title(f"Linear versus nonlinear: largest angle difference {gap:.3g} rad")
    axes[-1].set_xlabel("time [s]")
    _stack(fig, axes, title, gap=0.14)
    for ax in axes:
        _event(ax, nonlinear)
    return fig


def caught_angle_figure(caught: Trajectory, lost: Trajectory, angle: float, title: str) -> Figure:
    """The largest initial angle the loop catches: a run just inside, one just outside.

    Parameters
    ----------
    caught, lost : invpend.sim.trajectory.Trajectory
        The runs from just inside and just outside the largest caught angle.
    angle : float
        The largest caught initial angle [rad].
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for tr, style, label in ((caught, "b-", "caught"), (lost, "r--", "lost")):
        th0 = tr.z[0, 0]
        top.plot(tr.t, tr.column("theta"), style, linewidth=2, label=f"theta0 = {th0:.4f} rad: {label}")
        bottom.plot(tr.t, tr.u, style, linewidth=1.5, label=f"theta0 = {th0:.4f} rad")
    top.set_ylabel(_label("theta"))
    top.set_title(f"Largest initial angle caught from rest: {angle:.4f} rad ({angle * 57.29578:.2f} deg)")
    top.grid(True)
    top.legend(loc="best")
    bottom.set_ylabel("controller force u [N]")
    bottom.set_xlabel("time [s]")
    bottom.grid(True)
    bottom.legend(loc="best")
    _event(top, lost)
    fig.suptitle(title)
    return fig


def estimate_figure(traj: Trajectory, title: str) -> Figure:
    """True states against the observer's estimates (the controller states ``*_hat``).

    Parameters
    ----------
    traj : invpend.sim.trajectory.Trajectory
        The simulated run.
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    names = list(traj.loop.controller.state_names)
    fig = Figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for ax, name in zip(axes, ["theta", "theta_dot", "x", "x_dot"]):
        ax.plot(traj.t, traj.column(name), "b-", linewidth=2, label="true (nonlinear plant)")
        j = names.index(f"{name}_hat")
        ax.plot(traj.t, traj.xc[:, j], "r--", linewidth=1.2, label="estimate")
        ax.set_ylabel(_label(name))
        ax.grid(True)
        ax.legend(loc="best", fontsize=8)
    for ax in axes[2:]:
        ax.set_xlabel("time [s]")
    tail = slice(-max(1, len(traj.t) // 10), None)
    t0 = traj.t[tail][0] if traj.t.size else 0.0
    for ax, name in zip(axes, ["theta", "theta_dot", "x", "x_dot"]):
        j = names.index(f"{name}_hat")
        err = float(np.max(np.abs(traj.xc[tail, j] - traj.column(name)[tail]))) if traj.t.size else 0.0
        ax.set_title(f"last 10 %: largest |estimate − true| = {err:.2g} {UNITS[name]}", fontsize=9)
    fig.suptitle(f"{title}: true versus estimated state (measured y = [θ, x]; last 10 %: t ≥ {t0:.3g} s)")
    return fig


def tracking_figure(study, title: str) -> Figure:
    """Cart position and angle under each tracking method.

    Parameters
    ----------
    study : invpend.app.runner.TrackingStudy
        The tracking comparison of a run: trajectories by method.
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(9, 7), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for (name, tr), style in zip(study.runs.items(), ["r-", "b-", "g-"]):
        top.plot(tr.t, tr.column("x"), style, linewidth=2, label=name)
        bottom.plot(tr.t, tr.column("theta"), style, linewidth=1.5, label=name)
    tr0 = next(iter(study.runs.values()))
    ref = np.array([_ref(tr0.loop.reference, t) for t in tr0.t])
    top.plot(tr0.t, ref, "k:", linewidth=1.5, label="reference r")
    top.set_ylabel(_label("x"))
    top.set_title("Cart position: plain state feedback ends at the wrong place")
    bottom.set_ylabel(_label("theta"))
    bottom.set_xlabel("time [s]")
    for ax in (top, bottom):
        ax.grid(True)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    return fig


def _ref(reference, t):
    value = 0.0
    for t0, r in sorted(reference):
        if t0 <= t:
            value = r
    return value


def sample_time_figure(study, title: str) -> Figure:
    """Spectral radius, settling time and cost of the emulated LQR against Ts.

    Parameters
    ----------
    study : invpend.app.runner.SampleTimeStudy
        The sample-time study of a run: sample times [s] and what each gave.
    title : str
        The figure's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    ts = study.sample_times * 1000
    axes[0].plot(ts, np.log(study.radius) / study.sample_times, "ko-")
    axes[0].axhline(0.0, color="tab:red", linestyle="--", linewidth=1)
    axes[0].set_ylabel("slowest decay rate\nln(ρ)/Ts [1/s]")
    axes[1].plot(ts, study.cost, "go-")
    axes[1].set_ylabel("cost ∫ z'Qz + u'Ru dt\n(nonlinear plant)")
    axes[1].set_xlabel("sample time Ts [ms]")
    for ax in axes:
        ax.axvline(study.max_sample_time * 1000, color="tab:red", linestyle=":", linewidth=1.5)
        ax.grid(True)
    axes[0].set_title(
        f"Emulated LQR: unstable from Ts = {study.max_sample_time * 1000:.1f} ms"
        + (" (one sample of delay)" if study.delay else "")
    )
    fig.suptitle(title)
    return fig
