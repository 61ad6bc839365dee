"""Measured against simulated: one figure per experiment of an identification."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure


def fit_figure(result, index: int) -> Figure:
    """theta, x measured (dots) and simulated by the fitted model (line), and the
    input; the held-out tail is shaded.

    Parameters
    ----------
    result : invpend.identify.fit.Identification
        A finished identification.
    index : int
        Which experiment.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    e = result.experiments[index]
    Z = result.simulated[index]
    n = result.n_fit[index]
    fig = Figure(figsize=(9, 7))
    axes = fig.subplots(3, 1, sharex=True)
    held = e.t[n - 1] if n < e.n else None
    for ax, meas, sim, label in (
        (axes[0], e.theta, Z[:, 0], r"$\theta$ [rad]"),
        (axes[1], e.x, Z[:, 2], "x [m]"),
    ):
        ax.plot(e.t, meas, ".", ms=2, color="0.45", label="measured")
        ax.plot(e.t, sim, "-", lw=1.2, color="C0", label="simulated (fitted model)")
        ax.set_ylabel(label)
        if held is not None:
            ax.axvspan(held, e.t[-1], color="C1", alpha=0.12, label="held out (validation)")
    hold = result.fit_percent[index]
    axes[0].set_title(
        f"{Path(e.name).name}: fit on held-out data theta {hold['theta']:.1f} %, x {hold['x']:.1f} %", fontsize=10
    )
    axes[0].legend(loc="upper right", fontsize=8)
    unit = "u [N]" if e.input == "force" else "V [V]"
    axes[2].step(e.t, e.u, where="post", lw=0.8, color="C2")
    axes[2].set_ylabel(unit)
    axes[2].set_xlabel("t [s] (from the first sample)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def residual_figure(result) -> Figure:
    """Residuals (measured - simulated) of every experiment, with the fitted noise level.

    Parameters
    ----------
    result : invpend.identify.fit.Identification
        A finished identification.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(9, 2.4 * len(result.experiments)))
    axes = np.atleast_1d(fig.subplots(len(result.experiments), 1, squeeze=False)[:, 0])
    for ax, e, Z in zip(axes, result.experiments, result.simulated):
        ax2 = ax.twinx()
        ax.plot(e.t, e.theta - Z[:, 0], lw=0.6, color="C0")
        ax2.plot(e.t, e.x - Z[:, 2], lw=0.6, color="C3", alpha=0.7)
        ax.set_ylabel(r"$\theta$ residual [rad]", color="C0")
        ax2.set_ylabel("x residual [m]", color="C3")
        ax.set_title(f"{Path(e.name).name}: measured - simulated", fontsize=9)
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    return fig
