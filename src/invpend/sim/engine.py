"""The compiled simulation engine: an adaptive Dormand-Prince 5(4) integrator
for the closed loop, integrating piecewise between breakpoints.

Why hand-written: python-control's ``input_output_response`` (and scipy's
``solve_ivp`` with a Python right-hand side) spend tens of microseconds of
interpreter time per right-hand-side call; ``benchmarks/bench_simulate.py``
measures it.  Here the whole loop (plant, controller, saturation, sampling,
events, dense output) runs in numba-compiled code.  The Runge-Kutta
coefficients are scipy's (``scipy.integrate._ivp.rk.RK45``'s, written out; a test
checks them equal), step-size
control follows scipy's, and ``tests/test_engine.py`` compares trajectories
with ``solve_ivp``.

The plant's equations are :func:`invpend.models.nonlinear.accelerations_core`
(and, for the swing-up controller's force, its inverse
:func:`~invpend.models.nonlinear.force_for_cart_acceleration_core`), the same
functions numpy code calls, compiled here: the dynamics exist once.

The closed loop, with w = [z, r] (plant state in the problem4 convention and
cart reference)::

    continuous controller:  xc' = Ac xc + Bc w,  u_c = Cc xc + Dc w
    sampled controller:     at t_k = k Ts, w_k = [z(t_k) + noise_k, r(t_k)],
                            u_k = Cd xc_k + Dd w_k,  xc_{k+1} = Ad xc_k + Bd w_k,
                            u held (zero-order hold) until t_{k+1}, optionally one
                            sample late (computation delay)
    plant input:            F = clip(u_c, -u_max, u_max) + d(t)

Breakpoints (where d or r jump, and every sample instant) end an integration
segment exactly, so a 1 ms pulse is never stepped over.

The pieces, each a small compiled function that numba inlines into its caller, by concern:

* :mod:`invpend.sim.dopri5`: :func:`~invpend.sim.dopri5.dp_step` (one step of any
  right-hand side ``f(y, out, args)``: the closed loop here, the plant under a held force in
  :mod:`invpend.sim.stepper`), the step-size control and the dense output
  (:func:`~invpend.sim.dopri5.locate`: one bisection on it, for the stop events and the swing-up
  hand-over alike);
* :mod:`invpend.sim.closed_loop`: :func:`~invpend.sim.closed_loop.loop_rhs` and
  :func:`~invpend.sim.closed_loop.control_force`, the closed loop's right-hand side and the force
  its controller applies, and the bundles below;
* :mod:`invpend.sim.events`: the stop events and the sampled controller's update at a sample
  instant;
* :mod:`invpend.sim.output`: the output rows that fall inside a step;
* :mod:`invpend.sim.lanes`: many runs in SIMD lockstep (:func:`batch_core`).

This module holds the run (:func:`simulate_core`).  The run's data come in named bundles
(:class:`PlantArgs`, :class:`ControllerArgs`, :class:`SwingUpArgs`, :class:`Schedule`,
:class:`Options`), numba-typed named tuples of arrays and scalars.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from .._compat.numba_internals import NO_REFCOUNT
from .closed_loop import (
    ControllerArgs,
    LoopRHS,
    PlantArgs,
    SwingUpArgs,
    control_force,
    held_input_rhs,
    loop_rhs,
    system_matrix,
)
from .dopri5 import (
    _INLINE,
    H_MIN_REL,
    MAX_STEPS,
    SAFETY,
    _step_too_small,
    copy,
    dense,
    dp_step,
    grow,
    grow_factor,
    initial_step,
    locate,
    shrink,
    shrink_factor,
)
from .dopri5_tableau import N_STAGES, RK_A, RK_B, RK_C, RK_E, RK_P
from .events import (
    DIVERGED,
    EVENT_DIVERGED,
    EVENT_FELL,
    EVENT_NAMES,
    EVENT_NONE,
    EVENT_STEP,
    EVENT_TRACK,
    _in_catch_region,
    _stopped,
    sample,
    violation,
)
from .lanes import LANES, batch_core, lanes_dp_step
from .output import emit, emit_row
from .trig import SINCOS_RANGE, sincos

#: the names the rest of invpend (and its tests) reach through the engine
__all__ = [
    "DIVERGED", "EVENT_DIVERGED", "EVENT_FELL", "EVENT_NAMES", "EVENT_NONE", "EVENT_STEP", "EVENT_TRACK",
    "H_MIN_REL", "LANES", "MAX_STEPS", "N_STAGES", "RK_A", "RK_B", "RK_C", "RK_E", "RK_P", "SAFETY",
    "SINCOS_RANGE", "ControllerArgs", "LoopRHS", "Options", "PlantArgs", "Result", "Schedule", "SwingUpArgs",
    "batch_core",
    "control_force", "dense", "dp_step", "grow", "grow_factor", "held_input_rhs", "initial_step",
    "lanes_dp_step", "locate", "loop_rhs", "shrink", "shrink_factor", "simulate_core", "sincos",
    "system_matrix", "violation",
]  # fmt: skip

#: breakpoints bp_t [s] with the disturbance bp_d [N] and reference bp_r [m] in force after each;
#: measurement noise, one row per sample
Schedule = namedtuple("Schedule", "bp_t bp_d bp_r noise")
#: end time, output times, tolerances, largest step, stop limits ``|theta|`` and ``|x|``
Options = namedtuple("Options", "t_end t_out rtol atol h_max theta_limit x_limit")
#: what :func:`simulate_core` returns
Result = namedtuple("Result", "Y U D XD n_written event event_time n_steps n_rhs switch_time switch_state switch_force")


@njit(cache=True)
def simulate_core(plant, ctrl, swing, sched, opts, y0):
    """Integrate the closed loop from ``y0`` (plant, then continuous controller
    states).  See the module docstring for the loop.

    Returns the fields of a :class:`Result`: Y holds the state at ``opts.t_out``, U the
    controller's force after saturation, D the disturbance force, XD the
    sampled controller's state that the held force was computed from;
    n_rhs counts the integrator's right-hand sides and one force evaluation
    per output row.  At a swing-up's hand-over (``switch_time``, NaN without one) the
    loop state is ``switch_state`` and the catching controller's first force, saturated,
    ``switch_force`` (it falls between output rows).

    Parameters
    ----------
    plant : PlantArgs
        The plant.
    ctrl : ControllerArgs
        The controller.
    swing : SwingUpArgs
        The swing-up.
    sched : Schedule
        Breakpoints [s], disturbance [N], reference [m], noise.
    opts : Options
        End time [s], output times [s], tolerances, largest step [s], stop limits [rad], [m].
    y0 : ndarray
        Initial loop state [rad, rad/s, m, m/s, controller states].

    Returns
    -------
    tuple
        The fields of a :class:`Result`.
    """
    n = y0.shape[0]
    n_out = opts.t_out.shape[0]
    nc_d = ctrl.Sd.shape[0] - 1
    Y = np.full((n_out, n), np.nan)
    U = np.full(n_out, np.nan)
    D = np.full(n_out, np.nan)
    XD = np.full((n_out, nc_d), np.nan)
    switch_state = np.full(n, np.nan)
    work = (np.zeros((N_STAGES + 1, n)), np.empty((n, 4)), y0.copy(), np.empty(n), np.empty(n), np.empty(n),
            np.empty(n), np.zeros(nc_d), np.zeros(nc_d), np.zeros(nc_d), np.empty(4))  # fmt: skip
    i_out, event, event_time, n_steps, n_rhs, switch_time, switch_force = _integrate(
        plant, ctrl, swing, sched, opts, Y, U, D, XD, switch_state, work
    )
    # a plain tuple (Result(*...) in Python): boxing a named tuple unpickles its class on every call
    return Y, U, D, XD, i_out, event, event_time, n_steps, n_rhs, switch_time, switch_state, switch_force


#: the integrating kernels are compiled without numba's reference counting where this numba allows it
#: (:data:`invpend._compat.numba_internals.NO_REFCOUNT`, which says why)
_NO_REFCOUNT = dict(cache=True, **NO_REFCOUNT)


@njit(cache=True, inline=_INLINE)
def _segment(sched, i_bp, t, t_end):
    """The schedule in force from ``t``: the breakpoint index (from ``i_bp`` on), its disturbance
    [N] and reference [m], and the segment's end (the next breakpoint, or ``t_end``) [s]."""
    bp_t = sched.bp_t
    n_bp = bp_t.shape[0]
    while i_bp + 1 < n_bp and bp_t[i_bp + 1] <= t:
        i_bp += 1
    seg_end = t_end
    if i_bp + 1 < n_bp and bp_t[i_bp + 1] < seg_end:
        seg_end = bp_t[i_bp + 1]
    return i_bp, sched.bp_d[i_bp], sched.bp_r[i_bp], seg_end


