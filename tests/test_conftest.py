"""tests/conftest.py's helpers: a check that cannot run skips locally and fails under CI."""

import pytest
from _pytest.outcomes import Failed, Skipped

from . import conftest


@pytest.mark.parametrize("ci, outcome", [(False, Skipped), (True, Failed)])
def test_unavailable_skips_locally_and_fails_under_ci(monkeypatch, ci, outcome):
    monkeypatch.setattr(conftest, "IN_CI", ci)
    with pytest.raises(outcome, match="no such tool"):
        conftest.unavailable("no such tool")
    with pytest.raises(outcome, match="invpend_no_such_module is not installed"):
        conftest.require("invpend_no_such_module")
    assert conftest.require("json").dumps([1]) == "[1]"  # present: the module itself


def test_no_test_skips_a_missing_module_silently_under_ci():
    """pytest.importorskip skips under CI as well; every test asks conftest.require instead."""
    from pathlib import Path

    call = "pytest." + "importorskip("  # (spelt in two, so that this file is not a caller)
    tests = sorted(Path(__file__).parent.glob("test_*.py"))
    assert [p.name for p in tests if call in p.read_text(encoding="utf-8")] == []
