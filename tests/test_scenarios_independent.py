"""Every shipped scenario against an implementation written out here.

The plant is the cart-pole's two equations of motion as :mod:`invpend.models.nonlinear`'s docstring
states them, solved here for (theta'', x'') by Cramer's rule; the controllers are written from their
definitions (scipy's Riccati solvers for the gains); time integration is scipy's ``solve_ivp`` (DOP853,
rtol 1e-12), piecewise between the scenario's breakpoints; a sampled controller is a plain Python loop
over the samples (measure, compute, hold, integrate to the next sample).  Nothing of invpend's design,
loop or engine code is called for the reference, only the scenario file's numbers and its linearised
model's A, B (held to the finite-difference Jacobian of the plant in tests/test_models.py).

The optimisers (MPC, NMPC, TVLQR) are checked by replay: the inputs the controller computed at its
samples, held, drive the plant written here, which must land on the trajectory invpend reports; the
controllers' own laws are checked against independent solvers in tests/test_mpc.py.

Long scenarios are shortened (a few seconds each, outputs every 10 ms) to keep the suite quick.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from invpend.app import scenarios
from invpend.models.linear import linearize
from invpend.params import PRESETS
from invpend.sim.loop import simulate

P4 = PRESETS["problem4"]
DT = 0.01  # the output grid of every comparison [s]


def accelerations(p, z, F, b=None):
    """(theta'', x'') of the cart-pole (M + m) x'' + m l cos(theta) theta'' - m l sin(theta) theta'^2 = F - b x',
    m l cos(theta) x'' + (I + m l^2) theta'' - m g l sin(theta) = -c theta', by Cramer's rule."""
    b = p.b if b is None else b
    th, thd, _, xd = z
    s, c = math.sin(th), math.cos(th)
    a11, a12, a22 = p.M + p.m, p.m * p.l * c, p.I + p.m * p.l**2
    r1 = F - b * xd + p.m * p.l * s * thd**2
    r2 = p.m * p.g * p.l * s - p.c * thd
    det = a11 * a22 - a12 * a12
    return (a11 * r2 - a12 * r1) / det, (a22 * r1 - a12 * r2) / det


def rhs(p, F, b=None):
    def f(t, z):
        thdd, xdd = accelerations(p, z, F(t, z), b)
        return [z[1], thdd, z[3], xdd]

    return f


def integrate(f, z0, t_eval, breaks=(), events=None, t_end=None):
    """solve_ivp (DOP853, rtol 1e-12) piecewise between ``breaks`` up to ``t_end`` (the last of
    ``t_eval`` by default) or a terminal event, sampled at ``t_eval``."""
    t_end = t_eval[-1] if t_end is None else t_end
    edges = [0.0, *sorted(b for b in breaks if 0 < b < t_end), t_end]
    z, out = np.asarray(z0, dtype=float), []
    for a, b in zip(edges, edges[1:]):
        sol = solve_ivp(f, (a, b), z, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True, events=events)
        end = sol.t[-1]
        mask = (t_eval >= a) & (t_eval < b) if b < t_end else (t_eval >= a)
        ts = t_eval[mask & (t_eval <= end)]
        out.append(sol.sol(ts).T if ts.size else np.zeros((0, len(z))))
        if sol.status == 1:  # a terminal event
            return np.vstack(out), sol
        z = sol.sol(b)
    return np.vstack(out), sol


def zoh(p, z0, Ts, n, law, b=None):
    """A plain sample-and-hold loop: at t_k = k Ts the force F_k = law(k, z(t_k)), held to t_{k+1}.
    Returns the plant states at the n + 1 sample instants."""
    z, rows = np.asarray(z0, dtype=float), [np.asarray(z0, dtype=float)]
    for k in range(n):
        F = law(k, z)
        z = solve_ivp(
            rhs(p, lambda t, y, F=F: F, b), (k * Ts, (k + 1) * Ts), z, method="DOP853", rtol=1e-12, atol=1e-12
        ).y[:, -1]
        rows.append(z)
    return np.array(rows)


def lqr_gain(A, B, Q, R):
    S = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ S)[0]


def c2d(A, B, Ts):
    """The zero-order-hold discretisation by the block exponential."""
    n, m = B.shape
    E = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * Ts)
    return E[:n, :n], E[:n, n:]


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def run(name, T):
    sc = scenarios.load(name)
    assert T <= sc.duration
    return sc, simulate(sc.loop, sc.z0, duration=T, output_dt=DT)


def AB(p=P4):
    lin = linearize(p)
    return np.asarray(lin.A), np.asarray(lin.B)


def test_the_plant_written_here_is_the_one_the_docstring_states():
    from invpend.models.nonlinear import state_derivative

    rng = np.random.default_rng(3)
    p = P4.replace(c=0.01)
    for _ in range(20):
        z, F = rng.uniform(-3, 3, 4), rng.uniform(-10, 10)
        thdd, xdd = accelerations(p, z, F)
        np.testing.assert_allclose([thdd, xdd], state_derivative(p, z, F)[[1, 3]], rtol=1e-12, atol=1e-12)


def test_every_shipped_scenario_is_checked_here():
    assert sorted(scenarios.shipped()) == sorted(CHECKED)


# --- continuous controllers --------------------------------------------------------------------------


def test_lqr():
    sc, tr = run("lqr", 5.0)
    K = lqr_gain(*AB(), np.eye(4), np.eye(1))
    ref, _ = integrate(rhs(P4, lambda t, z: -K @ z), sc.z0, tr.t)
    assert tr.event is None and np.max(np.abs(tr.z - ref)) < 1e-8


def test_lqr_saturated():
    sc, tr = run("lqr-saturated", 5.0)
    K = lqr_gain(*AB(), np.eye(4), np.eye(1))
    ref, _ = integrate(rhs(P4, lambda t, z: np.clip(-K @ z, -5.0, 5.0)), sc.z0, tr.t)
    assert np.max(np.abs(tr.u)) == pytest.approx(5.0)  # the limit is reached: the kinks are in the run
    assert np.max(np.abs(tr.z - ref)) < 1e-8  # measured 5e-9: solve_ivp steps over the saturation kinks


def test_open_loop_falls_when_solve_ivp_says():
    sc, tr = run("open-loop", 5.0)

    def fell(t, z):
        return abs(z[0]) - math.pi / 2

    fell.terminal = True
    ref, sol = integrate(rhs(P4, lambda t, z: 0.0), sc.z0, tr.t, events=fell, t_end=5.0)
    assert tr.event == "fell" and tr.event_time == pytest.approx(sol.t_events[0][0], abs=1e-8)
    assert len(tr.t) == len(ref) and np.max(np.abs(tr.z - ref)) < 1e-8


def test_motor_lqr_in_volts():
    """F = (N Kt / (R r)) V - (N^2 Kt Ke / (R r^2)) x', the LQR designed on that model, V limited to 6 V."""
    sc, tr = run("motor-lqr", 4.0)
    R, Kt, Ke, N, r = 2.6, 7.68e-3, 7.68e-3, 3.71, 6.35e-3  # the scenario file's motor
    kf, kb = N * Kt / (R * r), N**2 * Kt * Ke / (R * r**2)
    A, B = AB()
    Av, Bv = A - B * kb @ np.array([[0, 0, 0, 1.0]]), B * kf
    K = lqr_gain(Av, Bv, np.diag([10.0, 1.0, 10.0, 1.0]), np.array([[0.1]]))
    volts = lambda z: float(np.clip(-K @ z, -6.0, 6.0))  # noqa: E731
    ref, _ = integrate(rhs(P4, lambda t, z: kf * volts(z), b=P4.b + kb), sc.z0, tr.t)
    assert np.max(np.abs(tr.u)) == pytest.approx(6.0)  # in volts, and the limit is reached
    np.testing.assert_allclose(tr.u, [volts(z) for z in ref], atol=1e-6)
    assert np.max(np.abs(tr.z - ref)) < 1e-8


