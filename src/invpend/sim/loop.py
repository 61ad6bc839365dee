"""Closed-loop simulation of the nonlinear (or linearised) cart-pole.

A :class:`Loop` is the block diagram: plant, controller, actuator saturation,
disturbance forces, measurement noise, cart reference and an optional
sample-and-hold.  :func:`simulate` runs it with the compiled engine
(:mod:`invpend.sim.engine`) and returns a :class:`Trajectory`.
:func:`to_control` hands the same loop to python-control as an
interconnected system.

States are in the ``problem4`` convention internally (theta from upright,
positive towards +x); a trajectory also carries phi = -theta.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..conventions import PROBLEM4, state_column, state_from_names
from ..design.controllers import Controller
from ..errors import ModelError
from ..params import Motor, Params
from ..specs import defaults  # not the spec: a loop is unpickled without pydantic (the figure processes)

STATES = PROBLEM4.states

#: default integration tolerances: trajectories within 1e-6 of an rtol = 1e-12 reference
RTOL, ATOL = defaults.RTOL, defaults.ATOL  # the scenario file's defaults
#: the most output points or controller samples one run may ask for
MAX_POINTS = 10_000_000


@dataclasses.dataclass(frozen=True)
class Disturbance:
    """A horizontal force on the cart [N].

    kind "step": ``magnitude`` from ``start`` on; "pulse": ``magnitude`` on
    [start, start + width); "impulse": a pulse of ``area`` [N s] and ``width``
    (default 1 ms); "series": ``values[i]`` on [times[i], times[i+1]) (zero-order
    hold, the last value held to the end).

    Parameters
    ----------
    kind : {"step", "pulse", "impulse", "series"}
        The shape.
    start : float
        When it begins [s].
    magnitude : float
        The force of a step or pulse [N].
    width : float
        Duration of a pulse or impulse [s].
    area : float
        Impulse of an impulse [N s].
    times : tuple of float
        Breakpoints of a series [s], increasing.
    values : tuple of float
        The force from each breakpoint on [N].
    """

    kind: str
    start: float = 0.0
    magnitude: float = 0.0
    width: float = defaults.PULSE_WIDTH
    area: float = 0.0
    times: tuple[float, ...] = ()
    values: tuple[float, ...] = ()

    def pieces(self) -> list[tuple[float, float, float]]:
        """(t_from [s], t_to [s], force [N]) pieces; t_to may be inf."""
        if self.kind == "step":
            return [(self.start, math.inf, self.magnitude)]
        if self.kind == "pulse":
            return [(self.start, self.start + self.width, self.magnitude)]
        if self.kind == "impulse":
            return [(self.start, self.start + self.width, self.area / self.width)]
        if self.kind == "series":
            ends = list(self.times[1:]) + [math.inf]
            return list(zip(self.times, ends, self.values))
        raise ModelError(f"unknown disturbance kind {self.kind!r}")


@dataclasses.dataclass(frozen=True)
class SwingUp:
    """Energy-based swing-up (Astrom and Furuta 2000), latched hand-over to the
    loop's controller.

    The cart acceleration is k E sign(theta' cos theta), limited to ``a_max``
    [m/s^2], minus ``kx`` x + ``kv`` x' to keep the cart on the track; E is
    the pendulum's energy relative to upright at rest.  When the wrapped angle
    is within ``theta_switch`` [rad] of upright and ``|theta'|`` < ``rate_switch``
    [rad/s] the loop's controller takes over for good.

    Parameters
    ----------
    k : float
        Energy gain [m/(s^2 J)]: cart acceleration per joule of energy error.
    a_max : float
        Largest cart acceleration [m/s^2].
    kx : float
        Cart-position gain [1/s^2].
    kv : float
        Cart-velocity gain [1/s].
    theta_switch : float
        Hand-over angle from upright [rad].
    rate_switch : float
        Hand-over angular rate [rad/s].
    """

    # the defaults are the scenario file's (typed once, in invpend.specs.defaults)
    k: float = defaults.SWING_UP["k"]
    a_max: float = defaults.SWING_UP["a_max"]
    kx: float = defaults.SWING_UP["kx"]
    kv: float = defaults.SWING_UP["kv"]
    theta_switch: float = defaults.SWING_UP["theta_switch"]
    rate_switch: float = defaults.SWING_UP["rate_switch"]


@dataclasses.dataclass(frozen=True)
class Loop:
    """The closed loop (see the module docstring).

    Parameters
    ----------
    params : Params
        The plant (SI units).
    controller : Controller or sampled controller
        An LTI :class:`~invpend.design.controllers.Controller` on [z, r] (run by the engine), or an
        object with ``Ts``, ``reset()`` and ``__call__(t, z, r)`` (MPC, NMPC, a tracker: run by
        :mod:`invpend.sim.sampled`).
    input : {"force", "acceleration", "voltage"}
        What the controller commands: the force [N], the cart acceleration [m/s^2] or the motor
        voltage [V] (with ``motor``).
    plant : {"nonlinear", "linear"}
        The plant simulated: the nonlinear equations or their linearisation about upright.
    u_max : float
        Actuator saturation ``|u|`` <= u_max, in the input's unit ([N], or [V] for the motor) (inf: none).
    sample_time : float or None
        Sample time of a digital controller [s] (sample, compute, zero-order hold); None for
        continuous control.
    delay : bool
        One sample of computation delay.
    disturbances : tuple of Disturbance
        Forces on the cart [N].
    reference : tuple of (float, float)
        Cart-position reference steps, (time [s], position [m]).
    noise_std : tuple of 4 float
        Standard deviations of the measurement noise at the samples, problem4 order
        (theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]).
    noise_seed : int
        Seed of the noise.
    theta_limit : float
        The run stops ("fell") when ``|theta|`` exceeds this [rad].
    x_limit : float
        The run stops ("left the track") when ``|x|`` exceeds this [m].
    swing_up : SwingUp or None
        Energy swing-up before the controller takes over.
    motor : Motor or None
        The DC motor of the voltage input (and only of it).
    """

    params: Params
    controller: Controller
    input: str = "force"
    plant: str = "nonlinear"
    u_max: float = math.inf
    sample_time: float | None = None
    delay: bool = False
    disturbances: tuple[Disturbance, ...] = ()
    reference: tuple[tuple[float, float], ...] = ((0.0, 0.0),)
    noise_std: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    noise_seed: int = 0
    theta_limit: float = math.pi / 2
    x_limit: float = math.inf
    swing_up: SwingUp | None = None
    #: the DC motor of the voltage input (``input="voltage"``; ``u_max`` is then in volts)
    motor: Motor | None = None

    def __post_init__(self) -> None:
        """Check every field: a misspelt option is an error, not a silent default."""
        _check_loop(self)

    def replace(self, **changes) -> Loop:
        """A copy with some fields changed (checked again).

        Parameters
        ----------
        **changes : object
            New values by field name.

        Returns
        -------
        Loop
            The copy.
        """
        return dataclasses.replace(self, **changes)

    def schedule(self, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Breakpoints and the (disturbance, reference) values in force after each.

        One sorted sweep: each piece adds its force at its start and removes it
        at its end (O(n log n) in the number of pieces).

        Parameters
        ----------
        duration : float
            The simulated time [s]; breakpoints at or after it are left out.

        Returns
        -------
        breakpoints : ndarray
            Times [s], sorted, the first 0.
        disturbance : ndarray
            The disturbance force from each breakpoint on [N].
        reference : ndarray
            The cart reference from each breakpoint on [m].
        """
        pieces = np.array([p for d in self.disturbances for p in d.pieces()], dtype=float).reshape(-1, 3)
        ref = np.array(sorted(self.reference), dtype=float).reshape(-1, 2)
        cand = np.concatenate([[0.0], pieces[:, 0], pieces[:, 1], ref[:, 0]])
        bp = np.unique(cand[(cand >= 0.0) & (cand < duration)])
        # disturbance: sum of forces of the pieces with start <= t < end
        starts, ends, forces = pieces[:, 0], pieces[:, 1], pieces[:, 2]
        order_s, order_e = np.argsort(starts), np.argsort(ends)
        cum_s = np.concatenate([[0.0], np.cumsum(forces[order_s])])
        cum_e = np.concatenate([[0.0], np.cumsum(forces[order_e])])
        on = cum_s[np.searchsorted(starts[order_s], bp, side="right")]
        off = cum_e[np.searchsorted(ends[order_e], bp, side="right")]
        dist = on - off
        # reference: the last step at or before t (0 before the first)
        idx = np.searchsorted(ref[:, 0], bp, side="right") - 1
        refv = np.where(idx >= 0, ref[np.clip(idx, 0, None), 1], 0.0) if ref.size else np.zeros_like(bp)
        return bp, dist, refv

    def final_reference(self) -> float:
        """The cart reference in force at the end (the last step in time) [m]."""
        return _ref_at(self.reference, math.inf)

    def force_plant(self) -> tuple[Params, str, float]:
        """The plant as the engine runs it: (parameters, "force" or "acceleration", input gain).

        The voltage-driven plant is the force-driven one with the back-EMF's damping added
        to b and the force gain V -> F (:class:`invpend.params.Motor`):
        F = force_gain V - damping x', so (``motor.effective(params)``, "force",
        ``motor.force_gain`` [N/V]); the other inputs are themselves with gain 1.

        Returns
        -------
        params : Params
            The force- (or acceleration-) input plant.
        input : str
            "force" or "acceleration".
        gain : float
            Plant input per controller output: [N/V] for the voltage input, else 1.
        """
        if self.input == "voltage":
            return self.motor.effective(self.params), "force", self.motor.force_gain
        return self.params, self.input, 1.0


