"""Many closed loops (continuous LTI controllers) in SIMD lockstep: the batch engine.

Each thread integrates ``LANES`` runs side by side, structure of arrays with the lane index last
so that LLVM vectorises every lane loop: the Dormand-Prince stages (generated from
:mod:`invpend.sim.dopri5_tableau` by :mod:`invpend.sim.rkgen`), the step-size control and the
output rows in lane loops; the rare lane whose step
stops its run takes the single-run pieces.  Each run is integrated as the single-run engine
would; only the sine and cosine of the lanes' right-hand sides are :func:`~invpend.sim.trig.sincos`.
"""

from __future__ import annotations

import numpy as np
from numba import config as _numba_config
from numba import njit, prange

from .._compat.numba_internals import NO_REFCOUNT
from ._rk_stages import dp5_lanes_stages
from .closed_loop import LoopRHS, SwingUpArgs, _accel_trig, control_force, loop_rhs
from .dopri5 import (
    _EXPONENT,
    _INLINE,
    MAX_STEPS,
    _step_too_small,
    copy,
    grow_factor,
    initial_step,
    locate,
    shrink_factor,
)
from .dopri5_tableau import N_STAGES, RK_P
from .events import DIVERGED, EVENT_NONE, EVENT_STEP, _stopped, violation
from .output import emit, emit_row
from .trig import SINCOS_RANGE, sincos

#: the batch kernels are compiled without numba's reference counting where this numba allows it
#: (:data:`invpend._compat.numba_internals.NO_REFCOUNT`, which says why)
_NO_REFCOUNT = dict(cache=True, **NO_REFCOUNT)

#: runs one thread integrates side by side (structure of arrays, the lane index last, so that
#: LLVM vectorises each lane loop).  The kernels receive it at run time (the work arrays' width):
#: with the trip count known at compile time LLVM unrolled the lane loops and vectorised fewer of
#: them (the stepper's finding); 64 lanes amortise each small lane loop's set-up (measured, one
#: thread: 104 ns a lane-step against 122 with 16 and 126 with 32 lanes)
LANES = 64
#: the fewest runs a thread takes at a time (it takes its share of the runs, at least this many); its
#: lanes are refilled from them as runs finish.  With 512-run blocks (8 runs a lane) the lanes idled
#: in 5 % of the lane-steps while each block's last runs finished (10,000 runs of the benchmark)
BLOCK = 512
#: the threads numba may start (a constant of the compiled batch_core: ``numba.get_num_threads()`` in
#: it would keep it out of numba's cache); with fewer threads set, a thread runs several blocks
_THREADS = max(1, _numba_config.NUMBA_NUM_THREADS)


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_force(Y, S, u_max, r, u, L):
    """:func:`control_force` of L lanes (continuous LTI controllers, no swing-up) into ``u``:
    Y (n, L) loop states, S (nc + 1, nc + 5, L) controllers; the sums of :func:`_lti_output`
    in its order, then the saturation at ``u_max``."""
    nc = Y.shape[0] - 4
    for l in range(L):
        u[l] = 0.0
    for i in range(nc):
        for l in range(L):
            u[l] += S[nc, i, l] * Y[4 + i, l]
    for l in range(L):
        u[l] += S[nc, nc, l] * Y[0, l]
    for i in range(1, 4):
        for l in range(L):
            u[l] += S[nc, nc + i, l] * Y[i, l]
    for l in range(L):
        F = u[l] + S[nc, nc + 4, l] * r
        u[l] = u_max if F > u_max else (-u_max if F < -u_max else F)


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_rhs(Y, OUT, P, S, force_input, u_max, r, u, sn, cs, L):
    """:func:`loop_rhs` of L runs at once (continuous LTI controllers, no disturbance):
    Y, OUT (n, L); P (7, L) plant parameters; S (nc + 1, nc + 5, L) controllers;
    u, sn, cs (L,) work.  Lane by lane the same sums in the same order as :func:`loop_rhs`."""
    nc = Y.shape[0] - 4
    big = False
    for l in range(L):
        if not abs(Y[0, l]) <= SINCOS_RANGE:
            big = True
    _lanes_force(Y, S, u_max, r, u, L)
    # (the lane loops call only functions of floats: an array handed to a compiled
    # function is reference-counted, and that call keeps the loop scalar)
    if big:
        for l in range(L):
            sn[l] = np.sin(Y[0, l])
            cs[l] = np.cos(Y[0, l])
    else:
        for l in range(L):
            sn[l], cs[l] = sincos(Y[0, l])
    # the rows as 1-d arrays: LLVM then vectorises this loop, divisions included (with 2-d indexing
    # it reports "cannot identify array bounds" and leaves it scalar)
    M, m, b, lp, I, g, c = P[0], P[1], P[2], P[3], P[4], P[5], P[6]
    thd, xd, out_thdd, out_xdd = Y[1], Y[3], OUT[1], OUT[3]
    for l in range(L):
        thdd, xdd = _accel_trig(M[l], m[l], b[l], lp[l], I[l], g[l], c[l], sn[l], cs[l], thd[l], xd[l], u[l] + 0.0,
                                force_input)  # fmt: skip
        out_thdd[l] = thdd
        out_xdd[l] = xdd
    for l in range(L):
        OUT[0, l] = Y[1, l]
        OUT[2, l] = Y[3, l]
    for i in range(nc):
        for l in range(L):
            u[l] = S[i, nc + 4, l] * r
        for j in range(4):
            for l in range(L):
                u[l] += S[i, nc + j, l] * Y[j, l]
        for j in range(nc):
            for l in range(L):
                u[l] += S[i, j, l] * Y[4 + j, l]
        for l in range(L):
            OUT[4 + i, l] = u[l]


