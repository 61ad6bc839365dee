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
import invpend.plotting.diagram as pdia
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
def recorded(name, function):  # INVPEND_TEST_PIDS: each figure appends the pid of the process drawing it
    def record(*args, **kwargs):
        if "INVPEND_TEST_PIDS" in os.environ:
            with open(os.environ["INVPEND_TEST_PIDS"], "a") as f:
                f.write(f"{name} {os.getpid()}\\n")
        return function(*args, **kwargs)
    return record
for owner, name in ((psim, "trajectory_figure"), (psim, "comparison_figure"), (pdia, "diagram_figure")):
    setattr(owner, name, recorded(name, getattr(owner, name)))
from invpend.cli import main
status = main(sys.argv[1:])
# when the command returns, nothing of its figure processes is left: no child, running or a zombie
# (orphans would be reaped by init before a test could see them), and the subreaper setting undone
import ctypes
try:
    os.waitpid(-1, os.WNOHANG)
    sys.stderr.write("LEFT: a child process after the command\\n")
    status = 99
except ChildProcessError:
    pass
flag = ctypes.c_int(-1)
ctypes.CDLL(None, use_errno=True).prctl(37, ctypes.byref(flag), 0, 0, 0)  # PR_GET_CHILD_SUBREAPER
if flag.value != 0:
    sys.stderr.write(f"LEFT: child subreaper {flag.value}\\n")
    status = 99
sys.exit(status)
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


def _drawers(path) -> dict[str, int]:
    return {name: int(pid) for name, pid in (line.split() for line in path.read_text().splitlines())}


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the copies need Linux's child subreaper")
def test_the_figures_are_drawn_side_by_side_and_every_figure_process_is_reaped(tmp_path):
    """Three figure processes (the first and two copies of it), one figure each; when the command
    has ended none of them is left, not even as a zombie (they are reaped by the command)."""
    pids = tmp_path / "pids"
    r = _run(["simulate", "lqr", "--out", str(tmp_path / "out")], {"INVPEND_TEST_PIDS": str(pids)})
    assert (r.returncode, r.stderr) == (0, ""), r.stderr
    drawers = _drawers(pids)
    assert sorted(drawers) == ["comparison_figure", "diagram_figure", "trajectory_figure"]
    assert len(set(drawers.values())) == 3
    assert all(_gone(pid) for pid in drawers.values()), drawers


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the copies need Linux's child subreaper")
def test_an_error_in_a_copy_is_one_line_and_every_figure_process_is_reaped(tmp_path):
    """The comparison is drawn by a copy of the first figure process: its error is the command's
    one line and status 2, nothing is written, and the processes still drawing are stopped."""
    pids = tmp_path / "pids"
    env = {"INVPEND_TEST_FIGURE": "user-error", "INVPEND_TEST_PIDS": str(pids)}
    r = _run(["simulate", "lqr", "--out", str(tmp_path / "out")], env)
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr == "invpend: error: the figure cannot be drawn: a test says so\n"
    drawers = _drawers(pids)
    assert drawers["comparison_figure"] not in (drawers["diagram_figure"], drawers["trajectory_figure"])
    assert all(_gone(pid) for pid in drawers.values()), drawers
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pids"]


def test_a_command_that_fails_before_its_figures_leaves_no_figure_process(tmp_path):
    """A bad scenario is found while the figure process still imports matplotlib: one line,
    status 2, and the figure process (which has forked no copy yet) is stopped and reaped."""
    code = (
        "import os, sys\n"
        "import invpend.plotting.renderer as r\n"
        "start = r.Renderer.start\n"
        "def started():\n"
        "    renderer = start()\n"
        "    open(os.environ['INVPEND_TEST_PIDS'], 'w').write(str(renderer.pid))\n"
        "    return renderer\n"
        "r.Renderer.start = started\n"
        "from invpend.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    pids = tmp_path / "pid"
    r = subprocess.run(
        [sys.executable, "-c", code, "simulate", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        env=os.environ | {"INVPEND_TEST_PIDS": str(pids)},
    )
    assert r.returncode == 2 and r.stderr.startswith("invpend: error: ") and r.stderr.count("\n") == 1, r.stderr
    assert _gone(int(pids.read_text()))
    assert not (tmp_path / "out").exists()


def test_numpy_imported_before_the_fork_works_in_every_figure_process():
    """The renderer imports numpy before it forks (the figure processes inherit it; its BLAS
    threads, started at import, are not inherited): a product large enough for BLAS to split
    among threads is exact in each figure process and in the command after the fork."""
    code = (
        "import os, sys\n"
        "import invpend.plotting.renderer as renderer\n"
        "from invpend.errors import InvpendError\n"
        "from invpend.plotting.renderer import Plot, Renderer\n"
        "def product(n):\n"
        "    import numpy as np\n"
        "    from matplotlib.figure import Figure\n"
        "    a = np.arange(n * n, dtype=float).reshape(n, n) % 7 - 3  # small integers: exact sums\n"
        "    if not np.array_equal(a @ a, np.einsum('ij,jk->ik', a, a)):\n"
        "        raise InvpendError(f'a wrong product in process {os.getpid()}')\n"
        "    return Figure(figsize=(1, 1))\n"
        "renderer.product = product  # before the fork: the figure processes have it\n"
        "assert 'numpy' not in sys.modules\n"
        "with Renderer.start() as r:\n"
        "    assert 'numpy' in sys.modules and r.pid is not None\n"
        "    jobs = [r.submit(Plot('renderer', 'product', (400,)), [('png', False)]) for _ in range(3)]\n"
        "    product(400)\n"
        "    print(sum(job.remote and job.files()[0].startswith(b'\\x89PNG') for job in jobs))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert (r.returncode, r.stdout, r.stderr) == (0, "3\n", "")
