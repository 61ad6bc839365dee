"""Issue 5: observers, Kalman filters, tracking, digital control, largest stable Ts."""

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are

from invpend import DesignError
from invpend.app import runner, scenarios
from invpend.design import controllers, digital, estimation, tracking
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.params import PRESETS
from invpend.sim.blocks import Disturbance, Loop
from invpend.sim.loop import simulate
from invpend.sim.settings import STATES

from .conftest import unavailable

P4 = PRESETS["problem4"]
SYS = linear.linearize(P4)
K = lqr(SYS).K


def test_observer_poles_are_where_placed():
    poles = [-10, -11, -12 + 2j, -12 - 2j]
    ob = estimation.place_observer(SYS, poles)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(SYS.A - ob.L @ SYS.C)), np.sort_complex(poles), atol=1e-8
    )


def test_state_feedback_poles_are_where_placed():
    poles = [-3, -4, -2 + 1j, -2 - 1j]
    Kp = estimation.place_state_feedback(SYS, poles)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(SYS.A - SYS.B @ Kp)), np.sort_complex(poles), atol=1e-8
    )


def test_kalman_gain_solves_the_filter_riccati_equation():
    Qn, Rn = np.diag([1e-4, 1e-2, 1e-4, 1e-2]), np.diag([1e-6, 2e-6])
    ob = estimation.kalman(SYS, Qn, Rn)
    A, C, P = np.asarray(SYS.A), np.asarray(SYS.C), ob.P
    res = A @ P + P @ A.T - P @ C.T @ np.linalg.solve(Rn, C @ P) + Qn
    assert np.max(np.abs(res)) < 1e-9 * np.max(np.abs(P @ C.T @ np.linalg.solve(Rn, C @ P)))
    np.testing.assert_allclose(ob.L, P @ C.T @ np.linalg.inv(Rn), rtol=1e-9)
    # independent: scipy's Riccati solver on the dual problem
    P2 = solve_continuous_are(A.T, C.T, Qn, Rn)
    np.testing.assert_allclose(P, P2, rtol=1e-7, atol=1e-12)
    assert np.all(ob.poles.real < 0)


def test_discrete_kalman_is_the_predictor_gain():
    d = digital.discretize(SYS, 0.01)
    Qn, Rn = np.eye(4) * 1e-4, np.eye(2) * 1e-6
    L, poles = digital.discrete_kalman(d, Qn, Rn)
    Phi, C = np.asarray(d.A), np.asarray(d.C)
    from scipy.linalg import solve_discrete_are

    P = solve_discrete_are(Phi.T, C.T, Qn, Rn)
    np.testing.assert_allclose(L, Phi @ P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn), rtol=1e-7)
    assert np.all(np.abs(poles) < 1)


def test_zoh_discretisation_is_the_matrix_exponential():
    Ts = 0.02
    d = digital.discretize(SYS, Ts)
    n = 4
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4:] = SYS.A, SYS.B
    E = expm(M * Ts)
    np.testing.assert_allclose(d.A, E[:n, :n], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(d.B, E[:n, n:], rtol=1e-10, atol=1e-12)


def test_dlqr_solves_the_discrete_riccati_equation():
    from scipy.linalg import solve_discrete_are

    dl = digital.dlqr(SYS, 0.01)
    d = digital.discretize(SYS, 0.01)
    Phi, Gam = np.asarray(d.A), np.asarray(d.B)
    S = solve_discrete_are(Phi, Gam, np.eye(4), np.eye(1))
    np.testing.assert_allclose(dl.K, np.linalg.solve(Gam.T @ S @ Gam + 1, Gam.T @ S @ Phi), rtol=1e-8)


def test_lqg_on_the_nonlinear_plant_estimation_error_converges():
    ob = estimation.kalman(SYS, np.diag([1e-4, 1e-2, 1e-4, 1e-2]), np.diag([1e-6, 1e-6]))
    loop = Loop(params=P4, controller=controllers.observer_feedback(K, ob.L, SYS))
    tr = simulate(loop, [0.1, 0, 0, 0], duration=8)
    err = np.abs(tr.xc - tr.z).max(axis=1)
    assert err[0] > 0.09  # the observer starts at 0, the pendulum at 0.1 rad
    assert err[-1] < 1e-4 and tr.event is None and abs(tr.z[-1, 0]) < 1e-3


def test_digital_lqg_with_noise_scenario(tmp_path):
    r = runner.run(scenarios.load("lqg-digital"))
    tr = r.trajectory
    assert tr.event is None
    err = np.abs(tr.xc[:, :4] - tr.z)
    assert np.max(err[:100, 0]) > 0.05  # initial estimation error on theta
    assert np.max(err[-2000:, 0]) < 5e-3  # settled to the noise level (sensor std 1e-3)
    assert np.max(np.abs(tr.z[-2000:, 0])) < 0.01


def test_observer_feedback_controller_matches_the_separation_principle():
    ob = estimation.place_observer(SYS, [-10, -11, -12, -13])
    cl = controllers.close_loop(SYS, controllers.observer_feedback(K, ob.L, SYS))
    want = np.sort_complex(np.concatenate([np.linalg.eigvals(SYS.A - SYS.B @ K), ob.poles]))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(cl.A)), want, atol=1e-7)


