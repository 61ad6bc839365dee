"""The compiled step of the environments: N cart-poles advanced by one control
period with their task's reward, termination and observation, in one call.

Integrators:

``exact``
    the plant stepper's integrator (:func:`invpend.sim.stepper.advance`: the
    engine's Dormand-Prince 5(4) pair at the engine's tolerances) with the
    force held over the period, the same numbers as
    :func:`invpend.sim.stepper.step`.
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

from ..sim import stepper

# the engine's compiled accelerations_core (numba cannot compile that function as it stands: it delegates
# to accelerations_trig_core, a plain function the engine compiles beside it)
from ..sim.engine import _accel
from ..sim.stepper import advance

EXACT, EULER, SEMI_IMPLICIT = 0, 1, 2
INTEGRATORS = {"exact": EXACT, "euler": EULER, "semi-implicit": SEMI_IMPLICIT}

#: reward codes
ALIVE, QUADRATIC, SMOOTH_UPRIGHT, SUTTON_BARTO = 0, 1, 2, 3
#: termination codes: |theta| or |x| beyond the limits (balance), Gymnasium's
#: four comparisons (NaN does not terminate, as there), never (swing-up)
TERM_LIMITS, TERM_GYMNASIUM, TERM_NEVER = 0, 1, 2

_N_WORK = stepper._N_STAGES + 1  # rows of the Dormand-Prince work array, as step_many allocates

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


@njit(cache=True, inline="always", error_model="numpy")
def _advance(p, z, F, a, K, y_tmp):
    """z <- the state after one control period under the held force F."""
    integrator = int(a[INTEGRATOR])
    dt = a[DT]
    if integrator == EXACT:
        advance(p, z, F, dt, True, a[RTOL], a[ATOL], K, y_tmp, z)
        return
    thdd, xdd = _accel(p[0], p[1], p[2], p[3], p[4], p[5], p[6], z[0], z[1], z[3], F, True)
    if integrator == EULER:
        z[2] = z[2] + dt * z[3]
        z[3] = z[3] + dt * xdd
        z[0] = z[0] + dt * z[1]
        z[1] = z[1] + dt * thdd
    else:
        z[3] = z[3] + dt * xdd
        z[2] = z[2] + dt * z[3]
        z[1] = z[1] + dt * thdd
        z[0] = z[0] + dt * z[1]


@njit(cache=True, inline="always", error_model="numpy")
def _end_stop(p, z, x_limit):
    """An inelastic stop at the track's end: the cart's velocity drops to zero
    by an impulse along x, which leaves the pendulum's generalised momentum
    p_theta = m l cos(theta) x' + (I + m l^2) theta' unchanged."""
    if abs(z[2]) <= x_limit:
        return
    s = 1.0 if z[2] > 0 else -1.0
    z[2] = s * x_limit
    if z[3] * s > 0.0:
        m, l, inertia = p[1], p[3], p[4]
        z[1] = z[1] + m * l * np.cos(z[0]) * z[3] / (inertia + m * l * l)
        z[3] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _smooth_upright(z, F, max_force):
    """dm_control's cartpole swing-up reward (suite/cartpole.py, smooth
    variant): upright * small_control * small_velocity * centered, each factor
    in [0, 1], with the control normalised to the force limit."""
    upright = (np.cos(z[0]) + 1.0) / 2.0
    d = abs(z[2]) / 2.0 * _GAUSS_SCALE
    centered = (1.0 + np.exp(-0.5 * d * d)) / 2.0
    u = F / max_force
    small_control = (4.0 + (1.0 - u * u if abs(u) < 1.0 else 0.0)) / 5.0
    d = abs(z[1]) / 5.0 * _GAUSS_SCALE
    small_velocity = (1.0 + np.exp(-0.5 * d * d)) / 2.0
    return upright * small_control * small_velocity * centered


@njit(cache=True, inline="always", error_model="numpy")
def _terminated(z, a):
    kind = int(a[TERMINATION])
    if kind == TERM_NEVER:
        return not (np.isfinite(z[0]) and np.isfinite(z[1]) and np.isfinite(z[2]) and np.isfinite(z[3]))
    xl, tl = a[X_LIMIT], a[THETA_LIMIT]
    if kind == TERM_GYMNASIUM:
        return z[2] < -xl or z[2] > xl or z[0] < -tl or z[0] > tl
    ok = abs(z[0]) <= tl and abs(z[2]) <= xl and np.isfinite(z[1]) and np.isfinite(z[3])
    return not ok


@njit(cache=True, inline="always", error_model="numpy")
def write_obs(z, a, out):
    """out = the observation of z: out[i] = SIGN[i] z[PERM[i]], theta wrapped
    to [-pi, pi) when the task says so (exact for |theta| < pi)."""
    wrap = a[WRAP] > 0.5
    for i in range(4):
        j = int(a[PERM + i])
        v = z[j]
        if wrap and j == 0:
            v = v - 2.0 * np.pi * np.floor((v + np.pi) / (2.0 * np.pi))
        out[i] = a[SIGN + i] * v


@njit(cache=True, inline="always", error_model="numpy")
def _before(z, F, a):
    """What a step knows before the plant moves: (the force clipped to the
    limit, the reward so far)."""
    fmax = a[MAX_FORCE]
    if F > fmax:
        F = fmax
    elif F < -fmax:
        F = -fmax
    reward = 1.0
    if int(a[REWARD]) == QUADRATIC:
        # left rectangle of the integral of z'Qz + R F^2 over the period
        acc = a[R_WEIGHT] * F * F
        for i in range(4):
            for j in range(4):
                acc += z[i] * a[QC + 4 * i + j] * z[j]
        reward = -acc * a[DT]
    return F, reward


@njit(cache=True, inline="always", error_model="numpy")
def _after(p, z, F, reward, a, obs):
    """The rest of a step once the plant has moved: end stops, termination,
    the reward, the observation; returns (reward, terminated)."""
    if a[END_STOPS] > 0.5:
        _end_stop(p, z, a[X_LIMIT])
    term = _terminated(z, a)
    kind = int(a[REWARD])
    if kind == SMOOTH_UPRIGHT:
        reward = _smooth_upright(z, F, a[MAX_FORCE])
    elif kind == SUTTON_BARTO:
        reward = -1.0 if term else 0.0
    write_obs(z, a, obs)
    return reward, term


@njit(cache=True, inline="always", error_model="numpy")
def _step_row(p, z, F, a, K, y_tmp, obs):
    """One environment's step; returns (reward, terminated)."""
    F, reward = _before(z, F, a)
    _advance(p, z, F, a, K, y_tmp)
    return _after(p, z, F, reward, a, obs)


