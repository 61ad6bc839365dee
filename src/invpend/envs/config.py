"""The options of the environments, validated once when an environment is made
(nothing here runs per step)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from .. import conventions
from ..errors import ModelError, ParameterError
from ..params import PARAMETER_NAMES, PENDULUMS, PRESETS, Params, with_pendulum
from . import _kernels as k

#: Gymnasium's CartPole-v1 plant (gymnasium/envs/classic_control/cartpole.py):
#: masscart 1.0, masspole 0.1, length 0.5 ("actually half the pole's length"),
#: gravity 9.8, no friction; its equations are those of a uniform rod
#: (I = m (2 l)^2 / 12, J = I + m l^2 = 4/3 m l^2), so it runs with
#: pendulum="uniform-rod".
GYMNASIUM_CARTPOLE = Params(M=1.0, m=0.1, b=0.0, l=0.5, I=0.0, g=9.8)

OBS = conventions.GYMNASIUM

#: defaults of each task; every one can be changed through ``gymnasium.make(id, **options)``
TASKS: dict[str, dict] = {
    # 10 N motor and +-0.8 m track of the shipped swing-up scenario; Gymnasium's 12 degrees and 20 ms
    "balance": dict(
        preset="problem4",
        pendulum="inertia",
        dt=0.02,
        integrator="exact",
        max_force=10.0,
        x_limit=0.8,
        theta_limit=12 * 2 * math.pi / 360,
        reward="alive",
        obs_dtype="float64",
    ),
    # dm_control's cartpole swingup: 10 ms control period, 10 s episodes, smooth reward
    "swingup": dict(
        preset="problem4",
        pendulum="inertia",
        dt=0.01,
        integrator="exact",
        max_force=10.0,
        x_limit=0.8,
        theta_limit=math.inf,
        reward="smooth",
        obs_dtype="float64",
    ),
    "gymnasium": dict(
        preset="gymnasium",
        pendulum="uniform-rod",
        dt=0.02,
        integrator="euler",
        max_force=10.0,
        x_limit=2.4,
        theta_limit=12 * 2 * math.pi / 360,
        reward="alive",
        obs_dtype="float32",
    ),
}
REWARDS = {"balance": ("alive", "quadratic"), "swingup": ("smooth",), "gymnasium": ("alive", "sutton-barto")}
_REWARD_CODES = {"alive": k.ALIVE, "quadratic": k.QUADRATIC, "smooth": k.SMOOTH_UPRIGHT, "sutton-barto": k.SUTTON_BARTO}
_TERMINATION = {"balance": k.TERM_LIMITS, "swingup": k.TERM_NEVER, "gymnasium": k.TERM_GYMNASIUM}


def _positive(name: str, value, *, allow_inf: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number, got {value!r}") from None
    if not (v > 0 and (allow_inf or math.isfinite(v))) or math.isnan(v):
        raise ModelError(f"{name} must be {'> 0' if allow_inf else 'finite and > 0'}, got {value!r}")
    return v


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
    action: str = "force"
    obs_dtype: str = "float64"
    constraints: tuple[tuple[str, float], ...] = ()
    on_violation: str = "cost"
    end_stop_penalty: float = 0.0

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
        from ..sim.loop import ATOL, RTOL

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


def configure(
    task: str,
    *,
    preset: str | None = None,
    params: Params | Mapping[str, float] | None = None,
    pendulum: str | None = None,
    dt: float | None = None,
    integrator: str | None = None,
    max_force: float | None = None,
    x_limit: float | None = None,
    theta_limit: float | None = None,
    reward: str | None = None,
    Q=None,
    R: float | None = None,
    obs_noise=0.0,
    action_delay: bool = False,
    randomize: Mapping[str, tuple[float, float]] | None = None,
    action: str | None = None,
    obs_dtype=None,
    constraints=None,
    on_violation: str = "cost",
    end_stop_penalty: float = 0.0,
) -> EnvConfig:
    """Validate the options of ``task`` ("balance", "swingup", "gymnasium").

    ``params`` is a :class:`~invpend.params.Params` or a mapping of fields
    replacing the preset's; ``pendulum`` one of ``invpend.params.PENDULUMS``;
    ``obs_noise`` the standard deviation of Gaussian sensor noise on each
    observation entry (a number or 4 numbers in observation order);
    ``randomize`` maps parameter names to (low, high) ranges drawn uniformly at
    every reset.

    Parameters
    ----------
    task : str
        ``balance``, ``swingup`` or ``gymnasium``.
    preset : str, optional
        Parameter preset (the task's default when None).
    params : Params or mapping of str to float, optional
        The plant, or fields replacing the preset's (SI units).
    pendulum : str, optional
        ``inertia``, ``point-mass`` or ``uniform-rod`` (:data:`invpend.params.PENDULUMS`).
    dt : float, optional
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
    randomize : mapping of str to (float, float), optional
        Parameter ranges (SI units) drawn uniformly at every reset.
    action : {"force", "normalized"}, optional
        The action's unit: the force [N], or [-1, 1] times max_force (the bridge: 0 / 1 only).
    obs_dtype : {"float32", "float64"}, optional
        The observations' dtype (the task's default when None: float32 for the bridge).
    constraints : bool, sequence of str or mapping of str to float, optional
        Constraints reported each step: True for all three at the env's own limits, names
        among "track", "angle", "force", or a mapping of names to bounds [m, rad, N]
        (None: the env's limit: x_limit, theta_limit, max_force).
    on_violation : {"cost", "terminate"}
        What a violated constraint does besides its cost.
    end_stop_penalty : float
        Reward subtracted at each step that ends at an end stop (SwingUp only), >= 0.

    Returns
    -------
    EnvConfig
        The validated options (defaults filled in).
    """
    d = TASKS[task]
    preset_name = d["preset"] if preset is None else preset
    if isinstance(params, Params):
        if preset is not None:
            raise ModelError("give either preset or a Params object as params, not both")
        base = params
    else:
        if preset_name == "gymnasium":
            base = GYMNASIUM_CARTPOLE
        elif preset_name in PRESETS:
            base = PRESETS[preset_name]
        else:
            raise ParameterError(f"unknown preset {preset_name!r}; known: {', '.join([*PRESETS, 'gymnasium'])}")
        if params:
            if not isinstance(params, Mapping):
                raise ParameterError(
                    f"params must be Params or a mapping of parameter names to numbers, got {params!r}"
                )
            base = base.replace(**dict(params))
    pendulum = d["pendulum"] if pendulum is None else pendulum
    if pendulum not in PENDULUMS:
        raise ParameterError(f"unknown pendulum {pendulum!r}; known: {', '.join(PENDULUMS)}")
    integrator = d["integrator"] if integrator is None else integrator
    if integrator not in k.INTEGRATORS:
        raise ModelError(f"unknown integrator {integrator!r}; known: {', '.join(k.INTEGRATORS)}")
    reward = d["reward"] if reward is None else reward
    if reward not in REWARDS[task]:
        raise ModelError(f"unknown reward {reward!r} for this environment; known: {', '.join(REWARDS[task])}")
    Qm = np.eye(4) if Q is None else np.asarray(Q, dtype=float)
    if Qm.shape == (4,):
        Qm = np.diag(Qm)
    if Qm.shape != (4, 4) or not np.all(np.isfinite(Qm)) or not np.allclose(Qm, Qm.T):
        raise ModelError("Q must be 4 numbers (its diagonal) or a symmetric 4x4 matrix, in observation order")
    R = 1.0 if R is None else float(R)
    if not (R >= 0 and math.isfinite(R)):
        raise ModelError(f"R must be finite and >= 0, got {R!r}")
    noise = np.broadcast_to(np.asarray(obs_noise, dtype=float), (4,)).copy() if np.ndim(obs_noise) <= 1 else None
    if noise is None or not np.all(np.isfinite(noise)) or np.any(noise < 0):
        raise ModelError(f"obs_noise must be a standard deviation >= 0 or 4 of them, got {obs_noise!r}")
    ranges = []
    randomize = dict(randomize or {})
    for name in randomize:
        if name not in PARAMETER_NAMES:
            raise ParameterError(f"unknown parameter {name!r} in randomize; known: {', '.join(PARAMETER_NAMES)}")
    for name in (n for n in PARAMETER_NAMES if n in randomize):
        rng = randomize[name]
        if name == "I" and pendulum != "inertia":
            raise ParameterError(f"pendulum {pendulum} sets I itself; randomise I only with pendulum='inertia'")
        try:
            lo, hi = (float(v) for v in rng)
        except (TypeError, ValueError):
            raise ParameterError(f"randomize[{name!r}] must be (low, high), got {rng!r}") from None
        if not lo <= hi:
            raise ParameterError(f"randomize[{name!r}] must have low <= high, got ({lo}, {hi})")
        base.replace(**{name: lo}), base.replace(**{name: hi})  # both ends are valid parameters
        ranges.append((name, lo, hi))
    cfg = EnvConfig(
        task=task,
        base=base,
        pendulum=pendulum,
        dt=_positive("dt (the control period [s])", d["dt"] if dt is None else dt),
        integrator=integrator,
        max_force=_positive("max_force [N]", d["max_force"] if max_force is None else max_force),
        x_limit=_positive("x_limit [m]", d["x_limit"] if x_limit is None else x_limit, allow_inf=True),
        theta_limit=_positive(
            "theta_limit [rad]", d["theta_limit"] if theta_limit is None else theta_limit, allow_inf=True
        ),
        reward=reward,
        Q=Qm,
        R=R,
        obs_noise=noise,
        action_delay=bool(action_delay),
        randomize=tuple(ranges),
        **_signal_options(task, d, action, obs_dtype, on_violation, end_stop_penalty),
    )
    cfg = dataclasses.replace(cfg, constraints=_constraints(constraints, cfg))
    with_pendulum(base, pendulum)  # raises if the pendulum model does not apply to the base
    return cfg


#: the constraints' names, in the order the info arrays hold them, and the limit each defaults to
CONSTRAINTS = {"track": "x_limit", "angle": "theta_limit", "force": "max_force"}


def _signal_options(task: str, d: dict, action, obs_dtype, on_violation, end_stop_penalty) -> dict:
    """The options of the action's unit, the observation's dtype and the safe-RL signals, validated."""
    default_action = "discrete" if task == "gymnasium" else "force"
    action = default_action if action is None else action
    allowed = (default_action,) if task == "gymnasium" else ("force", "normalized")
    if action not in allowed:
        raise ModelError(f"action must be {' or '.join(map(repr, allowed))} for this environment, got {action!r}")
    dtype = d["obs_dtype"] if obs_dtype is None else obs_dtype
    try:
        dtype = np.dtype(dtype).name
    except TypeError:
        dtype = None
    if dtype not in ("float32", "float64"):
        raise ModelError(f"obs_dtype must be 'float32' or 'float64', got {obs_dtype!r}")
    if on_violation not in ("cost", "terminate"):
        raise ModelError(f"on_violation must be 'cost' or 'terminate', got {on_violation!r}")
    penalty = float(end_stop_penalty) if isinstance(end_stop_penalty, int | float) else math.nan
    if not (penalty >= 0 and math.isfinite(penalty)):
        raise ModelError(f"end_stop_penalty must be a finite number >= 0, got {end_stop_penalty!r}")
    if penalty and task != "swingup":
        raise ModelError("end_stop_penalty applies to SwingUp only (the other tracks end the episode at their ends)")
    return dict(action=action, obs_dtype=dtype, on_violation=on_violation, end_stop_penalty=penalty)


def _constraints(constraints, cfg: EnvConfig) -> tuple[tuple[str, float], ...]:
    """``(name, bound)`` pairs in CONSTRAINTS order from the ``constraints`` option."""
    if constraints is None or constraints is False:
        return ()
    if constraints is True:
        constraints = dict.fromkeys(CONSTRAINTS)
    elif isinstance(constraints, str) or not isinstance(constraints, Mapping | list | tuple):
        raise ModelError(f"constraints must be True, names or a mapping of names to bounds, got {constraints!r}")
    elif not isinstance(constraints, Mapping):
        constraints = dict.fromkeys(constraints)
    unknown = [n for n in constraints if n not in CONSTRAINTS]
    if unknown or not constraints:
        raise ModelError(f"unknown constraint {unknown[0] if unknown else None!r}; known: {', '.join(CONSTRAINTS)}")
    out = []
    for name, limit in CONSTRAINTS.items():
        if name in constraints:
            bound = constraints[name]
            bound = getattr(cfg, limit) if bound is None else _positive(f"constraints[{name!r}]", bound, allow_inf=True)
            out.append((name, bound))
    return tuple(out)


def obs_permutation() -> tuple[np.ndarray, np.ndarray]:
    """(perm, sign) with obs[i] = sign[i] * z_problem4[perm[i]], from the
    ``gymnasium`` convention's signed permutation."""
    T = OBS.from_canonical
    perm = np.argmax(np.abs(T), axis=1).astype(np.int64)
    sign = T[np.arange(4), perm].astype(float)
    return perm, sign
