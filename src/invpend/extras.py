"""How to install an optional extra, said in a form that works where invpend is installed.

``pip install 'invpend[gym]'`` asks a package index for invpend; from a clone of the
repository (``make run``, ``pip install -e .``) there is none to ask, and pip answers "No
matching distribution found".  Every message about a missing extra takes its command from
:func:`install_command`, which looks once at how this invpend was installed:

- imported from a source tree (an editable install, or ``src/`` on the path): that checkout,
  ``pip install -e '.[gym]'`` from its folder, ``pip install -e '/path/to/checkout[gym]'``
  from anywhere else;
- installed from a local folder or file (``pip install .``, ``pip install invpend.whl``):
  pip's ``direct_url.json`` names it, ``pip install '/path/to/it[gym]'``;
- otherwise (from an index): ``pip install 'invpend[gym]'``.
"""

from __future__ import annotations

import functools
import json
import shlex
from pathlib import Path
from urllib.parse import unquote, urlsplit

DIST = "invpend"


@functools.cache
def source() -> tuple[str, Path | None]:
    """Where this invpend comes from: ``("checkout", root)``, ``("local", path)`` or ``("index", None)``.

    Returns
    -------
    tuple of (str, Path or None)
        The kind and, for a checkout or a local install, its folder or file.
    """
    here = Path(__file__).resolve().parent  # .../src/invpend in a checkout
    root = here.parents[1]
    if here.parent.name == "src" and _is_project(root / "pyproject.toml"):
        return "checkout", root
    local = _direct_url()
    if local is not None and local.exists():
        return ("checkout" if _is_project(local / "pyproject.toml") and _editable() else "local"), local
    return "index", None


def install_command(extra: str, *, cwd: Path | None = None) -> str:
    """The pip command that installs ``extra`` for this invpend.

    Parameters
    ----------
    extra : str
        The extra's name (``"gym"``, ``"studio"``, ``"mpc"``, ``"dask"``, ``"parquet"``, ``"docs"``).
    cwd : Path, optional
        The folder the command is typed in (default: the current one); a checkout there is ``.``.

    Returns
    -------
    str
        For example ``pip install -e '.[gym]'`` (a checkout) or ``pip install 'invpend[gym]'`` (an index).
    """
    kind, path = source()
    if kind == "index" or path is None:
        return f"pip install {shlex.quote(f'{DIST}[{extra}]')}"
    here = Path.cwd() if cwd is None else cwd
    try:
        same = here.resolve() == path
    except OSError:
        same = False
    where = "." if same else str(path)
    target = shlex.quote(f"{where}[{extra}]")  # always quoted: the brackets are a shell pattern
    return f"pip install -e {target}" if kind == "checkout" else f"pip install {target}"


def _is_project(pyproject: Path) -> bool:
    try:
        text = pyproject.read_text(encoding="utf-8")
    except OSError:
        return False
    return f'name = "{DIST}"' in text


def _dist_text(name: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.distribution(DIST).read_text(name)
    except (metadata.PackageNotFoundError, OSError):
        return None


def _direct_url() -> Path | None:
    """The local folder or file pip installed this invpend from (PEP 610 ``direct_url.json``), if any."""
    from urllib.request import url2pathname

    text = _dist_text("direct_url.json")
    if not text:
        return None
    try:
        url = json.loads(text).get("url", "")
    except (ValueError, AttributeError):
        return None
    parts = urlsplit(url)
    if parts.scheme != "file":
        return None
    return Path(url2pathname(unquote(parts.path))).resolve()


def _editable() -> bool:
    text = _dist_text("direct_url.json") or "{}"
    try:
        return bool(json.loads(text).get("dir_info", {}).get("editable", False))
    except (ValueError, AttributeError):
        return False


__all__ = ["install_command", "source"]
