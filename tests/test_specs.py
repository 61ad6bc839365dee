"""Specs (issue "One shape for a scenario"): the JSON Schema, the generated README
reference, defaults typed once, the design record, Loop's self-check, the files
a run writes, conventions."""

import dataclasses
import json
import math
import tomllib
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from scipy.linalg import solve_continuous_are, solve_discrete_are

from invpend import conventions
from invpend.app import scenarios
from invpend.app.scenarios import ScenarioError
from invpend.cli import main
from invpend.errors import ModelError
from invpend.specs import reference
from invpend.specs.scenario_spec import ScenarioSpec, json_schema

README = Path(__file__).parents[1] / "README.md"


def _validator():
    return jsonschema.Draft202012Validator(json_schema())


def test_the_schema_is_valid_and_validates_every_shipped_scenario():
    jsonschema.Draft202012Validator.check_schema(json_schema())
    v = _validator()
    for name, path in scenarios.shipped().items():
        data = tomllib.loads(path.read_text())
        errors = list(v.iter_errors(data))
        assert not errors, (name, errors[:1])


def test_the_schema_validates_the_scenarios_the_tests_use_and_rejects_bad_ones():
    v = _validator()
    good = [
        {"controller": {"q_diag": [1, 1, 1, 1]}},  # no type: an LQR
        {"controller": {"type": "swing-up", "q_diag": [10, 1, 10, 1], "r": 0.1}, "initial": {"theta": math.pi}},
        {"controller": {"type": "place", "poles": [-1, -2, [-3, 1], [-3, -1]]}},
        {"controller": {"type": "lqr", "discrete": True, "observer": {"type": "kalman"}}, "sampling": {"time": 0.05}},
        {"disturbance": [{"kind": "impulse", "area": 1.0}], "reference": {"steps": [[0, 0], [1, 0.2]]}},
    ]
    for data in good:
        assert not list(v.iter_errors(data)), data
        scenarios.spec(data)  # and invpend agrees
    bad = [
        {"bogus": 1},
        {"controller": {"type": "fuzzy"}},
        {"controller": {"type": "lqr", "r": 0}},
        {"initial": {"theta": "big"}},
        {"sampling": {"delay": "yes"}},
        {"disturbance": [{"kind": "impulse", "magnitude": 1}]},
        {"simulation": {"duration": -1}},
    ]
    for data in bad:
        assert list(v.iter_errors(data)), data
        with pytest.raises(ScenarioError):
            scenarios.spec(data)


def test_simulate_schema_prints_strict_json(capsys):
    assert main(["simulate", "--schema"]) == 0
    out = capsys.readouterr().out
    schema = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert schema == json_schema() and schema["title"] == "invpend scenario file"


def test_the_scenario_reference_is_generated_from_the_schema():
    # the docs site's page is generated at build time (docs/_ext); the README links to it, keeping no copy
    text = reference.markdown()
    assert "`controller.theta_switch`" in text and "`simulation.rtol`" in text
    assert reference.BEGIN not in README.read_text(encoding="utf-8")
    assert "_generated/scenario-reference.md" in (README.parent / "docs/reference/scenario-file.md").read_text()


def test_specs_are_frozen_and_round_trip():
    s = scenarios.spec(tomllib.loads(scenarios.shipped()["swing-up"].read_text()))
    with pytest.raises(Exception, match="frozen"):
        s.controller.k = 1.0
    assert ScenarioSpec.model_validate(s.model_dump()) == s
    for name, path in scenarios.shipped().items():  # the summary's echo of every shipped scenario parses back
        s = scenarios.spec(tomllib.loads(path.read_text()), name=name)
        assert scenarios.spec(json.loads(json.dumps(s.model_dump(mode="json")))) == s, name


def test_defaults_are_typed_once():
    from invpend.design.pid import PID, DoublePIDGains
    from invpend.sim.blocks import SwingUp
    from invpend.specs.scenario_spec import CartPIDGains, PIDGains, SwingUpController

    assert PID() == PID(**PIDGains().model_dump())
    assert DoublePIDGains().cart == PID(**CartPIDGains().model_dump())
    assert SwingUp() == SwingUp(**SwingUpController(type="swing-up").settings())
    # seed 001's angle PID: Kp = 100, Ki = 1, Kd = 30 (its MATLAB code)
    assert (PID().kp, PID().ki, PID().kd) == (100.0, 1.0, 30.0)