@njit(cache=True, inline=_INLINE, error_model="numpy")
def lanes_dp_step(f, args, Y, K, H, Y_new, Y_tmp, EN, rtol, atol, L):
    """:func:`dp_step` for L lanes at once (SIMD lockstep), each with its own step size.

    The batch engine's lane step: its closed loops call it with their right-hand side
    ``f(Y, OUT, args)``, which writes dY/dt of all lanes into ``OUT``
    (compiled; numba inlines it).  Lane by lane the same sums in the same order as
    :func:`dp_step`.  ``K[0]`` must hold f(Y); fills the stages ``K[1:]``, the 5th-order
    solutions ``Y_new`` and the error norms ``EN`` (1e10 where not finite).

    Parameters
    ----------
    f : callable
        The lanes' right-hand side, compiled.
    args : tuple
        Its last argument.
    Y : ndarray, shape (n, L)
        The states at the step's start, one column a lane.
    K : ndarray, shape (N_STAGES + 1, n, L)
        Stage derivatives; ``K[0]`` given, the rest written.
    H : ndarray, shape (L,)
        Step sizes [s] (0 for an idle lane).
    Y_new, Y_tmp : ndarray, shape (n, L)
        Receives the 5th-order solutions; work array.
    EN : ndarray, shape (L,)
        Receives the error norms (accept a lane's step when <= 1).
    rtol, atol : float
        Integration tolerances.
    L : int
        Lanes.
    """
    n = Y.shape[0]
    dp5_lanes_stages(f, args, Y, K, H, Y_new, Y_tmp, L)  # the error estimates into Y_tmp
    for l in range(L):  # the plant's rows in one loop, then the controller states a row at a time
        acc = 0.0
        for i in range(4):
            sc = atol + rtol * max(abs(Y[i, l]), abs(Y_new[i, l]))
            acc += (Y_tmp[i, l] / sc) ** 2
        EN[l] = acc
    for i in range(4, n):
        for l in range(L):
            sc = atol + rtol * max(abs(Y[i, l]), abs(Y_new[i, l]))
            EN[l] += (Y_tmp[i, l] / sc) ** 2
    for l in range(L):
        en = np.sqrt(EN[l] / n)
        EN[l] = en if np.isfinite(en) else 1e10


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_loop_rhs(Y, OUT, a):
    """:func:`_lanes_rhs` as :func:`lanes_dp_step` calls it: ``a`` = (P, S, force_input, u_max, r, u, sn, cs, L)."""
    P, S, force_input, u_max, r, u, sn, cs, L = a
    _lanes_rhs(Y, OUT, P, S, force_input, u_max, r, u, sn, cs, L)


