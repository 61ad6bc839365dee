"""Measured experiments in: CSV or Parquet files with named columns.

One file is one experiment.  Columns, by name (others are ignored):

``t``
    time [s], strictly increasing; any start (the offset is removed and kept)
    and any, also uneven, spacing.
``u`` or ``V``
    the input: force on the cart [N], or the motor voltage [V] (needs the motor
    model, :class:`invpend.params.Motor`).  Held from its sample to the next
    (zero-order hold), as a digital drive applies it.
``x``
    cart position [m].
``theta`` or ``phi``
    pendulum angle [rad]: ``theta`` in the problem4 convention (0 = upright,
    positive towards +x, so hanging down is pi), or ``phi`` in seed 000's
    (phi = -theta), converted through :mod:`invpend.conventions`.  A wrapped
    angle (jumps of about 2 pi, e.g. from atan2) is unwrapped.
``theta_dot``/``phi_dot``, ``x_dot`` (optional)
    velocities [rad/s], [m/s]; never needed (the fit simulates), used only for
    an initial state taken from the data.

Every problem is one :class:`~invpend.errors.DataError` line naming the file,
and the row (1 = the first data row) and column where there is one.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from .. import conventions as conv
from ..errors import DataError
from ..extras import install_command

#: fewest samples an experiment may have
MIN_SAMPLES = 20
#: plausibility bounds: beyond them a column is almost surely in other units
MAX_ABS_ANGLE = 20 * math.pi  # [rad], ten turns; degrees of a hanging pendulum (180) exceed it
MAX_ABS_X = 100.0  # [m]; millimetres of a 1 m track exceed it
MAX_MEDIAN_DT = 1.0  # [s]; a pendulum's period is ~1 s, so milliseconds (dt ~ 10) exceed it
MAX_ABS_INPUT = {"force": 1e4, "voltage": 1e3}  # [N], [V]

INPUT_COLUMNS = {"u": "force", "V": "voltage"}
ANGLE_COLUMNS = ("theta", "phi")


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One measured experiment, in the problem4 convention, time from 0.

    Attributes
    ----------
    name : str
        The file it came from.
    t : ndarray
        Time [s] from the first sample (``t[0] = 0``).
    t_offset : float
        The file's first time stamp [s], removed from ``t``.
    u : ndarray
        Input held on [t[k], t[k+1]): force [N] or voltage [V] (``input``).
    input : {"force", "voltage"}
        What ``u`` is.
    theta, x : ndarray
        Measured angle [rad] (problem4 convention) and cart position [m].
    theta_dot, x_dot : ndarray or None
        Measured velocities [rad/s], [m/s], when the file has them.
    notes : tuple of str
        What was done to the data on the way in (conversion, unwrapping).
    """

    name: str
    t: np.ndarray
    t_offset: float
    u: np.ndarray
    input: str
    theta: np.ndarray
    x: np.ndarray
    theta_dot: np.ndarray | None = None
    x_dot: np.ndarray | None = None
    notes: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.t.shape[0]

    @property
    def duration(self) -> float:
        """Time of the last sample [s]."""
        return float(self.t[-1])

    def outputs(self) -> np.ndarray:
        """Measured [theta, x], shape (n, 2)."""
        return np.column_stack([self.theta, self.x])

    def initial_state(self) -> np.ndarray:
        """z0 = [theta, theta_dot, x, x_dot] from the data: measured velocities
        where there are some, else the slope of a straight line through the
        first 5 samples."""
        k = min(5, self.n)
        t = self.t[:k]

        def slope(y):
            return float(np.polyfit(t, y[:k], 1)[0])

        th_d = float(self.theta_dot[0]) if self.theta_dot is not None else slope(self.theta)
        x_d = float(self.x_dot[0]) if self.x_dot is not None else slope(self.x)
        return np.array([self.theta[0], th_d, self.x[0], x_d])


def _read_csv(path: Path) -> dict[str, list[str]]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(row for row in fh if not row.lstrip().startswith("#")))
    except OSError as exc:
        raise DataError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not UTF-8 text") from None
    except csv.Error as exc:
        raise DataError(f"{path}: malformed CSV: {exc}") from None
    if not rows:
        raise DataError(f"{path}: empty file (no header row)")
    header = [h.strip() for h in rows[0]]
    columns: dict[str, list[str]] = {h: [] for h in header}
    for i, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            raise DataError(f"{path}: row {i}: {len(row)} fields, the header has {len(header)}")
        for h, v in zip(header, row):
            columns[h].append(v)
    return columns


def _read_parquet(path: Path) -> dict[str, np.ndarray]:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise DataError(f"{path}: reading Parquet needs pyarrow: {install_command('parquet')}") from None
    try:
        table = pq.read_table(path)
    except OSError as exc:
        raise DataError(f"{path}: cannot read as Parquet: {exc}") from None
    out = {}
    for name in table.column_names:
        col = table.column(name)
        try:
            out[name] = np.asarray(col.to_numpy(zero_copy_only=False), dtype=float)
        except (TypeError, ValueError):
            out[name] = np.asarray(col.to_pylist(), dtype=object)
    return out