def test_the_design_record_holds_what_the_design_computed():
    sc = scenarios.load("lqr")
    d, c = sc.design, sc.loop.controller
    A, B = np.asarray(d.plant.A), np.asarray(d.plant.B)
    S = solve_continuous_are(A, B, np.eye(4), np.eye(1))  # independently, scipy's Riccati solver
    np.testing.assert_allclose(d.S, S, rtol=1e-8)
    np.testing.assert_allclose(d.K, (B.T @ S)[0], rtol=1e-8)
    np.testing.assert_allclose(-c.Dc[:4], d.K, rtol=0, atol=0)  # the controller runs the record's K
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A - np.outer(B, d.K))), d.poles)
    dig = scenarios.load("lqg-digital").design
    Phi, Gam = dig.Phi, dig.Gamma
    Sd = solve_discrete_are(Phi, Gam, np.eye(4), np.eye(1))
    np.testing.assert_allclose(dig.K, np.linalg.solve(Gam.T @ Sd @ Gam + 1, Gam.T @ Sd @ Phi)[0], rtol=1e-6)
    assert dig.observer == "kalman" and dig.L.shape == (4, 2) and dig.measured == ("theta", "x") and dig.Ts == 0.01
    json.dumps(dig.as_dict(), allow_nan=False)  # strict JSON


def test_summary_echo_is_the_spec_and_the_record():
    from invpend.app import runner

    sc = scenarios.parse({"controller": {"type": "pid", "kp": 90}, "simulation": {"duration": 0.1}})
    s = runner.run(sc).summary()
    assert s["scenario"]["controller"] == {"type": "pid", "kp": 90.0, "ki": 1.0, "kd": 30.0, "tau": 0.0, "design": None}
    assert s["design"]["angle_pid"]["kp"] == 90.0 and s["scenario"]["plant"]["parameters"]["M"] == 1.42


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("plant", "linaer", "Loop.plant must be one of nonlinear, linear, got 'linaer'"),
        ("input", "torque", "Loop.input must be one of force, acceleration"),
        ("u_max", 0.0, "Loop.u_max must be a number > 0"),
        ("u_max", float("nan"), "Loop.u_max"),
        ("theta_limit", -1.0, "Loop.theta_limit"),
        ("x_limit", "far", "Loop.x_limit"),
        ("sample_time", 0.0, "sample time"),
        ("delay", "yes", "Loop.delay must be true or false"),
        ("disturbances", (1.0,), "Loop.disturbances"),
        ("reference", ((0.0, float("inf")),), "Loop.reference"),
        ("noise_std", (0.0, 0.0, -1.0, 0.0), "Loop.noise_std"),
        ("noise_seed", -3, "Loop.noise_seed"),
        ("swing_up", {"k": 8}, "Loop.swing_up"),
        ("params", {"M": 1}, "Loop.params"),
        ("controller", "lqr", "Loop.controller"),
    ],
)
def test_loop_checks_every_field(field, value, match):
    loop = scenarios.load("lqr").loop
    with pytest.raises(ModelError, match=match.replace("(", r"\(").replace(")", r"\)")) as err:
        loop.replace(**{field: value})
    assert "\n" not in str(err.value)


def test_the_files_a_run_writes_are_decided_once(tmp_path, capsys):
    from invpend.app import runner
    from invpend.writers import run_outputs

    run = runner.run(scenarios.load("lqg-digital"), duration=0.2)
    names = [o.name for o in run_outputs.outputs(run)]
    assert names == [
        "trajectory.csv", "summary.json", "response.png", "diagram.png", "diagram.svg", "estimate.png", "compare.png",
    ]  # fmt: skip
    assert [o.name for o in run_outputs.outputs(run) if o.in_report] == ["response.png", "compare.png"]
    assert main(["simulate", "open-loop", "--out", str(tmp_path / "o")]) == 0
    capsys.readouterr()
    written = sorted(p.name for p in (tmp_path / "o").iterdir())
    assert written == sorted(o.name for o in run_outputs.outputs(runner.run(scenarios.load("open-loop"))))