def _is_number(v) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and not isinstance(v, bool)


def is_sampled_controller(c) -> bool:
    """A controller the Python sampled loop runs (:mod:`invpend.sim.sampled`): an MPC, NMPC, tracker.

    Parameters
    ----------
    c : object
        A controller.

    Returns
    -------
    bool
        True if it has ``Ts``, ``reset()`` and is callable.
    """
    return hasattr(c, "Ts") and callable(getattr(c, "reset", None)) and callable(c)


def _check_loop(loop: Loop) -> None:
    def bad(field: str, what: str, value) -> ModelError:
        return ModelError(f"Loop.{field} must be {what}, got {value!r}")

    if not isinstance(loop.params, Params):
        raise bad("params", "an invpend Params", type(loop.params).__name__)
    if not isinstance(loop.controller, Controller) and not is_sampled_controller(loop.controller):
        raise bad(
            "controller",
            "an invpend.design.controllers.Controller or a sampled controller (Ts, reset(), called as (t, z, r))",
            type(loop.controller).__name__,
        )
    for field, choices in (("input", ("force", "acceleration", "voltage")), ("plant", ("nonlinear", "linear"))):
        if getattr(loop, field) not in choices:
            raise bad(field, f"one of {', '.join(choices)}", getattr(loop, field))
    if loop.motor is not None and not isinstance(loop.motor, Motor):
        raise bad("motor", "an invpend Motor or None", type(loop.motor).__name__)
    if (loop.input == "voltage") != (loop.motor is not None):
        raise ModelError("Loop.motor goes with the voltage input and only with it (input='voltage', motor=Motor(...))")
    for field in ("u_max", "theta_limit", "x_limit"):
        v = getattr(loop, field)
        if not _is_number(v) or math.isnan(v) or not v > 0:
            raise bad(field, "a number > 0 (inf: no limit)", v)
    ts = loop.sample_time
    if ts is not None and not (_is_number(ts) and math.isfinite(ts) and ts > 0):
        raise ModelError(f"Loop.sample_time: the sample time must be a finite number > 0 or None, got {ts!r}")
    if not isinstance(loop.delay, bool | np.bool_):
        raise bad("delay", "true or false", loop.delay)
    if not all(isinstance(d, Disturbance) for d in loop.disturbances):
        raise bad("disturbances", "a tuple of Disturbance", loop.disturbances)
    for d in loop.disturbances:
        if d.kind not in ("step", "pulse", "impulse", "series"):
            raise bad("disturbances", "of kind step, pulse, impulse or series", d.kind)
    ref = loop.reference
    if not all(len(r) == 2 and all(_is_number(v) and math.isfinite(v) for v in r) for r in ref):
        raise bad("reference", "a tuple of finite (time, x) pairs", ref)
    std = loop.noise_std
    if len(std) != 4 or not all(_is_number(v) and math.isfinite(v) and v >= 0 for v in std):
        raise bad("noise_std", "4 finite standard deviations >= 0 (theta, theta_dot, x, x_dot)", std)
    if not isinstance(loop.noise_seed, int | np.integer) or isinstance(loop.noise_seed, bool) or loop.noise_seed < 0:
        raise bad("noise_seed", "an integer >= 0", loop.noise_seed)
    if loop.swing_up is not None and not isinstance(loop.swing_up, SwingUp):
        raise bad("swing_up", "a SwingUp or None", loop.swing_up)


