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

The pieces, each a small compiled function that numba inlines into its caller:

* :func:`dp_step`: one Dormand-Prince step of any right-hand side ``f(y, out, args)``
  (the closed loop here, the plant under a held force in :mod:`invpend.sim.stepper`);
  :func:`initial_step`, :func:`shrink` and :func:`grow` choose the step sizes;
* :func:`loop_rhs` / :func:`control_force`: the closed loop's right-hand side
  and the force its controller applies;
* :func:`sample`: the sampled controller's update at a sample instant;
* :func:`locate`: one bisection on the dense output, for the stop events and
  the swing-up hand-over alike;
* :func:`emit`: the output rows that fall inside a step.

The run's data come in named bundles (:class:`PlantArgs`,
:class:`ControllerArgs`, :class:`SwingUpArgs`, :class:`Schedule`,
:class:`Options`), numba-typed named tuples of arrays and scalars.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import config as _numba_config
from numba import njit, prange

from .._compat.numba_internals import NO_REFCOUNT
from ..models.nonlinear import accelerations_trig_core, force_for_cart_acceleration_core

#: numba inlines most pieces into their callers
_INLINE = "always"

_accel_trig = njit(cache=True, inline=_INLINE)(accelerations_trig_core)
_force_for_acceleration = njit(cache=True, inline=_INLINE)(force_for_cart_acceleration_core)


@njit(cache=True, inline=_INLINE)
def _accel(M, m, b, l, I, g, c, theta, theta_dot, x_dot, u, force_input):
    """:func:`invpend.models.nonlinear.accelerations_core`, compiled (numba cannot call the
    plain function it delegates to, so the one line that takes sin and cos is here)."""
    return _accel_trig(M, m, b, l, I, g, c, np.sin(theta), np.cos(theta), theta_dot, x_dot, u, force_input)