# ---- tracking ----------------------------------------------------------------


def test_nbar_closed_form():
    # at rest upright at x = r the force is 0: -K e_x r + Nbar r = 0, so Nbar = K_x for this plant
    assert tracking.nbar(SYS, K) == pytest.approx(K[0, 2], rel=1e-9)


@pytest.fixture(scope="module")
def tracking_run():
    return runner.run(scenarios.load("tracking"))


def test_tracking_methods(tracking_run):
    t = tracking_run.tracking.table
    none, nbar, integ = (t[k] for k in t)
    assert nbar["steady_state_error"] == pytest.approx(0.0, abs=1e-3)
    assert integ["steady_state_error"] == pytest.approx(0.0, abs=1e-3)
    # the seed's u = -Kx + r: x settles at r / K_x = -0.2 m, the wrong place and the wrong sign
    assert none["final_x"] == pytest.approx(0.2 / K[0, 2], rel=1e-3)
    for row in (nbar, integ):
        assert row["first_move"] == "away from the target" and row["upright"]


def test_integral_action_rejects_a_constant_force_nbar_does_not():
    d = (Disturbance("step", start=0.0, magnitude=0.05),)
    il = tracking.integral_lqr(SYS)
    runs = {}
    for name, ctrl in (
        ("nbar", controllers.state_feedback(K, STATES, tracking="nbar", nbar=tracking.nbar(SYS, K))),
        ("integral", controllers.integral_state_feedback(il.K, il.ki, STATES)),
    ):
        runs[name] = simulate(
            Loop(params=P4, controller=ctrl, disturbances=d, reference=((0.0, 0.2),)), [0, 0, 0, 0], duration=40
        )
    # closed form for Nbar: at rest -K_x x + Nbar r + d = 0 -> x = r + d / K_x... with K_x = -1: x = r - d
    assert runs["nbar"].z[-1, 2] == pytest.approx(0.2 + 0.05 / K[0, 2], abs=1e-4)
    assert runs["integral"].z[-1, 2] == pytest.approx(0.2, abs=1e-4)


# ---- digital control -------------------------------------------------------------


def test_sampled_radius_closed_form_for_a_scalar_loop():
    # x' = a x + u, u = -k x: at the samples x[k+1] = (e^{aT} - k (e^{aT} - 1)/a) x[k]
    a, k, T = 1.0, 3.0, 0.2
    sys = linear.from_matrices([[a]], [[1.0]], [[1.0]])
    want = abs(np.exp(a * T) - k * (np.exp(a * T) - 1) / a)
    assert digital.sampled_radius(sys, [[k]], T) == pytest.approx(want, rel=1e-12)


def test_max_sample_time_closed_form_for_a_scalar_loop():
    # unstable when e^{aT} - k (e^{aT} - 1)/a = -1  ->  T = ln((k + a)/(k - a)) / a
    a, k = 1.0, 3.0
    sys = linear.from_matrices([[a]], [[1.0]], [[1.0]])
    assert digital.max_sample_time(sys, [[k]]) == pytest.approx(np.log((k + a) / (k - a)) / a, rel=1e-5)


@pytest.mark.parametrize("delay", [False, True])
def test_sampled_loop_stable_below_and_unstable_above_the_reported_ts(delay):
    ts_max = digital.max_sample_time(SYS, K, delay=delay)
    assert digital.sampled_radius(SYS, K, 0.97 * ts_max, delay=delay) < 1
    assert digital.sampled_radius(SYS, K, 1.03 * ts_max, delay=delay) > 1
    loop = Loop(params=P4, controller=controllers.state_feedback(K, STATES), delay=delay)
    below = simulate(loop.replace(sample_time=0.9 * ts_max), [0.01, 0, 0, 0], duration=60, output_dt=0.01)
    above = simulate(loop.replace(sample_time=1.1 * ts_max), [0.01, 0, 0, 0], duration=60, output_dt=0.01)
    assert below.event is None and abs(below.z[-1, 0]) < 1e-4
    assert above.event is not None or abs(above.z[-1, 0]) > 0.01