def _ref_at(reference, t: float) -> float:
    value = 0.0
    for t0, r in sorted(reference):
        if t0 <= t:
            value = r
    return value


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
        """Largest ``|u|``, the controller force after saturation [N]."""
        return float(np.max(np.abs(self.u))) if self.u.size else 0.0


def _initial(z0) -> np.ndarray:
    if isinstance(z0, dict):
        return state_from_names(z0)
    z0 = np.asarray(z0, dtype=float).reshape(-1)
    if z0.size != 4:
        raise ModelError(f"the initial state needs 4 values [theta, theta_dot, x, x_dot], got {z0.size}")
    return z0


def simulate(
    loop: Loop,
    z0,
    *,
    duration: float,
    output_dt: float = 1e-3,
    rtol: float = RTOL,
    atol: float = ATOL,
    h_max: float = math.inf,
) -> Trajectory:
    """Run the closed loop from plant state ``z0`` (array or {state: value}).

    Parameters
    ----------
    loop : Loop
        The closed loop.
    z0 : array_like or dict
        Initial plant state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], or by name
        in either convention (:func:`invpend.conventions.state_from_names`).
    duration : float
        Simulated time [s].
    output_dt : float
        Output sample interval [s].
    rtol, atol : float
        Integration tolerances.
    h_max : float
        Largest integration step [s].

    Returns
    -------
    Trajectory
        The run, up to the event that stopped it, if any.
    """
    if not isinstance(loop.controller, Controller):  # an optimiser or a schedule: the Python sampled loop
        from .sampled import simulate_sampled

        return simulate_sampled(loop, z0, duration=duration, output_dt=output_dt, rtol=rtol, atol=atol)
    z0 = _initial(z0)
    for name, v, lo in (("duration", duration, 0.0), ("output_dt", output_dt, 0.0)):
        if not (math.isfinite(v) and v > lo):
            raise ModelError(f"{name} must be a finite number > 0, got {v!r}")
    if loop.sample_time is not None and not (math.isfinite(loop.sample_time) and loop.sample_time > 0):
        raise ModelError(f"the sample time must be > 0, got {loop.sample_time!r}")
    if any(loop.noise_std) and loop.sample_time is None:
        raise ModelError("measurement noise needs a sampled controller (sample_time): it is added at the samples")
    if duration / output_dt > MAX_POINTS or (loop.sample_time and duration / loop.sample_time > MAX_POINTS):
        raise ModelError(f"too many output points or samples (more than {MAX_POINTS:.0e}); use a larger step")
    if loop.controller.states != STATES:
        raise ModelError("the simulated controller must read the problem4 state [theta, theta_dot, x, x_dot]")
    ctrl = loop.controller
    if ctrl.discrete is not None and loop.sample_time is None:
        raise ModelError("the controller was designed in discrete time: the loop needs its sample time")
    if loop.swing_up is not None and loop.sample_time is not None:
        raise ModelError("swing-up runs with a continuous controller (no sampling.time)")
    from . import engine  # numba: imported by what runs a loop, not by what only builds one (a diagram)
    from .compiling import load_or_say

    args = _engine_args(loop, z0, duration, output_dt, rtol, atol, h_max)
    load_or_say(engine.simulate_core, args)  # the first call: from numba's cache, or say that it compiles
    plant, controller, swing, schedule, options, y0 = args
    res = engine.Result(*engine.simulate_core(*args))
    k = int(res.n_written)
    gain = loop.force_plant()[2]
    ev = engine.EVENT_NAMES.get(int(res.event))
    switched = bool(np.isfinite(res.switch_time))
    return Trajectory(
        loop=loop,
        t=options.t_out[:k],
        z=res.Y[:k, :4],
        xc=res.Y[:k, 4:] if controller.continuous else res.XD[:k],
        u=res.U[:k] / gain if gain != 1.0 else res.U[:k],
        d=res.D[:k],
        event=ev,
        event_time=None if ev is None else float(res.event_time),
        n_steps=int(res.n_steps),
        n_rhs=int(res.n_rhs),
        switch_time=float(res.switch_time) if switched else None,
        switch_state=res.switch_state[:4].copy() if switched else None,
    )


