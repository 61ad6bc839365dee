"""The figures of a tuning: the response envelope over the plant samples with each requirement as
a shaded forbidden region (as Control System Designer draws them), the pole map with the allowed
damping and settling region, and the convergence of the search.

Each function takes a :class:`~invpend.tuning.result.TuneResult` and returns a matplotlib
``Figure`` (never shown); ``invpend tune`` writes them through the renderer.
"""

from __future__ import annotations

import math

import numpy as np

from ..models import linear as lm
from ..params import PARAMETER_NAMES, Params
from ..tuning import linear

FORBIDDEN = dict(color="#d62728", alpha=0.13, linewidth=0)
LINE = "#d62728"


def _figure(**kw):
    from matplotlib.figure import Figure

    return Figure(layout="constrained", **kw)


def _shade(ax, t0, t1, lo, hi):
    ax.fill_between([t0, t1], [lo, lo], [hi, hi], **FORBIDDEN)


def envelope_figure(result):
    """x(t), theta(t) and u(t) of the tuned loop on every plant sample: the band they span, the
    nominal plant's line, and each requirement's forbidden region shaded.

    Parameters
    ----------
    result : invpend.tuning.result.TuneResult
        The tuning.

    Returns
    -------
    matplotlib.figure.Figure
    """
    p, res = result.problem, result.responses
    req = p.requirements
    t = res.t
    T = float(t[-1])
    fig = _figure(figsize=(8.0, 7.4))
    axes = fig.subplots(3, 1, sharex=True)
    unit = "V" if p.input == "voltage" else ("m/s$^2$" if p.input == "acceleration" else "N")
    columns = (
        (res.z[:, :, 2], "x [m]", "x"),
        (res.z[:, :, 0], r"$\theta$ [rad]", "theta"),
        (res.u, f"u [{unit}]", "u"),
    )
    for ax, (y, label, sig) in zip(axes, columns):
        lo, hi = np.nanmin(y, axis=0), np.nanmax(y, axis=0)
        ax.fill_between(t, lo, hi, color="#1f77b4", alpha=0.3, linewidth=0, label=f"{y.shape[0]} plants")
        ax.plot(t, y[0], color="#1f77b4", linewidth=1.3, label="nominal plant")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ymin, ymax = float(np.nanmin(lo)), float(np.nanmax(hi))
        far = 1e3 * max(abs(ymin), abs(ymax), 1e-9)
        bound = getattr(req.max_abs, sig, None) if req.max_abs is not None else None
        if bound is not None:
            _shade(ax, 0, T, bound, far)
            _shade(ax, 0, T, -far, -bound)
            ax.axhline(bound, color=LINE, linewidth=0.8)
            ax.axhline(-bound, color=LINE, linewidth=0.8)
            ymin, ymax = min(ymin, -bound), max(ymax, bound)
        _step_regions(ax, p, sig, T, far)
        pad = 0.15 * (ymax - ymin) + 1e-9
        ax.set_ylim(ymin - pad, ymax + pad)
        ax.set_xlim(0, T)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    verdict = "meets every requirement" if result.met else "misses " + ", ".join(result.binding())
    axes[0].set_title(f"{p.spec.name}: {res.z.shape[0]} plants, {verdict}; shaded: forbidden", fontsize=10)
    return fig


def _step_regions(ax, p, sig, T, far) -> None:
    """The step requirements of signal ``sig`` drawn on its axes: overshoot ceiling, settling band, rise."""
    req = p.requirements
    if sig == "x":
        target, step = p.reference, p.reference - p.z0[2]
    elif sig == "theta":
        target, step = 0.0, -p.z0[0]
    else:
        return
    if step == 0:
        return
    d = math.copysign(1.0, step)
    os = req.overshoot if req.overshoot is not None and req.overshoot.signal == sig else None
    if os is not None:
        ceiling = target + step * os.max / 100.0
        _shade(ax, 0, T, *sorted((ceiling, target + d * far)))
        ax.axhline(ceiling, color=LINE, linewidth=0.8)
    st = req.settling_time if req.settling_time is not None and req.settling_time.signal == sig else None
    if st is not None and st.max < T:
        band = 0.02 * abs(step)
        _shade(ax, st.max, T, target + band, far)
        _shade(ax, st.max, T, -far, target - band)
        ax.axvline(st.max, color=LINE, linewidth=0.8, linestyle="--")
    rt = req.rise_time if req.rise_time is not None and sig == "x" else None
    if rt is not None and rt.max < T:
        ninety = target - 0.1 * step
        _shade(ax, rt.max, T, *sorted((ninety, target - d * far)))


