"""Issue 12 goal 3: the light command paths import neither python-control, matplotlib, sympy nor numba.

Structural, not timed: a fresh interpreter runs the command and reports which of the heavy
packages ended up in ``sys.modules`` (the wall-time ratios are benchmarks/bench_startup.py's).
"""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import control
import numpy as np
import pytest

from invpend._compat import patches_enabled
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.params import PRESETS

HEAVY = ("control", "matplotlib", "sympy", "numba")


def loaded_after(argv: list[str], env: dict | None = None, *, figures: bool = False):
    """The heavy packages a fresh interpreter has loaded after running the command; with
    ``figures``, also those the figure process had (None: there was none)."""
    code = (
        "import sys, io, contextlib, json, os\n"
        "import invpend.plotting.renderer as r\n"
        "result = r._result\n"
        "def probe(*a):\n"  # the figure process reports what it has imported after each figure
        "    out = result(*a)\n"
        f"    mods = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "    open(os.environ['INVPEND_TEST_PROBE'], 'w').write(json.dumps(mods))\n"
        "    return out\n"
        "r._result = probe\n"
        "from invpend.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    code = main({argv!r})\n"
        f"print(code, json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    with tempfile.TemporaryDirectory() as tmp:
        probe = Path(tmp) / "probe.json"
        env = os.environ | (env or {}) | {"INVPEND_TEST_PROBE": str(probe)}
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
        code, mods = out.strip().split(" ", 1)
        assert code == "0"
        child = json.loads(probe.read_text()) if probe.exists() else None
    return (json.loads(mods), child) if figures else json.loads(mods)


@pytest.mark.parametrize(
    "argv",
    [["lqr", "--json"], ["lqr", "--matrices", "problem4"], ["lqr", "--convention", "seed000", "--q-diag", "10,1,5,1"]],
)
def test_lqr_command_imports_no_heavy_package(argv):
    assert loaded_after(argv) == []


def test_lqr_is_control_lqr():
    """scipy's Riccati solver on plain arrays gives python-control's K, S and poles."""
    for p in (PRESETS["problem4"], PRESETS["problem4"].replace(b=0.0, m=0.3)):
        sys_ = linear.linearize(p)
        Q, R = np.diag([10.0, 1.0, 5.0, 1.0]), np.array([[0.5]])
        ours = lqr(linear.matrices(p), Q=Q, R=R)
        K, S, E = control.lqr(sys_, Q, R)
        np.testing.assert_allclose(ours.K, K, rtol=1e-12, atol=0)
        np.testing.assert_allclose(ours.S, S, rtol=1e-12, atol=0)
        np.testing.assert_allclose(ours.closed_loop_poles, np.sort_complex(E), rtol=1e-10)


def test_matrices_are_the_statespace():
    p = PRESETS["problem4"]
    for conv in ("problem4", "seed000"):
        for inp in ("force", "acceleration"):
            m, s = linear.matrices(p, convention=conv, input=inp), linear.linearize(p, convention=conv, input=inp)
            for k in "ABCD":
                np.testing.assert_array_equal(getattr(m, k), np.asarray(getattr(s, k)))
            assert list(m.state_labels) == list(s.state_labels) and list(m.output_labels) == list(s.output_labels)


def test_simulate_lqr_needs_only_numba_and_matplotlib(tmp_path):
    """The engine (numba) and the figures (matplotlib) are what `simulate lqr` needs; no python-control.
    The figures are drawn in a second process: matplotlib is imported there, numba here."""
    command, figures = loaded_after(["simulate", "lqr", "--out", str(tmp_path / "a")], figures=True)
    assert (command, figures) == (["numba"], ["matplotlib"])
    # drawn in the command's own process, it needs both
    here = {"INVPEND_FIGURE_PROCESS": "0"}
    same = loaded_after(["simulate", "lqr", "--out", str(tmp_path / "b")], here, figures=True)
    assert same == (["matplotlib", "numba"], None)


def test_diagram_needs_no_engine(tmp_path):
    """A block diagram is drawn from the loop as built: the engine (numba) is not imported."""
    assert loaded_after(["diagram", "lqr", "--out", str(tmp_path / "loop.svg")]) == ["matplotlib"]


def test_dormand_prince_tableau_is_scipys():
    """The engine writes the Dormand-Prince tableau out (importing scipy.integrate costs a command
    0.3 s or more); every coefficient is bit for bit scipy's RK45."""
    from scipy.integrate._ivp.rk import RK45

    from invpend.sim import engine

    for name in "CABEP":
        ours, theirs = getattr(engine, f"RK_{name}"), np.asarray(getattr(RK45, name), dtype=float)
        assert ours.shape == theirs.shape and ours.dtype == np.float64
        np.testing.assert_array_equal(ours, theirs, err_msg=f"RK_{name}")


JIT_MODULE = """
from numba import njit

@njit(cache=True)
def f(x, n):
    s = 0.0
    for i in range(n):
        s += x[i] * i
    return s
"""


def test_cached_code_loads_without_numbas_compiler(tmp_path):
    """invpend._compat.numba_internals.load_cached: with nothing cached it does nothing (numba compiles on
    the call); with the code cached it loads it, and the call gives the same answer."""
    (tmp_path / "jitmod.py").write_text(JIT_MODULE)
    code = (
        "import sys, numpy as np\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "import jitmod\n"
        "from invpend._compat.numba_internals import load_cached\n"
        "x = np.arange(5.0)\n"
        "loaded = load_cached(jitmod.f, (x, 5))\n"
        "print(loaded, jitmod.f(x, 5), sum(jitmod.f.stats.cache_hits.values()), len(jitmod.f.signatures))\n"
    )
    env = os.environ | {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)

    # with the patches off load_cached cannot tell (None) and numba's own dispatcher loads the cache on the call
    patched = patches_enabled()
    assert run().stdout.split() == ["False" if patched else "None", "30.0", "0", "1"]  # compiled on the call, cached
    assert run().stdout.split() == ["True" if patched else "None", "30.0", "1", "1"]  # loaded from the cache


def test_simulate_loads_the_engine_from_the_cache(tmp_path):
    """The command's first engine call is a cache hit (not a compilation), loaded by load_cached:
    numba's compiler (here: its numpy linear algebra, sets, typed dicts) was never set up.  The test
    warms the cache itself first (the same run in a fresh interpreter compiles what is missing and
    writes it), so it does not depend on an earlier test or install having left it warm."""
    code = (
        "import sys\n"
        "from invpend.sim import engine, loop\n"
        "from invpend.app import scenarios\n"
        "sc = scenarios.load('lqr')\n"
        "tr = loop.simulate(sc.loop, sc.z0, duration=1.0)\n"
        "stats = engine.simulate_core.stats\n"
        "print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))\n"
        "print([m for m in ('numba.np.linalg', 'numba.cpython.setobj', 'numba.typed.typeddict') if m in sys.modules])\n"
    )
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)  # the warm-up
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    hits, compiler = out.splitlines()
    assert hits == "1 0"  # a cache hit either way
    if patches_enabled():  # (with the patches off numba's dispatcher loads it, and sets its compiler up first)
        assert compiler == "[]"
