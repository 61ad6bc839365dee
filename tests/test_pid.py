import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from invpend import DesignError
from invpend.analysis import is_hurwitz
from invpend.design.pid import (
    PID,
    DoublePIDGains,
    angle_pid,
    double_pid,
    impulse_final_value,
    tune_cart_gains,
)
from invpend.models import linear, transfer
from invpend.params import PRESETS

from .strategies import params as valid_params


def normalized(tf_or_num, den=None):
    num, den = transfer.polys(tf_or_num) if den is None else (np.asarray(tf_or_num, float), np.asarray(den, float))
    return num / den[0], den / den[0]


def assert_matches_printed(tf, ref, digits):
    """Equal up to a common scale, to the printed significant digits."""
    num, den = normalized(tf)
    rnum, rden = normalized(ref["num"], ref["den"])
    assert num.size == rnum.size and den.size == rden.size
    rtol = 1.5 * 10.0 ** (1 - digits)
    for got, want in ((num, rnum), (den, rden)):
        for g, w in zip(got, want):
            if w == 0.0:
                assert abs(g) < 1e-9 * np.max(np.abs(want))
            else:
                assert g == pytest.approx(w, rel=rtol)


@pytest.fixture(scope="module")
def seed_pid():
    return angle_pid(linear.linearize(PRESETS["problem4-pid"]), PID(100, 1, 30))


def test_pid_tf():
    # C(s) = Kp + Ki/s + Kd s = (Kd s^2 + Kp s + Ki)/s
    num, den = transfer.polys(PID(100, 1, 30).tf())
    np.testing.assert_array_equal(num, [30, 100, 1])
    np.testing.assert_array_equal(den, [1, 0])
    c = PID(2, 3, 4, tau=0.5).tf()
    s = 1.7j
    assert complex(c(s)) == pytest.approx(2 + 3 / s + 4 * s / (0.5 * s + 1))


def test_p_cart_t1_t2_are_the_seeds_printed_ones(seed_pid, seed001):
    # seed 001, PID section: P_cart, T1, T2 as printed (unreduced, 4 significant digits)
    assert_matches_printed(seed_pid.P_cart, seed001["P_cart"], 4)
    assert_matches_printed(seed_pid.T1, seed001["T1"], 4)
    assert_matches_printed(seed_pid.T2, seed001["T2"], 4)


def test_p_pend_has_the_seeds_positive_sign(seed_pid):
    # the seed's code: P_pend = (mPend*L*s/q)/(s^3 + ...), positive numerator (phi = -theta)
    num, den = transfer.polys(seed_pid.P_pend)
    p = PRESETS["problem4-pid"]
    assert num[0] / den[0] == pytest.approx(p.m * p.l / p.delta, rel=1e-10)
    assert "phi = -theta" in seed_pid.note


def test_same_result_in_either_convention(seed_pid):
    other = angle_pid(linear.linearize(PRESETS["problem4-pid"], convention="seed000"))
    for a, b in ((other.T1, seed_pid.T1), (other.T2, seed_pid.T2)):
        for x, y in zip(normalized(a), normalized(b)):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12)


def test_verdicts(seed_pid):
    assert seed_pid.T1_stability == "stable"
    assert seed_pid.T2_stability == "marginally stable"
    assert np.min(np.abs(seed_pid.T2_poles)) < 1e-9
    assert "stable" in seed_pid.verdicts()["T1"]
    assert seed_pid.verdicts()["T2"].startswith("not asymptotically stable")


def test_t1_t2_minimal_closed_forms(seed_pid):
    # P_pend = n s / d3 (monic cubic d3), C = (Kd s^2 + Kp s + Ki)/s:
    # T1 = n s^2 / (s d3 + n s (Kd s^2 + Kp s + Ki)) = n s / (d3 + n (Kd s^2 + Kp s + Ki))
    p = PRESETS["problem4-pid"]
    M, m, b, l, I, g = p.M, p.m, p.b, p.l, p.I, p.g
    q = p.delta
    J = I + m * l**2
    n = m * l / q
    d3 = np.array([1, b * J / q, -(M + m) * m * g * l / q, -b * m * g * l / q])
    den = d3 + np.array([0.0, n * 30.0, n * 100.0, n * 1.0])
    num, got_den = normalized(seed_pid.T1_min)
    np.testing.assert_allclose(got_den, den, rtol=1e-9)
    np.testing.assert_allclose(num, [n, 0.0], rtol=1e-9, atol=1e-12)


def test_t2_impulse_final_offset_closed_form(seed_pid):
    # final-value theorem on T2 = Nc / (s * (d3 + n(Kd s^2 + Kp s + Ki)/s ...)): x(inf) = -g / (Ki - b g)
    p = PRESETS["problem4-pid"]
    assert impulse_final_value(seed_pid.T2_min) == pytest.approx(-p.g / (1.0 - p.b * p.g), rel=1e-9)


def test_t2_impulse_response_creeps_towards_the_offset(seed_pid):
    import control

    t = np.linspace(0, 60000, 60001)
    r = control.impulse_response(control.ss(seed_pid.T2_min), timepts=t)
    assert r.outputs[-1] == pytest.approx(impulse_final_value(seed_pid.T2_min), rel=1e-4)


