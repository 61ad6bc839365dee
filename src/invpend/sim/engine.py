"""The compiled simulation engine: an adaptive Dormand-Prince 5(4) integrator
for the closed loop, integrating piecewise between breakpoints.

Why hand-written: python-control's ``input_output_response`` (and scipy's
``solve_ivp`` with a Python right-hand side) spend tens of microseconds of
interpreter time per right-hand-side call; ``benchmarks/bench_simulate.py``
measures it.  Here the whole loop (plant, controller, saturation, sampling,
events, dense output) runs in numba-compiled code.  The Runge-Kutta
coefficients are scipy's own (``scipy.integrate._ivp.rk.RK45``), step-size
control follows scipy's, and ``tests/test_engine.py`` compares trajectories
with ``solve_ivp``.

The plant's equations are :func:`invpend.models.nonlinear.accelerations_core`,
the same function numpy code calls, compiled here: the dynamics exist once.

The closed loop, with w = [z, r] (plant state in the problem4 convention and
cart reference):

    continuous controller:  xc' = Ac xc + Bc w,  u_c = Cc xc + Dc w
    sampled controller:     at t_k = k Ts, w_k = [z(t_k) + noise_k, r(t_k)],
                            u_k = Cd xc_k + Dd w_k,  xc_{k+1} = Ad xc_k + Bd w_k,
                            u held (zero-order hold) until t_{k+1}, optionally one
                            sample late (computation delay)
    plant input:            F = clip(u_c, -u_max, u_max) + d(t)

Breakpoints (where d or r jump, and every sample instant) end an integration
segment exactly, so a 1 ms pulse is never stepped over.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from scipy.integrate._ivp.rk import RK45

from ..models.nonlinear import accelerations_core

_accel = njit(cache=True)(accelerations_core)

# Dormand-Prince 5(4) tableau and dense-output matrix, from scipy
RK_C = np.ascontiguousarray(RK45.C, dtype=float)
RK_A = np.ascontiguousarray(RK45.A, dtype=float)
RK_B = np.ascontiguousarray(RK45.B, dtype=float)
RK_E = np.ascontiguousarray(RK45.E, dtype=float)
RK_P = np.ascontiguousarray(RK45.P, dtype=float)

EVENT_NONE, EVENT_FELL, EVENT_TRACK, EVENT_DIVERGED, EVENT_STEP = 0, 1, 2, 3, 4
EVENT_NAMES = {
    EVENT_FELL: "fell",
    EVENT_TRACK: "left the track",
    EVENT_DIVERGED: "diverged",
    EVENT_STEP: "step size underflow",
}
#: the integration stops (event "step size underflow") rather than take more steps than this
MAX_STEPS = 50_000_000

SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0


@njit(cache=True)
def _control_output(xc, z, r, Cc, Dc):
    u = 0.0
    for i in range(xc.shape[0]):
        u += Cc[i] * xc[i]
    for i in range(4):
        u += Dc[i] * z[i]
    return u + Dc[4] * r


@njit(cache=True)
def _rhs(y, out, par, force_input, linear, A_lin, B_lin, Ac, Bc, Cc, Dc, continuous, u_hold, d, r, u_max, sw):
    """dy/dt of the closed loop; returns the plant force F.

    ``sw`` holds the swing-up controller: [active, enabled, k, a_max, kx, kv,
    theta_switch, rate_switch]; while active it drives the cart, afterwards
    (latched) the LTI controller does, on the angle wrapped to (-pi, pi].
    """
    nc = y.shape[0] - 4
    z = y[:4]
    if sw[0] > 0.5:
        u = _swing_up_force(z, par, sw, force_input)
    elif continuous:
        xc = y[4:]
        if sw[1] > 0.5:
            zw = z.copy()
            zw[0] = np.arctan2(np.sin(z[0]), np.cos(z[0]))
            u = _control_output(xc, zw, r, Cc, Dc)
        else:
            u = _control_output(xc, z, r, Cc, Dc)
    else:
        u = u_hold
    if u > u_max:
        u = u_max
    elif u < -u_max:
        u = -u_max
    F = u + d
    if linear:
        for i in range(4):
            acc = B_lin[i] * F
            for j in range(4):
                acc += A_lin[i, j] * z[j]
            out[i] = acc
    else:
        thdd, xdd = _accel(par[0], par[1], par[2], par[3], par[4], par[5], par[6], z[0], z[1], z[3], F, force_input)
        out[0] = z[1]
        out[1] = thdd
        out[2] = z[3]
        out[3] = xdd
    if continuous:
        for i in range(nc):
            acc = Bc[i, 4] * r
            for j in range(4):
                acc += Bc[i, j] * z[j]
            for j in range(nc):
                acc += Ac[i, j] * y[4 + j]
            out[4 + i] = acc
    return F


@njit(cache=True)
def _swing_up_force(z, par, sw, force_input):
    """Energy control (Astrom and Furuta 2000) of the cart acceleration, plus a
    weak spring keeping the cart near x = 0, turned into a force through the
    model's own cart equation.

    E = 1/2 J theta'^2 + m g l (cos theta - 1) is 0 upright at rest; with
    J theta'' = m g l sin theta - m l cos theta x'' - c theta' the energy
    changes as dE/dt = -m l cos(theta) theta' x'' - c theta'^2, so
    x'' = k E sign(theta' cos theta) drives E to 0 from either side.
    """
    M, m, b, l, I, g, c = par[0], par[1], par[2], par[3], par[4], par[5], par[6]
    J = I + m * l * l
    th, thd, x, xd = z[0], z[1], z[2], z[3]
    cos = np.cos(th)
    sin = np.sin(th)
    E = 0.5 * J * thd * thd + m * g * l * (cos - 1.0)
    sgn = 1.0 if thd * cos >= 0.0 else -1.0
    a = sw[2] * E * sgn
    if a > sw[3]:
        a = sw[3]
    elif a < -sw[3]:
        a = -sw[3]
    a = a - sw[4] * x - sw[5] * xd
    if not force_input:
        return a
    ml = m * l
    return (
        (M + m - ml * ml * cos * cos / J) * a + ml * cos * (ml * g * sin - c * thd) / J - ml * sin * thd * thd + b * xd
    )


@njit(cache=True)
def _switch_now(y, sw):
    th = np.arctan2(np.sin(y[0]), np.cos(y[0]))
    return abs(th) < sw[6] and abs(y[1]) < sw[7]


@njit(cache=True)
def _rms(v, y_a, y_b, rtol, atol):
    acc = 0.0
    for i in range(v.shape[0]):
        sc = atol + rtol * max(abs(y_a[i]), abs(y_b[i]))
        acc += (v[i] / sc) ** 2
    return np.sqrt(acc / v.shape[0])


@njit(cache=True)
def _dense(y_old, K, h, theta, P, out):
    n = y_old.shape[0]
    t1 = theta
    t2 = t1 * theta
    t3 = t2 * theta
    t4 = t3 * theta
    for i in range(n):
        acc = 0.0
        for s in range(K.shape[0]):
            acc += K[s, i] * (P[s, 0] * t1 + P[s, 1] * t2 + P[s, 2] * t3 + P[s, 3] * t4)
        out[i] = y_old[i] + h * acc


#: a state entry beyond this is divergence (before it overflows)
DIVERGED = 1e12


@njit(cache=True)
def _violation(y, theta_limit, x_limit):
    for i in range(y.shape[0]):
        if not np.isfinite(y[i]) or abs(y[i]) > DIVERGED:
            return EVENT_DIVERGED
    if abs(y[0]) > theta_limit:
        return EVENT_FELL
    if abs(y[2]) > x_limit:
        return EVENT_TRACK
    return EVENT_NONE


@njit(cache=True)
def simulate_core(
    par,
    force_input,
    linear,
    A_lin,
    B_lin,
    Ac,
    Bc,
    Cc,
    Dc,
    continuous,
    Ad,
    Bd,
    Cd,
    Dd,
    Ts,
    delay,
    u_max,
    y0,
    t_end,
    bp_t,
    bp_d,
    bp_r,
    noise,
    t_out,
    rtol,
    atol,
    h_max,
    theta_limit,
    x_limit,
    RA,
    RB,
    RC,
    RE,
    RP,
    sw,
):
    """Integrate the closed loop.  See the module docstring for the loop.

    Returns (Y, U, D, XD, n_written, event, event_time, n_steps, n_rhs): Y
    holds the state (plant, then continuous controller states) at ``t_out``,
    U the controller's force after saturation, D the disturbance force, XD the
    sampled controller's state that the held force was computed from.
    """
    n = y0.shape[0]
    n_out = t_out.shape[0]
    Y = np.full((n_out, n), np.nan)
    U = np.full(n_out, np.nan)
    Dist = np.full(n_out, np.nan)
    K = np.zeros((RB.shape[0] + 1, n))
    y = y0.copy()
    y_new = np.empty(n)
    y_tmp = np.empty(n)
    err = np.empty(n)
    f = np.empty(n)
    nc_d = Ad.shape[0]
    xd = np.zeros(nc_d)  # sampled controller state
    xd_new = np.zeros(nc_d)
    xd_used = np.zeros(nc_d)  # the state the held output was computed from
    XD = np.full((n_out, nc_d), np.nan)
    u_hold = 0.0
    u_next = 0.0  # the delayed sample's output
    n_steps = 0
    n_rhs = 0
    i_out = 0
    t = 0.0
    i_bp = 0
    k_sample = 0
    event = EVENT_NONE
    event_time = np.nan
    switch_time = np.nan
    switch_state = np.full(n, np.nan)
    h = 0.0
    n_bp = bp_t.shape[0]
    order = 4.0  # error estimator order
    while t < t_end and event == EVENT_NONE:
        # schedules in force on this segment
        while i_bp + 1 < n_bp and bp_t[i_bp + 1] <= t:
            i_bp += 1
        d = bp_d[i_bp]
        r = bp_r[i_bp]
        seg_end = t_end
        if i_bp + 1 < n_bp and bp_t[i_bp + 1] < seg_end:
            seg_end = bp_t[i_bp + 1]
        if not continuous:
            t_k = k_sample * Ts
            if t >= t_k - 1e-12 * max(1.0, t_k):
                # sample: measure, compute, update the controller state
                zm = np.empty(4)
                for i in range(4):
                    zm[i] = y[i] + noise[min(k_sample, noise.shape[0] - 1), i]
                u_k = _control_output(xd, zm, r, Cd, Dd)
                xd_used[:] = xd
                for i in range(nc_d):
                    acc = Bd[i, 4] * r
                    for j in range(4):
                        acc += Bd[i, j] * zm[j]
                    for j in range(nc_d):
                        acc += Ad[i, j] * xd[j]
                    xd_new[i] = acc
                xd[:] = xd_new
                if delay:
                    u_hold = u_next
                    u_next = u_k
                else:
                    u_hold = u_k
                k_sample += 1
            t_next_sample = k_sample * Ts
            if t_next_sample < seg_end:
                seg_end = t_next_sample
        # outputs at the segment start (exactly on a breakpoint)
        if i_out < n_out and abs(t_out[i_out] - t) <= 1e-13 * max(1.0, t):
            Fv = _rhs(y, f, par, force_input, linear, A_lin, B_lin, Ac, Bc, Cc, Dc, continuous, u_hold, d, r, u_max, sw)
            n_rhs += 1
            Y[i_out, :] = y
            U[i_out] = Fv - d
            Dist[i_out] = d
            XD[i_out, :] = xd_used
            i_out += 1
        # first stage of the segment
        _rhs(y, K[0], par, force_input, linear, A_lin, B_lin, Ac, Bc, Cc, Dc, continuous, u_hold, d, r, u_max, sw)
        n_rhs += 1
        if h == 0.0:
            # initial step (Hairer, Norsett and Wanner II.4), as scipy
            d0 = 0.0
            d1 = 0.0
            for i in range(n):
                sc = atol + abs(y[i]) * rtol
                d0 += (y[i] / sc) ** 2
                d1 += (K[0, i] / sc) ** 2
            d0 = np.sqrt(d0 / n)
            d1 = np.sqrt(d1 / n)
            h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
            for i in range(n):
                y_tmp[i] = y[i] + h0 * K[0, i]
            _rhs(y_tmp, f, par, force_input, linear, A_lin, B_lin, Ac, Bc, Cc, Dc, continuous, u_hold, d, r, u_max, sw)
            n_rhs += 1
            d2 = 0.0
            for i in range(n):
                sc = atol + abs(y[i]) * rtol
                d2 += ((f[i] - K[0, i]) / sc) ** 2
            d2 = np.sqrt(d2 / n) / h0
            if d1 <= 1e-15 and d2 <= 1e-15:
                h1 = max(1e-6, h0 * 1e-3)
            else:
                h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1.0))
            h = min(100 * h0, h1, h_max)
        rejected = False
        while t < seg_end and event == EVENT_NONE:
            h_step = min(h, seg_end - t, h_max)
            last = h_step >= seg_end - t
            if last:
                h_step = seg_end - t
            # stages
            for s in range(1, RB.shape[0]):
                for i in range(n):
                    acc = 0.0
                    for j in range(s):
                        acc += RA[s, j] * K[j, i]
                    y_tmp[i] = y[i] + h_step * acc
                _rhs(
                    y_tmp,
                    K[s],
                    par,
                    force_input,
                    linear,
                    A_lin,
                    B_lin,
                    Ac,
                    Bc,
                    Cc,
                    Dc,
                    continuous,
                    u_hold,
                    d,
                    r,
                    u_max,
                    sw,
                )
            for i in range(n):
                acc = 0.0
                for j in range(RB.shape[0]):
                    acc += RB[j] * K[j, i]
                y_new[i] = y[i] + h_step * acc
            _rhs(
                y_new,
                K[RB.shape[0]],
                par,
                force_input,
                linear,
                A_lin,
                B_lin,
                Ac,
                Bc,
                Cc,
                Dc,
                continuous,
                u_hold,
                d,
                r,
                u_max,
                sw,
            )
            n_rhs += RB.shape[0]
            for i in range(n):
                acc = 0.0
                for j in range(RE.shape[0]):
                    acc += RE[j] * K[j, i]
                err[i] = h_step * acc
            en = _rms(err, y, y_new, rtol, atol)
            if not np.isfinite(en):
                en = 1e10
            if not (h_step > 16 * 2.220446049250313e-16 * max(1.0, abs(t))) or n_steps >= MAX_STEPS:
                # the step cannot shrink further (or there are too many): stop, do not loop
                event = EVENT_STEP
                event_time = t
                break
            if en > 1.0:
                h = h_step * max(MIN_FACTOR, SAFETY * en ** (-1.0 / (order + 1.0)))
                rejected = True
                continue
            # accepted
            n_steps += 1
            t_new = seg_end if last else t + h_step
            ev = _violation(y_new, theta_limit, x_limit)
            t_stop = t_new
            switching = False
            if sw[0] > 0.5 and ev == EVENT_NONE and _switch_now(y_new, sw):
                # hand over to the LTI controller where the region is entered
                lo = 0.0
                hi = 1.0
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    _dense(y, K, h_step, mid, RP, y_tmp)
                    if _switch_now(y_tmp, sw):
                        hi = mid
                    else:
                        lo = mid
                t_stop = t + hi * h_step
                switching = True
            if ev != EVENT_NONE:
                # locate the crossing on the dense output by bisection
                lo = 0.0
                hi = 1.0
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    _dense(y, K, h_step, mid, RP, y_tmp)
                    if _violation(y_tmp, theta_limit, x_limit) != EVENT_NONE:
                        hi = mid
                    else:
                        lo = mid
                t_stop = t + hi * h_step
                event = ev
                event_time = t_stop
            # outputs inside (t, t_stop]; a point exactly on an inner breakpoint is left to the
            # next segment, so that it shows the values that start there (right-continuous)
            t_tol = 1e-13 * max(1.0, t_stop)
            inner = (last or switching) and event == EVENT_NONE and t_stop < t_end - t_tol
            while i_out < n_out and (t_out[i_out] < t_stop - t_tol if inner else t_out[i_out] <= t_stop + t_tol):
                th = (t_out[i_out] - t) / h_step
                if th >= 1.0:
                    y_tmp[:] = y_new
                else:
                    _dense(y, K, h_step, th, RP, y_tmp)
                Fv = _rhs(
                    y_tmp,
                    f,
                    par,
                    force_input,
                    linear,
                    A_lin,
                    B_lin,
                    Ac,
                    Bc,
                    Cc,
                    Dc,
                    continuous,
                    u_hold,
                    d,
                    r,
                    u_max,
                    sw,
                )
                n_rhs += 1
                Y[i_out, :] = y_tmp
                U[i_out] = Fv - d
                Dist[i_out] = d
                XD[i_out, :] = xd_used
                i_out += 1
            if event != EVENT_NONE:
                t = t_stop
                break
            if switching:
                _dense(y, K, h_step, (t_stop - t) / h_step, RP, y_tmp)
                y[:] = y_tmp
                t = t_stop
                sw[0] = 0.0
                switch_time = t_stop
                switch_state[:] = y
                h = h_step
                break
            # next step size
            if en == 0.0:
                factor = MAX_FACTOR
            else:
                factor = min(MAX_FACTOR, SAFETY * en ** (-1.0 / (order + 1.0)))
            if rejected:
                factor = min(1.0, factor)
            rejected = False
            if not last:
                h = h_step * factor
            else:
                h = max(h, h_step * factor)
            y[:] = y_new
            K[0, :] = K[RB.shape[0], :]
            t = t_new
    return Y, U, Dist, XD, i_out, event, event_time, n_steps, n_rhs, switch_time, switch_state


@njit(cache=True, parallel=True)
def batch_core(
    pars, force_input, Ac, Bc, Cc, Dc, u_max, Z0, r, t_end, t_out, rtol, atol, theta_limit, x_limit,
    RA, RB, RC, RE, RP,
):  # fmt: skip
    """Many closed loops at once, one adaptive run per row, in parallel threads.

    Row i has its own parameters ``pars[i]``, controller (``Ac[i]``, ``Bc[i]``,
    ``Cc[i]``, ``Dc[i]``, continuous) and initial state ``Z0[i]`` (plant
    then controller states); saturation ``u_max`` and the reference ``r`` are
    shared.  Each run is :func:`simulate_core`, the single-run engine, with
    outputs only at ``t_out`` (a decimated grid): memory is R x len(t_out).

    Returns (Y, U, event, event_time, n_steps) with Y (R, len(t_out), n).
    """
    R = Z0.shape[0]
    n = Z0.shape[1]
    k = t_out.shape[0]
    Y = np.full((R, k, n), np.nan)
    U = np.full((R, k), np.nan)
    ev = np.zeros(R, dtype=np.int64)
    ev_t = np.full(R, np.nan)
    steps = np.zeros(R, dtype=np.int64)
    A0 = np.zeros((4, 4))
    B0 = np.zeros(4)
    bp_t = np.zeros(1)
    bp_d = np.zeros(1)
    bp_r = np.full(1, r)
    noise = np.zeros((1, 4))
    e0 = np.zeros((0, 0))
    sw = np.zeros(8)
    for i in prange(R):
        y, u, _, _, nw, e, et, ns, _, _, _ = simulate_core(
            pars[i], force_input, False, A0, B0, Ac[i], Bc[i], Cc[i], Dc[i], True, e0, np.zeros((0, 5)),
            np.zeros(0), np.zeros(5), 0.0, False, u_max, Z0[i], t_end, bp_t, bp_d, bp_r, noise, t_out,
            rtol, atol, np.inf, theta_limit, x_limit, RA, RB, RC, RE, RP, sw.copy(),
        )  # fmt: skip
        Y[i, :nw, :] = y[:nw, :]
        U[i, :nw] = u[:nw]
        ev[i] = e
        ev_t[i] = et
        steps[i] = ns
    return Y, U, ev, ev_t, steps