def test_tracking_with_integral_action():
    """u = -K z + K_x r - ki q, q' = x - r, [K, ki] the LQR of the plant augmented by q (Q = I, qi = 1, R = 1)."""
    sc, tr = run("tracking", 6.0)
    A, B = AB()
    Aa = np.block([[A, np.zeros((4, 1))], [np.array([[0, 0, 1.0, 0, 0]])]])
    Ka = lqr_gain(Aa, np.vstack([B, [[0.0]]]), np.eye(5), np.eye(1))
    K, ki = Ka[:4], Ka[4]

    def f(t, y):
        z, q = y[:4], y[4]
        r = 0.2 if t >= 1.0 else 0.0
        thdd, xdd = accelerations(P4, z, -K @ z + K[2] * r - ki * q)
        return [z[1], thdd, z[3], xdd, z[2] - r]

    ref, _ = integrate(f, [*sc.z0, 0.0], tr.t, breaks=(1.0,))
    assert np.max(np.abs(np.column_stack([tr.z, tr.xc]) - ref)) < 1e-8


def _swing_up_force(p, z, k=8.0, a_max=8.0, kx=2.0, kv=2.0):
    """Astrom and Furuta's energy law for the cart acceleration, turned into the force that gives it."""
    th, thd, x, xd = z
    J = p.I + p.m * p.l**2
    E = 0.5 * J * thd**2 + p.m * p.g * p.l * (math.cos(th) - 1.0)
    a = float(np.clip(k * E * (1.0 if thd * math.cos(th) >= 0 else -1.0), -a_max, a_max)) - kx * x - kv * xd
    # the cart equation with theta'' = (m g l sin - c theta' - m l cos x'') / J eliminated
    thdd = (p.m * p.g * p.l * math.sin(th) - p.c * thd - p.m * p.l * math.cos(th) * a) / J
    return (p.M + p.m) * a + p.m * p.l * (math.cos(th) * thdd - math.sin(th) * thd**2) + p.b * xd


