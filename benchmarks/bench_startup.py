"""How fast commands answer, as ratios to Python importing numpy and scipy.linalg.

Issue 12 goal 3: `invpend lqr --json` <= 1.5x and `invpend simulate lqr` (its figures
included) <= 3.5x the wall time of `python -c "import numpy, scipy.linalg"`, measured
in this one script, interleaved (base, lqr, simulate, base, ...) so that the load of
the machine hits all three alike; best of N each (the machine is shared: the best is
the least disturbed).  With --all it also times `invpend simulate` on every shipped
scenario.  Run after one `invpend simulate lqr` (the numba cache of the compiled
engine must exist: the very first run compiles it).

    .venv/bin/python benchmarks/bench_startup.py [--repeat 7] [--all]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def wall(cmd: list) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--all", action="store_true", help="also every shipped scenario")
    args = ap.parse_args()
    exe = str(Path(sys.executable).with_name("invpend"))
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            "python -c 'import numpy, scipy.linalg'": [sys.executable, "-c", "import numpy, scipy.linalg"],
            "invpend lqr --json": [exe, "lqr", "--json"],
            "invpend simulate lqr (5 files, 4 figures)": [exe, "simulate", "lqr", "--out", tmp],
        }
        wall(cases["invpend simulate lqr (5 files, 4 figures)"])  # warm the numba cache and the file cache
        times: dict[str, list[float]] = {k: [] for k in cases}
        for _ in range(args.repeat):
            for k, cmd in cases.items():
                times[k].append(wall(cmd))
        base = min(next(iter(times.values())))
        targets = {"invpend lqr --json": 1.5, "invpend simulate lqr (5 files, 4 figures)": 3.5}
        print(f"best of {args.repeat}, interleaved; ratios to the first row")
        print(f"{'command':<44} {'best [s]':>9} {'median [s]':>11} {'ratio':>6}  target")
        for k, ts in times.items():
            ts = sorted(ts)
            t = targets.get(k)
            verdict = "" if t is None else f"<= {t}x: {'met' if ts[0] / base <= t else 'NOT met'}"
            print(f"{k:<44} {ts[0]:9.3f} {ts[len(ts) // 2]:11.3f} {ts[0] / base:6.2f}  {verdict}")
        if args.all:
            from invpend.specs.scenarios import shipped

            for name in shipped():
                t = min(wall([exe, "simulate", name, "--out", tmp]) for _ in range(3))
                print(f"simulate {name:<35} {t:9.3f} {'':>11} {t / base:6.2f}")


if __name__ == "__main__":
    main()