# Dormand-Prince 5(4) tableau (Dormand and Prince 1980) and the dense-output matrix (Shampine
# 1986, the optimum c6), written as scipy's ``scipy.integrate._ivp.rk.RK45`` writes them (the same
# fractions, so the same floats; tests/test_startup.py checks them equal): compile-time constants.
# Literal rather than imported: importing scipy.integrate costs a command 0.3 s or more.
RK_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1], dtype=float)
RK_A = np.array(
    [
        [0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    ],
    dtype=float,
)
RK_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84], dtype=float)
RK_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40], dtype=float)
RK_P = np.array(
    [
        [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0, 0, 0, 0],
        [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ],
    dtype=float,
)
N_STAGES = RK_B.shape[0]  # 6; K has N_STAGES + 1 rows (the last is f at the new point: FSAL)

EVENT_NONE, EVENT_FELL, EVENT_TRACK, EVENT_DIVERGED, EVENT_STEP = 0, 1, 2, 3, 4
EVENT_NAMES = {
    EVENT_FELL: "fell",
    EVENT_TRACK: "left the track",
    EVENT_DIVERGED: "diverged",
    EVENT_STEP: "step size underflow",
}
#: the integration stops (event "step size underflow") rather than take more steps than this
MAX_STEPS = 50_000_000
#: the shortest step relative to max(1, abs(t)), 16 units in the last place of t: a shorter step proposed
#: is the event "step size underflow" (a step cut shorter, to end on a segment's end, is taken)
H_MIN_REL = 16 * 2.220446049250313e-16
#: a state entry beyond this is divergence (before it overflows)
DIVERGED = 1e12

SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
_EXPONENT = -1.0 / 5.0  # step-size exponent: -1 / (error estimator order 4 + 1)

#: the plant: parameters (M, m, b, l, I, g, c) (SI, a tuple of floats), force (True) or
#: acceleration input, linearised (True: z' = A z + B F with S = [A | B], 4 x 5) or nonlinear
PlantArgs = namedtuple("PlantArgs", "par force_input linear S")
#: the controller as system matrices S = [[A, B], [C, D]] ((nc + 1) x (nc + 5), on w = [z, r]):
#: continuous (Sc), or sampled (Sd) every Ts [s], its output optionally one sample late (delay);
#: actuator limit u_max [N].  (One matrix, not four: numba counts references to every array a
#: compiled piece receives, and the right-hand side is entered six times a step.)
ControllerArgs = namedtuple("ControllerArgs", "continuous Sc Sd Ts delay u_max")
#: energy swing-up (see :class:`invpend.sim.blocks.SwingUp`); ``enabled`` False: none
SwingUpArgs = namedtuple("SwingUpArgs", "enabled k a_max kx kv theta_switch rate_switch")
#: breakpoints bp_t [s] with the disturbance bp_d [N] and reference bp_r [m] in force after each;
#: measurement noise, one row per sample
Schedule = namedtuple("Schedule", "bp_t bp_d bp_r noise")
#: end time, output times, tolerances, largest step, stop limits ``|theta|`` and ``|x|``
Options = namedtuple("Options", "t_end t_out rtol atol h_max theta_limit x_limit")
#: the closed loop's right-hand side on one integration segment: the plant, the controller, and
#: what is in force there (held force, disturbance, reference, swing-up on).  Flat: numba
#: unpacking nested bundles in the innermost loop costs reference counting on every array.
LoopRHS = namedtuple("LoopRHS", "par force_input linear Sp continuous Sc u_max swing u_hold d r swinging")
#: what :func:`simulate_core` returns
Result = namedtuple("Result", "Y U D XD n_written event event_time n_steps n_rhs switch_time switch_state")


def system_matrix(A, B, C, D) -> np.ndarray:
    """[[A, B], [C, D]] of an LTI controller on w = [z, r] (nc states): (nc + 1) x (nc + 5).

    Parameters
    ----------
    A, B, C, D : array_like
        The controller's matrices, shapes (nc, nc), (nc, 5), (nc,), (5,); its output is the
        force [N] on w = [theta, theta_dot, x, x_dot, r].

    Returns
    -------
    ndarray, shape (nc + 1, nc + 5)
        The system matrix.
    """
    nc = np.shape(A)[0] if np.size(A) else 0
    S = np.zeros((nc + 1, nc + 5))
    S[:nc, :nc] = np.reshape(A, (nc, nc))
    S[:nc, nc:] = np.reshape(B, (nc, 5))
    S[nc, :nc] = np.reshape(C, nc)
    S[nc, nc:] = np.reshape(D, 5)
    return S


# ---------------------------------------------------------------- step: Dormand-Prince


@njit(cache=True, inline=_INLINE)
def copy(dst, src):
    """dst[...] = src for 1-d arrays of one length, element by element (a slice assignment
    needs numba's reference counting, which the kernels run without).

    Parameters
    ----------
    dst : ndarray
        Written.
    src : ndarray
        Read, the same length.
    """
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@njit(cache=True, inline=_INLINE)
def _rms(v, y_a, y_b, rtol, atol):
    acc = 0.0
    for i in range(v.shape[0]):
        sc = atol + rtol * max(abs(y_a[i]), abs(y_b[i]))
        acc += (v[i] / sc) ** 2
    return np.sqrt(acc / v.shape[0])


@njit(cache=True, inline=_INLINE)
def dp_step(f, args, y, K, h, y_new, y_tmp, err, rtol, atol):
    """One Dormand-Prince 5(4) step of size ``h`` of y' = f(y) from ``y``.

    ``K[0]`` must hold f(y); fills the stages ``K[1:]`` (``K[N_STAGES]`` is
    f(y_new), the next step's first stage), the 5th-order solution ``y_new``
    and returns the scaled RMS norm of the error estimate (1e10 if not finite).
    ``f(y, out, args)`` writes dy/dt into ``out``.

    Parameters
    ----------
    f : callable
        The right-hand side, compiled.
    args : tuple
        Its last argument.
    y : ndarray
        The state at the step's start.
    K : ndarray, shape (N_STAGES + 1, n)
        Stage derivatives; ``K[0]`` given, the rest written.
    h : float
        Step size [s].
    y_new : ndarray
        Receives the 5th-order solution.
    y_tmp, err : ndarray
        Work arrays.
    rtol, atol : float
        Integration tolerances.

    Returns
    -------
    float
        The error norm (accept the step when <= 1).
    """
    n = y.shape[0]
    for s in range(1, N_STAGES):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                acc += RK_A[s, j] * K[j, i]
            y_tmp[i] = y[i] + h * acc
        f(y_tmp, K[s], args)
    for i in range(n):
        acc = 0.0
        for j in range(N_STAGES):
            acc += RK_B[j] * K[j, i]
        y_new[i] = y[i] + h * acc
    f(y_new, K[N_STAGES], args)
    for i in range(n):
        acc = 0.0
        for j in range(N_STAGES + 1):
            acc += RK_E[j] * K[j, i]
        err[i] = h * acc
    en = _rms(err, y, y_new, rtol, atol)
    if not np.isfinite(en):
        en = 1e10
    return en


@njit(cache=True, inline=_INLINE)
def initial_step(f, args, y, K0, rtol, atol, h0_max, h_max, y_tmp, f_tmp):
    """The first step size (Hairer, Norsett and Wanner II.4), as scipy's
    ``solve_ivp``; ``K0`` = f(y).  The trial step is at most ``h0_max``, the
    result at most ``h_max``.

    Parameters
    ----------
    f : callable
        The right-hand side, compiled.
    args : tuple
        Its last argument.
    y : ndarray
        The initial state.
    K0 : ndarray
        f(y).
    rtol, atol : float
        Integration tolerances.
    h0_max : float
        Largest trial step [s].
    h_max : float
        Largest step [s].
    y_tmp, f_tmp : ndarray
        Work arrays.

    Returns
    -------
    float
        The first step size [s].
    """
    n = y.shape[0]
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (K0[i] / sc) ** 2
    d0 = np.sqrt(d0 / n)
    d1 = np.sqrt(d1 / n)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, h0_max)
    for i in range(n):
        y_tmp[i] = y[i] + h0 * K0[i]
    f(y_tmp, f_tmp, args)
    d2 = 0.0
    for i in range(n):
        sc = atol + abs(y[i]) * rtol
        d2 += ((f_tmp[i] - K0[i]) / sc) ** 2
    d2 = np.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** -_EXPONENT
    return min(100 * h0, h1, h_max)


