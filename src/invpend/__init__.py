"""invpend: model and control the cart-pole inverted pendulum.

One way in to the simulation, the rest internal:

- :func:`simulate` ``(loop, z0, *, duration, ...)``: one run of a closed :class:`Loop`, continuous or
  sampled controller (:func:`invpend.sim.loop.simulate`);
- :func:`simulate_many` ``(controller, z0, *, params, duration, ...)``: many runs at once
  (:func:`invpend.sim.batch.simulate_many`);
- :func:`step` ``(z, u, dt, params=None, ...)``: the plant under a held force for one period, for code
  that owns its loop (environments, MPC): one state (4,) or N states (N, 4);
- :func:`tune` ``(spec, *, seed=None, ...)``: a controller's free gains or weights tuned to a requirement
  sheet on the nonlinear plant over sampled plants (:func:`invpend.tuning.tune`).

The numerical core imports numpy, scipy and python-control only; plotting lives in
:mod:`invpend.plotting`.  Importing the package is light: the simulation (numba) is imported on
first use of these names.
"""

from .errors import DesignError, InputFileError, InvpendError, ModelError, ParameterError
from .params import PRESETS, PROBLEM4, Params

__version__ = "0.1.0"

__all__ = [
    "Loop",
    "simulate",
    "simulate_many",
    "step",
    "PRESETS",
    "PROBLEM4",
    "DesignError",
    "InputFileError",
    "InvpendError",
    "ModelError",
    "ParameterError",
    "Params",
    "__version__",
    "tune",
]


#: the names imported on first use (numba and the engine are not imported with the package)
_LAZY = {"Loop": ("invpend.sim.blocks", "Loop"), "simulate": ("invpend.sim.loop", "simulate"),
         "simulate_many": ("invpend.sim.batch", "simulate_many"), "tune": ("invpend.tuning", "tune")}  # fmt: skip


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'invpend' has no attribute {name!r}")


def step(z, u, dt: float, params=None, **options):
    """The plant's state after ``dt`` [s] with the input ``u`` held: one state or N at once.

    ``z`` of shape (4,) (``u`` a float): :func:`invpend.sim.stepper.step`; ``z`` of shape (N, 4)
    (``u`` of shape (N,) or a float, ``params`` one :class:`Params` or an (N, 7) array of rows):
    :func:`invpend.sim.stepper.step_many`, in one compiled call on threads.  ``options`` are theirs
    (``input``, ``rtol``, ``atol``; ``out`` for N states).

    Parameters
    ----------
    z : array_like, shape (4,) or (N, 4)
        State(s) [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]] (problem4 convention).
    u : float or array_like, shape (N,)
        The held input(s): force [N] (or cart acceleration [m/s^2] with ``input="acceleration"``).
    dt : float
        How long it is held [s], > 0.
    params : Params or ndarray, shape (N, 7), optional
        The plant(s); Problem 4's by default.
    **options
        Keyword options of :func:`~invpend.sim.stepper.step` / :func:`~invpend.sim.stepper.step_many`.

    Returns
    -------
    ndarray, shape (4,) or (N, 4)
        The state(s) after ``dt`` [rad, rad/s, m, m/s]; NaN where the integration broke down.
    """
    import numpy as np

    from .sim import stepper

    if np.ndim(z) == 1:
        return stepper.step(z, u, dt, params, **options)
    return stepper.step_many(z, u, dt, params, **options)
