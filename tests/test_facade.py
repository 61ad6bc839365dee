"""The one way in: invpend.simulate, invpend.simulate_many and invpend.step at the top of the package."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import invpend
from invpend.design import controllers
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.sim import batch, blocks, loop, settings, stepper


def test_importing_the_package_imports_no_numba():
    """The façade's names are there without importing numba (the engine is imported on first use)."""
    code = "import sys, invpend; print('numba' in sys.modules, callable(invpend.step))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "True"]


def test_the_names_are_the_library_functions():
    assert invpend.simulate is loop.simulate
    assert invpend.simulate_many is batch.simulate_many
    assert invpend.Loop is blocks.Loop
    assert {"simulate", "simulate_many", "step", "Loop"} <= set(invpend.__all__)
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        invpend.nothing  # noqa: B018


def test_one_run_and_many_agree():
    """A run through invpend.simulate and the same run among invpend.simulate_many's."""
    p = invpend.PROBLEM4
    ctrl = controllers.state_feedback(lqr(linear.linearize(p)).K, settings.STATES)
    one = invpend.simulate(invpend.Loop(params=p, controller=ctrl), [0.2, 0, 0, 0], duration=2.0, output_dt=0.1)
    many = invpend.simulate_many(ctrl, np.array([[0.1, 0, 0, 0], [0.2, 0, 0, 0]]), params=p, duration=2.0, n_out=21)
    np.testing.assert_allclose(many.z[1], one.z, rtol=0, atol=1e-12)


def test_step_one_state_or_many():
    """invpend.step: a (4,) state is stepper.step's, (N, 4) states are stepper.step_many's, row for row."""
    rng = np.random.default_rng(2)
    Z = rng.uniform(-1, 1, (5, 4))
    U = rng.uniform(-10, 10, 5)
    many = invpend.step(Z, U, 0.02)
    np.testing.assert_array_equal(many, stepper.step_many(Z, U, 0.02))
    for z, u, row in zip(Z, U, many):
        np.testing.assert_array_equal(invpend.step(z, u, 0.02), stepper.step(z, u, 0.02))
        np.testing.assert_array_equal(invpend.step(z, u, 0.02), row)
    with pytest.raises(invpend.ModelError, match="dt must be > 0"):
        invpend.step(Z[0], 1.0, 0.0)