@njit(cache=True, inline=_INLINE)
def shrink_factor(p):
    """The factor for the step after a rejected one, from the power ``p`` = en^(-1/5) of its error
    norm en > 1 (:func:`shrink` and the lanes compute it with libm's ``pow``).

    Parameters
    ----------
    p : float
        en ** (-1/5) of the rejected step's error norm en (dimensionless).

    Returns
    -------
    float
        The factor, in [MIN_FACTOR, 1).
    """
    return max(MIN_FACTOR, SAFETY * p)


@njit(cache=True, inline=_INLINE)
def grow_factor(p, rejected):
    """The factor for the step after an accepted one, from the power ``p`` = en^(-1/5) of its error
    norm en <= 1 (inf for en = 0); not above 1 right after a rejection.

    Parameters
    ----------
    p : float
        en ** (-1/5) of the accepted step's error norm en (dimensionless), inf if en = 0.
    rejected : bool
        Whether the step before it was rejected.

    Returns
    -------
    float
        The factor, at most MAX_FACTOR.
    """
    factor = min(MAX_FACTOR, SAFETY * p)
    return min(1.0, factor) if rejected else factor


@njit(cache=True, inline=_INLINE)
def shrink(en):
    """The factor for the step after a rejected one (error norm ``en`` > 1).

    Parameters
    ----------
    en : float
        The rejected step's error norm.

    Returns
    -------
    float
        The factor, in [MIN_FACTOR, 1).
    """
    return shrink_factor(en**_EXPONENT)


@njit(cache=True, inline=_INLINE)
def grow(en, rejected):
    """The factor for the step after an accepted one (not above 1 right after a rejection).

    Parameters
    ----------
    en : float
        The accepted step's error norm.
    rejected : bool
        Whether the step before it was rejected.

    Returns
    -------
    float
        The factor, at most MAX_FACTOR.
    """
    return grow_factor(np.inf if en == 0.0 else en**_EXPONENT, rejected)


@njit(cache=True, inline=_INLINE)
def _step_too_small(h, t):
    """Whether the step ``h`` proposed is not above the smallest step at time ``t``, H_MIN_REL max(1, |t|)
    (a NaN is too small): the event "step size underflow".  The callers pass the step proposed, not
    the one cut to a segment's or period's end (a sliver a few ulp short of the end is stepped)."""
    return not (h > H_MIN_REL * max(1.0, abs(t)))


@njit(cache=True, inline=_INLINE)
def dense(y_old, K, h, theta, out):
    """The dense output at the fraction ``theta`` of the step from ``y_old``.

    Parameters
    ----------
    y_old : ndarray
        The state at the step's start.
    K : ndarray
        The step's stage derivatives.
    h : float
        Step size [s].
    theta : float
        Fraction of the step [-], in [0, 1] (not an angle).
    out : ndarray
        Receives the state.
    """
    n = y_old.shape[0]
    t1 = theta
    t2 = t1 * theta
    t3 = t2 * theta
    t4 = t3 * theta
    for i in range(n):
        acc = 0.0
        for s in range(K.shape[0]):
            acc += K[s, i] * (RK_P[s, 0] * t1 + RK_P[s, 1] * t2 + RK_P[s, 2] * t3 + RK_P[s, 3] * t4)
        out[i] = y_old[i] + h * acc


@njit(cache=True, inline=_INLINE)
def locate(pred, pargs, y_old, K, h, y_tmp):
    """The fraction of the step at which ``pred(y, pargs)`` first holds, by
    bisection on the dense output (``pred`` holds at the step's end).

    Parameters
    ----------
    pred : callable
        ``pred(y, pargs) -> bool``, compiled.
    pargs : tuple
        Its second argument.
    y_old : ndarray
        The state at the step's start.
    K : ndarray
        The step's stage derivatives.
    h : float
        Step size [s].
    y_tmp : ndarray
        Work array.

    Returns
    -------
    float
        The fraction, in (0, 1].
    """
    lo = 0.0
    hi = 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        dense(y_old, K, h, mid, y_tmp)
        if pred(y_tmp, pargs):
            hi = mid
        else:
            lo = mid
    return hi


