import json
import math
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from invpend.cli import main


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *args):
    code, out, err = run(capsys, *args, "--json")
    assert code == 0, err
    return json.loads(out)


def test_model_json_keys(capsys, seed001):
    d = run_json(capsys, "model", "--set", "b=0")
    for key in (
        "A",
        "B",
        "C",
        "D",
        "states",
        "inputs",
        "outputs",
        "poles",
        "controllable",
        "observable",
        "transfer_functions",
    ):
        assert key in d
    np.testing.assert_allclose(d["A"], seed001["problem4_A"]["value"], atol=0.5e-4)
    assert d["states"] == ["theta", "theta_dot", "x", "x_dot"]
    assert d["controllable"] and d["observable"]
    tf = d["transfer_functions"]["theta/F"]
    assert tf["den"][0] == 1.0 and len(tf["den"]) == 3  # b = 0: s^2 cancels
    assert all(len(p) == 2 for p in d["poles"])


def test_model_options(capsys):
    d = run_json(capsys, "model", "--convention", "seed000", "--input", "acceleration", "--pendulum", "uniform-rod")
    assert d["states"] == ["x", "x_dot", "phi", "phi_dot"] and d["inputs"] == ["a"]
    l = 0.188
    assert d["A"][3][2] == pytest.approx(3 * 9.8 / (4 * l))  # seed 000 eq. 13


def test_model_text(capsys):
    code, out, _ = run(capsys, "model", "--set", "b=0")
    assert code == 0 and "controllable: True" in out
    # the printed A entry is computed, not echoed: 41.63 from the parameters, open-loop poles +-sqrt(41.63)
    assert "41.63" in out and f"{np.sqrt(41.62996):.5g}" in out


def test_lqr_json(capsys, seed001):
    d = run_json(capsys, "lqr", "--matrices", "problem4")
    np.testing.assert_allclose(d["K"][0], seed001["lqr_K"]["value"], atol=0.5e-4)
    assert len(d["S"]) == 4 and len(d["closed_loop_poles"]) == 4
    assert all(p[0] < 0 for p in d["closed_loop_poles"])


def test_lqr_q_options(capsys, tmp_path):
    a = run_json(capsys, "lqr", "--matrices", "problem4", "--q-diag", "10,1,5,1", "--r", "0.5")
    f = tmp_path / "q.json"
    f.write_text(json.dumps({"Q": np.diag([10, 1, 5, 1]).tolist()}))
    b = run_json(capsys, "lqr", "--matrices", "problem4", "--q", str(f), "--r", "0.5")
    np.testing.assert_allclose(a["K"], b["K"])
    assert a["R"] == [[0.5]]


