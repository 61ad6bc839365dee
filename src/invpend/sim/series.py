"""Simulate the plant through a measured input series: the input held between
its samples (zero-order hold) at the series' own, possibly uneven, time stamps.

    Z = simulate_series(t, u, z0, params)          # (n, 4), Z[0] = z0

Each interval [t[k], t[k+1]) is one call of the stepper's compiled
:func:`invpend.sim.stepper.advance` (the engine's Dormand-Prince pair, exact
integration of the held input), so the result is what the real plant does with
a digital drive that holds its output.  :func:`simulate_jobs` runs many such
simulations (different parameters, initial states, experiments) in one
compiled call on threads: the finite-difference Jacobian of an identification
is one call.

States are in the problem4 convention: z = [theta, theta_dot, x, x_dot].
"""

from __future__ import annotations

import os

import numpy as np
from numba import njit, prange

from ..errors import ModelError
from ..params import Params
from .compiling import load_or_say
from .settings import ATOL, RTOL
from .stepper import _N_STAGES, _force_input, advance, param_rows


@njit(cache=True)
def _series(par, gain, z0, t, u, force_input, rtol, atol, K, y_tmp, out):
    """out[0] = z0, out[k+1] = the state after holding gain*u[k] over [t[k], t[k+1]).
    Returns False when the integration broke down (the rest is NaN)."""
    n = t.shape[0]
    for i in range(4):
        out[0, i] = z0[i]
    for k in range(n - 1):
        steps = advance(par, out[k], gain * u[k], t[k + 1] - t[k], force_input, rtol, atol, K, y_tmp, out[k + 1])
        if steps < 0 or not np.isfinite(out[k + 1, 0]):
            for j in range(k + 1, n):
                for i in range(4):
                    out[j, i] = np.nan
            return False
    return True


@njit(cache=True)
def _job(j, P, G, Z0, job_series, T, U, starts, force_input, rtol, atol, out_starts, out):
    e = job_series[j]
    s0 = starts[e]
    s1 = starts[e + 1]
    o = out_starts[j]
    K = np.empty((_N_STAGES + 1, 4))
    y_tmp = np.empty(4)
    _series(P[j], G[j], Z0[j], T[s0:s1], U[s0:s1], force_input, rtol, atol, K, y_tmp, out[o : o + s1 - s0])


@njit(cache=True, parallel=True)
def _jobs(P, G, Z0, job_series, T, U, starts, force_input, rtol, atol, out_starts, out):
    for j in prange(P.shape[0]):
        _job(j, P, G, Z0, job_series, T, U, starts, force_input, rtol, atol, out_starts, out)


@njit(cache=True)
def _jobs_serial(P, G, Z0, job_series, T, U, starts, force_input, rtol, atol, out_starts, out):
    for j in range(P.shape[0]):
        _job(j, P, G, Z0, job_series, T, U, starts, force_input, rtol, atol, out_starts, out)


#: fewer jobs than this run on the calling thread: waking worker threads costs more than
#: it saves for one or two series (and, on a loaded machine, a scheduler time slice)
PARALLEL_MIN_JOBS = 4
#: threads only while the 1-minute load average is below this many times the usable cores
PARALLEL_MAX_LOAD = 1.5


def parallel_pays(n_jobs: int) -> bool:
    """Whether :func:`simulate_jobs` should spread ``n_jobs`` simulations over numba's threads.

    Not for fewer than :data:`PARALLEL_MIN_JOBS`, and not while the machine has no idle core
    (load average >= :data:`PARALLEL_MAX_LOAD` x cores): then the workers are preempted by
    other processes and the parallel region waits for the last of them.  Measured on the
    2-core machine at a load of 12.8 (benchmarks/bench_identify.py --threads): the
    4-parameter fit took 2.60 s median wall (0.73 s CPU) on one thread, 4.47 s (0.82 s)
    on two.  The results are the same either way (each job is computed alone).

    Parameters
    ----------
    n_jobs : int
        The number of simulations in the call.

    Returns
    -------
    bool
    """
    if n_jobs < PARALLEL_MIN_JOBS:
        return False
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        load = os.getloadavg()[0]
    except OSError:  # no load average (some platforms): threads as numba has them
        return True
    return load < PARALLEL_MAX_LOAD * cores


def _check_series(t, u) -> tuple[np.ndarray, np.ndarray]:
    t = np.ascontiguousarray(t, dtype=float)
    u = np.ascontiguousarray(u, dtype=float)
    if t.ndim != 1 or t.shape != u.shape or t.shape[0] < 2:
        raise ModelError(f"t and u must be 1-d of one length >= 2, got shapes {t.shape} and {u.shape}")
    if not np.all(np.diff(t) > 0):
        raise ModelError("t must be strictly increasing")
    return t, u


