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

import math

import numpy as np

from ..design.controllers import Controller, none
from ..errors import ModelError
from ..models.linear import linearize, matrices
from ..models.nonlinear import state_derivative
from ..params import Params
from .blocks import Loop
from .settings import ATOL, MAX_POINTS, RTOL, STATES
from .trajectory import Trajectory, _initial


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
        switch_force=float(res.switch_force) / gain if switched else None,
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

    if loop.sample_time is not None:
        raise ModelError("python-control cannot interconnect a continuous plant with a sampled controller")
    if loop.swing_up is not None:
        raise ModelError("the swing-up switch is not an LTI block; to_control covers the LTI controllers")
    p, inp, gain = loop.force_plant()
    if loop.plant == "linear":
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
    params = Params(M=1.0, m=0.1, b=0.0, l=0.5, I=0.0)
    simulate(Loop(params=params, controller=none(STATES)), [0.1, 0, 0, 0], duration=0.01, output_dt=0.005)
    from .stepper import step

    step([0.1, 0.0, 0.0, 0.0], 0.0, 0.01)
    from .batch import simulate_many

    simulate_many(none(STATES), [0.1, 0.0, 0.0, 0.0], params=params, duration=0.01, n_out=2)


__all__ = [
    "caught",
    "largest_caught_angle",
    "linearized",
    "loop_inputs",
    "simulate",
    "to_control",
    "warm",
]
