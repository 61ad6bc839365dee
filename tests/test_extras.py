"""A missing extra's message gives a pip command that works where invpend is installed (issue 26).

``pip install 'invpend[gym]'`` fails from a checkout ("No matching distribution found"):
from a checkout the command is ``pip install -e '.[gym]'`` (or the checkout's path), from an
index ``pip install 'invpend[gym]'``.  :mod:`invpend.extras` decides once; every message uses it.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from invpend import cli
from invpend.extras import install_command, source

from .conftest import require

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "invpend"


def test_from_this_checkout_the_command_installs_the_checkout(tmp_path):
    assert source() == ("checkout", ROOT)
    assert install_command("gym", cwd=ROOT) == "pip install -e '.[gym]'"
    assert install_command("studio", cwd=tmp_path) == f"pip install -e '{ROOT}[studio]'"


def _installed_copy(tmp_path: Path, direct_url: dict | None) -> Path:
    """invpend's extras module as pip lays out an installed package: site/invpend/ beside its dist-info
    (with PEP 610's direct_url.json when pip installed it from a local folder)."""
    site = tmp_path / "site"
    (site / "invpend").mkdir(parents=True)
    (site / "invpend" / "__init__.py").write_text("")
    shutil.copy(SRC / "extras.py", site / "invpend" / "extras.py")
    info = site / "invpend-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: invpend\nVersion: 0.1.0\n")
    if direct_url is not None:
        (info / "direct_url.json").write_text(json.dumps(direct_url))
    return site


def _command_there(site: Path, cwd: Path) -> str:
    code = "from invpend.extras import install_command; print(install_command('gym'))"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=cwd, check=True)
    return out.stdout.strip()


def test_installed_from_an_index_the_command_asks_the_index(tmp_path):
    site = _installed_copy(tmp_path, direct_url=None)
    assert _command_there(site, tmp_path) == "pip install 'invpend[gym]'"


def test_installed_from_a_local_folder_the_command_names_that_folder(tmp_path):
    project = tmp_path / "my clone"  # a space: the command is quoted for the shell
    project.mkdir()
    (project / "pyproject.toml").write_text('[project]\nname = "invpend"\n')
    site = _installed_copy(tmp_path, direct_url={"url": project.as_uri(), "dir_info": {}})
    assert _command_there(site, tmp_path) == f"pip install '{project}[gym]'"
    site2 = tmp_path / "other"
    shutil.copytree(site, site2)
    (site2 / "invpend-0.1.0.dist-info" / "direct_url.json").write_text(
        json.dumps({"url": project.as_uri(), "dir_info": {"editable": True}})
    )
    assert _command_there(site2, project) == "pip install -e '.[gym]'"
    assert _command_there(site2, tmp_path) == f"pip install -e '{project}[gym]'"


def test_a_folder_that_is_gone_falls_back_to_the_index(tmp_path):
    site = _installed_copy(tmp_path, direct_url={"url": (tmp_path / "deleted").as_uri(), "dir_info": {}})
    assert _command_there(site, tmp_path) == "pip install 'invpend[gym]'"


def test_no_message_of_the_package_types_its_own_pip_command():
    """Every string in the code that says ``pip install 'invpend[...]'`` is a docstring; messages
    take the command from install_command."""
    found = []
    for path in SRC.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docstrings = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))
            and node.body
            and isinstance(node.body[0], ast.Expr)
            and isinstance(node.body[0].value, ast.Constant)
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                if "invpend[" in node.value and "pip install" in node.value:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not found, found


@pytest.mark.parametrize(
    "blocked, argv, extra",
    [
        ("pyarrow", ["sweep", "robustness", "--format", "parquet", "--out", "{tmp}/never"], "parquet"),
        ("dask.distributed", ["sweep", "robustness", "--workers", "2", "--out", "{tmp}/never"], "dask"),
        ("pyarrow.parquet", ["identify", "{tmp}/run.parquet", "--fit", "M"], "parquet"),
        ("panel", ["studio", "--no-show"], "studio"),
    ],
)
def test_each_missing_extra_message_ends_with_the_command_that_works_here(
    monkeypatch, capsys, tmp_path, blocked, argv, extra
):
    (tmp_path / "run.parquet").write_bytes(b"PAR1")
    monkeypatch.setitem(sys.modules, blocked, None)  # importing it now raises ImportError
    assert cli.main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.endswith(install_command(extra)), err
    assert not (tmp_path / "never").exists()


def test_render_human_without_pygame_names_the_command(monkeypatch):
    require("gymnasium")
    from invpend.envs import render

    monkeypatch.setitem(sys.modules, "pygame", None)
    with pytest.raises(ModuleNotFoundError) as exc:
        render.Window(60, 40, 50.0, "t")
    assert install_command("gym") in str(exc.value)
