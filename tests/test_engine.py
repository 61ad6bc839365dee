"""The compiled engine against scipy's solve_ivp, closed forms and python-control."""

import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from invpend.design import controllers
from invpend.design.lqr import lqr
from invpend.design.pid import PID
from invpend.models import linear
from invpend.models.nonlinear import pendulum_energy, state_derivative
from invpend.params import PRESETS
from invpend.sim.blocks import Disturbance, Loop
from invpend.sim.loop import simulate, to_control
from invpend.sim.settings import STATES

P4 = PRESETS["problem4"]
K = lqr(linear.linearize(P4)).K


def lqr_loop(**kw):
    return Loop(params=P4, controller=controllers.state_feedback(K, STATES), **kw)


def reference(f, z0, t_eval, breaks=()):
    """solve_ivp (DOP853, rtol 1e-12) integrated piecewise between ``breaks``."""
    edges = [0.0, *sorted(b for b in breaks if 0 < b < t_eval[-1]), t_eval[-1]]
    z, out = np.asarray(z0, float), []
    for a, b in zip(edges, edges[1:]):
        mask = (t_eval >= a) & ((t_eval < b) if b < t_eval[-1] else (t_eval <= b))
        sol = solve_ivp(
            lambda t, y, a=a: f(t, y, a),
            (a, b),
            z,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
            t_eval=t_eval[mask],
            dense_output=True,
        )
        out.append(sol.y.T)
        z = sol.sol(b)
    return np.vstack(out)


def test_continuous_lqr_matches_solve_ivp():
    tr = simulate(lqr_loop(), [0.2, 0, 0, 0], duration=10)
    ref = reference(lambda t, z, a: state_derivative(P4, z, float(-K[0] @ z)), [0.2, 0, 0, 0], tr.t)
    assert np.max(np.abs(tr.z - ref)) < 1e-8


def test_saturated_lqr_matches_solve_ivp():
    loop = lqr_loop(u_max=5.0)
    tr = simulate(loop, [0.3, 0, 0, 0], duration=10)
    ref = reference(lambda t, z, a: state_derivative(P4, z, float(np.clip(-K[0] @ z, -5, 5))), [0.3, 0, 0, 0], tr.t)
    assert np.max(np.abs(tr.z - ref)) < 1e-8
    assert np.max(np.abs(tr.u)) == pytest.approx(5.0)


def test_pid_with_controller_state_and_pulse_matches_solve_ivp():
    p = PRESETS["problem4-pid"]
    pid = PID(100, 1, 30)
    loop = Loop(
        params=p,
        controller=controllers.angle_pid(pid, STATES),
        disturbances=(Disturbance("pulse", start=0.5, magnitude=20.0, width=0.01),),
    )
    tr = simulate(loop, [0.05, 0, 0, 0], duration=3)

    def f(t, y, a):
        z, xi = y[:4], y[4]
        phi, phid = -z[0], -z[1]
        u = -(pid.kp * phi + pid.ki * xi + pid.kd * phid)
        d = 20.0 if 0.5 <= a < 0.51 else 0.0
        return np.concatenate([state_derivative(p, z, u + d), [phi]])

    ref = reference(f, [0.05, 0, 0, 0, 0], tr.t, breaks=(0.5, 0.51))
    assert np.max(np.abs(np.column_stack([tr.z, tr.xc]) - ref)) < 1e-8


def test_sampled_loop_matches_a_sample_by_sample_reference():
    Ts = 0.01
    tr = simulate(lqr_loop(sample_time=Ts), [0.2, 0, 0, 0], duration=2)
    # independent: a Python loop over the samples, solve_ivp between them with u held
    z = np.array([0.2, 0, 0, 0])
    rows = []
    for k in range(200):
        u = float(-K[0] @ z)
        t_eval = tr.t[(tr.t >= k * Ts - 1e-12) & (tr.t < (k + 1) * Ts - 1e-12)]
        sol = solve_ivp(
            lambda t, y, u=u: state_derivative(P4, y, u),
            (k * Ts, (k + 1) * Ts),
            z,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
            t_eval=t_eval,
            dense_output=True,
        )
        rows.append(sol.y.T)
        z = sol.sol((k + 1) * Ts)
    ref = np.vstack(rows)
    assert np.max(np.abs(tr.z[: len(ref)] - ref)) < 1e-7
    # u changes only at sample instants
    jumps = tr.t[1:][np.abs(np.diff(tr.u)) > 0]
    assert jumps.size > 100
    np.testing.assert_allclose(jumps / Ts, np.round(jumps / Ts), atol=1e-9)


