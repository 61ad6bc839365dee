"""invpend._compat.numba_internals: each use of numba's internals, its feature test and its fallback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from invpend._compat import numba_internals as ni
from invpend._compat import patches_enabled

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, **env: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=os.environ | env)  # fmt: skip
    return out.stdout.strip()


def test_no_refcount_option_is_the_feature_tested_nrt():
    """With this numba the kernels compile with ``_nrt=False`` (none with the patches off); the option
    is found by looking for it."""
    assert ni._accepts_nrt_option()
    assert ni.NO_REFCOUNT == ({"_nrt": False} if patches_enabled() else {})


def test_a_numba_without_the_option_compiles_with_reference_counting(monkeypatch):
    """A numba whose CPU target has no ``_nrt`` option: the feature test says so (no option passed)."""
    from numba.core.cpu import CPUTargetOptions

    monkeypatch.setattr(CPUTargetOptions, "_nrt", None)
    assert not ni._accepts_nrt_option()


def test_patches_off_takes_every_fallback():
    """INVPEND_NO_PATCHES=1: no ``_nrt`` option, and the cache loader does nothing (None: it cannot tell)."""
    code = (
        "from numba import njit\n"
        "from invpend._compat import numba_internals as ni\n"
        "f = njit(lambda x: x + 1)\n"
        "print(ni.NO_REFCOUNT, ni.load_cached(f, (1.0,)), f(1.0))\n"
    )
    assert _python(code, INVPEND_NO_PATCHES="1") == "{} None 2.0"
    assert _python(code, INVPEND_NO_PATCHES="0").startswith("{'_nrt': False}")


def test_load_cached_with_nothing_cached_loads_nothing():
    """A function numba keeps no cache for: False (nothing to load), numba compiles on the call."""
    f = njit(lambda x: 2 * x)  # no cache=True: no cache to load from
    assert ni.load_cached(f, (3.0,)) is False
    assert f(3.0) == 6.0
    assert ni.load_cached(f, (3.0,)) is True  # compiled now


@njit
def _first1(a):
    return ni.fixed_tuple(a, 1)


@njit
def _first36(a):
    return ni.fixed_tuple(a, 36)


@pytest.mark.parametrize(("first", "n"), [(_first1, 1), (_first36, 36)])
def test_fixed_tuple_compiled_equals_the_slice(first, n):
    """fixed_tuple (public numba: an overload) gives array[:n] as a tuple, in compiled code and in Python."""
    a = np.random.default_rng(n).standard_normal(40)
    assert first(a) == tuple(a[:n])
    assert ni.fixed_tuple(a, n) == tuple(a[:n])


def test_no_numba_internals_outside_compat():
    """house_check: no use of numba's private or internal API outside invpend/_compat."""
    tool = ROOT.parent / "shared" / "tools" / "house_check.py"
    if not tool.exists():
        pytest.skip("shared/tools/house_check.py is not beside the project")
    out = subprocess.run([sys.executable, str(tool)], capture_output=True, text=True, cwd=ROOT).stdout
    assert "private or internal dependency APIs outside _compat" in out
    numba_lines = [line for line in out.splitlines() if "(numba" in line]
    assert numba_lines == []
