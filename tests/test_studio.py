"""invpend studio: the computations behind the page, and the page itself in a real browser.

The browser tests start ``invpend studio`` on 127.0.0.1 (a free port), drive
Debian's chromium through Playwright, and compare what the page shows with
the CLI (``invpend lqr``, ``invpend pid``, ``invpend simulate``,
``invpend export-gains``) for the same inputs.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from .conftest import require

require("panel")
require("tomli_w")

from invpend import cli  # noqa: E402
from invpend.analysis import loops  # noqa: E402
from invpend.extras import install_command  # noqa: E402
from invpend.studio import core  # noqa: E402

from .conftest import CHROMIUM_FLAGS  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = CHROMIUM_FLAGS


def _poles(pairs) -> list[complex]:
    """[re, im] pairs (the CLI's JSON) as complex numbers."""
    return [complex(re, im) for re, im in pairs]


def run_cli(*args: str) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli.main(list(args))
    return code, out.getvalue()


# ----------------------------------------------------------------------------
# without a browser


def test_lqr_page_design_is_the_cli_design():
    s = core.Settings(q1=1.0, q3=0.5, log_r=-1.0)
    sc, _ = core.build_scenario(s)
    v = core.linear_views(sc)
    q = ",".join(repr(x) for x in s.q_diag)
    code, text = run_cli("lqr", "--q-diag", q, "--r", repr(s.r), "--json")
    ref = json.loads(text)
    assert code == 0
    np.testing.assert_allclose(v.design["K"], ref["K"][0], rtol=1e-10)
    ours = np.sort_complex(v.closed_loop_poles)
    np.testing.assert_allclose(ours, np.sort_complex(_poles(ref["closed_loop_poles"])), rtol=1e-9)


def test_lqr_loop_gain_obeys_the_return_difference_inequality():
    """Kalman's inequality |1 + L(jw)| >= 1 for LQR with the loop broken at the plant input
    (R scalar): an independent property, so a wrong L (sign, states) fails it."""
    sc, _ = core.build_scenario(core.Settings(q1=1.3, q2=-0.7, q3=0.4, q4=0.2, log_r=-0.5))
    v = core.linear_views(sc)
    w, mag, ph = v.bode
    H = mag * np.exp(1j * ph)
    assert np.min(np.abs(1 + H)) >= 1 - 1e-9
    assert v.margins.phase_margin_deg >= 60 - 1e-6  # LQR's guaranteed phase margin


def test_pid_loop_gain_is_C_times_P_pend():
    """L(s) of the page for the angle PID equals C(s) P_pend(s) built by design.pid (u = -C phi)."""
    from invpend.design.pid import PID, angle_pid
    from invpend.models.linear import linearize
    from invpend.params import PRESETS

    s = core.Settings(preset="problem4-pid", I=0.014, controller="pid", kp=80, ki=2, kd=20, tau=0.01)
    sc, _ = core.build_scenario(s)
    v = core.linear_views(sc)
    res = angle_pid(linearize(PRESETS["problem4-pid"]), PID(80, 2, 20, 0.01))
    ref = (res.pid.tf() * res.P_pend)(1j * v.bode[0])
    H = v.bode[1] * np.exp(1j * v.bode[2])
    np.testing.assert_allclose(H, np.asarray(ref).reshape(-1), rtol=1e-8)


def test_frequency_response_equals_python_control():
    sc, _ = core.build_scenario(core.Settings(controller="double-pid", preset="problem4-pid", I=0.014))
    L = core.linear_views(sc).loop_gain
    ref = np.asarray(L.frequency_response(core.OMEGA).complex).reshape(-1)
    np.testing.assert_allclose(loops.frequency_response(L, core.OMEGA), ref, rtol=1e-10)


def test_root_locus_equals_python_control():
    import control

    sc, _ = core.build_scenario(core.Settings(preset="problem4-pid", I=0.014, controller="pid"))
    L = core.linear_views(sc).loop_gain
    gains = np.array([0.0, 0.01, 0.3, 1.0, 7.0])
    _, ours = loops.root_locus(L, gains)
    ref = control.root_locus_map(L, gains=gains).loci
    for a, b in zip(ours, ref):
        b = b[np.isfinite(b)]
        for p in b:  # every python-control root is one of ours (ours also lists L's uncontrollable modes)
            assert np.min(np.abs(a - p)) <= 1e-6 * max(1.0, abs(p))


@pytest.mark.parametrize(
    "settings",
    [
        core.Settings(q1=1.0, log_r=-1.0),
        core.Settings(observer="kalman"),
        core.Settings(preset="problem4-pid", I=0.014, controller="pid", kp=80, ki=2, kd=20, tau=0.01),
        core.Settings(preset="problem4-pid", I=0.014, controller="double-pid"),
    ],
    ids=["lqr", "lqg", "pid", "double-pid"],
)
def test_linear_responses_equal_the_library_s(settings):
    """The page's fast step and impulse responses (doubling of the ZOH transition matrix) equal
    invpend.analysis.responses (python-control's step_response / impulse_response), final values included."""
    from invpend.analysis import responses
    from invpend.design import controllers

    sc, _ = core.build_scenario(settings)
    plant = core._design_plant(sc)
    rows = {"theta": np.array([1.0, 0, 0, 0]), "x": np.array([0, 0, 1.0, 0])}
    cl = controllers.close_loop(plant, sc.loop.controller, outputs=rows)[:2, :]
    for kind, fn, inp in (("step", responses.step, 0), ("impulse", responses.impulse, 1)):
        ours = core.lti_response(cl, core.T_LINEAR, kind=kind, input=inp, title="")
        ref = fn(cl, core.T_LINEAR, title="", input=inp)
        for name in ("theta", "x"):
            scale = max(1.0, float(np.max(np.abs(ref.signals[name]))))
            np.testing.assert_allclose(ours.signals[name], ref.signals[name], rtol=0, atol=1e-10 * scale)
            if ref.final_values[name] is None:
                assert ours.final_values[name] is None
            else:
                assert ours.final_values[name] == pytest.approx(ref.final_values[name], rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("delay", [False, True])
@pytest.mark.parametrize(
    "settings",
    [
        core.Settings(ts=0.02),
        core.Settings(ts=0.01, discrete=True, observer="kalman"),
        core.Settings(preset="problem4-pid", I=0.014, controller="pid", kp=80, ki=2, kd=20, tau=0.01, ts=0.005),
    ],
    ids=["emulated-lqr", "digital-lqg", "pid"],
)
def test_sampled_loop_gain_is_python_control_s(settings, delay):
    """L(e^{j w Ts}) of a sampled loop equals python-control's frequency response of the same discrete loop
    built independently: c2d of the plant (ZOH), the controller's discrete matrices, z^-1 for the delay,
    L = -C(z) P(z) through python-control's own interconnection; its margins are control.margin's of that
    system, and 1 + L = 0 gives the loop's z-plane poles."""
    import control

    sc, _ = core.build_scenario(settings.replace(delay=delay))
    Ts = sc.loop.sample_time
    v = core.linear_views(sc)
    P = control.c2d(core._design_plant(sc), Ts, method="zoh")  # outputs: the measured rows; use the full state
    Pz = control.ss(P.A, P.B, np.eye(4), np.zeros((4, 1)), dt=Ts)
    Ad, Bd, Cd, Dd = sc.loop.controller.discretize(Ts)
    n = 4
    if Ad.shape[0]:
        Cz = control.ss(Ad, Bd[:, :n], Cd.reshape(1, -1), Dd[:n].reshape(1, -1), dt=Ts)
    else:
        Cz = control.ss([], [], [], Dd[:n].reshape(1, -1), dt=Ts)
    Lref = -(Cz * Pz)
    if delay:
        Lref = Lref * control.tf([1], [1, 0], dt=Ts)
    w = v.bode[0]
    assert w[-1] < np.pi / Ts
    ref = np.asarray(Lref.frequency_response(w).complex).reshape(-1)
    H = v.bode[1] * np.exp(1j * v.bode[2])
    np.testing.assert_allclose(H, ref, rtol=1e-9, atol=1e-12)
    # the margins, checked on the independent system at the crossovers found: |L| = 1 at the gain crossover,
    # phase -180 deg at the phase crossover
    m = v.margins.as_dict()
    at = lambda w0: complex(np.asarray(Lref.frequency_response([w0]).complex).reshape(-1)[0])  # noqa: E731
    if np.isfinite(m["gain_crossover"]):
        Lg = at(m["gain_crossover"])
        assert abs(Lg) == pytest.approx(1.0, abs=1e-6)
        assert (np.degrees(np.angle(Lg)) - m["phase_margin_deg"]) % 360 == pytest.approx(180, abs=1e-6)
    if np.isfinite(m["phase_crossover"]):
        Lp = at(m["phase_crossover"])
        assert abs(Lp.imag) <= 1e-6 * abs(Lp) and Lp.real < 0
        assert m["gain_margin"] == pytest.approx(1 / abs(Lp), rel=1e-6)
    if np.isfinite(m["gain_margin"]):  # the loop with gain gm has a pole on the unit circle at e^{j wpc Ts}
        A, B, C = (np.asarray(M) for M in (v.loop_gain.A, v.loop_gain.B, v.loop_gain.C))
        ev = np.linalg.eigvals(A - m["gain_margin"] * B @ C)
        assert np.min(np.abs(ev - np.exp(1j * m["phase_crossover"] * Ts))) <= 1e-6
    closed = control.feedback(Lref, 1)  # u = -L u: the roots of 1 + L
    for p in np.asarray(closed.poles()):
        assert np.min(np.abs(v.closed_loop_poles - p)) <= 1e-6


@pytest.mark.parametrize("delay", [False, True])
def test_sampled_loop_poles_are_the_library_s(delay):
    """The page's z-plane poles of the emulated LQR at Ts: spectral radius equal to design.digital.sampled_radius,
    and the verdict flips between 150 and 151 ms (55 and 56 ms with a delay; README: 150.3 ms, 55.6 ms)."""
    from invpend.design.digital import sampled_radius
    from invpend.design.lqr import lqr
    from invpend.models.linear import linearize
    from invpend.params import PRESETS

    plant = linearize(PRESETS["problem4"])
    K = lqr(plant).K
    for ts in (0.01, 0.05):
        sc, _ = core.build_scenario(core.Settings(ts=ts, delay=delay))
        v = core.linear_views(sc)
        assert np.max(np.abs(v.closed_loop_poles)) == pytest.approx(sampled_radius(plant, K, ts, delay=delay), rel=1e-9)
    lo, hi = (0.055, 0.056) if delay else (0.150, 0.151)
    assert not core.linear_views(core.build_scenario(core.Settings(ts=lo, delay=delay))[0]).unstable
    assert core.linear_views(core.build_scenario(core.Settings(ts=hi, delay=delay))[0]).unstable


def test_acceleration_input_design_is_the_cli_design():
    sc, _ = core.build_scenario(core.Settings(input="acceleration", pendulum="uniform-rod", q2=1.0))
    v = core.linear_views(sc)
    code, text = run_cli(
        "lqr", "--input", "acceleration", "--pendulum", "uniform-rod", "--q-diag", "1,10,1,1", "--json"
    )
    np.testing.assert_allclose(v.design["K"], json.loads(text)["K"][0], rtol=1e-10)


def test_pid_verdicts_are_the_cli_verdicts():
    s = core.Settings(preset="problem4-pid", I=0.014, controller="pid", kp=100, ki=1, kd=30)
    sc, _ = core.build_scenario(s)
    v = core.linear_views(sc)
    code, text = run_cli("pid", "--kp", "100", "--ki", "1", "--kd", "30", "--json")
    ref = json.loads(text)
    assert v.verdicts["T1"] == ref["verdicts"]["T1"]
    assert v.verdicts["T2"].startswith(ref["verdicts"]["T2"])
    assert f"x = {ref['T2_impulse_final_offset_m']:.4g} m" in v.verdicts["T2"]  # -490 m (README)
    assert "-490 m" in v.verdicts["T2"]


def test_double_pid_names_its_hidden_pole():
    sc, _ = core.build_scenario(core.Settings(preset="problem4-pid", I=0.014, controller="double-pid"))
    v = core.linear_views(sc)
    assert v.verdicts["closed loop"].endswith(": stable")
    assert "hidden pole" in v.verdicts and "never moves theta or x" in v.verdicts["hidden pole"]


SHOWN_SCENARIOS = [
    "lqr", "pid-impulse", "double-pid-step", "lqr-saturated", "digital-lqr", "lqg-digital", "swing-up",
    "mpc-constrained", "tracking", "motor-lqr",
]  # fmt: skip


@pytest.mark.parametrize("name", SHOWN_SCENARIOS)
def test_shipped_scenario_reads_into_the_page_and_back(name, tmp_path):
    """A shipped scenario -> page inputs -> TOML: the same design record (gains, weights, poles, observer,
    MPC horizon and bounds, swing-up settings) and the same loop (limits, sampling, noise, reference)."""
    from invpend.app import scenarios

    data, _ = scenarios.read_toml(name, scenarios.shipped(), "scenario", "")
    s = core.settings_from_scenario(data)
    sc, mine = core.build_scenario(s)
    shipped = scenarios.load(name)
    assert sc.design.as_dict() == shipped.design.as_dict()
    for key in (
        "u_max", "x_limit", "theta_limit", "sample_time", "delay", "noise_std", "noise_seed", "reference", "input",
        "motor",
    ):  # fmt: skip
        assert getattr(sc.loop, key) == getattr(shipped.loop, key), key
    assert (sc.loop.swing_up is None) == (shipped.loop.swing_up is None)
    path = tmp_path / "s.toml"
    path.write_text(core.to_toml(mine))
    assert scenarios.load(path).design.as_dict() == sc.design.as_dict()  # the same controller, as designed


def test_motor_page_design_is_the_cli_design():
    """The voltage (DC motor) plant on the page: K and the closed-loop poles are `invpend lqr --input voltage`'s
    for the same motor, and the plant is the force plant with the cart damping b + N^2 Kt Ke/(R r^2) and the
    input gain N Kt/(R r) (issue 16's model, written out here)."""
    from invpend.models.linear import linearize
    from invpend.params import PRESETS

    s = core.Settings(input="voltage", motor_R=2.0, motor_Kt=0.01, motor_Ke=0.009, motor_N=3.0, motor_r=0.008, q1=1)
    sc, _ = core.build_scenario(s)
    v = core.linear_views(sc)
    sets = [f"--set={k}={getattr(s, f'motor_{k}')!r}" for k in ("R", "Kt", "Ke", "N", "r")]
    code, text = run_cli("lqr", "--input", "voltage", *sets, "--q-diag", "10,1,1,1", "--json")
    assert code == 0
    ref = json.loads(text)
    np.testing.assert_allclose(v.design["K"], ref["K"][0], rtol=1e-10)
    np.testing.assert_allclose(
        np.sort_complex(v.closed_loop_poles), np.sort_complex(_poles(ref["closed_loop_poles"])), rtol=1e-9
    )
    p = PRESETS["problem4"]
    gain, damping = 3.0 * 0.01 / (2.0 * 0.008), 9.0 * 0.01 * 0.009 / (2.0 * 0.008**2)
    force = linearize(p.replace(b=p.b + damping))
    plant = core._design_plant(sc)
    np.testing.assert_allclose(plant.A, force.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.B, gain * np.asarray(force.B), rtol=1e-12)


def test_preset_file_fills_the_plant(tmp_path):
    """A preset file (invpend identify's format) through a scenario and through the upload path: the page's
    plant is the file's, and its TOML designs the same K as `invpend lqr --preset-file`."""
    preset = tmp_path / "rig.toml"
    preset.write_text("[parameters]\nM = 1.3\nm = 0.14\nb = 0.2\nl = 0.2\nI = 0.002\n")
    s = core.settings_from_scenario({"plant": {"preset_file": str(preset)}, "controller": {"type": "lqr"}})
    import tomllib

    s2 = core.settings_from_preset_file(tomllib.loads(preset.read_text()), core.Settings())
    assert (s.M, s.m, s.b, s.l, s.I) == (s2.M, s2.m, s2.b, s2.l, s2.I) == (1.3, 0.14, 0.2, 0.2, 0.002)
    sc, _ = core.build_scenario(s)
    code, text = run_cli("lqr", "--preset-file", str(preset), "--json")
    np.testing.assert_allclose(sc.design.K, json.loads(text)["K"][0], rtol=1e-10)
    with pytest.raises(core.StudioInputError, match="parameter M"):
        core.settings_from_preset_file({"parameters": {"M": -1.0}}, core.Settings())


def test_what_the_page_leaves_out_of_a_scenario_is_said():
    from invpend.app import scenarios

    data, _ = scenarios.read_toml("nmpc-swing-up", scenarios.shipped(), "scenario", "")
    assert any("nmpc" in k for k in core.not_shown(data))
    data, _ = scenarios.read_toml("tracking", scenarios.shipped(), "scenario", "")
    out = core.not_shown(data)
    assert any(k.startswith("analysis.tracking_comparison (") for k in out) and not any(
        k.startswith(("reference", "controller.")) for k in out
    )
    data = {"controller": {"type": "lqr"}, "reference": {"steps": [[0.0, 0.1], [2.0, 0.3]]}}
    assert core.not_shown(data) == ["reference (the page has one step or a ramp)"]
    data, _ = scenarios.read_toml("lqr-saturated", scenarios.shipped(), "scenario", "")
    assert core.not_shown(data) == [k for k in core.not_shown(data) if k.startswith("analysis")]
    data, _ = scenarios.read_toml("pid-impulse", scenarios.shipped(), "scenario", "")
    assert core.not_shown(data) == []  # its 1 N s impulse is on the page
    data["disturbance"].append({"kind": "step", "start": 1.0, "magnitude": 1.0})
    assert core.not_shown(data) == ["disturbance (the page has one pulse or one impulse; the first of them is kept)"]


@pytest.mark.filterwarnings(
    "ignore:Widget.name is deprecated:PendingDeprecationWarning"
)  # Panel 1.9, the page's labels
def test_a_range_the_user_moved_stays_and_its_reset_view_follows_the_data():
    """The plots' ranges are set by the server from the data (no DataRange1d in the browser): a redraw fits them,
    a range the user panned stays where the user put it while its reset view follows the data, and after a
    reset it follows the data again."""
    from bokeh.document import Document
    from panel.io.state import set_curdoc

    from invpend.studio import app

    doc = Document()
    with set_curdoc(doc):
        st = app.Studio(core.Settings())
        doc.add_root(st.layout.get_root(doc))
        st.update(split=False)
        y = st.plots.fig_imp.y_range
        x = np.concatenate([st.plots.src["impulse"].data["theta"], st.plots.src["impulse"].data["x"]])
        lo, hi = x.min(), x.max()
        assert (y.start, y.end) == (y.reset_start, y.reset_end) == (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
        assert (st.plots.fig_mag.x_range.start, st.plots.fig_mag.x_range.end) == (core.OMEGA[0], core.OMEGA[-1])
        y.update(start=-5.0, end=5.0)  # the user pans
        before = y.reset_start
        st.widgets["q1"].value = 1.0
        st.update(split=False)
        assert (y.start, y.end) == (-5.0, 5.0) and y.reset_start != before
        y.update(start=y.reset_start, end=y.reset_end)  # the reset tool
        st.widgets["q1"].value = 2.0
        st.update(split=False)
        x = np.concatenate([st.plots.src["impulse"].data["theta"], st.plots.src["impulse"].data["x"]])
        assert y.start == pytest.approx(x.min() - 0.05 * (x.max() - x.min()), rel=1e-12)
        assert (y.start, y.end) == (y.reset_start, y.reset_end)


@pytest.mark.filterwarnings(
    "ignore:Widget.name is deprecated:PendingDeprecationWarning"
)  # Panel 1.9, the page's labels
def test_the_inputs_the_address_set_are_drawn_once(monkeypatch):
    """The address's inputs are set before the page's first render, which draws them: the redraw their changes
    queued (served, on a later tick) has nothing left to draw, not the linear views and the whole nonlinear run
    again after the page opened; a change after that is drawn once."""
    from invpend.studio import app

    queued = []
    monkeypatch.setattr(app, "_later", queued.append)  # served: each runs on a later tick

    def ticks():
        while queued:
            queued.pop(0)()

    st = app.Studio(core.Settings())
    st.widgets["f_max"].value = 9.0  # as sync_url sets it from the address
    st.update(split=False)  # page()'s first render
    assert (st.linear_rev, st.nonlinear_rev) == (1, 1)
    ticks()
    assert (st.linear_rev, st.nonlinear_rev) == (1, 1)
    st.widgets["d_mag"].value = 3.0
    st.widgets["theta0"].value = 0.1  # coalesced with the one before
    ticks()
    assert (st.linear_rev, st.nonlinear_rev) == (2, 2)
    assert st.settings.d_mag == 3.0 and st.settings.theta0 == 0.1


@pytest.mark.filterwarnings(
    "ignore:Widget.name is deprecated:PendingDeprecationWarning"
)  # Panel 1.9, the page's labels
def test_legends_draw_sources_that_never_change():
    """Every legend entry's renderers draw a source of one undrawn point that no redraw changes (BokehJS rebuilds
    a legend on every change of its renderers' sources; with no point it draws no swatch), styled as a renderer
    of the same figure that draws the data, and no renderer of changing data is in a legend."""
    from bokeh.document import Document
    from bokeh.models import Legend
    from panel.io.state import set_curdoc

    from invpend.studio import app

    doc = Document()
    with set_curdoc(doc):
        st = app.Studio(core.Settings())
        doc.add_root(st.layout.get_root(doc))
        st.update(split=False)
        figs = [st.plots.fig_step, st.plots.fig_imp, st.plots.fig_nl, st.plots.fig_pz]
        legends = {id(f): f.select_one({"type": Legend}) for f in figs}
        entries = {
            id(f): [(item.label["value"], r) for item in legends[id(f)].items for r in item.renderers] for f in figs
        }
        assert sorted(label for f in figs for label, _ in entries[id(f)]) == sorted(
            ["theta", "x"] * 3 + ["x reference", "plant", "closed loop", "zeros of L"]
        )
        keyed = {id(r) for f in figs for _, r in entries[id(f)]}
        before = {id(r): dict(r.data_source.data) for f in figs for _, r in entries[id(f)]}
        for q1 in (1.0, 2.0):  # new data everywhere
            st.widgets["q1"].value = q1
            st.update(split=False)
        style = ("line_color", "line_dash", "line_width", "marker", "size", "fill_color")
        for f in figs:
            drawn = [r for r in f.renderers if id(r) not in keyed]
            for label, r in entries[id(f)]:
                data = r.data_source.data
                assert data.keys() == before[id(r)].keys() and all(
                    len(v) == 1 and np.isnan(v[0]) and v is before[id(r)][k] for k, v in data.items()
                ), label
                look = {k: getattr(r.glyph, k) for k in style if hasattr(r.glyph, k)}
                twins = [d for d in drawn if type(d.glyph) is type(r.glyph)]
                assert any(
                    {k: getattr(d.glyph, k) for k in look} == look and len(d.data_source.data[r.glyph.y]) > 1
                    for d in twins
                ), label
        # an entry whose glyph has nothing to draw is hidden (its swatch would say otherwise): the MPC's
        # unconstrained dlqr loop has no zeros, the LQR's has three
        zeros = next(item for item in legends[id(st.plots.fig_pz)].items if item.label["value"] == "zeros of L")
        seen = set()
        for controller in ("lqr", "mpc"):  # the page's LQR, then the MPC (which brings its sample time)
            st.widgets["controller"].value = controller
            st.update(split=False)
            n = len(st.plots.src_pz["zeros"].data["re"])
            assert zeros.visible == (n > 0), (controller, n)
            seen.add(n > 0)
        assert seen == {True, False}


@pytest.mark.filterwarnings(
    "ignore:Widget.name is deprecated:PendingDeprecationWarning"
)  # Panel 1.9, the page's labels
def test_two_pages_at_once_each_have_their_own_slider_readout():
    """Two pages open at once, each built into its document as the server builds a session's (``server_doc``):
    the log sliders' readout (10 to the slider's value, a Bokeh formatter model) of each page is a model of that
    page's document.  One model shared by the module was taken over by each new page's document (a Bokeh model
    belongs to one document), so the first page's sliders drew with a model of another session's document."""
    from bokeh.document import Document
    from bokeh.models import CustomJSTickFormatter
    from panel.io.state import set_curdoc

    from invpend.studio import app

    docs, formatters = [], []
    for q1 in (0.0, 0.5):
        doc = Document()
        with set_curdoc(doc):
            app.page(core.Settings(q1=q1)).server_doc(doc)
        docs.append(doc)
    for doc in docs:
        found = [m for m in doc.models if isinstance(m, CustomJSTickFormatter)]
        assert len(found) == 1 and found[0].document is doc
        formatters.append(found[0])
    assert formatters[0] is not formatters[1]


@pytest.fixture
def patch_module(monkeypatch):
    """Bokeh's PATCH-DOC module, its ``Serializer`` and ``BOKEH_COMPRESSION_LEVEL`` (unset) restored after the test:
    :func:`invpend._compat.bokeh_internals.inline_patch_arrays` changes both for the process."""
    import importlib

    module = importlib.import_module("bokeh.protocol.messages.patch_doc")
    monkeypatch.setenv("BOKEH_COMPRESSION_LEVEL", "2")  # recorded, so that a value the call sets is undone
    monkeypatch.delenv("BOKEH_COMPRESSION_LEVEL")
    monkeypatch.setattr(module, "Serializer", module.Serializer)
    return module


def test_patches_carry_their_arrays_in_the_json(patch_module):
    """With :func:`invpend._compat.bokeh_internals.inline_patch_arrays`, a served document's patch puts its
    arrays in the content (a message of three frames, no binary buffers), stored in gzip uncompressed, and they
    decode to the same numbers; without it, Bokeh sends each as a buffer of its own."""
    import base64
    import gzip

    from bokeh.document import Document
    from bokeh.models import ColumnDataSource
    from bokeh.protocol import Protocol

    from invpend._compat import bokeh_internals, patches_enabled

    def patch(values):
        doc = Document()
        src = ColumnDataSource({"t": np.zeros(3)})
        doc.add_root(src)
        events = []
        doc.on_change(lambda event: events.append(event))
        src.data = {"t": values}
        return Protocol().create("PATCH-DOC", events)

    values = np.linspace(0.1, 1.0, 801)
    assert len(patch(values).buffers) == 1  # Bokeh's own way: one buffer per array
    if not patches_enabled():  # INVPEND_NO_PATCHES=1: Bokeh's own way stays
        assert bokeh_internals.inline_patch_arrays() is False and len(patch(values).buffers) == 1
        return
    assert (
        bokeh_internals.inline_patch_arrays() and bokeh_internals.inline_patch_arrays()
    )  # found; a second call changes nothing
    msg = patch(values)
    assert msg.buffers == []
    (event,) = msg.content["events"]
    ((name, rep),) = event["data"]["entries"]
    assert name == "t" and rep["array"]["type"] == "bytes" and rep["shape"] == [801]
    packed = base64.b64decode(rep["array"]["data"])
    assert len(packed) > values.nbytes  # stored: gzip's header and framing around the bytes as they are
    got = np.frombuffer(gzip.decompress(packed), dtype=rep["dtype"])
    np.testing.assert_array_equal(got, values)


@pytest.mark.parametrize("layout", ["no patch module", "no Serializer", "no deferred"])
def test_patches_are_left_alone_on_another_bokeh_layout(monkeypatch, patch_module, layout):
    """:func:`invpend._compat.bokeh_internals.inline_patch_arrays` on a Bokeh whose modules are not where it was
    written against (the patch module gone, ``Serializer`` moved, or a ``Serializer`` without ``deferred``)
    returns False and changes nothing: the studio still starts, its patches sent as that Bokeh sends them."""
    import bokeh.core.serialization as serialization

    from invpend._compat import bokeh_internals

    module = patch_module
    if layout == "no patch module":
        monkeypatch.setitem(sys.modules, "bokeh.protocol.messages.patch_doc", None)  # its import raises
    elif layout == "no Serializer":
        monkeypatch.delattr(serialization, "Serializer")
    else:

        class Plain:  # a Serializer of another signature
            def __init__(self, *, references=frozenset()):
                pass

        monkeypatch.setattr(serialization, "Serializer", Plain)
        monkeypatch.setattr(module, "Serializer", Plain)
    before = module.Serializer
    assert bokeh_internals.inline_patch_arrays() is False
    assert module.Serializer is before and "BOKEH_COMPRESSION_LEVEL" not in os.environ


def test_a_callback_for_a_page_closed_before_its_turn_is_dropped():
    """A served page whose session ends after :func:`_later` queued a callback and before its task ran (Bokeh
    destroys the document: its session context is gone): the callback is dropped, and the task ends without an
    exception (which asyncio would print as 'Task exception was never retrieved')."""
    import asyncio
    import weakref

    from bokeh.document import Document
    from panel.io.state import set_curdoc

    from invpend.studio import app

    class Context:  # a served document's session context, before its ServerSession exists
        _session = None

    class Session:  # what Bokeh's ServerSession registers on its document
        def _document_patched(self, event):
            pass

    doc, context, session, ran = Document(), Context(), Session(), []
    doc.on_change_dispatch_to(session)
    doc._session_context = weakref.ref(context)

    async def main():
        with set_curdoc(doc):
            app._later(lambda: ran.append(1))
        tasks = list(app._TASKS)
        doc.destroy(session)  # as ServerSession.destroy does
        return await asyncio.gather(*tasks, return_exceptions=True)

    assert asyncio.run(main()) == [None] and ran == []


@pytest.mark.parametrize("ts", [0.0, 0.02])
def test_ramp_reference_is_a_staircase_reaching_the_target(ts):
    """A ramp from 0 at t = 1 s to 0.3 m at t = 3 s: steps every 10 ms (continuous) or every Ts (what a sampled
    controller reads), each the ramp's value at the end of its interval, the target reached at 3 s and held."""
    s = core.Settings(ref_kind="ramp", ref_x=0.3, ref_start=1.0, ref_ramp=2.0, ts=ts)
    steps = np.array(core.reference_steps(s))
    dt = ts or core.RAMP_DT
    assert steps[0].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(np.diff(steps[1:, 0]), dt, rtol=1e-9)
    np.testing.assert_allclose(steps[1:, 1], 0.3 * np.minimum(1.0, (steps[1:, 0] - 1.0 + dt) / 2.0), rtol=1e-12)
    assert steps[-1, 1] == 0.3 and steps[-1, 0] == pytest.approx(3.0 - dt)
    sc, _ = core.build_scenario(s)
    assert sc.loop.final_reference() == 0.3
    assert core.reference_steps(s.replace(ref_kind="step")) == [[0.0, 0.0], [1.0, 0.3]]


def test_noise_reaches_the_run_not_the_linear_views():
    """Measurement noise (a sampled controller): the nonlinear run changes with it and with its seed; the
    linear views (the design) do not."""
    base = core.Settings(ts=0.01, discrete=True, observer="kalman")
    noisy = base.replace(noise_theta=1e-3, noise_x=1e-3, noise_seed=1)
    runs = [core.nonlinear_view(core.build_scenario(s)[0]).summary["final_state"] for s in (base, noisy)]
    runs.append(core.nonlinear_view(core.build_scenario(noisy.replace(noise_seed=2))[0]).summary["final_state"])
    assert runs[0] != runs[1] != runs[2]
    views = [core.linear_views(core.build_scenario(s)[0]) for s in (base, noisy)]
    np.testing.assert_array_equal(views[0].step.signals["x"], views[1].step.signals["x"])
    with pytest.raises(core.StudioInputError) as exc:
        core.build_scenario(noisy.replace(ts=0.0, discrete=False))
    assert exc.value.field == "nonlinear" and "noise needs a sampled controller" in str(exc.value)


def test_mpc_page_views_are_its_unconstrained_dlqr():
    """The MPC's linear views are those of the discrete LQR with the same weights at Ts (python-control's
    dlqr on the ZOH model: the unconstrained MPC law with the DARE terminal cost)."""
    import control

    s = core.Settings(controller="mpc", ts=0.01, f_max=5.0, x_limit=0.3, q1=1.0, q3=1.0, log_r=-1.0)
    sc, data = core.build_scenario(s)
    v = core.linear_views(sc)
    Pd = control.c2d(core._design_plant(sc), 0.01, method="zoh")
    K, _, _ = control.dlqr(Pd.A, Pd.B, np.diag(s.q_diag), [[s.r]])
    np.testing.assert_allclose(v.design["K"], K[0], rtol=1e-8)
    ref = np.linalg.eigvals(np.asarray(Pd.A) - np.asarray(Pd.B) @ K)
    np.testing.assert_allclose(np.sort_complex(v.closed_loop_poles), np.sort_complex(ref), rtol=1e-8, atol=1e-10)
    assert "unconstrained law" in v.discrete_note and data["analysis"] == {"compare_linear": False}


@pytest.mark.parametrize(
    "settings",
    [
        core.Settings(theta0=0.15, f_max=8.0, d_mag=2.0, d_start=1.0, d_width=0.05, duration=3.0),
        core.Settings(
            controller="mpc", ts=0.01, f_max=5.0, x_limit=0.3, mpc_x_max=0.3, q1=1.0, q3=1.0, log_r=-1.0, duration=3
        ),
        core.Settings(controller="swing-up", theta0=math.pi, f_max=10.0, x_limit=0.8, duration=10.0, log_r=-1.0),
        core.Settings(ref_kind="ramp", ref_x=0.3, tracking="integral", duration=6.0),
        core.Settings(ts=0.01, discrete=True, observer="kalman", noise_theta=1e-3, noise_x=1e-3, noise_seed=3),
        core.Settings(input="voltage", f_max=6.0, motor_N=4.0, d_mag=1.0, duration=4.0),
    ],
    ids=["lqr-saturated-pulse", "mpc", "swing-up", "ramp-integral", "lqg-noise", "motor-voltage"],
)
def test_downloaded_toml_runs_to_the_page_numbers(settings, tmp_path):
    """The page's run and `invpend simulate` of its TOML: the same final state to 1e-12 (MPC: and the
    same solver statuses; swing-up: the same swing-up time)."""
    sc, data = core.build_scenario(settings)
    page = core.nonlinear_view(sc).summary
    path = tmp_path / "studio.toml"
    path.write_text(core.to_toml(data))
    code, text = run_cli("simulate", str(path), "--out", str(tmp_path / "out"), "--json")
    assert code == 0
    ref = json.loads(text[: text.rindex("}") + 1])
    for k in ref["final_state"]:
        assert page["final_state"][k] == pytest.approx(ref["final_state"][k], rel=1e-12, abs=1e-15)
    if settings.controller == "mpc":
        assert ref["completed"] and page["solver"]["status"] == ref["solver"]["status"] == {"solved": 300}
        assert ref["max_abs_u"] <= 5.0 + 1e-12
    if settings.controller == "swing-up":
        assert page["swing_up"]["swing_up_time"] == ref["swing_up"]["swing_up_time"] is not None
        assert abs(ref["final_state"]["theta"]) < ref["swing_up"]["upright_band_rad"]


@pytest.mark.parametrize(
    "changes, field, words",
    [
        ({"M": -1.0}, "plant", "parameter M"),
        ({"q_matrix": "1,0,0,0; 0,-1,0,0; 0,0,1,0; 0,0,0,1"}, "controller", "positive semidefinite"),
        ({"controller": "place", "poles": "1, -2, -3, -4"}, "controller", None),
        ({"ts": 0.0, "delay": True}, "digital", "sample time"),
        ({"observer": "kalman", "rn_diag": "1e-4"}, "observer", "needs 2 values"),
        ({"duration": -1.0}, "nonlinear", "duration"),
    ],
)
def test_bad_input_names_its_field(changes, field, words):
    s = core.Settings().replace(**changes)
    try:
        sc, _ = core.build_scenario(s)
    except core.StudioInputError as exc:
        assert exc.field == field and (words is None or words in str(exc))
        return
    assert core.linear_views(sc).unstable  # the placed pole at +1 is accepted by place(), judged unstable here


def test_studio_bad_scenario_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[plant]\nset = {M = -1}\n[controller]\ntype = "lqr"\n')
    assert cli.main(["studio", "--no-show", "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "parameter M" in err


def test_studio_without_panel_says_what_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "panel", None)
    assert cli.main(["studio", "--no-show"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.strip().endswith(install_command("studio"))


# ----------------------------------------------------------------------------
# in the browser

needs_browser = pytest.mark.skipif(
    not Path(CHROMIUM).exists() or shutil.which("chromium") is None, reason="Debian's chromium is not installed"
)

FIND_REV = """
    window.__found = {};
    window.__findRev = (stage) => {
      const hit = window.__found[stage];
      if (hit && hit.isConnected) return hit;  // the pane replaces its span on each redraw: then walk again
      const walk = (root) => {
        const e = root.querySelector('#studio-rev-' + stage);
        if (e) return e;
        for (const el of root.querySelectorAll('*')) {
          if (el.shadowRoot) { const f = walk(el.shadowRoot); if (f) return f; }
        }
        return null;
      };
      return (window.__found[stage] = walk(document));
    };
    // every element matching ``selector`` in the page and in its elements' shadow roots
    window.__all = (selector, root = document) => [
      ...root.querySelectorAll(selector),
      ...[...root.querySelectorAll('*')]
        .filter((el) => el.shadowRoot)
        .flatMap((el) => window.__all(selector, el.shadowRoot)),
    ];
    // every Bokeh plot's repaint is timed, per group (the plot's tag studio-linear or studio-nonlinear; a plot
    // without one counts in both): ``last`` when the group's last repaint ended, ``frame`` when the browser's
    // frame after it was done (a task queued from the repaint runs after the frame's style, layout and paint)
    window.__paints = {linear: {last: 0, frame: 0}, nonlinear: {last: 0, frame: 0}};
    // the marker revision each group's change waits for (``__prev``), and when a repaint of the group first found
    // the new marker already applied (``__early``): a message applied and painted between two polls of the
    // waiting function is seen at that repaint, not after its paint
    window.__prev = {linear: null, nonlinear: null};
    window.__early = {linear: null, nonlinear: null};
    window.__hookPaint = () => {
      if (window.__hooked || !window.Bokeh) return;
      const {PlotView} = window.Bokeh.require("models/plots/plot");
      const repaint = PlotView.prototype.repaint;
      PlotView.prototype.repaint = function (...args) {
        const start = performance.now(), tags = this.model.tags || [];
        const mine = Object.keys(window.__paints).filter((g) => tags.includes('studio-' + g));
        for (const g of mine.length ? mine : Object.keys(window.__paints)) {
          if (window.__prev[g] !== null && window.__early[g] === null) {
            const e = window.__findRev(g);
            if (e && +e.dataset.rev > window.__prev[g]) window.__early[g] = start;
          }
        }
        const out = repaint.apply(this, args);
        const now = performance.now();
        for (const g of mine.length ? mine : Object.keys(window.__paints)) {
          const p = window.__paints[g];
          p.last = now;
          setTimeout(() => { p.frame = performance.now(); }, 0);
        }
        return out;
      };
      window.__hooked = true;
    };
    // the redraw of ``group`` after its marker was seen at ``seen`` [ms]: the end of the frame of the group's last
    // plot repaint since, once none of its plots has repainted for ``quiet`` ms (``seen`` itself when none
    // repainted); null before that
    window.__redrawn = (seen, quiet, group) => {
      const p = window.__paints[group], now = performance.now();
      if (p.last < seen) return now - seen > quiet ? seen : null;
      return now - p.last > quiet && p.frame >= p.last ? p.frame : null;
    };
    window.__t0 = 0;
    document.addEventListener('keydown', () => { window.__t0 = performance.now(); }, true);
"""
QUIET_MS = 150  # no plot repainted for this long: the redraw is over

#: each legend entry on the page: its label and how many pixels of its swatch (the glyph's sample) are painted
SWATCHES = """() => window.__all('canvas.bk-glyph').map((el) => {
  const d = el.getContext('2d').getImageData(0, 0, el.width, el.height).data;
  let n = 0;
  for (let i = 3; i < d.length; i += 4) if (d[i]) n++;
  return [el.parentElement.textContent, n];
})"""

#: waits for the marker of ``stage`` to pass ``prev`` and the plots to be repainted; ``__t1`` is then the time of
#: the end of the last repaint's frame
WAIT_REV = """([stage, prev, quiet]) => {
    window.__hookPaint();
    const e = window.__findRev(stage);
    if (window.__s1 == null && e && +e.dataset.rev > prev) window.__s1 = performance.now();
    if (window.__s1 != null) window.__t1 = window.__redrawn(window.__s1, quiet, stage);
    return window.__t1 != null;
}"""
RESET_REV = "() => { window.__s1 = window.__t1 = null; }"

#: both markers: ``__sl`` / ``__sn`` when the new marker is first seen (an animation frame, before the plots of
#: that frame are painted; or, where the browser applied and painted the message between two animation frames of
#: this function (seen under load), the start of the first repaint that found it), ``__tl`` / ``__tn`` when the
#: plots of its group (the linear views; the run) are repainted after it (the redraw latencies)
WAIT_BOTH = """([lin, nl, quiet]) => {
    window.__hookPaint();
    const seen = (stage, prev) => { const e = window.__findRev(stage); return e && +e.dataset.rev > prev; };
    const now = performance.now();
    if (window.__sl === null && seen('linear', lin)) window.__sl = window.__early.linear ?? now;
    if (window.__sn === null && seen('nonlinear', nl)) window.__sn = window.__early.nonlinear ?? now;
    if (window.__sl !== null && window.__tl === null) window.__tl = window.__redrawn(window.__sl, quiet, 'linear');
    if (window.__sn !== null && window.__tn === null) window.__tn = window.__redrawn(window.__sn, quiet, 'nonlinear');
    return window.__tl !== null && window.__tn !== null;
}"""
RESET_BOTH = """([lin, nl]) => {
    window.__sl = window.__sn = window.__tl = window.__tn = null;
    window.__prev = {linear: lin, nonlinear: nl};
    window.__early = {linear: null, nonlinear: null};
}"""


#: the bare Panel round trip: the same slider widget and one HTML pane counting its changes, nothing computed
#: (the framework's share of the studio's redraw latency, measured in the same browser)
BARE_APP = """
import os, sys
os.environ["BOKEH_RESOURCES"] = "server"
import panel as pn
pn.extension(inline=False, notifications=False)
pn.config.design = None
def page():
    slider = pn.widgets.FloatSlider(name="Q", start=-3, end=3, step=0.1, value=0.0, css_classes=["w-q1"])
    if len(sys.argv) > 2:
        slider._debounce = int(sys.argv[2])
    marker = pn.pane.HTML('<span id="studio-rev-linear" data-rev="0"></span>', width=10)
    count = [0]
    def changed(event):
        count[0] += 1
        marker.object = f'<span id="studio-rev-linear" data-rev="{count[0]}"></span>'
    slider.param.watch(changed, "value")
    return pn.Column(slider, marker)
pn.serve({"/": page}, address="127.0.0.1", port=int(sys.argv[1]), show=False, print_url=False)
"""


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@contextlib.contextmanager
def studio_server(*extra: str, bare: bool = False):
    """``invpend studio`` (or, ``bare``, the bare Panel app) on 127.0.0.1 at a free port; stopped by SIGINT after."""
    port = _free_port()
    exe = Path(sys.executable).with_name("invpend")
    cmd = [str(exe), "studio", "--host", "127.0.0.1", "--port", str(port), "--no-show", *extra]
    if bare:
        cmd = [sys.executable, "-c", BARE_APP, str(port), *extra]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=os.environ | {"BOKEH_LOG_LEVEL": "warn"},
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("the studio server did not start: " + (proc.stdout.read() or "")) from None
                time.sleep(0.2)
        yield f"http://127.0.0.1:{port}", proc
    finally:
        proc.send_signal(signal.SIGINT)  # as Ctrl-C in a terminal
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def browser_page(base: str):
    from playwright.sync_api import sync_playwright

    outside, errors = [], []
    # this machine only (the studio, and the bare Panel app the latency test compares with, on another port)
    LOCAL = ("http://127.0.0.1:", "ws://127.0.0.1:", "data:", "blob:http://127.0.0.1:")
    assert base.startswith("http://127.0.0.1:")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            context = browser.new_context(viewport={"width": 1700, "height": 1000}, accept_downloads=True)

            def route(r):
                url = r.request.url
                if url.startswith(LOCAL):
                    r.continue_()
                else:
                    outside.append(url)
                    r.abort()

            context.route("**/*", route)
            context.add_init_script(script=FIND_REV)
            page = context.new_page()
            page.on(
                "request",
                lambda r: None if r.url.startswith(LOCAL) else outside.append(r.url),
            )
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            yield page, outside, errors
        finally:
            browser.close()


def _design(page) -> dict:
    return json.loads(page.locator("#studio-design").get_attribute("data-json"))


def _rev(page, key: str) -> int:
    return int(page.evaluate(f"() => +window.__findRev('{key}').dataset.rev"))


def _change(
    page, action, server: list | None = None, seen: list | None = None, painted: list | None = None
) -> tuple[float, float]:
    """Do one input change; (ms to the redrawn linear views, ms to the redrawn nonlinear run), each from the keydown
    to the end of the frame of the last repaint of a plot of its group after its marker came (the linear views:
    step, impulse, pole-zero, root locus, Bode, Nyquist; the run: the run and its u).  ``server`` collects the
    server's own compute times, ``seen`` the times at which each new marker was first seen (before the paint),
    ``painted`` whether each group's plots did repaint (else its time is the marker's)."""
    lin, nl = _rev(page, "linear"), _rev(page, "nonlinear")
    page.evaluate(RESET_BOTH, [lin, nl])
    action()
    # one animation-frame loop watches both markers, so each time is its own (not one wait after the other)
    page.wait_for_function(WAIT_BOTH, arg=[lin, nl, QUIET_MS], polling="raf", timeout=20000)
    t_lin, t_nl, s_lin, s_nl = page.evaluate(
        "() => [window.__tl, window.__tn, window.__sl, window.__sn].map((t) => t - window.__t0)"
    )
    if server is not None:
        server.append(
            page.evaluate("() => [+window.__findRev('linear').dataset.ms, +window.__findRev('nonlinear').dataset.ms]")
        )
    if seen is not None:
        seen.append([s_lin, s_nl])
    if painted is not None:
        painted.append(
            page.evaluate(
                "() => [window.__paints.linear.last >= window.__sl, window.__paints.nonlinear.last >= window.__sn]"
            )
        )
    return t_lin, t_nl


def _bare_round_trip(context, n: int = 20, *debounce: str) -> float:
    """Median ms from the keydown on a slider to the painted pane of the bare Panel app (:data:`BARE_APP`);
    ``debounce``: Panel's delay [ms] before it processes a change, the studio's or (none given) Panel's default."""
    with studio_server(*debounce, bare=True) as (base, _):
        page = context.new_page()
        try:
            page.goto(base + "/")
            page.wait_for_function("() => !!window.__findRev('linear')", polling="raf", timeout=30000)
            handle = page.locator(".w-q1 .noUi-handle")
            lat = []
            for i in range(n):
                prev = _rev(page, "linear")
                page.evaluate(RESET_REV)
                handle.press("ArrowLeft" if i % 2 else "ArrowRight")
                page.wait_for_function(WAIT_REV, arg=["linear", prev, QUIET_MS], polling="raf", timeout=20000)
                lat.append(page.evaluate("() => window.__t1 - window.__t0"))
        finally:
            page.close()
    return statistics.median(lat)


def _type(page, name: str, value) -> None:
    box = page.locator(f".w-{name} input")
    box.fill(str(value))
    box.press("Enter")


@pytest.mark.browser
@needs_browser
def test_studio_in_the_browser(tmp_path):
    with studio_server() as (base, proc), browser_page(base) as (page, outside, errors):
        # the force limit and the disturbance pulse come in through the URL (the URL holds the state)
        page.goto(base + "/?f_max=9&d_mag=3&d_start=1.5&d_width=0.05")
        page.wait_for_selector("#studio-design", timeout=30000)
        page.wait_for_function(WAIT_REV, arg=["nonlinear", 0, QUIET_MS], polling="raf", timeout=30000)
        # the BokehJS 3.9 paint shim found its version and applied itself (the latency figures assume it), when
        # the patches are on and this is the BokehJS it targets; otherwise BokehJS runs as shipped
        from invpend._compat import bokeh_internals, patches_enabled

        version, applied = page.evaluate("[String(Bokeh.version), window.__invpend_paint_shim === true]")
        assert applied == (patches_enabled() and version.startswith(bokeh_internals.PAINT_SHIM_BOKEH))
        assert page.locator(".w-f_max input").input_value() == "9"
        # every legend entry shows its glyph's sample (drawn from a source of its own: the legends')
        swatches = page.evaluate(SWATCHES)
        assert sorted(label for label, _ in swatches) == sorted(
            ["theta", "x"] * 3 + ["x reference", "plant", "closed loop", "zeros of L"]
        )
        assert all(painted > 0 for _, painted in swatches), swatches
        # the glyph renderers' empty elements are not displayed (the paint shim: they are not moved on each redraw)
        shown = page.evaluate("() => window.__all('.bk-GlyphRenderer').map((el) => getComputedStyle(el).display)")
        assert len(shown) > 20 and (set(shown) == {"none"}) == applied, shown

        # a Q slider moved by the keyboard: K and the poles are invpend lqr's for those weights
        handle = page.locator(".w-q1 .noUi-handle")  # Locator.press focuses the handle, then presses the key
        _change(page, lambda: handle.press("ArrowRight"))
        _change(page, lambda: handle.press("ArrowRight"))
        d = _design(page)
        qd = [d["Q"][i][i] for i in range(4)]
        assert qd[0] == pytest.approx(10**0.2, rel=1e-9)
        code, text = run_cli("lqr", "--q-diag", ",".join(map(repr, qd)), "--r", repr(d["R"]), "--json")
        ref = json.loads(text)
        np.testing.assert_allclose(d["K"], ref["K"][0], rtol=1e-9)
        shown = page.locator("#studio-design").inner_text()
        assert "K = [" + ", ".join(f"{k:.6g}" for k in ref["K"][0]) + "]" in shown
        ours = np.sort_complex([complex(*p) for p in d["closed_loop_poles"]])
        theirs = np.sort_complex(_poles(ref["closed_loop_poles"]))
        np.testing.assert_allclose(ours, theirs, rtol=1e-9)

        # redraw latency: 20 slider changes; the linear views from the keydown to the end of the frame of the last
        # linear-view plot's repaint (they come in a message of their own), the run to the end of the frame of its
        # plots' last repaint (reported, not asserted: timings on this shared machine are noise for a pass/fail
        # line); ``seen`` is when each new marker first showed, before that frame's paint
        server: list = []
        seen: list = []
        painted: list = []
        lat = [
            _change(page, lambda i=i: handle.press("ArrowLeft" if i % 2 else "ArrowRight"), server, seen, painted)
            for i in range(20)
        ]
        assert all(lin and nl for lin, nl in painted), painted  # each group's plots repainted on every change
        lin_ms = statistics.median(t for t, _ in lat)
        nl_ms = statistics.median(t for _, t in lat)
        seen_ms = [statistics.median(x[i] for x in seen) for i in (0, 1)]
        srv = [statistics.median(x[i] for x in server) for i in (0, 1)]
        load = os.getloadavg()[0]
        report = {
            "median_linear_ms": lin_ms,
            "median_nonlinear_ms": nl_ms,
            "median_marker_seen_ms": seen_ms,
            "server_median_ms": srv,
            "load_average_1min": load,
            "samples": lat,
            "seen_samples": seen,
            "server_samples": server,
        }
        out_dir = Path(os.environ.get("STUDIO_LATENCY_OUT", tmp_path))
        (out_dir / "studio_latency.json").write_text(json.dumps(report))
        print(
            f"\nstudio redraw latency, median of 20 Q-slider changes, keydown to the last plot of each repainted: "
            f"linear views {lin_ms:.0f} ms, nonlinear run {nl_ms:.0f} ms (markers seen at {seen_ms[0]:.0f} / "
            f"{seen_ms[1]:.0f} ms; server compute "
            f"{srv[0]:.0f} / {srv[1]:.0f} ms); targets 100 / 250 ms; 1-min load average {load:.1f} on "
            f"{os.cpu_count()} cores"
        )
        assert len(lat) == 20 and all(0 < s_ <= t and 0 < sn <= tn for (t, tn), (s_, sn) in zip(lat, seen))

        # the framework's own round trip for the same kind of change, in the same browser: with Panel's default
        # 50 ms hold on incoming changes and with the studio's
        from invpend.studio.app import CHANGE_DELAY_MS

        bare = _bare_round_trip(page.context)
        bare_studio = _bare_round_trip(page.context, 20, str(CHANGE_DELAY_MS))
        report["bare_panel_round_trip_median_ms"] = bare
        report["bare_panel_round_trip_studio_delay_median_ms"] = bare_studio
        (out_dir / "studio_latency.json").write_text(json.dumps(report))
        print(
            f"bare Panel round trip (slider -> HTML pane, nothing computed): median {bare:.0f} ms with Panel's "
            f"default hold, {bare_studio:.0f} ms with the studio's {CHANGE_DELAY_MS} ms"
        )

        # the URL holds the design: a second tab on the same address shows the same K
        url = page.url
        assert "q1=" in url
        other = page.context.new_page()
        other.goto(url)
        other.wait_for_selector("#studio-design", timeout=30000)
        other.wait_for_function(WAIT_REV, arg=["linear", 0, QUIET_MS], polling="raf", timeout=30000)
        np.testing.assert_allclose(_design(other)["K"], _design(page)["K"], rtol=1e-12)
        other.close()

        # the nonlinear run from a new initial angle with a force limit and a disturbance pulse
        _change(page, lambda: _type(page, "theta0", 0.25))
        nl = json.loads(page.locator("#studio-nonlinear").get_attribute("data-json"))
        with page.expect_download() as dl:
            page.get_by_role("button", name="scenario TOML").click()
        toml_path = tmp_path / "studio.toml"
        dl.value.save_as(toml_path)
        code, text = run_cli("simulate", str(toml_path), "--out", str(tmp_path / "run"), "--json")
        assert code == 0
        summary = json.loads(text[: text.rindex("}") + 1])
        assert summary["scenario"]["actuator"]["max_force"] == 9 and summary["scenario"]["disturbance"]
        for k, v in summary["final_state"].items():
            assert nl["final_state"][k] == pytest.approx(v, rel=1e-12, abs=1e-15)
        # the C header and JSON are export-gains' for that file
        for label, fmt in (("C header", "c"), ("JSON", "json")):
            with page.expect_download() as dl:
                page.get_by_role("button", name=label).click()
            got = tmp_path / f"gains.{fmt}"
            dl.value.save_as(got)
            code, text = run_cli("export-gains", str(toml_path), "--format", fmt)
            assert got.read_text() == text

        # the MPC: choosing it brings its shipped example's sample time, force limit and track; the page shows
        # the solver's statuses and times, and its TOML runs in invpend simulate to the same final state
        page.locator(".w-controller select").select_option("mpc")
        page.locator("#studio-nonlinear").filter(has_text="solver: ").wait_for(timeout=30000)
        nl = json.loads(page.locator("#studio-nonlinear").get_attribute("data-json"))
        assert page.locator(".w-ts input").input_value() == "0.01" and nl["solver"]["samples"] == 500
        assert "solve time median" in page.locator("#studio-nonlinear").inner_text()
        shot_dir = Path(os.environ.get("STUDIO_SCREENSHOT_DIR", tmp_path))
        page.screenshot(path=str(shot_dir / "studio-mpc.png"), full_page=True)
        with page.expect_download() as dl:
            page.get_by_role("button", name="scenario TOML").click()
        dl.value.save_as(toml_path)
        code, text = run_cli("simulate", str(toml_path), "--out", str(tmp_path / "run-mpc"), "--json")
        summary = json.loads(text[: text.rindex("}") + 1])
        assert code == 0 and summary["scenario"]["controller"]["type"] == "mpc"
        assert summary["solver"]["status"] == nl["solver"]["status"]
        for k, v in summary["final_state"].items():
            assert nl["final_state"][k] == pytest.approx(v, rel=1e-12, abs=1e-15)
        page.locator(".w-controller select").select_option("pid")  # the PID, then back to a continuous loop
        page.locator(".w-kp input").wait_for(state="visible", timeout=90000)  # after the MPC run: slow when loaded
        _change(page, lambda: _type(page, "ts", 0))

        # PID gains typed in: the verdicts are invpend pid's
        # (wait for the preset's redraw: the PID's T2 verdict is already on the page, so it cannot tell)
        _change(page, lambda: page.locator(".w-preset select").select_option("problem4-pid"))
        page.locator(".w-controller select").select_option("pid")
        # the PID inputs appear and the PID analysis is on the page before typing (a box that is re-rendered
        # while it is typed into loses the keys)
        page.locator("#studio-verdicts").filter(has_text="T2").wait_for(timeout=20000)
        page.locator(".w-kp input").wait_for(state="visible", timeout=90000)  # slow on a loaded machine
        for name, value in (("kp", 80), ("ki", 2), ("kd", 20)):
            _change(page, lambda n=name, v=value: _type(page, n, v))
        verdicts = json.loads(page.locator("#studio-verdicts").get_attribute("data-json"))
        code, text = run_cli("pid", "--preset", "problem4-pid", "--kp", "80", "--ki", "2", "--kd", "20", "--json")
        ref = json.loads(text)
        assert verdicts["T1"] == ref["verdicts"]["T1"]
        assert verdicts["T2"].startswith(ref["verdicts"]["T2"])
        assert "drifts without bound" in page.locator("#studio-verdicts").inner_text()
        assert page.locator(".w-I input").input_value() == "0.014"  # the preset's I reached the plant
        closed = np.array([complex(*p) for p in _design(page)["closed_loop_poles"]])
        for p in _poles(ref["T1_poles"]):  # T1's poles (minimal form) are closed-loop poles of the page's loop
            assert np.min(np.abs(closed - p)) <= 1e-6 * max(1.0, abs(p))

        page.screenshot(path=str(shot_dir / "studio.png"), full_page=True)
        assert not errors, errors
        assert not outside, outside
        assert proc.poll() is None


def _shipped_at_page_dt(name: str, tmp_path: Path, **replace: str) -> Path:
    """The shipped scenario ``name`` as a file with the page's output step (10 ms: the final state is sampled
    where the page samples it) and ``replace``'s text substitutions; written from the shipped text, not the page."""
    from invpend.app import scenarios

    text = scenarios.shipped()[name].read_text()
    assert "output_dt = 0.001" in text
    text = text.replace("output_dt = 0.001", "output_dt = 0.01")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / f"{name}-ref.toml"
    path.write_text(text)
    return path


def _simulate(path: Path, out: Path) -> dict:
    code, text = run_cli("simulate", str(path), "--out", str(out), "--json")
    assert code == 0
    return json.loads(text[: text.rindex("}") + 1])


def _page_url(base: str, name: str) -> str:
    """The page's address for the shipped scenario ``name``: its inputs that differ from the defaults, in the
    query (the URL holds the state)."""
    import dataclasses
    import urllib.parse

    from invpend.app import scenarios

    data, _ = scenarios.read_toml(name, scenarios.shipped(), "scenario", "")
    s, d = core.settings_from_scenario(data), core.START
    q = {}
    for f in dataclasses.fields(s):
        v = getattr(s, f.name)
        if v != getattr(d, f.name):
            q[f.name] = json.dumps(v) if isinstance(v, bool) else v
    return base + "/?" + urllib.parse.urlencode(q)


def _open(page, url: str) -> dict:
    page.goto(url)
    page.wait_for_selector("#studio-design", timeout=30000)
    page.wait_for_function(WAIT_REV, arg=["nonlinear", 0, QUIET_MS], polling="raf", timeout=30000)
    return _nonlinear(page)


def _nonlinear(page) -> dict:
    return json.loads(page.locator("#studio-nonlinear").get_attribute("data-json"))


def _same_final_state(page_nl: dict, ref: dict, rel: float = 1e-12) -> None:
    assert page_nl["event"] is None and ref["completed"]
    for k, v in ref["final_state"].items():
        assert page_nl["final_state"][k] == pytest.approx(v, rel=rel, abs=1e-15), k


@pytest.mark.browser
@needs_browser
def test_studio_motor_noise_and_ramp_in_the_browser(tmp_path):
    """The DC-motor (voltage) plant, seeded sensor noise and a ramp reference with integral tracking, each opened
    in the page by its address: the gains are `invpend lqr`'s, and each nonlinear run ends where `invpend
    simulate` of a scenario file written here (from the shipped text, not by the page) ends."""
    with studio_server() as (base, proc), browser_page(base) as (page, outside, errors):
        # the voltage plant: K and the poles are invpend lqr --input voltage's for the shipped motor; the run
        # (a 6 V limit) is invpend simulate motor-lqr's
        nl = _open(page, _page_url(base, "motor-lqr"))
        assert page.locator(".w-motor_R input").is_visible()
        assert page.get_by_text("voltage limit [V] (0 = none)").is_visible()
        motor = {"R": 2.6, "Kt": 7.68e-3, "Ke": 7.68e-3, "N": 3.71, "r": 6.35e-3}  # motor-lqr.toml
        for k, v in motor.items():
            assert float(page.locator(f".w-motor_{k} input").input_value()) == v
        sets = [f"--set={k}={v!r}" for k, v in motor.items()]
        code, text = run_cli("lqr", "--input", "voltage", *sets, "--q-diag", "10,1,10,1", "--r", "0.1", "--json")
        ref = json.loads(text)
        d = _design(page)
        np.testing.assert_allclose(d["K"], ref["K"][0], rtol=1e-9)
        ours, theirs = (np.sort_complex(_poles(r["closed_loop_poles"])) for r in (d, ref))
        np.testing.assert_allclose(ours, theirs, rtol=1e-9)
        sim = _simulate(_shipped_at_page_dt("motor-lqr", tmp_path), tmp_path / "motor")
        _same_final_state(nl, sim)
        assert nl["max_abs_u"] == pytest.approx(sim["max_abs_u"], rel=1e-12) and nl["max_abs_u"] <= 6.0 + 1e-12
        assert "V" in page.locator("#studio-nonlinear").inner_text()

        # seeded sensor noise on the digital LQG: the run is invpend simulate lqg-digital's; another seed typed
        # in changes the run, to that of the same file with that seed
        nl = _open(page, _page_url(base, "lqg-digital"))
        sim = _simulate(_shipped_at_page_dt("lqg-digital", tmp_path), tmp_path / "lqg1")
        _same_final_state(nl, sim)
        _change(page, lambda: _type(page, "noise_seed", 2))
        nl2 = _nonlinear(page)
        sim2 = _simulate(_shipped_at_page_dt("lqg-digital", tmp_path, **{"seed = 1": "seed = 2"}), tmp_path / "lqg2")
        _same_final_state(nl2, sim2)
        assert nl2["final_state"] != nl["final_state"]

        # a ramp of the cart reference, 0 -> 0.2 m from t = 1 s to 3 s, with integral action: the run is that of a
        # scenario with the ramp written as 10-ms steps here
        steps = [[0.0, 0.0]] + [[1.0 + i * 0.01, 0.2 * (i + 1) / 200] for i in range(200)]
        ramp = tmp_path / "ramp.toml"
        ramp.write_text(
            '[plant]\npreset = "problem4"\n[controller]\ntype = "lqr"\ntracking = "integral"\n'
            f"[reference]\nsteps = {json.dumps(steps)}\n[initial]\ntheta = 0.0\n"
            "[simulation]\nduration = 8.0\noutput_dt = 0.01\n"
        )
        query = "tracking=integral&ref_kind=ramp&ref_x=0.2&ref_start=1&ref_ramp=2&theta0=0&duration=8"
        nl = _open(page, f"{base}/?{query}")
        assert page.locator(".w-ref_ramp input").is_visible()
        sim = _simulate(ramp, tmp_path / "ramp")
        _same_final_state(nl, sim, rel=1e-9)  # the staircase's values here and on the page may differ in the last bit
        page.screenshot(path=str(Path(os.environ.get("STUDIO_SCREENSHOT_DIR", tmp_path)) / "studio-ramp.png"))
        assert not errors, errors
        assert not outside, outside
        assert proc.poll() is None


@pytest.mark.browser
@needs_browser
def test_studio_bad_input_keeps_the_last_good_result():
    server = studio_server("--scenario", "lqr-saturated")
    with server as (base, proc), browser_page(base) as (page, outside, errors):
        page.goto(base + "/")
        page.wait_for_selector("#studio-design", timeout=30000)
        page.wait_for_function(WAIT_REV, arg=["nonlinear", 0, QUIET_MS], polling="raf", timeout=30000)
        assert page.locator(".w-f_max input").input_value() == "5"  # the scenario's 5 N limit
        good = _design(page)
        rev = _rev(page, "linear")
        cases = [
            ("M", "-1", "plant", "parameter M", "1.42"),
            ("q_matrix", "1,0,0,0; 0,-1,0,0; 0,0,1,0; 0,0,0,1", "controller", "positive semidefinite", ""),
        ]
        for name, bad, field, words, fixed in cases:
            _type(page, name, bad)
            page.locator(f"#error-{field}").filter(has_text=words).wait_for(timeout=10000)
            assert _design(page) == good and _rev(page, "linear") == rev  # the last good result stays
            _change(page, lambda n=name, v=fixed: _type(page, n, v))
            assert page.locator(f"#error-{field}").inner_text() == ""
            rev = _rev(page, "linear")
            assert _design(page) == good
        # an unstable placed design
        page.locator(".w-controller select").select_option("place")
        deadline = time.monotonic() + 20
        while _design(page)["type"] != "place" and time.monotonic() < deadline:
            time.sleep(0.05)
        placed = _design(page)
        assert placed["type"] == "place"
        _change(page, lambda: _type(page, "poles", "1, -2, -3, -4"))
        page.locator("#error-controller").filter(has_text="unstable design").wait_for(timeout=10000)
        # an unstable design is drawn, not refused: its poles (the one placed at +1) and its verdict
        unstable = _design(page)
        assert unstable != placed and max(p[0] for p in unstable["closed_loop_poles"]) == pytest.approx(1.0)
        verdicts = json.loads(page.locator("#studio-verdicts").get_attribute("data-json"))
        assert verdicts["closed loop"].startswith("unstable")
        assert proc.poll() is None  # the server lives on
        assert not errors, errors
        assert not outside, outside
    # Ctrl-C stops the server with one line and status 130
    assert proc.returncode == 130
    assert proc.stdout.read().strip().splitlines()[-1] == "invpend: interrupted"


ALL_SHIPPED = sorted(__import__("invpend.app.scenarios", fromlist=["shipped"]).shipped())


@pytest.mark.parametrize("name", ALL_SHIPPED)
def test_every_shipped_scenario_runs_on_the_page_as_simulate_runs_it(name):
    """Each shipped scenario, opened on the page (its inputs, then the page's own scenario), ends its run in the
    final state of `invpend simulate`'s (the shipped file parsed by the library; run 2 s), or the page says what it
    left out and why: only a controller type the page does not have, or a study beside the run."""
    from invpend.app import scenarios
    from invpend.sim.loop import simulate

    data, _ = scenarios.read_toml(name, scenarios.shipped(), "scenario", "")
    left_out = core.not_shown(data)
    shipped = scenarios.load(name)
    if any(k.startswith("controller.type") for k in left_out):
        assert shipped.design.type not in core.CONTROLLER_TYPES
        assert f"the page has no {shipped.design.type} controller" in left_out[-1]
        return
    assert all(k.startswith("analysis.") and "the run is the same" in k for k in left_out), left_out
    page, _ = core.build_scenario(core.settings_from_scenario(data))
    for key in ("duration", "output_dt", "rtol", "atol"):
        assert getattr(page, key) == getattr(shipped, key), key
    assert np.array_equal(page.z0, shipped.z0)
    assert page.loop.disturbances == shipped.loop.disturbances
    assert page.loop.theta_limit == shipped.loop.theta_limit
    T = min(2.0, shipped.duration)
    kw = dict(duration=T, output_dt=shipped.output_dt, rtol=shipped.rtol, atol=shipped.atol)
    a, b = simulate(page.loop, page.z0, **kw), simulate(shipped.loop, shipped.z0, **kw)
    assert a.event == b.event
    np.testing.assert_allclose(a.z[-1], b.z[-1], rtol=1e-12, atol=1e-15)


def _scroll_width(page) -> list[int]:
    return page.evaluate("[document.documentElement.scrollWidth, document.documentElement.clientWidth]")


def _error(page, field: str) -> str:
    return page.locator(f"#error-{field}").inner_text()


@pytest.mark.browser
@needs_browser
def test_studio_fits_opens_pid_impulse_and_draws_bad_and_unstable_addresses(tmp_path):
    """`invpend studio --scenario pid-impulse`: the page's run ends in `invpend simulate`'s final state (its
    1 N s impulse kept), and the page fits 1366, 1600 and 1920 px with no horizontal scroll (screenshots in
    tmp_path, looked at).  An address with a bad value shows the starting inputs' result with the error beside
    the plant's inputs; an unstable PID is drawn (poles, +0.015 as `invpend pid` reports, and verdicts).
    Closing the tab mid-redraw leaves no warning on the server's terminal."""
    from invpend.app import scenarios

    ref = _simulate(scenarios.shipped()["pid-impulse"], tmp_path / "sim")
    server = studio_server("--scenario", "pid-impulse")
    with server as (base, proc), browser_page(base) as (page, outside, errors):
        for width in (1366, 1600, 1920):
            page.set_viewport_size({"width": width, "height": 900})
            nl = _open(page, base + "/")
            page.screenshot(path=str(tmp_path / f"studio-{width}.png"), full_page=True)
            scroll, client = _scroll_width(page)
            assert scroll <= client == width - (width - client), (width, scroll, client)
            assert scroll <= width, (width, scroll)
        _same_final_state(nl, ref)
        assert page.locator("#studio-design").count() == 1
        # a bad value in the address: the starting scenario's result, the error beside the plant's inputs
        nl = _open(page, base + "/?M=-1")
        assert "parameter M" in _error(page, "plant") and "showing the starting scenario's result" in _error(
            page, "plant"
        )
        _same_final_state(nl, ref)
        # an unstable PID (the starting scenario's plant, problem4-pid): drawn, with its poles and verdicts
        code, text = run_cli("pid", "--preset", "problem4-pid", "--kp", "80", "--ki", "0", "--kd", "20", "--json")
        assert code == 0
        unstable_pole = max(p[0] for p in json.loads(text)["T1_poles"])
        assert unstable_pole == pytest.approx(0.015, abs=5e-4)
        page.goto(base + "/?controller=pid&kp=80&ki=0&kd=20")
        page.wait_for_selector("#studio-design", timeout=30000)
        page.wait_for_function(WAIT_REV, arg=["linear", 0, QUIET_MS], polling="raf", timeout=30000)
        d = _design(page)
        assert d["type"] == "pid"
        assert max(p[0] for p in d["closed_loop_poles"]) == pytest.approx(unstable_pole, rel=1e-4)
        verdicts = json.loads(page.locator("#studio-verdicts").get_attribute("data-json"))
        assert verdicts["T1"].startswith("unstable")
        assert "unstable design" in _error(page, "controller") and "showing" not in _error(page, "controller")
        # closing the tab while a run is being sent
        _type(page, "duration", "20")
        page.close()
        time.sleep(3)
        assert proc.poll() is None
        assert not errors, errors
        assert not outside, outside
    out = proc.stdout.read()
    assert "Failed sending message" not in out and "WARNING" not in out, out


def test_a_tab_closed_mid_message_is_no_warning(caplog):
    """Bokeh's websocket handler sending to a tab closed meanwhile (its write raises WebSocketClosedError) logs
    "Failed sending message as connection was closed" as a warning; with the studio's filter it logs nothing,
    and its other warnings still pass."""
    import asyncio
    import logging

    from bokeh.server.views.ws import WSHandler
    from tornado.websocket import WebSocketClosedError

    from invpend._compat import bokeh_internals as studio

    class Closed:
        async def send(self, handler):
            raise WebSocketClosedError()

    studio.quiet_closed_tabs()
    studio.quiet_closed_tabs()  # once only
    ws = logging.getLogger("bokeh.server.views.ws")
    assert sum(isinstance(f, studio.ClosedTabFilter) for f in ws.filters) == 1
    with caplog.at_level(logging.WARNING, logger="bokeh.server.views.ws"):
        asyncio.run(WSHandler.send_message(object.__new__(WSHandler), Closed()))
        ws.warning("another warning")
    assert [r.getMessage() for r in caplog.records] == ["another warning"]


def test_with_patches_off_every_bokeh_internal_takes_its_public_fallback(monkeypatch, patch_module):
    """INVPEND_NO_PATCHES=1: no patch Serializer, no widget debounce, no wait on the socket locks, a paint shim
    that patches nothing; and the page still computes and draws (its first render, and a change)."""
    import asyncio

    import panel as pn

    from invpend._compat import bokeh_internals
    from invpend.studio import app

    monkeypatch.setenv("INVPEND_NO_PATCHES", "1")
    before = patch_module.Serializer
    assert bokeh_internals.inline_patch_arrays() is False and patch_module.Serializer is before
    w = pn.widgets.FloatInput(value=1.0)
    debounce = getattr(w, "_debounce", None)
    assert bokeh_internals.set_change_delay(w, 0) is False and getattr(w, "_debounce", None) == debounce
    assert "prototype" not in bokeh_internals.paint_shim_script()

    class Doc:  # a served document whose session would hold a lock forever
        session_context = type("Context", (), {"_session": object()})()

    asyncio.run(asyncio.wait_for(bokeh_internals.wait_for_writes(Doc()), 1.0))
    assert bokeh_internals.page_closed(Doc()) is False
    st = app.Studio(core.Settings())
    st.update(split=False)
    K = st.scenario.design.K
    st.widgets["q1"].value = 1.0  # not served: drawn at once
    assert st.settings.q1 == 1.0 and st.linear_rev == st.nonlinear_rev >= 2
    assert not np.allclose(st.scenario.design.K, K)


@pytest.mark.filterwarnings("ignore:Widget.name is deprecated:PendingDeprecationWarning")  # Panel 1.9
@pytest.mark.parametrize("settings", [core.START, core.START.replace(ts=0.02)], ids=["lqr", "sampled-lqr"])
def test_the_lqr_root_locus_is_drawn(settings):
    """The LQR's root locus (k L with the loop broken at the input; z-plane for a sampled loop) is drawn, one line
    per pole: from the open-loop poles of L at k = 0, the closed-loop poles (the roots of 1 + L) marked at k = 1;
    and the panel says which plane."""
    from invpend.studio import app

    st = app.Studio(settings)
    st.update(split=False)
    xs, ys = st.plots.src_rl.data["xs"], st.plots.src_rl.data["ys"]
    cl = np.asarray(st.plots.src_rl_k1.data["re"]) + 1j * np.asarray(st.plots.src_rl_k1.data["im"])
    L = st.scenario and core.linear_views(st.scenario).loop_gain
    A, B, C = (np.asarray(M) for M in (L.A, L.B, L.C))
    assert len(xs) == A.shape[0] >= 4 and all(len(x) == len(core.LOCUS_GAINS) for x in xs)
    at_0 = np.array([x[0] + 1j * y[0] for x, y in zip(xs, ys)])
    np.testing.assert_allclose(np.sort_complex(at_0), np.sort_complex(np.linalg.eigvals(A)), atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(cl), np.sort_complex(np.linalg.eigvals(A - B @ C)), atol=1e-9)
    assert ("L(z)" if settings.ts else "L(s)") in st.plots.fig_rl.title.text
