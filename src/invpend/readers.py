"""Reading user files (matrices, weights) with one-line errors."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from .errors import InputFileError


def load_mapping(path: str | Path, what: str) -> dict:
    """A TOML (``.toml``) or JSON (anything else) file as a dict.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    what : str
        What the file holds, for error messages (``"matrices"``, ``"preset"``).

    Returns
    -------
    dict
        The top-level table.

    Raises
    ------
    InputFileError
        If the file cannot be read, is not UTF-8, is malformed or is not a table.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputFileError(f"cannot read {what} file {str(path)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InputFileError(f"{what} file {str(path)!r} is not UTF-8 text") from None
    try:
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(f"{what} file {str(path)!r} is malformed: {exc}") from None
    if not isinstance(data, dict):
        raise InputFileError(f"{what} file {str(path)!r} must hold a table/object at the top level")
    return data


def check_keys(data: dict, allowed: set[str], required: set[str], where: str) -> None:
    """Fail with one line on the first unknown or missing key.

    Parameters
    ----------
    data : dict
        A table read from a file.
    allowed : set of str
        The keys it may have.
    required : set of str
        The keys it must have.
    where : str
        Where the table is, for the message (``"matrices file 'm.toml'"``).

    Raises
    ------
    InputFileError
        Naming the key.
    """
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise InputFileError(f"unknown key {unknown[0]!r} in {where}; allowed: {', '.join(sorted(allowed))}")
    missing = sorted(required - set(data))
    if missing:
        raise InputFileError(f"missing key {missing[0]!r} in {where}")


MATRIX_KEYS = {"A", "B", "C", "D", "states", "inputs", "outputs"}


def load_matrices(path: str | Path) -> dict:
    """A, B, C, optional D and optional names from a TOML/JSON file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file, with keys A, B, C and optionally D, ``states``, ``inputs``, ``outputs``.

    Returns
    -------
    dict
        The file's table (unvalidated: :func:`invpend.models.linear.validated` checks it).
    """
    data = load_mapping(path, "matrices")
    check_keys(data, MATRIX_KEYS, {"A", "B", "C"}, f"matrices file {str(path)!r}")
    return data


def load_weight(path: str | Path, name: str = "Q"):
    """A weight matrix: key ``Q`` (or ``name``) in a TOML/JSON file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.
    name : str
        The key that holds the matrix.

    Returns
    -------
    list
        The matrix as a list of rows (unvalidated).
    """
    data = load_mapping(path, f"{name} weight")
    check_keys(data, {name}, {name}, f"{name} weight file {str(path)!r}")
    if not isinstance(data[name], list):
        raise InputFileError(f"{name} in {str(path)!r} must be a matrix (a list of rows)")
    return data[name]
