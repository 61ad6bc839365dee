"""The versions a fresh machine installs (issue 30.2): pyproject's upper bounds on the dependencies
whose internals ``_compat`` uses are the releases ``constraints.txt`` pins, every Makefile install
takes the constraints, and ``make upgrade-check`` lifts exactly the upper bounds (its requirement
list once crashed on a tuple unpacking and the check never ran)."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
PINNED = dict(
    line.strip().split("==", 1)
    for line in (ROOT / "constraints.txt").read_text(encoding="utf-8").splitlines()
    if "==" in line and not line.startswith("#")
)


def _requirements() -> list[str]:
    return PROJECT["dependencies"] + PROJECT["optional-dependencies"]["test"]


def _name(req: str) -> str:
    return re.split(r"[<>=\[ ]", req, maxsplit=1)[0]


def test_every_upper_bound_is_the_pinned_release():
    bounded = {_name(r): re.search(r"<=\s*([\w.]+)", r).group(1) for r in _requirements() if "<=" in r}
    assert {"numba", "llvmlite", "bokeh", "panel"} <= set(bounded)
    for name, bound in bounded.items():
        assert PINNED[name] == bound, f"{name}: pyproject allows up to {bound}, constraints.txt pins {PINNED[name]}"


def test_every_requirement_is_pinned():
    pinned = {n.lower().replace("_", "-") for n in PINNED}
    for req in _requirements():
        assert _name(req).lower().replace("_", "-") in pinned, req


def test_every_install_in_the_makefile_takes_the_constraints():
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^PIP := .*pip install .*-c constraints\.txt", text, flags=re.M)
    installs = re.findall(r"^\t(.*pip install.*)$", text, flags=re.M)
    assert installs
    for line in installs:  # upgrading pip itself is the one install the constraints do not cover
        assert line.startswith("$(PIP)") or "--upgrade pip" in line, line


def test_upgrade_check_lifts_exactly_the_upper_bounds():
    script = (ROOT / ".ci" / "upgrade-check").read_text(encoding="utf-8")
    code = script.split("<<'EOF'\n", 1)[1].split("\nEOF\n", 1)[0]
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    lifted = run.stdout.split()
    assert len(lifted) == len(_requirements())
    for req, out in zip(_requirements(), lifted, strict=True):
        assert "<" not in out and _name(out) == _name(req)
        assert out == re.sub(r",?\s*<=?\s*[\w.]+", "", req).replace(" ", ""), (req, out)