def test_digital_lqr_scenario_reports_the_largest_ts():
    r = runner.run(scenarios.load("digital-lqr"), duration=5.0)
    s = r.summary()["max_sample_time"]
    assert s["seconds"] == pytest.approx(digital.max_sample_time(SYS, K), rel=1e-6)
    costs = [p["cost"] for p in s["performance"]]
    assert costs[-1] > 2 * costs[0]  # performance degrades towards the limit


def test_dlqr_bad_sample_time():
    with pytest.raises(DesignError, match="sample time"):
        digital.dlqr(SYS, 0.0)


# ---- firmware export ------------------------------------------------------------


def test_export_gains_json_and_c(capsys, tmp_path):
    import json
    import shutil
    import subprocess

    from invpend.cli import main

    assert main(["export-gains", "lqg-digital", "--format", "json"]) == 0
    data = json.loads(capsys.readouterr().out)
    sc = scenarios.load("lqg-digital")
    c = sc.loop.controller
    assert data["state_order"] == ["theta", "theta_dot", "x", "x_dot"] and data["sample_time"] == 0.01
    np.testing.assert_allclose(data["K"], sc.design.K)
    np.testing.assert_allclose(data["L"], sc.design.L)
    np.testing.assert_allclose(data["Ad"], c.discrete[1])
    header = tmp_path / "gains.h"
    assert main(["export-gains", "lqg-digital", "--format", "c", "--out", str(header)]) == 0
    text = header.read_text()
    assert "#define INVPEND_TS 0.01f" in text and "INVPEND_K[4]" in text and "INVPEND_L[4][2]" in text
    if shutil.which("gcc") is None:
        unavailable("gcc is not installed: the header's syntax is not compiled")
    prog = tmp_path / "main.c"
    prog.write_text(
        '#include <stdio.h>\n#include "gains.h"\nint main(void) {\n'
        '  for (int i = 0; i < 4; i++) printf("%.9g\\n", INVPEND_K[i]);\n'
        '  printf("%.9g\\n", INVPEND_AD[1][0]);\n  return 0;\n}\n'
    )
    exe = tmp_path / "main"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-o", str(exe), str(prog)], check=True, cwd=tmp_path)
    values = [float(v) for v in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()]
    np.testing.assert_allclose(values[:4], data["K"], rtol=1e-6)
    assert values[4] == pytest.approx(data["Ad"][1][0], rel=1e-6)


def test_swing_up_with_a_weaker_motor_saturates_and_still_gets_up():
    import math

    d = {
        "controller": {"type": "swing-up", "q_diag": [10, 1, 10, 1], "r": 0.1},
        "actuator": {"max_force": 5.0},
        "initial": {"theta": math.pi},
        "limits": {"x": 0.8},
        "simulation": {"duration": 12},
    }
    r = runner.run(scenarios.parse(d))
    s = r.summary()["swing_up"]
    assert s["peak_force"] == pytest.approx(5.0)  # the limit is reached, and held
    assert np.sum(np.isclose(np.abs(r.trajectory.u), 5.0)) > 10
    assert s["swing_up_time"] is not None and s["stayed_on_track"]


def test_exported_observer_matrix_is_phi_minus_gamma_k_minus_l_c():
    # independently of invpend's controller code: ZOH by the matrix exponential, K and L from scipy's DARE
    from scipy.linalg import solve_discrete_are

    data = __import__("invpend.writers.export", fromlist=["gains"]).gains(scenarios.load("lqg-digital"))
    Ts = data["sample_time"]
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4:] = SYS.A, SYS.B
    E = expm(M * Ts)
    Phi, Gam, C = E[:4, :4], E[:4, 4:], np.asarray(SYS.C)
    S = solve_discrete_are(Phi, Gam, np.eye(4), np.eye(1))
    Kd = np.linalg.solve(Gam.T @ S @ Gam + 1, Gam.T @ S @ Phi)
    Qn, Rn = np.diag([1e-4, 1e-2, 1e-4, 1e-2]), np.diag([1e-6, 1e-6])
    P = solve_discrete_are(Phi.T, C.T, Qn, Rn)
    L = Phi @ P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)
    np.testing.assert_allclose(data["K"], Kd[0], rtol=1e-6)
    np.testing.assert_allclose(data["L"], L, rtol=1e-6, atol=1e-10)
    np.testing.assert_allclose(data["Ad"], Phi - Gam @ Kd - L @ C, rtol=1e-6, atol=1e-9)
    assert data["Nbar"] == pytest.approx(Kd[0, 2], rel=1e-6) and data["assumes_no_computation_delay"]