@njit(cache=True, inline=_INLINE)
def _loop_args(plant, ctrl, swing, u_hold, d, r, swinging):
    """The closed loop's right-hand side on a segment (:class:`LoopRHS`): held force [N], disturbance
    [N] and reference [m] in force there, swing-up on or not."""
    return LoopRHS(plant.par, plant.force_input, plant.linear, plant.S, ctrl.continuous, ctrl.Sc, ctrl.u_max, swing,
                   u_hold, d, r, swinging)  # fmt: skip


@njit(cache=True, inline=_INLINE)
def _sample_due(t, k_sample, y, noise, r, ctrl, xd, xd_used, zm, xd_new, u_hold, u_next):
    """The sampled controller at ``t`` if sample ``k_sample`` is due (:func:`sample`): returns the next
    sample's index, the held output and the delayed one (one sample late with ``ctrl.delay``)."""
    t_k = k_sample * ctrl.Ts
    if t >= t_k - 1e-12 * max(1.0, t_k):
        u_k = sample(y, noise[min(k_sample, noise.shape[0] - 1)], r, ctrl, xd, xd_used, zm, xd_new)
        if ctrl.delay:
            u_hold = u_next
            u_next = u_k
        else:
            u_hold = u_k
        k_sample += 1
    return k_sample, u_hold, u_next


