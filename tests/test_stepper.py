"""The plant stepper against independent integrators and the engine's own closed loop."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from invpend import ModelError
from invpend.design.controllers import none
from invpend.models.nonlinear import state_derivative
from invpend.params import PRESETS
from invpend.sim import engine, stepper
from invpend.sim.blocks import Disturbance, Loop
from invpend.sim.loop import simulate
from invpend.sim.settings import STATES
from invpend.sim.stepper import step, step_many

from .strategies import params as valid_params

P4 = PRESETS["problem4"]


def _dop853(p, z, u, dt, input="force"):
    sol = solve_ivp(
        lambda t, y: state_derivative(p, y, u, input=input), (0, dt), z, method="DOP853", rtol=1e-13, atol=1e-14
    )
    return sol.y[:, -1]


@settings(max_examples=40, deadline=None)
@given(
    p=valid_params(),
    z=st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    u=st.floats(-20, 20),
    dt=st.floats(1e-3, 0.1),
)
def test_step_equals_dop853(p, z, u, dt):
    np.testing.assert_allclose(step(z, u, dt, p), _dop853(p, np.array(z), u, dt), rtol=1e-7, atol=1e-9)


def test_acceleration_input():
    z = np.array([0.3, -0.5, 0.1, 0.2])
    np.testing.assert_allclose(
        step(z, 1.5, 0.05, P4, input="acceleration"), _dop853(P4, z, 1.5, 0.05, "acceleration"), rtol=1e-8, atol=1e-10
    )


def test_step_many_is_step_row_by_row_with_per_plant_parameters():
    rng = np.random.default_rng(3)
    Z = rng.uniform(-1, 1, (64, 4))
    U = rng.uniform(-5, 5, 64)
    P = np.array([[P4.M * s, P4.m, P4.b, P4.l, P4.I, P4.g, P4.c] for s in rng.uniform(0.8, 1.2, 64)])
    Z1 = step_many(Z, U, 0.02, P)
    for r in range(64):
        p = P4.replace(M=P[r, 0])
        np.testing.assert_array_equal(Z1[r], step(Z[r], U[r], 0.02, p))
    # in place
    Zc = Z.copy()
    step_many(Zc, U, 0.02, P, out=Zc)
    np.testing.assert_array_equal(Zc, Z1)


def test_held_force_sequence_equals_the_engine():
    """Stepping a held-force sequence is the engine's open loop with that force as a series input."""
    rng = np.random.default_rng(7)
    dt, n = 0.02, 100
    forces = rng.uniform(-3, 3, n)
    z = np.array([np.pi - 0.1, 0.0, 0.0, 0.0])
    zs = [z]
    for u in forces:
        zs.append(step(zs[-1], u, dt, P4))
    times = tuple(float(k * dt) for k in range(n))
    loop = Loop(
        params=P4,
        controller=none(STATES),
        disturbances=(Disturbance("series", times=times, values=tuple(float(f) for f in forces)),),
        theta_limit=float("inf"),
    )
    tr = simulate(loop, z, duration=n * dt, output_dt=dt)
    np.testing.assert_allclose(np.array(zs), tr.z, rtol=0, atol=1e-9)


def test_bad_arguments_are_one_line_errors():
    with pytest.raises(ModelError, match="dt must be > 0"):
        step([0, 0, 0, 0], 0.0, 0.0)
    with pytest.raises(ModelError, match="4 entries"):
        step([0, 0, 0], 0.0, 0.01)
    with pytest.raises(ModelError, match=r"shape \(3, 7\)"):
        step_many(np.zeros((3, 4)), np.zeros(3), 0.01, np.zeros((2, 7)))
    with pytest.raises(ModelError, match="input must be"):
        step([0, 0, 0, 0], 0.0, 0.01, input="voltage")


def test_a_sliver_left_of_the_period_is_stepped_not_an_underflow(monkeypatch):
    """scipy's step control tests the step it proposes against the smallest step, not the step
    cut to the end of the interval: a first step proposed 4 ulp short of ``dt`` leaves a sliver
    below the smallest step, which is taken as one more step (the state finite), not reported as
    a step size underflow (NaN).  The step-size control run as Python (``advance.py_func``) on
    stand-ins: that first step size, and error-free steps of y' = 1."""
    dt = 0.02
    h0 = dt - 4 * np.spacing(dt)
    sizes = []

    def dp_step(f, args, y, K, h, y_new, y_tmp, err, rtol, atol):
        sizes.append(h)
        y_new[:] = y + h
        return 0.0

    monkeypatch.setattr(stepper, "held_input_rhs", lambda y, out, args: None)
    monkeypatch.setattr(stepper, "initial_step", lambda *args: h0)
    monkeypatch.setattr(stepper, "dp_step", dp_step)
    monkeypatch.setattr(stepper, "grow", engine.grow.py_func)
    par = np.array([P4.M, P4.m, P4.b, P4.l, P4.I, P4.g, P4.c])
    out = np.empty(4)
    K, y_tmp = np.zeros((stepper.N_STAGES + 1, 4)), np.empty(4)
    steps = stepper.advance.py_func(par, np.zeros(4), 0.0, dt, True, 1e-10, 1e-12, K, y_tmp, out)
    assert steps == 2 and sizes == [h0, dt - h0]
    assert sizes[1] < engine.H_MIN_REL * max(1.0, dt)  # the case occurs: shorter than the smallest step
    np.testing.assert_allclose(out, dt, rtol=1e-15)
