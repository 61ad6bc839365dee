"""The held-force plant advanced by one control period with the DOP853 pair
(Hairer, Norsett and Wanner's explicit Runge-Kutta method of order 8 with its
5th- and 3rd-order error estimators, as scipy's ``solve_ivp(method="DOP853")``),
for the environments' ``integrator="exact"``.

Why not the engine's Dormand-Prince 5(4) pair: at the engine's tolerances
(rtol 1e-10, atol 1e-12) it needs about 5.3 steps per 20 ms period (34
right-hand sides with the first step's estimate), where DOP853 takes the whole
period in one step (12 right-hand sides: its error estimators do not use f at
the new point) for every state-force pair of the benchmark's Balance and
SwingUp episodes (benchmarks/README.md, issue 13), and is closer to the exact
solution (8.7e-14 against a tight reference, DOP853 itself at rtol 1e-14).

The state is augmented with s = sin(theta) and c = cos(theta) (s' = c theta',
c' = -s theta'), so that no stage takes a sine: the right-hand side is then a
few products and two divisions, and one step of a plant is a straight line of
arithmetic that LLVM vectorises across rows (:func:`advance_rows`: every row's
first step in one loop; a row whose step is rejected goes on alone through
:func:`advance`, the same code the single environment runs, so the two agree
bit for bit).  The error norm is scipy's DOP853 norm over the six states.

The accelerations are :func:`invpend.models.nonlinear.accelerations_trig_core`
(the one copy, compiled by the engine).  States are in the ``problem4``
convention: [theta, theta_dot, x, x_dot] [rad, rad/s, m, m/s].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._compat.numba_internals import NO_REFCOUNT
from .engine import SINCOS_RANGE, _accel_trig, _step_too_small, grow_factor, shrink_factor, sincos

# The tableau: Hairer's DOP853 coefficients, the decimal literals of scipy's
# scipy/integrate/_ivp/dop853_coefficients.py written the same way (so the same
# floats: tests/test_stepper_dop853.py checks them equal).  Literal rather than
# imported: importing scipy.integrate costs a command 0.3 s or more.

#: stages of a step (its right-hand sides: the error estimators do not use f at the new point)
N_STAGES = 12
#: the Runge-Kutta matrix a_sj (rows 1..11; row N_STAGES holds the weights B)
A = np.zeros((N_STAGES + 1, N_STAGES))
A[1, 0] = 5.26001519587677318785587544488e-2

A[2, 0] = 1.97250569845378994544595329183e-2
A[2, 1] = 5.91751709536136983633785987549e-2

A[3, 0] = 2.95875854768068491816892993775e-2
A[3, 2] = 8.87627564304205475450678981324e-2

A[4, 0] = 2.41365134159266685502369798665e-1
A[4, 2] = -8.84549479328286085344864962717e-1
A[4, 3] = 9.24834003261792003115737966543e-1

A[5, 0] = 3.7037037037037037037037037037e-2
A[5, 3] = 1.70828608729473871279604482173e-1
A[5, 4] = 1.25467687566822425016691814123e-1

A[6, 0] = 3.7109375e-2
A[6, 3] = 1.70252211019544039314978060272e-1
A[6, 4] = 6.02165389804559606850219397283e-2
A[6, 5] = -1.7578125e-2

A[7, 0] = 3.70920001185047927108779319836e-2
A[7, 3] = 1.70383925712239993810214054705e-1
A[7, 4] = 1.07262030446373284651809199168e-1
A[7, 5] = -1.53194377486244017527936158236e-2
A[7, 6] = 8.27378916381402288758473766002e-3

A[8, 0] = 6.24110958716075717114429577812e-1
A[8, 3] = -3.36089262944694129406857109825
A[8, 4] = -8.68219346841726006818189891453e-1
A[8, 5] = 2.75920996994467083049415600797e1
A[8, 6] = 2.01540675504778934086186788979e1
A[8, 7] = -4.34898841810699588477366255144e1

A[9, 0] = 4.77662536438264365890433908527e-1
A[9, 3] = -2.48811461997166764192642586468
A[9, 4] = -5.90290826836842996371446475743e-1
A[9, 5] = 2.12300514481811942347288949897e1
A[9, 6] = 1.52792336328824235832596922938e1
A[9, 7] = -3.32882109689848629194453265587e1
A[9, 8] = -2.03312017085086261358222928593e-2

A[10, 0] = -9.3714243008598732571704021658e-1
A[10, 3] = 5.18637242884406370830023853209
A[10, 4] = 1.09143734899672957818500254654
A[10, 5] = -8.14978701074692612513997267357
A[10, 6] = -1.85200656599969598641566180701e1
A[10, 7] = 2.27394870993505042818970056734e1
A[10, 8] = 2.49360555267965238987089396762
A[10, 9] = -3.0467644718982195003823669022

A[11, 0] = 2.27331014751653820792359768449
A[11, 3] = -1.05344954667372501984066689879e1
A[11, 4] = -2.00087205822486249909675718444
A[11, 5] = -1.79589318631187989172765950534e1
A[11, 6] = 2.79488845294199600508499808837e1
A[11, 7] = -2.85899827713502369474065508674
A[11, 8] = -8.87285693353062954433549289258
A[11, 9] = 1.23605671757943030647266201528e1
A[11, 10] = 6.43392746015763530355970484046e-1

A[12, 0] = 5.42937341165687622380535766363e-2
A[12, 5] = 4.45031289275240888144113950566
A[12, 6] = 1.89151789931450038304281599044
A[12, 7] = -5.8012039600105847814672114227
A[12, 8] = 3.1116436695781989440891606237e-1
A[12, 9] = -1.52160949662516078556178806805e-1
A[12, 10] = 2.01365400804030348374776537501e-1
A[12, 11] = 4.47106157277725905176885569043e-2

#: the weights of the 8th-order solution
B = A[N_STAGES].copy()
#: the 3rd-order error estimator's weights (B minus the 3rd-order pair's), as scipy builds them
E3 = np.zeros(N_STAGES + 1)
E3[:-1] = B
E3[0] -= 0.244094488188976377952755905512
E3[8] -= 0.733846688281611857341361741547
E3[11] -= 0.220588235294117647058823529412e-1

#: the 5th-order error estimator's weights
E5 = np.zeros(N_STAGES + 1)
E5[0] = 0.1312004499419488073250102996e-1
E5[5] = -0.1225156446376204440720569753e1
E5[6] = -0.4957589496572501915214079952
E5[7] = 0.1664377182454986536961530415e1
E5[8] = -0.3503288487499736816886487290
E5[9] = 0.3341791187130174790297318841
E5[10] = 0.8192320648511571246570742613e-1
E5[11] = -0.2235530786388629525884427845e-1

#: the step-size exponent, -1 / (error estimator order 7 + 1)
EXPONENT = -1.0 / 8.0


@njit(cache=True, inline="always", error_model="numpy")
def _rhs(p, F, thd, xd, sn, cs):
    """d/dt [theta, theta_dot, x, x_dot, sin theta, cos theta] with the force F [N] held;
    p = (M, m, b, l, I, g, c) (theta and x do not enter it)."""
    thdd, xdd = _accel_trig(p[0], p[1], p[2], p[3], p[4], p[5], p[6], sn, cs, thd, xd, F, True)
    return thd, thdd, xd, xdd, cs * thd, -sn * thd


@njit(cache=True, inline="always", error_model="numpy")
def _dot(w, ks, i):
    """sum_j w_j k_j[i] over the stages j = 0, 5, 6, .., 11 (``ks``: their derivatives), in that order."""
    k0, k5, k6, k7, k8, k9, k10, k11 = ks
    return (w[0] * k0[i] + w[5] * k5[i] + w[6] * k6[i] + w[7] * k7[i] + w[8] * k8[i] + w[9] * k9[i]
            + w[10] * k10[i] + w[11] * k11[i])  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def _scale(y0, y1, rtol, atol):
    return atol + rtol * max(abs(y0), abs(y1))


@njit(cache=True, inline="always", error_model="numpy")
def held_step(p, y, F, h, rtol, atol):
    """One DOP853 step of size ``h`` [s] of the plant under the held force ``F`` [N].

    Straight-line arithmetic on floats (no arrays, no branches), so that a loop
    of it over rows vectorises.

    Parameters
    ----------
    p : tuple of float
        (M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]).
    y : tuple of float
        (theta [rad], theta_dot [rad/s], x [m], x_dot [m/s], sin theta, cos theta).
    F : float
        The force on the cart [N].
    h : float
        Step size [s].
    rtol, atol : float
        Tolerances of the error norm.

    Returns
    -------
    y1 : tuple of float
        The 8th-order solution after ``h``, as ``y``.
    en : float
        scipy's DOP853 error norm (accept the step when <= 1; 1e10 where not finite).
    """
    th, thd, x, xd, sn, cs = y
    k0 = _rhs(p, F, thd, xd, sn, cs)
    k1 = _rhs(
        p,
        F,
        thd + h * (A[1, 0] * k0[1]),
        xd + h * (A[1, 0] * k0[3]),
        sn + h * (A[1, 0] * k0[4]),
        cs + h * (A[1, 0] * k0[5]),
    )
    k2 = _rhs(
        p,
        F,
        thd + h * (A[2, 0] * k0[1] + A[2, 1] * k1[1]),
        xd + h * (A[2, 0] * k0[3] + A[2, 1] * k1[3]),
        sn + h * (A[2, 0] * k0[4] + A[2, 1] * k1[4]),
        cs + h * (A[2, 0] * k0[5] + A[2, 1] * k1[5]),
    )
    k3 = _rhs(
        p,
        F,
        thd + h * (A[3, 0] * k0[1] + A[3, 2] * k2[1]),
        xd + h * (A[3, 0] * k0[3] + A[3, 2] * k2[3]),
        sn + h * (A[3, 0] * k0[4] + A[3, 2] * k2[4]),
        cs + h * (A[3, 0] * k0[5] + A[3, 2] * k2[5]),
    )
    k4 = _rhs(
        p,
        F,
        thd + h * (A[4, 0] * k0[1] + A[4, 2] * k2[1] + A[4, 3] * k3[1]),
        xd + h * (A[4, 0] * k0[3] + A[4, 2] * k2[3] + A[4, 3] * k3[3]),
        sn + h * (A[4, 0] * k0[4] + A[4, 2] * k2[4] + A[4, 3] * k3[4]),
        cs + h * (A[4, 0] * k0[5] + A[4, 2] * k2[5] + A[4, 3] * k3[5]),
    )
    k5 = _rhs(
        p,
        F,
        thd + h * (A[5, 0] * k0[1] + A[5, 3] * k3[1] + A[5, 4] * k4[1]),
        xd + h * (A[5, 0] * k0[3] + A[5, 3] * k3[3] + A[5, 4] * k4[3]),
        sn + h * (A[5, 0] * k0[4] + A[5, 3] * k3[4] + A[5, 4] * k4[4]),
        cs + h * (A[5, 0] * k0[5] + A[5, 3] * k3[5] + A[5, 4] * k4[5]),
    )
    k6 = _rhs(
        p,
        F,
        thd + h * (A[6, 0] * k0[1] + A[6, 3] * k3[1] + A[6, 4] * k4[1] + A[6, 5] * k5[1]),
        xd + h * (A[6, 0] * k0[3] + A[6, 3] * k3[3] + A[6, 4] * k4[3] + A[6, 5] * k5[3]),
        sn + h * (A[6, 0] * k0[4] + A[6, 3] * k3[4] + A[6, 4] * k4[4] + A[6, 5] * k5[4]),
        cs + h * (A[6, 0] * k0[5] + A[6, 3] * k3[5] + A[6, 4] * k4[5] + A[6, 5] * k5[5]),
    )
    k7 = _rhs(
        p,
        F,
        thd + h * (A[7, 0] * k0[1] + A[7, 3] * k3[1] + A[7, 4] * k4[1] + A[7, 5] * k5[1] + A[7, 6] * k6[1]),
        xd + h * (A[7, 0] * k0[3] + A[7, 3] * k3[3] + A[7, 4] * k4[3] + A[7, 5] * k5[3] + A[7, 6] * k6[3]),
        sn + h * (A[7, 0] * k0[4] + A[7, 3] * k3[4] + A[7, 4] * k4[4] + A[7, 5] * k5[4] + A[7, 6] * k6[4]),
        cs + h * (A[7, 0] * k0[5] + A[7, 3] * k3[5] + A[7, 4] * k4[5] + A[7, 5] * k5[5] + A[7, 6] * k6[5]),
    )
    k8 = _rhs(
        p,
        F,
        thd
        + h
        * (A[8, 0] * k0[1] + A[8, 3] * k3[1] + A[8, 4] * k4[1] + A[8, 5] * k5[1] + A[8, 6] * k6[1] + A[8, 7] * k7[1]),
        xd
        + h
        * (A[8, 0] * k0[3] + A[8, 3] * k3[3] + A[8, 4] * k4[3] + A[8, 5] * k5[3] + A[8, 6] * k6[3] + A[8, 7] * k7[3]),
        sn
        + h
        * (A[8, 0] * k0[4] + A[8, 3] * k3[4] + A[8, 4] * k4[4] + A[8, 5] * k5[4] + A[8, 6] * k6[4] + A[8, 7] * k7[4]),
        cs
        + h
        * (A[8, 0] * k0[5] + A[8, 3] * k3[5] + A[8, 4] * k4[5] + A[8, 5] * k5[5] + A[8, 6] * k6[5] + A[8, 7] * k7[5]),
    )
    k9 = _rhs(
        p,
        F,
        thd
        + h
        * (
            A[9, 0] * k0[1]
            + A[9, 3] * k3[1]
            + A[9, 4] * k4[1]
            + A[9, 5] * k5[1]
            + A[9, 6] * k6[1]
            + A[9, 7] * k7[1]
            + A[9, 8] * k8[1]
        ),
        xd
        + h
        * (
            A[9, 0] * k0[3]
            + A[9, 3] * k3[3]
            + A[9, 4] * k4[3]
            + A[9, 5] * k5[3]
            + A[9, 6] * k6[3]
            + A[9, 7] * k7[3]
            + A[9, 8] * k8[3]
        ),
        sn
        + h
        * (
            A[9, 0] * k0[4]
            + A[9, 3] * k3[4]
            + A[9, 4] * k4[4]
            + A[9, 5] * k5[4]
            + A[9, 6] * k6[4]
            + A[9, 7] * k7[4]
            + A[9, 8] * k8[4]
        ),
        cs
        + h
        * (
            A[9, 0] * k0[5]
            + A[9, 3] * k3[5]
            + A[9, 4] * k4[5]
            + A[9, 5] * k5[5]
            + A[9, 6] * k6[5]
            + A[9, 7] * k7[5]
            + A[9, 8] * k8[5]
        ),
    )
    k10 = _rhs(
        p,
        F,
        thd
        + h
        * (
            A[10, 0] * k0[1]
            + A[10, 3] * k3[1]
            + A[10, 4] * k4[1]
            + A[10, 5] * k5[1]
            + A[10, 6] * k6[1]
            + A[10, 7] * k7[1]
            + A[10, 8] * k8[1]
            + A[10, 9] * k9[1]
        ),
        xd
        + h
        * (
            A[10, 0] * k0[3]
            + A[10, 3] * k3[3]
            + A[10, 4] * k4[3]
            + A[10, 5] * k5[3]
            + A[10, 6] * k6[3]
            + A[10, 7] * k7[3]
            + A[10, 8] * k8[3]
            + A[10, 9] * k9[3]
        ),
        sn
        + h
        * (
            A[10, 0] * k0[4]
            + A[10, 3] * k3[4]
            + A[10, 4] * k4[4]
            + A[10, 5] * k5[4]
            + A[10, 6] * k6[4]
            + A[10, 7] * k7[4]
            + A[10, 8] * k8[4]
            + A[10, 9] * k9[4]
        ),
        cs
        + h
        * (
            A[10, 0] * k0[5]
            + A[10, 3] * k3[5]
            + A[10, 4] * k4[5]
            + A[10, 5] * k5[5]
            + A[10, 6] * k6[5]
            + A[10, 7] * k7[5]
            + A[10, 8] * k8[5]
            + A[10, 9] * k9[5]
        ),
    )
    k11 = _rhs(
        p,
        F,
        thd
        + h
        * (
            A[11, 0] * k0[1]
            + A[11, 3] * k3[1]
            + A[11, 4] * k4[1]
            + A[11, 5] * k5[1]
            + A[11, 6] * k6[1]
            + A[11, 7] * k7[1]
            + A[11, 8] * k8[1]
            + A[11, 9] * k9[1]
            + A[11, 10] * k10[1]
        ),
        xd
        + h
        * (
            A[11, 0] * k0[3]
            + A[11, 3] * k3[3]
            + A[11, 4] * k4[3]
            + A[11, 5] * k5[3]
            + A[11, 6] * k6[3]
            + A[11, 7] * k7[3]
            + A[11, 8] * k8[3]
            + A[11, 9] * k9[3]
            + A[11, 10] * k10[3]
        ),
        sn
        + h
        * (
            A[11, 0] * k0[4]
            + A[11, 3] * k3[4]
            + A[11, 4] * k4[4]
            + A[11, 5] * k5[4]
            + A[11, 6] * k6[4]
            + A[11, 7] * k7[4]
            + A[11, 8] * k8[4]
            + A[11, 9] * k9[4]
            + A[11, 10] * k10[4]
        ),
        cs
        + h
        * (
            A[11, 0] * k0[5]
            + A[11, 3] * k3[5]
            + A[11, 4] * k4[5]
            + A[11, 5] * k5[5]
            + A[11, 6] * k6[5]
            + A[11, 7] * k7[5]
            + A[11, 8] * k8[5]
            + A[11, 9] * k9[5]
            + A[11, 10] * k10[5]
        ),
    )
    # the weights B, E5 and E3 are zero but at the stages 0 and 5..11
    ks = (k0, k5, k6, k7, k8, k9, k10, k11)
    y1 = (
        th + h * _dot(B, ks, 0),
        thd + h * _dot(B, ks, 1),
        x + h * _dot(B, ks, 2),
        xd + h * _dot(B, ks, 3),
        sn + h * _dot(B, ks, 4),
        cs + h * _dot(B, ks, 5),
    )
    e5 = (_dot(E5, ks, 0), _dot(E5, ks, 1), _dot(E5, ks, 2), _dot(E5, ks, 3), _dot(E5, ks, 4), _dot(E5, ks, 5))
    e3 = (_dot(E3, ks, 0), _dot(E3, ks, 1), _dot(E3, ks, 2), _dot(E3, ks, 3), _dot(E3, ks, 4), _dot(E3, ks, 5))
    s = (
        _scale(th, y1[0], rtol, atol),
        _scale(thd, y1[1], rtol, atol),
        _scale(x, y1[2], rtol, atol),
        _scale(xd, y1[3], rtol, atol),
        _scale(sn, y1[4], rtol, atol),
        _scale(cs, y1[5], rtol, atol),
    )
    n5 = (e5[0] / s[0]) ** 2 + (e5[1] / s[1]) ** 2 + (e5[2] / s[2]) ** 2 + (e5[3] / s[3]) ** 2
    n5 += (e5[4] / s[4]) ** 2 + (e5[5] / s[5]) ** 2
    n3 = (e3[0] / s[0]) ** 2 + (e3[1] / s[1]) ** 2 + (e3[2] / s[2]) ** 2 + (e3[3] / s[3]) ** 2
    n3 += (e3[4] / s[4]) ** 2 + (e3[5] / s[5]) ** 2
    den = n5 + 0.01 * n3
    en = 0.0 if den == 0.0 else abs(h) * n5 / np.sqrt(den * 6.0)
    return y1, (en if np.isfinite(en) else 1e10)


@njit(cache=True, inline="always", error_model="numpy")
def _sin_cos(th):
    """(sin theta, cos theta): the engine's vectorisable :func:`~invpend.sim.engine.sincos`,
    numpy's beyond its range (the choice :func:`advance_rows` makes row by row)."""
    if abs(th) <= SINCOS_RANGE:
        return sincos(th)
    return np.sin(th), np.cos(th)