def test_swing_up_energy_law_then_latched_lqr():
    sc, tr = run("swing-up", 9.0)

    def caught(t, z):
        return max(abs(wrap(z[0])) - 0.35, abs(z[1]) - 3.0)

    caught.terminal, caught.direction = True, -1
    law = lambda t, z: float(np.clip(_swing_up_force(P4, z), -10.0, 10.0))  # noqa: E731
    t_in = tr.t[tr.t <= tr.switch_time] if tr.switch_time else tr.t
    swing, sol = integrate(rhs(P4, law), sc.z0, t_in, events=caught, t_end=9.0)
    t_sw, z_sw = sol.t_events[0][0], sol.y_events[0][0]
    assert tr.switch_time == pytest.approx(t_sw, abs=1e-7)
    K = lqr_gain(*AB(), np.diag([10.0, 1.0, 10.0, 1.0]), np.array([[0.1]]))
    lqr = lambda t, z: float(np.clip(-K @ np.array([wrap(z[0]), *z[1:]]), -10.0, 10.0))  # noqa: E731
    after = solve_ivp(rhs(P4, lqr), (t_sw, 9.0), z_sw, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    ref = np.vstack([swing[: t_in.size], after.sol(tr.t[t_in.size :]).T])
    # the energy law's sign and limits are discontinuous: neither integrator locates them (measured 1.3e-8)
    assert np.max(np.abs(tr.z - ref)) < 1e-7
    assert abs(wrap(tr.z[-1, 0])) < 1e-2


# --- sampled controllers -----------------------------------------------------------------------------


def test_lqg_digital():
    """Discrete LQR and a predictive steady-state Kalman filter on y = [theta, x] with the scenario's
    seeded noise (numpy's default_rng(seed), standard normal rows [theta, theta', x, x'] times the std)."""
    sc, tr = run("lqg-digital", 3.0)
    Ts, n = 0.01, 300
    Phi, Gam = c2d(*AB(), Ts)
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    Q, R = np.diag([1.0, 1, 1, 1]), np.array([[1.0]])
    S = solve_discrete_are(Phi, Gam, Q, R)
    K = np.linalg.solve(R + Gam.T @ S @ Gam, Gam.T @ S @ Phi)[0]
    Qn, Rn = np.diag([1e-4, 1e-2, 1e-4, 1e-2]), np.diag([1e-6, 1e-6])
    P = solve_discrete_are(Phi.T, C.T, Qn, Rn)
    L = Phi @ P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)
    noise = np.random.default_rng(1).standard_normal((n + 1, 4)) * [1e-3, 0, 1e-3, 0]
    xhat = np.zeros(4)
    forces = []

    def law(k, z):
        nonlocal xhat
        y = C @ (z + noise[k])
        u = float(-K @ xhat)
        xhat = Phi @ xhat + Gam[:, 0] * u + L @ (y - C @ xhat)
        forces.append(u)
        return u

    ref = zoh(P4, sc.z0, Ts, n, law)
    every = round(Ts / DT)
    assert np.max(np.abs(tr.z[::every] - ref)) < 1e-8
    np.testing.assert_allclose(tr.u[::every][:n], forces, atol=1e-8)