# ---------------------------------------------------------------- the closed loop


@njit(cache=True, inline=_INLINE)
def _plant_derivative(par, force_input, z, F, out):
    """z' of the nonlinear plant under the force (or cart acceleration) F."""
    thdd, xdd = _accel(par[0], par[1], par[2], par[3], par[4], par[5], par[6], z[0], z[1], z[3], F, force_input)
    out[0] = z[1]
    out[1] = thdd
    out[2] = z[3]
    out[3] = xdd


@njit(cache=True, inline=_INLINE)
def held_input_rhs(y, out, args):
    """The plant alone under a held input: ``args`` = (par, F, force_input).

    Parameters
    ----------
    y : ndarray, shape (4,)
        Plant state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    out : ndarray, shape (4,)
        Receives dy/dt.
    args : tuple
        Parameter row [M, m, b, l, I, g, c], the held force F [N] (or cart acceleration
        [m/s^2]) and whether it is a force.

    Returns
    -------
    float
        F.
    """
    par, F, force_input = args
    _plant_derivative(par, force_input, y, F, out)
    return F


@njit(cache=True, inline=_INLINE)
def _lti_output(S, x, x0, z, theta, r):
    """C x[x0:] + D [theta, z[1:4], r]: the output of the LTI controller S = [[A, B], [C, D]]
    (``theta`` in place of z[0])."""
    nc = S.shape[0] - 1
    u = 0.0
    for i in range(nc):
        u += S[nc, i] * x[x0 + i]
    u += S[nc, nc] * theta
    for i in range(1, 4):
        u += S[nc, nc + i] * z[i]
    return u + S[nc, nc + 4] * r


@njit(cache=True, inline=_INLINE)
def swing_up_force(z, par, swing, force_input):
    """Energy control (Astrom and Furuta 2000) of the cart acceleration, plus a
    weak spring keeping the cart near x = 0, turned into a force through the
    model's own cart equation (:func:`force_for_cart_acceleration_core`).

    E = 1/2 J theta'^2 + m g l (cos theta - 1) is 0 upright at rest; with
    J theta'' = m g l sin theta - m l cos theta x'' - c theta' the energy
    changes as dE/dt = -m l cos(theta) theta' x'' - c theta'^2, so
    x'' = k E sign(theta' cos theta) drives E to 0 from either side.

    Parameters
    ----------
    z : ndarray
        Plant state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    par : ndarray, shape (7,)
        Parameter row [M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]].
    swing : SwingUpArgs
        The swing-up gains.
    force_input : bool
        Return the force [N] (True) or the cart acceleration [m/s^2].

    Returns
    -------
    float
        The force [N], or the cart acceleration [m/s^2].
    """
    M, m, b, l, I, g, c = par[0], par[1], par[2], par[3], par[4], par[5], par[6]
    J = I + m * l * l
    th, thd, x, xd = z[0], z[1], z[2], z[3]
    cos = np.cos(th)
    E = 0.5 * J * thd * thd + m * g * l * (cos - 1.0)
    sgn = 1.0 if thd * cos >= 0.0 else -1.0
    a = swing.k * E * sgn
    if a > swing.a_max:
        a = swing.a_max
    elif a < -swing.a_max:
        a = -swing.a_max
    a = a - swing.kx * x - swing.kv * xd
    if not force_input:
        return a
    return _force_for_acceleration(M, m, b, l, I, g, c, th, thd, xd, a)


@njit(cache=True, inline=_INLINE)
def control_force(y, a):
    """The force the controller applies at the loop state ``y`` (after saturation).

    While the swing-up is on it drives the cart; afterwards (latched) the LTI
    controller does, on the angle wrapped to (-pi, pi].

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    a : LoopRHS
        The segment's loop.

    Returns
    -------
    float
        The force [N] (or cart acceleration [m/s^2]), saturated.
    """
    if a.swinging:
        u = swing_up_force(y, a.par, a.swing, a.force_input)
    elif a.continuous:
        theta = np.arctan2(np.sin(y[0]), np.cos(y[0])) if a.swing.enabled else y[0]
        u = _lti_output(a.Sc, y, 4, y, theta, a.r)
    else:
        u = a.u_hold
    if u > a.u_max:
        u = a.u_max
    elif u < -a.u_max:
        u = -a.u_max
    return u


