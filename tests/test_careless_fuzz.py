"""A careless user as a property: mutate the shipped scenarios and sweep specs, run the CLI in-process.

Every outcome must be one of two: exit 0 with strict JSON and every file complete, or exit 2 with one
line on stderr and nothing written.  Durations are shortened so that a run costs little; the examples
are derandomized so that CI sees the same ones every time.
"""

import contextlib
import io
import json
import math
import shutil
import tempfile
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from invpend.app import scenarios, sweeps
from invpend.cli import main

SCENARIOS = {name: tomllib.loads(path.read_text()) for name, path in scenarios.shipped().items()}
SPECS = {name: tomllib.loads(path.read_text()) for name, path in sweeps.shipped().items()}
# small enough to run in a fraction of a second
SPEC_SIZES = {
    "roa": {"theta": [-0.4, 0.4, 3], "theta_dot": [-1.0, 1.0, 2]},
    "robustness": {"samples": 6},
    "gains": {"q_theta": [1.0, 50.0, 2], "r": [0.1, 1.0, 2]},
}

VALUES = st.one_of(
    st.sampled_from([0, -1, 1, 2.5, -0.3, 1e308, -1e308, 1e-300, 10**30, math.inf, -math.inf, math.nan]),
    st.sampled_from(["", "lqr", "pid", "kalman", "force", "nonsense", True, False, [], {}, [1.0, 2.0], [[0, 0]]]),
    st.floats(-1e3, 1e3, allow_nan=False),
)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def to_toml(data: dict) -> str:
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in data.items())


def _paths(data, prefix=()):
    """Every (path, value) in nested dicts and lists."""
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for k, v in items:
        yield (*prefix, k), v
        yield from _paths(v, (*prefix, k))


def _set(data, path, value):
    for k in path[:-1]:
        data = data[k]
    data[path[-1]] = value


def _delete(data, path):
    for k in path[:-1]:
        data = data[k]
    del data[path[-1]]


@st.composite
def mutated(draw, base: dict):
    data = json.loads(json.dumps(base))  # a deep copy (the shipped files hold only JSON types)
    for _ in range(draw(st.integers(1, 2))):
        paths = [p for p, _ in _paths(data)]
        numbers = [p for p, v in _paths(data) if isinstance(v, int | float) and not isinstance(v, bool)]
        op = draw(st.sampled_from(["scale", "scale", "scale", "set", "delete", "add"]))
        if op == "scale" and numbers:  # what a user does most: change a number
            path = draw(st.sampled_from(numbers))
            value = dict(_paths(data))[path] * draw(st.sampled_from([0, 0.5, 2, -1, 10, 1e-3, 1e6]))
            _set(data, path, value)
        elif op == "set" and paths:
            _set(data, draw(st.sampled_from(paths)), draw(VALUES))
        elif op == "delete" and paths:
            _delete(data, draw(st.sampled_from(paths)))
        else:
            tables = [()] + [p for p, v in _paths(data) if isinstance(v, dict)]
            _set(
                data,
                (*draw(st.sampled_from(tables)), draw(st.sampled_from(["unknown", "kind", "type", "time"]))),
                draw(VALUES),
            )
    return data


def _short(scenario: dict, duration: float) -> None:
    """Shorten a run (where the mutations left a table to shorten)."""
    sim = scenario.setdefault("simulation", {}) if isinstance(scenario, dict) else None
    if isinstance(sim, dict):
        d = sim.get("duration", 10.0)
        if isinstance(d, int | float) and not isinstance(d, bool) and (d != d or d > duration):
            sim["duration"] = duration


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _strict(text: str):
    def refuse(name):
        raise AssertionError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _check(code, out, err, folder: Path, target: Path, expected: list[str]) -> None:
    event(
        f"exit {code}"
        + (f": {err.removeprefix('invpend: error: ').removeprefix('in.toml: ')[:40]}" if code == 2 else "")
    )
    if code == 2:
        assert err.count("\n") == 1 and err.startswith("invpend: error: "), err
        assert out == ""
        assert sorted(p.name for p in folder.iterdir()) == ["in.toml"], "written despite the error"
        return
    assert code == 0, (code, err[-2000:])
    assert err == "" or (err.startswith("invpend: note: ") and err.count("\n") == 1), err
    assert _strict(out) == _strict((target / "summary.json").read_text())
    names = sorted(p.name for p in target.iterdir())
    assert set(expected) <= set(names), names
    for name in names:
        data = (target / name).read_bytes()
        assert data, name
        if name.endswith(".png"):
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and data.endswith(b"IEND\xaeB`\x82"), name
    assert sorted(p.name for p in folder.iterdir()) == ["in.toml", "out"]


FUZZ = settings(
    max_examples=20,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@FUZZ
@given(st.sampled_from(sorted(SCENARIOS)).flatmap(lambda name: mutated(SCENARIOS[name])))
def test_mutated_scenarios_run_or_fail_cleanly(data):
    _short(data, 0.3)
    analysis = data.get("analysis")
    if isinstance(analysis, dict) and analysis.get("max_caught_angle") is True:
        _short(data, 0.1)  # the bisection runs many times
    folder = Path(tempfile.mkdtemp(prefix="invpend-fuzz-"))
    try:
        (folder / "in.toml").write_text(to_toml(data))
        target = folder / "out"
        code, out, err = _run(["simulate", str(folder / "in.toml"), "--out", str(target), "--json"])
        expected = ["trajectory.csv", "summary.json", "response.png", "diagram.png", "diagram.svg"]
        _check(code, out, err, folder, target, expected)
        if code == 0:
            rows = (target / "trajectory.csv").read_text().splitlines()
            s = _strict(out)
            assert len(rows) >= 2 and s["final_time"] <= s["scenario"]["simulation"]["duration"] + 1e-9
    finally:
        shutil.rmtree(folder)


@settings(FUZZ, max_examples=10)
@given(
    st.sampled_from(sorted(SPECS)).flatmap(
        lambda name: mutated(SPECS[name] | {name: SPECS[name][name] | SPEC_SIZES[name]})
    )
)
def test_mutated_sweep_specs_run_or_fail_cleanly(data):
    if isinstance(data.get("scenario"), dict):
        _short(data["scenario"], 0.5)
    folder = Path(tempfile.mkdtemp(prefix="invpend-fuzz-"))
    try:
        (folder / "in.toml").write_text(to_toml(data))
        target = folder / "out"
        code, out, err = _run(["sweep", str(folder / "in.toml"), "--out", str(target), "--json", "--quiet"])
        _check(code, out, err, folder, target, ["results.csv", "summary.json"])
        if code == 0:
            s = _strict(out)
            assert s["finished"] == s["runs"] and f"{s['kind']}.png" in {p.name for p in target.iterdir()}
            assert len((target / "results.csv").read_text().splitlines()) == s["runs"] + 1
    finally:
        shutil.rmtree(folder)