@njit(cache=True, inline=_INLINE)
def _lane_args(p, S, force_input, u_max, r, no_plant, swing_off):
    """The single-run bundle of one batch run (for its first stage, events and output rows)."""
    par = (p[0], p[1], p[2], p[3], p[4], p[5], p[6])
    return LoopRHS(par, force_input, False, no_plant, True, S, u_max, swing_off, 0.0, 0.0, r, False)


@njit(cache=True)
def _lane_work(n, k_out, L):
    """The work arrays of :func:`_lockstep` for loop states of size ``n``, ``k_out`` output rows and
    ``L`` lanes."""
    nc = n - 4
    lanes = (np.zeros((n, L)), np.zeros((N_STAGES + 1, n, L)), np.zeros((n, L)), np.zeros((n, L)), np.zeros(L),
             np.zeros(L), np.zeros(L), np.zeros(L), np.zeros(L), np.zeros(L), np.zeros(L), np.zeros(L),
             np.zeros((7, L)), np.zeros((nc + 1, nc + 5, L)), np.zeros((N_STAGES + 1, L)))  # fmt: skip
    flags = (np.full(L, -1), np.zeros(L, dtype=np.int64), np.zeros(L, dtype=np.int64), np.zeros(L), np.zeros(L),
             np.zeros(L), np.zeros(L))  # fmt: skip
    one = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty((N_STAGES + 1, n)), np.empty((n, 4)),
           np.empty(k_out), np.empty((k_out, 0)), np.empty(0), np.zeros((4, 5)))  # fmt: skip
    return lanes, flags, one


