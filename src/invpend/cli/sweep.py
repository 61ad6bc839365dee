"""``invpend sweep``: many runs on threads or a Dask cluster."""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputFileError, InvpendError
from ..extras import install_command
from . import common


def _close_dask(client, cluster) -> None:
    """Close the sweep's Dask client and local cluster; a slow shutdown does not fail the command.

    The results are in the parent by now (and chunk files on disk), so a cluster that does not
    close in time under load (distributed's close raises TimeoutError then) is left to exit with
    this process instead of turning a finished sweep into a traceback.
    """
    for closable in (client, cluster):
        if closable is None:
            continue
        try:
            closable.close(timeout=30)
        except (TimeoutError, OSError, RuntimeError):
            pass


def cmd_sweep(ns) -> None:
    """``invpend sweep``: run a sweep file (threads or a Dask cluster) and summarise it.

    Parameters
    ----------
    ns : argparse.Namespace
        The parsed arguments.
    """
    if _listed(ns):
        return
    from ..app import sweeps

    if ns.spec is None:
        raise InputFileError("sweep needs a spec file or name (see invpend sweep --list)")
    sweeps.check_client_args(ns.workers, ns.scheduler)
    from ..writers.outputs import check_folder

    check_folder(Path(ns.out))
    data, name = sweeps.load_spec(ns.spec)
    job = sweeps.plan(data, name)
    fmt, folder = _storage(ns, job)
    import matplotlib

    matplotlib.use("Agg")
    from tqdm import tqdm

    client, cluster = _dask(ns)
    try:
        with tqdm(
            total=job.runs,
            unit="run",
            desc=job.spec_name,
            file=sys.stderr,
            disable=ns.quiet or not sys.stderr.isatty(),
        ) as bar:
            result = sweeps.run(
                job,
                progress=bar,
                client=client,
                folder=folder,
                resume=ns.resume,
                spec_data=data,
                chunk=ns.chunk,
                fmt=fmt,
            )
        if result.interrupted and not result.finished:
            raise KeyboardInterrupt  # nothing finished: nothing to keep
    finally:
        _close_dask(client, cluster)
    return _write(ns, job, result, folder)


def _listed(ns) -> bool:
    """``--schema`` and ``--list``: print, and say the command is done."""
    if ns.schema:
        from ..specs.sweep_spec import json_schema
        from ..writers.outputs import dumps

        sys.stdout.write(dumps(json_schema()))
        return True
    if ns.list:
        from ..app import sweeps

        for name, path in sweeps.shipped().items():
            data, _ = sweeps.load_spec(path)
            sys.stdout.write(f"{name:<12} {data.get('description', '')}\n")
        return True
    return False


def _storage(ns, job) -> tuple[str, Path | None]:
    """(format, dataset folder or None for results.csv), after checking the format options."""
    from ..app import sweeps

    if ns.chunk is not None and ns.chunk < 1:
        raise InvpendError(f"--chunk must be >= 1, got {ns.chunk}")
    return sweeps.storage(job, ns.format, resume=ns.resume, out=Path(ns.out))


def _dask(ns):
    """(client, local cluster) for ``--workers`` / ``--scheduler``; (None, None) for threads."""
    if ns.workers is None and ns.scheduler is None:
        return None, None
    try:
        import logging

        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise InvpendError(f"--workers and --scheduler need Dask: {install_command('dask')}") from None
    try:
        if ns.scheduler is not None:
            return Client(ns.scheduler, timeout=10), None
        # On 127.0.0.1 only.  No dashboard; the scheduler's HTTP server (health, metrics), which it
        # starts anyway, on a free port of 127.0.0.1 rather than 8787 (taken: a warning).
        # distributed's own log lines stay off the terminal: at close under load a worker slow to exit
        # is "still alive after 4.0 seconds, killing", and one whose scheduler closed first logs its
        # failed heartbeat as an ERROR with a traceback.  A chunk that fails still fails the sweep:
        # its exception comes back through its future.
        # The workers ignore SIGINT (sim/_dask_worker.py): the terminal's Ctrl-C reaches the whole
        # process group, and the command alone stops the sweep (keeps what finished, exit 130).
        cluster = LocalCluster(
            n_workers=ns.workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.CRITICAL,
            preload=["invpend.sim._dask_worker"],
        )
        return Client(cluster), cluster
    except (OSError, ValueError, TimeoutError) as exc:
        raise InvpendError(f"cannot reach the Dask scheduler {ns.scheduler!r}: {exc}") from None


def _write(ns, job, result, folder: Path | None):
    """Write the summary, results.csv (without a dataset folder) and the figure; print the summary."""
    from ..app import sweeps
    from ..plotting import sweeps as psw
    from ..writers import outputs

    summary = sweeps.summarize(result)
    figure = {"roa": psw.roa_figure, "robustness": psw.robustness_figure, "gains": psw.gains_figure}[job.kind]
    writers = {"summary.json": outputs.json_writer(summary)}
    if folder is None:
        writers = {"results.csv": lambda path: sweeps.write_csv(result, path)} | writers
    if result.finished:
        writers[f"{job.kind}.png"] = outputs.figure_writer(lambda: figure(result, summary))
    written = outputs.write_all(Path(ns.out), writers)
    if folder is not None:
        written.insert(0, folder)
    text = sweeps.format_summary(summary)
    common.emit(ns, summary, text + "\nwritten:\n" + "\n".join(f"  {p}" for p in written))
    if result.interrupted:  # what finished is kept; the exit status still says Ctrl-C
        more = "; --resume runs the rest" if folder is not None else ""
        sys.stderr.write(f"invpend: interrupted: kept the {result.finished} of {job.runs} runs that finished{more}\n")
        return common.INTERRUPTED
    return None
