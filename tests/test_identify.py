"""Identification: data in, the held-input simulator, the fit, identifiability, the motor."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate

from invpend.errors import DataError
from invpend.identify import data
from invpend.models.nonlinear import state_derivative
from invpend.params import Params
from invpend.sim.series import SeriesSet, simulate_jobs, simulate_series

TRUTH = Params(M=1.05, m=0.23, b=5.4, l=0.33, I=0.0079, g=9.8, c=0.0015)


# ---------------------------------------------------------------- data in
def _write_csv(path, columns: dict, header_comment: str | None = None):
    names = list(columns)
    n = len(next(iter(columns.values())))
    lines = ([f"# {header_comment}"] if header_comment else []) + [",".join(names)]
    for i in range(n):
        lines.append(",".join(str(columns[k][i]) for k in names))
    path.write_text("\n".join(lines) + "\n")
    return path


def _columns(n=50, offset=3.0):
    t = offset + np.cumsum(np.r_[0.0, np.full(n - 1, 0.01) + 0.002 * np.sin(np.arange(n - 1))])
    return {"t": t, "u": np.sin(t), "x": 0.01 * np.cos(t), "theta": np.pi + 0.1 * np.sin(3 * t)}


def test_csv_reads_with_offset_uneven_sampling_and_no_velocities(tmp_path):
    cols = _columns()
    e = data.read(_write_csv(tmp_path / "a.csv", cols, "a comment line"))
    assert e.t[0] == 0.0 and e.t_offset == pytest.approx(3.0)
    np.testing.assert_allclose(e.t, cols["t"] - cols["t"][0])
    assert np.ptp(np.diff(e.t)) > 1e-3  # uneven, kept as it is
    assert e.theta_dot is None and e.x_dot is None and e.input == "force"
    np.testing.assert_array_equal(e.theta, cols["theta"])


def test_phi_column_is_converted_to_theta(tmp_path):
    cols = _columns()
    phi = {"t": cols["t"], "u": cols["u"], "x": cols["x"], "phi": -cols["theta"], "phi_dot": np.ones(50)}
    e = data.read(_write_csv(tmp_path / "p.csv", phi))
    np.testing.assert_allclose(e.theta, cols["theta"])  # phi = -theta (conventions.SEED000)
    np.testing.assert_allclose(e.theta_dot, -1.0)


def test_wrapped_angle_is_unwrapped(tmp_path):
    cols = _columns()
    cols["theta"] = np.angle(np.exp(1j * cols["theta"]))  # wrapped to (-pi, pi]: jumps at hanging
    e = data.read(_write_csv(tmp_path / "w.csv", cols))
    assert np.max(np.abs(np.diff(e.theta))) < 0.1
    assert any("unwrapped" in n for n in e.notes)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda c: c["x"].__setitem__(7, np.nan), "row 8, column 'x'"),
        (lambda c: c["t"].__setitem__(10, c["t"][9]), "row 11, column 't': time not increasing"),
        (lambda c: c.pop("x"), "column 'x' missing"),
        (lambda c: c.pop("u"), "column 'u' or 'V' missing"),
        (lambda c: c.__setitem__("theta", np.degrees(c["theta"])), "column 'theta'"),
        (lambda c: c.__setitem__("x", 1000 * c["x"] + 500), "is it in millimetres"),
        (lambda c: c.__setitem__("t", 1000 * c["t"]), "milliseconds"),
    ],
)
def test_bad_data_names_file_row_and_column(tmp_path, change, message):
    cols = {k: np.array(v, dtype=float) for k, v in _columns().items()}
    change(cols)
    path = _write_csv(tmp_path / "bad.csv", cols)
    with pytest.raises(DataError, match=None) as info:
        data.read(path)
    text = str(info.value)
    assert "\n" not in text and str(path) in text and message in text, text


def test_too_short_and_non_numbers(tmp_path):
    cols = {k: v[:5] for k, v in _columns().items()}
    with pytest.raises(DataError, match="too short: 5 rows"):
        data.read(_write_csv(tmp_path / "s.csv", cols))
    cols = {k: list(v) for k, v in _columns().items()}
    cols["u"][3] = "abc"
    with pytest.raises(DataError, match=r"row 4, column 'u': not a number"):
        data.read(_write_csv(tmp_path / "n.csv", cols))


def test_parquet_reads_like_csv(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    cols = _columns()
    pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), tmp_path / "a.parquet")
    a = data.read(tmp_path / "a.parquet")
    b = data.read(_write_csv(tmp_path / "a.csv", {k: [repr(float(x)) for x in v] for k, v in cols.items()}))
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.t, b.t)


def test_parquet_without_pyarrow_names_the_extra(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pyarrow(name, *args, **kw):
        if name.startswith("pyarrow"):
            raise ImportError(name)
        return real(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    (tmp_path / "a.parquet").write_bytes(b"PAR1")
    with pytest.raises(DataError, match=r"pip install 'invpend\[parquet\]'"):
        data.read(tmp_path / "a.parquet")


# ---------------------------------------------------------------- the simulator
def _held_input_reference(t, u, z0, params, gain=1.0):
    """scipy solve_ivp (DOP853, tight) interval by interval: the exact zero-order-hold answer."""
    out = [np.asarray(z0, dtype=float)]
    for k in range(len(t) - 1):
        sol = integrate.solve_ivp(
            lambda _t, z, F=gain * u[k]: state_derivative(params, z, F),
            (t[k], t[k + 1]),
            out[-1],
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        out.append(sol.y[:, -1])
    return np.array(out)


def test_series_matches_solve_ivp_on_held_uneven_input():
    rng = np.random.default_rng(3)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.005, 0.03, 150)])
    u = rng.uniform(-2, 2, t.shape[0])  # a PRBS-like, jumping input
    z0 = [np.pi - 0.4, 0.3, 0.05, -0.1]
    ours = simulate_series(t, u, z0, TRUTH)
    ref = _held_input_reference(t, u, z0, TRUTH)
    np.testing.assert_allclose(ours, ref, atol=1e-8, rtol=0)


def test_jobs_equal_single_runs_and_gain_scales_the_input():
    t = np.linspace(0, 2, 101)
    u = np.sin(3 * t)
    S = SeriesSet([(t, u), (t[:60], 2 * u[:60])])
    rows = np.array([[1.0, 0.1, 0.2, 0.3, 0.002, 9.8, 0.0], [2.0, 0.2, 0.1, 0.2, 0.001, 9.8, 0.01]])
    Z0 = np.array([[0.1, 0, 0, 0], [np.pi - 0.2, 0, 0.1, 0]])
    out = simulate_jobs(S, rows, np.array([1.0, 0.5]), Z0, np.array([0, 1]))
    np.testing.assert_array_equal(out[0], simulate_series(t, u, Z0[0], rows[:1]))
    np.testing.assert_allclose(out[1], simulate_series(t[:60], u[:60], Z0[1], rows[1:]), atol=1e-12)
