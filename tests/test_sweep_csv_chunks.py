"""Issue 26: a base install (no pyarrow) runs a sweep of any size, writing CSV chunk by chunk as
Parquet is written, with the same resume; the summary read back from the CSV chunks is the one
computed in memory, to the last bit."""

import json
import sys

import pytest

from invpend.app import sweeps
from invpend.cli import main

from .conftest import require

SPEC = (
    'kind = "robustness"\n[scenario]\ncontroller = { type = "lqr" }\nsimulation = { duration = 2.0 }\n'
    "[robustness]\nsamples = 100\nseed = 3\ntheta0 = [-0.4, 0.4]\n"
)


@pytest.fixture
def no_pyarrow(monkeypatch):
    """As on a base install: ``import pyarrow`` fails and ``find_spec`` finds nothing."""
    for name in ("pyarrow", "pyarrow.parquet"):
        monkeypatch.setitem(sys.modules, name, None)


def _data():
    import tomllib

    return tomllib.loads(SPEC)


def test_a_sweep_above_the_csv_limit_runs_without_pyarrow(tmp_path, capsys, monkeypatch, no_pyarrow):
    monkeypatch.setattr(sweeps, "CSV_MAX", 30)  # 100 runs are "a large sweep" here
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--quiet", "--chunk", "7", "--json"]) == 0
    stdout = capsys.readouterr().out
    summary = json.loads(stdout[: stdout.rindex("}") + 1])
    parts = sorted((out / "results").glob("part-*.csv"))
    assert len(parts) == 15 and not list((out / "results").glob("*.parquet"))  # ceil(100 / 7) chunks
    assert not (out / "results.csv").exists() and (out / "summary.json").exists()
    in_memory = sweeps.summarize(sweeps.run(sweeps.plan(_data(), "s")))
    assert summary == json.loads(json.dumps(in_memory))  # the CSV chunks hold every value exactly
    assert sum(len(p.read_text().splitlines()) - 1 for p in parts) == 100


def test_csv_chunks_resume_like_parquet(tmp_path, monkeypatch, no_pyarrow):
    """A run stopped after 3 chunks keeps them; --resume runs only the other 12 and the result is
    the uninterrupted one, row for row."""
    job = sweeps.plan(_data(), "s")
    folder = tmp_path / "results"

    class StopAfter:
        def __init__(self, chunks):
            self.left = chunks

        def update(self, k):
            self.left -= 1
            if self.left == 0:
                raise KeyboardInterrupt

    first = sweeps.run(job, folder=folder, spec_data=_data(), chunk=7, fmt="csv", progress=StopAfter(3))
    assert first.interrupted and first.finished == 21
    kept = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in folder.glob("part-*.csv")}
    assert len(kept) == 3
    ran = []
    real = sweeps.run_chunk
    monkeypatch.setattr(sweeps, "run_chunk", lambda job, a, b: ran.append(a) or real(job, a, b))
    done = sweeps.run(job, folder=folder, spec_data=_data(), chunk=7, fmt="csv", resume=True)
    assert not done.interrupted and done.finished == 100 and len(ran) == 12 and min(ran) == 21
    assert all(
        (p.stat().st_ino, p.stat().st_mtime_ns) == kept[p.name] for p in folder.glob("part-*.csv") if p.name in kept
    )
    assert sweeps.table(done) == sweeps.table(sweeps.run(job, chunk=7))
    with pytest.raises(sweeps.InvpendError, match="holds no run of this sweep spec"):
        sweeps.run(job, folder=folder, spec_data=_data(), chunk=8, fmt="csv", resume=True)


def test_the_storage_decision(tmp_path, monkeypatch, no_pyarrow):
    job = sweeps.plan(_data(), "s")
    assert sweeps.storage(job, None, resume=False, out=tmp_path) == ("csv", None)  # small: results.csv
    assert sweeps.storage(job, None, resume=True, out=tmp_path) == ("csv", tmp_path / "results")
    monkeypatch.setattr(sweeps, "CSV_MAX", 30)
    assert sweeps.storage(job, None, resume=False, out=tmp_path) == ("csv", tmp_path / "results")
    assert sweeps.storage(job, "csv", resume=False, out=tmp_path) == ("csv", tmp_path / "results")
    with pytest.raises(sweeps.InvpendError, match="--format parquet needs pyarrow"):
        sweeps.storage(job, "parquet", resume=False, out=tmp_path)


def test_a_parquet_dataset_is_not_resumed_as_csv(tmp_path):
    require("pyarrow")
    job = sweeps.plan(_data(), "s")
    folder = tmp_path / "results"
    pq = sweeps.run(job, folder=folder, spec_data=_data(), chunk=20)
    with pytest.raises(sweeps.InvpendError, match="holds no run of this sweep spec"):
        sweeps.run(job, folder=folder, spec_data=_data(), chunk=20, fmt="csv", resume=True)
    csv = sweeps.run(job, folder=tmp_path / "c", spec_data=_data(), chunk=20, fmt="csv")
    assert sweeps.summarize(csv) == sweeps.summarize(pq) and sweeps.table(csv) == sweeps.table(pq)
