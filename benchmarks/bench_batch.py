"""Batch speed against looping the fastest python-control form (issue 12, goal 2).

10,000 closed-loop runs of 10 s (LQR, Problem 4 parameters, nonlinear plant,
random theta0 in +-0.5 rad, 101 outputs each, rtol 1e-10, atol 1e-12):
invpend's batch engine (SIMD lockstep across lanes, threads) against a
python-control ``nlsys`` of the same loop written directly (the LQR inside
its update function, a plain-Python right-hand side) looped over the runs,
and, as a slower second row, ``to_control``'s interconnected system.  Looping
python-control over all 10,000 runs would take many minutes, so a sample of
runs is timed and the total scaled (said in the output).

Also: agreement of the batch with the single-run engine and with
python-control on sampled runs, the scaling from 1 to 2 threads, and the
fraction of a ceiling measured here: the throughput of the batch's own
vectorised right-hand side alone (a Dormand-Prince step needs six of them),
so 100 % would be a step that costs nothing but its right-hand sides.

The machine may be shared: the batch (on 1 and on all threads) and the sampled
python-control runs are timed in interleaved rounds (``--rounds``), each keeping
its best, so that the ratio compares them under the same load.

    .venv/bin/python benchmarks/bench_batch.py [--runs 10000] [--sample 10] [--rounds 3]
"""

from __future__ import annotations

import argparse
import math
import time

import control
import numba
import numpy as np
from bench_simulate import best_of, plain_rhs
from numba import njit

from invpend._compat.numba_internals import NO_REFCOUNT
from invpend.design import controllers
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.params import PRESETS
from invpend.sim import batch, engine, lanes
from invpend.sim.blocks import Loop
from invpend.sim.loop import simulate, to_control
from invpend.sim.settings import STATES


# compiled as the engine's kernels are: without reference counting
@njit(cache=False, error_model="numpy", **NO_REFCOUNT)
def _rhs_throughput(Y, OUT, P, S, u, sn, cs, reps):
    L = Y.shape[1]  # a run-time lane count, as the engine's kernels have it
    for _ in range(reps):
        lanes._lanes_rhs(Y, OUT, P, S, True, np.inf, 0.0, u, sn, cs, L)
        for lane in range(L):  # feed the result back so nothing is hoisted
            Y[0, lane] += 1e-9 * OUT[1, lane]
    return OUT[1, 0]