def test_a_pole_next_to_a_zero_is_not_cancelled():
    # T1's constant term is n Ki - b m g l / q: Ki just below b g leaves a real pole at about +1e-8
    p = PRESETS["problem4-pid"]
    r = angle_pid(linear.linearize(p), PID(100, p.b * p.g - 1e-6, 30))
    assert r.T1_stability == "unstable"
    # small root of s^3 + a2 s^2 + a1 s + a0 is about -a0/a1, a0 = -n 1e-6, a1 = n Kp - (M+m) m g l / q
    n = p.m * p.l / p.delta
    a1 = n * 100 - (p.M + p.m) * p.m * p.g * p.l / p.delta
    assert np.max(r.T1_poles.real) == pytest.approx(n * 1e-6 / a1, rel=1e-3)
    assert "drifts" not in r.verdicts()["T2"]  # unstable, not the marginal explanation


def test_hidden_integrator_pole_is_explained(seed_pid):
    assert "hidden pole at s = 0" in seed_pid.verdicts()["T1"]


def test_bad_gains():
    with pytest.raises(DesignError, match="kp"):
        PID(float("nan"), 1, 1)
    with pytest.raises(DesignError, match="tau"):
        PID(1, 1, 1, tau=-1)


def test_pid_needs_an_angle_output():
    sys = linear.from_matrices([[0.0]], [[1.0]], [[1.0]], outputs=["y"])
    with pytest.raises(DesignError, match="output named phi or theta"):
        angle_pid(sys)


# ---- double PID ------------------------------------------------------------


@pytest.mark.parametrize("preset", ["problem4", "problem4-pid"])
def test_default_double_pid_stabilises_angle_and_position(preset):
    plant = linear.linearize(PRESETS[preset])
    d = double_pid(plant)
    assert d.stability == "stable"
    assert is_hurwitz(d.reachable_poles)
    # exactly one hidden mode, at 0, living in the integrators only
    assert len(d.hidden_modes) == 1 and abs(d.hidden_modes[0].pole) < 1e-9
    assert not d.hidden_mode_in_plant()


@pytest.mark.parametrize("c", [0.0, 0.05])
def test_hidden_mode_is_the_pendulum_conservation_law(c):
    # left null vector of A_cl: m l x' + J theta' + c theta - m g l int(theta) = const  (phi = -theta)
    p = PRESETS["problem4-pid"].replace(c=c)
    d = double_pid(linear.linearize(p))
    A = np.asarray(d.closed_loop.A)
    names = d.closed_loop.state_labels
    w = np.zeros(len(names))
    w[names.index("x_dot")] = p.m * p.l
    w[names.index("theta_dot")] = p.pivot_inertia
    w[names.index("int_phi")] = p.m * p.g * p.l  # int(phi) = -int(theta)
    w[names.index("theta")] = p.c
    assert np.max(np.abs(w @ A)) < 1e-10 * np.max(np.abs(w)) * np.max(np.abs(A))


def test_double_pid_tracks_the_cart_reference():
    import control

    d = double_pid(linear.linearize(PRESETS["problem4-pid"]))
    r = control.step_response(d.closed_loop[:, 0], timepts=np.linspace(0, 40, 4001))
    y = np.squeeze(r.outputs)
    assert y[1, -1] == pytest.approx(1.0, abs=1e-4)  # x -> r
    assert abs(y[0, -1]) < 1e-5  # upright
    assert np.min(y[1]) < 0  # non-minimum phase: the cart first moves away


def test_derivative_filter_versions_are_close_to_the_ideal():
    plant = linear.linearize(PRESETS["problem4-pid"])
    ideal = double_pid(plant)
    filt = double_pid(plant, DoublePIDGains(PID(100, 1, 30, tau=1e-4), PID(-10.5, -3.5, -13.5, tau=1e-4)))
    assert filt.stability == "stable"
    slow_ideal = np.sort(ideal.reachable_poles.real)[-1]
    slow_filt = np.sort(filt.reachable_poles.real)[-1]
    assert slow_filt == pytest.approx(slow_ideal, rel=1e-2)


def test_tuner_finds_stabilising_gains():
    plants = [linear.linearize(PRESETS[p]) for p in ("problem4", "problem4-pid")]
    g = tune_cart_gains(plants)
    for plant in plants:
        assert double_pid(plant, DoublePIDGains(cart=g)).stability == "stable"


@settings(max_examples=20, deadline=None)
@given(p=valid_params(), scale=st.floats(0.5, 2.0))
def test_double_pid_poles_are_independent_of_convention(p, scale):
    g = DoublePIDGains(cart=PID(-10.5 * scale, -3.5, -13.5))
    a = double_pid(linear.linearize(p), g).poles
    b = double_pid(linear.linearize(p, convention="seed000"), g).poles
    np.testing.assert_allclose(np.sort_complex(a), np.sort_complex(b), rtol=1e-7, atol=1e-7)