@njit(cache=True, inline=_INLINE)
def loop_rhs(y, out, a):
    """dy/dt of the closed loop (``a``: a :class:`LoopRHS`); returns the plant force F.

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    out : ndarray
        Receives dy/dt.
    a : LoopRHS
        The segment's loop.

    Returns
    -------
    float
        The plant force F = u + d [N].
    """
    F = control_force(y, a) + a.d
    if a.linear:
        Sp = a.Sp
        for i in range(4):
            acc = Sp[i, 4] * F
            for j in range(4):
                acc += Sp[i, j] * y[j]
            out[i] = acc
    else:
        _plant_derivative(a.par, a.force_input, y, F, out)
    if a.continuous:
        Sc, r = a.Sc, a.r
        nc = y.shape[0] - 4
        for i in range(nc):
            acc = Sc[i, nc + 4] * r
            for j in range(4):
                acc += Sc[i, nc + j] * y[j]
            for j in range(nc):
                acc += Sc[i, j] * y[4 + j]
            out[4 + i] = acc
    return F


@njit(cache=True, inline=_INLINE)
def sample(y, noise_row, r, ctrl, xd, xd_used, zm, xd_new):
    """The sampled controller at a sample instant: measure (state plus noise),
    compute its output from its state ``xd`` (kept in ``xd_used``), update
    ``xd``; returns the output.

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    noise_row : ndarray, shape (4,)
        The measurement noise at this sample [rad, rad/s, m, m/s].
    r : float
        The cart reference [m].
    ctrl : ControllerArgs
        The controller.
    xd : ndarray
        The sampled controller's state, updated.
    xd_used : ndarray
        Receives the state the output was computed from.
    zm : ndarray, shape (4,)
        Receives the measurement.
    xd_new : ndarray
        Work array.

    Returns
    -------
    float
        The controller's output [N], before saturation.
    """
    for i in range(4):
        zm[i] = y[i] + noise_row[i]
    Sd = ctrl.Sd
    nc = xd.shape[0]
    u_k = _lti_output(Sd, xd, 0, zm, zm[0], r)
    copy(xd_used, xd)
    for i in range(nc):
        acc = Sd[i, nc + 4] * r
        for j in range(4):
            acc += Sd[i, nc + j] * zm[j]
        for j in range(nc):
            acc += Sd[i, j] * xd[j]
        xd_new[i] = acc
    copy(xd, xd_new)
    return u_k


@njit(cache=True, inline=_INLINE)
def violation(y, theta_limit, x_limit):
    """The stop event the state is in (EVENT_NONE if none).

    Parameters
    ----------
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    theta_limit : float
        The run stops ("fell") when ``|theta|`` exceeds this [rad].
    x_limit : float
        The run stops ("left the track") when ``|x|`` exceeds this [m].

    Returns
    -------
    int
        EVENT_NONE, EVENT_FELL, EVENT_TRACK or EVENT_DIVERGED.
    """
    for i in range(y.shape[0]):
        if not np.isfinite(y[i]) or abs(y[i]) > DIVERGED:
            return EVENT_DIVERGED
    if abs(y[0]) > theta_limit:
        return EVENT_FELL
    if abs(y[2]) > x_limit:
        return EVENT_TRACK
    return EVENT_NONE


@njit(cache=True, inline=_INLINE)
def _stopped(y, limits):
    return violation(y, limits[0], limits[1]) != EVENT_NONE


@njit(cache=True, inline=_INLINE)
def _in_catch_region(y, swing):
    th = np.arctan2(np.sin(y[0]), np.cos(y[0]))
    return abs(th) < swing.theta_switch and abs(y[1]) < swing.rate_switch


# ---------------------------------------------------------------- output rows


@njit(cache=True, inline=_INLINE)
def emit_row(Y, U, D, XD, i, y, u, d, xd_used):
    """Write output row ``i``: loop state, controller force, disturbance, sampled controller state.

    Parameters
    ----------
    Y, U, D, XD : ndarray
        The output arrays (states, force [N], disturbance [N], sampled controller states).
    i : int
        The row.
    y : ndarray
        The loop state: plant [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]], then the
        continuous controller's states.
    u : float
        The controller's force [N].
    d : float
        The disturbance force [N].
    xd_used : ndarray
        The sampled controller's state.
    """
    for j in range(y.shape[0]):
        Y[i, j] = y[j]
    U[i] = u
    D[i] = d
    for j in range(xd_used.shape[0]):
        XD[i, j] = xd_used[j]


@njit(cache=True, inline=_INLINE)
def _dense_coefficients(K, h, Q):
    """Q[i, k] = h sum_s K[s, i] P[s, k]: the dense output y_old + sum_k Q[:, k] theta^(k+1)."""
    for i in range(K.shape[1]):
        for k in range(4):
            acc = 0.0
            for s in range(K.shape[0]):
                acc += K[s, i] * RK_P[s, k]
            Q[i, k] = h * acc


