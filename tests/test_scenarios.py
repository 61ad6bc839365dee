"""Scenario files: validation, every shipped scenario, the simulate and diagram commands."""

import json

import control
import numpy as np
import pytest
from PIL import Image

from invpend.app import runner, scenarios
from invpend.app.scenarios import ScenarioError, parse
from invpend.cli import main
from invpend.design.pid import PID, angle_pid
from invpend.models import linear
from invpend.params import PRESETS

SHIPPED = [
    "lqr",
    "lqr-saturated",
    "pid-impulse",
    "double-pid-step",
    "open-loop",
    "digital-lqr",
    "swing-up",
    "tracking",
    "lqg-digital",
    "motor-lqr",
]


#: run by an optimiser in the Python sampled loop; tests/test_mpc.py runs and checks them
OPTIMISER_SHIPPED = ["mpc-constrained", "nmpc-swing-up", "trajopt-swing-up"]


def test_the_shipped_scenarios_are_the_documented_ones():
    assert sorted(scenarios.shipped()) == sorted(SHIPPED + OPTIMISER_SHIPPED)


@pytest.fixture(scope="module")
def runs():
    # full length: the longest shipped scenario simulates 15 s in milliseconds
    return {name: runner.run(scenarios.load(name)) for name in SHIPPED}


def test_lqr_catches_from_0_2(runs):
    r = runs["lqr"]
    assert r.trajectory.event is None
    assert abs(r.trajectory.z[-1, 0]) < 1e-3
    # the gain simulated is the LQR of the b = 0.1 model: check it against scipy's Riccati solver directly
    from scipy.linalg import solve_continuous_are

    sys = linear.linearize(PRESETS["problem4"])
    S = solve_continuous_are(sys.A, sys.B, np.eye(4), np.eye(1))
    np.testing.assert_allclose(-r.trajectory.loop.controller.Dc[:4], (sys.B.T @ S)[0], rtol=1e-8)  # u = -K z + ...


def test_saturated_lqr_reports_the_largest_caught_angle(runs):
    r = runs["lqr-saturated"]
    angle = r.max_caught_angle
    assert 0.2 < angle < 0.6
    loop = r.scenario.loop
    from invpend.sim.loop import caught, simulate

    assert caught(simulate(loop, [angle - 2e-3, 0, 0, 0], duration=10.0))
    assert not caught(simulate(loop, [angle + 2e-3, 0, 0, 0], duration=10.0))
    assert r.trajectory.max_abs_u == pytest.approx(5.0)


def test_pid_impulse_matches_the_linear_t1_t2(runs):
    # the nonlinear plant with a 1 ms, 1 N s pulse against python-control's impulse response of T1, T2
    r = runs["pid-impulse"]
    tr = r.trajectory
    pid = angle_pid(linear.linearize(PRESETS["problem4-pid"]), PID(100, 1, 30))
    t = tr.t[tr.t <= 5.0]
    phi = control.impulse_response(control.ss(pid.T1_min), timepts=t).outputs
    x = control.impulse_response(control.ss(pid.T2_min), timepts=t).outputs
    n = t.size
    # a 1 ms pulse acts like an impulse at its middle: compare with the impulse response 0.5 ms later
    shifted = np.interp(t - 0.5e-3, t, np.squeeze(phi), left=0.0)
    after = t > 0.01
    assert np.max(np.abs(tr.column("phi")[:n][after] - shifted[after])) < 2e-3 * np.max(np.abs(phi))
    assert tr.z[n - 1, 2] == pytest.approx(float(np.squeeze(x)[-1]), rel=5e-3)  # the cart drifts as T2 says


def test_double_pid_reaches_the_reference(runs):
    tr = runs["double-pid-step"].trajectory
    assert tr.event is None
    assert tr.z[-1, 2] == pytest.approx(0.2, abs=2e-3)
    assert np.min(tr.z[tr.t > 1.0, 2]) < 0  # non-minimum phase: first the wrong way


