"""The cart-pole environments and their vector forms.

Every environment advances the nonlinear plant of :mod:`invpend.models.nonlinear`
by one control period per step in one compiled call (:mod:`._kernels`), with
the force held over the period.  Internally the state is in the ``problem4``
convention; observations are in the ``gymnasium`` convention of
:mod:`invpend.conventions`.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import conventions
from ..errors import ModelError
from ..params import Params, with_pendulum
from ..sim.compiling import ENVIRONMENTS, load_or_say
from . import _kernels as k
from .config import EnvConfig, configure, obs_permutation
from .render import Renderer, Window, make_renderer
from .signals import Signals, finite_high, reset_options

_OBS_DOC = """
    **Observation space.** An ``ndarray`` of shape ``(4,)``, the ``gymnasium`` convention of
    :mod:`invpend.conventions` (Gymnasium's own order and sign):

    ===  =====================  =====
    Num  Observation            Unit
    ===  =====================  =====
    0    Cart position x        m
    1    Cart velocity x_dot    m/s
    2    Pole angle theta       rad
    3    Pole angular velocity  rad/s
    ===  =====================  =====

    theta is measured from upright and is positive when the pole leans towards
    +x, the direction a positive force pushes the cart (as in Gymnasium's
    CartPole; seed 000's phi is -theta).  x = 0 is the middle of the track.
    Bounds: x in +-2 x_limit and theta in +-2 theta_limit where they end the
    episode (Gymnasium's rule: twice the thresholds, so the terminating
    observation is still inside), x in +-x_limit and theta in [-pi, pi] on
    SwingUp (end stops, a wrapped angle); the velocities, and x and theta under
    ``obs_noise`` (SwingUp's wrapped angle excepted), unbounded.  dtype: the
    ``obs_dtype`` option.
"""

_OPTIONS_DOC = """
    **Options** (``gymnasium.make(id, **options)``):

    ``preset``
        parameter preset: "problem4", "problem4-pid" or "gymnasium"
    ``params``
        a ``Params``, or a mapping of fields (M m b l I g c, SI) replacing the preset's
    ``pendulum``
        "inertia", "point-mass" or "uniform-rod" (I = m (2l)^2/12)
    ``dt``
        control period [s]: the force is held over it
    ``integrator``
        "exact" (the DOP853 pair at the engine's tolerances, force held), Gymnasium's "euler" or "semi-implicit"
    ``max_force``
        force limit F_max [N]
    ``x_limit``, ``theta_limit``
        track half-length [m], fall angle [rad]
    ``reward``
        the reward, among those the environment offers (see **Rewards**)
    ``Q``, ``R``
        the quadratic reward's weights: Q on the observation (4 numbers, its diagonal, or 4x4; default
        I), R on the force [1/N^2] (default 1)
    ``obs_noise``
        standard deviation of Gaussian sensor noise, one number or four (observation order)
    ``action_delay``
        True: each step applies the previous step's action (0 N after a reset)
    ``randomize``
        {name: (low, high)}: parameters drawn uniformly at every reset from the env's seeded generator
    ``action``
        "force" (default): the force [N] in [-max_force, max_force]; "normalized": in [-1, 1], times
        max_force, what RL libraries expect (Stable-Baselines3's ``check_env`` and Gymnasium's checker
        ask for it; their Gaussian policies start at unit scale and clip to the space)
    ``obs_dtype``
        "float64" (default; the bridge: "float32", as classic-control) or "float32"
    ``constraints``
        True (track, angle and force at x_limit, theta_limit, max_force), a list of those names, or
        {name: bound [m, rad, N]}: each step's ``info`` holds ``constraint_values`` g = ``|v|`` - bound
        (x and theta after the step, the force applied before the limit), ``constraint_violations``
        (g >= 0), ``cost`` (how many are violated) and, on SwingUp, ``end_stop`` (the cart at a stop).
        None (default): ``info`` stays empty
    ``on_violation``
        "cost" (default) or "terminate": a violated constraint ends the episode
    ``end_stop_penalty``
        SwingUp: subtracted from the reward at every step that ends at an end stop (default 0)

    **Reset options** (``reset(options=...)``): ``"state"``, 4 numbers in the observation's order and
    sign to start from; ``"low"``, ``"high"``, the bounds of the uniform start draw (not on SwingUp,
    whose start is dm_control's).  Any other key is an error.

    **Copies.** ``copy.copy``, ``copy.deepcopy`` and ``pickle`` give an environment of its own that
    continues exactly as the original (a pygame window is not copied: the copy opens its own).
"""


def _obs_space(cfg: EnvConfig) -> spaces.Box:
    high = finite_high(cfg).astype(cfg.obs_dtype)
    return spaces.Box(-high, high, dtype=cfg.obs_dtype)


def _action_space(cfg: EnvConfig) -> spaces.Space:
    if cfg.task == "gymnasium":
        return spaces.Discrete(2)
    high = 1.0 if cfg.action == "normalized" else cfg.max_force
    return spaces.Box(-high, high, shape=(1,), dtype=np.float32)


def _start_obs(cfg: EnvConfig, rng: np.random.Generator, n: int, low: float, high: float) -> np.ndarray:
    """n start states as a (4, n) array in observation order (the shape
    Gymnasium's CartPole draws, so its random stream is reproduced)."""
    if cfg.task == "swingup":
        # dm_control's swing-up: cart 0.01 randn, pole pi + 0.01 randn, velocities 0.01 randn
        o = 0.01 * rng.standard_normal((4, n))
        o[2] += math.pi
        return o
    return rng.uniform(low=low, high=high, size=(4, n))


def _starts(cfg: EnvConfig, rng: np.random.Generator, n: int, low: float, high: float) -> np.ndarray:
    """n start states, (n, 4) in the problem4 convention."""
    o = _start_obs(cfg, rng, n, low, high)
    return np.ascontiguousarray(conventions.convert_state(o.T, conventions.GYMNASIUM, conventions.PROBLEM4))


#: z = (SIGN o)[_TO_STATE]: the gymnasium convention's signed permutation read backwards (the
#: single environment's reset, where convert_state's generality cost more than the step)
_PERM, _SIGN = obs_permutation()
_TO_STATE = np.argsort(_PERM)


def _configure(env, render_mode: str | None, options: dict) -> EnvConfig:
    """What the single and vector environments set up alike: the validated
    options, the render mode, the rate, dtypes and the kernel's task array."""
    cfg = configure(env._task, **options)
    env.config = cfg
    if render_mode is not None and render_mode not in env.metadata["render_modes"]:
        raise ModelError(f"render_mode must be one of {', '.join(env.metadata['render_modes'])}, got {render_mode!r}")
    env.render_mode = render_mode
    env.metadata = {**env.metadata, "render_fps": 1.0 / cfg.dt}
    env._dtype = np.dtype(cfg.obs_dtype).type
    env._args = cfg.task_array()
    env._noise = cfg.obs_noise if np.any(cfg.obs_noise) else None
    env._discrete = cfg.task == "gymnasium"
    env._fmax = cfg.max_force
    env._normalized = cfg.action == "normalized"
    # the constraint signals and the end-stop penalty, None at the defaults (a step then pays nothing for them)
    env._signals = Signals(cfg) if cfg.constraints or cfg.end_stop_penalty else None
    return cfg


def _wrap(theta):
    """theta wrapped to [-pi, pi) (SwingUp's observed angle, after sensor noise)."""
    return theta - 2 * np.pi * np.floor((theta + np.pi) / (2 * np.pi))


def _row(p: Params) -> np.ndarray:
    return np.array([p.M, p.m, p.b, p.l, p.I, p.g, p.c])


def _own_copy(env):
    """``copy.copy`` of an environment: a deep copy.  A shallow one would share the
    plant's arrays and generator, so that stepping either moved both."""
    return copy.deepcopy(env)


class _CartPoleEnv(gym.Env):
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}
    _task = "balance"

    def __init__(self, render_mode: str | None = None, **options: Any):
        cfg = _configure(self, render_mode, options)
        self.action_space = _action_space(cfg)
        self.observation_space = _obs_space(cfg)
        # one buffer for the compiled step (handing numba one array costs less than five), read and
        # written through views (an offset looked up each step cost 7 % of a Balance step)
        self._buf = np.zeros(k.ONE_SIZE)
        self._bind()
        self._P[:] = _row(cfg.params)
        self._delay = cfg.action_delay
        self._u_prev = 0.0
        self._force = 0.0
        self._renderer: Renderer | None = None
        self._window: Window | None = None
        self._reset_done = False

    # --- copies (copy.copy, copy.deepcopy, pickle, an env sent to a subprocess) continue exactly as the
    # original: everything is plain data but the pygame window, which a copy opens afresh at its next frame
    __copy__ = _own_copy

    _VIEWS = ("_P", "_Z", "_U", "_obs", "_out")

    def _bind(self) -> None:
        """The views into the buffer: parameters, state, force, observation, [reward, terminated]."""
        b = self._buf
        self._P, self._Z, self._U = b[k.ONE_P : k.ONE_P + 7], b[k.ONE_Z : k.ONE_Z + 4], b[k.ONE_U : k.ONE_U + 1]
        self._obs, self._out = b[k.ONE_OBS : k.ONE_OBS + 4], b[k.ONE_OUT : k.ONE_OUT + 2]

    def __getstate__(self):
        # the views are left out and made again on the copy's own buffer: copied, each would become
        # an array of its own that the compiled step never writes (the copy then repeated one step)
        state = {key: v for key, v in self.__dict__.items() if key not in self._VIEWS}
        state["_window"] = None
        return state

    def __setstate__(self, state) -> None:
        self.__dict__.update(state)
        self._bind()

    # --- what a user may read
    @property
    def state(self) -> np.ndarray:
        """The plant state [theta, theta_dot, x, x_dot] (problem4 convention, theta unwrapped),
        a read-only copy; assign 4 numbers to set it (``reset(options={"state": ...})`` takes the
        observation's order)."""
        z = self._Z.copy()
        z.flags.writeable = False  # changing the copy would change nothing: raise instead
        return z

    @state.setter
    def state(self, value) -> None:
        self._set_state(value, "[theta, theta_dot, x, x_dot]")

    def _set_state(self, value, order: str, from_obs: bool = False) -> None:
        try:
            z = np.array(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            z = np.zeros(0)
        if z.shape != (4,) or not np.all(np.isfinite(z)):
            raise ModelError(f"state must be 4 finite numbers {order}, got {value!r}")
        self._Z[:] = (_SIGN * z)[_TO_STATE] if from_obs else z
        k.write_obs_one(self._buf, self._args)

    @property
    def params(self) -> Params:
        """The plant of the current episode (randomised at each reset if asked)."""
        return Params(*self._P)

    # --- Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        low, high, o = reset_options(self.config, options)
        if o is None:
            o = _start_obs(self.config, self.np_random, 1, low, high)[:, 0]
        self._Z[:] = (_SIGN * o)[_TO_STATE]
        if self.config.randomize:
            self._P[:] = self.config.draw_params(self.np_random, 1)[0]
        self._u_prev = 0.0
        self._force = 0.0
        self.steps_beyond_terminated = None
        if not self._reset_done:  # the first reset: the step's compiled code from numba's cache, or say it compiles
            for kernel in (k.write_obs_one, k.step_one):
                load_or_say(kernel, (self._buf, self._args), ENVIRONMENTS)
        k.write_obs_one(self._buf, self._args)
        self._reset_done = True
        if self.render_mode == "human":
            self.render()
        return self._observe(), {}

    def _observe(self) -> np.ndarray:
        obs = self._obs.astype(self._dtype)  # a copy: the caller may keep it
        if self._noise is not None:
            obs += self._noise * self.np_random.standard_normal(4)
            if self.config.task == "swingup":
                obs[2] = _wrap(obs[2])
        return obs

    def step(self, action):
        if self._discrete:
            if not self.action_space.contains(action):
                raise ModelError(f"action must be 0 (push left) or 1 (push right), got {action!r}")
            u = self._fmax if action == 1 else -self._fmax
        else:
            try:  # one number, in any shape (the action space's (1,), a scalar, (1, 1))
                a = np.asarray(action, dtype=float)
            except (TypeError, ValueError):
                a = None
            if a is None or a.size != 1:
                raise ModelError(f"action must be one force [N] (shape (1,)), got {action!r}")
            u = float(a.reshape(1)[0])
            if not math.isfinite(u):
                raise ModelError(f"action must be a finite force [N], got {action!r}")
            if self._normalized:
                u *= self._fmax
        if not self._reset_done:
            raise ModelError("call reset() before step()")
        if self._delay:
            u, self._u_prev = self._u_prev, u
        self._U[0] = u
        k.step_one(self._buf, self._args)
        self._force = min(max(u, -self._fmax), self._fmax)
        reward, terminated = float(self._out[0]), bool(self._out[1])
        info = {}
        if self._signals is not None:
            reward, terminated, info = self._signals.one(self._Z, u, reward, terminated)
        if self._discrete and terminated:
            reward = self._after_termination(reward)
        if self.render_mode == "human":
            self.render()
        return self._observe(), reward, terminated, False, info

    def _after_termination(self, reward: float) -> float:
        """Gymnasium's CartPole: the terminating step keeps its reward, steps
        after it (undefined behaviour, warned about) get 0 (-1 Sutton-Barto)."""
        if self.steps_beyond_terminated is None:
            self.steps_beyond_terminated = 0
            return reward
        if self.steps_beyond_terminated == 0:
            gym.logger.warn(
                "You are calling 'step()' even though this environment has already returned terminated = True. "
                "You should always call 'reset()' once you receive 'terminated = True' -- any further steps are "
                "undefined behavior."
            )
        self.steps_beyond_terminated += 1
        return -1.0 if self.config.reward == "sutton-barto" else 0.0

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode, "
                'e.g. gymnasium.make(id, render_mode="rgb_array")'
            )
            return None
        if self._renderer is None:
            p = self.params
            self._renderer = make_renderer(self.config, l=p.l)
        z = self._Z
        frame = self._renderer.frame(z[2], z[0], self._force, self._fmax)
        if self.render_mode == "human":
            if self._window is None:
                self._window = Window(frame.shape[1], frame.shape[0], self.metadata["render_fps"], "invpend cart-pole")
            self._window.show(frame)
            return None
        return frame

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None


class _CartPoleVectorEnv(VectorEnv):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.NEXT_STEP}
    _task = "balance"

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int = 500,
        render_mode: str | None = None,
        threads: bool | None = None,
        **options: Any,
    ):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ModelError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        # threads=None: one thread.  numba's threads pay only on a quiet machine; on a loaded one every
        # parallel region waits for descheduled workers (bridge, N = 1024, load 6 on 2 cores: one thread
        # 20 us a step, two threads 25 us at best and a median of 150-630 us, benchmarks/bench_envs.py)
        self._threads = bool(False if threads is None else threads)
        self._chunks = numba.get_num_threads() if self._threads else 1  # contiguous chunks of rows, one a thread
        rows = None
        if "params" in options and isinstance(options["params"], list | tuple | np.ndarray):
            rows = self._per_env_rows(options.pop("params"), num_envs, options.get("pendulum"))
            if options.get("randomize"):
                raise ModelError("give per-environment params or randomize, not both")
        cfg = _configure(self, render_mode, options)
        self.num_envs = num_envs
        self.max_episode_steps = int(max_episode_steps)
        self.single_action_space = _action_space(cfg)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.single_observation_space = _obs_space(cfg)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._fixed_rows = rows
        # structure of arrays, the columns rounded up to whole blocks of rows (the kernels' layout)
        self._L = min(k.BLOCK, -(-num_envs // 8) * 8)
        n = -(-num_envs // self._L) * self._L
        self._PT = np.empty((7, n))
        self._PT[:] = _row(cfg.params)[:, None]
        if rows is not None:
            self._PT[:, :num_envs] = rows.T
        self._S = np.zeros((4, n))
        self._W = np.zeros((k.W_ROWS, n))  # the kernels' work: forces, rewards so far, starts, integrator
        self._u_prev = np.zeros(num_envs if cfg.action_delay else 0)
        self._rdtype = np.float32 if cfg.task == "gymnasium" else np.float64
        self._n_done = 0
        self._no_starts = np.zeros((4, 0))
        self.steps = np.zeros(num_envs, dtype=np.int32)
        self.prev_done = np.zeros(num_envs, dtype=np.bool_)
        self._low, self._high = -0.05, 0.05
        self._renderers: Renderer | None = None
        self._reset_done = False
        self._cold = True

    # copies continue exactly as the original (everything here is plain data)
    __copy__ = _own_copy

    @staticmethod
    def _per_env_rows(params, n: int, pendulum: str | None) -> np.ndarray:
        items = list(params) if not isinstance(params, np.ndarray) else [Params(*r) for r in np.atleast_2d(params)]
        if len(items) != n or not all(isinstance(p, Params) for p in items):
            raise ModelError(f"per-environment params must be {n} Params (or an ({n}, 7) array [M, m, b, l, I, g, c])")
        return np.array([_row(with_pendulum(p, pendulum or "inertia")) for p in items])

    @property
    def params(self) -> np.ndarray:
        """(num_envs, 7) rows [M, m, b, l, I, g, c] of the current episodes."""
        return self._PT[:, : self.num_envs].T.copy()

    @property
    def state(self) -> np.ndarray:
        """(num_envs, 4) plant states, problem4 convention."""
        return self._S[:, : self.num_envs].T.copy()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        N = self.num_envs
        self._low, self._high, o = reset_options(self.config, options, N)
        if o is None:
            self._S[:, :N] = _starts(self.config, self.np_random, N, self._low, self._high).T
        else:  # (the environments that finish later start from the draw with the default bounds)
            self._S[:, :N] = conventions.convert_state(o, conventions.GYMNASIUM, conventions.PROBLEM4).T
        if self.config.randomize:
            self._PT[:, :N] = self.config.draw_params(self.np_random, N).T
        self._u_prev[:] = 0.0
        self.steps[:] = 0
        self.prev_done[:] = False
        self._n_done = 0
        obs = np.empty((N, 4), dtype=self._dtype)
        if not self._reset_done:
            load_or_say(k.write_obs_cols, (self._S, self._args, obs), ENVIRONMENTS)
        k.write_obs_cols(self._S, self._args, obs)
        self._reset_done = True
        if self._noise is not None:
            self._add_noise(obs)
        return obs, {}

    def step(self, actions):
        if not self._reset_done:
            raise ModelError("call reset() before step()")
        a = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        if self._discrete:
            if a.shape != (self.num_envs,) or a.dtype.kind not in "iub":
                raise ModelError(f"actions must be {self.num_envs} integers, each 0 (push left) or 1 (push right)")
            a = a.astype(np.int64, copy=False)  # one compiled signature per kind of action
        else:
            if a.size != self.num_envs or a.dtype.kind not in "fiu":
                raise ModelError(f"actions must hold one force [N] per environment ({self.num_envs}), got {a.shape}")
            a = a.reshape(self.num_envs).astype(np.float64, copy=False)
            if self._normalized:
                a = a * self._fmax
        starts = self._no_starts
        n_done = self._n_done
        if (
            n_done
        ):  # next-step autoreset: draw the starts first (Gymnasium draws them after its step; no other draw between)
            starts = _start_obs(self.config, self.np_random, n_done, self._low, self._high)
            if self.config.randomize:
                self._PT[:, np.flatnonzero(self.prev_done)] = self.config.draw_params(self.np_random, n_done).T
        N = self.num_envs
        obs = np.empty((N, 4), dtype=self._dtype)
        reward = np.empty(N, dtype=self._rdtype)
        terminated = np.empty(N, dtype=np.bool_)
        truncated = np.empty(N, dtype=np.bool_)
        if self._signals is not None:  # what the signals need from before the step: its forces, its resets
            force = self._u_prev.copy() if self.config.action_delay else self._forces(a)
            reset = self.prev_done[:N].copy()
        args = (self._PT, self._S, a, self._u_prev, self._args, self._W, self.steps, self.prev_done, starts,
                self.max_episode_steps, obs, reward, terminated, truncated, self._L)  # fmt: skip
        if self._cold:  # the first step: its compiled code from numba's cache, or say that it compiles
            self._cold = False
            first = (*args, self._chunks) if self._threads else args
            load_or_say(k.step_vec_threads if self._threads else k.step_vec, first, ENVIRONMENTS)
        n = k.step_vec_threads(*args, self._chunks) if self._threads else k.step_vec(*args)
        if n < 0:
            raise ModelError("actions must be 0 or 1 (discrete) or finite forces [N]")
        info = {}
        if self._signals is not None:
            S = self._S[:, :N]
            info, more = self._signals.vec(S, force, reset, reward, terminated, self.prev_done[:N])
            n += more
        self._n_done = n
        if self._noise is not None:
            self._add_noise(obs)
        return obs, reward, terminated, truncated, info

    def _forces(self, a: np.ndarray) -> np.ndarray:
        """The forces [N] of the actions (before the limit)."""
        if self._discrete:
            return np.where(a == 1, self._fmax, -self._fmax)
        return a.copy()

    def _add_noise(self, obs: np.ndarray) -> None:
        obs += self._noise * self.np_random.standard_normal((self.num_envs, 4))
        if self.config.task == "swingup":
            obs[:, 2] = _wrap(obs[:, 2])

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                'You are calling render without a render mode, e.g. gymnasium.make_vec(id, render_mode="rgb_array")'
            )
            return None
        if self._renderers is None:
            self._renderers = make_renderer(self.config, l=float(self._PT[3, : self.num_envs].max()))
        return [self._renderers.frame(z[2], z[0]) for z in self.state]


class CartPoleBalanceEnv(_CartPoleEnv):
    __doc__ = (
        """Balance the cart-pole of seed 001's Problem 4 with a continuous force (``invpend/CartPoleBalance-v0``).

    The plant is Problem 4's (M = 1.42 kg, m = 0.12 kg, b = 0.1 N s/m, l = 0.188 m,
    I = 0.0014 kg m^2), integrated exactly (force held over the 20 ms control period; the DOP853
    pair at the engine's tolerances, :mod:`invpend.sim.dop853`).

    Parameters
    ----------
    render_mode : {"human", "rgb_array"}, optional
        ``"rgb_array"``: :meth:`render` returns frames; ``"human"``: it shows them in a pygame window.
    **options : object
        The environment's options (``gymnasium.make(id, **options)``), listed below.

    Notes
    -----
    **Action space.** ``Box(-max_force, max_force, (1,), float32)``: the force on the cart [N]
    (default 10 N); values outside are clipped.  ``action="normalized"``: ``Box(-1, 1)``, the
    force over max_force, the form RL libraries expect (see the options).
"""
        + _OBS_DOC
        + """
    **Rewards.** ``reward="alive"`` (default): +1 for every step, including the terminating
    one (Gymnasium's CartPole).  ``reward="quadratic"``:
    -(o' Q o + R F^2) dt with o the observation before the step and F the force
    applied over it (the left rectangle of the LQR cost integral), Q (default
    I, in observation order) and R (default 1) as make options.

    **Starting state.** Every observation entry uniform in (-0.05, 0.05) (reset options "low",
    "high" change the bounds, as in Gymnasium).

    **Episode end.** Termination when ``|theta|`` > theta_limit (default 12 degrees) or
    ``|x|`` > x_limit (default 0.8 m); truncation after 500 steps (10 s).
"""
        + _OPTIONS_DOC
    )
    _task = "balance"


class CartPoleSwingUpEnv(_CartPoleEnv):
    __doc__ = (
        """Swing the Problem 4 pendulum up from hanging down and keep it upright (``invpend/CartPoleSwingUp-v0``).

    A continuous force limited to max_force (default 10 N) on a track of +-x_limit (default
    0.8 m).  The track ends are inelastic stops, applied at the end of a control period: the cart
    stops there and the pendulum keeps its generalised momentum
    m l cos(theta) x_dot + (I + m l^2) theta_dot.

    Parameters
    ----------
    render_mode : {"human", "rgb_array"}, optional
        ``"rgb_array"``: :meth:`render` returns frames; ``"human"``: it shows them in a pygame window.
    **options : object
        The environment's options (``gymnasium.make(id, **options)``), listed below.

    Notes
    -----
    **Action space.** ``Box(-max_force, max_force, (1,), float32)``: the force on the cart [N];
    ``action="normalized"``: ``Box(-1, 1)``, the form RL libraries expect (see the options).
"""
        + _OBS_DOC
        + """
    Here theta is observed wrapped to [-pi, pi) (pi = hanging down).

    **Rewards.** dm_control's smooth cartpole swing-up reward, in [0, 1] per step:
    upright * small_control * small_velocity * centered, with
    upright = (cos theta + 1)/2, centered = (1 + tol(x, margin 2 m))/2,
    small_control = (4 + tol_quadratic(F / max_force, margin 1))/5 and
    small_velocity = (1 + tol(theta_dot, margin 5 rad/s))/2 (tol: dm_control's
    gaussian tolerance, 0.1 at the margin).

    **Starting state.** As dm_control: x = 0.01 N(0,1), theta = pi + 0.01 N(0,1), both velocities
    0.01 N(0,1).

    **Episode end.** Truncation only, after 1000 steps of 10 ms (10 s, dm_control's time
    limit).  (A non-finite state would terminate.)  The reward does not see the end stops: an
    agent parked against one still earns upright * centered; ``end_stop_penalty`` charges it.
"""
        + _OPTIONS_DOC
    )
    _task = "swingup"


class GymnasiumCartPoleEnv(_CartPoleEnv):
    __doc__ = (
        """Gymnasium's CartPole-v1 step for step, the bridge for existing code (``invpend/GymnasiumCartPole-v1``).

    Its plant (M = 1, m = 0.1, l = 0.5 half-length, uniform rod, no friction, g = 9.8), its
    explicit Euler step of tau = 0.02 s, two actions of +-10 N, termination at ``|theta|`` > 12
    degrees or ``|x|`` > 2.4 m, +1 per step (``reward="sutton-barto"`` for 0 / -1), starting state
    uniform in (-0.05, 0.05), float32 observations.  The accelerations come from invpend's one
    dynamics function; the tests hold it to Gymnasium's observations to 1e-12.
    ``integrator="exact"`` runs the same task on the exactly integrated plant.

    Parameters
    ----------
    render_mode : {"human", "rgb_array"}, optional
        ``"rgb_array"``: :meth:`render` returns frames; ``"human"``: it shows them in a pygame window.
    sutton_barto_reward : bool, optional
        Gymnasium's keyword: True is ``reward="sutton-barto"`` (0 a step, -1 at termination).
    **options : object
        The environment's options (``gymnasium.make(id, **options)``), listed below.

    Notes
    -----
    **Action space.** ``Discrete(2)``: 0 pushes the cart to the left (-10 N), 1 to the right.

    **Gymnasium's attributes.** ``state`` is Gymnasium's [x, x_dot, theta, theta_dot] (read-only
    copy; assign to set it, as CartPole code does); ``x_threshold``, ``theta_threshold_radians``,
    ``force_mag``, ``tau``, ``gravity``, ``masscart``, ``masspole``, ``length`` (half the pole),
    ``polemass_length``, ``total_mass``, ``kinematics_integrator`` and ``steps_beyond_terminated``
    read as there (the derived ones computed from the plant; set the others as make options).
    ``sutton_barto_reward=True`` is ``reward="sutton-barto"``.
"""
        + _OBS_DOC
        + _OPTIONS_DOC
    )
    _task = "gymnasium"

    def __init__(self, render_mode: str | None = None, sutton_barto_reward: bool | None = None, **options: Any):
        if sutton_barto_reward is not None:  # Gymnasium's keyword, an option of the spec like any other
            options["sutton_barto_reward"] = sutton_barto_reward
        super().__init__(render_mode, **options)

    @property
    def state(self) -> np.ndarray:
        """Gymnasium's state [x, x_dot, theta, theta_dot] (a read-only copy; assign 4 numbers to set it)."""
        o = self._Z[_PERM] * _SIGN
        o.flags.writeable = False
        return o

    @state.setter
    def state(self, value) -> None:
        self._set_state(value, "[x, x_dot, theta, theta_dot]", from_obs=True)

    # Gymnasium's CartPoleEnv attributes, read from the plant and the options
    @property
    def x_threshold(self) -> float:
        """Termination at ``|x|`` > x_threshold [m] (the ``x_limit`` option)."""
        return self.config.x_limit

    @property
    def theta_threshold_radians(self) -> float:
        """Termination at ``|theta|`` > theta_threshold_radians [rad] (the ``theta_limit`` option)."""
        return self.config.theta_limit

    @property
    def force_mag(self) -> float:
        """The force of an action [N] (the ``max_force`` option)."""
        return self.config.max_force

    @property
    def tau(self) -> float:
        """Seconds between state updates [s] (the ``dt`` option)."""
        return self.config.dt

    @property
    def kinematics_integrator(self) -> str:
        """``"euler"``, ``"semi-implicit"`` or ``"exact"`` (the ``integrator`` option)."""
        return self.config.integrator

    @property
    def gravity(self) -> float:
        """g [m/s^2]."""
        return self.params.g

    @property
    def masscart(self) -> float:
        """The cart's mass M [kg]."""
        return self.params.M

    @property
    def masspole(self) -> float:
        """The pole's mass m [kg]."""
        return self.params.m

    @property
    def length(self) -> float:
        """Half the pole's length, pivot to centre of mass, l [m]."""
        return self.params.l

    @property
    def total_mass(self) -> float:
        """masscart + masspole [kg]."""
        p = self.params
        return p.M + p.m

    @property
    def polemass_length(self) -> float:
        """masspole * length [kg m]."""
        p = self.params
        return p.m * p.l


class CartPoleBalanceVectorEnv(_CartPoleVectorEnv):
    """``invpend/CartPoleBalance-v0`` for num_envs environments in one compiled
    call, next-step autoreset (as Gymnasium's CartPoleVectorEnv).  ``params``
    may also be a list of num_envs Params (per-environment plants).

    Parameters
    ----------
    num_envs : int
        Number of environments.
    max_episode_steps : int
        Truncation after this many steps.
    render_mode : {"rgb_array"}, optional
        ``"rgb_array"``: :meth:`render` returns a frame per environment.
    threads : bool, optional
        Step on numba's threads (None: one thread; threads pay only on a quiet machine).
    **options : object
        The options of the single environment (``gymnasium.make_vec(id, num_envs, **options)``).
    """

    _task = "balance"


class CartPoleSwingUpVectorEnv(_CartPoleVectorEnv):
    """``invpend/CartPoleSwingUp-v0`` for num_envs environments (see CartPoleBalanceVectorEnv).

    Parameters
    ----------
    num_envs : int
        Number of environments.
    max_episode_steps : int
        Truncation after this many steps.
    render_mode : {"rgb_array"}, optional
        ``"rgb_array"``: :meth:`render` returns a frame per environment.
    threads : bool, optional
        Step on numba's threads (None: one thread; threads pay only on a quiet machine).
    **options : object
        The options of the single environment (``gymnasium.make_vec(id, num_envs, **options)``).
    """

    _task = "swingup"


class GymnasiumCartPoleVectorEnv(_CartPoleVectorEnv):
    """``invpend/GymnasiumCartPole-v1`` for num_envs environments: Gymnasium's
    CartPoleVectorEnv step for step, its random stream included.

    Parameters
    ----------
    num_envs : int
        Number of environments.
    max_episode_steps : int
        Truncation after this many steps.
    render_mode : {"rgb_array"}, optional
        ``"rgb_array"``: :meth:`render` returns a frame per environment.
    threads : bool, optional
        Step on numba's threads (None: one thread; threads pay only on a quiet machine).
    sutton_barto_reward : bool, optional
        Gymnasium's keyword: True is ``reward="sutton-barto"``.
    **options : object
        The options of the single environment (``gymnasium.make_vec(id, num_envs, **options)``).
    """

    _task = "gymnasium"

    def __init__(self, num_envs: int = 1, max_episode_steps: int = 500, render_mode: str | None = None,
                 threads: bool | None = None, sutton_barto_reward: bool | None = None, **options: Any):  # fmt: skip
        if sutton_barto_reward is not None:
            options["sutton_barto_reward"] = sutton_barto_reward
        super().__init__(num_envs, max_episode_steps, render_mode, threads, **options)
