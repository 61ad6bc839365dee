"""Figures of the constrained and optimal control study (:mod:`invpend.documents.mpc_study`)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

COLORS = {"energy + LQR": "tab:blue", "NMPC": "tab:red", "trajopt + TVLQR": "tab:green"}


def swing_up_comparison_figure(cmp) -> Figure:
    """Wrapped angle, cart position and force of the three swing-ups (nominal plant).

    Parameters
    ----------
    cmp : invpend.documents.mpc_study.SwingUpComparison
        The comparison.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(9, 8), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    limits = {}
    for method, tr in cmp.runs.items():
        c = COLORS.get(method)
        r = cmp.table[method]
        up = r["time_to_upright_s"]
        label = f"{method} (upright {up:.2f} s)" if up is not None else f"{method} (not upright)"
        th = np.arctan2(np.sin(tr.z[:, 0]), np.cos(tr.z[:, 0]))
        th[1:][np.abs(np.diff(th)) > np.pi] = np.nan  # no vertical line where the angle wraps
        axes[0].plot(tr.t, th, color=c, label=label)
        axes[1].plot(tr.t, tr.z[:, 2], color=c, label=method)
        axes[2].plot(tr.t, tr.u, color=c, linewidth=1.2, label=method)
        limits = {"u": tr.loop.u_max, "x": tr.loop.x_limit}
    axes[0].set_ylabel("θ wrapped [rad]")
    axes[0].set_title("Swing-up from hanging down: pendulum angle (0 upright, ±π hanging)")
    axes[1].set_ylabel("x [m]")
    axes[1].set_title("Cart position")
    axes[2].set_ylabel("u [N]")
    axes[2].set_title("Force on the cart")
    axes[2].set_xlabel("time [s]")
    for ax, key in ((axes[1], "x"), (axes[2], "u")):
        if key in limits and np.isfinite(limits[key]):
            for s in (1, -1):
                ax.axhline(s * limits[key], color="k", linestyle="--", linewidth=0.8)
    for ax in axes:
        ax.grid(True)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle("Energy swing-up vs NMPC vs trajectory optimisation + TVLQR (limits dashed)")
    return fig


def robustness_figure(cmp) -> Figure:
    """Time to upright per method and mass scale (a cross where the swing-up failed).

    Parameters
    ----------
    cmp : invpend.documents.mpc_study.SwingUpComparison
        The comparison.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    methods = list(cmp.table)
    scales = [k for k in cmp.table[methods[0]] if k.startswith("mass x")]
    width = 0.8 / len(methods)
    for i, m in enumerate(methods):
        for j, k in enumerate(scales):
            r = cmp.table[m][k]
            x = j + (i - (len(methods) - 1) / 2) * width
            if r["caught"]:
                ax.bar(x, r["time_to_upright_s"], width, color=COLORS.get(m), label=m if j == 0 else None)
            else:
                ax.plot(
                    x, 0.2, "x", color=COLORS.get(m), markersize=12, mew=3, label=(m + " (failed)") if j == 0 else None
                )
    ax.set_xticks(range(len(scales)), [k.replace("mass x", "masses × ") for k in scales])
    ax.set_ylabel("time to upright [s]")
    ax.set_title("Mass error: designed on the nominal model, run with masses scaled\n(× = not upright)", fontsize=10)
    ax.grid(True, axis="y")
    ax.legend(fontsize=8)
    return fig


def roa_figure(roa) -> Figure:
    """Caught (green) or lost (red) from rest, per controller, on the (theta0, x0) grid.

    Parameters
    ----------
    roa : invpend.documents.mpc_study.ROAComparison
        The grid of initial angles [rad] and cart positions [m] and the outcomes.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    names = list(roa.caught)
    fig = Figure(figsize=(4.5 * len(names), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(names)))
    cmap = ListedColormap(["#f5b7b1", "#abebc6"])
    for ax, name in zip(axes, names):
        grid = roa.caught[name].astype(float)
        ax.pcolormesh(roa.theta0, roa.x0, grid, cmap=cmap, vmin=0, vmax=1, shading="nearest", edgecolors="w")
        ax.set_title(f"{name}: {grid.mean() * 100:.0f} % caught", fontsize=10)
        ax.set_xlabel("θ0 [rad]")
        ax.set_ylabel("x0 [m]")
    fig.suptitle(
        f"Region of attraction from rest, |F| ≤ {roa.u_max:g} N, track ±{roa.x_limit:g} m (green caught, red lost)"
    )
    return fig


