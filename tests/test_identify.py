"""Identification: data in, the held-input simulator, the fit, identifiability, the motor."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import integrate, stats

from invpend.errors import DataError, IdentifiabilityError
from invpend.identify import data, fit, synthetic
from invpend.models.nonlinear import state_derivative
from invpend.params import Motor, Params
from invpend.sim.series import SeriesSet, simulate_jobs, simulate_series

from .conftest import require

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
    pa = require("pyarrow", "the parquet extra")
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


def test_jobs_on_threads_or_on_one_give_the_same_bits(monkeypatch):
    """simulate_jobs runs serially on a loaded machine (series.parallel_pays): the answer must not depend on it."""
    from invpend.sim import series

    t = np.linspace(0.0, 2.0, 201)
    S = SeriesSet([(t, np.sin(3 * t)), (t, np.zeros_like(t))])
    rows = np.tile([1.0, 0.1, 0.2, 0.3, 0.002, 9.8, 0.001], (8, 1)) * np.linspace(1.0, 1.5, 8)[:, None]
    Z0 = np.tile([np.pi - 0.3, 0.0, 0.0, 0.0], (8, 1))
    jobs = np.arange(8) % 2
    a = simulate_jobs(S, rows, 1.0, Z0, jobs, parallel=True)
    b = simulate_jobs(S, rows, 1.0, Z0, jobs, parallel=False)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    monkeypatch.setattr(series.os, "getloadavg", lambda: (1e3, 1e3, 1e3))
    assert not series.parallel_pays(8) and not series.parallel_pays(2)
    monkeypatch.setattr(series.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert series.parallel_pays(8) and not series.parallel_pays(series.PARALLEL_MIN_JOBS - 1)


# ---------------------------------------------------------------- the fit
SHIPPED = __import__("pathlib").Path(__import__("invpend").__file__).parent / "data" / "experiments"
GUESS = Params(M=1.42, m=0.23, b=3.0, l=0.25, I=0.005, g=9.8, c=0.001)
START = TRUTH.replace(b=3.0, l=0.25, I=0.005)  # the fitted ones off, the others true


def test_shipped_data_say_what_they_are_and_recover_their_parameters():
    # the truth is the generator's stated TRUTH, read from the file header (not from our output)
    header = (SHIPPED / "chirp.csv").read_text().splitlines()[0]
    assert header.startswith("# SYNTHETIC data made by invpend's engine")
    truth = dict(kv.split("=") for kv in header.split("not measured: ")[1].split(" (SI)")[0].split())
    truth = {k: float(v) for k, v in truth.items()}
    exps = data.read_all([SHIPPED / "chirp.csv", SHIPPED / "decay.csv"])
    assert exps[0].t_offset == pytest.approx(12.5) and np.ptp(np.diff(exps[0].t)) > 1e-3
    r = fit.identify(exps, fit=("M", "b", "l", "I", "c"), params=GUESS, fixed={"m": truth["m"]})
    for k in r.fitted:
        lo, hi = r.intervals[k]
        assert lo <= truth[k] <= hi, (k, truth[k], r.intervals[k])
        assert r.std_errors[k] < 0.02 * truth[k]  # informative data: a few per mille to 2 %
    np.testing.assert_allclose(np.diag(r.correlation), 1.0)
    # a perfect model's fit % is limited by the noise only: 100 (1 - sd_noise / sd_signal) on the tail
    for e, n, hold in zip(exps, r.n_fit, r.fit_percent):
        ceiling = 100 * (1 - 0.002 / np.std(e.theta[n:]))
        assert hold["theta"] == pytest.approx(ceiling, abs=3)


def _small_experiment(seed, truth, noise=(0.01, 0.002), duration=4.0, rate=50.0):
    t = synthetic.time_stamps(duration, rate)
    return synthetic.experiment(
        "small",
        t,
        synthetic.chirp(t, 2.0, 0.5, 2.5),
        [np.pi - 0.2, 0.0, 0.0, 0.0],
        truth,
        noise_theta=noise[0],
        noise_x=noise[1],
        seed=seed,
    )


def test_95_percent_intervals_cover_the_truth_about_95_percent_of_the_time():
    """50 seeded noisy data sets (3 s at 40 Hz, noise 0.01 rad / 2 mm), 3 parameters
    and the initial state fitted.  Tolerance: the hit count K of each parameter
    must be a plausible Binomial(50, 0.95) draw, P(K or fewer) > 0.001 and P(K or
    more) > 0.001, i.e. 42 <= K <= 50."""
    n = 50
    hits = {k: 0 for k in ("b", "l", "I")}
    for seed in range(n):
        exp = _small_experiment(seed, TRUTH, duration=3.0, rate=40.0)
        r = fit.identify([exp], fit=tuple(hits), params=START, holdout=0.0)
        for k in hits:
            lo, hi = r.intervals[k]
            hits[k] += lo <= getattr(TRUTH, k) <= hi
    for k, K in hits.items():
        assert stats.binom.cdf(K, n, 0.95) > 1e-3 and stats.binom.sf(K - 1, n, 0.95) > 1e-3, (k, K)


def test_asking_for_all_of_M_m_l_I_names_what_the_data_determine():
    exps = [_small_experiment(0, TRUTH)]
    with pytest.raises(IdentifiabilityError) as info:
        fit.identify(exps, fit=("M", "m", "b", "l", "I"), params=GUESS)
    text = str(info.value)
    assert "rank" in text and "\n" not in text
    for combination in ("M + m", "m l", "I + m l^2", "b"):
        assert combination in text
    assert "--fix m=VALUE" in text
    # fixing the mass the message proposes makes the same question answerable
    r = fit.identify(exps, fit=("M", "b", "l", "I"), params=START.replace(M=1.42))
    assert r.intervals["l"][0] <= TRUTH.l <= r.intervals["l"][1]


def test_a_free_swing_alone_cannot_tell_the_mass_scale():
    """Without force the equations are homogeneous in (M + m, m l, I + m l^2, b, c): the
    decay file alone cannot fit all five (a property of these data, found by the rank: the
    same request on chirp + decay succeeds in the test above)."""
    decay = data.read(SHIPPED / "decay.csv")
    with pytest.raises(IdentifiabilityError, match=r"rank 8 for 9 unknowns") as info:
        fit.identify([decay], fit=("M", "b", "l", "I", "c"), params=GUESS, fixed={"m": 0.23})
    # the message names the one combination it cannot see, not the ones it can, and proposes a
    # parameter that lies in it
    text = str(info.value)
    assert "cannot determine is the common scale of M + m, m l, I + m l^2, b and c" in text
    assert "no experiment has an input" in text
    fix = text.rsplit("--fix ", 1)[1].split("=")[0]
    assert fix in ("M", "b", "l", "I", "c") and "fix one of M, b, l, I, c" in text
    t = synthetic.time_stamps(3.0, 50.0)
    still = synthetic.experiment("still", t, np.zeros_like(t), [np.pi, 0, 0, 0], TRUTH, seed=0)
    with pytest.raises(IdentifiabilityError, match="determine none of the parameters"):
        fit.identify([still], fit=("b", "c"), params=GUESS, initial="data")


# ---------------------------------------------------------------- the motor
MOTOR = Motor(R=2.6, Kt=0.00768, Ke=0.00768, N=3.71, r=0.00635)


def test_motor_force_law_is_the_inductance_free_limit_of_the_armature_circuit():
    """An independent model: armature current i as a fifth state, L di/dt = V - R i - Ke N x'/r,
    F = N Kt i / r (solve_ivp).  As L -> 0 it tends to our voltage plant."""
    t = np.linspace(0, 0.5, 26)
    V = 6.0 * np.sign(np.sin(12 * t))
    ours = simulate_series(t, V, [np.pi - 0.3, 0, 0, 0], MOTOR.effective(TRUTH), gain=MOTOR.force_gain)
    errors = []
    for L in (1e-3, 1e-4):

        def rhs(_t, y, L=L):
            k = min(np.searchsorted(t, _t, side="right") - 1, len(t) - 2)
            i = y[4]
            F = MOTOR.N * MOTOR.Kt * i / MOTOR.r
            di = (V[k] - MOTOR.R * i - MOTOR.Ke * MOTOR.N * y[3] / MOTOR.r) / L
            return np.r_[state_derivative(TRUTH, y[:4], F), di]

        i0 = 0.0
        Y = [np.r_[np.pi - 0.3, 0, 0, 0, i0]]
        for k in range(len(t) - 1):
            Y.append(integrate.solve_ivp(rhs, (t[k], t[k + 1]), Y[-1], method="LSODA", rtol=1e-10, atol=1e-12).y[:, -1])
        errors.append(np.abs(np.array(Y)[:, :4] - ours).max())
    assert errors[1] < errors[0] / 5 and errors[1] < 2e-3, errors  # O(L/R) convergence


def test_voltage_data_identify_the_mechanics_and_name_the_motor_combinations():
    t = synthetic.time_stamps(8.0, 50.0)
    V = synthetic.chirp(t, 3.0, 0.3, 2.5)
    exp = synthetic.experiment(
        "v", t, V, [np.pi, 0, 0, 0], TRUTH, motor=MOTOR, noise_theta=0.002, noise_x=0.0005, seed=4
    )
    r = fit.identify([exp], fit=("M", "b", "l", "I"), params=START.replace(M=1.42), motor=MOTOR)
    for k in r.fitted:
        assert r.intervals[k][0] <= getattr(TRUTH, k) <= r.intervals[k][1], k
    with pytest.raises(IdentifiabilityError) as info:
        fit.identify([exp], fit=("b", "Kt", "R"), params=TRUTH, motor=MOTOR)
    assert "N Kt/(R r)" in str(info.value) and "--fix" in str(info.value)
    with pytest.raises(DataError, match="need a motor model"):
        fit.identify([exp], fit=("b",), params=TRUTH)


# ---------------------------------------------------------------- the command
@pytest.fixture(scope="module")
def small_csvs(tmp_path_factory):
    """A chirp and a decay like the shipped ones, shorter (4 s at 50 Hz), written as CSV."""
    folder = tmp_path_factory.mktemp("exp")
    t = synthetic.time_stamps(4.0, 50.0)
    runs = {
        "chirp.csv": (synthetic.chirp(t, 1.0, 0.3, 3.0), [np.pi, 0, 0, 0], 1),
        "decay.csv": (np.zeros_like(t), [np.pi - 0.5, 0, 0, 0], 2),
    }
    paths = []
    for name, (u, z0, seed) in runs.items():
        e = synthetic.experiment(name, t, u, z0, TRUTH, noise_theta=0.002, noise_x=0.0005, seed=seed)
        synthetic.write_csv(folder / name, e, header=["synthetic, for the tests"], offset=12.5)
        paths.append(folder / name)
    return paths


def _cli(capsys, *args):
    from invpend.cli import main

    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _strict(text):
    def bad(name):
        raise ValueError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=bad)


def test_identify_command_writes_summary_figures_and_a_preset_every_command_reads(capsys, tmp_path, small_csvs):
    files = small_csvs
    out = tmp_path / "id"
    code, text, err = _cli(capsys, "identify", *files, "--fit", "M,b,l,I,c", "--fix", "m=0.23", "--out", out, "--json")
    assert code == 0, err
    d = _strict(text)
    assert set(d["estimates"]) == {"M", "b", "l", "I", "c"} and len(d["correlation"]) == 5
    assert d["experiments"][0]["time_offset_s"] == pytest.approx(12.5)
    for name in ("fit_1_chirp.png", "fit_2_decay.png", "residuals.png"):
        png = (out / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    preset = out / "identified.toml"
    # the preset file: lqr on it equals lqr with the same values given by --set
    code, a, err = _cli(capsys, "lqr", "--preset-file", preset, "--json")
    assert code == 0, err
    p = d["parameters"]
    sets = [x for k in ("M", "m", "b", "l", "I", "c") for x in ("--set", f"{k}={p[k]!r}")]
    code, b, err = _cli(capsys, "lqr", *sets, "--json")
    assert _strict(a)["K"] == _strict(b)["K"] and _strict(a)["input_unit"] == "N"
    # and a scenario's plant reads it too
    sc = tmp_path / "s.toml"
    sc.write_text(f'[plant]\npreset_file = "{preset}"\n[controller]\ntype = "lqr"\n[simulation]\nduration = 1.0\n')
    from invpend.app import scenarios

    assert scenarios.load(str(sc)).loop.params.M == pytest.approx(p["M"])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--fit", "M,m,b,l,I"], "which leaves M + m, m l, I + m l^2 and b unchanged"),
        (["--fit", "M,Q"], "cannot fit 'Q'"),
        (["--fit", "b", "--fix", "b=1"], "both in --fit and --fix"),
        (["--fit", "Kt"], "motor constants need voltage data"),
    ],
)
def test_identify_command_errors_are_one_line_exit_2(capsys, args, message, small_csvs):
    code, out, err = _cli(capsys, "identify", small_csvs[0], *args)
    assert code == 2 and out == "" and err.count("\n") == 1 and message in err, err


def test_identify_command_bad_file_exit_2(capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u,x\n" + "".join(f"{i / 100},0,0\n" for i in range(30)))
    code, out, err = _cli(capsys, "identify", bad, "--fit", "b")
    assert code == 2 and out == "" and f"{bad}: column 'theta' or 'phi' missing" in err


def test_voltage_model_is_the_force_model_with_motor_damping_and_gain(capsys, tmp_path):
    preset = tmp_path / "m.toml"
    preset.write_text(
        "[parameters]\nM = 1.05\nm = 0.23\nb = 5.4\nl = 0.33\nI = 0.0079\n"
        "[motor]\nR = 2.6\nKt = 0.00768\nKe = 0.00768\nN = 3.71\nr = 0.00635\n"
    )
    code, v, err = _cli(capsys, "model", "--preset-file", preset, "--input", "voltage", "--json")
    assert code == 0, err
    v = _strict(v)
    # closed forms: F = (N Kt/(R r)) V - (N^2 Kt Ke/(R r^2)) x'
    gain = 3.71 * 0.00768 / (2.6 * 0.00635)
    damping = 3.71**2 * 0.00768**2 / (2.6 * 0.00635**2)
    code, f, err = _cli(capsys, "model", "--preset-file", preset, "--set", f"b={5.4 + damping!r}", "--json")
    f = _strict(f)
    np.testing.assert_allclose(v["A"], f["A"], rtol=1e-12)
    np.testing.assert_allclose(np.array(v["B"]), gain * np.array(f["B"]), rtol=1e-12)
    assert v["inputs"] == ["V"] and v["motor"]["force_gain_N_per_V"] == pytest.approx(gain)
    code, out, err = _cli(capsys, "lqr", "--preset-file", preset, "--input", "voltage", "--json")
    assert code == 0 and _strict(out)["input_unit"] == "V"


# ---------------------------------------------------------------- the README walkthrough
def _walkthrough() -> list[str]:
    """The identification guide's design-to-rig walkthrough (from the README, issue 26): the shell
    lines of its code block, as written."""
    from pathlib import Path

    text = (Path(__file__).parents[1] / "docs" / "guide" / "identification.md").read_text()
    start = text.index("**Walkthrough**")
    block = text[text.index("```\n", start) + 4 :]
    block = block[: block.index("```")]
    return [line for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def test_the_readme_walkthrough_runs_end_to_end_as_written(capsys, tmp_path, monkeypatch):
    """identify the shipped experiments -> LQR on the fitted model -> the Monte Carlo sweep over the
    fitted uncertainty -> export the gains: every command of the README block, in order, exit 0,
    and the estimates it quotes are what the fit gives."""
    import re
    import shlex
    import subprocess
    from pathlib import Path

    from invpend.cli import main

    lines = _walkthrough()
    assert [ln.split()[0] for ln in lines] == ["D=src/invpend/data/experiments", "invpend", "invpend", "invpend",
                                              "printf", "invpend"]  # fmt: skip
    root = Path(__file__).parents[1]
    D = root / lines[0].split("=", 1)[1]
    assert D.resolve() == (Path(data.__file__).parents[1] / "data" / "experiments").resolve()
    monkeypatch.chdir(tmp_path)
    outputs = []
    for line in lines[1:]:
        line = line.replace("$D", str(D))
        if line.startswith("printf"):
            assert subprocess.run(["bash", "-c", line], cwd=tmp_path).returncode == 0
            continue
        code = main(shlex.split(line)[1:])
        out, err = capsys.readouterr()
        assert code == 0, f"{line}: {err}"
        outputs.append(out)
    rig = tmp_path / "out" / "rig"
    assert (rig / "identified.toml").exists() and (rig / "robustness.toml").exists()
    assert "INVPEND_K[4]" in (rig / "gains.h").read_text()
    # the values the README quotes after step 1 are this fit's (rounded as printed there)
    readme = (root / "docs" / "guide" / "identification.md").read_text()
    i = readme.index("# 1. identify")
    step1 = readme[i : readme.index("# 2.", i)]
    quoted = {k: (v, se) for k, v, se in re.findall(r"(\b[MblIc]) = ([0-9.]+) ± ([0-9.]+) (?:kg|N|m\b)", step1)}
    assert set(quoted) == {"M", "b", "l", "I", "c"}
    fitted = {}
    for row in outputs[0].splitlines():  # the estimates' table: name, estimate, standard error, interval
        parts = row.split()
        if parts and parts[0] in quoted and parts[0] not in fitted:
            fitted[parts[0]] = (float(parts[1]), float(parts[2]))
    # the fit (and so what the README quotes of it) brackets the synthetic data's stated true values
    truth = _stated_truth(D / "README.md")
    for k, (v, se) in quoted.items():
        digits = len(v.split(".")[1])
        assert abs(fitted[k][0] - truth[k]) <= 1.96 * fitted[k][1], (k, fitted[k], truth[k])
        assert round(fitted[k][0], digits) == float(v), (k, fitted[k], v)
        assert round(fitted[k][1], digits) == float(se), (k, fitted[k], se)
    assert "caught" in outputs[2]  # the sweep's summary


def _stated_truth(readme) -> dict:
    """The parameters the shipped synthetic experiments were made from, as their README's table states them."""
    import re

    rows = re.findall(r"^\| (M|m|b|l|I|c|g) \| ([0-9.]+) ", readme.read_text(encoding="utf-8"), re.M)
    return {k: float(v) for k, v in rows}


