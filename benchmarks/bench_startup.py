"""How fast commands answer, as ratios to Python importing numpy and scipy.linalg.

Issue 12 goal 3: `invpend lqr --json` <= 1.5x and `invpend simulate lqr` (its figures
included) <= 3.5x the wall time of `python -c "import numpy, scipy.linalg"`, measured
in this one script, interleaved (base, lqr, simulate, ..., base, ...) so that the load of
the machine hits all alike; best of N each (the machine is shared: the best is the least
disturbed).  Also printed: the CPU time [s] of each (user + system, the figure process
included: what the command costs, which the load disturbs less than the wall time), the
load average before and after, and `simulate lqr` with its figures drawn in its own process
(INVPEND_FIGURE_PROCESS=0: what the second process buys).  With --all it also times
`invpend simulate` on every shipped scenario.  Run after one `invpend simulate lqr` (the
numba cache of the compiled engine must exist: the very first run compiles it).

With --before SRC it also runs `simulate lqr` from another checkout's ``src`` folder
(``git archive COMMIT src | tar -x -C DIR``, then one run to compile its engine), in the
same rounds: before and after under the same load.

invpend's modules are compiled to bytecode first (``compileall``), as installing a wheel does:
an editable install writes them on first import, unless PYTHONDONTWRITEBYTECODE is set (as it
is on the machine of this session), and then every run compiles every module again (about
0.1 s for `simulate lqr`); numpy's and scipy's are compiled at their installation.

With --burst (Linux, as root) each command runs in a session of its own whose scheduling group
has nice -20, one at a time with a pause of a second between them: on a machine other jobs load,
the command then has the cores as on a quiet machine (its processes still share them among
themselves as the scheduler shares them), and the others are held up for a second at a time.

    .venv/bin/python benchmarks/bench_startup.py [--repeat 7] [--all] [--before DIR/src] [--burst]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BURST = False


def _own_group() -> None:
    """In the child before exec (--burst): a session of its own, its scheduling group at nice -20."""
    os.setsid()
    with open("/proc/self/autogroup", "w") as f:
        f.write("-20")


def wall(cmd: list, env: dict | None = None) -> tuple[float, float]:
    """Wall time [s] and CPU time [s] (user + system, its children included) of one run."""
    if BURST:
        time.sleep(1.0)  # the other jobs' turn
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        cmd,
        check=True,
        capture_output=True,
        env=None if env is None else os.environ | env,
        preexec_fn=_own_group if BURST else None,
    )
    t = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return t, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


SIMULATE = "invpend simulate lqr (6 files: 3 figures, the diagram as PNG and SVG)"
HERE = "  the same, figures drawn in its own process"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--all", action="store_true", help="also every shipped scenario")
    ap.add_argument("--before", metavar="SRC", help="also simulate lqr from this src folder")
    ap.add_argument("--burst", action="store_true", help="each command alone at nice -20 (Linux, root)")
    args = ap.parse_args()
    global BURST
    BURST = args.burst
    exe = str(Path(sys.executable).with_name("invpend"))
    with tempfile.TemporaryDirectory() as tmp:
        cases = {
            "python -c 'import numpy, scipy.linalg'": ([sys.executable, "-c", "import numpy, scipy.linalg"], None),
            "invpend lqr --json": ([exe, "lqr", "--json"], None),
            SIMULATE: ([exe, "simulate", "lqr", "--out", tmp], None),
            HERE: ([exe, "simulate", "lqr", "--out", tmp], {"INVPEND_FIGURE_PROCESS": "0"}),
        }
        if args.before:
            before = [sys.executable, "-m", "invpend", "simulate", "lqr", "--out", tmp]
            cases[f"  the same from {args.before}"] = (before, {"PYTHONPATH": args.before})
        import invpend

        for src in [Path(invpend.__file__).parent, *([Path(args.before) / "invpend"] if args.before else [])]:
            subprocess.run([sys.executable, "-m", "compileall", "-q", str(src)], check=True)
        for cmd, env in list(cases.values())[2:]:
            wall(cmd, env)  # warm the numba caches and the file cache
        load = os.getloadavg()
        times: dict[str, list[tuple[float, float]]] = {k: [] for k in cases}
        for _ in range(args.repeat):
            for k, (cmd, env) in cases.items():
                times[k].append(wall(cmd, env))
        base = min(t for t, _ in next(iter(times.values())))
        targets = {"invpend lqr --json": 1.5, SIMULATE: 3.5}
        how = ", each alone in a nice -20 scheduling group (--burst)" if BURST else ""
        print(f"best of {args.repeat}, interleaved{how}; ratios to the first row's best wall time")
        print(f"load average (1, 5, 15 min) before: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}", end="")
        load = os.getloadavg()
        print(f"; after: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} ({os.cpu_count()} CPUs)")
        print(f"{'command':<44} {'best [s]':>9} {'median [s]':>11} {'ratio':>6} {'cpu [s]':>8}  target")
        for k, ts in times.items():
            walls = sorted(t for t, _ in ts)
            cpu = min(c for _, c in ts)
            t = targets.get(k)
            verdict = "" if t is None else f"<= {t}x: {'met' if walls[0] / base <= t else 'NOT met'}"
            print(
                f"{k:<44} {walls[0]:9.3f} {walls[len(walls) // 2]:11.3f} {walls[0] / base:6.2f} {cpu:8.3f}  {verdict}"
            )
        if args.all:
            from invpend.app.scenarios import shipped

            for name in shipped():
                t = min(wall([exe, "simulate", name, "--out", tmp])[0] for _ in range(3))
                print(f"simulate {name:<35} {t:9.3f} {'':>11} {t / base:6.2f}")


if __name__ == "__main__":
    main()