def test_one_sample_delay_is_a_shift():
    a = simulate(lqr_loop(sample_time=0.01), [0.05, 0, 0, 0], duration=1)
    b = simulate(lqr_loop(sample_time=0.01, delay=True), [0.05, 0, 0, 0], duration=1)
    assert np.all(b.u[:10] == 0.0)  # nothing computed is applied during the first sample
    assert b.u[9] == 0.0 and a.u[9] == a.u[0]  # zero-order hold: constant over the sample
    assert b.u[10] == pytest.approx(a.u[0], rel=1e-12)  # the first computed force, one sample late


def test_frictionless_swing_conserves_energy():
    p = P4.replace(b=0.0)
    loop = Loop(params=p, controller=controllers.none(STATES), theta_limit=math.inf)
    tr = simulate(loop, [3.0, 0.0, 0.0, 0.0], duration=10)
    e = pendulum_energy(p, tr.z)
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-8


def test_short_pulse_gives_its_momentum():
    # b = 0, no controller: the total horizontal momentum (M+m) x' + m l cos(theta) theta' changes by the pulse area
    p = P4.replace(b=0.0)
    area, width = 0.1, 1e-3
    loop = Loop(
        params=p,
        controller=controllers.none(STATES),
        theta_limit=math.inf,
        disturbances=(Disturbance("impulse", start=2.0, area=area, width=width),),
    )
    tr = simulate(loop, [math.pi, 0, 0, 0], duration=10)  # hanging down: a stable free swing

    def momentum(z):
        return (p.M + p.m) * z[..., 3] + p.m * p.l * np.cos(z[..., 0]) * z[..., 1]

    assert momentum(tr.z[-1]) - momentum(tr.z[0]) == pytest.approx(area, rel=1e-9)
    # a naive variable-step call with the pulse inside the right-hand side steps over it
    naive = solve_ivp(
        lambda t, z: state_derivative(p, z, area / width if 2.0 <= t < 2.0 + width else 0.0),
        (0, 10),
        [math.pi, 0, 0, 0],
        rtol=1e-8,
        atol=1e-10,
    )
    assert abs(momentum(naive.y[:, -1]) - area) > 0.5 * area


def test_fall_event_time_matches_solve_ivp_event():
    loop = Loop(params=P4, controller=controllers.none(STATES))
    tr = simulate(loop, [0.05, 0, 0, 0], duration=5)

    def fell(t, z):
        return abs(z[0]) - math.pi / 2

    fell.terminal = True
    sol = solve_ivp(
        lambda t, z: state_derivative(P4, z, 0.0),
        (0, 5),
        [0.05, 0, 0, 0],
        rtol=1e-12,
        atol=1e-14,
        events=fell,
        method="DOP853",
    )
    assert tr.event == "fell"
    assert tr.event_time == pytest.approx(sol.t_events[0][0], abs=1e-7)
    assert tr.t[-1] <= tr.event_time


def test_track_limit_event():
    loop = lqr_loop(x_limit=0.2)
    tr = simulate(loop, [0.2, 0, 0, 0], duration=10)  # the LQR swings the cart out to 0.4 m
    assert tr.event == "left the track" and 0 < tr.event_time < 2


def test_python_control_interconnect_gives_the_same_trajectory():
    loop = lqr_loop(u_max=6.0)
    T = np.linspace(0, 3, 301)
    tr = simulate(loop, [0.2, 0, 0, 0], duration=3, output_dt=0.01)
    sys = to_control(loop)
    r = control.input_output_response(
        sys, T, np.zeros((2, T.size)), X0=[0.2, 0, 0, 0], solve_ivp_kwargs=dict(rtol=1e-11, atol=1e-13, method="DOP853")
    )
    assert np.max(np.abs(r.outputs[:4].T - tr.z)) < 1e-8
    np.testing.assert_allclose(r.outputs[4], tr.u + tr.d, atol=1e-5)


def test_linear_plant_matches_python_control_linear_closed_loop():
    pid_loop = Loop(
        params=PRESETS["problem4-pid"],
        plant="linear",
        controller=controllers.angle_pid(PID(100, 1, 30), STATES),
        disturbances=(Disturbance("step", start=0.0, magnitude=1.0),),
    )
    tr = simulate(pid_loop, [0, 0, 0, 0], duration=3, output_dt=0.01)
    cl = controllers.close_loop(linear.linearize(PRESETS["problem4-pid"]), pid_loop.controller)
    r = control.forced_response(cl, T=tr.t, U=np.vstack([np.zeros_like(tr.t), np.ones_like(tr.t)]))
    np.testing.assert_allclose(tr.z[:, 0], r.outputs[0], atol=1e-7)
    np.testing.assert_allclose(tr.z[:, 2], r.outputs[1], atol=1e-6)