def _cart_bound(tr) -> float | None:
    """The controller's own cart bound [m]: a linear MPC's soft x_max, the NMPC's prediction bound."""
    ctrl = tr.loop.controller
    v = getattr(getattr(ctrl, "design", None), "x_max", getattr(ctrl, "x_max", None))
    return float(v) if v is not None and np.isfinite(v) else None


def _plain_log_ticks(axis) -> None:
    """Ticks at 1, 2, 5 per decade, written as plain numbers (not 2 x 10^0)."""
    axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def constraint_trace_figure(runs: dict, *, title: str | None = None, force_note: str = "") -> Figure:
    """Force and cart position against their limits, for one or more runs from the same start.

    Parameters
    ----------
    runs : dict
        Label -> trajectory (a :class:`~invpend.sim.sampled.SampledTrajectory` also shows its
        held commands and, for a linear MPC, its soft cart bound and the slack its plans accepted).
    title : str, optional
        The figure's title.
    force_note : str
        Appended to the force panel's title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    styles = {"linear MPC": ("tab:red", "-"), "LQR (saturated)": ("tab:blue", "--")}
    for name, tr in runs.items():
        c, ls = styles.get(name, ("tab:red", "-"))
        axes[0].plot(tr.t, tr.u, color=c, linestyle=ls, label=name)
        axes[1].plot(tr.t, tr.z[:, 2], color=c, linestyle=ls, label=name)
        loop = tr.loop
    for ax, lim, what in ((axes[0], loop.u_max, "force limit"), (axes[1], loop.x_limit, "track end")):
        if np.isfinite(lim):
            for s in (1, -1):
                ax.axhline(s * lim, color="k", linewidth=1, linestyle=":", label=what if s == 1 else None)
    sampled = [(n, tr) for n, tr in runs.items() if hasattr(tr, "max_slack")]
    cart_note = ""
    for name, tr in sampled[:1]:
        soft = _cart_bound(tr)
        if soft is not None and soft != loop.x_limit:
            for s in (1, -1):
                label = "controller's cart bound" if s == 1 else None
                axes[1].axhline(s * soft, color="tab:purple", linewidth=1, linestyle="-.", label=label)
        slack = tr.max_slack[np.isfinite(tr.max_slack)]
        if slack.size and np.max(slack) <= 1e-9:
            cart_note = f" ({name}: every plan met the soft bounds, slack 0)"
        elif slack.size:
            ax2 = axes[1].twinx()
            ax2.step(tr.sample_t, tr.max_slack, where="post", color="tab:orange", linewidth=0.8, alpha=0.7)
            ax2.set_ylabel(f"{name}: plan slack [m]", color="tab:orange")
            ax2.tick_params(axis="y", colors="tab:orange")
            ax2.set_ylim(bottom=0)
    for ax in axes:
        ax.grid(True)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_ylabel("u [N]")
    axes[0].set_title("Force on the cart" + (f" ({force_note})" if force_note else ""))
    axes[1].set_ylabel("x [m]")
    axes[1].set_title("Cart position" + cart_note)
    axes[1].set_xlabel("time [s]")
    fig.suptitle(title or "Constraint satisfaction on the nonlinear plant")
    return fig


def _time_histogram(ax, tr, *, solver_too: bool = False) -> None:
    """Histogram of the controller's whole call per sample [ms] (log axis), its median and Ts."""
    st = tr.step_time * 1e3
    bins = np.geomspace(
        max(min(st.min(), (tr.solve_time * 1e3).min() if solver_too else st.min()), 1e-3), st.max() * 1.05, 40
    )
    if solver_too and np.any(tr.solve_time > 0):
        ax.hist(tr.solve_time * 1e3, bins=bins, color="tab:blue", alpha=0.5, label="solver's own time")
    ax.hist(
        st, bins=bins, color="tab:gray", alpha=0.8 if solver_too else 1.0, label="whole call" if solver_too else None
    )
    ax.set_xscale("log")
    _plain_log_ticks(ax.xaxis)
    ax.axvline(np.median(st), color="tab:red", label=f"median call {np.median(st):.3g} ms")
    ax.axvline(tr.loop.sample_time * 1e3, color="k", linestyle="--", label=f"Ts = {tr.loop.sample_time * 1e3:g} ms")
    ax.set_xlabel("time per sample [ms] (log)")
    ax.set_ylabel("samples")
    ax.legend(fontsize=8)


