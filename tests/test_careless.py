"""Issue 10: what a careless user finds.  Each test here failed before its fix.

The Ctrl-C tests are in test_careless_interrupts.py, the fuzzer in test_careless_fuzz.py.
"""

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from invpend.app import scenarios
from invpend.cli import main


def strict_loads(text: str):
    """json.loads that refuses NaN, Infinity and -Infinity (what a strict parser does)."""

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code, err, match: str) -> None:
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("invpend: error: "), err
    assert match in err, err


# ---- metrics that are not reached ------------------------------------------------------------


def test_a_late_reference_step_is_not_reached_rather_than_a_crash(capsys, tmp_path):
    sc = tmp_path / "late.toml"
    sc.write_text(
        'controller = { type = "lqr" }\nreference = { steps = [[0, 0], [6, 0.2]] }\nsimulation = { duration = 8.0 }\n'
    )
    code, out, err = run(capsys, "simulate", sc, "--out", tmp_path / "o", "--json")
    assert code == 0, err
    x = strict_loads(out)["metrics"]["x"]
    assert x["rise_time"] is None and x["settling_time"] is None and x["overshoot"] is None
    assert x["note"].startswith("not reached") and x["steady_state"] == 0.2
    assert strict_loads((tmp_path / "o" / "summary.json").read_text()) == strict_loads(out)


@pytest.mark.parametrize("name", ["tracking", "double-pid-step"])
def test_shipped_steps_cut_short_are_not_reached(name):
    from invpend.app import runner

    m = runner.run(scenarios.load(name), duration=2.0).summary()["metrics"]["x"]
    assert m["rise_time"] is None and "not reached" in m["note"]


def test_metrics_of_a_response_that_reaches_its_target_are_unchanged():
    """The guard does not touch a response that crosses both rise-time levels (python-control's numbers)."""
    import control

    from invpend.analysis import response_metrics

    t = np.linspace(0, 10, 2001)
    y = 0.2 * (1 - np.exp(-t))
    m = response_metrics(t, y, kind="step", steady_state=0.2)
    info = control.step_info(y, timepts=t, final_output=0.2)
    assert m.rise_time == pytest.approx(info["RiseTime"]) and m.rise_time == pytest.approx(np.log(9), abs=0.01)


def test_a_step_at_infinity_is_a_clear_error(capsys, tmp_path):
    sc = tmp_path / "inf.toml"
    sc.write_text('controller = { type = "lqr" }\nreference = { steps = [[0, 0], [inf, 0.2]] }\n')
    code, out, err = run(capsys, "simulate", sc, "--out", tmp_path / "o")
    one_line_error(code, err, "reference.steps")
    assert not (tmp_path / "o").exists() and out == ""


# ---- strict JSON -----------------------------------------------------------------------------


def test_non_finite_numbers_become_null_with_the_reason():
    from invpend.writers.outputs import dumps

    data = strict_loads(dumps({"a": float("inf"), "b": [1.0, float("nan")], "c": np.float64(2.5), "d": None}))
    assert data["a"] is None and "infinity" in data["a_note"]
    assert data["b"] == [1.0, None] and "NaN" in data["b_note"]
    assert data["c"] == 2.5 and data["d"] is None and "d_note" not in data


def test_an_overflowing_run_writes_strict_json(capsys, tmp_path):
    text = scenarios.shipped()["lqg-digital"].read_text()
    text = text.replace("x = 0.001", "x = 1e308").replace("duration = 8.0", "duration = 0.5")
    sc = tmp_path / "noisy.toml"
    sc.write_text(text)
    code, out, err = run(capsys, "simulate", sc, "--out", tmp_path / "o", "--json")
    assert code == 0, err
    s = strict_loads(out)
    assert s["max_abs_u"] is None and "not a finite number" in s["max_abs_u_note"]
    strict_loads((tmp_path / "o" / "summary.json").read_text())


# ---- scenarios that say too little, parameters that say too much ------------------------------


@pytest.mark.parametrize("text", ["", 'name = "x"\n', 'name = "x"\n[controller]\n'])
def test_a_scenario_must_say_its_controller(capsys, tmp_path, text):
    sc = tmp_path / "s.toml"
    sc.write_text(text)
    code, out, err = run(capsys, "simulate", sc, "--out", tmp_path / "o")
    one_line_error(code, err, "a scenario must say at least its controller")
    assert not (tmp_path / "o").exists()


