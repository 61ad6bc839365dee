"""The options of the environments, validated once when an environment is made
(nothing here runs per step): the typed specs of :mod:`invpend.specs.env_spec`
(every option's default and bounds), resolved into what the environment and its
compiled step read."""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import conventions
from ..params import PARAMETER_NAMES, Params, with_pendulum
from ..sim.settings import ATOL, RTOL
from ..specs.env_spec import CONSTRAINTS, ENV_SPECS, GYMNASIUM_CARTPOLE, EnvSpec, validate
from . import _kernels as k

__all__ = ["CONSTRAINTS", "ENV_SPECS", "GYMNASIUM_CARTPOLE", "EnvConfig", "configure", "obs_permutation"]

OBS = conventions.GYMNASIUM

_REWARD_CODES = {"alive": k.ALIVE, "quadratic": k.QUADRATIC, "smooth": k.SMOOTH_UPRIGHT, "sutton-barto": k.SUTTON_BARTO}
_TERMINATION = {"balance": k.TERM_LIMITS, "swingup": k.TERM_NEVER, "gymnasium": k.TERM_GYMNASIUM}


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """One environment's options (SI units), validated.

    ``base`` is the plant before the pendulum model is applied (randomised
    fields replace its values at each reset); ``params`` the nominal plant.
    ``Q`` is in the observation's order [x, x_dot, theta, theta_dot].

    Parameters
    ----------
    task : str
        ``balance``, ``swingup`` or ``gymnasium``.
    base : Params
        The plant before the pendulum model (SI units).
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod`` (:data:`invpend.params.PENDULUMS`).
    dt : float
        Control period [s]: the force is held over it.
    integrator : str
        ``exact`` (the DOP853 pair at the engine's tolerances), or Gymnasium's ``euler`` or ``semi-implicit``.
    max_force : float
        Force limit F_max [N].
    x_limit : float
        Track half-length [m].
    theta_limit : float
        Fall angle [rad].
    reward : str
        The reward (``alive``, ``quadratic``, ``smooth``, ``sutton-barto``, as the task allows).
    Q : ndarray, shape (4, 4)
        Weight of the quadratic reward on the observation [x, x_dot, theta, theta_dot].
    R : float
        Weight of the quadratic reward on the force [1/N^2].
    obs_noise : ndarray, shape (4,)
        Standard deviations of the sensor noise, observation order [m, m/s, rad, rad/s].
    action_delay : bool
        Each step applies the previous step's action.
    randomize : tuple of (str, float, float)
        ``(name, low, high)`` per parameter drawn uniformly at each reset (SI units).
    action : str
        ``force``: actions are the force [N] in [-max_force, max_force]; ``normalized``: in
        [-1, 1], times max_force (``discrete`` for the bridge's 0 / 1).
    obs_dtype : str
        ``float32`` or ``float64``, the observations' dtype.
    constraints : tuple of (str, float)
        ``(name, bound)`` of the constraints reported each step, in the order track [m],
        angle [rad], force [N] (empty: none, and the info dict stays empty).
    on_violation : str
        ``cost`` (reported only) or ``terminate`` (a violation ends the episode).
    end_stop_penalty : float
        Subtracted from the reward at each step the cart ends at an end stop (SwingUp) [reward].
    """

    task: str
    base: Params
    pendulum: str
    dt: float
    integrator: str
    max_force: float
    x_limit: float
    theta_limit: float
    reward: str
    Q: np.ndarray
    R: float
    obs_noise: np.ndarray
    action_delay: bool
    randomize: tuple[tuple[str, float, float], ...]
    action: str
    obs_dtype: str
    constraints: tuple[tuple[str, float], ...]
    on_violation: str
    end_stop_penalty: float

    @property
    def end_stops(self) -> bool:
        """Whether the track ends are inelastic stops (SwingUp) rather than a termination."""
        return self.task == "swingup"

    @property
    def params(self) -> Params:
        """The nominal plant: ``base`` with the pendulum model applied."""
        return with_pendulum(self.base, self.pendulum)

    def task_array(self) -> np.ndarray:
        """The task array the compiled step reads (layout in ``_kernels``)."""
        perm, sign = obs_permutation()
        return k.task_array(
            dt=self.dt,
            integrator=k.INTEGRATORS[self.integrator],
            rtol=RTOL,
            atol=ATOL,
            max_force=self.max_force,
            x_limit=self.x_limit,
            theta_limit=self.theta_limit,
            reward=_REWARD_CODES[self.reward],
            termination=_TERMINATION[self.task],
            end_stops=self.end_stops,
            wrap=self.task == "swingup",
            R=self.R,
            perm=perm,
            sign=sign,
            Qc=self.canonical_Q(),
        )

    def canonical_Q(self) -> np.ndarray:
        """Q for the problem4 state: z' (T' Q T) z = o' Q o with o = T z."""
        T = OBS.from_canonical
        return np.ascontiguousarray(T.T @ self.Q @ T)

    def draw_params(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 7) parameter rows [M, m, b, l, I, g, c]: each randomised field
        uniform in its range (drawn in PARAMETER_NAMES order from ``rng``),
        then the pendulum model.

        Parameters
        ----------
        rng : numpy.random.Generator
            The environment's seeded generator.
        n : int
            How many plants.

        Returns
        -------
        ndarray, shape (n, 7)
            Rows [M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]].
        """
        draws = {name: rng.uniform(lo, hi, size=n) for name, lo, hi in self.randomize}
        rows = np.empty((n, 7))
        for i in range(n):
            p = with_pendulum(self.base.replace(**{f: float(v[i]) for f, v in draws.items()}), self.pendulum)
            rows[i] = (p.M, p.m, p.b, p.l, p.I, p.g, p.c)
        return rows


def configure(task: str, **options) -> EnvConfig:
    """Validate the options of ``task`` ("balance", "swingup", "gymnasium") and resolve them.

    Every option, its default and its bounds are the fields of the task's spec
    (:data:`invpend.specs.env_spec.ENV_SPECS`; the environments' docstrings list them).

    Parameters
    ----------
    task : str
        ``balance``, ``swingup`` or ``gymnasium``.
    **options : object
        The make options (``gymnasium.make(id, **options)``).

    Returns
    -------
    EnvConfig
        The validated options, defaults filled in, resolved.
    """
    return from_spec(task, validate(task, options))


def from_spec(task: str, spec: EnvSpec) -> EnvConfig:
    """The resolved options of a validated spec.

    Parameters
    ----------
    task : str
        ``balance``, ``swingup`` or ``gymnasium``.
    spec : EnvSpec
        The validated options.

    Returns
    -------
    EnvConfig
        What the environment and its compiled step read.
    """
    return EnvConfig(
        task=task,
        base=spec.base(),
        pendulum=spec.pendulum,
        dt=spec.dt,
        integrator=spec.integrator,
        max_force=spec.max_force,
        x_limit=spec.x_limit,
        theta_limit=spec.theta_limit,
        reward=spec.reward,
        Q=np.array(spec.Q),
        R=spec.R,
        obs_noise=np.array(spec.obs_noise),
        action_delay=spec.action_delay,
        randomize=tuple((name, *spec.randomize[name]) for name in _in_order(spec.randomize)),
        action=spec.action,
        obs_dtype=spec.obs_dtype,
        constraints=spec.constraint_bounds(),
        on_violation=spec.on_violation,
        end_stop_penalty=spec.end_stop_penalty,
    )


def _in_order(randomize: dict) -> list[str]:
    """The randomised parameters in PARAMETER_NAMES order (the order they are drawn in)."""
    return [name for name in PARAMETER_NAMES if name in randomize]


def obs_permutation() -> tuple[np.ndarray, np.ndarray]:
    """(perm, sign) with obs[i] = sign[i] * z_problem4[perm[i]], from the
    ``gymnasium`` convention's signed permutation."""
    T = OBS.from_canonical
    perm = np.argmax(np.abs(T), axis=1).astype(np.int64)
    sign = T[np.arange(4), perm].astype(float)
    return perm, sign
