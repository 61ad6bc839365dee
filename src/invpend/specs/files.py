"""Reading spec files: a TOML file, or one shipped as package data, by name."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from .base import ScenarioError


def package_files(folder: str) -> dict[str, Path]:
    """The TOML files shipped in ``invpend/data/<folder>``, by name.

    Parameters
    ----------
    folder : str
        ``"scenarios"`` or ``"sweeps"``.

    Returns
    -------
    dict of str to pathlib.Path
        File stem to path, sorted by name.
    """
    root = resources.files("invpend") / "data" / folder
    return {
        Path(p.name).stem: Path(str(p))
        for p in sorted(root.iterdir(), key=lambda p: p.name)
        if p.name.endswith(".toml")
    }


def read_toml(path_or_name, shipped_files: dict[str, Path], noun: str, listing: str) -> tuple[dict, Path]:
    """A TOML file, or a shipped one by name, as (data, path); one-line errors.

    Parameters
    ----------
    path_or_name : str or pathlib.Path
        A file, or the name of a shipped one (a file of that name wins).
    shipped_files : dict of str to pathlib.Path
        The shipped files by name (:func:`package_files`).
    noun : str
        What the file is, for messages (``"scenario"``, ``"sweep"``).
    listing : str
        How the messages introduce the shipped names.

    Returns
    -------
    tuple of (dict, pathlib.Path)
        The parsed TOML and the file read.

    Raises
    ------
    ScenarioError
        If the file is missing, unreadable or not valid TOML.
    """
    path = Path(path_or_name)
    if not path.is_file() and str(path_or_name) in shipped_files:
        path = shipped_files[str(path_or_name)]
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        missing = "scenario file" if noun == "scenario" else noun
        raise ScenarioError(f"no {missing} {str(path)!r} ({listing}: {', '.join(shipped_files)})") from None
    except IsADirectoryError:
        raise ScenarioError(f"{str(path)!r} is a folder: give a {noun} TOML file or a shipped name") from None
    except OSError as exc:
        raise ScenarioError(f"cannot read {noun} {str(path)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"cannot read {noun} {str(path)!r}: {exc}") from None
    try:
        return tomllib.loads(text), path
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{noun} {str(path)!r} is not valid TOML: {exc}") from None
