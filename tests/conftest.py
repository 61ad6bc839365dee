import importlib
import json
import os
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
