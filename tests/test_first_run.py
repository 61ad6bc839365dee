"""The first run after an install says, in one line on stderr, that it compiles (issue 26).

``invpend simulate lqr`` after ``pip install .`` was silent for 12 of its 17 s while numba
compiled the engine, the first Gymnasium steps for 8 s.  Each test runs a fresh interpreter
with an empty numba cache (NUMBA_CACHE_DIR), where the line must come exactly once, then again
on the cache it filled, where it must not.  These compile for real: each takes tens of seconds.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from invpend._compat import patches_enabled
from invpend.sim import compiling

from .conftest import require

#: with INVPEND_NO_PATCHES=1 numba's cache cannot be asked before the call (load_cached says None,
#: "cannot tell"), so the line is left out rather than said when nothing compiles
PATCHED = patches_enabled()
ROOT = Path(__file__).resolve().parents[1]


def _run(args: list[str], cache, cwd) -> subprocess.CompletedProcess:
    env = os.environ | {"NUMBA_CACHE_DIR": str(cache), "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=cwd)


def _warm_lines(target: str) -> list[str]:
    """The Python code of the Makefile's warm lines (``$(BIN)/python -c "..."``) of ``target``."""
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    recipe = text.split(f"\n{target}:", 1)[1].split("\n\n", 1)[0]
    return re.findall(r'^\t\$\(BIN\)/python -c "([^"]+)"', recipe, flags=re.M)


def test_the_first_simulate_says_it_compiles_and_after_make_runs_warm_lines_nothing_does(tmp_path):
    """A fresh cache: the first simulate says it compiles, once; then make run's warm lines (what
    make run does after installing) and a first user's commands compile nothing: simulate, a
    sweep's batch engine, identify's series."""
    cache = tmp_path / "numba-cache"
    line = compiling.message(compiling.ENGINE)
    first = _run(["-m", "invpend", "simulate", "open-loop", "--out", str(tmp_path / "a")], cache, tmp_path)
    assert first.returncode == 0, first.stderr
    assert first.stderr.splitlines() == ([line] if PATCHED else [])  # one line, before the work, and nothing else
    assert any(cache.rglob("*.nbi"))  # numba did compile into the fresh cache
    again = _run(["-m", "invpend", "simulate", "open-loop", "--out", str(tmp_path / "b")], cache, tmp_path)
    assert again.returncode == 0 and again.stderr == ""
    assert again.stdout.replace(str(tmp_path / "b"), "OUT") == first.stdout.replace(str(tmp_path / "a"), "OUT")
    warm = _warm_lines("$(VENV)/.installed")
    assert warm and "warm()" in warm[0]
    for code in warm:
        assert _run(["-c", code], cache, tmp_path).returncode == 0
    data = ROOT / "src" / "invpend" / "data" / "experiments"
    user = (
        "import numpy as np\n"
        "from invpend.cli import main\n"
        f"assert main(['simulate', 'lqr', '--out', {str(tmp_path / 'c')!r}]) == 0\n"
        f"assert main(['identify', {str(data / 'chirp.csv')!r}, '--fit', 'b', '--json']) == 0\n"
        "from invpend.sim.batch import simulate_many\n"
        "from invpend.app import scenarios\n"
        "sc = scenarios.load('lqr')\n"
        "z0 = np.array([[0.1, 0, 0, 0], [0.2, 0, 0, 0]])\n"
        "simulate_many(sc.loop.controller, z0, params=sc.loop.params, duration=1.0)\n"
    )
    after = _run(["-c", user], cache, tmp_path)
    assert after.returncode == 0, after.stderr
    assert line not in after.stderr


def test_the_first_environment_steps_say_they_compile_and_the_next_do_not(tmp_path):
    require("gymnasium")
    code = (
        "import gymnasium as gym, numpy as np\n"
        "import invpend.envs\n"
        "env = gym.make('invpend/CartPoleBalance-v0')\n"
        "env.reset(seed=0)\n"
        "for _ in range(20):\n"
        "    env.step(np.array([1.0]))\n"
        "vec = gym.make_vec('invpend/CartPoleBalance-v0', num_envs=4, vectorization_mode='vector_entry_point')\n"
        "vec.reset(seed=0)\n"
        "for _ in range(20):\n"
        "    vec.step(np.ones((4, 1)))\n"
        "print(env.unwrapped.state.round(12).tolist(), vec.unwrapped.state.round(12).tolist())\n"
    )
    cache = tmp_path / "numba-cache"
    first = _run(["-c", code], cache, tmp_path)
    assert first.returncode == 0, first.stderr
    assert first.stderr.splitlines() == ([compiling.message(compiling.ENVIRONMENTS)] if PATCHED else [])
    again = _run(["-c", code], cache, tmp_path)
    assert again.returncode == 0 and again.stderr == ""
    assert again.stdout == first.stdout


def test_the_line_is_said_once_a_process_and_not_when_the_code_loads(monkeypatch, capsys):
    """load_or_say says nothing when load_cached loads the code, and the line only once for
    however many kernels of one part compile."""
    monkeypatch.setattr(compiling, "_said", set())
    answers = iter([True, False, False])
    monkeypatch.setattr(compiling, "load_cached", lambda d, a: next(answers))
    assert compiling.load_or_say(None, ()) is True
    assert capsys.readouterr().err == ""
    assert compiling.load_or_say(None, ()) is False
    assert compiling.load_or_say(None, ()) is False
    assert capsys.readouterr().err == compiling.message(compiling.ENGINE) + "\n"
