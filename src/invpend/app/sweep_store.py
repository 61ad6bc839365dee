"""Where a sweep's results live: in memory, or a dataset folder of one file per chunk (each
complete or absent; Parquet, or CSV where pyarrow is not installed), read back chunk by chunk
(:class:`SweepResult`); the CSV writer."""

from __future__ import annotations

import csv as _csv
import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from .sweep_plan import Job, chunks

#: a sweep with more runs than this writes a dataset folder, one file per chunk as it finishes (a single
#: results.csv is held in memory first)
CSV_MAX = 200_000
RESULTS = "results"  # the dataset folder of a sweep: one file per chunk
COLUMNS = ("caught", "settling_time", "peak_force", "event", "event_time", "steps")
#: the dataset formats: a chunk file's suffix
FORMATS = ("parquet", "csv")


def _part(folder: Path, k: int, fmt: str = "parquet") -> Path:
    return folder / f"part-{k:06d}.{fmt}"


def write_part(cols: dict, path: Path, fmt: str) -> None:
    """One chunk's columns as ``path`` (Parquet or CSV), written beside and renamed: complete or absent.

    The CSV holds every number to the last bit (the shortest repr that reads back the same float), so
    a summary read back from CSV chunks is the one read from Parquet or from memory."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table(cols), tmp)
    else:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            _write_rows(fh, cols, exact=True, header=True)
    os.replace(tmp, path)


def _read_csv_part(path: Path, columns=None) -> dict:
    """A CSV chunk file back as columns, typed as the runs made them (caught bool, steps int,
    controller and event str, the rest float; an empty cell is NaN)."""
    with open(path, encoding="utf-8", newline="") as fh:
        rows = list(_csv.reader(fh))
    names, body = rows[0], rows[1:]
    out = {}
    for i, name in enumerate(names):
        if columns is not None and name not in columns:
            continue
        cells = [r[i] for r in body]
        if name == "caught":
            out[name] = np.array([c == "True" for c in cells], dtype=bool)
        elif name == "steps":
            out[name] = np.array([int(c) for c in cells], dtype=np.int64)
        elif name in ("controller", "event"):
            out[name] = np.array(cells, dtype=object)
        else:
            out[name] = np.array([float(c) if c else math.nan for c in cells], dtype=float)
    return out


@dataclasses.dataclass
class SweepResult:
    """The finished runs of a sweep: chunks in memory, or the chunk files of a dataset folder.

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
        On disk: the dataset's folder.
    size : int, optional
        The chunk size asked for.
    fmt : {"parquet", "csv"}
        The chunk files' format.
    """

    job: Job
    finished: int
    interrupted: bool
    parts: list | None = None  # in memory: (a, columns) per finished chunk, in order
    folder: Path | None = None  # on disk: the dataset folder
    size: int | None = None  # the chunk size asked for
    fmt: str = "parquet"  # the chunk files' format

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
        for k, (a, _) in enumerate(chunks(self.job, self.size)):
            path = _part(self.folder, k, self.fmt)
            if not path.exists():
                continue
            if self.fmt == "csv":
                yield a, _read_csv_part(path, None if columns is None else set(columns))
                continue
            import pyarrow.parquet as pq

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
            _write_rows(fh, cols, exact=False, header=first)
            first = False
        if first:
            fh.write("\n")


def _write_rows(fh, cols: dict, *, exact: bool, header: bool) -> None:
    keys = list(cols)
    if header:
        fh.write(",".join(keys) + "\n")
    for i in range(len(cols["caught"])):
        fh.write(",".join(_cell(k, cols[k][i], exact) for k in keys) + "\n")


def _cell(k: str, v, exact: bool = False) -> str:
    if k == "caught":
        return str(bool(v))
    if k == "steps":
        return str(int(v))
    if isinstance(v, str):
        return v
    v = float(v)
    if not (math.isfinite(v) or k not in COLUMNS):
        return ""
    return repr(v) if exact else f"{v:.10g}"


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