def test_stated_truth_is_the_one_the_experiments_were_made_from():
    from pathlib import Path

    truth = _stated_truth(Path(data.__file__).parents[1] / "data" / "experiments" / "README.md")
    assert truth == {k: getattr(TRUTH, k) for k in ("M", "m", "b", "l", "I", "c", "g")}


def test_identify_command_brackets_the_true_values(capsys, tmp_path, small_csvs):
    """Through the command line: every fitted parameter's 95 % interval holds the value the synthetic
    data were made with, and the interval is the estimate +- t(0.975, dof) standard errors (scipy's
    Student-t quantile), narrow enough to mean something (under 20 % of the value on 4 s of data)."""
    code, text, err = _cli(capsys, "identify", *small_csvs, "--fit", "M,b,l,I,c", "--fix", "m=0.23",
                           "--out", tmp_path / "id", "--json")  # fmt: skip
    assert code == 0, err
    d = _strict(text)
    z = stats.t.ppf(0.975, d["degrees_of_freedom"])
    for k, (lo, hi) in d["intervals_95"].items():
        true, est, se = getattr(TRUTH, k), d["estimates"][k], d["standard_errors"][k]
        assert lo < true < hi, (k, lo, true, hi)
        assert (lo, hi) == pytest.approx((est - z * se, est + z * se), rel=1e-6, abs=1e-12), k
        assert hi - lo < 0.2 * true, k  # measured: 3 % (I) to 14 % (c)
    assert d["fixed"] == {"m": 0.23} or d["fixed"].get("m") == 0.23
