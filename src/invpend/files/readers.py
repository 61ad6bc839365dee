"""Reading user files (matrices, weights) with one-line errors."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from ..errors import InputFileError


def load_mapping(path: str | Path, what: str) -> dict:
    """A TOML (``.toml``) or JSON (anything else) file as a dict."""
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
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise InputFileError(f"unknown key {unknown[0]!r} in {where}; allowed: {', '.join(sorted(allowed))}")
    missing = sorted(required - set(data))
    if missing:
        raise InputFileError(f"missing key {missing[0]!r} in {where}")


MATRIX_KEYS = {"A", "B", "C", "D", "states", "inputs", "outputs"}


def load_matrices(path: str | Path) -> dict:
    """A, B, C, optional D and optional names from a TOML/JSON file."""
    data = load_mapping(path, "matrices")
    check_keys(data, MATRIX_KEYS, {"A", "B", "C"}, f"matrices file {str(path)!r}")
    return data


def load_weight(path: str | Path, name: str = "Q"):
    """A weight matrix: key ``Q`` (or ``name``) in a TOML/JSON file."""
    data = load_mapping(path, f"{name} weight")
    check_keys(data, {name}, {name}, f"{name} weight file {str(path)!r}")
    if not isinstance(data[name], list):
        raise InputFileError(f"{name} in {str(path)!r} must be a matrix (a list of rows)")
    return data[name]
