"""The swing-up's hand-over force, recorded by the engine where the catching controller takes over."""

from __future__ import annotations

import numpy as np
import pytest

from invpend.app import runner, scenarios


@pytest.fixture(scope="module")
def swing_up():
    return runner.run(scenarios.load("swing-up")).trajectory


def test_the_engine_records_the_catching_lqr_first_force(swing_up):
    """At the hand-over the engine records u = -K [wrapped theta, theta', x, x'] (the LQR's static output on
    the switch state, computed here with numpy from the design's matrix), within the 10 N limit."""
    tr = swing_up
    assert tr.switch_time is not None and tr.switch_force is not None
    z = tr.switch_state
    w = np.r_[np.arctan2(np.sin(z[0]), np.cos(z[0])), z[1:], 0.0]  # [z, r], the reference r = 0
    want = float(np.clip(tr.loop.controller.Dc @ w, -10.0, 10.0))
    assert tr.switch_force == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_the_hand_over_force_is_the_peak_between_two_rows(swing_up):
    """The force jumps at the hand-over, between two output rows: the rows around it are smaller, and
    max_abs_u is the recorded force."""
    tr = swing_up
    after = np.searchsorted(tr.t, tr.switch_time)
    assert tr.t[after - 1] < tr.switch_time < tr.t[after]
    assert abs(tr.u[after]) < abs(tr.switch_force) and np.max(np.abs(tr.u)) < abs(tr.switch_force)
    assert tr.max_abs_u == abs(tr.switch_force)


def test_a_run_without_hand_over_records_none():
    """An LQR without swing-up records no hand-over: max_abs_u is the rows' peak."""
    tr = runner.run(scenarios.load("lqr")).trajectory
    assert tr.switch_time is None and tr.switch_force is None
    assert tr.max_abs_u == float(np.max(np.abs(tr.u)))
