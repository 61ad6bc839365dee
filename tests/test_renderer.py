"""The figure process of `invpend simulate` (invpend.plotting.renderer): the same files as drawing
in the command's own process, its errors are the command's (one line, exit 2, nothing written),
Ctrl-C while it draws is one line and exit 130 with nothing written and no process left behind.

Each case runs the command in a fresh interpreter (the renderer forks only a single-threaded
process); a figure function is replaced there before the fork, so the figure process has it too.
"""

import os
import signal
import subprocess
import sys
import time

import pytest

#: runs main() with invpend.plotting.simulation.comparison_figure replaced as INVPEND_TEST_FIGURE says
LAUNCHER = """
import os, pathlib, sys, time
import invpend.plotting.simulation as psim
from invpend.errors import InvpendError
how = os.environ.get("INVPEND_TEST_FIGURE", "")
original = psim.comparison_figure
def replaced(*args, **kwargs):
    if how == "user-error":
        raise InvpendError("the figure cannot be drawn: a test says so")
    if how == "slow":
        pathlib.Path(os.environ["INVPEND_TEST_MARKER"]).write_text(str(os.getpid()))
        time.sleep(60)
    return original(*args, **kwargs)
psim.comparison_figure = replaced
from invpend.cli import main
sys.exit(main(sys.argv[1:]))
"""

FILES = ("trajectory.csv", "summary.json", "response.png", "diagram.png", "compare.png")


def _run(args, env=None, **kw):
    return subprocess.run(
        [sys.executable, "-c", LAUNCHER, *args], capture_output=True, text=True, env=os.environ | (env or {}), **kw
    )


def test_the_figure_process_writes_the_files_drawing_here_writes(tmp_path):
    forked = _run(["simulate", "lqr", "--out", str(tmp_path / "forked")])
    here = _run(["simulate", "lqr", "--out", str(tmp_path / "here")], {"INVPEND_FIGURE_PROCESS": "0"})
    assert forked.returncode == here.returncode == 0, (forked.stderr, here.stderr)
    assert forked.stderr == here.stderr == ""
    for name in FILES:
        a, b = (tmp_path / "forked" / name).read_bytes(), (tmp_path / "here" / name).read_bytes()
        assert a == b, name
    assert (tmp_path / "forked" / "diagram.svg").read_text().startswith("<?xml")


@pytest.mark.parametrize("where", ["forked", "here"])
def test_an_error_while_drawing_is_one_line_and_nothing_written(tmp_path, where):
    env = {"INVPEND_TEST_FIGURE": "user-error"} | ({"INVPEND_FIGURE_PROCESS": "0"} if where == "here" else {})
    r = _run(["simulate", "lqr", "--out", str(tmp_path / "out")], env)
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr == "invpend: error: the figure cannot be drawn: a test says so\n"
    assert list(tmp_path.iterdir()) == []  # neither the folder nor a temporary one


def test_ctrl_c_while_the_figure_process_draws(tmp_path):
    """SIGINT to the process group (as a terminal sends it) while the figure process is inside a
    figure: one line, exit 130, nothing written, the figure process gone."""
    marker = tmp_path / "drawing"
    proc = subprocess.Popen(
        [sys.executable, "-c", LAUNCHER, "simulate", "lqr", "--out", str(tmp_path / "out")],
        env=os.environ | {"INVPEND_TEST_FIGURE": "slow", "INVPEND_TEST_MARKER": str(marker)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        start = time.monotonic()
        while not marker.exists() or not marker.read_text():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() - start < 120, "the figure was never started"
            time.sleep(0.02)
        drawer = int(marker.read_text())
        assert drawer != proc.pid  # drawn in the figure process
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert (proc.returncode, out, err) == (130, "", "invpend: interrupted\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["drawing"]
    with pytest.raises(ProcessLookupError):  # reaped, not left running
        os.kill(drawer, 0)


def test_a_figure_that_cannot_travel_is_drawn_here(tmp_path):
    """A figure whose arguments cannot be pickled (here: a lambda) is drawn in the command's process."""
    code = (
        "from invpend.plotting.renderer import Renderer, Plot\n"
        "import os\n"
        "with Renderer.start() as r:\n"
        "    assert r.pid is not None\n"
        "    sent = r.submit(Plot('diagram', 'gains_shown', (None,)), [('png', False)])\n"
        "    kept = r.submit(lambda: None, [('png', False)])\n"
        "    print(sent.remote, kept.remote)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.split() == ["True", "False"], r.stderr
