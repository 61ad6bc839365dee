"""Conversions of results to JSON-ready data and to readable text."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..analysis import Structure
from ..models import transfer

if TYPE_CHECKING:
    import control


def matrix(a) -> list[list[float]]:
    """A matrix (or a vector or scalar, as one row) as a list of rows of floats, for JSON.

    Parameters
    ----------
    a : array_like
        The values.

    Returns
    -------
    list of list of float
        The rows.
    """
    return [[float(v) for v in row] for row in np.atleast_2d(np.asarray(a, dtype=float))]


def complex_list(values) -> list[list[float]]:
    """Complex numbers as [re, im] pairs, sorted.

    Parameters
    ----------
    values : array_like of complex
        E.g. poles [1/s].

    Returns
    -------
    list of list of float
        ``[[re, im], ...]`` sorted by real then imaginary part.
    """
    return [[float(v.real), float(v.imag)] for v in np.sort_complex(np.asarray(values, dtype=complex))]


def model_dict(sys: control.StateSpace, struct: Structure, *, transfer_functions: bool = True) -> dict:
    """The ``invpend model --json`` object.

    Parameters
    ----------
    sys : control.StateSpace or invpend.models.linear.Matrices
        The model.
    struct : Structure
        Its structure (:func:`invpend.analysis.structure`).
    transfer_functions : bool
        Include the transfer functions, minimal and unreduced (they need python-control).

    Returns
    -------
    dict
        A, B, C, D, names, poles as [re, im], stability, ranks and the transfer functions'
        coefficients.
    """
    out = {
        "A": matrix(sys.A),
        "B": matrix(sys.B),
        "C": matrix(sys.C),
        "D": matrix(sys.D),
        "states": list(sys.state_labels),
        "inputs": list(sys.input_labels),
        "outputs": list(sys.output_labels),
        "poles": complex_list(struct.poles),
        "stability": struct.stability,
        "controllable": struct.controllable,
        "observable": struct.observable,
        "controllability_rank": struct.controllability_rank,
        "observability_rank": struct.observability_rank,
    }
    if transfer_functions:
        chans = transfer.channels(sys)
        out["transfer_functions"] = {ch.key: transfer.coefficients(ch.minimal) for ch in chans}
        out["transfer_functions_unreduced"] = {ch.key: transfer.coefficients(ch.unreduced) for ch in chans}
    return out


def format_matrix(a, digits: int = 5, indent: str = "  ") -> str:
    """A matrix as aligned text, one bracketed row per line.

    Parameters
    ----------
    a : array_like
        The matrix (a vector or scalar is one row).
    digits : int
        Significant figures.
    indent : str
        Put before every row.

    Returns
    -------
    str
        The text.
    """
    a = np.atleast_2d(np.asarray(a, dtype=float))
    cells = [[f"{v:.{digits}g}" for v in row] for row in a]
    width = max(len(c) for row in cells for c in row)
    return "\n".join(indent + "[" + "  ".join(c.rjust(width) for c in row) + "]" for row in cells)


def format_vector(values, digits: int = 6) -> str:
    """A real vector in its own order.

    Parameters
    ----------
    values : array_like
        The vector (flattened).
    digits : int
        Significant figures.

    Returns
    -------
    str
        ``"[v1, v2, ...]"``.
    """
    return "[" + ", ".join(f"{float(v):.{digits}g}" for v in np.ravel(values)) + "]"


def format_complex(values, digits: int = 5) -> str:
    """Complex numbers (poles, zeros), sorted.

    Parameters
    ----------
    values : array_like of complex
        The numbers.
    digits : int
        Significant figures of each part.

    Returns
    -------
    str
        ``"[-1.2, 3+4j, ...]"``, real numbers without an imaginary part.
    """
    out = []
    for v in np.sort_complex(np.asarray(values, dtype=complex)):
        if abs(v.imag) < 1e-12 * max(1.0, abs(v)):
            out.append(f"{v.real:.{digits}g}")
        else:
            out.append(f"{v.real:.{digits}g}{v.imag:+.{digits}g}j")
    return "[" + ", ".join(out) + "]"


def format_model(sys: control.StateSpace, struct: Structure) -> str:
    """The readable ``invpend model`` summary: names, A, B, C, D, poles, ranks, transfer functions.

    Parameters
    ----------
    sys : control.StateSpace
        The model.
    struct : Structure
        Its structure (:func:`invpend.analysis.structure`).

    Returns
    -------
    str
        The text, several lines.
    """
    lines = [
        f"states:  {', '.join(sys.state_labels)}",
        f"inputs:  {', '.join(sys.input_labels)}",
        f"outputs: {', '.join(sys.output_labels)}",
        "A =",
        format_matrix(sys.A),
        "B =",
        format_matrix(sys.B),
        "C =",
        format_matrix(sys.C),
        "D =",
        format_matrix(sys.D),
        f"open-loop poles: {format_complex(struct.poles)}  ({struct.stability})",
        f"controllable: {struct.controllable} (rank {struct.controllability_rank} of {struct.n_states}); "
        f"observable: {struct.observable} (rank {struct.observability_rank} of {struct.n_states})",
        "transfer functions (unreduced = det(sI - A) denominator; minimal = common factors cancelled):",
    ]
    for ch in transfer.channels(sys):
        lines.append(f"  {ch.key}: {transfer.format_tf(ch.unreduced)}")
        lines.append(f"  {' ' * len(ch.key)}  minimal {transfer.format_tf(ch.minimal)}")
        lines.append(f"  {' ' * len(ch.key)}  poles {format_complex(ch.poles)}, zeros {format_complex(ch.zeros)}")
    return "\n".join(lines)
