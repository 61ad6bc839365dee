"""What the command handlers share: the model options, the JSON-or-text output, the header."""

from __future__ import annotations

import sys

from ..params import parse_assignments

COMMAND_PRESETS = {"pid": "problem4-pid"}

#: the exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)
INTERRUPTED = 130


def interrupted(exc: BaseException) -> bool:
    """True if ``exc`` is, or was raised while handling, a KeyboardInterrupt (Ctrl-C).

    Ctrl-C while numba-compiled code runs surfaces when the call returns, as a SystemError ("returned
    a result with an exception set") whose cause is the interrupt; a compiled batch run from threads can
    wrap it several SystemErrors deep, so the whole chain of causes and contexts is searched.

    Parameters
    ----------
    exc : BaseException
        The exception caught.

    Returns
    -------
    bool
        Whether a KeyboardInterrupt is in its chain.
    """
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def options(ns):
    """The model options of a parsed command line (``--preset``, ``--set``, ...).

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    invpend.models.build.ModelOptions
        The options :func:`invpend.models.build.build` takes.
    """
    from ..models.build import ModelOptions

    return ModelOptions(
        preset=ns.preset or COMMAND_PRESETS.get(ns.command, "problem4"),
        overrides=parse_assignments(ns.set),
        pendulum=ns.pendulum,
        convention=ns.convention,
        input=ns.input,
        matrices=ns.matrices,
        preset_file=ns.preset_file,
    )


def model_dict(model, *, transfer_functions: bool = True) -> dict:
    """The model as JSON-ready data (source, parameters, motor, matrices, structure).

    Parameters
    ----------
    model : invpend.models.build.Model
        A built model.
    transfer_functions : bool
        Include the transfer functions.

    Returns
    -------
    dict
        JSON-ready data (SI units, as the model's).
    """
    from .. import analysis
    from ..writers import serialize

    out = {"source": model.source}
    if model.params is not None:
        out["parameters"] = model.params.as_dict()
    if model.motor is not None:
        out["motor"] = model.motor.as_dict() | {
            "force_gain_N_per_V": model.motor.force_gain,
            "damping_N_s_per_m": model.motor.damping,
        }
    sys = model.sys if transfer_functions else model.lin
    out |= serialize.model_dict(sys, analysis.structure(sys), transfer_functions=transfer_functions)
    return out


def emit(ns, data: dict, text: str) -> None:
    """Print ``data`` as strict JSON with ``--json``, else ``text``.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments (``ns.json``).
    data : dict
        What ``--json`` prints.
    text : str
        What is printed otherwise.
    """
    if ns.json:
        from ..writers.outputs import dumps

        sys.stdout.write(dumps(data))
    else:
        sys.stdout.write(text.rstrip() + "\n")


def header(model) -> str:
    """The model's source, parameters and motor, one line each.

    Parameters
    ----------
    model : invpend.models.build.Model
        A built model.

    Returns
    -------
    str
        The lines.
    """
    lines = [f"model: {model.source}"]
    if model.params is not None:
        lines.append(f"parameters: {model.params.describe()}")
    if model.motor is not None:
        lines.append(f"motor: {model.motor.describe()}; input V [V]")
    return "\n".join(lines)
