"""Wall time of `invpend simulate` on every shipped scenario, figures included.

The issue-3 target is under 3 s each on the 2-core machine, once numba's
cache of the compiled engine exists (the very first run compiles it, about
half a minute; later runs load it from __pycache__).

    .venv/bin/python benchmarks/bench_startup.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from invpend.specs.scenarios import shipped


def main() -> None:
    exe = Path(sys.executable).with_name("invpend")
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([exe, "simulate", "lqr", "--out", tmp], check=True, capture_output=True)  # warm the cache
        worst = 0.0
        for name in shipped():
            t0 = time.perf_counter()
            subprocess.run([exe, "simulate", name, "--out", tmp], check=True, capture_output=True)
            wall = time.perf_counter() - t0
            worst = max(worst, wall)
            print(f"{name:<18} {wall:5.2f} s")
        print(f"worst {worst:.2f} s; target < 3 s: {'met' if worst < 3 else 'NOT met'}")


if __name__ == "__main__":
    main()
