"""What ``invpend identify`` writes: a summary (dict and text), the preset TOML
(every command reads it with ``--preset-file``) and a robustness sweep spec
over the fitted uncertainty."""

from __future__ import annotations

import math

import numpy as np

from .fit import RANK_TOL, SIGNALS, Identification
from .model import UNITS


def _finite(v):
    return float(v) if v is not None and math.isfinite(v) else None


def to_dict(r: Identification) -> dict:
    """The identification as ``summary.json`` (strict-JSON ready; SI units).

    Parameters
    ----------
    r : Identification
        The identification.

    Returns
    -------
    dict
        Estimates, standard errors, intervals, correlations, fits and the identifiability check.
    """
    return {
        "fitted": list(r.fitted),
        "estimates": {k: r.estimates[k] for k in r.fitted},
        "standard_errors": {k: r.std_errors[k] for k in r.fitted},
        "intervals_95": {k: list(r.intervals[k]) for k in r.fitted},
        "units": {k: UNITS[k] for k in (*r.fitted, *r.fixed)},
        "correlation": np.round(r.correlation, 6).tolist(),
        "fixed": r.fixed,
        "parameters": r.params.as_dict(),
        "motor": None if r.motor is None else r.motor.as_dict(),
        "pendulum": r.pendulum,
        "initial_state": r.initial,
        "experiments": [
            {
                "file": e.name,
                "samples": e.n,
                "fitted_samples": n,
                "held_out_samples": e.n - n,
                "time_offset_s": e.t_offset,
                "input": e.input,
                "notes": list(e.notes),
                "initial_state": {"theta": z[0], "theta_dot": z[1], "x": z[2], "x_dot": z[3]},
                "residual_rms": rms,
                "fit_percent_held_out": {s: _finite(v) for s, v in hold.items()},
                "fit_percent_fitted": {s: _finite(v) for s, v in train.items()},
            }
            for e, n, z, rms, hold, train in zip(
                r.experiments,
                r.n_fit,
                (z.tolist() for z in r.initial_states),
                r.residual_rms,
                r.fit_percent,
                r.fit_percent_train,
            )
        ],
        "jacobian_singular_values": r.singular_values.tolist(),
        "rank_threshold": f"singular values below {RANK_TOL:g} x the largest count as zero",
        "degrees_of_freedom": r.dof,
        "weighted_cost": r.cost,
        "function_evaluations": r.nfev,
        "jacobian_evaluations": r.njev,
        "holdout_fraction": r.holdout,
        "fit_percent_definition": "100 (1 - ||y - y_sim|| / ||y - mean(y)||) on the held-out tail of each experiment",
        "method": "simulation-error least squares (scipy least_squares, trf), signals weighted by their residual RMS; "
        "covariance s^2 (J^T J)^-1 at the optimum; 95 % intervals with Student's t",
    }


def format_text(r: Identification) -> str:
    """The readable summary ``invpend identify`` prints.

    Parameters
    ----------
    r : Identification
        The identification.

    Returns
    -------
    str
        The text.
    """
    lines = [f"identified {', '.join(r.fitted)} from {len(r.experiments)} experiment(s) (initial state: {r.initial})"]
    lines.append(f"{'':>4} {'estimate':>12} {'std error':>11} {'95 % interval':>27}")
    for k in r.fitted:
        lo, hi = r.intervals[k]
        lines.append(f"{k:>4} {r.estimates[k]:12.6g} {r.std_errors[k]:11.3g} [{lo:12.6g}, {hi:12.6g}] {UNITS[k]}")
    if r.fixed:
        lines.append("fixed: " + ", ".join(f"{k}={v:g}" for k, v in r.fixed.items()))
    lines.append("correlation:")
    for k, row in zip(r.fitted, r.correlation):
        lines.append(f"{k:>4} " + " ".join(f"{v:6.2f}" for v in row))
    for e, hold, train in zip(r.experiments, r.fit_percent, r.fit_percent_train):
        fmt = ", ".join(f"{s} {hold[s]:.1f} %" for s in SIGNALS)
        lines.append(
            f"fit (NRMSE) on held-out data, {e.name}: {fmt} (fitted part: "
            + ", ".join(f"{s} {train[s]:.1f} %" for s in SIGNALS)
            + ")"
        )
        lines += [f"  note: {n}" for n in e.notes]
    return "\n".join(lines)


def preset_toml(r: Identification, sources: list[str]) -> str:
    """The fitted plant as a preset file (``--preset-file``); fitted values carry
    their standard error in ``[uncertainty]``.

    Parameters
    ----------
    r : Identification
        The identification.
    sources : list of str
        The data files, named in the header.

    Returns
    -------
    str
        The TOML.
    """
    lines = [
        "# invpend preset written by `invpend identify` from " + ", ".join(sources),
        "# use it with any command: --preset-file FILE (or plant.preset_file in a scenario)",
        "[parameters]",
    ]
    for k, v in r.params.as_dict().items():
        tag = "fitted" if k in r.fitted else "fixed"
        lines.append(f"{k} = {v!r}  # {tag} [{UNITS[k]}]")
    if r.motor is not None:
        lines.append("\n[motor]")
        for k, v in r.motor.as_dict().items():
            tag = "fitted" if k in r.fitted else "fixed"
            lines.append(f"{k} = {v!r}  # {tag} [{UNITS[k]}]")
    lines.append("\n[uncertainty]  # standard errors of the fitted values, same units")
    for k in r.fitted:
        lines.append(f"{k} = {r.std_errors[k]!r}")
    return "\n".join(lines) + "\n"


def robustness_toml(r: Identification, preset_path: str) -> str:
    """A robustness sweep spec: the nominal LQR on plants drawn from the fitted
    normal uncertainty (spread = standard error / estimate of each fitted M, m,
    b, l, I).

    Parameters
    ----------
    r : Identification
        The identification.
    preset_path : str
        The preset file the sweep's plant reads.

    Returns
    -------
    str
        The sweep TOML.
    """
    spread = {k: r.std_errors[k] / abs(r.estimates[k]) for k in r.fitted if k in ("M", "m", "b", "l", "I")}
    body = ", ".join(f"{k} = {v:.6g}" for k, v in spread.items())
    return "\n".join(
        [
            'name = "identified-robustness"',
            "description = \"The LQR designed on the identified plant, on 500 plants drawn from the fit's "
            'normal uncertainty (relative standard errors)"',
            'kind = "robustness"',
            "",
            "[scenario]",
            f"plant = {{ preset_file = {preset_path!r} }}",
            'controller = { type = "lqr" }',
            "simulation = { duration = 10.0 }",
            "",
            "[robustness]",
            "samples = 500",
            "seed = 1",
            'distribution = "normal"',
            f"spread = {{ {body} }}",
            "theta0 = 0.2",
            "",
        ]
    )
