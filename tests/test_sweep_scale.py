"""Issue 12 goals 4-5: sweeps in bounded memory (lazy plans, Parquet chunks, streaming summaries)
and resumable after SIGKILL."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from invpend.app import sweep_caught, sweep_summary, sweeps

from .conftest import require

pq = require("pyarrow.parquet", "the parquet extra")


def small(kind, table, duration=4.0):
    return {
        "kind": kind,
        "scenario": {"controller": {"type": "lqr"}, "simulation": {"duration": duration}},
        kind: table,
    }


def test_percentiles_are_numpys_read_chunk_wise(monkeypatch):
    monkeypatch.setattr(sweep_summary, "EXACT", 40)  # force the histogram passes on a small column
    rng = np.random.default_rng(7)
    for data in (rng.normal(size=5003), np.repeat(rng.uniform(size=30), 97), np.round(rng.exponential(size=4001), 2)):
        parts = np.array_split(data, 13)
        got = sweeps.percentiles(lambda parts=parts: iter(parts), [0, 5, 37.5, 50, 95, 100])
        assert got == list(np.percentile(data, [0, 5, 37.5, 50, 95, 100]))


def test_plans_are_lazy_and_uncapped():
    import tracemalloc

    tracemalloc.start()
    job = sweeps.plan(small("robustness", {"samples": 10**7, "seed": 3}))
    roa = sweeps.plan(small("roa", {"theta": [-1, 1, 3000], "theta_dot": [-3, 3, 3000]}))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    # nothing per run is made at planning time: 10^7 runs would be >= 80 MB for one float each
    assert peak < 20e6, f"planning allocated {peak / 1e6:.0f} MB"
    assert job.runs == 10**7 and roa.runs == 9 * 10**6
    last = job.rows(10**7 - 5, 10**7)
    assert last.pars.shape == (5, 7) and np.all(last.pars[:, 0] > 0)
    r = roa.rows(9 * 10**6 - 1, 9 * 10**6)
    assert r.z0[0, 0] == 1.0 and r.z0[0, 1] == 3.0
    # a sample depends on the seed and its position only, not on how the runs are cut into chunks
    np.testing.assert_array_equal(job.rows(4090, 4100).pars, job.rows(4000, 8200).pars[90:100])


def test_stacked_motion_rates_are_the_per_run_ones():
    # the per-chunk "rest reachable" check: one stacked eigen-decomposition (plant matrices by complex step
    # through the one dynamics function) against linear.matrices and numpy's eig run by run
    from invpend.models import linear
    from invpend.params import PARAMETER_NAMES, Params

    rob = sweeps.plan(small("robustness", {"samples": 300, "seed": 5}))
    pid = sweeps.plan(small("gains", {"design": "pid", "kp": [20, 80, 4], "kd": [2, 12, 3]}))
    for job in (rob, pid):
        r = job.rows(0, job.runs)
        plants = [Params(**dict(zip(PARAMETER_NAMES, map(float, p)))) for p in r.pars]
        A, B = sweep_caught._plant_matrices(r.pars)
        for i, p in enumerate(plants):
            m = linear.matrices(p)
            np.testing.assert_allclose(A[i], m.A, rtol=1e-13, atol=1e-13)
            np.testing.assert_allclose(B[i], m.B, rtol=1e-13, atol=1e-13)
        want = [sweeps.slowest_motion_rate(c, p) for c, p in zip(r.ctrls, plants)]
        np.testing.assert_allclose(sweeps.slowest_motion_rates(r.ctrls, r.pars), want, rtol=1e-9, atol=1e-12)


def test_parquet_chunks_are_the_in_memory_run(tmp_path):
    data = small("robustness", {"samples": 90, "seed": 4, "theta0": [-0.3, 0.3]})
    job = sweeps.plan(data)
    mem = sweeps.run(job, chunk=25)
    disk = sweeps.run(job, folder=tmp_path / "r", spec_data=data, chunk=40)
    assert sorted(p.name for p in (tmp_path / "r").glob("part-*.parquet")) == [
        f"part-00000{k}.parquet" for k in range(3)
    ]
    assert sweeps.table(mem) == sweeps.table(disk)
    assert sweeps.summarize(mem) == sweeps.summarize(disk)


def test_a_sigkilled_sweep_resumes_to_the_uninterrupted_result(tmp_path, capsys):
    from invpend.cli import main

    spec = tmp_path / "s.toml"
    spec.write_text(
        'kind = "robustness"\n[scenario]\ncontroller = { type = "lqr" }\nsimulation = { duration = 2.0 }\n'
        "[robustness]\nsamples = 1000\nseed = 11\ntheta0 = [-0.4, 0.4]\n"
    )
    out = tmp_path / "out"
    args = ["sweep", str(spec), "--out", str(out), "--quiet", "--chunk", "20"]
    # the command runs until its fifth chunk file is written and then waits (a marker says so) for the
    # SIGKILL: the kill lands mid-sweep by construction, on any machine
    marker = tmp_path / "five-written"
    cmd = [sys.executable, "-c", HOLD_AFTER_CHUNKS.format(n=5, marker=str(marker)), *args, "--format", "parquet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    results = out / "results"
    deadline = time.monotonic() + 300  # only stops a hung test
    while not marker.exists():
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.monotonic() < deadline, "the sweep never wrote five chunks"
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in results.glob("part-*.parquet")}
    assert len(before) == 5, f"{len(before)} of 50 chunks"
    assert not (out / "summary.json").exists()
    capsys.readouterr()
    assert main([*args, "--resume", "--json"]) == 0  # resumed here (a fresh process would do the same)
    stdout = capsys.readouterr().out
    summary = json.loads(stdout[: stdout.rindex("}") + 1])
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in results.glob("part-*.parquet")}
    assert len(after) == 50 and all(after[k] == v for k, v in before.items())  # finished chunks never rerun
    # identical to an uninterrupted run
    data, name = sweeps.load_spec(spec)
    whole = sweeps.run(sweeps.plan(data, name), chunk=100)
    resumed = pq.read_table(sorted(results.glob("part-*.parquet"))).to_pydict()
    assert resumed == {
        k: [
            v if k not in ("settling_time", "event_time") or v == v else None
            for v in (c.tolist() if not isinstance(c[0], str) else list(c))
        ]  # fmt: skip
        for k, c in whole_columns(whole).items()
    } or _same(resumed, whole)
    assert summary == json.loads((out / "summary.json").read_text()) == sweeps.summarize(whole) | {}


#: ``invpend`` whose sweeps.write_chunk holds the process after its n-th chunk file: it touches a marker
#: and sleeps, so a SIGKILL finds exactly n chunks written
HOLD_AFTER_CHUNKS = """
import pathlib, sys, time
from invpend.app import sweeps
original, calls = sweeps.write_chunk, [0]
def write_chunk(*args, **kwargs):
    out = original(*args, **kwargs)
    calls[0] += 1
    if calls[0] == {n}:
        pathlib.Path({marker!r}).touch()
        time.sleep(600)
    return out
sweeps.write_chunk = write_chunk
from invpend.cli import main
sys.exit(main(sys.argv[1:]))
"""


def whole_columns(result):
    parts = [cols for _, cols in result.chunks()]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _same(resumed, whole):
    cols = whole_columns(whole)
    for k, v in cols.items():
        got = np.array(resumed[k], dtype=v.dtype if v.dtype != object else object)
        if v.dtype.kind == "f":
            np.testing.assert_array_equal(got, v)
        else:
            assert list(got) == list(v), k
    return True


def test_resume_refuses_another_spec(tmp_path, capsys):
    from invpend.cli import main

    spec = tmp_path / "s.toml"
    spec.write_text('kind = "robustness"\n[scenario]\nsimulation = { duration = 2.0 }\n[robustness]\nsamples = 20\n')
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--format", "parquet", "--quiet"]) == 0
    spec.write_text('kind = "robustness"\n[scenario]\nsimulation = { duration = 2.0 }\n[robustness]\nsamples = 21\n')
    capsys.readouterr()
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--quiet"]) == 2
    assert "holds no run of this sweep spec" in capsys.readouterr().err