#: the single environment's buffer: parameters, state, force, observation, [reward, terminated]
ONE_P, ONE_Z, ONE_U, ONE_OBS, ONE_OUT, ONE_SIZE = 0, 7, 11, 12, 16, 18


@njit(cache=True, error_model="numpy")
def step_one(buf, a, work):
    """The single environment's step (no threads) on its buffer (layout
    ``ONE_*``): the state advanced, the observation, reward and termination
    written; ``work`` (stages + 2, 4) holds the integrator's work arrays."""
    z = buf[ONE_Z : ONE_Z + 4]
    r, t = _step_row(
        buf[ONE_P : ONE_P + 7], z, buf[ONE_U], a, work[:_N_WORK], work[_N_WORK], buf[ONE_OBS : ONE_OBS + 4]
    )
    buf[ONE_OUT] = r
    buf[ONE_OUT + 1] = 1.0 if t else 0.0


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


@njit(cache=True, inline="always", error_model="numpy")
def _start_row(z, a, o):
    """z <- the problem4 state of the observation-order start o."""
    for i in range(4):
        z[int(a[PERM + i])] = a[SIGN + i] * o[i]


@njit(cache=True, inline="always", error_model="numpy")
def _vec_row(r, P, Z, actions, u_prev, a, work, steps, prev_done, max_steps, obs, rew, term, trunc):
    """Row r of :func:`step_all`; returns 1 if it finished, else 0."""
    if prev_done[r]:
        _autoreset(r, Z, a, u_prev, steps, prev_done, obs, rew, term, trunc)
        return 0
    F = _force(actions[r], a[MAX_FORCE])
    if u_prev.shape[0] > 0:
        F, u_prev[r] = u_prev[r], F
    w = work[r]
    rr, tt = _step_row(P[r], Z[r], F, a, w[:_N_WORK], w[_N_WORK], obs[r])
    return _record(r, rr, tt, steps, prev_done, max_steps, rew, term, trunc)


@njit(cache=True, inline="always", error_model="numpy")
def _autoreset(r, Z, a, u_prev, steps, prev_done, obs, rew, term, trunc):
    """Row r's autoreset step (Gymnasium's next-step mode): its start observed,
    reward 0, neither terminated nor truncated, step count 0, no delayed force."""
    write_obs(Z[r], a, obs[r])
    rew[r] = 0.0
    term[r] = False
    trunc[r] = False
    steps[r] = 0
    prev_done[r] = False
    if u_prev.shape[0] > 0:
        u_prev[r] = 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _record(r, reward, terminated, steps, prev_done, max_steps, rew, term, trunc):
    """Row r's reward, termination, step count and truncation after its step;
    returns 1 if it finished (to reset at the next step), else 0."""
    rew[r] = reward
    term[r] = terminated
    steps[r] += 1
    tr = steps[r] >= max_steps
    trunc[r] = tr
    if terminated or tr:
        prev_done[r] = True
        return 1
    return 0


@njit(cache=True, inline="always", error_model="numpy")
def _prepare(Z, actions, a, prev_done, starts):
    """The serial part of a vector step: every action checked before anything
    changes (False: an invalid one), then the environments that finished at the
    last step put at their starts, the columns of ``starts`` (4, n, observation
    order) in row order."""
    N = Z.shape[0]
    for r in range(N):
        if not (prev_done[r] or np.isfinite(_force(actions[r], a[MAX_FORCE]))):
            return False
    j = 0
    for r in range(N):
        if prev_done[r] and j < starts.shape[1]:
            _start_row(Z[r], a, starts[:, j])
            j += 1
    return True