def solve_time_figure(trajectories: dict) -> Figure:
    """Histograms of the controller's time per sample, against the sample time.

    Parameters
    ----------
    trajectories : dict
        Label -> :class:`~invpend.sim.sampled.SampledTrajectory`.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(4.5 * len(trajectories), 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(trajectories)))
    for ax, (name, tr) in zip(axes, trajectories.items()):
        _time_histogram(ax, tr)
        ax.set_title(name, fontsize=10)
    fig.suptitle("Controller time per sample (whole call, this machine, shared and noisy)")
    return fig


def solver_figure(tr, title: str) -> Figure:
    """One sampled run's solver record: the histogram of its times per sample against Ts, the time
    of every sample against Ts (the real-time margin), and the solver's iterations per sample,
    samples whose status is not the run's commonest marked.

    Parameters
    ----------
    tr : SampledTrajectory
    title : str

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(9, 8), layout="constrained")
    axes = fig.subplots(3, 1)
    Ts = tr.loop.sample_time
    _time_histogram(axes[0], tr, solver_too=True)
    axes[0].set_title("Time per sample (this machine, shared and noisy)")
    ax = axes[1]
    ax.plot(tr.sample_t, tr.step_time * 1e3, ".", color="tab:gray", markersize=3, label="whole call")
    if np.any(tr.solve_time > 0):
        ax.plot(tr.sample_t, tr.solve_time * 1e3, ".", color="tab:blue", markersize=2, label="solver's own time")
    ax.axhline(Ts * 1e3, color="k", linestyle="--", label=f"Ts = {Ts * 1e3:g} ms")
    ax.set_yscale("log")
    _plain_log_ticks(ax.yaxis)
    over = int(np.sum(tr.step_time >= Ts))
    margin = (Ts - float(np.max(tr.step_time))) * 1e3
    ax.set_title(f"Real-time margin: worst Ts − call = {margin:.3g} ms; {over} of {tr.step_time.size} samples over Ts")
    ax.set_ylabel("[ms] (log)")
    ax.grid(True, which="both", alpha=0.4)
    ax.legend(fontsize=8, loc="upper right")
    ax = axes[2]
    it = np.asarray(getattr(tr, "iterations", np.zeros(0)))
    status = np.array(tr.status)
    common = max(set(tr.status), key=tr.status.count) if tr.status else ""
    if it.size == status.size and np.any(it >= 0):
        ax.step(tr.sample_t, it, where="post", color="tab:green", linewidth=1, label="iterations")
        ax.set_ylabel("iterations")
        ax.set_ylim(bottom=0)
        for i, st in enumerate(sorted(set(tr.status) - {common})):
            mask = status == st
            ax.plot(tr.sample_t[mask], it[mask], "x", color=f"C{i + 3}", markersize=7, label=f"{st} ({mask.sum()})")
        ax.set_title(f"Solver iterations per sample; status {common!r} on {tr.status.count(common)} of {status.size}")
    else:  # not an iterative solver (a schedule): which law or status each sample had
        names = list(dict.fromkeys(tr.status))
        ax.step(tr.sample_t, [names.index(v) for v in tr.status], where="post", color="tab:green", label="status")
        ax.set_yticks(range(len(names)), names)
        ax.set_ylim(-0.5, len(names) - 0.5)
        ax.set_ylabel("status / law")
        ax.set_title("Status (the law in use) per sample; no solver iterations")
    ax.set_xlabel("time [s]")
    ax.grid(True)
    ax.legend(fontsize=8, loc="upper right")
    for a in axes[1:]:
        a.set_xlim(0, tr.t[-1] if tr.t.size else 1)
    fig.suptitle(f"{title}: solver record")
    return fig
