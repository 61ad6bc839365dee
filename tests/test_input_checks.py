"""Issue 26: what is certainly a mistake is refused in one line with exit status 2 (a disturbance
that starts when the run is over; poles placed in the right half-plane unless the file says
``allow_unstable = true``); a result that is an artefact of the settings (a region-of-attraction
sweep too short to settle) says so in one line."""

import json

import pytest

from invpend.app import scenarios, sweeps
from invpend.cli import main


def _run(tmp_path, capsys, text, *extra):
    f = tmp_path / "s.toml"
    f.write_text(text)
    capsys.readouterr()
    rc = main(["simulate", str(f), "--out", str(tmp_path / "out"), *extra])
    out, err = capsys.readouterr()
    return rc, out, err


def _refused(tmp_path, capsys, text, *words):
    rc, out, err = _run(tmp_path, capsys, text)
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1, (rc, out, err)
    assert "Traceback" not in err and all(w in err for w in words), err
    assert not (tmp_path / "out").exists()  # no partial output


@pytest.mark.parametrize(
    ("table", "start"),
    [
        ('kind = "pulse"\nstart = 20.0\nmagnitude = 1.0', "20"),
        ('kind = "step"\nstart = 10.0\nmagnitude = 1.0', "10"),  # at the end: [0, duration) never reaches it
        ('kind = "impulse"\nstart = 12.5\narea = 1.0', "12.5"),
        ('kind = "series"\ntimes = [11.0, 12.0]\nvalues = [1.0, 0.0]', "11"),
    ],
)
def test_a_disturbance_after_the_end_of_the_run_is_refused(tmp_path, capsys, table, start):
    text = f'[controller]\ntype = "lqr"\n[simulation]\nduration = 10.0\n[[disturbance]]\n{table}\n'
    _refused(tmp_path, capsys, text, "disturbance 1", f"starts at {start} s", "simulation.duration = 10 s")


def test_a_disturbance_inside_the_run_is_taken():
    spec = {"controller": {"type": "lqr"}, "simulation": {"duration": 2.0}}
    sc = scenarios.parse(spec | {"disturbance": [{"kind": "pulse", "start": 1.999, "magnitude": 1.0, "width": 0.1}]})
    assert sc.loop.disturbances[0].start == 1.999
    with pytest.raises(scenarios.ScenarioError, match="disturbance 2 \\(step\\) starts at 2 s"):
        scenarios.parse(spec | {"disturbance": [{"kind": "step", "start": 0.5}, {"kind": "step", "start": 2.0}]})


PLACE = '[controller]\ntype = "place"\npoles = {poles}\n{extra}[simulation]\nduration = 1.0\n'


@pytest.mark.parametrize(
    ("poles", "named"),
    [
        ("[1, 2, 3, 4]", "1, 2, 3, 4"),
        ("[[0.5, 2.0], [0.5, -2.0], -3, -4]", "0.5+2j, 0.5-2j"),
        ("[-1, -2, -3, 0.1]", "0.1"),
    ],
)
def test_poles_placed_in_the_right_half_plane_are_refused(tmp_path, capsys, poles, named):
    text = PLACE.format(poles=poles, extra="")
    _refused(tmp_path, capsys, text, f"controller.poles: {named} in the right half-plane", "allow_unstable = true")


def test_right_half_plane_observer_poles_are_refused(tmp_path, capsys):
    text = PLACE.format(poles="[-2, -3, -4, -5]", extra='observer = { type = "place", poles = [-10, -11, 12, -13] }\n')
    _refused(tmp_path, capsys, text, "controller.observer.poles: 12 in the right half-plane")


def test_allow_unstable_runs_the_unstable_loop(tmp_path, capsys):
    text = PLACE.format(poles="[1, 2, 3, 4]", extra="allow_unstable = true\n") + "[initial]\ntheta = 0.05\n"
    rc, out, err = _run(tmp_path, capsys, text, "--json")
    assert rc == 0 and err == ""
    summary = json.loads(out[: out.rindex("}") + 1])
    assert not summary["completed"] and summary["events"][0]["event"] == "fell"  # poles 1..4: it falls
    # stable poles need no flag, and are placed where asked
    sc = scenarios.parse({"controller": {"type": "place", "poles": [-1, -2, -3, -4]}})
    assert sorted(sc.design.poles.real) == pytest.approx([-4, -3, -2, -1], rel=1e-9)


def _roa(duration):
    return {
        "kind": "roa",
        "scenario": {"controller": {"type": "lqr"}, "simulation": {"duration": duration}},
        "roa": {"theta": [-0.6, 0.6, 11], "theta_dot": [0.0, 0.0, 1], "controllers": ["lqr"]},
    }


def test_a_region_of_attraction_too_short_to_settle_says_so():
    short = sweeps.summarize(sweeps.run(sweeps.plan(_roa(5.0))))
    got = short["region_of_attraction"]["lqr, max force none"]["largest_caught_abs_theta0_at_theta_dot_0"]
    assert got < 0.6 and len(short["warnings"]) == 1
    warning = short["warnings"][0]
    assert "set by the run's length" in warning and "caught in 10 s but not in 5 s" in warning
    # independently: a 10 s sweep of the same grid catches more, up to the angle the warning names
    longer = sweeps.summarize(sweeps.run(sweeps.plan(_roa(10.0))))
    assert longer["region_of_attraction"]["lqr, max force none"]["largest_caught_abs_theta0_at_theta_dot_0"] > got
    assert "warnings" not in longer  # the whole grid is caught: nothing to warn about
    text = sweeps.format_summary(short)
    assert [line for line in text.splitlines() if line.startswith("warning: ")] == [f"warning: {warning}"]


def test_a_loop_that_is_never_caught_is_not_warned_about():
    """The angle-only PID's cart runs off (its slowest mode outlasts any run): an honest zero."""
    spec = _roa(5.0)
    spec["roa"]["controllers"] = ["pid"]
    summary = sweeps.summarize(sweeps.run(sweeps.plan(spec)))
    assert summary["region_of_attraction"]["pid, max force none"]["caught_fraction_of_grid"] == 0.0
    assert "warnings" not in summary
