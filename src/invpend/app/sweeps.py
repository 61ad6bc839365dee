"""Sweeps of many closed-loop runs: region of attraction, robustness, gain grids.

A sweep spec (TOML) names a ``kind`` and a base ``[scenario]`` (any scenario
keys: plant, controller, actuator, limits, simulation), plus the table of its
kind.  Runs go through the batch engine (:mod:`invpend.sim.batch`) in chunks, so a
progress bar can follow them, Ctrl-C keeps what finished, and the chunks can
go to Dask workers (:func:`run` with ``client``).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np

from ..errors import InvpendError
from ..extras import install_command
from ..sim import batch
from ..specs.sweep_spec import KINDS
from . import sweep_summary

# the parts' names, reached as sweeps.NAME by the CLI, the figures and the tests
from .sweep_caught import CAUGHT_MEANS, _rest_reachable, slowest_motion_rate, slowest_motion_rates  # noqa: F401
from .sweep_plan import BATCH, CHUNK, SAMPLE_BLOCK, Job, Rows, chunks, limit_label, load_spec, plan, shipped, spec  # noqa: F401
from .sweep_store import COLUMNS, CSV_MAX, FORMATS, RESULTS, SweepResult, _part, csv, write_csv, write_part  # noqa: F401
from .sweep_summary import figure_grid, format_summary, histogram, percentiles, table  # noqa: F401

__all__ = [  # the public names (the parts' other names are reached from here too, for the CLI and the figures)
    "KINDS",
    "Job",
    "SweepResult",
    "csv",
    "load_spec",
    "plan",
    "run",
    "shipped",
    "spec",
    "storage",
    "summarize",
    "table",
]


def run_chunk(job: Job, a: int, b: int) -> dict:
    """Runs a..b-1 as result columns: their labels, then COLUMNS."""
    parts = []
    for c in range(a, b, BATCH):
        r = job.rows(c, min(c + BATCH, b))
        res = batch.simulate_many(r.ctrls, r.z0, params=r.pars, duration=job.duration, u_max=r.u_max,
                                  theta_limit=job.theta_limit, x_limit=job.x_limit, n_out=201,
                                  input=job.input, motor=job.motor)  # fmt: skip
        # at rest at the end, in a loop whose slowest visible mode has had time to decay: a run that is
        # merely passing through rest (the angle-only PID's cart) is not caught
        caught = res.caught() & _rest_reachable(r, job)
        parts.append(r.labels | {"caught": caught, "settling_time": res.settling_time(),
                                 "peak_force": res.peak_force, "event": res.event.astype(str),
                                 "event_time": res.event_time, "steps": res.steps.astype(np.int64)})  # fmt: skip
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def write_chunk(job: Job, k: int, a: int, b: int, folder: str, fmt: str = "parquet") -> int:
    """Run chunk ``k`` and write it as ``part-k.parquet`` (or ``.csv``; written beside, then renamed:
    a chunk file is complete or absent).  What a Dask worker runs: the rows never travel back."""
    write_part(run_chunk(job, a, b), _part(Path(folder), k, fmt), fmt)
    return b - a


def _manifest(job: Job, spec_data, size, fmt: str = "parquet") -> dict:
    import hashlib

    digest = hashlib.sha256(json.dumps(spec_data, sort_keys=True, default=str).encode()).hexdigest()
    out = {"spec_sha256": digest, "runs": job.runs, "chunks": [list(c) for c in chunks(job, size)]}
    return out if fmt == "parquet" else out | {"format": fmt}  # a Parquet manifest as it always was


def storage(job: Job, fmt: str | None, *, resume: bool, out: Path) -> tuple[str, Path | None]:
    """Where ``invpend sweep`` keeps the runs: ``(fmt, folder)``.

    A sweep of at most ``CSV_MAX`` runs is held in memory and written as one results.csv (folder
    None), unless Parquet is asked for or a killed run is resumed; a larger one, or one resumed,
    is a dataset folder ``out/results`` of one file per chunk, written as each chunk finishes:
    Parquet where pyarrow is installed, else CSV (the same resume either way).

    Parameters
    ----------
    job : Job
        The plan.
    fmt : {"csv", "parquet"} or None
        The format asked for (None: the default above).
    resume : bool
        Whether a killed run in ``out`` is to be finished.
    out : pathlib.Path
        The output folder.

    Returns
    -------
    tuple of (str, pathlib.Path or None)
        The format and the dataset folder (None: results.csv from memory).
    """
    dataset = job.runs > CSV_MAX or resume
    if fmt is None:
        fmt = "parquet" if dataset and importlib.util.find_spec("pyarrow") is not None else "csv"
    if fmt == "parquet" and importlib.util.find_spec("pyarrow") is None:
        raise InvpendError(f"--format parquet needs pyarrow: {install_command('parquet')}")
    if fmt == "csv" and not dataset:
        return fmt, None
    if out.exists() and not out.is_dir():
        raise InvpendError(f"--out {str(out)!r} exists and is not a folder")
    return fmt, out / RESULTS


def _open_folder(job, todo, folder: Path, fmt, resume, spec_data, chunk, progress) -> list:
    """Make (or, resuming, check) the dataset folder; the chunks still to run."""
    manifest = _manifest(job, spec_data, chunk, fmt)
    mpath = folder / "_sweep.json"
    if resume:
        old = json.loads(mpath.read_text()) if mpath.exists() else None
        if old != manifest:
            raise InvpendError(
                f"--resume: {str(folder)!r} holds no run of this sweep spec with these chunks (spec, --chunk)"
            )
    else:
        shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True, exist_ok=True)
    mpath.write_text(json.dumps(manifest) + "\n")
    done = {k for k, _ in todo if _part(folder, k, fmt).exists()}
    if progress is not None and done:
        progress.update(sum(b - a for k, (a, b) in todo if k in done))
    return [(k, c) for k, c in todo if k not in done]


def _leading(parts: list) -> tuple[list, int]:
    """In memory, only the leading finished chunks count (a prefix of the runs): them, and their runs."""
    parts.sort(key=lambda p: p[0])
    keep, nxt = [], 0
    for a, cols in parts:
        if a != nxt:
            break
        keep.append((a, cols))
        nxt = a + len(cols["caught"])
    return keep, nxt


def run(
    job: Job,
    *,
    progress=None,
    client=None,
    folder=None,
    resume: bool = False,
    spec_data=None,
    chunk: int | None = None,
    fmt: str = "parquet",
) -> SweepResult:
    """Run every chunk (locally, or on a Dask ``client``); Ctrl-C keeps what finished.

    With ``folder`` each chunk is written to ``folder/part-k.parquet`` (``.csv`` with
    ``fmt="csv"``) as it finishes (by the worker that ran it, under Dask) and nothing is held in
    memory; ``resume`` keeps the chunk files a killed run of the same spec left there and runs
    only the missing ones.

    Parameters
    ----------
    job : Job
        The plan.
    progress : tqdm.tqdm, optional
        Advanced by the runs of each finished chunk.
    client : distributed.Client, optional
        A Dask client to run the chunks on.
    folder : str or pathlib.Path, optional
        Write the chunks there as a dataset, one file per chunk.
    resume : bool
        Keep the chunk files a killed run of the same spec left in ``folder``.
    spec_data : dict, optional
        The spec as parsed, to recognise the same spec on resume.
    chunk : int, optional
        Runs per chunk.
    fmt : {"parquet", "csv"}
        The format of the chunk files in ``folder`` (Parquet needs the extra ``parquet``).

    Returns
    -------
    SweepResult
        What finished.
    """
    import signal
    import threading

    if fmt not in FORMATS:
        raise InvpendError(f"the format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    todo = todo_all = list(enumerate(chunks(job, chunk)))
    parts: list = []
    if folder is not None:
        folder = Path(folder)
        todo = _open_folder(job, todo, folder, fmt, resume, spec_data, chunk, progress)
    stop = {"asked": False}
    previous = None
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C while a compiled chunk runs would surface as an error from inside numba:
        # note it instead and stop between chunks, keeping what finished
        def ask_to_stop(signum, frame):
            stop["asked"] = True

        previous = signal.signal(signal.SIGINT, ask_to_stop)
    pending: list = []
    try:
        if client is None:
            for k, (a, b) in todo:
                if stop["asked"]:
                    break
                if folder is None:
                    parts.append((a, run_chunk(job, a, b)))
                else:
                    write_chunk(job, k, a, b, str(folder), fmt)
                if progress is not None:
                    progress.update(b - a)
        else:
            parts += _run_dask(job, todo, client, folder, progress, stop, pending, fmt)
    except KeyboardInterrupt:
        stop["asked"] = True
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        if pending and stop["asked"]:
            client.cancel(pending)
    if folder is not None:
        finished = sum(b - a for k, (a, b) in todo_all if _part(folder, k, fmt).exists())
        return SweepResult(job, finished, finished < job.runs, None, folder, chunk, fmt)
    parts, finished = _leading(parts)
    return SweepResult(job, finished, finished < job.runs, parts, None, chunk)


def _run_dask(job, todo, client, folder, progress, stop, pending, fmt="parquet") -> list:
    """At most a few chunks per worker in flight (the scheduler holds no list of all chunks)."""
    from dask.distributed import as_completed

    remote = client.scatter(job, broadcast=True, hash=False)  # the plan, sent once to every worker
    width = 2 * max(1, len(client.scheduler_info().get("workers", {})) or 1)
    queue, parts = list(todo), []

    def submit(k, a, b):
        if folder is None:
            return client.submit(run_chunk, remote, a, b, pure=False)
        return client.submit(write_chunk, remote, k, a, b, str(folder), fmt, pure=False)

    bounds = {}
    for k, (a, b) in queue[:width]:
        f = submit(k, a, b)
        bounds[f.key] = (a, b)
        pending.append(f)
    queue = queue[width:]
    seq = as_completed(pending)
    for f in seq:
        a, b = bounds.pop(f.key)
        out = f.result()
        pending.remove(f)
        if folder is None:
            parts.append((a, out))
        if progress is not None:
            progress.update(b - a)
        if stop["asked"]:
            break
        if queue:
            (k, (a2, b2)), queue = queue[0], queue[1:]
            g = submit(k, a2, b2)
            bounds[g.key] = (a2, b2)
            pending.append(g)
            seq.add(g)
    return parts


def check_client_args(workers: int | None, scheduler: str | None) -> None:
    if workers is not None and scheduler is not None:
        raise InvpendError("give --workers or --scheduler, not both")
    if workers is not None and workers < 1:
        raise InvpendError(f"--workers must be >= 1, got {workers}")


def summarize(result: SweepResult) -> dict:
    """The sweep's answers (:func:`invpend.app.sweep_summary.summarize`), with ``warnings`` (one
    line each, the key only when there is one) where an answer is an artefact of the settings.

    Parameters
    ----------
    result : SweepResult
        A finished (or interrupted) sweep.

    Returns
    -------
    dict
        The summary; strict-JSON ready.
    """
    out = sweep_summary.summarize(result)
    warnings = _too_short(result, out)
    if warnings:
        out["warnings"] = warnings
    return out


def _too_short(result: SweepResult, summary: dict) -> list[str]:
    """Region-of-attraction blocks whose largest caught angle is the run's length, not the loop's.

    For each block whose loop can be caught at all (its slowest mode decays within the run), the
    next grid angle beyond the largest caught one (at the theta_dot0 used) is run again for twice
    the duration: caught then, the answer grew with the run, and the run was too short to settle."""
    job = result.job
    if job.kind != "roa":
        return []
    th, thd = job.extra["theta"], job.extra["theta_dot"]
    j0 = int(np.argmin(np.abs(thd)))
    longer = dataclasses.replace(job, duration=2 * job.duration)
    out = []
    for start, _, _, fmax, fixed in job.blocks:
        key = f"{fixed['controller']}, {limit_label(job, fmax)}"
        got = summary["region_of_attraction"].get(key)
        tau = summary["slowest_motion_mode_time_constant_s"].get(fixed["controller"])
        if got is None or tau is None or tau > job.duration:
            continue  # unfinished, or a loop "caught" cannot describe (its slowest mode outlasts the run)
        largest = got["largest_caught_abs_theta0_at_theta_dot_0"]
        beyond = [int(i) for i in np.argsort(np.abs(th), kind="stable") if abs(th[i]) > largest + 1e-12]
        if not beyond:
            continue
        k = start + beyond[0] * thd.size + j0
        if run_chunk(longer, k, k + 1)["caught"][0]:
            out.append(
                f"{key}: the largest caught |theta0| ({largest:.3g} rad) is set by the run's length: "
                f"theta0 = {th[beyond[0]]:.3g} rad is caught in {longer.duration:g} s but not in "
                f"{job.duration:g} s (a longer [scenario] simulation.duration)"
            )
    return out