def test_absurd_parameters_fail_before_computing_without_warnings(capsys, tmp_path):
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        code, _, err = run(capsys, "lqr", "--set", "M=1e308")
    one_line_error(code, err, "parameter M")
    assert not seen, [str(w.message) for w in seen]
    sc = tmp_path / "big.toml"
    sc.write_text('controller = { type = "lqr" }\nplant = { set = { m = 1e-300 } }\n')
    code, _, err = run(capsys, "simulate", sc, "--out", tmp_path / "o")
    one_line_error(code, err, "parameter m")


def test_no_warning_reaches_the_terminal():
    """A real terminal: a subprocess with Python's default warning filters."""
    p = subprocess.run(
        [sys.executable, "-m", "invpend.cli", "lqr", "--set", "M=1e308"], capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.splitlines() == [
        "invpend: error: parameter M (cart mass [kg]) must lie in [1e-06, 1e+06], got 1e+308"
    ]


# ---- files ---------------------------------------------------------------------------------


def test_every_output_honours_the_umask(capsys, tmp_path):
    old = os.umask(0o027)
    try:
        assert main(["export-gains", "lqr", "--out", str(tmp_path / "g.json")]) == 0
        assert main(["export-gains", "lqr", "--format", "c", "--out", str(tmp_path / "g.h")]) == 0
        assert main(["derive", "--format", "text", "--out", str(tmp_path / "d.txt")]) == 0
        assert main(["diagram", "lqr", "--out", str(tmp_path / "d.png")]) == 0
    finally:
        os.umask(old)
    capsys.readouterr()
    for name in ("g.json", "g.h", "d.txt", "d.png"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o640, name
    strict_loads((tmp_path / "g.json").read_text())


def test_a_file_on_the_out_path_and_a_folder_as_scenario_are_named(capsys, tmp_path):
    (tmp_path / "afile").write_text("x")
    code, _, err = run(capsys, "simulate", "lqr", "--out", tmp_path / "afile" / "sub")
    one_line_error(code, err, "afile' is a file, not a folder")
    code, _, err = run(capsys, "export-gains", "lqr", "--out", tmp_path / "afile" / "g.json")
    one_line_error(code, err, "afile' is a file, not a folder")
    (tmp_path / "adir").mkdir()
    code, _, err = run(capsys, "simulate", tmp_path / "adir", "--out", tmp_path / "o")
    one_line_error(code, err, "is a folder: give a scenario TOML file")
    assert err.count(str(tmp_path / "adir")) == 1


# ---- sweeps ----------------------------------------------------------------------------------


def test_sweep_prints_a_readable_summary(capsys, tmp_path):
    spec = tmp_path / "g.toml"
    spec.write_text(
        'kind = "gains"\n[scenario]\ncontroller = { type = "lqr" }\nsimulation = { duration = 10.0 }\n'
        "[gains]\nq_theta = [1, 10, 2]\nr = [0.5, 1, 2]\n"
    )
    code, out, err = run(capsys, "sweep", spec, "--out", tmp_path / "o")
    assert code == 0, err
    assert out.startswith("== sweep g (gains) ==\nruns: 4 of 4 finished\n")
    assert "best: q_theta = " in out and "{" not in out and "written:" in out


def test_the_angle_only_pid_catches_nothing(capsys, tmp_path):
    """The islands: from theta0 = -0.06 rad, theta_dot0 = 0.5 rad/s the PID's cart passes through rest at
    t = 10 s while accelerating at g * theta (theta is held at 1.5e-4 rad); it was counted as caught."""
    from invpend.app import sweeps
    from invpend.design.pid import PID, angle_pid
    from invpend.models.linear import linearize
    from invpend.params import PRESETS

    spec = tmp_path / "island.toml"
    spec.write_text(
        'kind = "roa"\n[scenario]\ncontroller = { type = "lqr" }\nsimulation = { duration = 10.0 }\n'
        '[roa]\ntheta = [-0.06, -0.06, 1]\ntheta_dot = [0.5, 0.5, 1]\ncontrollers = ["pid", "lqr"]\n'
    )
    code, out, err = run(capsys, "sweep", spec, "--out", tmp_path / "o", "--json")
    assert code == 0, err
    s = strict_loads(out)
    roa = s["region_of_attraction"]
    assert roa["pid, max force none"]["caught_fraction_of_grid"] == 0.0
    assert roa["lqr, max force none"]["caught_fraction_of_grid"] == 1.0
    # the reason, independently: T2's slowest pole from the transfer functions (design.pid), 1/4245 s
    slow = max(p.real for p in angle_pid(linearize(PRESETS["problem4"]), PID(100.0, 1.0, 30.0)).T2_poles if p.real < 0)
    assert -1.0 / s["slowest_motion_mode_time_constant_s"]["pid"] == pytest.approx(slow, rel=1e-6)
    rows = (tmp_path / "o" / "results.csv").read_text().splitlines()
    assert rows[1].split(",")[4] == "False"  # the csv says the same
    assert sweeps.CAUGHT_MEANS in json.dumps(s)


# ---- figures -------------------------------------------------------------------------------


def test_pid_impulse_force_panel_shows_the_controller_force():
    from invpend.plotting.simulation import trajectory_figure
    from invpend.sim.loop import simulate

    sc = scenarios.load("pid-impulse")
    tr = simulate(sc.loop, sc.z0, duration=1.0, output_dt=1e-3)
    fig = trajectory_figure(tr, sc.name)
    force, right = fig.axes[2], fig.axes[3]
    lo, hi = force.get_ylim()
    assert hi - lo < 3 * np.abs(tr.u).max()  # scaled to the controller's ~24 N
    assert right.get_ylim()[1] >= 1000 and "disturbance" in right.get_ylabel()


def _renderer(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig).draw()
    return fig.canvas.get_renderer()


def test_digital_observer_diagram_is_discrete_has_u_and_fits_its_box():
    from matplotlib.patches import FancyBboxPatch

    from invpend.plotting.diagram import BOX_H, diagram_figure

    sc = scenarios.load("lqg-digital")
    fig = diagram_figure(sc.loop, design=sc.design)
    ax = fig.axes[0]
    r = _renderer(fig)
    (text,) = [t for t in ax.texts if "observer" in t.get_text()]
    assert "x̂[k+1] = Φ x̂[k] + Γ u[k]" in text.get_text() and "x̂'" not in text.get_text()
    tb = text.get_window_extent(r)
    box = [p for p in ax.patches if isinstance(p, FancyBboxPatch) and p.get_window_extent(r).contains(*tb.p0)]
    bb = box[0].get_window_extent(r)
    margin = 4  # pixels between the text and the box edge
    assert bb.x0 + margin < tb.x0 and tb.x1 < bb.x1 - margin
    # an arrow ends on the observer's top edge: the force u it predicts with
    (y_obs,) = {p.get_y() + p.get_height() / 2 for p in box}
    tops = [a for a in ax.texts if hasattr(a, "xy") and abs(a.xy[1] - (y_obs + BOX_H / 2)) < 0.05]
    assert tops


def test_estimate_titles_say_what_the_error_is_and_its_unit():
    from invpend.plotting.simulation import estimate_figure
    from invpend.sim.loop import simulate

    sc = scenarios.load("lqg-digital")
    fig = estimate_figure(simulate(sc.loop, sc.z0, duration=1.0, output_dt=1e-3), sc.name)
    titles = [a.get_title() for a in fig.axes]
    assert [t.rsplit(" ", 1)[-1] for t in titles] == ["rad", "rad/s", "m", "m/s"]
    assert all("last 10 %" in t and "|estimate − true|" in t for t in titles)
    assert "error" not in fig.get_suptitle()
    # every title inside the figure and clear of its neighbour (they ran off the right edge, cut to "0.035 ra")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    r = FigureCanvasAgg(fig).get_renderer()
    fig.draw_without_rendering()
    boxes = [ax.title.get_window_extent(r) for ax in fig.axes]
    width = fig.get_window_extent(r).x1
    assert all(b.x0 >= 0 and b.x1 <= width for b in boxes)
    assert boxes[0].x1 < boxes[1].x0 and boxes[2].x1 < boxes[3].x0


def test_animation_labels_are_clear_of_the_track_ends():
    from invpend.plotting.animation import _Scene
    from invpend.sim.loop import simulate

    sc = scenarios.load("swing-up")
    tr = simulate(sc.loop, sc.z0, duration=2.0, output_dt=0.01)
    scene = _Scene(tr, plots=True, title=sc.name, dpi=60)
    scene.draw(1.0)
    r = _renderer(scene.fig)
    labels = [scene.time_text.get_window_extent(r), scene.force_text.get_window_extent(r)]
    ends = [ln.get_window_extent(r) for ln in scene.ax.lines if ln.get_linestyle() == "--"]
    assert len(ends) == 2
    assert not any(e.overlaps(lab) for e in ends for lab in labels)


def test_docs_gifs_last_as_long_as_their_scenarios():
    from pathlib import Path

    from PIL import Image

    media = Path(__file__).parents[1] / "docs" / "media"
    for gif, name in (("lqr-catch.gif", "lqr"), ("swing-up.gif", "swing-up")):
        im = Image.open(media / gif)
        total, frames = 0, 0
        for k in range(im.n_frames):
            im.seek(k)
            total += im.info["duration"]
            frames += 1
        delay = total / frames
        assert abs(total / 1000 - scenarios.load(name).duration) <= delay / 1000 + 1e-9, (gif, total)


def test_report_renders_emphasis_aligns_text_left_and_numbers_figures_from_one():
    from matplotlib.figure import Figure

    from invpend.documents.report import Report

    rep = Report()
    rep.formula(r"x^2")
    rep.p("an *emphasised* word and **strong** words, not 2*3*4")
    rep.table(["quantity", "value"], [["outcome", "completed"], ["max |u| [N]", "24.1"], ["pole", "-1.2 + 3j"]])
    rep.figure(Figure(), "a figure")
    html = rep.html("t")
    assert "<em>emphasised</em>" in html and "<strong>strong</strong>" in html and "2*3*4" in html
    assert "<td>completed</td>" in html and '<td class="num">24.1</td>' in html
    assert '<td class="num">-1.2 + 3j</td>' in html and "<td>max |u| [N]</td>" in html
    _, images = rep.markdown()
    assert sorted(images) == ["figure-01.png"]


def test_a_run_with_more_samples_than_memory_is_refused(capsys, tmp_path):
    sc = tmp_path / "long.toml"
    sc.write_text('controller = { type = "lqr" }\nsimulation = { duration = 1e6 }\n')  # 1e9 rows at 1 ms
    code, out, err = run(capsys, "simulate", sc, "--out", tmp_path / "o")
    one_line_error(code, err, "output samples")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["model", "--set", "b=0"],
        ["model", "--input", "acceleration", "--convention", "seed000"],
        ["lqr", "--set", "b=0", "--r", "1e-9"],
        ["pid", "--kp", "0", "--kd", "0", "--ki", "0"],
        ["pid", "--set", "b=0", "--tau", "0.01"],
        ["export-gains", "lqg-digital"],
    ],
)
def test_every_printed_json_is_strict(capsys, args):
    code, out, err = run(capsys, *args, *(["--json"] if args[0] != "export-gains" else []))
    assert code == 0 and err == "", err
    strict_loads(out)


def test_ctrl_c_inside_a_compiled_call_is_an_interrupt(monkeypatch, capsys):
    """Ctrl-C during a numba call surfaces as SystemError caused by KeyboardInterrupt (seen in CI):
    it is still one line and exit 130, not a traceback."""
    from invpend import cli

    def compiled_call_interrupted(ns):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError(
                "CPUDispatcher(<function simulate_core>) returned a result with an exception set"
            ) from exc

    monkeypatch.setitem(cli.COMMANDS, "lqr", compiled_call_interrupted)
    assert cli.main(["lqr"]) == 130
    err = capsys.readouterr().err
    assert err == "invpend: interrupted\n"

    def other_system_error(ns):
        raise SystemError("a real bug")

    monkeypatch.setitem(cli.COMMANDS, "lqr", other_system_error)
    with pytest.raises(SystemError, match="a real bug"):
        cli.main(["lqr"])