@njit(cache=True, error_model="numpy")
def advance(p, th, thd, x, xd, F, dt, rtol, atol):
    """The plant's state after ``dt`` [s] under the held force ``F`` [N]: DOP853
    steps with scipy's step-size control, the first of size ``dt``.

    The result depends only on the arguments, never on earlier calls.

    Parameters
    ----------
    p : tuple of float
        (M [kg], m [kg], b [N s/m], l [m], I [kg m^2], g [m/s^2], c [N m s/rad]).
    th, thd, x, xd : float
        The state: theta [rad], theta_dot [rad/s], x [m], x_dot [m/s] (problem4 convention).
    F : float
        The force on the cart [N].
    dt : float
        How long it is held [s].
    rtol, atol : float
        Integration tolerances.

    Returns
    -------
    th, thd, x, xd : float
        The state after ``dt`` [rad, rad/s, m, m/s] (NaN when the step size underflowed).
    steps : int
        Accepted steps; negative when the step size underflowed.
    """
    sn, cs = _sin_cos(th)
    y = (th, thd, x, xd, sn, cs)
    t = 0.0
    h = dt
    rejected = False
    steps = 0
    while True:
        rest = dt - t
        h_step = min(h, rest)
        # the step proposed, not the one cut to the period's end (as scipy): a sliver of a few ulp left
        # after an accepted step is stepped, not a step size underflow; the smallest step is the one at
        # the period's end dt throughout (the engine's is at the step's start t)
        if _step_too_small(h, dt):
            return np.nan, np.nan, np.nan, np.nan, -steps - 1
        y1, en = held_step(p, y, F, h_step, rtol, atol)
        if en > 1.0:
            h = h_step * shrink_factor(en**EXPONENT)
            rejected = True
            continue
        steps += 1
        y = y1
        if h_step >= rest:
            return y[0], y[1], y[2], y[3], steps
        t += h_step
        h = h_step * grow_factor(np.inf if en == 0.0 else en**EXPONENT, rejected)
        rejected = False


