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
