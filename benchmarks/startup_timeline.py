"""A timeline of `invpend simulate lqr`: when each process imports what, forks, draws, waits.

Runs the command in a fresh interpreter with an audit hook (first import of a few heavy
packages) and wrappers around the renderer's and the output writer's steps; every event is
logged with the wall time since launch and the process's CPU time.  P is the command, F a
figure process.  The logging itself costs some time: the timeline shows the order and the
overlaps, bench_startup.py the times.

    .venv/bin/python benchmarks/startup_timeline.py [--src DIR/src] [--burst]

--src runs another checkout's ``src`` (as bench_startup.py's --before); --burst runs the command
alone in a nice -20 scheduling group (Linux, root; see bench_startup.py).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import functools, os, sys, time
LOG = os.environ["TIMELINE_LOG"]
def log(what):
    with open(LOG, "a") as f:
        f.write(f"{time.time():.6f} {os.getpid()} {time.process_time():.3f} {what}\n")
log("python main starts")
WATCH = {"numpy", "scipy.linalg", "numba", "invpend.sim.engine", "matplotlib", "matplotlib.figure",
         "pydantic", "invpend.app.scenarios", "invpend.app.runner", "control", "scipy.signal", "sympy"}
seen = set()
def hook(event, args):
    if event == "import" and args[0] in WATCH and args[0] not in seen and args[0] not in sys.modules:
        seen.add(args[0])
        log(f"import {args[0]} starts")
sys.addaudithook(hook)
def wrap(owner, name, label):
    if not hasattr(owner, name):
        return
    function = getattr(owner, name)
    @functools.wraps(function)
    def logged(*args, **kwargs):
        log(f"{label} starts")
        try:
            return function(*args, **kwargs)
        finally:
            log(f"{label} ends")
    setattr(owner, name, logged)
from invpend.plotting import renderer
from invpend.writers import outputs, run_outputs
wrap(renderer.Renderer, "start", "fork")
wrap(renderer, "_prepare", "imports and fonts")
wrap(renderer, "_serve", "serving")
wrap(renderer, "render", "a figure")
wrap(renderer.Renderer, "_wait_for", "waiting for a figure")
wrap(run_outputs, "outputs", "(the runs are done)")
wrap(outputs, "write_all", "writing the folder")
import atexit
atexit.register(lambda: log("main has returned"))
from invpend.cli import main
sys.argv = ["invpend", *sys.argv[1:]]
sys.exit(main())
"""


def _own_group() -> None:
    os.setsid()
    with open("/proc/self/autogroup", "w") as f:
        f.write("-20")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--src", help="another checkout's src folder")
    ap.add_argument("--burst", action="store_true", help="alone in a nice -20 scheduling group (Linux, root)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "log"
        env = os.environ | {"TIMELINE_LOG": str(log)} | ({"PYTHONPATH": args.src} if args.src else {})
        cmd = [sys.executable, "-c", CHILD, "simulate", "lqr", "--out", str(Path(tmp) / "out")]
        subprocess.run(cmd, check=True, capture_output=True, env=env)  # warm the caches
        log.unlink()
        t0 = time.time()
        subprocess.run(cmd, check=True, capture_output=True, env=env, preexec_fn=_own_group if args.burst else None)
        t1 = time.time()
        names: dict[str, str] = {}
        print(f"{'wall [s]':>8} {'cpu [s]':>8}  process  event")
        for line in log.read_text().splitlines():
            t, pid, cpu, what = line.split(" ", 3)
            names.setdefault(pid, "P" if not names else f"F{len(names)}")
            print(f"{float(t) - t0:8.3f} {float(cpu):8.3f}  {names[pid]:<7}  {what}")
        print(f"{t1 - t0:8.3f} {'':>8}  {'':<7}  the process has exited")
        print(f"load average {os.getloadavg()[0]:.1f} ({os.cpu_count()} CPUs)")


if __name__ == "__main__":
    main()