@njit(**_NO_REFCOUNT)
def _integrate(plant, ctrl, swing, sched, opts, Y, U, D, XD, switch_state, work):
    """:func:`simulate_core`'s integration into the output arrays it allocated, with its work arrays
    ``work`` = (K, Q, y (holding y0), y_new, y_tmp, err, f, xd, xd_new, xd_used, zm); returns
    (rows written, event, event time, steps, right-hand sides, switch time, switch force)."""
    K, Q, y, y_new, y_tmp, err, f, xd, xd_new, xd_used, zm = work
    t_out, t_end, rtol, atol, h_max = opts.t_out, opts.t_end, opts.rtol, opts.atol, opts.h_max
    limits = (opts.theta_limit, opts.x_limit)
    noise = sched.noise
    n_out = t_out.shape[0]
    u_hold = u_next = 0.0  # u_next: the delayed sample's output
    n_steps = n_rhs = i_out = i_bp = k_sample = 0
    t = 0.0
    event = EVENT_NONE
    event_time = np.nan
    swinging = swing.enabled
    switch_time = switch_force = np.nan
    h = 0.0
    while t < t_end and event == EVENT_NONE:
        i_bp, d, r, seg_end = _segment(sched, i_bp, t, t_end)
        if not ctrl.continuous:
            k_sample, u_hold, u_next = _sample_due(t, k_sample, y, noise, r, ctrl, xd, xd_used, zm, xd_new, u_hold,
                                                   u_next)  # fmt: skip
            t_next_sample = k_sample * ctrl.Ts
            if t_next_sample < seg_end:
                seg_end = t_next_sample
        args = _loop_args(plant, ctrl, swing, u_hold, d, r, swinging)
        # an output exactly at the segment start (on a breakpoint)
        if i_out < n_out and abs(t_out[i_out] - t) <= 1e-13 * max(1.0, t):
            emit_row(Y, U, D, XD, i_out, y, control_force(y, args), d, xd_used)
            n_rhs += 1
            i_out += 1
        # first stage of the segment
        loop_rhs(y, K[0], args)
        n_rhs += 1
        if h == 0.0:
            h = initial_step(loop_rhs, args, y, K[0], rtol, atol, np.inf, h_max, y_tmp, f)
            n_rhs += 1
        rejected = False
        while t < seg_end and event == EVENT_NONE:
            h_step = min(h, seg_end - t, h_max)
            last = h_step >= seg_end - t
            if last:
                h_step = seg_end - t
            en = dp_step(loop_rhs, args, y, K, h_step, y_new, y_tmp, err, rtol, atol)
            n_rhs += N_STAGES
            # the step proposed (at most h_max), not the one cut to the segment's end (as scipy): steps of
            # h_max that end a few ulp short of a sample leave a sliver, which is stepped, not an underflow
            if _step_too_small(min(h, h_max), t) or n_steps >= MAX_STEPS:
                # the step cannot shrink further (or there are too many): stop, do not loop
                event = EVENT_STEP
                event_time = t
                break
            if en > 1.0:
                h = h_step * shrink(en)
                rejected = True
                continue
            # accepted
            n_steps += 1
            t_new = seg_end if last else t + h_step
            ev = violation(y_new, limits[0], limits[1])
            t_stop = t_new
            switching = False
            if swinging and ev == EVENT_NONE and _in_catch_region(y_new, swing):
                # hand over to the LTI controller where the region is entered
                t_stop = t + locate(_in_catch_region, swing, y, K, h_step, y_tmp) * h_step
                switching = True
            if ev != EVENT_NONE:
                t_stop = t + locate(_stopped, limits, y, K, h_step, y_tmp) * h_step
                event = ev
                event_time = t_stop
            inner = (last or switching) and event == EVENT_NONE and t_stop < t_end - 1e-13 * max(1.0, t_stop)
            i_new = emit(Y, U, D, XD, i_out, t_out, t, h_step, t_stop, inner, y, y_new, K, args, xd_used, y_tmp, Q)
            n_rhs += i_new - i_out
            i_out = i_new
            if event != EVENT_NONE:
                t = t_stop
                break
            if switching:
                dense(y, K, h_step, (t_stop - t) / h_step, y_tmp)
                copy(y, y_tmp)
                t = t_stop
                swinging = False
                switch_time = t_stop
                copy(switch_state, y)
                switch_force = control_force(y, _loop_args(plant, ctrl, swing, u_hold, d, r, False))
                h = h_step
                break
            factor = grow(en, rejected)
            rejected = False
            if not last:
                h = h_step * factor
            else:
                h = max(h, h_step * factor)
            copy(y, y_new)
            copy(K[0], K[N_STAGES])
            t = t_new
    return i_out, event, event_time, n_steps, n_rhs, switch_time, switch_force