_NO_PLANT_MATRIX = np.zeros((4, 5))
_NO_SAMPLED_CONTROLLER = np.zeros((1, 5))
_NO_BREAKPOINT = np.zeros(1)


def _engine_args(loop: Loop, z0, duration, output_dt, rtol, atol, h_max) -> tuple:
    """The engine's bundles (:mod:`invpend.sim.engine`) for a checked loop, and its initial state.

    The voltage input runs as the force plant of :meth:`Loop.force_plant`, the controller's
    output row and the limit scaled by the force gain (F = gain V)."""
    from . import engine

    ctrl = loop.controller
    p, inp, gain = loop.force_plant()
    par = tuple(float(v) for v in (p.M, p.m, p.b, p.l, p.I, p.g, p.c))
    S_lin = _NO_PLANT_MATRIX
    if loop.plant == "linear":
        from ..models.linear import matrices

        lin = matrices(p, input=inp)
        S_lin = np.hstack([lin.A, lin.B[:, :1]]).astype(float)
    plant = engine.PlantArgs(par, inp == "force", loop.plant == "linear", S_lin)
    n_out = int(math.floor(duration / output_dt + 1e-9)) + 1
    t_out = np.arange(n_out) * output_dt
    if not loop.disturbances and len(loop.reference) == 1 and loop.reference[0][0] <= 0.0:
        # what schedule() gives, without its sorting (a tenth of a short run's time)
        bp_t, bp_d, bp_r = _NO_BREAKPOINT, _NO_BREAKPOINT, np.array([float(loop.reference[0][1])])
    else:
        bp_t, bp_d, bp_r = loop.schedule(duration)
    continuous = loop.sample_time is None
    Sc = engine.system_matrix(ctrl.Ac, ctrl.Bc, gain * ctrl.Cc, gain * ctrl.Dc)
    if continuous:
        y0 = np.concatenate([z0, np.zeros(ctrl.n_states)])
        Sd = _NO_SAMPLED_CONTROLLER
        noise = np.zeros((1, 4))
        Ts = 0.0
    else:
        Ts = float(loop.sample_time)
        y0 = z0.copy()
        Ad, Bd, Cd, Dd = ctrl.discretize(Ts)
        Sd = engine.system_matrix(Ad, Bd, gain * Cd, gain * Dd)
        n_samples = int(math.ceil(duration / Ts)) + 2
        rng = np.random.default_rng(loop.noise_seed)
        noise = np.ascontiguousarray(rng.standard_normal((n_samples, 4)) * np.asarray(loop.noise_std))
    controller = engine.ControllerArgs(continuous, Sc, Sd, Ts, bool(loop.delay), float(gain * loop.u_max))
    s = loop.swing_up
    gains = (0.0,) * 6 if s is None else (s.k, s.a_max, s.kx, s.kv, s.theta_switch, s.rate_switch)
    swing = engine.SwingUpArgs(s is not None, *(float(v) for v in gains))
    schedule = engine.Schedule(bp_t, bp_d, bp_r, noise)
    options = engine.Options(
        float(duration), t_out, float(rtol), float(atol), float(h_max), float(loop.theta_limit), float(loop.x_limit)
    )
    return plant, controller, swing, schedule, options, y0