def test_discrete_observer_poles_are_where_placed():
    d = digital.discretize(SYS, 0.01)
    z = np.exp(np.array([-10, -11, -12, -13]) * 0.01)
    L, poles = digital.place_discrete_observer(d, z)
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(np.asarray(d.A) - L @ np.asarray(d.C)).real), np.sort(z), atol=1e-8
    )
    with pytest.raises(DesignError, match="conjugate"):
        digital.place_discrete_observer(d, [0.5 + 0.1j, 0.5, 0.4, 0.3])


@pytest.mark.parametrize(
    "data,match",
    [
        (
            {
                "controller": {"type": "lqr", "observer": {"type": "kalman"}},
                "sampling": {"time": 0.01, "delay": True},
            },
            "delay with a continuous observer is not supported",
        ),
        ({"controller": {"type": "lqr", "qi": 2.0}}, "needs tracking = 'integral'"),
        ({"controller": {"type": "lqr", "observer": {"type": "place", "qn_diag": [1, 1, 1, 1]}}}, "does not apply"),
        (
            {"controller": {"type": "lqr", "tracking": "integral"}, "analysis": {"max_sample_time": True}},
            "reference-state",
        ),
        ({"controller": {"type": "swing-up", "theta_switch": 3.0}}, "theta_switch must be <="),
        ({"controller": {"type": "swing-up", "k": 1e308}}, "controller.k must be <="),
        ({"controller": {"type": "swing-up"}, "plant": {"model": "linear"}}, "nonlinear plant"),
        ({"controller": {"type": "swing-up"}, "initial": {"theta": 3.14}, "limits": {"theta": 1.0}}, "limits.theta"),
    ],
)
def test_bad_estimation_and_swing_up_scenarios(data, match):
    from invpend.app.scenarios import ScenarioError, parse

    with pytest.raises(ScenarioError, match=match):
        parse(data)


def test_discrete_controllers_have_no_continuous_realisation():
    c = scenarios.load("lqg-digital").loop.controller
    with pytest.raises(DesignError, match="discrete time"):
        c.as_statespace()
    with pytest.raises(DesignError, match="discrete time"):
        controllers.close_loop(SYS, c)


def test_delay_compensating_digital_lqg():
    """With one sample of delay, the estimator predicts with the force really applied (u[k-1])."""
    Ts = 0.05
    d = digital.discretize(SYS, Ts)
    Phi, Gam, C = np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)
    Kd = digital.dlqr(SYS, Ts).K
    L, _ = digital.discrete_kalman(d, np.diag([1e-4, 1e-2, 1e-4, 1e-2]), np.diag([1e-6, 1e-6]))
    c = controllers.discrete_observer_feedback(Kd, L, d, Ts, delay=True)
    _, Ad, Bd, Cd, Dd = c.discrete
    # closed loop at the samples: plant z, the force being applied a = u[k-1], controller xi
    n, nc = 4, Ad.shape[0]
    M = np.zeros((n + 1 + nc, n + 1 + nc))
    M[:n, :n], M[:n, n] = Phi, Gam[:, 0]
    M[n, :n], M[n, n + 1 :] = Dd[:n], Cd
    M[n + 1 :, :n], M[n + 1 :, n + 1 :] = Bd[:, :n], Ad
    eig = np.linalg.eigvals(M)
    want = np.concatenate([np.linalg.eigvals(Phi - Gam @ Kd), np.linalg.eigvals(Phi - L @ C)])
    for w in want:
        assert np.min(np.abs(eig - w)) < 1e-7
    rest = sorted(eig, key=lambda e: min(abs(e - w) for w in want))[len(want) :]
    assert np.allclose(rest, 0, atol=1e-6)
    # on the nonlinear plant, where the uncompensated design falls at this Ts
    sc = __import__("invpend.app.scenarios", fromlist=["parse"]).parse(
        {
            "controller": {"type": "lqr", "discrete": True, "observer": {"type": "kalman"}},
            "sampling": {"time": Ts, "delay": True},
            "initial": {"theta": 0.05},
            "simulation": {"duration": 15.0},
        }
    )
    tr = simulate(sc.loop, sc.z0, duration=15.0, output_dt=0.01)
    assert (
        tr.event is None and abs(tr.z[-1, 0]) < 1e-3 and sc.design.delay and "u_prev" in sc.loop.controller.state_names
    )
    naive = controllers.discrete_observer_feedback(Kd, L, d, Ts)
    fell = simulate(sc.loop.replace(controller=naive), sc.z0, duration=15.0, output_dt=0.01)
    assert fell.event is not None or abs(fell.z[-1, 0]) > 0.05