#: what a lane's step came to (:func:`_lockstep`, as floats: the lane loops stay vectorisable)
_IDLE, _ACCEPTED, _REJECTED, _SCALAR = 0.0, 1.0, 2.0, 3.0


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_control(Y_new, T, h_next, h_max, EN, n_st, run, code, theta_limit, x_limit, L):
    """Classify every lane's step into ``code`` (vectorised): idle, accepted, rejected, or for the
    scalar path (step size underflow, too many steps, or a stop event in the new state:
    :func:`violation`'s conditions; the scalar path then names the event).  The underflow is the
    step proposed (``h_next``, at most ``h_max``) below the smallest step, not the step cut to the
    run's end (as scipy): a sliver left a few ulp short of the end is stepped."""
    n = Y_new.shape[0]
    for l in range(L):
        code[l] = 0.0
    for i in range(n):  # diverged: not finite or beyond DIVERGED (a NaN fails the comparison)
        for l in range(L):
            code[l] = code[l] if abs(Y_new[i, l]) <= DIVERGED else 1.0
    for l in range(L):
        stop = code[l] > 0.0 or abs(Y_new[0, l]) > theta_limit or abs(Y_new[2, l]) > x_limit
        t, h = T[l], min(h_next[l], h_max)
        bad = _step_too_small(h, t) or n_st[l] >= MAX_STEPS
        c = _SCALAR if bad else (_REJECTED if EN[l] > 1.0 else (_SCALAR if stop else _ACCEPTED))
        code[l] = c if run[l] >= 0 else _IDLE


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_due(code, i_out, t_out, T, H, t_new, TH, L):
    """For every lane whose step was accepted and holds its next output time: TH = that time's fraction
    of the step (vectorised; :func:`emit`'s test and fraction); returns how many lanes, and TH < 0 for
    the others."""
    k_out = t_out.shape[0]
    n_due = 0
    for l in range(L):
        j = min(i_out[l], k_out - 1)
        t_j, tn = t_out[j], t_new[l]
        due = code[l] == _ACCEPTED and i_out[l] < k_out and t_j <= tn + 1e-13 * max(1.0, tn)
        th = (t_j - T[l]) / H[l]
        TH[l] = th if due else -1.0
        n_due += 1 if due else 0
    return n_due


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_dense(Y, K, Y_new, H, TH, W, OUT, L):
    """OUT = the dense output of every lane's step at the fraction TH of it (Y_new where TH >= 1),
    vectorised across lanes: the stages' weights W[s] = TH (P[s, 0] + TH (P[s, 1] + ...)) once for
    all states, then Y + H sum_s W[s] K[s] (:func:`dense`'s polynomial summed by stage, half of
    :func:`emit`'s arithmetic: within a few units in the last place of its rows)."""
    for s in range(N_STAGES + 1):
        w = W[s]
        p0, p1, p2, p3 = RK_P[s, 0], RK_P[s, 1], RK_P[s, 2], RK_P[s, 3]
        for l in range(L):
            th = TH[l]
            w[l] = th * (p0 + th * (p1 + th * (p2 + th * p3)))
    for i in range(Y.shape[0]):
        y, yn, out = Y[i], Y_new[i], OUT[i]
        k0, k2, k3, k4, k5, k6 = K[0, i], K[2, i], K[3, i], K[4, i], K[5, i], K[6, i]
        w0, w2, w3, w4, w5, w6 = W[0], W[2], W[3], W[4], W[5], W[6]
        for l in range(L):  # (stage 1 has weight 0)
            acc = w0[l] * k0[l] + w2[l] * k2[l] + w3[l] * k3[l] + w4[l] * k4[l] + w5[l] * k5[l] + w6[l] * k6[l]
            v = y[l] + H[l] * acc
            out[l] = yn[l] if TH[l] >= 1.0 else v


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _enter_lane(l, i, P_all, S_all, Z0, force_input, u_max, r, opts, Y, U, work, swing_off):
    """Run ``i`` enters the idle lane ``l`` of :func:`_lockstep`: its output row at t = 0, first stage
    and first step size (the single-run pieces), then its state, stage, plant and controller in the
    lane's columns."""
    (Yl, Kl, _, _, _, h_next, T, _, _, _, _, _, P, S, _), flags, one = work
    run, i_out, n_st, rejected = flags[0], flags[1], flags[2], flags[3]
    y1, _, y1_tmp, f1, K1, _, D1, XD1, xd0, no_plant = one
    t_out = opts.t_out
    n = Z0.shape[1]
    args = _lane_args(P_all[i], S_all[i], force_input, u_max, r, no_plant, swing_off)
    copy(y1, Z0[i])
    j = 0
    if t_out.shape[0] > 0 and abs(t_out[0]) <= 1e-13:
        emit_row(Y[i], U[i], D1, XD1, 0, y1, control_force(y1, args), 0.0, xd0)
        j = 1
    loop_rhs(y1, K1[0], args)
    h_next[l] = initial_step(loop_rhs, args, y1, K1[0], opts.rtol, opts.atol, np.inf, opts.h_max, y1_tmp, f1)
    for q in range(n):
        Yl[q, l] = y1[q]
        Kl[0, q, l] = K1[0, q]
    for q in range(7):
        P[q, l] = P_all[i, q]
    for q in range(S.shape[0]):
        for c in range(S.shape[1]):
            S[q, c, l] = S_all[i, q, c]
    T[l] = 0.0
    i_out[l] = j
    n_st[l] = 0
    rejected[l] = 0.0
    run[l] = i


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _stop_lane(l, P_all, S_all, force_input, u_max, r, opts, Y, U, ev, ev_t, steps, work, swing_off):
    """Lane ``l``'s run stops at this step (a stop event in its new state, a step-size underflow or too
    many steps: :func:`_lanes_control`'s conditions): the single-run pieces name the event, locate
    it on the dense output and write the rows up to it; the lane is idle after."""
    (Yl, Kl, Y_new, _, H, h_next, T, _, _, _, _, _, _, _, _), flags, one = work
    run, i_out, n_st, code = flags[0], flags[1], flags[2], flags[5]
    y1, y1_new, y1_tmp, _, K1, Q1, D1, XD1, xd0, no_plant = one
    t_out, h_max = opts.t_out, opts.h_max
    limits = (opts.theta_limit, opts.x_limit)
    i = run[l]
    t, h_step = T[l], H[l]
    event = EVENT_STEP
    event_time = t
    if not _step_too_small(min(h_next[l], h_max), t) and n_st[l] < MAX_STEPS:  # as _lanes_control
        # accepted, and the new state stops the run
        n_st[l] += 1
        for q in range(Yl.shape[0]):
            y1_new[q] = Y_new[q, l]
            y1[q] = Yl[q, l]
            for s in range(N_STAGES + 1):
                K1[s, q] = Kl[s, q, l]
        event = violation(y1_new, limits[0], limits[1])
        t_stop = t + locate(_stopped, limits, y1, K1, h_step, y1_tmp) * h_step
        event_time = t_stop
        if i_out[l] < t_out.shape[0]:
            args = _lane_args(P_all[i], S_all[i], force_input, u_max, r, no_plant, swing_off)
            i_out[l] = emit(Y[i], U[i], D1, XD1, i_out[l], t_out, t, h_step, t_stop, False, y1, y1_new, K1, args, xd0,
                            y1_tmp, Q1)  # fmt: skip
    ev[i] = event
    ev_t[i] = event_time
    steps[i] = n_st[l]
    run[l] = -1
    code[l] = _IDLE


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_rows(t_out, u_max, r, Y, U, work):
    """The output rows inside the lanes' accepted steps (vectorised across lanes, written lane by lane:
    a lane holds a row in about a quarter of its steps)."""
    (Yl, Kl, Y_new, Y_tmp, H, _, T, _, _, u, sn, _, _, S, W), flags, _ = work
    run, i_out, code, t_new = flags[0], flags[1], flags[5], flags[6]
    L = H.shape[0]
    TH, ROW, UR = sn, Y_tmp, u  # work arrays free after the step
    while _lanes_due(code, i_out, t_out, T, H, t_new, TH, L) > 0:
        _lanes_dense(Yl, Kl, Y_new, H, TH, W, ROW, L)
        _lanes_force(ROW, S, u_max, r, UR, L)
        for l in range(L):
            if TH[l] >= 0.0:
                i, j = run[l], i_out[l]
                for q in range(Yl.shape[0]):
                    Y[i, j, q] = ROW[q, l]
                U[i, j] = UR[l]
                i_out[l] = j + 1