def loop_inputs(loop: Loop, T) -> np.ndarray:
    """The loop's reference and disturbance sampled on ``T``, shape (2, len(T)),
    to drive :func:`to_control`'s system.

    python-control interpolates inputs linearly between the points of T, so a
    step or pulse is only as sharp as T is fine: a 1 ms pulse needs T finer
    than 1 ms around it, where :func:`simulate` needs nothing.

    Parameters
    ----------
    loop : Loop
        The closed loop.
    T : array_like
        Times [s], increasing.

    Returns
    -------
    ndarray, shape (2, len(T))
        The reference r [m] and the disturbance d [N] at each time.
    """
    T = np.asarray(T, dtype=float)
    bp, dist, ref = loop.schedule(float(T[-1]) + 1.0)
    idx = np.searchsorted(bp, T, side="right") - 1
    return np.vstack([ref[idx], dist[idx]])


def to_control(loop: Loop):
    """The same closed loop as a python-control interconnected system.

    Inputs ``r`` and ``d`` (see :func:`loop_inputs`), outputs the four states
    and the force F = u + d (voltage input: F = force_gain V + d into the plant whose b holds the
    back-EMF's damping).  Continuous controllers only: python-control
    cannot interconnect a continuous plant with a discrete-time controller,
    and the swing-up switch is not an LTI block.

    Parameters
    ----------
    loop : Loop
        The closed loop.

    Returns
    -------
    control.InterconnectedSystem
        Inputs r [m] and d [N]; outputs theta [rad], theta_dot [rad/s], x [m], x_dot [m/s], F [N].
    """
    import control

    from ..models.nonlinear import state_derivative

    if loop.sample_time is not None:
        raise ModelError("python-control cannot interconnect a continuous plant with a sampled controller")
    if loop.swing_up is not None:
        raise ModelError("the swing-up switch is not an LTI block; to_control covers the LTI controllers")
    p, inp, gain = loop.force_plant()
    if loop.plant == "linear":
        from ..models.linear import linearize

        lin = linearize(p, input=inp)
        plant = control.ss(
            lin.A,
            lin.B,
            np.eye(4),
            np.zeros((4, 1)),
            inputs=["F"],
            outputs=list(STATES),
            states=list(STATES),
            name="plant",
        )
    else:
        plant = control.nlsys(
            lambda t, z, u, params: state_derivative(p, z, u[0], input=inp),
            lambda t, z, u, params: z,
            inputs=["F"],
            outputs=list(STATES),
            states=list(STATES),
            name="plant",
        )
    umax = loop.u_max
    sat = control.nlsys(
        None,
        lambda t, x, u, params: [gain * float(np.clip(u[0], -umax, umax)) + u[1]],
        inputs=["u", "d"],
        outputs=["F"],
        name="actuator",
    )
    ctrl = loop.controller.as_statespace()
    return control.interconnect(
        [plant, ctrl, sat],
        inplist=["r", "d"],
        outlist=[*STATES, "actuator.F"],
        outputs=[*STATES, "F"],
        name="closed_loop",
    )