@njit(cache=True, error_model="numpy", **NO_REFCOUNT)
def advance_rows(PT, S, F, skip, dt, rtol, atol, W, r0, r1):
    """:func:`advance` for the rows r0..r1-1 of structure-of-arrays states, in place.

    Every row's first step (of size ``dt``) in one loop that LLVM vectorises;
    a row whose first step is rejected then runs :func:`advance` alone, so each
    row equals :func:`advance` bit for bit.

    Parameters
    ----------
    PT : ndarray, shape (7, n)
        Parameter columns [M, m, b, l, I, g, c] [kg, kg, N s/m, m, kg m^2, m/s^2, N m s/rad].
    S : ndarray, shape (4, n)
        States [theta, theta_dot, x, x_dot] [rad, rad/s, m, m/s] (problem4 convention); the
        rows r0..r1-1 not skipped are overwritten with the states after ``dt``.
    F : ndarray, shape (n,)
        Held forces [N].
    skip : ndarray of bool, shape (>= r1,)
        Rows to leave as they are.
    dt : float
        How long the forces are held [s].
    rtol, atol : float
        Integration tolerances.
    W : ndarray, shape (3, n)
        Work (sin and cos of theta, the first steps' error norms).
    r0, r1 : int
        The rows.

    Returns
    -------
    int
        How many rows took more than the one step.
    """
    n = r1 - r0
    # 1-d slices indexed from 0: loops over them vectorise (a loop from r0 stayed scalar)
    th, thd, x, xd = S[0, r0:r1], S[1, r0:r1], S[2, r0:r1], S[3, r0:r1]
    M, m, b, lp, I, g, c = (
        PT[0, r0:r1],
        PT[1, r0:r1],
        PT[2, r0:r1],
        PT[3, r0:r1],
        PT[4, r0:r1],
        PT[5, r0:r1],
        PT[6, r0:r1],
    )
    f, sk = F[r0:r1], skip[r0:r1]
    sn, cs, en = W[0, r0:r1], W[1, r0:r1], W[2, r0:r1]
    for r in range(n):
        sn[r], cs[r] = sincos(th[r])
    big = False
    for r in range(n):  # (a loop of its own: the test inside the one above kept it scalar)
        if not abs(th[r]) <= SINCOS_RANGE:
            big = True
    if big:
        for r in range(n):
            sn[r], cs[r] = _sin_cos(th[r])
    for r in range(n):
        p = (M[r], m[r], b[r], lp[r], I[r], g[r], c[r])
        y1, e = held_step(p, (th[r], thd[r], x[r], xd[r], sn[r], cs[r]), f[r], dt, rtol, atol)
        ok = (e <= 1.0) & (not sk[r])
        th[r] = y1[0] if ok else th[r]
        thd[r] = y1[1] if ok else thd[r]
        x[r] = y1[2] if ok else x[r]
        xd[r] = y1[3] if ok else xd[r]
        en[r] = e
    more = 0
    for r in range(n):
        if en[r] > 1.0 and not sk[r]:
            p = (M[r], m[r], b[r], lp[r], I[r], g[r], c[r])
            th[r], thd[r], x[r], xd[r], _ = advance(p, th[r], thd[r], x[r], xd[r], f[r], dt, rtol, atol)
            more += 1
    return more