def test_open_loop_falls_and_says_when(runs):
    r = runs["open-loop"]
    s = r.summary()
    assert s["events"][0]["event"] == "fell" and 0.5 < s["events"][0]["time"] < 0.8
    assert not s["completed"]


def test_digital_lqr_is_close_to_the_continuous_one(runs):
    a, b = runs["lqr"].trajectory, runs["digital-lqr"].trajectory
    assert b.event is None
    assert np.max(np.abs(a.z[:, 0] - b.z[:, 0])) < 0.02


def test_summary_contents(runs):
    s = runs["lqr"].summary()
    for key in ("scenario", "events", "metrics", "max_abs_u", "final_state", "linear_comparison"):
        assert key in s
    assert s["scenario"]["controller"]["type"] == "lqr"
    assert s["metrics"]["theta"]["settling_time"] < 8.0  # caught and settled within the 10 s run
    csv = runs["lqr"].csv().splitlines()
    assert csv[0] == "t,theta,theta_dot,x,x_dot,u,d"
    assert len(csv) == 10001 + 1


BAD = [
    ({"bogus": 1}, "unknown key 'bogus'"),
    ({"controller": {"type": "lqr", "kp": 1, "zeta": 2}}, "unknown key 'controller.zeta'"),
    ({"controller": {"type": "fuzzy"}}, "controller.type must be one of"),
    ({"controller": {"type": "mpc"}}, "controller type 'mpc' needs sampling.time"),
    ({"plant": {"set": {"M": -1}}}, "parameter M"),
    ({"plant": {"set": {"q": 1}}}, "unknown key 'plant.set.q'"),
    ({"initial": {"theta": "big"}}, "initial.theta must be a finite number"),
    ({"simulation": {"duration": -1}}, "simulation.duration must be > 0"),
    ({"actuator": {"max_force": 0}}, "actuator.max_force must be > 0"),
    ({"controller": {"type": "lqr", "q_diag": [1, 1, 1]}}, "controller.q_diag must have 4 entries"),
    (
        {"controller": {"type": "lqr", "q": [[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}},
        "Q must be symmetric",
    ),
    ({"controller": {"type": "lqr", "r": 0}}, "controller.r must be > 0"),
    ({"controller": {"type": "gain"}}, "controller.K"),
    ({"noise": {"theta": 0.01}}, "noise needs a sampled controller"),
    ({"disturbance": [{"kind": "pulse", "width": 0}]}, "disturbance[0].width must be > 0"),
    ({"disturbance": [{"start": 1}]}, "disturbance[0].kind"),
    ({"sampling": {"time": 0.01, "delay": "yes"}}, "sampling.delay must be true or false"),
    ({"reference": {"steps": [[0, 1, 2]]}}, "reference.steps"),
    ({"reference": {"steps": [[1, 0.2], [1, 0.5]]}}, "strictly increasing"),
    ({"reference": {"steps": [[2, 0.2], [1, 0.5]]}}, "strictly increasing"),
    ({"disturbance": [{"kind": "impulse", "magnitude": 1}]}, "unknown key 'disturbance[0].magnitude'"),
    ({"disturbance": [{"kind": "pulse", "area": 1}]}, "unknown key 'disturbance[0].area'"),
    ({"disturbance": [{"kind": "step", "magnitude": 1e300}]}, "magnitude must be <="),
    ({"disturbance": [{"kind": "pulse", "start": 5, "width": 1e-16}]}, "too short to represent"),
    ({"disturbance": [{"kind": "series", "times": [0, 1], "values": [1]}]}, "same length"),
    ({"controller": {"type": "lqr", "kp": 1}}, "does not apply to controller type 'lqr'"),
    ({"controller": {"type": "lqr", "angle": {"kp": 1}}}, "does not apply"),
    ({"initial": {"theta_dot": 1, "phi_dot": 1}}, "theta_dot or phi_dot"),
    ({"noise": {"seed": -1}}, "noise.seed must be >= 0"),
    ({"controller": {"type": "lqr", "q": [[1, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}}, "rows of different"),
    ({"simulation": {"duration": 1e300}}, "simulation.duration must be <="),
    ({"controller": {"type": "lqr", "discrete": True}}, "needs sampling.time"),
    ({"controller": {"type": "swing-up"}, "sampling": {"time": 0.01}}, "continuous controller"),
    ({"controller": {"type": "place", "poles": [-1, -2, -3]}}, "4 poles"),
    ({"controller": {"type": "lqr", "tracking": "integral", "observer": {"type": "kalman"}}}, "integral tracking"),
]


@pytest.mark.parametrize("data,match", BAD)
def test_bad_scenarios_name_the_key(data, match):
    with pytest.raises(ScenarioError, match=match.replace("[", r"\[").replace("]", r"\]")):
        parse(data)


def test_malformed_toml_through_the_cli(capsys, tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[controller\ntype = 'lqr'\n")
    out = tmp_path / "out"
    assert main(["simulate", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not valid TOML" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    f.write_text("[controller]\ntype = 'lqr'\nfoo = 1\n")
    assert main(["simulate", str(f), "--out", str(out)]) == 2
    assert "unknown key 'controller.foo'" in capsys.readouterr().err and not out.exists()
    assert main(["simulate", "no-such-scenario", "--out", str(out)]) == 2
    assert "shipped scenarios" in capsys.readouterr().err


def test_simulate_cli_writes_everything(capsys, tmp_path):
    out = tmp_path / "out"
    assert main(["simulate", "double-pid-step", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["completed"] and summary["scenario"]["name"] == "double-pid-step"
    names = sorted(p.name for p in out.iterdir())
    assert names == ["compare.png", "diagram.png", "diagram.svg", "response.png", "summary.json", "trajectory.csv"]
    for png in ("compare.png", "diagram.png", "response.png"):
        with Image.open(out / png) as im:
            assert im.format == "PNG" and im.size[0] > 500
            assert len(im.convert("RGB").getcolors(maxcolors=100_000) or []) > 20
    assert (out / "diagram.svg").read_text().lstrip().startswith("<?xml")
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t,theta,theta_dot,x,x_dot,int_phi,int_e_x,u,d"


def test_final_reference_is_the_last_in_time(runs):
    sc = parse({"reference": {"steps": [[0, 0], [1, 0.1], [2, 0.3]]}, "simulation": {"duration": 12}})
    r = runner.run(sc)
    assert r.summary()["metrics"]["x"]["steady_state"] == pytest.approx(0.3)


def test_a_folder_named_like_a_shipped_scenario_does_not_hide_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "lqr").mkdir()
    assert scenarios.load("lqr").name == "lqr"


def test_swing_up_from_hanging_down(runs):
    r = runs["swing-up"]
    s = r.summary()["swing_up"]
    tr = r.trajectory
    assert tr.event is None
    assert s["handover"] is not None and s["swing_up_time"] is not None
    assert s["handover"]["time"] < s["swing_up_time"] < 12.0
    assert abs(tr.column("theta_wrapped")[-1]) < 1e-3 and abs(tr.z[-1, 1]) < 1e-2  # upright and staying
    assert np.all(np.abs(tr.column("theta_wrapped")[tr.t >= s["swing_up_time"]]) < 0.05)
    assert s["peak_force"] <= 10.0 + 1e-12  # the force limit holds
    assert s["peak_cart_excursion"] < 0.8 and s["stayed_on_track"]
    # the hand-over happens inside the catching region, latched: the force is the LQR's afterwards
    ho = s["handover"]
    assert abs(ho["theta"]) <= 0.35 + 1e-6 and abs(ho["theta_dot"]) <= 3.0 + 1e-6
    after = tr.t > ho["time"] + 1e-3
    K = -tr.loop.controller.Dc[:4]  # u = -K (z - z_ref): the gain the loop runs
    zw = tr.z[after].copy()
    zw[:, 0] = np.arctan2(np.sin(zw[:, 0]), np.cos(zw[:, 0]))
    np.testing.assert_allclose(tr.u[after], np.clip(-zw @ K, -10, 10), atol=1e-9)


def test_swing_up_force_is_the_energy_law_before_the_hand_over(runs):
    """Before the hand-over the force is Astrom and Furuta's law, written out here from the scenario
    file's gains: the cart acceleration clip(k E sign(theta' cos theta), +-a_max) - kx x - kv x', turned
    into a force by the cart equation, limited to 10 N; and it brings the energy E to zero."""
    tr = runs["swing-up"].trajectory
    p = tr.loop.params
    k, a_max, kx, kv = 8.0, 8.0, 2.0, 2.0
    before = tr.t < tr.switch_time - 1e-3
    th, thd, x, xd = tr.z[before].T
    J = p.I + p.m * p.l**2
    E = 0.5 * J * thd**2 + p.m * p.g * p.l * (np.cos(th) - 1.0)
    a = np.clip(k * E * np.where(thd * np.cos(th) >= 0, 1.0, -1.0), -a_max, a_max) - kx * x - kv * xd
    thdd = (p.m * p.g * p.l * np.sin(th) - p.c * thd - p.m * p.l * np.cos(th) * a) / J
    F = (p.M + p.m) * a + p.m * p.l * (np.cos(th) * thdd - np.sin(th) * thd**2) + p.b * xd
    assert before.sum() > 5000  # seconds of swinging
    np.testing.assert_allclose(tr.u[before], np.clip(F, -10.0, 10.0), atol=1e-9)
    assert np.count_nonzero(np.diff(np.sign(thd * np.cos(th)))) >= 6  # the law's switches are in the run
    assert E[0] == pytest.approx(-2 * p.m * p.g * p.l) and abs(E[-1]) < 0.05 * abs(E[0])  # hanging -> upright


def test_simulate_list(capsys):
    assert main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out
    for name in SHIPPED:
        assert name in out


def _texts(fig):
    return " ".join(t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text")))


def test_diagram_shows_the_loop_that_runs():
    from invpend.plotting.diagram import diagram_figure

    sc = scenarios.load("lqr")
    plain = _texts(diagram_figure(sc.loop, design=sc.design))
    assert "LQR gain" in plain and "saturation" not in plain and "zero-order hold" not in plain
    # the gain that is simulated: the LQR of the scenario's model (Q = I, R = 1), from scipy's Riccati solver
    from scipy.linalg import solve_continuous_are

    sys = linear.linearize(PRESETS["problem4"])
    K = (sys.B.T @ solve_continuous_are(sys.A, sys.B, np.eye(4), np.eye(1)))[0]
    assert "K = [" + ", ".join(f"{k:.4g}" for k in K) + "]" in plain  # 4 significant digits
    sc = scenarios.load("lqr-saturated")
    sat = _texts(diagram_figure(sc.loop, design=sc.design))
    assert "saturation" in sat and "±5 N" in sat
    sc = scenarios.load("digital-lqr")
    dig = _texts(diagram_figure(sc.loop, design=sc.design))
    assert "zero-order hold" in dig and "Ts = 10 ms" in dig and "sampler" in dig
    sc = scenarios.load("double-pid-step")
    dbl = _texts(diagram_figure(sc.loop, design=sc.design))
    assert "cart PID" in dbl and "angle PID" in dbl and "Kp=-10.5" in dbl


def test_diagram_cli(capsys, tmp_path):
    for ext in ("png", "svg"):
        f = tmp_path / f"loop.{ext}"
        assert main(["diagram", "lqr", "--out", str(f)]) == 0
        assert f.stat().st_size > 5000
    assert main(["diagram", "lqr", "--out", str(tmp_path / "loop.jpg")]) == 2
