"""`invpend sweep --workers N` as a user runs it: a local Dask cluster on 127.0.0.1 whose workers write
the chunk files, and a terminal that shows the summary and nothing of distributed's own logging."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq

from .conftest import require

require("distributed", "the dask extra")


def _sweep(tmp_path, samples: int, duration: float, *more) -> list[str]:
    """The command line of a robustness sweep of ``samples`` runs on 2 local workers, into tmp_path/out."""
    spec = tmp_path / "mc.toml"
    spec.write_text(
        f'kind = "robustness"\n[scenario]\ncontroller = {{ type = "lqr" }}\nsimulation = {{ duration = {duration} }}\n'
        f"[robustness]\nsamples = {samples}\nseed = 1\ntheta0 = [-0.3, 0.3]\n"
    )
    exe = str(Path(sys.executable).with_name("invpend"))
    return [exe, "sweep", str(spec), "--workers", "2", "--format", "parquet", "--out", str(tmp_path / "out"), *more]


def test_a_sweep_on_local_workers_writes_its_chunks_and_prints_only_the_result(tmp_path):
    out = tmp_path / "out"
    env = os.environ | {"PYTHONWARNINGS": "default"}  # a warning would show, not be swallowed by a filter
    p = subprocess.run(
        _sweep(tmp_path, 3000, 0.05, "--json"),
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""  # no distributed log lines, warnings or progress bar (stderr is not a terminal)
    summary = json.loads(p.stdout)
    assert summary["runs"] == 3000 and summary["finished"] == 3000
    parts = sorted((out / "results").glob("part-*.parquet"))
    assert parts and sum(pq.read_metadata(f).num_rows for f in parts) == 3000


def test_ctrl_c_stops_a_sweep_on_local_workers_with_one_line_and_keeps_what_finished(tmp_path):
    """The terminal's Ctrl-C reaches the whole process group, workers included: the sweep still
    stops as without Dask (one line, status 130, the finished chunks kept for --resume)."""
    import signal
    import time

    out = tmp_path / "out"
    cmd = _sweep(tmp_path, 200_000, 2.0, "--chunk", "500")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while not list((out / "results").glob("part-*.parquet")) and time.monotonic() < deadline:
            assert p.poll() is None, p.stderr.read()
            time.sleep(0.2)
        os.killpg(p.pid, signal.SIGINT)  # as a terminal does: the command and its worker processes
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr and len(stderr.splitlines()) == 1, stderr
    assert stderr.startswith("invpend: interrupted: kept the ") and "--resume runs the rest" in stderr
    kept = sorted((out / "results").glob("part-*.parquet"))
    assert kept and all(pq.read_metadata(f).num_rows == 500 for f in kept)
