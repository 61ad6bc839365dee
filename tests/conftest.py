import contextlib
import importlib
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import matplotlib
import pytest
from hypothesis import settings

matplotlib.use("Agg")

# CI runs the same examples every time (a red CI must be reproducible); locally
# hypothesis explores new ones on every run.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

REFERENCE = Path(__file__).parent / "reference"

#: under CI (the variable CI set, as CI services do) a check that cannot run is a failure, not a skip
IN_CI = bool(os.environ.get("CI"))


def unavailable(reason: str):
    """A test cannot run its check here (a missing browser, compiler, codec, data file): skip it
    locally, fail it under CI, where everything it needs is installed and a skip would hide a
    check that never ran.  Call it from the test, a fixture or the module's top (not as a mark)."""
    if IN_CI:
        pytest.fail(f"CI is set and this check cannot run: {reason}", pytrace=False)
    pytest.skip(reason, allow_module_level=True)


def require(module: str, reason: str = ""):
    """``import module``, or :func:`unavailable` (skip locally, fail under CI): pytest.importorskip
    that does not let CI pass a test it never ran."""
    try:
        return importlib.import_module(module)
    except ImportError:
        unavailable(f"{module} is not installed{': ' + reason if reason else ''}")


#: headless Debian chromium on a machine with no network: no background connections, no first-run work
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="session")
def seed001():
    """Numbers printed in seed 001, with their sources."""
    return json.loads((REFERENCE / "seed001.json").read_text(encoding="utf-8"))


@contextlib.contextmanager
def served_studio(*args: str):
    """``invpend studio --host 127.0.0.1 --port 0 --no-show *args`` in a process of its own, and a
    session of its page pulled over the server's websocket as a browser would (bokeh.client); the
    server gets Ctrl-C when the block ends."""
    require("panel", "the studio extra")
    from bokeh.client import pull_session

    import invpend.studio.app  # noqa: F401 - the studio's own Bokeh models, to read its document

    command = [sys.executable, "-m", "invpend", "studio", "--host", "127.0.0.1", "--port", "0", "--no-show", *args]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        while " on http://127.0.0.1:" not in line:
            line = proc.stderr.readline()
            assert line, proc.communicate(timeout=60)
        with pull_session(url=line.split(" on ", 1)[1].split(" ", 1)[0]) as session:
            yield session
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