@njit(cache=True, inline=_INLINE)
def emit(Y, U, D, XD, i_out, t_out, t, h, t_stop, inner, y, y_new, K, args, xd_used, y_tmp, Q):
    """The output rows at the times in (t, t_stop] of the step [t, t + h] from
    ``y`` to ``y_new``, on the dense output; with ``inner`` a time exactly at
    ``t_stop`` is left to the next segment (it shows the values that start
    there: right-continuous).  Returns the next row index.  ``Q`` (n, 4) is
    work space for the dense-output polynomial, formed once per step (a step
    holds up to dozens of rows).

    Parameters
    ----------
    Y, U, D, XD : ndarray
        The output arrays.
    i_out : int
        The next row to write.
    t_out : ndarray
        Output times [s].
    t : float
        The step's start [s].
    h : float
        Step size [s].
    t_stop : float
        End of the segment [s].
    inner : bool
        The segment ends at a breakpoint inside the run.
    y, y_new : ndarray
        The loop state at the step's start and end.
    K : ndarray
        The step's stage derivatives.
    args : LoopRHS
        The segment's loop.
    xd_used : ndarray
        The sampled controller's state.
    y_tmp : ndarray
        Work array.
    Q : ndarray, shape (n, 4)
        Work array.

    Returns
    -------
    int
        The next row index.
    """
    n_out = t_out.shape[0]
    t_tol = 1e-13 * max(1.0, t_stop)
    formed = False
    while i_out < n_out and (t_out[i_out] < t_stop - t_tol if inner else t_out[i_out] <= t_stop + t_tol):
        th = (t_out[i_out] - t) / h
        if th >= 1.0:
            copy(y_tmp, y_new)
        else:
            if not formed:
                _dense_coefficients(K, h, Q)
                formed = True
            for i in range(y.shape[0]):
                y_tmp[i] = y[i] + th * (Q[i, 0] + th * (Q[i, 1] + th * (Q[i, 2] + th * Q[i, 3])))
        emit_row(Y, U, D, XD, i_out, y_tmp, control_force(y_tmp, args), args.d, xd_used)
        i_out += 1
    return i_out


# ---------------------------------------------------------------- the run