@njit(cache=True, parallel=True, error_model="numpy")
def step_all(P, Z, actions, u_prev, a, work, steps, prev_done, starts, max_steps, obs, rew, term, trunc, n_chunks):
    """One step of N environments with Gymnasium's next-step autoreset, in one call.

    Rows with ``prev_done`` are reset to the columns of ``starts`` (4, n_done,
    observation order, in row order): reward 0, not terminated or truncated,
    step count 0, their action ignored, as Gymnasium's CartPoleVectorEnv.  The
    others advance by one period under their action: a force [N] (float
    ``actions``), or 0 / 1 for -F_max / +F_max (integer ``actions``); with
    ``u_prev`` non-empty each applies the previous step's force (one-step
    delay).  ``work`` (N, stages + 2, 4) holds the integrator's work arrays
    (allocated once: an allocation per row costs more than an Euler step).
    Returns how many environments finished (to reset at the next step), or -1
    (nothing changed) for an invalid action.  The rows are split into
    ``n_chunks`` contiguous chunks on numba's threads (1: one thread, without
    changing numba's thread count, which costs more than a small step).
    """
    if not _prepare(Z, actions, a, prev_done, starts):
        return -1
    N = Z.shape[0]
    n_chunks = max(1, min(N, n_chunks))
    n_done = 0
    for c in prange(n_chunks):
        for r in range(c * N // n_chunks, (c + 1) * N // n_chunks):
            n_done += _vec_row(r, P, Z, actions, u_prev, a, work, steps, prev_done, max_steps, obs, rew, term, trunc)
    return n_done


@njit(cache=True, error_model="numpy")
def write_obs_rows(Z, rows, a, obs):
    """write_obs for the given rows (the environments just reset)."""
    for r in rows:
        write_obs(Z[r], a, obs[r])


@njit(cache=True, error_model="numpy", _nrt=False)
def _lanes_chunk(P_all, Z, actions, u_prev, a, steps, prev_done, max_steps, obs, rew, term, trunc, b0, b1, work, R0):
    """Blocks b0..b1-1 of :func:`step_all_lanes` (without numba's reference
    counting: it allocates nothing, its caller hands it the lanes' work arrays);
    returns how many environments finished."""
    Y, P, F, act, K, W, V = work
    N = Z.shape[0]
    L = Y.shape[1]
    delay = u_prev.shape[0] > 0
    n_done = 0
    for b in range(b0, b1):
        for l in range(L):
            r = b * L + l
            rr = min(r, N - 1)  # lanes past the end integrate the last plant, unused
            act[l] = False
            if r < N and prev_done[r]:
                _autoreset(r, Z, a, u_prev, steps, prev_done, obs, rew, term, trunc)
                F[l] = 0.0
            elif r < N:
                f = _force(actions[r], a[MAX_FORCE])
                if delay:
                    f, u_prev[r] = u_prev[r], f
                F[l], R0[l] = _before(Z[r], f, a)
                act[l] = True
            for i in range(4):
                Y[i, l] = Z[rr, i]
            for q in range(7):
                P[q, l] = P_all[rr, q]
        stepper.advance_lanes(P, Y, F, a[DT], True, a[RTOL], a[ATOL], act, K, W, V)
        for l in range(L):
            if act[l]:
                r = b * L + l
                z = Z[r]
                for i in range(4):
                    z[i] = Y[i, l]
                rr_, tt = _after(P_all[r], z, F[l], R0[l], a, obs[r])
                n_done += _record(r, rr_, tt, steps, prev_done, max_steps, rew, term, trunc)
    return n_done


@njit(cache=True, parallel=True, error_model="numpy")
def step_all_lanes(
    P_all, Z, actions, u_prev, a, steps, prev_done, starts, max_steps, obs, rew, term, trunc, L, n_chunks
):
    """:func:`step_all` for the exact integrator: the plants of L
    environments integrated side by side (:func:`invpend.sim.stepper.advance_lanes`,
    SIMD lockstep, each lane its own step sizes), the blocks split into
    ``n_chunks`` contiguous chunks, one a thread.  The same arguments (and L,
    the lanes), the same results to rounding (the lanes' sin and cos: see
    advance_lanes)."""
    if not _prepare(Z, actions, a, prev_done, starts):
        return -1
    n_blocks = (Z.shape[0] + L - 1) // L
    n_chunks = max(1, min(n_blocks, n_chunks))
    n_done = 0
    for c in prange(n_chunks):
        work = stepper.lane_work(L)
        R0 = np.zeros(L)
        n_done += _lanes_chunk(P_all, Z, actions, u_prev, a, steps, prev_done, max_steps, obs, rew, term, trunc,
                               c * n_blocks // n_chunks, (c + 1) * n_blocks // n_chunks, work, R0)  # fmt: skip
    return n_done