def _half_unit(value: float, digits: int) -> float:
    """Half a unit in the last of ``digits`` significant digits of ``value``: its rounding error."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - digits + 1)


def test_pid_json(capsys, seed001):
    d = run_json(capsys, "pid")
    for key in ("P_pend", "P_cart", "T1", "T2", "T1_poles", "T2_poles", "T1_stable", "T2_stable"):
        assert key in d
    assert d["T1_stable"] is True and d["T2_stable"] is False
    assert d["parameters"]["I"] == 0.014  # problem4-pid is the pid default
    # the seed prints 4 significant digits of num and den with den[0] != 1; the CLI's are monic: the
    # seed's quotient is good to the half-units of its two rounded factors, and so must the CLI's be
    ref = seed001["T1"]
    digits = ref["printed_significant_digits"]
    den0 = ref["den"][0]
    for key in ("num", "den"):
        got = np.array(d["T1"][key])
        want = np.array(ref[key]) / den0
        tol = [abs(w) * (_half_unit(v, digits) / abs(v) + _half_unit(den0, digits) / abs(den0)) if v else 0.0
               for v, w in zip(ref[key], want)]  # fmt: skip
        assert np.all(np.abs(got - want) <= np.array(tol) + 1e-15), (key, got, want, tol)
    assert "phi = -theta" in d["angle_convention"]


def test_pid_text_says_which_angle_and_the_verdicts(capsys):
    code, out, _ = run(capsys, "pid")
    assert code == 0
    assert "phi = -theta" in out and "not asymptotically stable" in out and "drifts" in out


ERRORS = [
    (["model", "--set", "M=-1"], "parameter M"),
    (["model", "--set", "k=1"], "unknown parameter 'k'"),
    (["model", "--preset", "nope"], "unknown preset"),
    (["model", "--bogus"], "unrecognized arguments"),
    (["lqr", "--q-diag", "1,2,3"], "needs 4 values"),
    (["lqr", "--r", "0"], "R must be positive definite"),
    (["lqr", "--r", "-1"], "R must be positive definite"),
    (["lqr", "--q-diag", "1,-1,1,1"], "positive semidefinite"),
    (["model", "--matrices", "/nonexistent/file.toml"], "cannot read matrices file"),
    (["model", "--matrices", "problem4", "--set", "b=0"], "cannot be combined"),
    (["pid", "--kp", "nan"], "kp"),
]


@pytest.mark.parametrize("args,match", ERRORS)
def test_user_errors_are_one_line_with_status_2(capsys, args, match):
    if "--bogus" in args:  # argparse errors exit through SystemExit
        with pytest.raises(SystemExit) as exc:
            main(args)
        code = exc.value.code
    else:
        code = main(args)
    assert code == 2
    out, err = capsys.readouterr()
    assert match in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert out == ""


@pytest.mark.parametrize(
    "content,suffix,match",
    [
        ("A = [[0, 1], [2, 0]\n", ".toml", "malformed"),
        ('{"A": [[0, 1], [2, 0]], "B": [[0], [1]], "C": [[1, 0]], "E": 1}', ".json", "unknown key 'E'"),
        ('{"A": [[0, 1], [2, 0]], "B": [[0], [1]]}', ".json", "missing key 'C'"),
        ('{"A": [[0, 1, 2], [2, 0, 1]], "B": [[0], [1]], "C": [[1, 0]]}', ".json", "A must be square"),
        ('{"A": [[0, 1], [2, 0]], "B": [[0], [1], [2]], "C": [[1, 0]]}', ".json", "matrix B has shape"),
        ('{"A": [[0, 1], [2, 0]], "B": [[0], [1]], "C": [[1, 0]], "states": 5}', ".json", "states must be a list"),
        ('{"A": [[0, 1], [2, 0]], "B": [[0], [1]], "C": [[1, 0]], "states": "ab"}', ".json", "states must be a list"),
        ('{"A": [[true, 1], [2, 0]], "B": [[0], [1]], "C": [[1, 0]]}', ".json", "list of rows of numbers"),
        ('{"A": [["1", 1], [2, 0]], "B": [[0], [1]], "C": [[1, 0]]}', ".json", "list of rows of numbers"),
        ("", ".json", "malformed"),
        ("[1, 2]", ".json", "table/object at the top level"),
    ],
)
def test_malformed_matrix_files(capsys, tmp_path, content, suffix, match):
    f = tmp_path / f"m{suffix}"
    f.write_text(content)
    code, out, err = run(capsys, "model", "--matrices", str(f))
    assert code == 2 and match in err and len(err.strip().splitlines()) == 1


def test_non_utf8_file(capsys, tmp_path):
    f = tmp_path / "m.json"
    f.write_bytes(b"\xff\xfe{}")
    code, _, err = run(capsys, "model", "--matrices", str(f))
    assert code == 2 and "not UTF-8" in err


@pytest.mark.parametrize(
    "content,match",
    [('{"Q": null}', "must be a matrix"), ('{"Q": [[1, 0]]}', "Q must be 4x4"), ('{"R": 1}', "unknown key 'R'")],
)
def test_bad_q_files(capsys, tmp_path, content, match):
    f = tmp_path / "q.json"
    f.write_text(content)
    code, _, err = run(capsys, "lqr", "--q", str(f))
    assert code == 2 and match in err


def test_convention_conversion_keeps_user_measurements(capsys, tmp_path):
    # a file in the problem4 state that measures theta_dot and has a feedthrough
    f = tmp_path / "m.json"
    A = [[0, 1, 0, 0], [41.63, 0, 0, 0], [0, 0, 0, 1], [-0.6099, 0, 0, 0]]
    f.write_text(
        json.dumps(
            {
                "A": A,
                "B": [[0], [-2.7584], [0], [0.6898]],
                "C": [[0, 1, 0, 0]],
                "D": [[0.5]],
                "states": ["theta", "theta_dot", "x", "x_dot"],
                "outputs": ["rate"],
            }
        )
    )
    d = run_json(capsys, "model", "--matrices", str(f), "--convention", "seed000")
    assert d["states"] == ["x", "x_dot", "phi", "phi_dot"] and d["outputs"] == ["rate"]
    assert d["C"] == [[0, 0, 0, -1]]  # theta_dot = -phi_dot
    assert d["D"] == [[0.5]]


def test_pid_labels_follow_the_input(capsys):
    code, out, _ = run(capsys, "pid", "--input", "acceleration")
    assert code == 0 and "phi/a" in out and "phi/F" not in out


def test_non_symmetric_q_file(capsys, tmp_path):
    f = tmp_path / "q.toml"
    f.write_text("Q = [[1, 1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n")
    code, _, err = run(capsys, "lqr", "--q", str(f))
    assert code == 2 and "Q must be symmetric" in err


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "out"
    assert main(["reproduce", "--out", str(out)]) == 0
    return out


FIGURES = ["lqr_step.png", "open_loop_step.png", "pid_impulse.png", "double_pid.png"]


def test_reproduce_writes_summary_and_real_figures(reproduced, seed001):
    summary = json.loads((reproduced / "summary.json").read_text())
    np.testing.assert_allclose(summary["lqr"]["printed"]["K"], seed001["lqr_K"]["value"], atol=0.5e-4)
    assert summary["pid"]["T1_stable"] and not summary["pid"]["T2_stable"]
    assert summary["double_pid"]["stability"] == "stable"
    assert set(summary["metrics"]) >= {"lqr_step", "open_loop_step", "T1_impulse", "T2_impulse"}
    for name in FIGURES:
        path = reproduced / name
        assert path.stat().st_size > 10_000
        with Image.open(path) as im:
            im.verify()
        with Image.open(path) as im:
            assert im.format == "PNG" and im.size[0] >= 600 and im.size[1] >= 400
            # not blank: many distinct colours
            assert len(im.convert("RGB").getcolors(maxcolors=100_000) or []) > 50


def test_reproduce_leaves_nothing_when_it_cannot_write(capsys, tmp_path):
    target = tmp_path / "file"
    target.write_text("not a folder")
    code, _, err = run(capsys, "reproduce", "--out", str(target))
    assert code == 2 and "not a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_reproduce_text_summary(capsys, tmp_path):
    code, out, _ = run(capsys, "reproduce", "--out", str(tmp_path / "o"))
    assert code == 0
    for text in ("-36.969", "41.63", "T1 = feedback", "double PID", "metrics"):
        assert text in out


def test_installed_entry_point_runs():
    r = subprocess.run(
        [sys.executable, "-m", "invpend.cli", "lqr", "--matrices", "problem4", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["K"][0][0] == pytest.approx(-36.9690, abs=0.5e-4)
    r = subprocess.run(
        [sys.executable, "-m", "invpend.cli", "model", "--set", "m=0"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "parameter m" in r.stderr


def test_derive_formats_and_out_file(capsys, tmp_path):
    code, out, _ = run(capsys, "derive", "--format", "markdown")
    assert code == 0 and out.startswith("# Derivation") and "$$" in out and "41.63" in out
    target = tmp_path / "deriv.tex"
    code, out, err = run(
        capsys,
        "derive",
        "--format",
        "latex",
        "--convention",
        "seed000",
        "--pendulum",
        "uniform-rod",
        "--input",
        "acceleration",
        "--out",
        str(target),
    )
    assert code == 0 and out == "" and "written" in err
    tex = target.read_text(encoding="utf-8")
    assert tex.startswith(r"\documentclass") and r"\frac{3 g}{4 l}" in tex  # seed 000 eq. 13
    assert [p.name for p in tmp_path.iterdir()] == ["deriv.tex"]


def test_derive_errors(capsys, tmp_path):
    code, _, err = run(capsys, "derive", "--matrices", "problem4")
    assert code == 2 and "--matrices" in err
    code, _, err = run(capsys, "derive", "--out", str(tmp_path))
    assert code == 2 and "is a folder" in err


def test_simulate_without_out_writes_its_own_folder_not_reproduces(capsys, tmp_path, monkeypatch):
    """Issue 26: `invpend simulate lqr` with no --out writes out/lqr/, leaving ./out (where
    `make run`'s reproduce writes summary.json and its figures) as it was."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "summary.json").write_text('{"from": "reproduce"}\n')
    code, out, err = run(capsys, "simulate", "lqr")
    assert code == 0, err
    assert (tmp_path / "out" / "summary.json").read_text() == '{"from": "reproduce"}\n'
    summary = json.loads((tmp_path / "out" / "lqr" / "summary.json").read_text())
    assert summary["scenario"]["name"] == "lqr"
    assert "out/lqr/summary.json" in out


def test_reproduce_tables_name_the_magnitude_and_pids_read_as_written(capsys, tmp_path):
    """Issue 26: the metrics' peak is python-control's step_info Peak, max |y| (the LQR step's x
    peaks at +1.012 while it ends at -1): the column says |peak|.  The double PID's cart loop
    (seed 001's gains kp = -10.5, ki = -3.5, kd = -13.5) reads as a person writes it."""
    code, out, _ = run(capsys, "reproduce", "--out", str(tmp_path / "o"))
    assert code == 0
    assert "overshoot[%]  |peak|" in out and "  peak  " not in out
    assert "cart loop C(s) = -10.5 - 3.5/s - 13.5 s" in out and "+ -" not in out
    code, out, _ = run(capsys, "pid", "--kp", "80", "--ki", "0", "--kd", "20")
    assert "PID C(s) = 80 + 20 s" in out


def test_simulate_tracking_says_first_move_magnitudes_and_six_digit_gains(capsys, tmp_path):
    """Issue 26: with the seed's u = -K z + r the cart ends at -0.2 m for a +0.2 m step, but it
    first moves towards it: the line says "first moves".  The gains print to 6 significant digits
    (the design record's K, from summary.json), the metrics' peaks as |peak|."""
    code, out, err = run(capsys, "simulate", "tracking", "--out", str(tmp_path / "o"))
    assert code == 0, err
    methods = [line for line in out.splitlines() if "final x =" in line]
    assert len(methods) == 3 and all("cart first moves" in line for line in methods)
    assert "towards the target, final x = -0.2 m" in methods[0]
    metrics = [line for line in out.splitlines() if line.startswith("  theta ") or line.startswith("  x ")]
    assert metrics and all("|peak|" in line for line in metrics)
    K = json.loads((tmp_path / "o" / "summary.json").read_text())["design"]["K"]
    line = next(line for line in out.splitlines() if line.startswith("controller:"))
    shown = line.split("K=[", 1)[1].split("]", 1)[0]
    assert shown == ", ".join(f"{k:.6g}" for k in np.ravel(K))


def _independent_swing_up_handover():
    """The energy swing-up of the shipped `swing-up` scenario, written out here from its settings
    (Astrom and Furuta's x'' = k E sign(theta' cos theta), clipped to a_max, minus kx x + kv x', as
    a force through the cart equation, which is affine in F) and integrated by scipy's DOP853 up to
    the catch region (|theta| < 0.35 rad, |theta'| < 3 rad/s); the catching LQR's K from scipy's
    Riccati solver on a finite-difference linearisation.  Returns (hand-over time, LQR force there)."""
    from scipy.integrate import solve_ivp
    from scipy.linalg import solve_continuous_are

    from invpend.models.nonlinear import state_derivative
    from invpend.params import PRESETS

    P = PRESETS["problem4"]
    k, a_max, kx, kv, u_max = 8.0, 8.0, 2.0, 2.0, 10.0

    def f(z, u):
        return np.asarray(state_derivative(P, z, u), float)

    eps = 1e-6
    A = np.column_stack([(f(eps * e, 0.0) - f(-eps * e, 0.0)) / (2 * eps) for e in np.eye(4)])
    B = ((f(np.zeros(4), eps) - f(np.zeros(4), -eps)) / (2 * eps))[:, None]
    R = np.array([[0.1]])
    K = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, np.diag([10.0, 1, 10, 1]), R))[0]

    def swing_force(z):
        th, thd, x, xd = z
        E = 0.5 * (P.I + P.m * P.l**2) * thd**2 + P.m * P.g * P.l * (np.cos(th) - 1)
        a = np.clip(k * E * (1.0 if thd * np.cos(th) >= 0 else -1.0), -a_max, a_max) - kx * x - kv * xd
        f0, f1 = f(z, 0.0)[3], f(z, 1.0)[3]
        return np.clip((a - f0) / (f1 - f0), -u_max, u_max)

    def catch(t, z):
        return max(abs(np.arctan2(np.sin(z[0]), np.cos(z[0]))) - 0.35, abs(z[1]) - 3.0)

    catch.terminal = True
    sol = solve_ivp(
        lambda t, z: f(z, swing_force(z)), (0, 12), [np.pi, 0, 0, 0], method="DOP853", rtol=1e-10, atol=1e-12,
        events=catch, max_step=0.01,
    )  # fmt: skip
    z = sol.y_events[0][0]
    z = np.r_[np.arctan2(np.sin(z[0]), np.cos(z[0])), z[1:]]
    return sol.t_events[0][0], float(np.clip(-K @ z, -u_max, u_max))