def test_noise_is_seeded():
    loop = lqr_loop(sample_time=0.01, noise_std=(1e-3, 0, 1e-3, 0), noise_seed=7)
    a = simulate(loop, [0.1, 0, 0, 0], duration=1)
    b = simulate(loop, [0.1, 0, 0, 0], duration=1)
    c = simulate(loop.replace(noise_seed=8), [0.1, 0, 0, 0], duration=1)
    np.testing.assert_array_equal(a.z, b.z)
    assert np.max(np.abs(a.z - c.z)) > 1e-6
    clean = simulate(loop.replace(noise_std=(0, 0, 0, 0)), [0.1, 0, 0, 0], duration=1)
    assert np.max(np.abs(a.u - clean.u)) > 1e-3


def test_initial_state_by_name():
    a = simulate(lqr_loop(), {"phi": -0.1}, duration=0.5)
    b = simulate(lqr_loop(), [0.1, 0, 0, 0], duration=0.5)
    np.testing.assert_array_equal(a.z, b.z)


def test_series_disturbance_is_zero_order_hold():
    # a series of force samples, held: the same run as the sum of three pulses
    times, values = (0.5, 0.6, 0.7), (2.0, -1.0, 0.5)
    series = lqr_loop(disturbances=(Disturbance("series", times=times, values=values),))
    pulses = lqr_loop(
        disturbances=(
            Disturbance("pulse", start=0.5, magnitude=2.0, width=0.1),
            Disturbance("pulse", start=0.6, magnitude=-1.0, width=0.1),
            Disturbance("step", start=0.7, magnitude=0.5),
        )
    )
    a = simulate(series, [0, 0, 0, 0], duration=2)
    b = simulate(pulses, [0, 0, 0, 0], duration=2)
    np.testing.assert_allclose(a.z, b.z, atol=1e-12)
    assert a.d[600] == -1.0 and a.d[599] == 2.0 and a.d[-1] == 0.5


def test_divergence_is_an_event():
    # the linearised plant with positive feedback grows without bound and no angle limit
    loop = Loop(
        params=P4,
        plant="linear",
        controller=controllers.state_feedback(-np.array([0, 0, 1e3, 1e3]), STATES),
        theta_limit=math.inf,
    )
    tr = simulate(loop, [0.1, 0, 0, 0], duration=1e3, output_dt=1.0)
    assert tr.event == "diverged" and tr.event_time < 1e3


def test_step_size_underflow_stops_instead_of_hanging():
    loop = lqr_loop(disturbances=(Disturbance("step", start=0.0, magnitude=1e300),), theta_limit=math.inf)
    tr = simulate(loop, [0, 0, 0, 0], duration=1.0)
    assert tr.event in ("diverged", "step size underflow")


@pytest.mark.parametrize("Ts,h_max", [(None, 1 / 2143), (0.01, 0.01 / 4)])
def test_a_sliver_left_of_a_segment_is_stepped_not_an_underflow(Ts, h_max):
    """Steps of ``h_max`` that add up to a few ulp short of a segment's end (2143 steps of 1/2143 s
    end 3.3e-16 s short of 1 s; four of Ts/4 from a sample, itself a rounded k Ts, often end short of
    the next) leave a sliver shorter than the smallest step.  scipy tests the step it proposes
    against the smallest step, not the step cut to the segment's end, and so takes the sliver as one
    more step: the run goes on to its end (it stopped there as a step size underflow)."""
    z0 = [0.2, 0, 0, 0]
    tr = simulate(lqr_loop(sample_time=Ts), z0, duration=1.0, output_dt=0.01, h_max=h_max)
    assert tr.event is None and tr.t.size == 101
    if Ts is None:
        ref = reference(lambda t, z, a: state_derivative(P4, z, float(-K[0] @ z)), z0, tr.t)
    else:  # a Python loop over the samples (one an output row), solve_ivp between them with u held
        ref = [np.array(z0, dtype=float)]
        for k in range(100):
            u = float(-K[0] @ ref[-1])
            f = lambda t, y, u=u: state_derivative(P4, y, u)  # noqa: E731
            ref.append(solve_ivp(f, (k * Ts, (k + 1) * Ts), ref[-1], method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1])
    assert np.max(np.abs(tr.z - np.asarray(ref))) < 1e-9