@njit(error_model="numpy", **_NO_REFCOUNT)
def _lockstep(P_all, S_all, Z0, force_input, u_max, r, opts, a, b, Y, U, ev, ev_t, steps, work):
    """Runs a..b-1 on the lanes of ``work`` (:func:`_lane_work`): one vectorised Dormand-Prince
    step for all lanes, then the step-size control and the state update of every lane in
    vectorised lane loops, the output rows of all lanes at once (:func:`_lanes_due`,
    :func:`_lanes_dense`) written lane by lane; the rare lanes whose step stopped the run (an event, a step-size
    underflow) take the single-run pieces, and a new run enters a lane whose run ended
    (compiled without reference counting, as :func:`_integrate`)."""
    n = Z0.shape[1]
    t_out, t_end, rtol, atol, h_max = opts.t_out, opts.t_end, opts.rtol, opts.atol, opts.h_max
    limits = (opts.theta_limit, opts.x_limit)
    k_out = t_out.shape[0]
    swing_off = SwingUpArgs(False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # the lanes: states, stages, this step H, the step-size controller's proposal h_next, ...
    (Yl, Kl, Y_new, Y_tmp, H, h_next, T, EN, acc, u, sn, cs, P, S, W), flags, one = work
    run, i_out, n_st, rejected, last, code, t_new = flags
    L = H.shape[0]  # a run-time trip count (see LANES)
    for l in range(L):
        run[l] = -1
        for q in range(7):
            P[q, l] = P_all[a, q]  # idle lanes integrate harmless numbers
    nxt = a
    active = 0
    while True:
        # fill idle lanes with the next runs: first stage, first step size (single-run pieces)
        if nxt < b and active < L:
            for l in range(L):
                if run[l] < 0 and nxt < b:
                    _enter_lane(l, nxt, P_all, S_all, Z0, force_input, u_max, r, opts, Y, U, work, swing_off)
                    nxt += 1
                    active += 1
        if active == 0:
            break
        for l in range(L):
            rest = t_end - T[l]
            h_step = min(h_next[l], rest, h_max)
            is_last = h_step >= rest
            last[l] = 1.0 if is_last else 0.0
            h_step = rest if is_last else h_step
            H[l] = h_step if run[l] >= 0 else 0.0
            t_new[l] = t_end if is_last else T[l] + h_step
        lanes_dp_step(_lanes_loop_rhs, (P, S, force_input, u_max, r, u, sn, cs, L), Yl, Kl, H, Y_new, Y_tmp, EN, rtol,
                      atol, L)  # fmt: skip
        _lanes_control(Y_new, T, h_next, h_max, EN, n_st, run, code, limits[0], limits[1], L)
        # the rare lanes the vectorised path does not take: the single-run pieces, lane by lane
        for l in range(L):
            if code[l] == _SCALAR:
                _stop_lane(l, P_all, S_all, force_input, u_max, r, opts, Y, U, ev, ev_t, steps, work, swing_off)
                active -= 1
        # the output rows inside the accepted steps (vectorised across lanes, written lane by lane:
        # a lane holds a row in about a quarter of its steps), then every lane's step-size control
        if k_out > 0:
            _lanes_rows(t_out, u_max, r, Y, U, work)
        for l in range(L):  # libm's pow (a call: this loop stays scalar), in its own loop so that the next vectorises
            acc[l] = EN[l] ** _EXPONENT
        for l in range(L):
            h_step, c, p = H[l], code[l], acc[l]
            grown = grow_factor(p, rejected[l] > 0.0)
            h_acc = h_step * grown if last[l] == 0.0 else max(h_next[l], h_step * grown)
            h_rej = h_step * shrink_factor(p)
            h_next[l] = h_acc if c == _ACCEPTED else (h_rej if c == _REJECTED else h_next[l])
            rejected[l] = 0.0 if c == _ACCEPTED else (1.0 if c == _REJECTED else rejected[l])
            n_st[l] += 1 if c == _ACCEPTED else 0
            T[l] = t_new[l] if c == _ACCEPTED else T[l]
        for q in range(n):
            for l in range(L):
                keep = code[l] != _ACCEPTED
                Yl[q, l] = Yl[q, l] if keep else Y_new[q, l]
                Kl[0, q, l] = Kl[0, q, l] if keep else Kl[N_STAGES, q, l]
        for l in range(L):  # runs that reached the end
            if code[l] == _ACCEPTED and last[l] > 0.0:
                i = run[l]
                ev[i] = EVENT_NONE
                ev_t[i] = np.nan
                steps[i] = n_st[l]
                run[l] = -1
                active -= 1


@njit(cache=True, parallel=True)
def batch_core(P, S, Z0, force_input, u_max, r, opts):
    """R closed loops (continuous LTI controllers), in SIMD lockstep on threads.

    Run i has plant parameters ``P[i]`` ([M, m, b, l, I, g, c]), controller
    system matrix ``S[i]`` ((nc + 1) x (nc + 5), see :func:`system_matrix`)
    and initial state ``Z0[i]`` (plant, then controller states); saturation
    ``u_max``, the cart reference ``r`` and the :class:`Options` are shared.
    Each run is integrated as :func:`simulate_core` would (its own adaptive
    steps, events, dense output at ``opts.t_out``); only the sine and cosine
    of the lanes' right-hand sides are :func:`sincos`.

    Returns (Y, U, event, event_time, n_steps) with Y (R, len(t_out), n).

    Parameters
    ----------
    P : ndarray, shape (R, 7)
        Parameter rows [M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]].
    S : ndarray, shape (R, nc + 1, nc + 5)
        Controller system matrices.
    Z0 : ndarray, shape (R, 4 + nc)
        Initial states [rad, rad/s, m, m/s, controller states].
    force_input : bool
        Force [N] (True) or cart-acceleration [m/s^2] input.
    u_max : float
        Saturation [N].
    r : float
        Cart reference [m].
    opts : Options
        End time [s], output times [s], tolerances, largest step [s], stop limits [rad], [m].

    Returns
    -------
    tuple of ndarray
        Y (states at ``opts.t_out``), U [N], event codes, event times [s], step counts.
    """
    R = Z0.shape[0]
    k = opts.t_out.shape[0]
    Y = np.full((R, k, Z0.shape[1]), np.nan)
    U = np.full((R, k), np.nan)
    ev = np.zeros(R, dtype=np.int64)
    ev_t = np.full(R, np.nan)
    steps = np.zeros(R, dtype=np.int64)
    # a block a thread (at least BLOCK runs): a block's lanes idle while its last runs finish
    size = max(BLOCK, (R + _THREADS - 1) // _THREADS)
    n_blocks = (R + size - 1) // size
    lanes = max(1, min(LANES, R))
    for blk in prange(n_blocks):
        work = _lane_work(Z0.shape[1], k, lanes)
        _lockstep(P, S, Z0, force_input, u_max, r, opts, blk * size, min(R, (blk + 1) * size), Y, U, ev, ev_t, steps,
                  work)  # fmt: skip
    return Y, U, ev, ev_t, steps
