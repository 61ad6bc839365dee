"""Linear models against the nonlinear equations, the seeds' closed forms and printed numbers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from invpend import conventions as conv
from invpend.models import linear, transfer
from invpend.models.build import ModelOptions, build, convert
from invpend.models.nonlinear import accelerations, pendulum_energy, state_derivative
from invpend.params import PRESETS, with_pendulum

from .strategies import params as valid_params


def numeric_jacobian(f, x0, h=1e-6):
    """Central differences of f at x0."""
    x0 = np.asarray(x0, dtype=float)
    cols = []
    for i in range(x0.size):
        e = np.zeros_like(x0)
        e[i] = h
        cols.append((f(x0 + e) - f(x0 - e)) / (2 * h))
    return np.column_stack(cols)


def jacobians_in(p, convention, input):
    """A, B of the nonlinear model at upright, by finite differences, in ``convention``."""
    c = conv.get(convention)
    T = c.from_canonical

    def f_z(z):
        return T @ state_derivative(p, T.T @ z, 0.0, input=input)

    def f_u(u):
        return T @ state_derivative(p, np.zeros(4), u[0], input=input)

    return numeric_jacobian(f_z, np.zeros(4)), numeric_jacobian(f_u, np.zeros(1))


@settings(max_examples=60, deadline=None)
@given(
    p=valid_params(),
    convention=st.sampled_from(["problem4", "seed000"]),
    input=st.sampled_from(["force", "acceleration"]),
    pendulum=st.sampled_from(["inertia", "point-mass", "uniform-rod"]),
)
def test_linear_model_is_the_jacobian_of_the_nonlinear_one(p, convention, input, pendulum):
    p = with_pendulum(p, pendulum)
    sys = linear.linearize(p, convention=convention, input=input)
    A_fd, B_fd = jacobians_in(p, convention, input)
    scale = max(1.0, np.max(np.abs(sys.A)))
    np.testing.assert_allclose(sys.A, A_fd, rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(sys.B, B_fd, rtol=1e-6, atol=1e-6 * max(1.0, np.max(np.abs(sys.B))))


@settings(max_examples=60, deadline=None)
@given(p=valid_params(), z=st.lists(st.floats(-3, 3), min_size=4, max_size=4), u=st.floats(-20, 20))
def test_dynamics_are_odd(p, z, u):
    # mirror symmetry: f(-z, -u) = -f(z, u)
    z = np.array(z)
    np.testing.assert_allclose(state_derivative(p, -z, -u), -state_derivative(p, z, u), rtol=1e-12, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(p=valid_params(b_zero=True), theta=st.floats(-3, 3), thd=st.floats(-5, 5), u=st.floats(-10, 10))
def test_nonlinear_equals_seed001_explicit_form(p, theta, thd, u):
    # seed 001, PID section ("另外一种传递函数"), b = 0:
    # x'' = [(I+ml^2)u + ml(I+ml^2) thd^2 sin - m^2 l^2 g sin cos] / [(I+ml^2)(M+m) - m^2 l^2 cos^2]
    # th'' = [ml u cos + m^2 l^2 thd^2 sin cos - (M+m) m g l sin] / [m^2 l^2 cos^2 - (I+ml^2)(M+m)]
    M, m, l, I, g = p.M, p.m, p.l, p.I, p.g
    s, c = np.sin(theta), np.cos(theta)
    J = I + m * l**2
    xdd = (J * u + m * l * J * thd**2 * s - m**2 * l**2 * g * s * c) / (J * (M + m) - m**2 * l**2 * c**2)
    thdd = (m * l * u * c + m**2 * l**2 * thd**2 * s * c - (M + m) * m * g * l * s) / (m**2 * l**2 * c**2 - J * (M + m))
    got_thdd, got_xdd = accelerations(p, theta, thd, 0.0, u)
    # the seed's theta has the same sign as ours: its B row for theta'' is -ml/p
    assert got_xdd == pytest.approx(xdd, rel=1e-10, abs=1e-10)
    assert got_thdd == pytest.approx(thdd, rel=1e-10, abs=1e-10)


def test_pivot_friction_dissipates_energy():
    from scipy.integrate import solve_ivp

    p = PRESETS["problem4"].replace(b=0.0, c=0.01)
    sol = solve_ivp(
        lambda t, z: state_derivative(p, z, 0.0),
        (0, 5),
        [2.5, 0, 0, 0],
        rtol=1e-10,
        atol=1e-10,
        t_eval=np.linspace(0, 5, 51),
    )
    e = pendulum_energy(p, sol.y.T)
    assert np.all(np.diff(e) < 0)


def test_frictionless_free_swing_conserves_energy():
    from scipy.integrate import solve_ivp

    p = PRESETS["problem4"].replace(b=0.0)
    z0 = np.array([2.5, 0.0, 0.0, 0.0])  # a large swing from near hanging
    sol = solve_ivp(
        lambda t, z: state_derivative(p, z, 0.0),
        (0, 10),
        z0,
        rtol=1e-12,
        atol=1e-12,
        method="DOP853",
        dense_output=False,
        t_eval=np.linspace(0, 10, 201),
    )
    e = pendulum_energy(p, sol.y.T)
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-8


def test_default_model_with_b0_gives_problem4s_printed_matrices(seed001):
    # seed 001: with b = 0 the problem4 preset gives the printed A, B to their printed digits
    sys = linear.linearize(PRESETS["problem4"].replace(b=0.0))
    A_ref = np.array(seed001["problem4_A"]["value"])
    B_ref = np.array(seed001["problem4_B"]["value"]).reshape(4, 1)
    half_unit = 0.5 * 10.0 ** -seed001["problem4_A"]["printed_decimals"]
    np.testing.assert_allclose(sys.A, A_ref, rtol=0, atol=half_unit)
    np.testing.assert_allclose(sys.B, B_ref, rtol=0, atol=half_unit)
    assert sys.state_labels == ["theta", "theta_dot", "x", "x_dot"]
    assert sys.output_labels == ["theta", "x"]


def test_point_mass_is_seed001_rod_formulas():
    # seed 001, 倒立摆杆质量模型 (I = 0): A21 = (M+m)g/(Ml), A41 = -mg/M, B2 = -1/(Ml), B4 = 1/M
    p = PRESETS["problem4"].replace(b=0.0)
    sys = linear.linearize(with_pendulum(p, "point-mass"))
    M, m, l, g = p.M, p.m, p.l, p.g
    assert sys.A[1, 0] == pytest.approx((M + m) * g / (M * l), rel=1e-12)
    assert sys.A[3, 0] == pytest.approx(-m * g / M, rel=1e-12)
    assert sys.B[1, 0] == pytest.approx(-1 / (M * l), rel=1e-12)
    assert sys.B[3, 0] == pytest.approx(1 / M, rel=1e-12)


def test_seed000_eq10_closed_form():
    # seed 000 eq. 9/10: state [x, x', phi, phi'], Delta = I(M+m) + M m l^2
    p = PRESETS["problem4"]
    M, m, b, l, I, g = p.M, p.m, p.b, p.l, p.I, p.g
    D = I * (M + m) + M * m * l**2
    A = np.array(
        [
            [0, 1, 0, 0],
            [0, -(b * I + b * m * l**2) / D, m**2 * g * l**2 / D, 0],
            [0, 0, 0, 1],
            [0, -m * l * b / D, m * g * (M + m) * l / D, 0],
        ]
    )
    B = np.array([[0], [(I + m * l**2) / D], [0], [m * l / D]])
    sys = linear.linearize(p, convention="seed000")
    np.testing.assert_allclose(sys.A, A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sys.B, B, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(sys.C, [[1, 0, 0, 0], [0, 0, 1, 0]])


def test_seed000_eq13_uniform_rod_acceleration_input():
    # seed 000 eq. 13: A = [[0,1,0,0],[0,0,0,0],[0,0,0,1],[0,0,3g/(4l),0]], B = [0, 1, 0, 3/(4l)]
    p = with_pendulum(PRESETS["problem4"], "uniform-rod")
    sys = linear.linearize(p, convention="seed000", input="acceleration")
    g, l = p.g, p.l
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 3 * g / (4 * l), 0]])
    np.testing.assert_allclose(sys.A, A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sys.B.ravel(), [0, 1, 0, 3 / (4 * l)], rtol=1e-12)
    assert sys.input_labels == ["a"]


@settings(max_examples=30, deadline=None)
@given(z=st.lists(st.floats(-10, 10), min_size=4, max_size=4))
def test_state_converters_round_trip(z):
    z = np.array(z)
    there = conv.convert_state(z, conv.PROBLEM4, conv.SEED000)
    np.testing.assert_array_equal(conv.convert_state(there, conv.SEED000, conv.PROBLEM4), z)
    # phi = -theta, x unchanged
    assert there[0] == z[2] and there[2] == -z[0] and there[3] == -z[1]


@settings(max_examples=30, deadline=None)
@given(p=valid_params())
def test_model_converter_round_trips_and_agrees(p):
    a = linear.linearize(p, convention="problem4")
    b = linear.linearize(p, convention="seed000")
    ab = convert(a, "seed000")
    np.testing.assert_allclose(ab.A, b.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ab.B, b.B, rtol=1e-12, atol=1e-12)
    back = convert(ab, "problem4")
    np.testing.assert_allclose(back.A, a.A, rtol=1e-12, atol=1e-12)


# ---- transfer functions ---------------------------------------------------


def normalized(num, den):
    num, den = np.asarray(num, float), np.asarray(den, float)
    return num / den[0], den / den[0]


def assert_tf(tf, num, den, rtol):
    got_num, got_den = normalized(*transfer.polys(tf))
    want_num, want_den = normalized(num, den)
    assert got_den.size == want_den.size and got_num.size == want_num.size
    scale = np.max(np.abs(want_den))
    np.testing.assert_allclose(got_den, want_den, rtol=rtol, atol=rtol * scale * 1e-6)
    np.testing.assert_allclose(got_num, want_num, rtol=rtol, atol=rtol * np.max(np.abs(want_num)) * 1e-6)


@settings(max_examples=30, deadline=None)
@given(p=valid_params())
def test_transfer_functions_are_seed000_eq8(p):
    # seed 000 eq. 8 (phi = -theta): phi/F = m l s^2 / den4, X/F = ((I+ml^2) s^2 - mgl) / den4,
    # den4 = [(I+ml^2)(M+m) - m^2 l^2] s^4 + b(I+ml^2) s^3 - (M+m) m g l s^2 - b m g l s
    p = p.replace(c=0.0)  # the seeds have no pivot friction
    M, m, b, l, I, g = p.M, p.m, p.b, p.l, p.I, p.g
    J = I + m * l**2
    den4 = [J * (M + m) - m**2 * l**2, b * J, -(M + m) * m * g * l, -b * m * g * l, 0.0]
    sys = linear.linearize(p, convention="seed000")
    chans = {c.key: c for c in transfer.channels(sys)}
    assert_tf(chans["phi/F"].unreduced, [m * l, 0, 0], den4, 1e-7)
    assert_tf(chans["x/F"].unreduced, [J, 0, -m * g * l], den4, 1e-7)
    theta = {c.key: c for c in transfer.channels(linear.linearize(p))}["theta/F"]
    assert_tf(theta.unreduced, [-m * l, 0, 0], den4, 1e-7)
    if b > 1e-6:
        # minimal: the common s cancels, leaving seed 001's P_pend form m l s / den3
        assert_tf(chans["phi/F"].minimal, [m * l, 0], den4[:-1], 1e-7)


def test_acceleration_input_is_seed000_eq7():
    # seed 000 eq. 7: phi/A = m l / ((I + m l^2) s^2 - m g l)
    p = PRESETS["problem4"]
    sys = linear.linearize(p, convention="seed000", input="acceleration")
    chans = {c.key: c for c in transfer.channels(sys)}
    m, l, g = p.m, p.l, p.g
    assert_tf(chans["phi/a"].minimal, [m * l], [p.I + m * l**2, 0, -m * g * l], 1e-9)
    assert_tf(chans["x/a"].minimal, [1.0], [1.0, 0.0, 0.0], 1e-9)


def test_frictionless_minimal_form_cancels_s_squared():
    sys = linear.linearize(PRESETS["problem4"].replace(b=0.0))
    theta = transfer.channels(sys)[0]
    assert theta.key == "theta/F"
    num, den = transfer.polys(theta.minimal)
    assert len(den) == 3 and len(num) == 1  # -ml/Delta / (s^2 - (M+m)mgl/Delta)


def test_pid_presets_p_cart_is_the_seeds_printed_one(seed001):
    # seed 001, PID section: P_cart printed to 4 significant digits
    sys = linear.linearize(PRESETS["problem4-pid"])
    x = {c.key: c for c in transfer.channels(sys)}["x/F"]
    ref = seed001["P_cart"]
    assert_tf(x.minimal, ref["num"], ref["den"], 1.5e-3)


def test_printed_p_pend_has_the_wrong_denominator(seed001):
    # The printed P_pend (num 1.716e-5 s over P_cart's quartic) is NOT phi/F: it lacks a factor s.
    sys = linear.linearize(PRESETS["problem4-pid"], convention="seed000")
    phi = {c.key: c for c in transfer.channels(sys)}["phi/F"].minimal
    ref = seed001["P_pend_printed"]
    got_num, got_den = normalized(*transfer.polys(phi))
    want_num, want_den = normalized(ref["num"], ref["den"])
    assert got_den.size == want_den.size - 1  # the code's P_pend is cubic
    # printed = phi/F divided by s: numerator leading coefficients agree, degree does not
    np.testing.assert_allclose(got_num[0], want_num[0], rtol=1.5e-3)
    np.testing.assert_allclose(np.polymul(got_den, [1, 0]), want_den, rtol=1.5e-3, atol=1e-9)


def test_structure_of_problem4():
    sys = linear.problem4_model()
    from invpend.analysis import structure

    s = structure(sys)
    assert s.controllable and s.observable
    assert s.stability == "unstable"
    # closed form: poles 0, 0, +-sqrt(41.63)
    np.testing.assert_allclose(np.sort(s.poles.real), [-np.sqrt(41.63), 0, 0, np.sqrt(41.63)], atol=1e-7)


def test_build_from_options_and_files(tmp_path):
    m = build(ModelOptions(matrices="problem4"))
    np.testing.assert_array_equal(m.sys.A, linear.PROBLEM4_A)
    f = tmp_path / "m.toml"
    f.write_text('A = [[0, 1], [2, 0]]\nB = [[0], [1]]\nC = [[1, 0]]\nstates = ["q", "qd"]\n')
    m = build(ModelOptions(matrices=str(f)))
    assert m.sys.state_labels == ["q", "qd"] and m.sys.output_labels == ["q"]
    np.testing.assert_array_equal(m.sys.D, [[0.0]])
    s000 = build(ModelOptions(matrices="problem4", convention="seed000")).sys
    assert s000.state_labels == ["x", "x_dot", "phi", "phi_dot"]
    assert s000.B[3, 0] == pytest.approx(2.7584)


@settings(max_examples=50, deadline=None)
@given(p=valid_params(), th=st.floats(-3, 3), thd=st.floats(-5, 5), xd=st.floats(-2, 2), a=st.floats(-10, 10))
def test_force_for_cart_acceleration_inverts_the_dynamics(p, th, thd, xd, a):
    from invpend.models.nonlinear import accelerations, force_for_cart_acceleration_core

    F = force_for_cart_acceleration_core(p.M, p.m, p.b, p.l, p.I, p.g, p.c, th, thd, xd, a)
    _, xdd = accelerations(p, th, thd, xd, F)
    assert abs(float(xdd) - a) <= 1e-9 * max(1.0, abs(a))
