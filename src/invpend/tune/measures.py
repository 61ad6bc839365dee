"""Response measures of many runs at once, on their output grid: what the time-domain
requirements bound.

Every measure is a worst-direction number (larger is worse, except ``catch``) and ``inf`` for a
run that stopped (fell, left the track) or never settled: a requirement on it is then violated.
On a grid, a settling time is the first sample after the last one outside the band (an upper
bound of the crossing), an overshoot or a peak the largest sample (tuned designs are checked
again on the scenario's own output grid).
"""

from __future__ import annotations

import numpy as np

#: the settling band: 2 % of the step
BAND = 0.02


def _signal(z: np.ndarray, signal: str, z0: np.ndarray, reference: float):
    """(y (R, k), target, step) of ``signal``: the cart against its reference, or the angle back to 0."""
    if signal == "x":
        return z[:, :, 2], reference, reference - z0[2]
    return z[:, :, 0], 0.0, -z0[0]


def _settling_time(t, y, target, step) -> np.ndarray:
    """From when on |y - target| stays within 2 % of |step| [s].

    A run still outside the band at its end has not settled: its value is the run's length times
    (1 + its distance from the band's edge in band widths), larger the further it is, so that a
    search can tell a nearly settled run from a wild one (any such value exceeds the run's length)."""
    band = BAND * abs(step)
    e = np.abs(y - target)
    out = e > band
    k = t.size
    last = k - 1 - np.argmax(out[:, ::-1], axis=1)
    ts = np.where(out.any(axis=1), t[np.minimum(last + 1, k - 1)], t[0])
    return np.where(out[:, -1], t[-1] * (1.0 + e[:, -1] / band), ts)


def _overshoot(y, target, step) -> np.ndarray:
    """The largest excursion past the target, in % of |step| (0: none)."""
    past = (y - target) * np.sign(step) / abs(step)
    return np.maximum(0.0, 100.0 * past.max(axis=1))


def _first_crossing(t, f, level) -> np.ndarray:
    """When each row of f first reaches ``level`` [s], linearly interpolated (inf: never)."""
    hit = f >= level
    j = np.argmax(hit, axis=1)
    rows = np.arange(f.shape[0])
    jm = np.maximum(j - 1, 0)
    a, b = f[rows, jm], f[rows, j]
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = np.where(j == 0, t[0], t[jm] + (level - a) / (b - a) * (t[j] - t[jm]))
    return np.where(hit.any(axis=1), tc, np.inf)


def _rise_time(t, y, target, step) -> np.ndarray:
    """From 10 % to 90 % of the step [s], crossings linearly interpolated (inf: 90 % never reached)."""
    frac = (y - (target - step)) / step
    t90 = _first_crossing(t, frac, 0.9)
    return np.where(np.isfinite(t90), t90 - _first_crossing(t, frac, 0.1), np.inf)


def _effort(t, u) -> np.ndarray:
    """The integral of u^2 over the run [N^2 s] (trapezoids on the uniform grid)."""
    u2 = u * u
    return (t[1] - t[0]) * (u2.sum(axis=1) - 0.5 * (u2[:, 0] + u2[:, -1]))


def measures(res, names: list[str], z0, reference: float, req) -> dict[str, np.ndarray]:
    """The measures of a batch of runs that the requirements ``names`` bound, and the effort.

    Parameters
    ----------
    res : invpend.sim.batch.BatchResult
        The runs.
    names : list of str
        The time-domain requirements (``max_abs`` expands to ``max_abs.theta``, ...).
    z0 : ndarray (4,)
        The runs' initial state [rad, rad/s, m, m/s].
    reference : float
        The cart reference [m].
    req : invpend.specs.tune_spec.Requirements
        The requirements (their signals).

    Returns
    -------
    dict of str to ndarray (R,)
        Each measure per run (inf where the run stopped), ``effort`` [N^2 s] and ``completed``.
    """
    # a run that stopped has NaN after its event: whatever its measures come to, they are replaced by inf
    t, zz, uu = res.t, res.z, res.u
    done = res.event == ""
    with np.errstate(invalid="ignore"):
        return _measures(t, zz, uu, done, names, z0, reference, req)


def _measures(t, zz, uu, done, names, z0, reference, req) -> dict:
    out = {"completed": done, "effort": np.where(done, _effort(t, uu), np.inf)}
    for name in names:
        if name == "max_abs":
            for sig, col in (("theta", zz[:, :, 0]), ("x", zz[:, :, 2]), ("u", uu)):
                if getattr(req.max_abs, sig) is not None:
                    out[f"max_abs.{sig}"] = np.where(done, np.abs(col).max(axis=1), np.inf)
            continue
        if name == "catch":
            continue  # its own runs (see evaluate)
        r = getattr(req, name)
        y, target, step = _signal(zz, r.signal, z0, reference)
        if name == "settling_time":
            v = _settling_time(t, y, target, step)
        elif name == "overshoot":
            v = _overshoot(y, target, step)
        elif name == "rise_time":
            v = _rise_time(t, y, target, step)
        else:
            v = np.abs(y[:, -1] - target)
        out[name] = np.where(done, v, np.inf)
    return out