def rhs_ceiling(p, K, libm: bool = False) -> float:
    """Seconds per lane right-hand side of the batch engine, best of 5 (one thread, the
    engine's lane count); ``libm``: with numpy's sin and cos in place of the vectorisable
    ``sincos`` (one lane beyond ``SINCOS_RANGE`` makes every lane take them: the hand-written
    replacement's benefit, benchmarks/README.md "Hand-written replacements")."""
    L = engine.LANES
    rng = np.random.default_rng(0)
    Y = np.vstack([rng.uniform(-0.5, 0.5, L), rng.uniform(-1, 1, L), rng.uniform(-0.1, 0.1, L), np.zeros(L)])
    if libm:
        Y[0, 0] = 2 * engine.SINCOS_RANGE
    P = np.tile(np.array([p.M, p.m, p.b, p.l, p.I, p.g, p.c])[:, None], (1, L))
    S = np.zeros((1, 5, L))
    S[0, :4, :] = -K[0][:, None]
    work = [np.zeros(L) for _ in range(3)]
    out = np.zeros((4, L))
    _rhs_throughput(Y, out, P, S, *work, 10)
    reps = 3_200_000 // L
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        _rhs_throughput(Y, out, P, S, *work, reps)
        best = min(best, time.perf_counter() - t0)
    return best / (reps * L)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--sample", type=int, default=10, help="python-control runs actually timed (direct nlsys)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds; each side keeps its best")
    args = ap.parse_args()
    p = PRESETS["problem4"]
    K = lqr(linear.linearize(p)).K
    ctrl = controllers.state_feedback(K, STATES)
    loop = Loop(params=p, controller=ctrl)
    rng = np.random.default_rng(1)
    z0 = np.zeros((args.runs, 4))
    z0[:, 0] = rng.uniform(-0.5, 0.5, args.runs)
    T = np.linspace(0, 10, 101)
    kw = dict(rtol=1e-10, atol=1e-12)

    batch.simulate_many(ctrl, z0[:4], params=p, duration=10.0)  # compile / load the cache
    f = plain_rhs(p, K)
    direct = control.nlsys(
        lambda t, x, u, params: f(t, x), None, inputs=0, states=list(STATES), outputs=list(STATES), name="lqr_loop"
    )
    inter = to_control(loop)
    idx = rng.choice(args.runs, size=args.sample, replace=False)
    # interleaved rounds (batch on 1 thread, on all threads, then each sampled python-control run), so that
    # both sides meet the same load; each keeps its best round
    all_threads = numba.config.NUMBA_NUM_THREADS
    timings = {1: math.inf, all_threads: math.inf}
    each_best = np.full(args.sample, math.inf)
    cpu_1 = math.inf
    finals = [None] * args.sample
    for _ in range(args.rounds):
        for threads in timings:
            numba.set_num_threads(threads)
            c0 = time.process_time()
            t, res = best_of(lambda: batch.simulate_many(ctrl, z0, params=p, duration=10.0), 1)
            timings[threads] = min(timings[threads], t)
            if threads == 1:  # CPU time: what the load disturbs least
                cpu_1 = min(cpu_1, time.process_time() - c0)
        for k, i in enumerate(idx):
            t, r = best_of(lambda i=i: control.input_output_response(direct, T, 0, X0=z0[i], solve_ivp_kwargs=kw), 1)
            each_best[k] = min(each_best[k], t)
            finals[k] = r.states[:, -1]
    threads = all_threads
    wall = timings[threads]
    direct_each = float(each_best.mean())
    n_inter = max(2, args.sample // 4)
    t0 = time.perf_counter()
    for i in idx[:n_inter]:
        control.input_output_response(inter, T, np.zeros((2, T.size)), X0=z0[i], solve_ivp_kwargs=kw)
    inter_each = (time.perf_counter() - t0) / n_inter
    diff_pc = float(np.max(np.abs(np.array(finals) - res.z[idx, -1, :])))
    diff_single = max(
        float(np.max(np.abs(simulate(loop, z0[i], duration=10.0, output_dt=0.1).z - res.z[i]))) for i in idx
    )

    steps = int(res.steps.sum())
    t_rhs = rhs_ceiling(p, K)
    t_rhs_libm = rhs_ceiling(p, K, libm=True)
    ceiling = threads / (6 * t_rhs)  # steps per second if a step cost only its six right-hand sides
    print(f"{args.runs} runs of 10 s, LQR from random theta0 in +-0.5 rad, nonlinear plant, 101 outputs, rtol 1e-10")
    print(f"best of {args.rounds} interleaved rounds (batch and each sampled python-control run)")
    print(f"invpend batch, SIMD lockstep ({engine.LANES} lanes a thread, {threads} threads): {wall:8.3f} s wall")
    for name, each, n in (("python-control nlsys, direct", direct_each, args.sample),
                          ("python-control to_control interconnect", inter_each, n_inter)):  # fmt: skip
        print(
            f"{name + ', looped:':45s} {each * 1e3:8.1f} ms a run (timed on {n} runs), "
            f"{each * args.runs:8.0f} s for all: invpend is {each * args.runs / wall:,.0f}x"
        )
    ratio = direct_each * args.runs / wall
    print(f"goal >= 2000x the looped direct nlsys: {ratio:,.0f}x {'met' if ratio >= 2000 else 'NOT met'}")
    print(f"largest difference on the sampled runs: batch vs single-run engine {diff_single:.1e} (all outputs), "
          f"batch vs python-control {diff_pc:.1e} (final states)")  # fmt: skip
    print(
        f"throughput: {args.runs * 10.0 / wall:,.0f} simulated run-seconds per wall second, "
        f"{steps / wall:,.0f} integration steps per second ({steps / args.runs:.0f} steps per run)"
    )
    print(
        "threads:",
        ", ".join(f"{k}: {v:.3f} s" for k, v in sorted(timings.items())),
        f"-> speed-up {timings[1] / wall:.2f}x on {threads} threads",
    )
    print(f"one thread: {cpu_1 * 1e9 / steps:.0f} ns of CPU time a lane-step (accepted steps; rejected ones included)")
    print(
        f"the lane right-hand side with numpy's sin and cos in place of sincos: {t_rhs_libm * 1e9:.1f} ns "
        f"(+{6 * (t_rhs_libm - t_rhs) * 1e9:.0f} ns a lane-step of six)"
    )
    print(
        f"ceiling measured here: the lanes' right-hand side alone takes {t_rhs * 1e9:.1f} ns per run "
        f"(one thread), so {threads} threads could take at most {ceiling:,.0f} steps per second; "
        f"achieved {steps / wall:,.0f} = {100 * steps / wall / ceiling:.0f} % of it"
    )


if __name__ == "__main__":
    main()
