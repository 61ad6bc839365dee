"""The loop analysis the studio, the CLI and the report share (invpend.analysis.loops and .margins), against
python-control."""

from __future__ import annotations

import math

import numpy as np
import pytest

from invpend.analysis import loops, margins

from .conftest import require

control = require("control")


def _lqr_loop():
    from invpend.design.lqr import lqr
    from invpend.models.linear import linearize
    from invpend.params import PRESETS

    plant = linearize(PRESETS["problem4"])
    K = np.asarray(lqr(plant).K)
    return control.ss(plant.A, plant.B, K, 0.0)  # L(s) = K (sI - A)^-1 B, broken at the plant input


def _seed_pid_loop():
    """The page's L(s) of seed 001's angle PID, the controller's integrator state included (not minimal)."""
    from invpend.studio import core

    sc, _ = core.build_scenario(core.Settings(preset="problem4-pid", I=0.014, controller="pid", kp=100, ki=1, kd=30))
    return core.linear_views(sc).loop_gain


def test_lqr_margins_are_python_control_s_and_read_as_a_lower_gain_margin():
    """The LQR loop of the unstable pendulum: python-control's margin (gain 0.483 at 2.03 rad/s, a lower one),
    printed in words and dB as allmargin users read it."""
    L = _lqr_loop()
    gm, pm, wpc, wgc = control.margin(L)
    m = margins.continuous_margins(L)
    assert (m.gain_margin, m.phase_margin_deg) == pytest.approx((gm, pm), rel=1e-9)
    assert (m.phase_crossover, m.gain_crossover) == pytest.approx((wpc, wgc), rel=1e-9)
    assert m.lower and 0.4 < m.gain_margin < 0.5
    db = 20 * math.log10(gm)
    assert m.text().startswith(f"lower gain margin {gm:.3g} ({db:+.3g} dB) at {wpc:.4g} rad/s, phase margin")
    assert margins.gain_margin_text(0.479) == "lower gain margin 0.479 (-6.39 dB)"
    assert margins.gain_margin_text(2.0, 3.0) == "gain margin 2 (+6.02 dB) at 3 rad/s"


def test_a_crossing_at_omega_near_zero_is_not_a_margin():
    """The seed PID's loop: python-control's margin reports 0.98 at ~7e-10 rad/s, the omega -> 0 limit of a loop
    whose L(0) is real (the integrator cancelled by P_pend's zero at s = 0); that is no margin.  L has no other
    phase crossover (Im L keeps one sign on 1e-6..1e6 rad/s), so no gain margin is reported."""
    L = _seed_pid_loop()
    with np.errstate(invalid="ignore"):  # python-control compares NaNs
        gm, _, wpc, _ = control.margin(L)
    assert wpc < 1e-8 and gm == pytest.approx(0.98, abs=0.01)  # the artefact is there in python-control
    m = margins.continuous_margins(L)
    assert math.isinf(m.gain_margin) and math.isnan(m.phase_crossover)
    w = np.logspace(-6, 6, 20001)
    H = loops.frequency_response(L, w)
    assert np.all(H.imag[1:] != 0) and not np.any(np.diff(np.sign(H.imag)))
    assert "no gain margin" in m.text()
    with np.errstate(invalid="ignore"):
        _, pm, _, wgc = control.margin(control.minreal(control.tf(L), verbose=False))
    assert (m.phase_margin_deg, m.gain_crossover) == pytest.approx((pm, wgc), rel=1e-9)


@pytest.mark.parametrize("which", ["lqr", "pid"])
def test_phase_is_python_control_bode_plot_s(which):
    """The phase the page draws is python-control's bode_plot's (wrap_phase False, initial phase within pi of
    -pi): python-control draws."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    L = _lqr_loop() if which == "lqr" else _seed_pid_loop()
    w = np.logspace(-2, 3, 400)
    H = loops.frequency_response(control.ss(L), w)
    ours = np.degrees(loops.unwrapped_phase(H))
    cplt = control.bode_plot(L, w, deg=True)
    ref = cplt.lines[1, 0][0].get_ydata()
    plt.close("all")
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9)
    if which == "lqr":
        assert -360.0 <= ours[0] <= 0.0  # within 180 deg of -180 (-270: the cart integrator adds -90)


def test_the_sweep_prints_its_median_gain_margin_as_a_lower_one():
    """`invpend sweep`'s linear-view line: the median of the LQR loops' gain margins (below 1) in words and dB."""
    from invpend.app.sweep_summary import _median_gain_margin

    assert _median_gain_margin(0.479) == "lower gain margin median 0.479 (-6.39 dB)"
    assert _median_gain_margin(2.0) == "gain margin median 2 (+6.02 dB)"
    assert _median_gain_margin(None) == "gain margin median -"
