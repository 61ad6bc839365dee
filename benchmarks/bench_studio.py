"""The studio's server work for one change of an input, against the same views from python-control directly.

The issue-14 targets are browser latencies (100 ms for the linear views,
250 ms for the nonlinear run, input event to redrawn plot), measured by
tests/test_studio.py in chromium.  This script times the part the server
owns, best of N, in this process, for each controller kind:

- studio: ``core.build_scenario`` (the scenario parser and design),
  ``plant_view``, ``linear_views`` and ``nonlinear_view``;
- python-control: what a user of python-control would call for the same
  linear views on the same closed loop and loop gain: ``step_response``,
  ``impulse_response``, ``step_info``, ``root_locus_map``,
  ``frequency_response`` and ``margin``.

    .venv/bin/python benchmarks/bench_studio.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

# as `invpend studio` runs (one BLAS thread, set before numpy loads); both columns run under it
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from invpend.analysis import loops  # noqa: E402
from invpend.design import controllers  # noqa: E402
from invpend.studio import core  # noqa: E402


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def python_control_views(sc):
    """The same linear views straight from python-control (what a user would write)."""
    import control

    plant = core._design_plant(sc)
    ctrl = sc.loop.controller
    rows = {"theta": np.array([1.0, 0, 0, 0]), "x": np.array([0, 0, 1.0, 0])}
    cl = controllers.close_loop(plant, ctrl, outputs=rows)[:2, :]
    step = control.step_response(cl[:, 0], core.T_LINEAR)
    control.impulse_response(cl[:, 1], core.T_LINEAR)
    for i in range(2):
        control.step_info(np.squeeze(step.outputs)[i], timepts=core.T_LINEAR)
    L = loops.loop_gain(plant, ctrl)
    if ctrl.kind != "none":  # the page draws the locus of every controller
        control.root_locus_map(L, gains=core.LOCUS_GAINS)
    L.frequency_response(core.OMEGA)
    control.margin(L)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    warnings.simplefilter("ignore", RuntimeWarning)
    # the page's start (a 5 s run at 10 ms) with each controller
    cases = {
        "lqr": core.START,
        "lqr + kalman": core.START.replace(observer="kalman"),
        "pid": core.START.replace(preset="problem4-pid", I=0.014, controller="pid"),
        "double-pid": core.START.replace(preset="problem4-pid", I=0.014, controller="double-pid"),
        "digital lqr": core.START.replace(ts=0.01, discrete=True),
        "motor lqr": core.START.replace(input="voltage", f_max=6.0),
        "swing-up": core.START.replace(
            controller="swing-up", theta0=3.141592653589793, f_max=10, x_limit=0.8, duration=12
        ),
        "mpc": core.START.replace(controller="mpc", ts=0.01, f_max=5, x_limit=0.3, mpc_x_max=0.3, q1=1, q3=1, log_r=-1),
    }
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; best of {args.repeat}, ms")
    print(f"{'design':<14}{'parse+design':>13}{'plant':>8}{'linear':>8}{'nonlinear':>10}{'python-control':>16}")
    for name, s in cases.items():
        core.warm(s)
        sc, _ = core.build_scenario(s)
        t_parse = best_of(lambda s=s: core.build_scenario(s), args.repeat)
        t_plant = best_of(lambda sc=sc: core.plant_view(sc), args.repeat)
        t_lin = best_of(lambda sc=sc: core.linear_views(sc), args.repeat)
        t_nl = best_of(lambda sc=sc: core.nonlinear_view(sc), args.repeat)
        sampled = sc.loop.sample_time is not None  # python-control has no sampled-loop step to compare with
        t_pc = float("nan") if sampled else best_of(lambda sc=sc: python_control_views(sc), args.repeat)
        print(
            f"{name:<14}{1e3 * t_parse:>13.1f}{1e3 * t_plant:>8.1f}{1e3 * t_lin:>8.1f}{1e3 * t_nl:>10.1f}"
            f"{1e3 * t_pc:>16.1f}"
        )


if __name__ == "__main__":
    main()
