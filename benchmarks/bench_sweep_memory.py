"""Peak memory of a sweep against its run count (issue 12 goal 4): flat, since runs stream to Parquet.

A robustness Monte Carlo of N runs (LQR on plants drawn around Problem 4, theta0 drawn in
[-0.3, 0.3] rad) with a short run each (``--duration``, default 0.05 s: the cost of a run is
not the point, the count is), run as `invpend sweep SPEC --format parquet` in a child process;
its peak resident set size is the child's ru_maxrss (os.wait4).  The summary (exact
percentiles read back chunk-wise) and the figure are included.

    .venv/bin/python benchmarks/bench_sweep_memory.py [--runs 1e5 1e6 1e7] [--duration 0.05] [--workers N]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=float, nargs="+", default=[1e5, 1e6, 1e7])
    ap.add_argument("--duration", type=float, default=0.05)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    exe = str(Path(sys.executable).with_name("invpend"))
    print(
        f"robustness sweep, {args.duration:g} s a run, Parquet chunks of at most 20000 runs"
        + (f", Dask {args.workers} workers (peak RSS of the client process only)" if args.workers else "")
    )
    print(
        f"{'runs':>10} {'peak RSS [MiB]':>15} {'wall [s]':>9} {'runs/s':>9} {'chunk files':>12} {'dataset [MiB]':>14}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.runs:
            n = int(n)
            spec = Path(tmp) / "mc.toml"
            spec.write_text(
                'kind = "robustness"\n[scenario]\ncontroller = { type = "lqr" }\n'
                f"simulation = {{ duration = {args.duration} }}\n"
                f"[robustness]\nsamples = {n}\nseed = 1\ntheta0 = [-0.3, 0.3]\n"
            )
            out = Path(tmp) / f"out{n}"
            cmd = [exe, "sweep", str(spec), "--format", "parquet", "--out", str(out), "--quiet"]
            if args.workers:
                cmd += ["--workers", str(args.workers)]
            t0 = time.perf_counter()
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
            _, status, usage = os.wait4(proc.pid, 0)
            wall = time.perf_counter() - t0
            if status != 0:
                raise SystemExit(f"sweep of {n} runs failed (status {status})")
            files = list((out / "results").glob("part-*.parquet"))
            size = sum(f.stat().st_size for f in files) / 2**20
            print(
                f"{n:>10} {usage.ru_maxrss / 1024:15.0f} {wall:9.1f} {n / wall:9.0f} {len(files):>12} {size:14.1f}",
                flush=True,
            )
            for f in files:
                f.unlink()


if __name__ == "__main__":
    main()