@njit(cache=True)
def simulate_core(plant, ctrl, swing, sched, opts, y0):
    """Integrate the closed loop from ``y0`` (plant, then continuous controller
    states).  See the module docstring for the loop.

    Returns the fields of a :class:`Result`: Y holds the state at ``opts.t_out``, U the
    controller's force after saturation, D the disturbance force, XD the
    sampled controller's state that the held force was computed from;
    n_rhs counts the integrator's right-hand sides and one force evaluation
    per output row.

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
    i_out, event, event_time, n_steps, n_rhs, switch_time = _integrate(
        plant, ctrl, swing, sched, opts, Y, U, D, XD, switch_state, work
    )
    # a plain tuple (Result(*...) in Python): boxing a named tuple unpickles its class on every call
    return Y, U, D, XD, i_out, event, event_time, n_steps, n_rhs, switch_time, switch_state


#: the integrating kernels are compiled without numba's reference counting where this numba allows it
#: (:data:`invpend._compat.numba_internals.NO_REFCOUNT`, which says why)
_NO_REFCOUNT = dict(cache=True, **NO_REFCOUNT)


@njit(**_NO_REFCOUNT)
def _integrate(plant, ctrl, swing, sched, opts, Y, U, D, XD, switch_state, work):
    """:func:`simulate_core`'s integration into the output arrays it allocated, with its work arrays
    ``work`` = (K, Q, y (holding y0), y_new, y_tmp, err, f, xd, xd_new, xd_used, zm); returns
    (rows written, event, event time, steps, right-hand sides, switch time)."""
    K, Q, y, y_new, y_tmp, err, f, xd, xd_new, xd_used, zm = work
    t_out, t_end, rtol, atol, h_max = opts.t_out, opts.t_end, opts.rtol, opts.atol, opts.h_max
    limits = (opts.theta_limit, opts.x_limit)
    bp_t, noise = sched.bp_t, sched.noise
    n_out = t_out.shape[0]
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
    swinging = swing.enabled
    switch_time = np.nan
    h = 0.0
    n_bp = bp_t.shape[0]
    while t < t_end and event == EVENT_NONE:
        # schedules in force on this segment
        while i_bp + 1 < n_bp and bp_t[i_bp + 1] <= t:
            i_bp += 1
        d = sched.bp_d[i_bp]
        r = sched.bp_r[i_bp]
        seg_end = t_end
        if i_bp + 1 < n_bp and bp_t[i_bp + 1] < seg_end:
            seg_end = bp_t[i_bp + 1]
        if not ctrl.continuous:
            t_k = k_sample * ctrl.Ts
            if t >= t_k - 1e-12 * max(1.0, t_k):
                u_k = sample(y, noise[min(k_sample, noise.shape[0] - 1)], r, ctrl, xd, xd_used, zm, xd_new)
                if ctrl.delay:
                    u_hold = u_next
                    u_next = u_k
                else:
                    u_hold = u_k
                k_sample += 1
            t_next_sample = k_sample * ctrl.Ts
            if t_next_sample < seg_end:
                seg_end = t_next_sample
        args = LoopRHS(plant.par, plant.force_input, plant.linear, plant.S, ctrl.continuous, ctrl.Sc, ctrl.u_max,
                       swing, u_hold, d, r, swinging)  # fmt: skip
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
    return i_out, event, event_time, n_steps, n_rhs, switch_time


# ---------------------------------------------------------------- many runs in SIMD lockstep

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

# sin and cos that vectorise: Cody-Waite reduction by pi/2 (fdlibm's three-part pi/2) and
# fdlibm's kernel polynomials (__kernel_sin, __kernel_cos)
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
#: beyond this ``|x|`` the lanes call numpy's sin and cos (the reduction above loses accuracy)
SINCOS_RANGE = 1e5


@njit(cache=True, inline=_INLINE, error_model="numpy")
def sincos(x):
    """(sin x, cos x) in branch-free arithmetic that LLVM vectorises across lanes
    (a call to libm's scalar sin keeps a loop scalar; numba here has no SVML).
    Within 1.2e-16 (absolute) of numpy's for ``|x|`` <= SINCOS_RANGE (tests/test_batch.py).

    Parameters
    ----------
    x : float
        An angle [rad].

    Returns
    -------
    tuple of float
        (sin x, cos x).
    """
    k = np.rint(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    v = z * r
    s = r + v * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * (z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))))
    q = np.int64(k)
    swap = (q & 1) != 0  # odd quadrant: sin from the cosine polynomial and back
    sn = c if swap else s
    cs = s if swap else c
    sn = -sn if (q & 2) != 0 else sn  # quadrants 2, 3
    cs = -cs if ((q + 1) & 2) != 0 else cs  # quadrants 1, 2
    return sn, cs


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
def _lanes_stage_plant(s, Y, K, H, out, L):
    """Rows 0..3 (the plant) of out = the state of Dormand-Prince stage s (1..6; 6: the new
    state) of L lanes, Y + H sum_j a_sj K_j, the four sums of a lane in one loop, in the order
    of :func:`dp_step` (one loop per state and coefficient cost four times the arithmetic in
    loads and stores: the stepper's finding)."""
    y0, y1, y2, y3 = Y[0], Y[1], Y[2], Y[3]
    o0, o1, o2, o3 = out[0], out[1], out[2], out[3]
    for l in range(L):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        for j in range(s):
            c = RK_A[s, j] if s < N_STAGES else RK_B[j]
            a0 += c * K[j, 0, l]
            a1 += c * K[j, 1, l]
            a2 += c * K[j, 2, l]
            a3 += c * K[j, 3, l]
        o0[l] = y0[l] + H[l] * a0
        o1[l] = y1[l] + H[l] * a1
        o2[l] = y2[l] + H[l] * a2
        o3[l] = y3[l] + H[l] * a3


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_error_plant(Y, Y_new, K, H, EN, rtol, atol, L):
    """EN = the sum over rows 0..3 (the plant) of the squared scaled embedded error of each
    lane's step (:func:`dp_step`'s terms, scale atol + rtol max(|y|, |y_new|)), in its order."""
    for l in range(L):
        acc = 0.0
        for i in range(4):
            e = 0.0
            for j in range(N_STAGES + 1):
                e += RK_E[j] * K[j, i, l]
            sc = atol + rtol * max(abs(Y[i, l]), abs(Y_new[i, l]))
            acc += (H[l] * e / sc) ** 2
        EN[l] = acc


@njit(cache=True, inline=_INLINE, error_model="numpy")
def _lanes_stage(s, f, args, Y, K, H, out, acc, L):
    """Stage s (1..6; 6: the new state) of :func:`lanes_dp_step`: its state into ``out`` (the plant
    rows, then the controller states a row at a time), then f of it into ``K[s]``."""
    _lanes_stage_plant(s, Y, K, H, out, L)
    for i in range(4, Y.shape[0]):  # controller states, a row at a time
        for l in range(L):
            acc[l] = 0.0
        for j in range(s):
            a = RK_A[s, j] if s < N_STAGES else RK_B[j]
            for l in range(L):
                acc[l] += a * K[j, i, l]
        for l in range(L):
            out[i, l] = Y[i, l] + H[l] * acc[l]
    f(out, K[s], args)


@njit(cache=True, inline=_INLINE, error_model="numpy")
def lanes_dp_step(f, args, Y, K, H, Y_new, Y_tmp, EN, rtol, atol, acc, L):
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
    acc : ndarray, shape (L,)
        Work array.
    L : int
        Lanes.
    """
    n = Y.shape[0]
    # the stages written out, each with its index a constant: with a loop over the stages the sums'
    # trip count s was a run-time value, and LLVM left the lane loops inside them scalar (35-50 ns a
    # lane for the six stages' plant rows, measured; 11 ns with the index a constant)
    _lanes_stage(1, f, args, Y, K, H, Y_tmp, acc, L)
    _lanes_stage(2, f, args, Y, K, H, Y_tmp, acc, L)
    _lanes_stage(3, f, args, Y, K, H, Y_tmp, acc, L)
    _lanes_stage(4, f, args, Y, K, H, Y_tmp, acc, L)
    _lanes_stage(5, f, args, Y, K, H, Y_tmp, acc, L)
    _lanes_stage(6, f, args, Y, K, H, Y_new, acc, L)
    _lanes_error_plant(Y, Y_new, K, H, EN, rtol, atol, L)
    for i in range(4, n):
        for l in range(L):
            acc[l] = 0.0
        for j in range(N_STAGES + 1):
            e = RK_E[j]
            for l in range(L):
                acc[l] += e * K[j, i, l]
        for l in range(L):
            sc = atol + rtol * max(abs(Y[i, l]), abs(Y_new[i, l]))
            EN[l] += (H[l] * acc[l] / sc) ** 2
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
    # one lane as the single-run pieces see it
    y1, y1_new, y1_tmp, f1, K1, Q1, D1, XD1, xd0, no_plant = one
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
                    i = nxt
                    nxt += 1
                    args = _lane_args(P_all[i], S_all[i], force_input, u_max, r, no_plant, swing_off)
                    copy(y1, Z0[i])
                    j = 0
                    if k_out > 0 and abs(t_out[0]) <= 1e-13:
                        emit_row(Y[i], U[i], D1, XD1, 0, y1, control_force(y1, args), 0.0, xd0)
                        j = 1
                    loop_rhs(y1, K1[0], args)
                    h_next[l] = initial_step(loop_rhs, args, y1, K1[0], rtol, atol, np.inf, h_max, y1_tmp, f1)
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
                      atol, acc, L)  # fmt: skip
        _lanes_control(Y_new, T, h_next, h_max, EN, n_st, run, code, limits[0], limits[1], L)
        # the rare lanes the vectorised path does not take: the single-run pieces, lane by lane
        for l in range(L):
            if code[l] != _SCALAR:
                continue
            i = run[l]
            t, h_step = T[l], H[l]
            event = EVENT_STEP
            event_time = t
            if not _step_too_small(min(h_next[l], h_max), t) and n_st[l] < MAX_STEPS:  # as _lanes_control
                # accepted, and the new state stops the run
                n_st[l] += 1
                for q in range(n):
                    y1_new[q] = Y_new[q, l]
                    y1[q] = Yl[q, l]
                    for s in range(N_STAGES + 1):
                        K1[s, q] = Kl[s, q, l]
                event = violation(y1_new, limits[0], limits[1])
                t_stop = t + locate(_stopped, limits, y1, K1, h_step, y1_tmp) * h_step
                event_time = t_stop
                if i_out[l] < k_out:
                    args = _lane_args(P_all[i], S_all[i], force_input, u_max, r, no_plant, swing_off)
                    i_out[l] = emit(Y[i], U[i], D1, XD1, i_out[l], t_out, t, h_step, t_stop, False, y1, y1_new, K1,
                                    args, xd0, y1_tmp, Q1)  # fmt: skip
            ev[i] = event
            ev_t[i] = event_time
            steps[i] = n_st[l]
            run[l] = -1
            code[l] = _IDLE
            active -= 1
        # the output rows inside the accepted steps (vectorised across lanes, written lane by lane:
        # a lane holds a row in about a quarter of its steps), then every lane's step-size control
        if k_out > 0:
            TH, ROW, UR = sn, Y_tmp, u  # work arrays free after the step
            while _lanes_due(code, i_out, t_out, T, H, t_new, TH, L) > 0:
                _lanes_dense(Yl, Kl, Y_new, H, TH, W, ROW, L)
                _lanes_force(ROW, S, u_max, r, UR, L)
                for l in range(L):
                    if TH[l] >= 0.0:
                        i, j = run[l], i_out[l]
                        for q in range(n):
                            Y[i, j, q] = ROW[q, l]
                        U[i, j] = UR[l]
                        i_out[l] = j + 1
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
