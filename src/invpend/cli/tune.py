"""``invpend tune SPEC.toml``: tune a controller to a requirement sheet and write the result folder.

Exit status 0 when the tuned design meets every requirement, 1 when none found does (the closest
design is written all the same, the binding requirements named), 2 for a bad file or a
requirement that cannot be computed for its controller (one line), 130 on Ctrl-C (nothing written).
``invpend.cli`` registers it with :func:`add_parser` and calls :func:`run`.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputFileError, InvpendError
from ..extras import install_command

#: the exit status when the requirements cannot all be met
NOT_MET = 1


def add_parser(subparsers) -> None:
    """Add ``tune`` to the ``invpend`` subcommands.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The top parser's subcommands.
    """
    p = subparsers.add_parser("tune", help="tune a controller's gains or weights to a requirement sheet")
    p.add_argument(
        "spec", nargs="?", help="a tune TOML file (a scenario with [tune] and [requirements]) or a shipped name"
    )
    p.add_argument("--list", action="store_true", help="list the shipped tune files")
    p.add_argument("--schema", action="store_true", help="print the JSON Schema of a tune file")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default ./out/<name of the tune file>)")
    p.add_argument("--seed", type=int, default=None, metavar="N", help="the search's seed (default: tune.seed)")
    p.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="run the batches on the Dask scheduler at ADDRESS"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def _client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise InvpendError(f"--scheduler needs Dask: {install_command('dask')}") from None
    try:
        return Client(address, timeout=10)
    except (OSError, ValueError, TimeoutError) as exc:
        raise InvpendError(f"cannot reach the Dask scheduler {address!r}: {exc}") from None


def writers(result) -> dict:
    """The result folder's files: name -> writer (for :func:`invpend.writers.outputs.write_all`).

    Parameters
    ----------
    result : invpend.tuning.result.TuneResult
        The tuning.

    Returns
    -------
    dict of str to callable
    """
    from ..plotting import tuning as figures
    from ..writers import outputs

    return {
        "tuned.toml": outputs.text_writer(result.tuned_toml()),
        "summary.json": outputs.json_writer(result.summary()),
        "summary.txt": outputs.text_writer(result.text() + "\n"),
        "envelope.png": outputs.figure_writer(lambda: figures.envelope_figure(result)),
        "poles.png": outputs.figure_writer(lambda: figures.pole_figure(result)),
        "convergence.png": outputs.figure_writer(lambda: figures.convergence_figure(result)),
    }


def run(args) -> int:
    """Run ``invpend tune`` on parsed arguments.

    Parameters
    ----------
    args : argparse.Namespace
        From the parser :func:`add_parser` made.

    Returns
    -------
    int
        0: every requirement met; 1: not met (the closest design written).

    Raises
    ------
    invpend.errors.InvpendError
        A bad file, option or uncomputable requirement (the CLI prints it on one line, status 2).
    KeyboardInterrupt
        Ctrl-C (the CLI prints one line, status 130); nothing is written.
    """
    from ..writers.outputs import dumps

    if args.schema:
        from ..specs.tune_spec import json_schema

        sys.stdout.write(dumps(json_schema()))
        return 0
    from ..tuning import load, shipped, tune

    if args.list:
        from ..specs.files import read_toml

        for name, path in shipped().items():
            data, _ = read_toml(path, {}, "tune file", "shipped tune files")
            sys.stdout.write(f"{name:<18} {data.get('description', '')}\n")
        return 0
    if args.spec is None:
        raise InputFileError("tune needs a tune file or name (see invpend tune --list)")
    if args.seed is not None and args.seed < 0:
        raise InvpendError(f"--seed must be >= 0, got {args.seed}")
    from ..writers import outputs

    spec, data = load(args.spec)
    out = Path(args.out) if args.out is not None else Path("out") / spec.name  # its own folder, as simulate's
    outputs.check_folder(out)
    from ..tuning.problem import problem, require_local

    pr = problem(spec, data)  # a requirement it cannot compute: one line now, before any work
    if args.scheduler is not None:
        require_local(pr)
    import matplotlib

    matplotlib.use("Agg")
    from tqdm import tqdm

    client = _client(args.scheduler) if args.scheduler is not None else None
    try:
        with tqdm(total=spec.tune.budget, unit="design", desc=spec.name, file=sys.stderr,
                  disable=args.quiet or not sys.stderr.isatty()) as bar:  # fmt: skip
            result = tune(data, seed=args.seed, client=client, progress=bar)
    finally:  # (Ctrl-C inside a compiled batch, a SystemError with the interrupt in its chain: main() says it)
        if client is not None:
            try:
                client.close(timeout=30)
            except (TimeoutError, OSError, RuntimeError):
                pass
    written = outputs.write_all(out, writers(result))
    text = result.text() + "\nwritten:\n" + "\n".join(f"  {p}" for p in written)
    sys.stdout.write(dumps(result.summary()) if args.json else text.rstrip() + "\n")
    return 0 if result.met else NOT_MET
