"""The compiled step of the environments: N cart-poles advanced by one control
period with their task's reward, termination and observation, in one call.

Integrators:

``exact``
    the force held over the period, integrated at the engine's tolerances by
    the DOP853 pair (:mod:`invpend.sim.dop853`: one step of 12 right-hand sides
    per period where the engine's Dormand-Prince 5(4) pair takes about 5.3 of
    6), the same numbers in the single and the vector environments.
``euler``, ``semi-implicit``
    Gymnasium's ``CartPole-v1`` integrators (``kinematics_integrator`` "euler"
    and its "semi-implicit euler"), reproduced on purpose as the bridge for
    existing code: one explicit step of the accelerations per period.

The accelerations are :func:`invpend.models.nonlinear.accelerations_core`, the
one copy of the dynamics, for every integrator.  States are in the
``problem4`` convention; observations are written in the order and sign given
by ``perm``/``sign`` (from :mod:`invpend.conventions`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from .._compat.numba_internals import NO_REFCOUNT, fixed_tuple
from ..sim import dop853

# the engine's compiled accelerations_core (numba cannot compile that function as it stands: it delegates
# to accelerations_trig_core, a plain function the engine compiles beside it)
from ..sim.engine import SINCOS_RANGE, _accel, _accel_trig, sincos

EXACT, EULER, SEMI_IMPLICIT = 0, 1, 2
INTEGRATORS = {"exact": EXACT, "euler": EULER, "semi-implicit": SEMI_IMPLICIT}

#: reward codes
ALIVE, QUADRATIC, SMOOTH_UPRIGHT, SUTTON_BARTO = 0, 1, 2, 3
#: termination codes: |theta| or |x| beyond the limits (balance), Gymnasium's
#: four comparisons (NaN does not terminate, as there), never (swing-up)
TERM_LIMITS, TERM_GYMNASIUM, TERM_NEVER = 0, 1, 2

#: the vector environments' columns are padded to whole blocks of this many rows, and numba's threads
#: take whole blocks
BLOCK = 32
#: rows of the vector environments' work array W: forces, rewards so far, starts (4), the exact
#: integrator's work (3)
W_ROWS = 9

# dm_control's rewards.tolerance with its default value_at_margin = 0.1 and the
# gaussian sigmoid: exp(-0.5 (d * scale)^2), scale = sqrt(-2 ln 0.1)
_GAUSS_SCALE = np.sqrt(-2.0 * np.log(0.1))


# The task is one float array (numba dispatches an array much faster than a
# named tuple, and this call runs once per environment step).  Its layout:
DT, INTEGRATOR, RTOL, ATOL, MAX_FORCE, X_LIMIT, THETA_LIMIT, REWARD, TERMINATION, END_STOPS, WRAP, R_WEIGHT = range(12)
PERM = 12  # 4 entries: obs[i] = SIGN[i] * z[PERM[i]]
SIGN = 16  # 4 entries
QC = 20  # 16 entries: Q for the problem4 state, row-major
TASK_SIZE = 36


def task_array(
    *,
    dt,
    integrator,
    rtol,
    atol,
    max_force,
    x_limit,
    theta_limit,
    reward,
    termination,
    end_stops,
    wrap,
    R,
    perm,
    sign,
    Qc,
) -> np.ndarray:
    """The task array from named values (see the layout above)."""
    a = np.zeros(TASK_SIZE)
    a[:12] = (dt, integrator, rtol, atol, max_force, x_limit, theta_limit, reward, termination, end_stops, wrap, R)
    a[PERM : PERM + 4] = perm
    a[SIGN : SIGN + 4] = sign
    a[QC : QC + 16] = np.asarray(Qc, dtype=float).ravel()
    return a


# ---------------------------------------------------------------- one environment's step, in scalars
# (every piece takes and returns floats: the vector kernels call them row by row without an array
# view per row, which numba's reference counting made dearer than the arithmetic)


@njit(cache=True, inline="always", error_model="numpy")
def _end_stop(m, l, inertia, th, thd, x, xd, x_limit):
    """An inelastic stop at the track's end: the cart's velocity drops to zero
    by an impulse along x, which leaves the pendulum's generalised momentum
    p_theta = m l cos(theta) x' + (I + m l^2) theta' unchanged; returns
    (theta_dot, x, x_dot)."""
    if abs(x) <= x_limit:
        return thd, x, xd
    s = 1.0 if x > 0 else -1.0
    x = s * x_limit
    if xd * s > 0.0:
        thd = thd + m * l * np.cos(th) * xd / (inertia + m * l * l)
        xd = 0.0
    return thd, x, xd


@njit(cache=True, inline="always", error_model="numpy")
def _smooth_upright(th, thd, x, F, max_force):
    """dm_control's cartpole swing-up reward (suite/cartpole.py, smooth
    variant): upright * small_control * small_velocity * centered, each factor
    in [0, 1], with the control normalised to the force limit."""
    upright = (np.cos(th) + 1.0) / 2.0
    d = abs(x) / 2.0 * _GAUSS_SCALE
    centered = (1.0 + np.exp(-0.5 * d * d)) / 2.0
    u = F / max_force
    small_control = (4.0 + (1.0 - u * u if abs(u) < 1.0 else 0.0)) / 5.0
    d = abs(thd) / 5.0 * _GAUSS_SCALE
    small_velocity = (1.0 + np.exp(-0.5 * d * d)) / 2.0
    return upright * small_control * small_velocity * centered


@njit(cache=True, inline="always", error_model="numpy")
def _terminated(th, thd, x, xd, a):
    """Whether the state ends the episode (the task's comparisons; bitwise
    operators and a select, no branches, so that a loop of them vectorises)."""
    kind = int(a[TERMINATION])
    xl, tl = a[X_LIMIT], a[THETA_LIMIT]
    # Gymnasium's four comparisons (NaN does not terminate, as there)
    gym = (x < -xl) | (x > xl) | (th < -tl) | (th > tl)
    limits = not ((abs(th) <= tl) & (abs(x) <= xl) & np.isfinite(thd) & np.isfinite(xd))
    diverged = not (np.isfinite(th) & np.isfinite(thd) & np.isfinite(x) & np.isfinite(xd))
    return diverged if kind == TERM_NEVER else (gym if kind == TERM_GYMNASIUM else limits)


@njit(cache=True, inline="always", error_model="numpy")
def _wrap(th):
    """theta wrapped to [-pi, pi) (exact for |theta| < pi)."""
    return th - 2.0 * np.pi * np.floor((th + np.pi) / (2.0 * np.pi))


@njit(cache=True, inline="always", error_model="numpy")
def write_obs(th, thd, x, xd, a, out):
    """out = the observation of the state (th, thd, x, xd): out[i] = SIGN[i] z[PERM[i]],
    theta wrapped to [-pi, pi) when the task says so (exact for |theta| < pi)."""
    if a[WRAP] > 0.5:
        th = _wrap(th)
    for i in range(4):
        j = int(a[PERM + i])
        v = th if j == 0 else (thd if j == 1 else (x if j == 2 else xd))
        out[i] = a[SIGN + i] * v


@njit(cache=True, inline="always", error_model="numpy")
def _clip(F, fmax):
    """The force limited to [-fmax, fmax] (NaN stays NaN)."""
    return fmax if F > fmax else (-fmax if F < -fmax else F)


@njit(cache=True, inline="always", error_model="numpy")
def _quadratic(th, thd, x, xd, F, a):
    """-(z'Qz + R F^2) dt: the left rectangle of the quadratic cost's integral over the period."""
    z = (th, thd, x, xd)
    acc = a[R_WEIGHT] * F * F
    for i in range(4):
        for j in range(4):
            acc += z[i] * a[QC + 4 * i + j] * z[j]
    return -acc * a[DT]


@njit(cache=True, inline="always", error_model="numpy")
def _before(th, thd, x, xd, F, a):
    """What a step knows before the plant moves: (the force clipped to the
    limit, the reward so far)."""
    F = _clip(F, a[MAX_FORCE])
    return F, (_quadratic(th, thd, x, xd, F, a) if int(a[REWARD]) == QUADRATIC else 1.0)


@njit(cache=True, inline="always", error_model="numpy")
def _reward(th, thd, x, F, reward, terminated, a):
    """The step's reward once the plant has moved (``reward``: what
    :func:`_before` gave)."""
    kind = int(a[REWARD])
    if kind == SMOOTH_UPRIGHT:
        return _smooth_upright(th, thd, x, F, a[MAX_FORCE])
    if kind == SUTTON_BARTO:
        return -1.0 if terminated else 0.0
    return reward


@njit(cache=True, inline="always", error_model="numpy")
def _after(m, l, inertia, th, thd, x, xd, F, reward, a):
    """The rest of a step once the plant has moved: end stops, termination,
    the reward; returns (theta_dot, x, x_dot, reward, terminated)."""
    if a[END_STOPS] > 0.5:
        thd, x, xd = _end_stop(m, l, inertia, th, thd, x, xd, a[X_LIMIT])
    term = _terminated(th, thd, x, xd, a)
    return thd, x, xd, _reward(th, thd, x, F, reward, term, a), term


@njit(cache=True, inline="always", error_model="numpy")
def _euler_step(p, th, thd, x, xd, F, a):
    """(theta, theta_dot, x, x_dot) after one Euler or semi-implicit Euler period (Gymnasium's)."""
    dt = a[DT]
    thdd, xdd = _accel(p[0], p[1], p[2], p[3], p[4], p[5], p[6], th, thd, xd, F, True)
    if int(a[INTEGRATOR]) == EULER:
        return th + dt * thd, thd + dt * thdd, x + dt * xd, xd + dt * xdd
    xd = xd + dt * xdd
    thd = thd + dt * thdd
    return th + dt * thd, thd, x + dt * xd, xd


#: the single environment's buffer: parameters, state, force, observation, [reward, terminated]
ONE_P, ONE_Z, ONE_U, ONE_OBS, ONE_OUT, ONE_SIZE = 0, 7, 11, 12, 16, 18


@njit(cache=True, error_model="numpy")
def step_one(buf, a):
    """The single environment's step (no threads) on its buffer (layout
    ``ONE_*``): the state advanced, the observation, reward and termination
    written."""
    p = buf[ONE_P : ONE_P + 7]
    z = buf[ONE_Z : ONE_Z + 4]
    F, reward = _before(z[0], z[1], z[2], z[3], buf[ONE_U], a)
    if int(a[INTEGRATOR]) == EXACT:
        pt = (p[0], p[1], p[2], p[3], p[4], p[5], p[6])
        z[0], z[1], z[2], z[3], _ = dop853.advance(pt, z[0], z[1], z[2], z[3], F, a[DT], a[RTOL], a[ATOL])
    else:
        z[0], z[1], z[2], z[3] = _euler_step(p, z[0], z[1], z[2], z[3], F, a)
    z[1], z[2], z[3], reward, term = _after(p[1], p[3], p[4], z[0], z[1], z[2], z[3], F, reward, a)
    write_obs(z[0], z[1], z[2], z[3], a, buf[ONE_OBS : ONE_OBS + 4])
    buf[ONE_OUT] = reward
    buf[ONE_OUT + 1] = 1.0 if term else 0.0


@njit(cache=True, error_model="numpy")
def write_obs_one(buf, a):
    """The single environment's observation of its state (after a reset)."""
    write_obs(buf[ONE_Z], buf[ONE_Z + 1], buf[ONE_Z + 2], buf[ONE_Z + 3], a, buf[ONE_OBS : ONE_OBS + 4])


def _force(act, fmax):
    """The force of an action: integers are Gymnasium's discrete actions (1:
    +F_max, 0: -F_max, anything else NaN), floats a force [N]."""


@overload(_force)
def _force_impl(act, fmax):
    if isinstance(act, types.Integer):

        def discrete(act, fmax):
            if act == 1:
                return fmax
            if act == 0:
                return -fmax
            return np.nan

        return discrete

    def force(act, fmax):
        return float(act)

    return force


# ---------------------------------------------------------------- N environments in one call
# The vector environments keep their states and parameters as structure of arrays: S (4, n)
# [theta, theta_dot, x, x_dot] (problem4) and PT (7, n) [M, m, b, l, I, g, c], n the number of
# environments rounded up to whole blocks (BLOCK; the columns past num_envs are never read back).
# W (W_ROWS, n) is work: each step's forces, rewards so far, the starts of the rows reset and the
# exact integrator's work.  A step
# is three passes: the actions checked, the forces and the starts of the finished environments
# prepared (before anything changes); every plant advanced; then termination, reward and
# observation, the finished environments put at their starts.

_VEC = dict(cache=True, error_model="numpy", **NO_REFCOUNT)


@njit(**_VEC)
def _vec_prepare(S, actions, u_prev, a, prev_done, starts, W):
    """Every action checked before anything changes (False: an invalid one),
    then each environment's force (delayed, clipped) and reward so far in W,
    and the starts of the environments that finished at the last step (the
    columns of ``starts``, (4, n_done) observation order, in row order) in W
    until the finishing pass.  (Loops over every row with selects, the
    branches only where a row is reset: LLVM vectorises them.)"""
    t = fixed_tuple(a, TASK_SIZE)  # the task as values, not loads (a store to any array may alias it)
    N = actions.shape[0]
    fmax = t[MAX_FORCE]
    F, R0 = W[0, :N], W[1, :N]
    done = prev_done[:N]
    ok = True
    for r in range(N):
        f = _force(actions[r], fmax)
        ok &= done[r] | np.isfinite(f)
        F[r] = f
    if not ok:
        return False
    if u_prev.shape[0] > 0:  # one-step delay: the previous step's force now (0 N after a reset)
        for r in range(N):
            f = F[r]
            F[r] = u_prev[r]
            u_prev[r] = 0.0 if done[r] else f
    for r in range(N):
        F[r] = 0.0 if done[r] else _clip(F[r], fmax)
    if int(t[REWARD]) == QUADRATIC:
        for r in range(N):
            R0[r] = _quadratic(S[0, r], S[1, r], S[2, r], S[3, r], F[r], t)
    else:
        for r in range(N):
            R0[r] = 1.0
    j = 0
    for r in range(N):
        if done[r]:
            # the start waits in W until the finishing pass (the integrating pass advances every row)
            for i in range(4):
                W[2 + i, r] = S[i, r]
            if j < starts.shape[1]:
                for i in range(4):
                    W[2 + int(t[PERM + i]), r] = t[SIGN + i] * starts[i, j]
            j += 1
    return True


@njit(cache=True, inline="always", error_model="numpy")
def _euler_row(M, m, b, l, I, g, c, th, thd, x, xd, F, dt, semi, numpy_trig):
    """One Euler (``semi``: semi-implicit Euler) step of dt, with numpy's sin and
    cos or the engine's vectorisable :func:`~invpend.sim.engine.sincos`."""
    if numpy_trig:
        sn, cs = np.sin(th), np.cos(th)
    else:
        sn, cs = sincos(th)
    thdd, xdd = _accel_trig(M, m, b, l, I, g, c, sn, cs, thd, xd, F, True)
    thd_new = thd + dt * thdd
    xd_new = xd + dt * xdd
    return th + dt * (thd_new if semi else thd), thd_new, x + dt * (xd_new if semi else xd), xd_new


@njit(**_VEC)
def _vec_euler(PT, S, a, W, r0, r1):
    """Rows r0..r1-1 advanced by Gymnasium's Euler (or semi-implicit) step,
    every row (the finished ones get their starts back when finishing): loops
    LLVM vectorises, the rows 1-d slices indexed from 0 (a loop from r0, a
    select per row, or numpy's scalar sin, it left scalar).  sin and cos are
    the engine's :func:`~invpend.sim.engine.sincos` (within 1.2e-16 of
    numpy's), numpy's when an angle is beyond its range."""
    th, thd, x, xd = S[0, r0:r1], S[1, r0:r1], S[2, r0:r1], S[3, r0:r1]
    M, m, b, lp = PT[0, r0:r1], PT[1, r0:r1], PT[2, r0:r1], PT[3, r0:r1]
    I, g, c = PT[4, r0:r1], PT[5, r0:r1], PT[6, r0:r1]
    F = W[0, r0:r1]
    dt = a[DT]
    n = r1 - r0
    big = False
    for r in range(n):
        if not abs(th[r]) <= SINCOS_RANGE:
            big = True
    semi = int(a[INTEGRATOR]) == SEMI_IMPLICIT
    if big:  # (two loops: a test inside the loop kept it scalar)
        for r in range(n):
            th[r], thd[r], x[r], xd[r] = _euler_row(M[r], m[r], b[r], lp[r], I[r], g[r], c[r], th[r], thd[r], x[r],
                                                    xd[r], F[r], dt, semi, True)  # fmt: skip
    else:
        for r in range(n):
            th[r], thd[r], x[r], xd[r] = _euler_row(M[r], m[r], b[r], lp[r], I[r], g[r], c[r], th[r], thd[r], x[r],
                                                    xd[r], F[r], dt, semi, False)  # fmt: skip


@njit(**_VEC)
def _vec_exact(PT, S, a, W, prev_done, r0, r1):
    """Rows r0..r1-1 advanced by the exact integrator (:func:`invpend.sim.dop853.advance_rows`:
    every row's step in one vectorised loop), the finished ones left at their starts."""
    dop853.advance_rows(PT, S, W[0], prev_done, a[DT], a[RTOL], a[ATOL], W[6:9], r0, r1)


@njit(cache=True, inline="always", error_model="numpy")
def _count_rows(th, thd, x, xd, F, R0, done, st, rw, te, tr, max_steps, t, n, smooth):
    """Termination, reward, step count and truncation of n rows (1-d slices),
    ``done`` the rows reset at this step (updated to those finishing now);
    returns how many finish.  ``smooth``: the task's reward is the smooth
    upright one (a constant in each inlined copy)."""
    n_done = 0
    for r in range(n):
        d = done[r]
        terminated = _terminated(th[r], thd[r], x[r], xd[r], t) & (not d)
        if smooth:
            reward = _smooth_upright(th[r], thd[r], x[r], F[r], t[MAX_FORCE])
        else:
            reward = _reward(th[r], thd[r], x[r], F[r], R0[r], terminated, t)
        count = 0 if d else st[r] + 1
        truncated = (count >= max_steps) & (not d)
        rw[r] = 0.0 if d else reward
        te[r] = terminated
        tr[r] = truncated
        st[r] = count
        finished = terminated | truncated
        done[r] = finished
        n_done += 1 if finished else 0
    return n_done


@njit(**_VEC)
def _vec_finish(PT, S, a, W, steps, prev_done, max_steps, obs, rew, term, trunc, r0, r1):
    """Rows r0..r1-1 after the plants moved: end stops, termination, reward,
    observation, step count and truncation (Gymnasium's next-step autoreset:
    a row that finished at the last step is observed at its start with reward
    0, neither terminated nor truncated, step count 0); returns how many
    finished (to reset at the next step).  Simple loops, each over every row
    with selects rather than branches (LLVM vectorises them)."""
    t = fixed_tuple(a, TASK_SIZE)
    n = r1 - r0
    done = prev_done[r0:r1]
    th, thd, x, xd = S[0, r0:r1], S[1, r0:r1], S[2, r0:r1], S[3, r0:r1]
    for r in range(n):
        if done[r]:
            for i in range(4):
                S[i, r0 + r] = W[2 + i, r0 + r]
    if t[END_STOPS] > 0.5:
        for r in range(n):
            if not done[r]:
                q = r0 + r
                thd[r], x[r], xd[r] = _end_stop(PT[1, q], PT[3, q], PT[4, q], th[r], thd[r], x[r], xd[r], t[X_LIMIT])
    F, R0 = W[0, r0:r1], W[1, r0:r1]
    st, rw, te, tr = steps[r0:r1], rew[r0:r1], term[r0:r1], trunc[r0:r1]
    # (the smooth reward calls numpy's cos and exp, which keep a loop scalar: a loop of its own)
    if int(t[REWARD]) == SMOOTH_UPRIGHT:
        n_done = _count_rows(th, thd, x, xd, F, R0, done, st, rw, te, tr, max_steps, t, n, True)
    else:
        n_done = _count_rows(th, thd, x, xd, F, R0, done, st, rw, te, tr, max_steps, t, n, False)
    for i in range(4):
        j = int(t[PERM + i])
        sign = t[SIGN + i]
        src = S[j, r0:r1]
        if j == 0 and t[WRAP] > 0.5:
            for r in range(n):
                obs[r0 + r, i] = sign * _wrap(src[r])
        else:
            for r in range(n):
                obs[r0 + r, i] = sign * src[r]
    return n_done


@njit(**_VEC)
def _vec_rows(PT, S, a, W, steps, prev_done, max_steps, obs, rew, term, trunc, r0, r1):
    """Rows r0..r1-1 of a vector step, once prepared: advanced, then finished."""
    if int(a[INTEGRATOR]) == EXACT:
        _vec_exact(PT, S, a, W, prev_done, r0, r1)
    else:
        _vec_euler(PT, S, a, W, r0, r1)
    return _vec_finish(PT, S, a, W, steps, prev_done, max_steps, obs, rew, term, trunc, r0, r1)


@njit(cache=True, error_model="numpy")
def step_vec(PT, S, actions, u_prev, a, W, steps, prev_done, starts, max_steps, obs, rew, term, trunc, L):
    """One step of N environments with Gymnasium's next-step autoreset, in one
    call on one thread.

    Rows with ``prev_done`` are reset to the columns of ``starts`` (4, n_done,
    observation order, in row order): reward 0, not terminated or truncated,
    step count 0, their action ignored, as Gymnasium's CartPoleVectorEnv.  The
    others advance by one period under their action: a force [N] (float
    ``actions``), or 0 / 1 for -F_max / +F_max (integer ``actions``); with
    ``u_prev`` non-empty each applies the previous step's force (one-step
    delay).  ``PT`` (7, n) and ``S`` (4, n) are the parameters and states as
    structure of arrays, n >= N rounded up to whole blocks of ``L`` rows;
    ``W`` (W_ROWS, n) is work.  Returns how many environments finished (to reset at
    the next step), or -1 (nothing changed) for an invalid action.
    """
    if not _vec_prepare(S, actions, u_prev, a, prev_done, starts, W):
        return -1
    return _vec_rows(PT, S, a, W, steps, prev_done, max_steps, obs, rew, term, trunc, 0, actions.shape[0])


@njit(cache=True, parallel=True, error_model="numpy")
def step_vec_threads(PT, S, actions, u_prev, a, W, steps, prev_done, starts, max_steps, obs, rew, term, trunc, L,
                     n_chunks):  # fmt: skip
    """:func:`step_vec` on numba's threads: the rows split into ``n_chunks``
    contiguous chunks of whole blocks of ``L`` rows, one a thread."""
    if not _vec_prepare(S, actions, u_prev, a, prev_done, starts, W):
        return -1
    N = actions.shape[0]
    n_blocks = (N + L - 1) // L
    n_chunks = max(1, min(n_blocks, n_chunks))
    n_done = 0
    for c in prange(n_chunks):
        r0 = c * n_blocks // n_chunks * L
        r1 = min(N, (c + 1) * n_blocks // n_chunks * L)
        n_done += _vec_rows(PT, S, a, W, steps, prev_done, max_steps, obs, rew, term, trunc, r0, r1)
    return n_done


@njit(cache=True, error_model="numpy")
def write_obs_cols(S, a, obs):
    """The observations of every state column (after a reset)."""
    for r in range(obs.shape[0]):
        write_obs(S[0, r], S[1, r], S[2, r], S[3, r], a, obs[r])