def pole_figure(result):
    """The tuned loop's closed-loop poles (nominal plant, and each plant sample's as dots) with the
    region the damping requirement forbids shaded and the settling time's guide hatched; on the left
    every pole, on the right the ones near the origin (the far ones would hide them).

    Parameters
    ----------
    result : invpend.tuning.result.TuneResult
        The tuning.

    Returns
    -------
    matplotlib.figure.Figure
    """
    p = result.problem
    ctrl = result.scenario.loop.controller
    samples = []
    for row in p.plants[1:400]:
        lin = lm.matrices(Params(**dict(zip(PARAMETER_NAMES, map(float, row)))), input=p.input, motor=p.motor)
        samples.append(linear.loops([ctrl], np.asarray(lin.A), np.asarray(lin.B), p.sample_time))
    nominal = result.scenario_poles()
    w = np.zeros(0, complex)
    if samples:
        Aol, Bol, K = (np.concatenate([s[i] for s in samples]) for i in range(3))
        w, seen = linear.poles(Aol, Bol, K, p.sample_time)
        w = w[seen]
    allp = np.concatenate([nominal, w])
    st = p.requirements.settling_time
    span = max(1.0, float(np.max(np.abs(allp.real)))) * 1.15
    near = 3.0 * 4.0 / st.max if st is not None else max(1.0, 3.0 * float(np.min(np.abs(nominal.real))))
    fig = _figure(figsize=(10.0, 5.0))
    axes = fig.subplots(1, 2)
    for ax, span_x, what in ((axes[0], span, "every pole"), (axes[1], min(near, span), "near the origin")):
        span_y = max(1.0, float(np.max(np.abs(allp.imag[np.abs(allp.real) <= span_x]), initial=0.0)), 0.5 * span_x)
        _pole_panel(ax, p, nominal, w, len(samples), span_x, span_y * 1.15)
        ax.set_title(what, fontsize=9)
    guide = "; hatched: slower than t_s (a guide: the verdict is the time response)" if st is not None else ""
    law = "" if p.sample_time is None else "\nthe MPC's unconstrained law (its discrete LQR), s = ln(z) / Ts"
    fig.suptitle(f"{p.spec.name}: closed-loop poles about upright\nshaded: forbidden{guide}{law}", fontsize=10)
    return fig


def _pole_panel(ax, p, nominal, w, n_samples, span_x, span_y) -> None:
    """One panel of :func:`pole_figure`: the poles within Re >= -span_x and the requirements' regions."""
    if n_samples:
        ax.plot(w.real, w.imag, ".", color="0.55", markersize=3, label=f"{n_samples} plant samples")
    ax.plot(nominal.real, nominal.imag, "x", color="#1f77b4", markersize=9, mew=2, label="nominal plant")
    req = p.requirements
    zeta = req.damping
    if zeta is not None:  # below the damping ratio: |Im| > Re-distance * tan(acos(zeta))
        k = math.tan(math.acos(zeta))
        xs = np.linspace(-span_x, 0, 50)
        ax.fill_between(xs, -xs * k, span_y * 2, **FORBIDDEN)
        ax.fill_between(xs, -span_y * 2, xs * k, **FORBIDDEN)
        ax.plot(xs, -xs * k, color=LINE, linewidth=0.8)
        ax.plot(xs, xs * k, color=LINE, linewidth=0.8, label=f"damping ratio {zeta:g}")
    ax.fill_between([0, span_x * 0.3], -span_y * 2, span_y * 2, **FORBIDDEN)
    st = req.settling_time
    if st is not None:  # 2 % settling of a dominant mode within t_s: Re(p) <= -4 / t_s
        # a guide, hatched, not forbidden: the verdict is the nonlinear response, where a slow pole the
        # motion barely excites (the double PID's near 0) can sit here while the signal settles in time
        sigma = -4.0 / st.max
        ax.fill_between([sigma, 0], -span_y * 2, span_y * 2, facecolor="none", hatch="//", edgecolor=LINE,
                        linewidth=0, alpha=0.45)  # fmt: skip
        ax.axvline(sigma, color=LINE, linewidth=0.8, linestyle="--", label=f"Re = -4/t_s = {sigma:.3g} 1/s")
    ax.axvline(0, color="k", linewidth=0.6)
    ax.axhline(0, color="k", linewidth=0.6)
    ax.set_xlim(-span_x, span_x * 0.3)
    ax.set_ylim(-span_y, span_y)
    ax.set_xlabel("Re [1/s]")
    ax.set_ylabel("Im [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)


def convergence_figure(result):
    """The search's progress per generation: the best summed violation of the requirements (while
    none is met) and the best objective among the designs that met every one.

    Parameters
    ----------
    result : invpend.tuning.result.TuneResult
        The tuning.

    Returns
    -------
    matplotlib.figure.Figure
    """
    h = result.outcome.history
    fig = _figure(figsize=(7.0, 5.2))
    top, bottom = fig.subplots(2, 1, sharex=True)
    n = [g["evaluations"] for g in h]
    viol = [g["best_score"] if g["best_score"] > 0 else np.nan for g in h]
    obj = [g["best_feasible_objective"] if g["best_feasible_objective"] is not None else np.nan for g in h]
    top.semilogy(n, viol, "o-", color=LINE, markersize=3)
    top.set_ylabel("best summed violation")
    top.grid(alpha=0.3, which="both")
    if not np.isfinite(np.array(viol, dtype=float)).any():
        top.text(0.5, 0.5, "a design met every requirement from the first generation", transform=top.transAxes,
                 ha="center", va="center")  # fmt: skip
    name = result.problem.spec.tune.objective
    if name == "margin":  # minimised as minus the smallest relative slack: drawn as the slack
        obj, name = [-v for v in obj], "smallest relative slack"
    bottom.plot(n, obj, "o-", color="#1f77b4", markersize=3)
    bottom.set_ylabel(f"best {name}\n(designs meeting all)", color="#1f77b4")
    bottom.set_xlabel("candidates evaluated")
    bottom.grid(alpha=0.3)
    share = bottom.twinx()
    share.plot(n, [g["feasible_share"] for g in h], color="0.6", linewidth=1)
    share.set_ylabel("share of the generation meeting all", color="0.45")
    share.set_ylim(0, 1.05)
    top.set_title(
        f"{result.problem.spec.name}: differential evolution, {result.outcome.evaluations} candidates", fontsize=10
    )
    return fig
