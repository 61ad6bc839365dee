"""invpend's command line: parse, call the library, print.

``main`` runs one command; the handlers live beside it, one module per group of commands
(:mod:`.models`, :mod:`.scenarios`, :mod:`.sweep`, :mod:`.studies`, :mod:`.tune`), the parser in
:mod:`.arguments`.  User errors print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import sys

from ..errors import InvpendError
from .arguments import parser
from .common import INTERRUPTED, interrupted
from .models import cmd_derive, cmd_lqr, cmd_model, cmd_pid, cmd_reproduce
from .scenarios import cmd_animate, cmd_diagram, cmd_export_gains, cmd_report, cmd_simulate, cmd_studio
from .studies import cmd_identify, cmd_mpc_study
from .sweep import cmd_sweep
from .tune import run as cmd_tune

__all__ = ["COMMANDS", "INTERRUPTED", "main", "parser"]

COMMANDS = {
    "tune": cmd_tune,
    "studio": cmd_studio,
    "identify": cmd_identify,
    "sweep": cmd_sweep,
    "report": cmd_report,
    "animate": cmd_animate,
    "export-gains": cmd_export_gains,
    "derive": cmd_derive,
    "simulate": cmd_simulate,
    "mpc-study": cmd_mpc_study,
    "diagram": cmd_diagram,
    "model": cmd_model,
    "lqr": cmd_lqr,
    "pid": cmd_pid,
    "reproduce": cmd_reproduce,
}


def main(argv: list[str] | None = None) -> int:
    """Run one command: 0 done, 2 a user error (one line), 130 interrupted (one line).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``invpend``; ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        The exit status.
    """
    import os
    import warnings

    if "numpy" not in sys.modules:
        # the commands' linear algebra is 4x4 to a few hundred: BLAS threads only cost (OpenBLAS's
        # spin while waiting for work: 0.27 s of CPU in `simulate lqr`, taken from its figure processes)
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    try:
        with warnings.catch_warnings(record=True) as caught:
            # numerical warnings (overflow in scipy, a failed QZ iteration) are not shown: a user
            # error gets its one line, a finished command a one-line note that they happened
            warnings.simplefilter("always")
            ns = parser().parse_args(argv)
            status = COMMANDS[ns.command](ns) or 0
    except InvpendError as exc:
        sys.stderr.write(f"invpend: error: {exc}\n")
        return 2
    except KeyboardInterrupt:  # Ctrl-C: the writers have removed their temporary files
        sys.stderr.write("invpend: interrupted\n")
        return INTERRUPTED
    except SystemError as exc:
        # Ctrl-C while a numba-compiled call runs: the interrupt surfaces when the call returns, and
        # CPython reports it as "returned a result with an exception set", the KeyboardInterrupt in its chain
        if not interrupted(exc):
            raise
        sys.stderr.write("invpend: interrupted\n")
        return INTERRUPTED
    except BrokenPipeError:  # the reader went away (invpend ... | head): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    numeric = [w for w in caught if issubclass(w.category, RuntimeWarning | UserWarning)]
    if numeric and status == 0:
        first = numeric[0]
        sys.stderr.write(
            f"invpend: note: {len(numeric)} numerical warning(s) while computing; first: "
            f"{first.category.__name__}: {str(first.message).splitlines()[0]}\n"
        )
    if argv is None:  # the process ends next: its last collection would walk every object the
        import gc  # imports made (about 0.1 s after numba and scipy), for nothing

        gc.freeze()
    return status