def simulate_series(
    t,
    u,
    z0,
    params: Params | np.ndarray | None = None,
    *,
    gain: float = 1.0,
    input: str = "force",
    rtol: float = RTOL,
    atol: float = ATOL,
) -> np.ndarray:
    """States at the time stamps ``t`` [s] with ``gain * u[k]`` held on [t[k], t[k+1]).

    Parameters
    ----------
    t : array_like, shape (n,)
        Strictly increasing time stamps [s], any spacing.
    u : array_like, shape (n,)
        Input samples; ``gain * u`` is the force [N] (or cart acceleration
        [m/s^2] with ``input="acceleration"``).  ``u[-1]`` is not used.
    z0 : array_like, shape (4,)
        State at ``t[0]``: [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]] (problem4 convention).
    params : Params or array of shape (1, 7)
        The plant; rows [M, m, b, l, I, g, c] as in :mod:`invpend.sim.stepper`.
    gain : float
        Input gain, e.g. a motor's N Kt/(R r) [N/V] for a voltage series.
    input : {"force", "acceleration"}
        What ``gain * u`` is.
    rtol, atol : float
        Integration tolerances (atol in the states' units).

    Returns
    -------
    ndarray, shape (n, 4)
        The states [rad, rad/s, m, m/s] at ``t``; NaN from where the integration broke down.
    """
    t, u = _check_series(t, u)
    z0 = np.ascontiguousarray(z0, dtype=float)
    if z0.shape != (4,):
        raise ModelError(f"z0 must have 4 entries [theta, theta_dot, x, x_dot], got shape {z0.shape}")
    out = np.empty((t.shape[0], 4))
    args = (param_rows(params, 1), np.array([float(gain)]), z0[None, :], np.zeros(1, dtype=np.int64), t, u,
            np.array([0, t.shape[0]], dtype=np.int64), _force_input(input), rtol, atol, np.zeros(1, dtype=np.int64),
            out)  # fmt: skip
    load_or_say(_jobs_serial, args)  # the first call: from numba's cache, or say that it compiles
    _jobs_serial(*args)
    return out


class SeriesSet:
    """Several input series (experiments) laid end to end for :func:`simulate_jobs`.

    Parameters
    ----------
    series : list of (ndarray, ndarray)
        ``(t, u)`` per experiment: time stamps [s] and input samples, as :func:`simulate_series`.
    """

    def __init__(self, series: list[tuple[np.ndarray, np.ndarray]]):
        checked = [_check_series(t, u) for t, u in series]
        self.lengths = np.array([t.shape[0] for t, _ in checked], dtype=np.int64)
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)]).astype(np.int64)
        self.T = np.concatenate([t for t, _ in checked])
        self.U = np.concatenate([u for _, u in checked])

    def __len__(self) -> int:
        return self.lengths.shape[0]


def simulate_jobs(
    series: SeriesSet,
    P: np.ndarray,
    G: np.ndarray,
    Z0: np.ndarray,
    job_series: np.ndarray,
    *,
    input: str = "force",
    rtol: float = RTOL,
    atol: float = ATOL,
    parallel: bool | None = None,
) -> list[np.ndarray]:
    """Job j simulates series ``job_series[j]`` with parameter row ``P[j]``
    (shape (J, 7)), gain ``G[j]`` and initial state ``Z0[j]``; all jobs in one
    compiled call, on numba's threads when ``parallel`` (None: when :func:`parallel_pays`).
    Returns the J state arrays (n_e, 4).

    Parameters
    ----------
    series : SeriesSet
        The input series.
    P : ndarray, shape (J, 7)
        Parameter rows [M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]].
    G : array_like, shape (J,)
        Input gain of each job (1 for a force series, [N/V] for a voltage one).
    Z0 : array_like, shape (J, 4)
        Initial states [rad, rad/s, m, m/s].
    job_series : array_like of int, shape (J,)
        Which series each job runs.
    input : {"force", "acceleration"}
        What ``gain * u`` is.
    rtol, atol : float
        Integration tolerances (atol in the states' units).
    parallel : bool or None
        Run the jobs on numba's threads (True), on the calling thread (False), or as
        :func:`parallel_pays` says (None).  The results are the same bit for bit.

    Returns
    -------
    list of ndarray
        Per job, the states at its series' time stamps, shape (n_e, 4).
    """
    P = np.ascontiguousarray(P, dtype=float)
    J = P.shape[0]
    if P.shape != (J, 7):
        raise ModelError(f"P must have shape (J, 7), got {P.shape}")
    G = np.ascontiguousarray(np.broadcast_to(np.asarray(G, dtype=float), (J,)))
    Z0 = np.ascontiguousarray(np.broadcast_to(np.asarray(Z0, dtype=float), (J, 4)))
    job_series = np.ascontiguousarray(job_series, dtype=np.int64)
    if job_series.shape != (J,) or job_series.min(initial=0) < 0 or job_series.max(initial=0) >= len(series):
        raise ModelError(f"job_series must hold J={J} indices of the {len(series)} series")
    n = series.lengths[job_series]
    out_starts = np.concatenate([[0], np.cumsum(n)]).astype(np.int64)
    out = np.empty((int(out_starts[-1]), 4))
    kernel = _jobs if (parallel_pays(J) if parallel is None else parallel) else _jobs_serial
    args = (P, G, Z0, job_series, series.T, series.U, series.starts, _force_input(input), rtol, atol, out_starts, out)
    load_or_say(kernel, args)  # the first call: from numba's cache, or say that it compiles
    kernel(*args)
    return [out[out_starts[j] : out_starts[j + 1]] for j in range(J)]


def warm() -> None:
    """Compile the series kernels (``invpend identify``'s simulator) once, or load numba's cache:
    the serial and the threaded one, on a two-sample series."""
    t = np.array([0.0, 0.01, 0.02])
    series = SeriesSet([(t, np.zeros(3))])
    row = np.array([[1.0, 0.1, 0.0, 0.5, 0.0, 9.81, 0.0]])
    for parallel in (False, True):
        simulate_jobs(series, row, [1.0], [[0.1, 0.0, 0.0, 0.0]], [0], parallel=parallel)