def _replay(name, T, tol):
    """The controller's held inputs, replayed through the plant written here, compared where the
    output and sample grids meet."""
    sc, tr = run(name, T)
    Ts = sc.loop.sample_time
    n = round(T / Ts)
    assert tr.event is None and len(tr.sample_u) == n
    np.testing.assert_allclose(tr.sample_t, np.arange(n) * Ts, atol=1e-12)
    ref = zoh(P4, sc.z0, Ts, n, lambda k, z: float(tr.sample_u[k]))
    got, want = tr.z[:: max(1, round(Ts / DT))], ref[:: max(1, round(DT / Ts))]
    assert len(got) == len(want) and np.max(np.abs(got - want)) < tol
    # and the force at each output is the sample's, held
    k = np.minimum(np.floor(tr.t / Ts + 1e-9).astype(int), n - 1)
    np.testing.assert_array_equal(tr.u, tr.sample_u[k])
    return sc, tr


def test_mpc_constrained_replayed():
    sc, tr = _replay("mpc-constrained", 1.0, 1e-8)  # measured 3.4e-9
    assert np.max(np.abs(tr.sample_u)) == pytest.approx(5.0, abs=1e-4)


# From hanging down the states reach 10 rad/s: the engine's default rtol 1e-10 gives 1.1e-7 (NMPC)
# and 3.5e-8 (TVLQR) here, 1e-9 and 9e-9 with rtol 1e-12 (the reference's own level): integrator
# accuracy, not the replay.


def test_nmpc_swing_up_replayed():
    sc, tr = _replay("nmpc-swing-up", 1.5, 1e-6)
    assert np.max(np.abs(tr.z[:, 1])) > 5.0  # swinging


def test_trajopt_swing_up_replayed():
    sc, tr = _replay("trajopt-swing-up", 2.5, 1e-6)  # the 2 s trajectory, the hand-over, the upright LQR
    assert tr.switch_time is not None and tr.switch_time < 2.5


CHECKED = [
    "lqr",
    "lqr-saturated",
    "open-loop",
    "motor-lqr",
    "tracking",
    "swing-up",
    "lqg-digital",
    "mpc-constrained",
    "nmpc-swing-up",
    "trajopt-swing-up",
    # tests/test_engine.py::test_shipped_scenarios_are_accurate and ::test_pid_with_controller_state_...
    "pid-impulse",
    "double-pid-step",
    "digital-lqr",
]