def test_conventions_give_phi_minus_theta_from_their_tables():
    assert conventions.selector("phi") == (0, -1.0) and conventions.selector("x") == (2, 1.0)
    assert (
        conventions.sign_between("phi", "theta") == -1.0 and conventions.relation("phi_dot") == "phi_dot = -theta_dot"
    )
    np.testing.assert_array_equal(conventions.state_from_names({"phi": 0.1, "x_dot": 2.0}), [-0.1, 0, 0, 2.0])
    with pytest.raises(ModelError, match="theta or phi"):
        conventions.state_from_names({"theta": 0.1, "phi": 0.1})
    z = np.random.default_rng(0).normal(size=(5, 4))
    # the same as converting to seed 000's state and reading its phi column
    seed = conventions.convert_state(z, conventions.PROBLEM4, conventions.SEED000)
    np.testing.assert_array_equal(conventions.state_column(z, "phi"), seed[:, conventions.SEED000.index("phi")])


def test_sweep_specs_parse_into_typed_specs():
    from invpend.app import sweeps

    for name, path in sweeps.shipped().items():
        s = sweeps.spec(tomllib.loads(path.read_text()), name)
        assert s.kind == name and s.scenario.name == name
    s = sweeps.spec({"kind": "robustness", "robustness": {"spread": {"I": 0.9, "m": 0.1}}})
    assert list(s.robustness.spread) == ["I", "m"]  # the file's order: the order of the random draws
    with pytest.raises(ScenarioError, match="unknown key 'robustness.spread.g'"):
        sweeps.spec({"kind": "robustness", "robustness": {"spread": {"g": 0.1}}})


def test_the_gains_live_in_the_design_record_only():
    """What was designed (K, L, ki, the PID gains, the design's name) is held once, in the design
    record: the controller holds what the loop runs, the diagram's boxes read the record (a record
    with another K shows that K), and a diagram without the record says so in one line."""
    import matplotlib

    matplotlib.use("Agg")
    from invpend.design.controllers import Controller
    from invpend.errors import DesignError
    from invpend.plotting.diagram import diagram_figure, gains_shown

    def texts(fig):
        return " ".join(t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text")))

    assert "gains" not in {f.name for f in dataclasses.fields(Controller)}
    sc = scenarios.load("lqr")
    other = dataclasses.replace(sc.design, K=np.array([-1.5, -2.5, -3.5, -4.5]))
    assert "K = [-1.5, -2.5, -3.5, -4.5]" in texts(diagram_figure(sc.loop, design=other))
    assert gains_shown(sc.loop, sc.design)["K"] == list(sc.design.K)
    for name in ("lqg-digital", "double-pid-step", "tracking", "swing-up", "pid-impulse"):  # each kind of box
        sc = scenarios.load(name)
        with pytest.raises(DesignError, match="shows its design record: pass design="):
            diagram_figure(sc.loop, name)
        assert texts(diagram_figure(sc.loop, name, design=sc.design))
    assert gains_shown(scenarios.parse({"controller": {"type": "none"}}).loop) == {}


def test_the_sweep_schema_validates_every_shipped_sweep(capsys):
    from invpend.app import sweeps
    from invpend.specs.sweep_spec import json_schema as sweep_schema

    v = jsonschema.Draft202012Validator(sweep_schema())
    for name, path in sweeps.shipped().items():
        assert not list(v.iter_errors(tomllib.loads(path.read_text()))), name
    assert list(v.iter_errors({"kind": "tornado"})) and list(v.iter_errors({"scenario": {}}))
    assert main(["sweep", "--schema"]) == 0
    assert json.loads(capsys.readouterr().out) == sweep_schema()


def test_a_sweep_designs_its_named_controllers_from_the_spec_defaults():
    from invpend.app import sweeps

    job = sweeps.plan({"kind": "roa", "roa": {"controllers": ["lqr", "pid", "double-pid"], "theta": [0, 0.1, 2],
                                              "theta_dot": [0, 0, 1]}})  # fmt: skip
    lqr, pid, dpid = (job.blocks[i][2] for i in (0, 1, 2))  # one block per controller, no force limit
    np.testing.assert_array_equal(lqr.Dc, scenarios.parse({}).loop.controller.Dc)
    spec_pid = scenarios.parse({"controller": {"type": "pid"}}).loop.controller  # kp 100, ki 1, kd 30 by default
    for m in ("Ac", "Bc", "Cc", "Dc"):
        np.testing.assert_array_equal(getattr(pid, m), getattr(spec_pid, m))
    assert dpid.kind == "double-pid"