@pytest.mark.parametrize("Ts,dt,T", [(0.007, 0.003, 1.0), (0.01, 0.0015, 0.5)])
def test_grids_that_do_not_divide_the_duration(Ts, dt, T):
    """Neither grid divides the duration nor the other: the output rows are compared with a
    sample-by-sample reference where the two grids meet (every lcm(Ts, dt): 21 ms, 30 ms), and the
    test asserts that they met there."""
    tr = simulate(lqr_loop(sample_time=Ts), [0.1, 0, 0, 0], duration=T, output_dt=dt)
    assert tr.t[-1] <= T and T - tr.t[-1] < dt
    z = np.array([0.1, 0, 0, 0])
    met = []
    k = 0
    while (k + 1) * Ts <= tr.t[-1] + 1e-12:
        u = float(-K[0] @ z)
        z = solve_ivp(
            lambda t, y, u=u: state_derivative(P4, y, u),
            (k * Ts, (k + 1) * Ts),
            z,
            method="DOP853",
            rtol=1e-12,
            atol=1e-14,
        ).y[:, -1]
        k += 1
        i = int(np.argmin(np.abs(tr.t - k * Ts)))
        if abs(tr.t[i] - k * Ts) < 1e-9:
            met.append(i)
            np.testing.assert_allclose(tr.z[i], z, atol=1e-8, err_msg=f"t = {k * Ts}")
    lcm = round(np.lcm(round(Ts * 1e4), round(dt * 1e4)) * 1e-4, 10)
    assert len(met) == int((tr.t[-1] + 1e-12) // lcm) >= 15


def test_api_validation():
    from invpend import ModelError

    with pytest.raises(ModelError, match="output_dt"):
        simulate(lqr_loop(), [0, 0, 0, 0], duration=1, output_dt=0)
    with pytest.raises(ModelError, match="duration"):
        simulate(lqr_loop(), [0, 0, 0, 0], duration=-1)
    with pytest.raises(ModelError, match="sample time"):
        simulate(lqr_loop(sample_time=0.0), [0, 0, 0, 0], duration=1)
    with pytest.raises(ModelError, match="noise needs a sampled"):
        simulate(lqr_loop(noise_std=(1e-3, 0, 0, 0)), [0, 0, 0, 0], duration=1)
    with pytest.raises(ModelError, match="too many"):
        simulate(lqr_loop(), [0, 0, 0, 0], duration=1e3, output_dt=1e-6)


def test_interconnect_with_controller_states_saturation_and_reference():
    from invpend.design.pid import DoublePIDGains
    from invpend.sim.loop import loop_inputs

    p = PRESETS["problem4-pid"]
    loop = Loop(
        params=p, controller=controllers.double_pid(DoublePIDGains(), STATES), u_max=1.5, reference=((0.0, 0.1),)
    )
    T = np.linspace(0, 4, 401)
    tr = simulate(loop, [0.05, 0, 0, 0], duration=4, output_dt=0.01)
    r = control.input_output_response(
        to_control(loop),
        T,
        loop_inputs(loop, T),
        X0=[0.05, 0, 0, 0, 0, 0],
        solve_ivp_kwargs=dict(rtol=1e-11, atol=1e-13, method="DOP853"),
    )
    assert np.max(np.abs(r.outputs[:4].T - tr.z)) < 1e-8
    assert np.max(np.abs(tr.u)) == pytest.approx(1.5)


@pytest.mark.parametrize("name", ["pid-impulse", "double-pid-step", "digital-lqr"])
def test_shipped_scenarios_are_accurate(name):
    """Default tolerances against solve_ivp at rtol 1e-12, integrated piecewise on the same breakpoints."""
    from invpend.app import scenarios

    sc = scenarios.load(name)
    loop = sc.loop
    T = min(sc.duration, 5.0)
    tr = simulate(loop, sc.z0, duration=T, output_dt=0.01)
    ctrl = loop.controller
    bp, dist, ref = loop.schedule(T)
    if loop.sample_time is None:
        n = ctrl.n_states

        def f(t, y, a):
            i = np.searchsorted(bp, a, side="right") - 1
            w = np.concatenate([y[:4], [ref[i]]])
            u = ctrl.Cc @ y[4:] + ctrl.Dc @ w
            return np.concatenate([state_derivative(loop.params, y[:4], u + dist[i]), ctrl.Ac @ y[4:] + ctrl.Bc @ w])

        got = np.column_stack([tr.z, tr.xc])
        ref_traj = reference(f, np.concatenate([sc.z0, np.zeros(n)]), tr.t, breaks=bp)
    else:
        # sample by sample: measure, compute, hold, integrate to the next sample
        Ts = loop.sample_time
        Ad, Bd, Cd, Dd = ctrl.discretize(Ts)
        xd, z = np.zeros(Ad.shape[0]), sc.z0.copy()
        rows = [z]
        for k in range(int(round(T / Ts))):
            w = np.concatenate([z, [0.0]])
            u = float(Cd @ xd + Dd @ w)
            xd = Ad @ xd + Bd @ w
            z = solve_ivp(
                lambda t, y, u=u: state_derivative(loop.params, y, u),
                (k * Ts, (k + 1) * Ts),
                z,
                method="DOP853",
                rtol=1e-12,
                atol=1e-14,
            ).y[:, -1]
            rows.append(z)
        step = int(round(Ts / 0.01))
        got, ref_traj = tr.z[::step], np.array(rows)[: len(tr.z[::step])]
    assert np.max(np.abs(got - ref_traj)) < 1e-8