def _numbers(path: Path, name: str, values) -> np.ndarray:
    """A column as floats; the first non-number or NaN names its row."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.dtype == object:
        for i, v in enumerate(values, start=1):
            try:
                float(v if v is not None else "nan")
            except (TypeError, ValueError):
                raise DataError(f"{path}: row {i}, column {name!r}: not a number: {str(v)!r}") from None
        arr = np.asarray([float(v if v is not None else "nan") for v in values])
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise DataError(f"{path}: row {bad[0] + 1}, column {name!r}: missing or not finite ({arr[bad[0]]})")
    return arr


def _one_of(path: Path, columns, names: tuple[str, ...], what: str, required: bool = True) -> str | None:
    present = [n for n in names if n in columns]
    if len(present) > 1:
        raise DataError(f"{path}: columns {' and '.join(map(repr, present))} both given; {what} needs exactly one")
    if not present and required:
        choices = " or ".join(repr(n) for n in names)
        raise DataError(f"{path}: column {choices} missing ({what}); columns found: {', '.join(columns) or 'none'}")
    return present[0] if present else None


def read(path: str | Path) -> Experiment:
    """One experiment from a ``.csv`` or ``.parquet`` file (see the module doc).

    Parameters
    ----------
    path : str or pathlib.Path
        The file (``.parquet`` needs the extra ``parquet``).

    Returns
    -------
    Experiment
        The data in the problem4 convention, SI units, time from 0.

    Raises
    ------
    InputFileError
        Naming the file and what is wrong (a missing column, a non-number with its row, ...).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".parquet", ".pq"):
        raw = _read_parquet(path)
    elif suffix in (".csv", ".txt"):
        raw = _read_csv(path)
    else:
        raise DataError(f"{path}: unknown experiment format {suffix or '(none)'!r}; use .csv or .parquet")
    if "t" not in raw:
        raise DataError(f"{path}: column 't' missing (time [s]); columns found: {', '.join(raw) or 'none'}")
    in_col = _one_of(path, raw, tuple(INPUT_COLUMNS), "the input: force u [N] or voltage V [V]")
    angle_col = _one_of(path, raw, ANGLE_COLUMNS, "the pendulum angle [rad]")
    if "x" not in raw:
        raise DataError(f"{path}: column 'x' missing (cart position [m]); columns found: {', '.join(raw)}")
    rate_col = _one_of(path, raw, ("theta_dot", "phi_dot"), "the angular velocity", required=False)
    if rate_col is not None and rate_col[:-4] != angle_col:
        raise DataError(f"{path}: column {rate_col!r} with {angle_col!r}: use the same angle convention for both")
    names = ["t", in_col, "x", angle_col] + [c for c in (rate_col, "x_dot") if c is not None and c in raw]
    cols = {name: _numbers(path, name, raw[name]) for name in names}
    n = cols["t"].shape[0]
    if n < MIN_SAMPLES:
        raise DataError(f"{path}: too short: {n} rows, an experiment needs at least {MIN_SAMPLES}")
    t = cols["t"]
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0))
    if bad.size:
        i = bad[0] + 1
        raise DataError(f"{path}: row {i + 1}, column 't': time not increasing ({t[i]:g} s after {t[i - 1]:g} s)")
    if np.median(dt) > MAX_MEDIAN_DT:
        raise DataError(
            f"{path}: column 't': median sample interval {np.median(dt):g} s is implausible for a pendulum "
            f"(> {MAX_MEDIAN_DT:g} s); is t in milliseconds? give seconds"
        )
    notes = []
    angle = cols[angle_col]
    if np.any(np.abs(np.diff(angle)) > math.pi):
        i = int(np.flatnonzero(np.abs(np.diff(angle)) > math.pi)[0]) + 1
        angle = np.unwrap(angle)
        notes.append(f"column {angle_col!r} unwrapped (first jump of ~2 pi at row {i + 1})")
    big = np.flatnonzero(np.abs(angle) > MAX_ABS_ANGLE)
    if big.size:
        raise DataError(
            f"{path}: row {big[0] + 1}, column {angle_col!r}: {cols[angle_col][big[0]]:g} is implausible in radians "
            f"(|angle| > {MAX_ABS_ANGLE:.4g}); is it in degrees? give radians"
        )
    big = np.flatnonzero(np.abs(cols["x"]) > MAX_ABS_X)
    if big.size:
        raise DataError(
            f"{path}: row {big[0] + 1}, column 'x': {cols['x'][big[0]]:g} m is implausible "
            f"(|x| > {MAX_ABS_X:g} m); is it in millimetres? give metres"
        )
    input = INPUT_COLUMNS[in_col]
    big = np.flatnonzero(np.abs(cols[in_col]) > MAX_ABS_INPUT[input])
    if big.size:
        unit = "N" if input == "force" else "V"
        raise DataError(
            f"{path}: row {big[0] + 1}, column {in_col!r}: {cols[in_col][big[0]]:g} {unit} is implausible "
            f"(> {MAX_ABS_INPUT[input]:g} {unit})"
        )
    # the angle (and its rate) into the problem4 convention
    src = conv.get("seed000" if angle_col == "phi" else "problem4")
    sign = src.angle_sign * conv.PROBLEM4.angle_sign
    if angle_col == "phi":
        notes.append("phi (seed000) converted to theta = -phi (problem4)")
    rate = cols.get(rate_col) if rate_col else None
    return Experiment(
        name=str(path),
        t=t - t[0],
        t_offset=float(t[0]),
        u=cols[in_col],
        input=input,
        theta=sign * angle,
        x=cols["x"],
        theta_dot=None if rate is None else sign * rate,
        x_dot=cols.get("x_dot"),
        notes=tuple(notes),
    )


def read_all(paths) -> list[Experiment]:
    """Several files, several experiments; they must share one input kind.

    Parameters
    ----------
    paths : iterable of str or pathlib.Path
        The files.

    Returns
    -------
    list of Experiment
        One per file, in order.
    """
    paths = list(paths)
    if not paths:
        raise DataError("identify needs at least one experiment file")
    experiments = [read(p) for p in paths]
    kinds = {e.input for e in experiments}
    if len(kinds) > 1:
        raise DataError(
            "experiments mix force (u) and voltage (V) inputs: "
            + ", ".join(f"{e.name}: {e.input}" for e in experiments)
        )
    return experiments
