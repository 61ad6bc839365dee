"""What the environments report beside the reward (the constraint values, their
violations, a cost and the end-stop contact that constrained RL reads, as
safe-control-gym returns them) and what a reset may be asked (a start state,
the bounds of the start draw).  Plain numpy after the compiled step, run only
when the options ask for it.

A constraint's value is g = ``|v|`` - bound for v the cart position x [m] after the
step (``track``), the pole angle theta [rad] after the step (``angle``, wrapped
to [-pi, pi) on SwingUp) or the force the step applied before the limit
(``force`` [N]); it is violated when g >= 0, the bound reached.  The cost is
the number of violated constraints.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium.envs.classic_control import utils as gym_utils

from ..errors import ModelError
from .config import CONSTRAINTS, EnvConfig

#: what ``reset(options=...)`` may hold, by task (SwingUp's start is dm_control's, not a uniform draw)
RESET_OPTIONS = {"balance": ("low", "high", "state"), "gymnasium": ("low", "high", "state"), "swingup": ("state",)}
DEFAULT_BOUNDS = (-0.05, 0.05)


def reset_options(cfg: EnvConfig, options: dict | None, n: int | None = None):
    """``(low, high, state)`` from a reset's options: the start draw's bounds and
    the start state asked for (observation order, (4,) or (n, 4) for n
    environments; None: draw it).

    Parameters
    ----------
    cfg : EnvConfig
        The environment's options.
    options : dict or None
        The reset's options.
    n : int, optional
        The number of environments (a vector environment), None for one.

    Returns
    -------
    tuple of (float, float, ndarray or None)
        low, high, and the state in observation order [x, x_dot, theta, theta_dot].
    """
    if not options:
        return (*DEFAULT_BOUNDS, None)
    if not isinstance(options, dict):
        raise ModelError(f"reset options must be a dict, got {options!r}")
    allowed = RESET_OPTIONS[cfg.task]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ModelError(f"unknown reset option {unknown[0]!r}; this environment takes: {', '.join(allowed)}")
    if "state" not in options:
        low, high = gym_utils.maybe_parse_reset_bounds(options, *DEFAULT_BOUNDS)
        return low, high, None
    if "low" in options or "high" in options:
        raise ModelError("give reset options state or low/high, not both")
    shape = (4,) if n is None else (n, 4)
    try:
        state = np.array(options["state"], dtype=float)
        state = np.broadcast_to(state, shape).copy() if state.shape in ((4,), shape) else None
    except (TypeError, ValueError):
        state = None
    if state is None or not np.all(np.isfinite(state)):
        want = "4 finite numbers" if n is None else f"4 finite numbers or ({n}, 4)"
        raise ModelError(f"reset option state must be {want} [x, x_dot, theta, theta_dot], got {options['state']!r}")
    return (*DEFAULT_BOUNDS, state)


class Signals:
    """The constraint signals and the end-stop penalty of one environment's
    options, computed after each step (single: scalars; vector: arrays).

    Parameters
    ----------
    cfg : EnvConfig
        The environment's options (its ``constraints``, ``on_violation``, ``end_stop_penalty``).
    """

    def __init__(self, cfg: EnvConfig):
        self.names = tuple(name for name, _ in cfg.constraints)
        self.index = np.array([list(CONSTRAINTS).index(name) for name in self.names], dtype=np.int64)
        self.bounds = np.array([bound for _, bound in cfg.constraints])
        self._pairs = tuple(zip(self.index.tolist(), self.bounds.tolist()))
        self.terminate = cfg.on_violation == "terminate"
        self.penalty = cfg.end_stop_penalty
        self.end_stops = cfg.end_stops
        self.wrap = cfg.task == "swingup"
        self.x_limit = cfg.x_limit

    def _values(self, theta, x, force) -> np.ndarray:
        """(N, k) constraint values of N states, only the constraints asked computed."""
        values = np.empty((len(x), len(self.names)))
        for j, (i, bound) in enumerate(zip(self.index, self.bounds)):
            if i == 0:
                v = x
            elif i == 1:
                v = theta - 2 * np.pi * np.floor((theta + np.pi) / (2 * np.pi)) if self.wrap else theta
            else:
                v = force
            np.subtract(np.abs(v), bound, out=values[:, j])
        return values

    def one(self, z, force: float, reward: float, terminated: bool):
        """The signals of a single step.

        Parameters
        ----------
        z : ndarray, shape (4,)
            The state after the step, problem4 order [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
        force : float
            The force the step applied, before the limit [N].
        reward : float
            The step's reward before the end-stop penalty.
        terminated : bool
            Whether the task's own termination ended the episode.

        Returns
        -------
        tuple of (float, bool, dict)
            The reward, the termination and the info of the step.
        """
        contact = self.end_stops and abs(z[2]) >= self.x_limit
        if contact and self.penalty:
            reward -= self.penalty
        if not self.names:
            return reward, terminated, {}
        # in Python floats (numpy on three numbers cost more than the step), the vector form's arithmetic
        theta = float(z[0])
        if self.wrap:
            theta = theta - 2 * math.pi * math.floor((theta + math.pi) / (2 * math.pi))
        v = (abs(float(z[2])), abs(theta), abs(force))
        g = [v[i] - bound for i, bound in self._pairs]
        values = np.array(g)
        violated = values >= 0
        info = {"constraint_values": values, "constraint_violations": violated, "cost": float(sum(q >= 0 for q in g))}
        if self.end_stops:
            info["end_stop"] = bool(contact)
        return reward, terminated or (self.terminate and bool(violated.any())), info

    def vec(self, S, force, reset, reward, terminated, prev_done) -> tuple[dict, int]:
        """The info of a vector step; its reward and termination are changed in place.

        Parameters
        ----------
        S : ndarray, shape (4, N)
            The states after the step, problem4 order [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
        force : ndarray, shape (N,)
            The forces applied, before the limit [N].
        reset : ndarray of bool, shape (N,)
            The rows put at their starts by this step (no signal: masked out, as Gymnasium's vector
            info marks the entries present).
        reward : ndarray, shape (N,)
            The rewards, less the end-stop penalty on return.
        terminated : ndarray of bool, shape (N,)
            The terminations, with those by a violation on return.
        prev_done : ndarray of bool, shape (N,)
            The rows that reset at the next step, those a violation ended added on return.

        Returns
        -------
        tuple of (dict, int)
            The info, and how many more rows finished.
        """
        live = ~reset
        contact = (np.abs(S[2]) >= self.x_limit) & live if self.end_stops else np.zeros_like(live)
        if self.penalty:
            reward -= (self.penalty * contact).astype(reward.dtype)
        if not self.names:
            return {}, 0
        values = self._values(S[0], S[2], force)
        values[reset] = 0.0
        violated = (values >= 0) & live[:, None]
        info = {"constraint_values": values, "constraint_violations": violated, "cost": violated.sum(axis=1) * 1.0}
        if self.end_stops:
            info["end_stop"] = contact
        for key in list(info):
            info["_" + key] = live
        more = 0
        if self.terminate:
            ended = violated.any(axis=1)
            more = int(np.count_nonzero(ended & ~prev_done))
            terminated |= ended
            prev_done |= ended
        return info, more


def finite_high(cfg: EnvConfig) -> np.ndarray:
    """The observation's upper bounds [x, x_dot, theta, theta_dot] (the lower
    ones their negatives): twice the termination thresholds where the episode
    ends (Gymnasium's rule, so that the terminating observation is still
    inside), the track and pi on SwingUp (end stops, a wrapped angle), inf for
    the velocities and wherever Gaussian sensor noise has no bound.

    Parameters
    ----------
    cfg : EnvConfig
        The environment's options.

    Returns
    -------
    ndarray, shape (4,)
        [x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]] upper bounds.
    """
    inf = math.inf
    if cfg.task == "swingup":
        return np.array([inf if np.any(cfg.obs_noise) else cfg.x_limit, inf, math.pi, inf])
    if np.any(cfg.obs_noise):
        return np.full(4, inf)
    return np.array([cfg.x_limit * 2, inf, cfg.theta_limit * 2, inf])
