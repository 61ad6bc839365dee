"""Where a sweep's results live: in memory, or a dataset folder of one file per chunk (each
complete or absent), read back chunk by chunk (:class:`SweepResult`); the CSV writer."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from .sweep_plan import Job, chunks

#: a sweep with more runs than this writes Parquet (a CSV of them is held in memory first)
CSV_MAX = 200_000
RESULTS = "results"  # the dataset folder of a Parquet sweep: one file per chunk
COLUMNS = ("caught", "settling_time", "peak_force", "event", "event_time", "steps")


def _part(folder: Path, k: int) -> Path:
    return folder / f"part-{k:06d}.parquet"


@dataclasses.dataclass
class SweepResult:
    """The finished runs of a sweep: chunks in memory, or the chunk files of a Parquet dataset.

    Parameters
    ----------
    job : Job
        The plan.
    finished : int
        Runs finished.
    interrupted : bool
        Whether Ctrl-C stopped it.
    parts : list, optional
        In memory: ``(first run, columns)`` per finished chunk, in order.
    folder : pathlib.Path, optional
        On disk: the Parquet dataset's folder.
    size : int, optional
        The chunk size asked for.
    """

    job: Job
    finished: int
    interrupted: bool
    parts: list | None = None  # in memory: (a, columns) per finished chunk, in order
    folder: Path | None = None  # on disk: the dataset folder
    size: int | None = None  # the chunk size asked for

    def chunks(self, columns=None):
        """(first run, {column: array}) of each finished chunk in run order, one chunk at a time.

        Parameters
        ----------
        columns : iterable of str, optional
            Only these columns (all when None).

        Yields
        ------
        tuple of (int, dict of str to ndarray)
            The chunk's first run and its columns.
        """
        if self.parts is not None:
            for a, cols in self.parts:
                yield a, cols if columns is None else {k: cols[k] for k in columns}
            return
        import pyarrow.parquet as pq

        for k, (a, _) in enumerate(chunks(self.job, self.size)):
            path = _part(self.folder, k)
            if path.exists():
                t = pq.read_table(path, columns=None if columns is None else list(columns))
                yield a, {n: t.column(n).to_numpy(zero_copy_only=False) for n in t.column_names}

    def column(self, name: str, where=None):
        """A factory of one column's finite values chunk by chunk (``where = (columns, pick)`` picks
        rows), for the streaming statistics.

        Parameters
        ----------
        name : str
            The column.
        where : tuple of (list of str, callable), optional
            Columns to read and a function of them returning the rows to keep.

        Returns
        -------
        callable
            ``values()``, a generator of the finite values chunk by chunk.
        """
        need = [name] + ([] if where is None else list(where[0]))

        def values():
            for _, cols in self.chunks(need):
                v = cols[name].astype(float)
                v = v if where is None else v[where[1](cols)]
                yield v[np.isfinite(v)]  # a caught run that never settled has no settling time

        return values


def write_csv(result: SweepResult, path: Path) -> None:
    """The finished runs as CSV, written chunk by chunk."""
    with open(path, "w", encoding="utf-8") as fh:
        first = True
        for _, cols in result.chunks():
            keys = list(cols)
            if first:
                fh.write(",".join(keys) + "\n")
                first = False
            for i in range(len(cols["caught"])):
                fh.write(",".join(_cell(k, cols[k][i]) for k in keys) + "\n")
        if first:
            fh.write("\n")


def _cell(k: str, v) -> str:
    if k == "caught":
        return str(bool(v))
    if k == "steps":
        return str(int(v))
    if isinstance(v, str):
        return v
    v = float(v)
    return f"{v:.10g}" if math.isfinite(v) or k not in COLUMNS else ""


def csv(result: SweepResult) -> str:
    """The finished runs as CSV text (:func:`write_csv` through a temporary file).

    Parameters
    ----------
    result : SweepResult
        A finished (or interrupted) sweep.

    Returns
    -------
    str
        The CSV.
    """
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        write_csv(result, Path(tmp) / "r.csv")
        return (Path(tmp) / "r.csv").read_text()
