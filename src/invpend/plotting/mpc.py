"""Figures of the constrained and optimal control study (:mod:`invpend.documents.mpc_study`)."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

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


def constraint_trace_figure(runs: dict) -> Figure:
    """Force and cart position against their limits, MPC vs saturated LQR from the same start.

    Parameters
    ----------
    runs : dict
        Trajectories by controller name (:func:`invpend.documents.mpc_study.constrained_runs`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    styles = {"linear MPC": ("tab:red", "-"), "LQR (saturated)": ("tab:blue", "--")}
    for name, tr in runs.items():
        c, ls = styles.get(name, ("k", "-"))
        axes[0].plot(tr.t, tr.u, color=c, linestyle=ls, label=name)
        axes[1].plot(tr.t, tr.z[:, 2], color=c, linestyle=ls, label=name)
        loop = tr.loop
    for ax, lim, what in ((axes[0], loop.u_max, "force limit"), (axes[1], loop.x_limit, "track end")):
        for s in (1, -1):
            ax.axhline(s * lim, color="k", linewidth=1, linestyle=":", label=what if s == 1 else None)
        ax.grid(True)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_ylabel("u [N]")
    axes[0].set_title("Force on the cart (the MPC plans within the bound, the LQR is clipped: here they coincide)")
    axes[1].set_ylabel("x [m]")
    axes[1].set_title("Cart position")
    axes[1].set_xlabel("time [s]")
    mpc = runs.get("linear MPC")
    if mpc is not None and hasattr(mpc, "max_slack"):
        ax2 = axes[1].twinx()
        ax2.step(mpc.sample_t, mpc.max_slack, where="post", color="tab:orange", linewidth=0.8, alpha=0.7)
        ax2.set_ylabel("MPC plan slack [m]", color="tab:orange")
    fig.suptitle("Constraint satisfaction on the nonlinear plant (mpc-constrained)")
    return fig


def solve_time_figure(trajectories: dict) -> Figure:
    """Histograms of the controller's time per sample, against the sample time.

    Parameters
    ----------
    trajectories : dict
        Sampled-loop trajectories with their solver records, by controller name.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(4.5 * len(trajectories), 3.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(trajectories)))
    for ax, (name, tr) in zip(axes, trajectories.items()):
        st = tr.step_time * 1e3
        bins = np.geomspace(max(st.min(), 1e-3), st.max() * 1.05, 40)
        ax.hist(st, bins=bins, color="tab:gray")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.axvline(np.median(st), color="tab:red", label=f"median {np.median(st):.3g} ms")
        ax.axvline(tr.loop.sample_time * 1e3, color="k", linestyle="--", label=f"Ts = {tr.loop.sample_time * 1e3:g} ms")
        ax.set_xlabel("time per sample [ms] (log)")
        ax.set_ylabel("samples")
        ax.set_title(name, fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle("Controller time per sample (whole call, this machine, shared and noisy)")
    return fig