def test_swing_up_peak_force_is_the_catching_lqrs_first_force_everywhere(capsys, tmp_path):
    """Issue 26: 8.44 N (simulate, max |u| on a 1 ms grid), 8.26 N (mpc-study, on a 5 ms grid):
    both sampled the force after its largest value, the catching LQR's first force at the
    hand-over, between two rows.  Independently (scipy): hand-over at 6.8879 s, force -8.4506 N."""
    from invpend.documents import mpc_study

    t_switch, u_switch = _independent_swing_up_handover()
    assert t_switch == pytest.approx(6.8879, abs=1e-4) and abs(u_switch) > 8.44
    code, out, err = run(capsys, "simulate", "swing-up", "--out", str(tmp_path / "o"))
    assert code == 0, err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["swing_up"]["handover"]["time"] == pytest.approx(t_switch, abs=1e-6)
    assert summary["swing_up"]["peak_force"] == pytest.approx(abs(u_switch), abs=1e-5)
    assert summary["max_abs_u"] == summary["swing_up"]["peak_force"]
    assert f"peak force {abs(u_switch):.3g} N" in out and f"max |u| = {abs(u_switch):.4g} N" in out
    row = mpc_study._metrics(mpc_study.swing_up_run("swing-up"))  # the mpc-study table's row
    assert row["peak_force_N"] == pytest.approx(abs(u_switch), abs=1e-5)


def test_simulate_prints_nested_gains_as_numbers(capsys, tmp_path):
    """Issue 26: gains print as numbers to 6 significant digits, also inside a double PID's loops
    (seed 001's cart loop kp = -10.5, ki = -3.5, kd = -13.5), not as a Python dict's repr."""
    code, out, err = run(capsys, "simulate", "double-pid-step", "--out", str(tmp_path / "o"))
    assert code == 0, err
    line = next(line for line in out.splitlines() if line.startswith("controller:"))
    assert "cart={kp=-10.5, ki=-3.5, kd=-13.5, tau=0}" in line and "'kp'" not in line
