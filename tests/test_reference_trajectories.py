"""A change detector: every shipped scenario still runs as invpend ran it when its stored
trajectory was made (tests/reference/trajectories, by its make.py; SOURCES.json there names
each file's commit and date).  These files are invpend's own output, not a reference for
correctness: tests/test_scenarios_independent.py checks the same scenarios against an
independent implementation.

The tolerances are those a correct integrator meets, not the last bits of one build: a numba or
libm upgrade may flip one accept/reject decision at a saturation kink, after which the runs differ
by the integrator's error (the engine is within 1.3e-8 of solve_ivp at rtol 1e-12 on every shipped
scenario); so states to 1e-7, forces to 1e-5 (K ~ 40 N/rad times that), step counts within 10 %,
times read off the 1 ms output grid to one row."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from invpend.app import runner, scenarios

REF = Path(__file__).parent / "reference" / "trajectories"
NAMES = sorted(p.name.removesuffix(".npz") for p in REF.glob("*.npz"))


#: controllers run by an optimiser (OSQP, CasADi): their trajectories depend on the solver's termination
#: to its tolerance, not to 1e-12; tests/test_mpc.py checks them (constraints, catching) instead
OPTIMISERS = ("mpc", "nmpc", "tvlqr")


def _optimised(name: str) -> bool:
    data, _ = scenarios.read_toml(name, scenarios.shipped(), "scenario", "shipped scenarios")
    return data.get("controller", {}).get("type") in OPTIMISERS


def test_every_shipped_scenario_has_a_reference():
    assert NAMES == sorted(n for n in scenarios.shipped() if not _optimised(n))


def test_every_stored_file_says_when_and_from_which_commit_it_was_made():
    sources = json.loads((REF / "SOURCES.json").read_text(encoding="utf-8"))
    stored = sorted(p.name for p in REF.iterdir() if p.suffix in (".npz", ".json") and p.name != "SOURCES.json")
    assert sorted(k for k in sources if not k.startswith("_")) == stored
    for name in stored:
        label = sources[name]
        assert re.fullmatch(r"[0-9a-f]{40}", label["commit"]), name
        assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d[+-]\d\d:\d\d", label["made"]), name
    # the motor scenario was added later than the others, with its own commit
    assert sources["motor-lqr.npz"]["commit"] != sources["lqr.npz"]["commit"]
    assert sources["motor-lqr.npz"]["made"] > sources["lqr.npz"]["made"]


#: (path pattern, absolute, relative) for the summary's numbers; the first match applies
SUMMARY_TOLERANCES = [
    (r".*\.integration\.(steps|rhs_evaluations)", None, 0.1),  # step counts: a range
    (r".*(peak_time|rise_time|settling_time|swing_up_time)", 1.5e-3, 0.0),  # on the 1 ms output grid
    (r"\.max_caught_angle", 1e-4, 0.0),  # a bisection to 1e-4 on runs that may flip at its boundary
    (r".*", 1e-7, 1e-7),  # physics
]


def _summary_tolerance(path: str) -> tuple:
    return next((a, r) for pattern, a, r in SUMMARY_TOLERANCES if re.fullmatch(pattern, path))


def _leaves(obj, path=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, obj


@pytest.mark.parametrize("name", NAMES)
def test_trajectory_and_summary_unchanged(name):
    run = runner.run(scenarios.load(name))
    tr = run.trajectory
    ref = np.load(REF / f"{name}.npz")
    every = 10
    tolerances = {"t": (1e-12, 1e-12), "z": (1e-7, 1e-7), "xc": (1e-7, 1e-7), "u": (1e-5, 1e-7), "d": (1e-12, 1e-12)}
    for key, (atol, rtol) in tolerances.items():
        new = getattr(tr, key)[::every]
        assert new.shape == ref[key].shape, key
        np.testing.assert_allclose(new, ref[key], rtol=rtol, atol=atol, err_msg=f"{name}: {key}")
    summary = run.summary()
    summary.pop("scenario")
    # the design record (K, S, Q, R, poles, L, ...) was part of the scenario echo the references leave out
    summary.pop("design")
    expected = json.loads((REF / f"{name}.summary.json").read_text())
    got = dict(_leaves(json.loads(json.dumps(summary, allow_nan=True))))
    want = dict(_leaves(expected))
    assert got.keys() == want.keys()
    for path, w in want.items():
        g = got[path]
        atol, rtol = _summary_tolerance(path)
        if path.endswith(("steps", "rhs_evaluations")):
            assert isinstance(g, int) and abs(g - w) <= rtol * w, (path, g, w)
        elif isinstance(w, float) and isinstance(g, float):
            assert (math.isnan(w) and math.isnan(g)) or math.isclose(g, w, rel_tol=rtol, abs_tol=atol), (path, g, w)
        else:
            assert g == w, path
