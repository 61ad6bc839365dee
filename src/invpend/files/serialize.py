"""Conversions of results to JSON-ready data and to readable text."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..analysis import Structure

if TYPE_CHECKING:
    import control


def matrix(a) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.atleast_2d(np.asarray(a, dtype=float))]


def complex_list(values) -> list[list[float]]:
    """Complex numbers as [re, im] pairs, sorted."""
    return [[float(v.real), float(v.imag)] for v in np.sort_complex(np.asarray(values, dtype=complex))]


def model_dict(sys: control.StateSpace, struct: Structure, *, transfer_functions: bool = True) -> dict:
    """The ``invpend model --json`` object (without its transfer functions if not ``transfer_functions``:
    they need python-control)."""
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
        from ..models import transfer

        chans = transfer.channels(sys)
        out["transfer_functions"] = {ch.key: transfer.coefficients(ch.minimal) for ch in chans}
        out["transfer_functions_unreduced"] = {ch.key: transfer.coefficients(ch.unreduced) for ch in chans}
    return out


def format_matrix(a, digits: int = 5, indent: str = "  ") -> str:
    a = np.atleast_2d(np.asarray(a, dtype=float))
    cells = [[f"{v:.{digits}g}" for v in row] for row in a]
    width = max(len(c) for row in cells for c in row)
    return "\n".join(indent + "[" + "  ".join(c.rjust(width) for c in row) + "]" for row in cells)


def format_vector(values, digits: int = 6) -> str:
    """A real vector in its own order."""
    return "[" + ", ".join(f"{float(v):.{digits}g}" for v in np.ravel(values)) + "]"


def format_complex(values, digits: int = 5) -> str:
    """Complex numbers (poles, zeros), sorted."""
    out = []
    for v in np.sort_complex(np.asarray(values, dtype=complex)):
        if abs(v.imag) < 1e-12 * max(1.0, abs(v)):
            out.append(f"{v.real:.{digits}g}")
        else:
            out.append(f"{v.real:.{digits}g}{v.imag:+.{digits}g}j")
    return "[" + ", ".join(out) + "]"


def format_model(sys: control.StateSpace, struct: Structure) -> str:
    from ..models import transfer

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
