import control
import numpy as np
import pytest

from invpend.analysis import modes, response_metrics, stability
from invpend.analysis.responses import impulse, step
from invpend.design.lqr import lqr
from invpend.documents.problem4 import T_LQR
from invpend.models import linear


def test_stability_verdicts():
    assert stability([-1, -2 + 1j, -2 - 1j]) == "stable"
    assert stability([-1, 0]) == "marginally stable"
    assert stability([1j, -1j, -1]) == "marginally stable"
    assert stability([0, 0, -1]) == "unstable"  # double integrator
    assert stability([0.1, -1]) == "unstable"


def test_first_order_step_closed_form():
    # 1/(s+1): rise 10-90 % = ln 9, 2 % settling = ln 50, no overshoot
    t = np.linspace(0, 10, 10001)
    r = step(control.tf([1], [1, 1]), t, title="first order")
    m = r.metrics()["y[0]"]
    assert m.rise_time == pytest.approx(np.log(9), abs=2e-3)
    assert m.settling_time == pytest.approx(np.log(50), abs=2e-3)
    assert m.overshoot == pytest.approx(0, abs=1e-9)
    assert m.steady_state == pytest.approx(1.0)


def test_second_order_overshoot_closed_form():
    # wn^2/(s^2 + 2 zeta wn s + wn^2): overshoot = exp(-pi zeta / sqrt(1 - zeta^2)), t_peak = pi/(wn sqrt(1-zeta^2))
    zeta, wn = 0.3, 2.0
    t = np.linspace(0, 20, 20001)
    r = step(control.tf([wn**2], [1, 2 * zeta * wn, wn**2]), t, title="2nd order")
    m = r.metrics()["y[0]"]
    assert m.overshoot == pytest.approx(100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)), rel=1e-3)
    assert m.peak_time == pytest.approx(np.pi / (wn * np.sqrt(1 - zeta**2)), abs=2e-3)


def test_impulse_metrics_closed_form():
    # e^{-t}: peak 1 at 0; within 2 % of the peak from ln 50
    t = np.linspace(0, 10, 10001)
    m = impulse(control.tf([1], [1, 1]), t, title="decay").metrics()["y[0]"]
    assert m.peak == pytest.approx(1.0, rel=1e-9) and m.peak_time == 0.0
    assert m.settling_time == pytest.approx(np.log(50), abs=2e-3)
    assert m.rise_time is None and m.overshoot is None


def test_lqr_step_metrics_agree_with_step_info():
    d = lqr(linear.problem4_model())
    r = step(d.closed_loop(all_states=True), T_LQR, title="lqr")
    ours = r.metrics()["x"]
    # python-control computes its own response and final value on the closed loop ss(A-BK, B, C, D)
    info = control.step_info(d.closed_loop()[1, 0], timepts=T_LQR)
    assert ours.rise_time == pytest.approx(info["RiseTime"], abs=1e-12)
    assert ours.settling_time == pytest.approx(info["SettlingTime"], abs=1e-12)
    assert ours.overshoot == pytest.approx(info["Overshoot"], rel=1e-9)
    assert ours.peak == pytest.approx(info["Peak"], rel=1e-9)
    assert ours.peak_time == pytest.approx(info["PeakTime"], abs=1e-12)
    assert ours.steady_state == pytest.approx(info["SteadyStateValue"], rel=1e-9)


def test_unsettled_response_says_so():
    m = response_metrics([0, 1, 2], [0, 1, 4], kind="step", steady_state=None)
    assert m.settling_time is None and "does not settle" in m.note


def test_modes_pbh():
    # x1' = -x1 + u, x2' = 0 (unreached): modes -1 (controllable) and 0 (not)
    sys = control.ss([[-1, 0], [0, 0]], [[1], [0]], [[1, 1]], [[0]])
    ms = modes(sys)
    assert [m.controllable for m in ms] == [True, False]
