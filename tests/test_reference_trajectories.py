"""Every shipped scenario runs as it did before the restructuring (issue "One shape
for a scenario"): the stored trajectories (tests/reference/trajectories, made by
its make.py from the engine before the change) agree to 1e-12 and the summary
numbers to 1e-9 relative."""

import json
import math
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
    for key in ("t", "z", "xc", "u", "d"):
        new = getattr(tr, key)[::every]
        assert new.shape == ref[key].shape, key
        np.testing.assert_allclose(new, ref[key], rtol=1e-12, atol=1e-12, err_msg=f"{name}: {key}")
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
        if isinstance(w, float) and isinstance(g, float):
            assert (math.isnan(w) and math.isnan(g)) or math.isclose(g, w, rel_tol=1e-9, abs_tol=1e-12), path
        else:
            assert g == w, path
