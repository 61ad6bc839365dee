"""What "caught" means in a sweep beyond the run's end state: the slowest mode the motion shows (of
the linearised closed loop) has had time to decay within the run."""

from __future__ import annotations

import math

import numpy as np

from ..models import linear
from ..models.nonlinear import accelerations_core
from ..params import PARAMETER_NAMES, Motor, Params
from .sweep_plan import Job, Rows


def slowest_motion_rate(ctrl, params, *, input: str = "force", motor: Motor | None = None) -> float:
    """The largest real part [1/s] among the modes of the linearised closed loop (about upright, cart at
    rest) that the motion (theta, theta', x') shows.

    The cart position is left out: a loop that does not feed it back may stop the cart anywhere.  The angle-only
    PID's loop has its slowest such mode at -0.00024 1/s (T2's poles): its cart is still accelerating after
    a 10 s run, and passes through rest only by chance.
    """
    plant = linear.matrices(params, input=input, motor=motor)
    A, B = plant.A, plant.B
    nc = ctrl.n_states
    Acl = A + B @ ctrl.Dc.reshape(1, 5)[:, :4]  # u = Dc [z; r] + Cc xc, xc' = Ac xc + Bc [z; r]
    if nc:
        Ac, Bc, Cc = ctrl.Ac.reshape(nc, nc), ctrl.Bc.reshape(nc, 5)[:, :4], ctrl.Cc.reshape(1, nc)
        Acl = np.block([[Acl, B @ Cc], [Bc, Ac]])
    w, V = np.linalg.eig(Acl)
    # a mode is seen in the motion when its eigenvector has a theta, theta' or x' component
    seen = w.real[np.linalg.norm(V[[0, 1, 3]], axis=0) > 1e-8 * np.linalg.norm(V, axis=0)]
    return float(seen.max()) if seen.size else -math.inf


def _plant_matrices(pars: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A (n, 4, 4) and B (n, 4, 1) of the force-input plant about upright, one per parameter row
    [M, m, b, l, I, g, c]: the complex-step Jacobian of :func:`accelerations_core` (exact to
    rounding; tests/test_sweep_scale.py compares it with :func:`invpend.models.linear.matrices`)."""
    n = pars.shape[0]
    A = np.zeros((n, 4, 4))
    B = np.zeros((n, 4, 1))
    A[:, 0, 1] = A[:, 2, 3] = 1.0
    h = 1e-30
    cols = pars.T.astype(complex)
    zero, step = np.zeros(n, dtype=complex), np.full(n, 1j * h)
    # (theta, theta', x', F) perturbed one at a time; the column of A (or B) each gives
    for k, (target, col) in enumerate(((A, 0), (A, 1), (A, 3), (B, 0))):
        th, thd, xd, u = (step if k == j else zero for j in range(4))
        thdd, xdd = accelerations_core(*cols, th, thd, xd, u, True)
        target[:, 1, col] = thdd.imag / h
        target[:, 3, col] = xdd.imag / h
    return A, B


def slowest_motion_rates(ctrls, pars: np.ndarray) -> np.ndarray:
    """:func:`slowest_motion_rate` of many runs of the force-input plant at once, by one stacked
    eigen-decomposition of the distinct (controller, plant) pairs.

    Parameters
    ----------
    ctrls : list of Controller
        One per run, all with the same number of states.
    pars : ndarray (n, 7)
        Parameter rows [M, m, b, l, I, g, c] (SI: [kg], [kg], [N s/m], [m], [kg m^2], [m/s^2], [N m s/rad]).

    Returns
    -------
    ndarray (n,)
        The largest real part [1/s] among the modes the motion shows, per run.
    """
    keys = {}
    idx = np.empty(len(ctrls), dtype=np.int64)
    for i, (c, par) in enumerate(zip(ctrls, pars)):
        idx[i] = keys.setdefault((id(c), par.tobytes()), len(keys))
    first = np.zeros(len(keys), dtype=np.int64)
    first[idx[::-1]] = np.arange(len(ctrls))[::-1]
    cs = [ctrls[i] for i in first]
    A, B = _plant_matrices(np.asarray(pars, dtype=float)[first])
    nc = cs[0].n_states
    Dc = np.stack([c.Dc.reshape(1, 5)[:, :4] for c in cs])
    Acl = A + B @ Dc  # u = Dc [z; r] + Cc xc, xc' = Ac xc + Bc [z; r]
    if nc:
        Ac = np.stack([c.Ac.reshape(nc, nc) for c in cs])
        Bc = np.stack([c.Bc.reshape(nc, 5)[:, :4] for c in cs])
        Cc = np.stack([c.Cc.reshape(1, nc) for c in cs])
        Acl = np.concatenate([np.concatenate([Acl, B @ Cc], axis=2), np.concatenate([Bc, Ac], axis=2)], axis=1)
    w, V = np.linalg.eig(Acl)
    seen = np.linalg.norm(V[:, [0, 1, 3]], axis=1) > 1e-8 * np.linalg.norm(V, axis=1)
    rates = np.where(seen, w.real, -np.inf).max(axis=1)
    return rates[idx]


def _rest_reachable(rows: Rows, job: Job) -> np.ndarray:
    """Per run: the slowest mode the motion shows decays within the run (time constant <= duration).
    The force plant (the usual sweep) in one stacked eigen-decomposition, the other inputs run by run."""
    if job.input == "force" and job.motor is None:
        return slowest_motion_rates(rows.ctrls, rows.pars) < -1.0 / job.duration
    cache: dict = {}
    out = np.zeros(len(rows.ctrls), dtype=bool)
    for i, (c, par) in enumerate(zip(rows.ctrls, rows.pars)):
        key = (id(c), par.tobytes())
        if key not in cache:
            p = Params(**dict(zip(PARAMETER_NAMES, map(float, par))))
            cache[key] = slowest_motion_rate(c, p, input=job.input, motor=job.motor) < -1.0 / job.duration
        out[i] = cache[key]
    return out


CAUGHT_MEANS = (
    "completed with |theta|, |theta'| < 0.01 and the cart stopped (|x'| < 0.05 m/s) at the end, in a loop whose "
    "slowest mode seen in theta, theta', x' (linearised) has a time constant no longer than the run"
)


def _time_constant(rate: float) -> float | None:
    """1/|rate| [s] of a decaying mode; None (not a number) if it does not decay."""
    return -1.0 / rate if rate < 0 else None


__all__: list[str] = []  # reached through invpend.app.sweeps
