"""Figures of sweeps: region of attraction, robustness, gain grids."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure


def roa_figure(result, summary: dict) -> Figure:
    """Region of attraction: caught or lost per initial angle [rad] and cart position [m], per controller.

    Parameters
    ----------
    result : invpend.app.sweeps.SweepResult
        A finished ``roa`` sweep.
    summary : dict
        Its summary (:func:`invpend.app.sweeps.summarize`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    from ..app.sweeps import figure_grid, limit_label

    job = result.job
    names, forces = job.extra["controllers"], job.extra["forces"]
    fig = Figure(figsize=(4.2 * len(forces), 3.6 * len(names)), layout="constrained")
    axes = np.atleast_2d(fig.subplots(len(names), len(forces), squeeze=False))
    k = 0
    cmap = ListedColormap(["#f5b7b1", "#abebc6"])
    for i, cname in enumerate(names):
        for j, fmax in enumerate(forces):
            ax = axes[i, j]
            shown = figure_grid(result, k, ["caught"])  # at most 400 x 400 points of the grid
            k += 1
            if shown is None:
                ax.set_title(f"{cname}: not finished")
                continue
            th, thd = shown["axes"]
            grid = shown["caught"]
            ax.pcolormesh(thd, th, grid, cmap=cmap, vmin=0, vmax=1, shading="nearest")
            if 0 < grid.mean() < 1:
                ax.contour(thd, th, grid, levels=[0.5], colors="k", linewidths=1.5)
            sym, unit = ("F", "N") if job.input == "force" else ("u", job.input_unit)
            force = "no input limit" if math.isinf(fmax) else f"|{sym}| <= {fmax:g} {unit}"
            if job.input == "force" and math.isinf(fmax):
                force = "no force limit"
            key = f"{cname}, {limit_label(job, fmax)}"
            info = summary["region_of_attraction"].get(key, {})
            best = info.get("largest_caught_abs_theta0_at_theta_dot_0")
            edge = " (grid edge)" if info.get("at_the_grid_edge") else ""
            ax.set_title(
                f"{cname}, {force}\nlargest caught |θ0| (θ'0 = 0): {best:.3f} rad{edge}"
                if best is not None
                else f"{cname}, {force}",
                fontsize=9,
            )
            ax.set_xlabel("θ'0 [rad/s]")
            ax.set_ylabel("θ0 [rad]")
    fig.suptitle(f"Region of attraction ({job.spec_name}): green caught, red lost")
    return fig


def _peak_label(job) -> str:
    """The peak controller output's axis label: force [N], or the input's own (voltage [V])."""
    return "peak force [N]" if job.input == "force" else f"peak input [{job.input_unit}]"


def robustness_figure(result, summary: dict) -> Figure:
    """Robustness: the share of plants caught, and the settling times [s], under parameter errors.

    Parameters
    ----------
    result : invpend.app.sweeps.SweepResult
        A finished ``robustness`` sweep.
    summary : dict
        Its summary (:func:`invpend.app.sweeps.summarize`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    from ..app.sweeps import histogram

    n = result.finished
    fig = Figure(figsize=(11, 3.8), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    counts, edges = histogram(result, "settling_time")  # read back chunk by chunk
    a.stairs(counts, edges, fill=True, color="#5dade2")
    a.set_xlabel("settling time [s]: |θ| < 0.01 rad, |x'| < 0.02 m/s for good")
    a.set_ylabel("runs")
    a.set_title(f"stable: {summary['stable_fraction']:.1%} of {n}")
    counts, edges = histogram(result, "peak_force")
    b.stairs(counts, edges, fill=True, color="#58d68d")
    b.set_xlabel(_peak_label(result.job))
    sens = summary["sensitivity"]["spearman_rho_with_settling_time"]
    keys = list(sens)
    c.bar(keys, [abs(sens[k] or 0.0) for k in keys], color="#f5b041")
    c.set_ylabel("|Spearman ρ| with settling time")
    c.set_title(f"matters most: {summary['sensitivity']['matters_most']}")
    fig.suptitle(
        f"Robustness ({result.job.spec_name}): {summary['sensitivity'] and result.job.extra['distribution']} "
        "parameter errors, nominal controller"
    )
    return fig


def gains_figure(result, summary: dict) -> Figure:
    """Gain grid: the outcome of each pair of gains swept.

    Parameters
    ----------
    result : invpend.app.sweeps.SweepResult
        A finished ``gains`` sweep.
    summary : dict
        Its summary (:func:`invpend.app.sweeps.summarize`).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    from ..app.sweeps import figure_grid

    job = result.job
    names = list(job.extra["axes"])
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    a, b = fig.subplots(1, 2)
    # at most 400 x 400 points; of an interrupted sweep the points that finished, the rest blank
    shown = figure_grid(result, 0, ["settling_time", "peak_force", "caught"], partial=True)
    ax0, ax1 = shown["axes"]
    ok = shown["caught"] == 1.0
    settle, force = np.where(ok, shown["settling_time"], np.nan), shown["peak_force"]
    for ax, data, label in ((a, settle, "settling time [s]"), (b, force, _peak_label(job))):
        m = ax.pcolormesh(ax1, ax0, data, shading="nearest", cmap="viridis")
        fig.colorbar(m, ax=ax, label=label)
        bad = ~ok
        if bad.any():
            yy, xx = np.meshgrid(ax0, ax1, indexing="ij")
            ax.plot(xx[bad], yy[bad], "rx", markersize=5, label="not stabilised")
            ax.legend(loc="upper right", fontsize=8)
        ax.set_xlabel(names[1])
        ax.set_ylabel(names[0])
    best = summary.get("best")
    if best:
        pts = ", ".join(f"{k}={best[k]:.3g}" for k in names)
        edge = " (at the grid edge)" if best.get("at_the_grid_edge") else ""
        a.set_title(f"best: {pts}{edge}\nsettling {best['settling_time']:.2f} s", fontsize=9)
    else:
        a.set_title("no point caught and settled", fontsize=9)
    fig.suptitle(f"Gain sweep ({job.spec_name}, {job.extra['design']}) from θ0 = {job.extra['theta0']:g} rad")
    return fig
