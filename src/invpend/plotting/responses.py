"""Figures of linear time responses, in the seed's layouts."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from ..conventions import SYMBOLS, UNITS

if TYPE_CHECKING:
    from ..analysis.responses import Response

_STYLES = ["b-", "r--", "g-", "m--", "c-", "k--"]


def _label(name: str) -> str:
    unit = UNITS.get(name)
    sym = SYMBOLS.get(name, name)
    return f"{sym} [{unit}]" if unit else sym


def _panel(ax, response: Response, names, styles, title: str) -> None:
    for name, style in zip(names, styles):
        ax.plot(response.t, response.signals[name], style, linewidth=2, label=_label(name))
    ax.grid(True)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(", ".join(_label(n) for n in names))
    ax.set_title(title)
    ax.legend(loc="best")


def lqr_step_figure(response: Response) -> Figure:
    """Seed 001's LQR figure: theta and theta_dot above, x and x_dot below.

    Parameters
    ----------
    response : invpend.analysis.responses.Response
        The closed-loop step response with signals ``theta`` [rad], ``theta_dot`` [rad/s],
        ``x`` [m], ``x_dot`` [m/s].

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1)
    _panel(top, response, ["theta", "theta_dot"], ["b-", "r--"], "Pendulum angle and angular velocity")
    _panel(bottom, response, ["x", "x_dot"], ["g-", "m--"], "Cart position and velocity")
    fig.suptitle(response.title)
    return fig


#: the angle up to which the open-loop figure shows the linear model [rad]: sin(phi) is within
#: 2 % of phi and cos(phi) within 6 % of 1; beyond it the pendulum is falling, not linear
LINEAR_RANGE = 0.35


def linear_range_end(response: Response, limit: float = LINEAR_RANGE) -> float:
    """When the open-loop angle ``phi`` first leaves +-``limit`` [rad] (interpolated) [s]; the
    response's last time if it never does.

    Parameters
    ----------
    response : invpend.analysis.responses.Response
        A response with the signal ``phi`` [rad].
    limit : float
        The angle [rad].

    Returns
    -------
    float
        The time [s].
    """
    t, phi = response.t, np.abs(response.signals["phi"])
    out = np.flatnonzero(phi > limit)
    if not out.size:
        return float(t[-1])
    i = int(out[0])
    if i == 0:
        return float(t[0])
    return float(np.interp(limit, phi[i - 1 : i + 1], t[i - 1 : i + 1]))


def open_loop_figure(response: Response) -> Figure:
    """Open-loop step response of [P_cart; P_pend] (it diverges), shown while the linear model
    means something: until the angle leaves +-:data:`LINEAR_RANGE`, as the figure says.

    Parameters
    ----------
    response : invpend.analysis.responses.Response
        The open-loop step response, signals ``x`` [m] and ``phi`` [rad].

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    t_end = linear_range_end(response)
    keep = response.t <= t_end
    t = np.r_[response.t[keep], t_end]
    fig = Figure(figsize=(8, 6.4), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for ax, name, style in zip(axes, ["x", "phi"], ["b-", "r-"]):
        y = np.interp(t, response.t, response.signals[name])
        ax.plot(t, y, style, linewidth=2, label=_label(name))
        ax.grid(True)
        ax.set_ylabel(_label(name))
        ax.set_title(f"{_label(name)}: unstable, grows without bound")
        ax.set_xlim(0, t_end)
    edge = LINEAR_RANGE if response.signals["phi"][keep][-1] > 0 else -LINEAR_RANGE
    axes[1].axhline(edge, color="0.5", linestyle=":", label=f"φ = {edge:g} rad: where the linear model ends")
    for ax in axes:
        ax.legend(loc="upper left")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(response.title + " (unit step force)")
    fig.text(
        0.5,
        0.005,
        f"The linear model only: shown while |φ| ≤ {LINEAR_RANGE:g} rad ({np.degrees(LINEAR_RANGE):.0f}°, sin φ within "
        f"2 % of φ), up to t = {t_end:.2f} s.\nBeyond it the pendulum has fallen and the linear model no longer "
        f"describes it (by t = {response.t[-1]:g} s it would reach φ = {response.signals['phi'][-1]:.2g} rad).",
        ha="center",
        va="bottom",
        fontsize=9,
        color="0.3",
    )
    fig.get_layout_engine().set(rect=(0, 0.07, 1, 0.93))
    return fig


def pid_impulse_figure(t1: Response, t2: Response, verdicts: dict[str, str] | None = None) -> Figure:
    """Seed 001's PID figure: impulse response of T1 above, T2 below.

    Parameters
    ----------
    t1 : invpend.analysis.responses.Response
        Impulse response of T1, the angle phi [rad].
    t2 : invpend.analysis.responses.Response
        Impulse response of T2, the cart position x [m].
    verdicts : dict of str to str, optional
        Stability verdicts of ``"T1"`` and ``"T2"``, shown under the panels.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(8, 6), layout="constrained")
    top, bottom = fig.subplots(2, 1)
    v1 = v2 = ""
    if verdicts:
        v1 = ": " + verdicts["T1"].split(":")[0]
        v2 = ": " + verdicts["T2"].split(" - ")[0].split(" (")[0] + ", the cart drifts"
    _panel(top, t1, ["phi"], ["b-"], "Closed-loop impulse response T1 (angle)" + v1)
    _panel(bottom, t2, ["x"], ["g-"], "Closed-loop impulse response T2 (cart position)" + v2)
    fig.suptitle("Angle PID, unit impulse force")
    return fig


def double_pid_figure(impulse: Response, step: Response) -> Figure:
    """Double PID: response to an impulse force (left) and a cart reference step (right).

    Parameters
    ----------
    impulse : invpend.analysis.responses.Response
        Response to a unit impulse of force (1 N s): phi [rad], x [m].
    step : invpend.analysis.responses.Response
        Response to a unit step of the cart reference (1 m): phi [rad], x [m].

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    fig = Figure(figsize=(11, 8), layout="constrained")
    axes = fig.subplots(3, 2, sharex="col")
    for col, (resp, title) in enumerate(((impulse, "unit impulse force d"), (step, "unit step in cart reference r"))):
        for row, (name, style) in enumerate(zip(["phi", "x", "u"], ["b-", "g-", "m-"])):
            ax = axes[row, col]
            ax.plot(resp.t, resp.signals[name], style, linewidth=2)
            ax.grid(True)
            ax.set_ylabel(_label(name) if name != "u" else "controller force u [N]")
            if row == 0:
                ax.set_title(title)
            if row == 2:
                ax.set_xlabel("time [s]")
    fig.suptitle("Double PID (angle loop + cart-position loop), linear model")
    return fig


def save(fig: Figure, path: str | Path, *, dpi: int = 110) -> Path:
    """Save a figure (the format from the file name).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or pathlib.Path
        The file.
    dpi : int
        Resolution of raster formats [1/inch].

    Returns
    -------
    pathlib.Path
        The file written.
    """
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    return path
