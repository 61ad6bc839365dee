"""Synthetic experiments: what the engine says a rig would measure.

Used to make the shipped example data (``data/experiments/make.py``), by the
tests and by the benchmark.  Everything is stated: the plant, the input, the
initial state, the noise (white, Gaussian) and the seed.
"""

from __future__ import annotations

import math

import numpy as np

from ..params import Motor, Params
from .data import Experiment


def chirp(t: np.ndarray, amplitude: float, f0: float, f1: float) -> np.ndarray:
    """Linear chirp amplitude sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T))), T = t[-1].

    Parameters
    ----------
    t : ndarray
        Time stamps [s].
    amplitude : float
        Amplitude, in the input's unit ([N] or [V]).
    f0, f1 : float
        Start and end frequencies [Hz].

    Returns
    -------
    ndarray
        The chirp on ``t``.
    """
    T = t[-1] - t[0]
    tt = t - t[0]
    return amplitude * np.sin(2 * math.pi * (f0 * tt + (f1 - f0) * tt**2 / (2 * T)))


def time_stamps(duration: float, rate: float, *, jitter: float = 0.0, rng=None) -> np.ndarray:
    """Stamps k/rate, each moved by a uniform jitter in [-jitter, jitter] [s] (< half a period).

    Parameters
    ----------
    duration : float
        Length [s].
    rate : float
        Sample rate [Hz].
    jitter : float
        Largest time-stamp error [s].
    rng : numpy.random.Generator, optional
        The jitter's generator.

    Returns
    -------
    ndarray
        Time stamps [s], the first 0.
    """
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    if jitter:
        t = t + (rng or np.random.default_rng(0)).uniform(-jitter, jitter, n)
        t[0] = 0.0
    return t


def experiment(
    name: str,
    t: np.ndarray,
    u: np.ndarray,
    z0,
    params: Params,
    *,
    motor: Motor | None = None,
    noise_theta: float = 0.0,
    noise_x: float = 0.0,
    seed: int = 0,
) -> Experiment:
    """Simulate the plant through ``u`` (held between stamps; force [N], or
    voltage [V] with ``motor``) from ``z0`` and add white Gaussian noise of
    standard deviations ``noise_theta`` [rad], ``noise_x`` [m] to the outputs.

    Parameters
    ----------
    name : str
        The experiment's name.
    t : ndarray
        Time stamps [s].
    u : ndarray
        Input held between stamps: force [N], or voltage [V] with ``motor``.
    z0 : array_like, shape (4,)
        Initial state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    params : Params
        The plant.
    motor : Motor, optional
        The motor of a voltage input.
    noise_theta : float
        Standard deviation of the angle noise [rad].
    noise_x : float
        Standard deviation of the position noise [m].
    seed : int
        The noise's seed.

    Returns
    -------
    Experiment
        What a rig would have measured.
    """
    from ..sim.series import simulate_series

    plant = motor.effective(params) if motor is not None else params
    gain = motor.force_gain if motor is not None else 1.0
    Z = simulate_series(t, u, np.asarray(z0, dtype=float), plant, gain=gain)
    rng = np.random.default_rng(seed)
    theta = Z[:, 0] + noise_theta * rng.standard_normal(t.shape[0])
    x = Z[:, 2] + noise_x * rng.standard_normal(t.shape[0])
    return Experiment(
        name=name,
        t=np.asarray(t, dtype=float) - t[0],
        t_offset=float(t[0]),
        u=np.asarray(u, dtype=float),
        input="voltage" if motor is not None else "force",
        theta=theta,
        x=x,
    )


def write_csv(path, e: Experiment, *, header: list[str], offset: float = 0.0) -> None:
    """Write ``e`` as the CSV :func:`invpend.identify.data.read` reads: ``#`` header
    lines, then t (plus ``offset``) [s], u [N] or V [V], x [m], theta [rad].

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    e : Experiment
        The experiment.
    header : list of str
        Comment lines.
    offset : float
        Added to the time stamps [s].
    """
    from pathlib import Path

    col = "u" if e.input == "force" else "V"
    lines = [f"# {h}" for h in header] + [f"t,{col},x,theta"]
    for k in range(e.n):
        lines.append(f"{e.t[k] + offset:.6f},{e.u[k]:.9g},{e.x[k]:.8g},{e.theta[k]:.8g}")
    Path(path).write_text("\n".join(lines) + "\n")
