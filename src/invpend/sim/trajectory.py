"""A simulated run: :class:`Trajectory`, the plant state and the signals by name on the output times.

The result of :func:`invpend.sim.loop.simulate` (and, extended with the solver's record, of the
sampled loop, :class:`invpend.sim.sampled.SampledTrajectory`).  States are in the ``problem4``
convention; :meth:`Trajectory.column` also gives phi = -theta.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..conventions import state_column, state_from_names
from ..errors import ModelError
from .settings import STATES

if TYPE_CHECKING:
    from .blocks import Loop


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A simulated run.

    Attributes
    ----------
    loop : Loop
        The loop that ran.
    t : ndarray
        Output times [s] (up to the event, if one stopped the run).
    z : ndarray, shape (len(t), 4)
        Plant state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]] (problem4 convention).
    xc : ndarray
        Controller states (for a sampled controller: the state its held output
        was computed from), e.g. an observer's estimate.
    u : ndarray
        Controller output after saturation: force [N] (the motor voltage [V] with
        the voltage input, the cart acceleration [m/s^2] with that input).
    d : ndarray
        Disturbance force [N].
    event : str or None
        "fell", "left the track" or "diverged"; None if the run completed.
    event_time : float or None
        When the event happened [s].
    n_steps : int
        Integrator steps taken.
    n_rhs : int
        Right-hand-side evaluations.
    switch_time : float or None
        Swing-up hand-over time [s].
    switch_state : ndarray or None
        Plant state at the hand-over [rad, rad/s, m, m/s].
    switch_force : float or None
        The catching controller's first output at the hand-over, after saturation (the unit of
        :attr:`u`); None where the run did not record one.
    """

    loop: Loop
    t: np.ndarray
    z: np.ndarray
    xc: np.ndarray
    u: np.ndarray
    d: np.ndarray
    event: str | None
    event_time: float | None
    n_steps: int
    n_rhs: int
    switch_time: float | None = None
    #: plant state at the hand-over (swing-up)
    switch_state: np.ndarray | None = None
    #: the catching controller's first output at the hand-over (the engine records it)
    switch_force: float | None = None

    def column(self, name: str) -> np.ndarray:
        """One signal by name, on :attr:`t`.

        Parameters
        ----------
        name : str
            A state (``theta`` [rad], ``theta_dot`` [rad/s], ``x`` [m], ``x_dot`` [m/s]),
            ``phi``/``phi_dot`` (= -theta), ``theta_wrapped`` (to (-pi, pi]), ``u``, ``d`` or
            ``F`` = u + d [N].

        Returns
        -------
        ndarray
            The signal.
        """
        if name in STATES:
            return self.z[:, STATES.index(name)]
        if name == "theta_wrapped":
            return np.arctan2(np.sin(self.z[:, 0]), np.cos(self.z[:, 0]))
        if name in ("phi", "phi_dot"):
            return state_column(self.z, name)
        if name in ("u", "d"):
            return getattr(self, name)
        if name == "F":
            if self.loop.motor is not None:  # the motor's force at the cart, F = gain V - damping x'
                mot = self.loop.motor
                return mot.force_gain * self.u - mot.damping * self.z[:, 3] + self.d
            return self.u + self.d
        raise ModelError(f"unknown trajectory column {name!r}")

    @property
    def final_state(self) -> dict[str, float]:
        """The last state; with swing-up the angle is wrapped to (-pi, pi] (2 pi is upright too)."""
        out = {name: float(self.z[-1, i]) for i, name in enumerate(STATES)}
        if self.loop.swing_up is not None:
            out["theta"] = float(np.arctan2(np.sin(out["theta"]), np.cos(out["theta"])))
        return out

    @property
    def max_abs_u(self) -> float:
        """Largest ``|u|``, the controller force after saturation [N], the hand-over's included.

        At a swing-up's hand-over the force jumps to the catching LQR's first (largest) output,
        between two output rows: a row 2 ms later is 0.2 N less (issue 26).
        """
        peak = float(np.max(np.abs(self.u))) if self.u.size else 0.0
        return peak if self.switch_force is None else max(peak, abs(self.switch_force))


def _initial(z0) -> np.ndarray:
    if isinstance(z0, dict):
        return state_from_names(z0)
    z0 = np.asarray(z0, dtype=float).reshape(-1)
    if z0.size != 4:
        raise ModelError(f"the initial state needs 4 values [theta, theta_dot, x, x_dot], got {z0.size}")
    return z0
