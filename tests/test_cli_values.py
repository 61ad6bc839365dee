"""The commands checked for a correct value, not only for their shape: through ``invpend.cli.main``
with ``--out`` given, against a computation written here (solve_ivp with the controller written out,
scipy's Riccati solution, the trajectory at a frame's time, the same scenarios simulated).

``identify`` is checked so in tests/test_identify.py (its intervals bracket the true values)."""

import contextlib
import csv
import io
import json
import math

import numpy as np
import pytest
from PIL import Image
from scipy.integrate import solve_ivp

from invpend.cli import main

from .conftest import served_studio
from .test_scenarios_independent import AB, P4, lqr_gain, rhs

LQR_TOML = """\
[plant]
preset = "problem4"
[controller]
type = "lqr"
q_diag = [10.0, 1.0, 5.0, 1.0]
r = 0.5
[initial]
theta = 0.25
x = 0.1
[simulation]
duration = 3.0
output_dt = 0.01
"""


def _main(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    assert code == 0, err.getvalue()[-2000:]
    return out.getvalue()


def _strict(text):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))


def test_simulate_final_state_and_csv_against_solve_ivp(tmp_path):
    f = tmp_path / "lqr.toml"
    f.write_text(LQR_TOML)
    s = _strict(_main("simulate", f, "--out", tmp_path / "out", "--json"))
    K = lqr_gain(*AB(), np.diag([10.0, 1.0, 5.0, 1.0]), np.array([[0.5]]))
    t = np.linspace(0.0, 3.0, 301)
    ref = solve_ivp(
        rhs(P4, lambda t, z: -K @ z), (0, 3.0), [0.25, 0, 0.1, 0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t
    ).y.T
    final = s["final_state"]
    assert s["final_time"] == pytest.approx(3.0)
    np.testing.assert_allclose([final[k] for k in ("theta", "theta_dot", "x", "x_dot")], ref[-1], rtol=0, atol=1e-8)
    with open(tmp_path / "out" / "trajectory.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 301
    got = np.array([[float(r[k]) for k in ("t", "theta", "theta_dot", "x", "x_dot", "u")] for r in rows])
    np.testing.assert_allclose(got[:, 0], t, atol=1e-12)
    np.testing.assert_allclose(got[:, 1:5], ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(got[:, 5], -ref @ K, rtol=0, atol=1e-7)  # u = -K z, the printed force


def test_diagram_shows_the_gain_of_the_scenario(tmp_path):
    """The SVG's text is the design's: K from scipy's Riccati solution for the file's Q and R, 4 digits."""
    f = tmp_path / "lqr.toml"
    f.write_text(LQR_TOML)
    _main("diagram", f, "--out", tmp_path / "loop.svg")
    svg = (tmp_path / "loop.svg").read_text(encoding="utf-8")
    K = lqr_gain(*AB(), np.diag([10.0, 1.0, 5.0, 1.0]), np.array([[0.5]]))
    assert "K = [" + ", ".join(f"{k:.4g}" for k in K) + "]" in svg.replace("&#45;", "-").replace("−", "-")


def _rod_angle_and_cart(frame: Image.Image):
    """The rod's angle from upright [rad] (positive towards +x) and the cart's centre [px] in one frame:
    the rod's pixels (its red) from the cart's centre to the farthest of them; the axes are equal-aspect."""
    rgb = np.asarray(frame.convert("RGB"), dtype=float)
    rod = np.linalg.norm(rgb - [176, 58, 46], axis=2) < 40  # "#b03a2e"
    cart = np.linalg.norm(rgb - [74, 111, 165], axis=2) < 40  # "#4a6fa5"
    cy, cx = (np.mean(a) for a in np.nonzero(cart))
    ry, rx = np.nonzero(rod)
    far = np.argmax((rx - cx) ** 2 + (ry - cy) ** 2)
    return math.atan2(rx[far] - cx, cy - ry[far]), cx, math.hypot(rx[far] - cx, ry[far] - cy)


def test_animation_frames_show_the_trajectory_at_their_time(tmp_path):
    """The swing-up, 3 s at 5 frames a second: in frames 0, 5, 10, 13 the rod's angle is the
    simulated angle at the frame's time (to a few pixels' worth), the cart has moved by x(t)."""
    from invpend.app import scenarios
    from invpend.sim.loop import simulate

    out = tmp_path / "a.gif"
    _main("animate", "swing-up", "--out", out, "--fps", "5", "--duration", "3", "--no-plots", "--quiet")
    sc = scenarios.load("swing-up")
    tr = simulate(sc.loop, sc.z0, duration=3.0, output_dt=0.001)
    with Image.open(out) as im:
        assert im.n_frames == 16
        im.seek(0)
        th0, cx0, reach = _rod_angle_and_cart(im)
        px_per_m = reach / (2 * sc.loop.params.l + 0.006)  # the rod is 2 l long, its round cap ~3 mm beyond
        for k in (0, 5, 10, 13):
            im.seek(k)
            th, cx, _ = _rod_angle_and_cart(im)
            t = k / 5
            want = float(np.interp(t, tr.t, tr.z[:, 0]))
            d = math.remainder(th - want, 2 * math.pi)
            assert abs(d) < 0.06, (k, th, want)
            x = float(np.interp(t, tr.t, tr.z[:, 2]))
            assert (cx - cx0) / px_per_m == pytest.approx(x - sc.z0[2], abs=0.01), k
    assert np.ptp(tr.z[:, 2]) > 0.1 and np.ptp(tr.z[:, 0]) > 1.0  # the frames show motion


def test_mpc_study_table_is_the_scenarios_simulated(tmp_path, monkeypatch):
    """The study's swing-up table against the three scenarios simulated here (the metrics computed
    here from the trajectories); the study shortened to the nominal plant and a 2-point ROA grid."""
    import functools

    from invpend.app import scenarios
    from invpend.documents import mpc_study as st
    from invpend.sim.loop import simulate

    monkeypatch.setattr(st, "swing_up_comparison", functools.partial(st.swing_up_comparison, scales=(1.0,)))
    monkeypatch.setattr(st, "roa_comparison", functools.partial(st.roa_comparison, [0.0, 0.3], [0.0], duration=1.0))
    s = _strict(_main("mpc-study", "--out", tmp_path / "study", "--json"))
    assert set(s["swing_up"]) == set(st.SWING_UP)
    for method, name in st.SWING_UP.items():
        row = s["swing_up"][method]
        assert row["scenario"] == name
        sc = scenarios.load(name)
        tr = simulate(sc.loop, sc.z0, duration=sc.duration, output_dt=sc.output_dt)  # as invpend simulate runs it
        # the largest force: the rows' or, for the energy swing-up, the catching LQR's first at the hand-over
        assert np.max(np.abs(tr.u)) - 1e-12 <= row["peak_force_N"] <= np.max(np.abs(tr.u)) + 0.25
        assert row["peak_force_N"] == pytest.approx(tr.max_abs_u, rel=1e-9)
        assert row["peak_force_N"] <= sc.loop.u_max + 1e-9
        assert row["cart_excursion_m"] == pytest.approx(np.max(np.abs(tr.z[:, 2])), rel=1e-9)
        energy = float(np.sum((tr.u[1:] ** 2 + tr.u[:-1] ** 2) / 2 * np.diff(tr.t)))
        assert row["control_energy_N2s"] == pytest.approx(energy, rel=1e-9)
        theta = np.arctan2(np.sin(tr.z[:, 0]), np.cos(tr.z[:, 0]))
        last_out = np.flatnonzero(np.abs(theta) >= 0.05)[-1]
        assert row["time_to_upright_s"] == pytest.approx(tr.t[last_out + 1], abs=1e-9)
        assert row["mass x1"] == {"caught": True, "time_to_upright_s": row["time_to_upright_s"]}
    caught = s["region_of_attraction"]["caught_fraction"]
    assert len(caught) == 3 and all(v == 0.5 for v in caught.values())  # upright caught, 0.3 rad with 5 N not


def _sig(value: float, digits: int) -> float:
    """Half a unit in the last of ``digits`` significant digits: the rounding of a printed number."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - digits + 1)


def test_report_quotes_the_gain_and_the_run(tmp_path):
    """The report's section on the lqr scenario quotes the LQR gain of scipy's Riccati solution and
    the final state solve_ivp gives for the same loop, each to the digits it prints."""
    import re

    out = tmp_path / "rep"
    _main("report", "--scenario", "lqr", "--out", out, "--quiet")
    md = (out / "report.md").read_text(encoding="utf-8")
    section = md[md.index("| K (u = ") :]
    printed_K = [float(v) for v in section.split("\n", 1)[0].split("|")[2].split(",")]
    K = lqr_gain(*AB(), np.eye(4), np.eye(1))
    for got, want in zip(printed_K, K, strict=True):
        assert abs(got - want) <= _sig(got, 5) + 1e-12, (printed_K, K)
    ref = solve_ivp(rhs(P4, lambda t, z: -K @ z), (0, 10.0), [0.2, 0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-12)
    for name, want in zip(("theta", "theta_dot", "x", "x_dot"), ref.y[:, -1]):
        got = float(re.search(rf"^\| final {name} \| ([-0-9.e+]+) \|", section, re.M).group(1))
        assert abs(got - want) <= _sig(got, 5) * 1.01, (name, got, want)
    with Image.open(next(out.glob("report_files/*.png"))) as im:
        assert im.size[0] > 300


def test_studio_serves_the_gain_of_the_scenario_it_was_started_with():
    """``invpend studio --scenario lqr`` on 127.0.0.1: the session's document (pulled over the
    server's websocket as a browser would) carries the design record, whose K is scipy's Riccati gain."""
    import html
    import re

    with served_studio("--scenario", "lqr") as session:
        models = session.document.models
        texts = [m.text for m in models if type(m).__name__ == "HTML" and "studio-design" in m.text]
    assert len(texts) == 1
    payload = html.unescape(html.unescape(re.search(r"data-json=(&quot;|\")(.*?)\1", texts[0]).group(2)))
    design = json.loads(payload)
    K = lqr_gain(*AB(), np.eye(4), np.eye(1))
    assert design["type"] == "lqr"
    np.testing.assert_allclose(design["K"], K, rtol=1e-9)
