"""Peak memory of a sweep against its run count (issue 12 goal 4): flat, since runs stream to Parquet.

Two kinds of sweep, each run as `invpend sweep SPEC --format parquet` in a child process whose
peak resident set size is its ru_maxrss (os.wait4); the summary (exact percentiles read back
chunk-wise) and the figure are included.

- ``--runs N...``: a robustness Monte Carlo of N runs (LQR on plants drawn around Problem 4,
  theta0 drawn in [-0.3, 0.3] rad) with a short run each (``--duration``, default 0.05 s: the
  cost of a run is not the point, the count is);
- ``--roa G...``: a G x G region-of-attraction grid of the LQR (theta in [-1.2, 1.2] rad,
  theta_dot in [-4, 4] rad/s, no force limit), each run as long as the shipped ``roa`` sweep's
  (``--roa-duration``, default 10 s).

    .venv/bin/python benchmarks/bench_sweep_memory.py [--runs 1e5 1e6 1e7] [--duration 0.05] [--workers N]
    .venv/bin/python benchmarks/bench_sweep_memory.py --runs --roa 300 1000 3000
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def robustness(n: int, duration: float) -> str:
    return (
        'kind = "robustness"\n[scenario]\ncontroller = { type = "lqr" }\n'
        f"simulation = {{ duration = {duration} }}\n"
        f"[robustness]\nsamples = {n}\nseed = 1\ntheta0 = [-0.3, 0.3]\n"
    )


def roa(g: int, duration: float) -> str:
    return (
        'kind = "roa"\n[scenario]\nplant = { preset = "problem4" }\ncontroller = { type = "lqr" }\n'
        f"simulation = {{ duration = {duration} }}\n"
        f'[roa]\ntheta = [-1.2, 1.2, {g}]\ntheta_dot = [-4.0, 4.0, {g}]\ncontrollers = ["lqr"]\n'
    )


def _descendants(pid: int) -> list[int]:
    """Every process under ``pid`` (the Dask nanny and worker processes of a sweep with --workers)."""
    import psutil  # Dask's own dependency

    try:
        return [c.pid for c in psutil.Process(pid).children(recursive=True)]
    except psutil.Error:
        return []


def _hwm_kb(pid: int) -> int:
    """A process's peak resident set size so far (``VmHWM`` in /proc/PID/status) [kB]; 0 once gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            return next((int(line.split()[1]) for line in f if line.startswith("VmHWM:")), 0)
    except OSError:
        return 0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=float, nargs="*", default=[1e5, 1e6, 1e7])
    ap.add_argument("--duration", type=float, default=0.05)
    ap.add_argument("--roa", type=int, nargs="*", default=[], metavar="G")
    ap.add_argument("--roa-duration", type=float, default=10.0)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    exe = str(Path(sys.executable).with_name("invpend"))
    jobs = [(f"robustness, {args.duration:g} s a run", int(n), robustness(int(n), args.duration)) for n in args.runs]
    jobs += [(f"ROA {g} x {g}, {args.roa_duration:g} s a run", g * g, roa(g, args.roa_duration)) for g in args.roa]
    print(
        "Parquet chunks of at most 20000 runs"
        + (f", Dask {args.workers} workers (peak RSS: the client; its workers' below it)" if args.workers else "")
        + f"; load average {os.getloadavg()[0]:.1f} at the start"
    )
    print(
        f"{'sweep':>34} {'runs':>10} {'peak RSS [MiB]':>15} {'wall [s]':>9} {'runs/s':>9} "
        f"{'chunk files':>12} {'dataset [MiB]':>14} {'load':>5}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for label, n, text in jobs:
            spec = Path(tmp) / "sweep.toml"
            spec.write_text(text)
            out = Path(tmp) / f"out{n}"
            cmd = [exe, "sweep", str(spec), "--format", "parquet", "--out", str(out), "--quiet"]
            if args.workers:
                cmd += ["--workers", str(args.workers)]
            t0 = time.perf_counter()
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
            workers: dict[int, int] = {}  # Dask worker processes: their high-water marks [kB]
            while True:
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
                if pid:
                    break
                for q in _descendants(proc.pid):
                    workers[q] = max(workers.get(q, 0), _hwm_kb(q))
                time.sleep(0.5)
            wall = time.perf_counter() - t0
            if status != 0:
                raise SystemExit(f"sweep of {n} runs failed (status {status})")
            files = list((out / "results").glob("part-*.parquet"))
            size = sum(f.stat().st_size for f in files) / 2**20
            print(
                f"{label:>34} {n:>10} {usage.ru_maxrss / 1024:15.0f} {wall:9.1f} {n / wall:9.0f} "
                f"{len(files):>12} {size:14.1f} {os.getloadavg()[0]:5.1f}",
                flush=True,
            )
            if args.workers:
                big = sorted((v for v in workers.values() if v > 100 * 1024), reverse=True)
                print(f"{'':>34} processes under it over 100 MiB, peak RSS [MiB]: {[round(v / 1024) for v in big]}")
            for f in files:
                f.unlink()


if __name__ == "__main__":
    main()
