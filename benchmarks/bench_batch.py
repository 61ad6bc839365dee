"""Batch speed against looping python-control (issue 6).

10,000 closed-loop runs of 10 s (LQR, Problem 4 parameters, nonlinear plant,
random theta0 in +-0.5 rad): invpend's batch engine against
python-control's input_output_response looped over the same runs.  Looping
python-control over all 10,000 would take hours, so a sample of its runs is
timed and the total scaled (said in the output); the sampled runs' final
states are compared with the batch's.  Also prints the throughput, the
scaling from 1 to 2 threads and an estimate of the floating-point work.

    .venv/bin/python benchmarks/bench_batch.py [--runs 10000] [--sample 10]
"""

from __future__ import annotations

import argparse
import time

import control
import numba
import numpy as np

from invpend.design import controllers
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.params import PRESETS
from invpend.sim import batch
from invpend.sim.loop import STATES, Loop, to_control

# floating-point operations per Dormand-Prince step of this loop, counted from the code:
# 6 new right-hand sides (accelerations_core ~35 flops with sin and cos counted as ~15 each,
# state feedback 9, saturation 2, assembly 4: ~80), stage sums (sum over stages of 4 states
# x stage index x 2 = 4 x 21 x 2 = 168), the 5th-order sum (4 x 7 x 2 = 56), the error
# estimate (56) and its norm (4 x 6 = 24)
FLOPS_PER_STEP = 6 * 80 + 168 + 56 + 56 + 24


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--sample", type=int, default=10, help="python-control runs actually timed")
    args = ap.parse_args()
    p = PRESETS["problem4"]
    K = lqr(linear.linearize(p)).K
    ctrl = controllers.state_feedback(K, STATES)
    rng = np.random.default_rng(1)
    z0 = np.zeros((args.runs, 4))
    z0[:, 0] = rng.uniform(-0.5, 0.5, args.runs)

    batch.simulate_many(ctrl, z0[:4], params=p, duration=10.0)  # compile / load the cache
    timings = {}
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        best = []
        for _ in range(3):  # best of three: the machine is shared
            t0 = time.perf_counter()
            res = batch.simulate_many(ctrl, z0, params=p, duration=10.0)
            best.append(time.perf_counter() - t0)
        timings[threads] = min(best)
    wall = timings[max(timings)]

    sys = to_control(Loop(params=p, controller=ctrl))
    T = np.linspace(0, 10, 101)
    idx = rng.choice(args.runs, size=args.sample, replace=False)
    t0 = time.perf_counter()
    finals = []
    for i in idx:
        r = control.input_output_response(sys, T, np.zeros((2, T.size)), X0=z0[i],
                                          solve_ivp_kwargs=dict(rtol=1e-10, atol=1e-12))  # fmt: skip
        finals.append(r.outputs[:4, -1])
    pc_each = (time.perf_counter() - t0) / args.sample
    pc_total = pc_each * args.runs
    diff = float(np.max(np.abs(np.array(finals) - res.z[idx, -1, :])))

    steps = int(res.steps.sum())
    print(f"{args.runs} runs of 10 s, LQR from random theta0 in +-0.5 rad, nonlinear plant, rtol 1e-10")
    print(f"invpend batch ({max(timings)} threads):  {wall:8.2f} s wall")
    print(
        f"python-control, looped:  {pc_each:8.3f} s per run, timed on {args.sample} runs and scaled: "
        f"{pc_total:8.0f} s for all"
    )
    print(f"ratio: {pc_total / wall:.0f}x  (target >= 1000x: {'met' if pc_total / wall >= 1000 else 'NOT met'})")
    print(f"largest final-state difference on the sampled runs: {diff:.2e} (target <= 1e-6)")
    print(
        f"throughput: {args.runs * 10.0 / wall:,.0f} simulated run-seconds per wall second, "
        f"{steps / wall:,.0f} integration steps per second ({steps / args.runs:.0f} steps per run)"
    )
    print(
        "threads:",
        ", ".join(f"{k}: {v:.2f} s" for k, v in sorted(timings.items())),
        f"-> speed-up {timings[1] / wall:.2f}x on {max(timings)} threads",
    )
    gflops = FLOPS_PER_STEP * steps / wall / 1e9
    cores = numba.config.NUMBA_NUM_THREADS
    peak = cores * 2.6 * 32  # GFLOP/s: 2.6 GHz, AVX-512 with two FMA units = 32 double flops per cycle per core
    print(
        f"floating-point work: ~{FLOPS_PER_STEP} flops per step -> {gflops:.2f} GFLOP/s achieved, "
        f"{100 * gflops / peak:.1f} % of this machine's {peak:.0f} GFLOP/s double-precision peak "
        f"({cores} cores x 2.6 GHz x 32); the runs are scalar and their steps sequential (latency-bound: "
        "sin, cos and divisions), so a SIMD lockstep across runs is the way to more"
    )


if __name__ == "__main__":
    main()