def caught(traj: Trajectory, tol: float = 1e-2, cart_tol: float = 0.05) -> bool:
    """True if the run completed with the pendulum upright and at rest and the cart stopped.

    As :meth:`invpend.sim.batch.BatchResult.caught`: ``|theta|`` and ``|theta'|`` below ``tol``,
    ``|x'|`` below ``cart_tol``, at the end of a run no event stopped.

    Parameters
    ----------
    traj : Trajectory
        The run.
    tol : float
        Bound on ``|theta|`` [rad] and ``|theta'|`` [rad/s].
    cart_tol : float
        Bound on ``|x'|`` [m/s].

    Returns
    -------
    bool
        Whether the loop caught the pendulum.
    """
    z = traj.z[-1]
    return traj.event is None and abs(z[0]) < tol and abs(z[1]) < tol and abs(z[3]) < cart_tol


def largest_caught_angle(loop: Loop, *, duration: float, upper: float = math.pi / 2, tol: float = 1e-4, **kw) -> float:
    """Largest initial angle theta0 (from rest) the loop still catches, by bisection.

    Assumes the caught set is an interval [0, theta_max) in theta0 (true for
    the saturated LQR loops shipped; the result is checked at both ends).

    Parameters
    ----------
    loop : Loop
        The closed loop.
    duration : float
        Simulated time of each run [s].
    upper : float
        The largest angle tried [rad].
    tol : float
        Width of the final bisection bracket [rad].
    **kw : object
        Passed to :func:`simulate` (``rtol``, ``atol``, ...).

    Returns
    -------
    float
        The largest caught initial angle [rad] (0 if not even 1e-6 rad is caught).
    """
    lo, hi = 0.0, upper
    if not caught(simulate(loop, [1e-6, 0, 0, 0], duration=duration, output_dt=duration / 10, **kw)):
        return 0.0
    if caught(simulate(loop, [hi, 0, 0, 0], duration=duration, output_dt=duration / 10, **kw)):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if caught(simulate(loop, [mid, 0, 0, 0], duration=duration, output_dt=duration / 10, **kw)):
            lo = mid
        else:
            hi = mid
    return lo


def linearized(loop: Loop) -> Loop:
    """The same loop around the linearised plant.

    Parameters
    ----------
    loop : Loop
        The closed loop.

    Returns
    -------
    Loop
        ``loop`` with ``plant="linear"``.
    """
    return loop.replace(plant="linear")


def warm() -> None:
    """Compile the engine, the stepper and the batch engine (or load numba's cache) with short runs."""
    from ..design.controllers import none

    params = Params(M=1.0, m=0.1, b=0.0, l=0.5, I=0.0)
    simulate(Loop(params=params, controller=none(STATES)), [0.1, 0, 0, 0], duration=0.01, output_dt=0.005)
    from .stepper import step

    step([0.1, 0.0, 0.0, 0.0], 0.0, 0.01)
    from .batch import simulate_many

    simulate_many(none(STATES), [0.1, 0.0, 0.0, 0.0], params=params, duration=0.01, n_out=2)
