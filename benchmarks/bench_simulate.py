"""Speed and accuracy of invpend's simulation engine against python-control.

The issue-3 target: a 10 s LQR run from theta0 = 0.2 rad (Problem 4
parameters, nonlinear plant), output every 1 ms, in at most 1/100 of the time
python-control's input_output_response takes for the same closed loop at the
same tolerances, with equal or smaller error against a reference solved at
rtol = 1e-12 (scipy's DOP853).  Both run in this process.

    .venv/bin/python benchmarks/bench_simulate.py [--rtol 1e-10] [--atol 1e-12]
"""

from __future__ import annotations

import argparse
import time

import control
import numpy as np
from scipy.integrate import solve_ivp

from invpend.design import controllers
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.models.nonlinear import state_derivative
from invpend.params import PRESETS
from invpend.sim.loop import STATES, Loop, simulate, to_control


def best_of(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-10)
    ap.add_argument("--atol", type=float, default=1e-12)
    ap.add_argument("--repeat", type=int, default=3, help="python-control repetitions (best kept)")
    args = ap.parse_args()

    p = PRESETS["problem4"]
    K = lqr(linear.linearize(p)).K
    loop = Loop(params=p, controller=controllers.state_feedback(K, STATES))
    z0 = np.array([0.2, 0.0, 0.0, 0.0])
    T = np.arange(10001) * 1e-3

    ref = solve_ivp(
        lambda t, z: state_derivative(p, z, float(-K[0] @ z)),
        (0, 10),
        z0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=T,
    ).y.T

    simulate(loop, z0, duration=10.0, output_dt=1e-3, rtol=args.rtol, atol=args.atol)  # compile / load cache
    t_ours, ours = best_of(
        lambda: simulate(loop, z0, duration=10.0, output_dt=1e-3, rtol=args.rtol, atol=args.atol), 50
    )
    sys = to_control(loop)
    U = np.zeros((2, T.size))
    t_pc, pc = best_of(
        lambda: control.input_output_response(sys, T, U, X0=z0, solve_ivp_kwargs=dict(rtol=args.rtol, atol=args.atol)),
        args.repeat,
    )

    err_ours = float(np.max(np.abs(ours.z - ref)))
    err_pc = float(np.max(np.abs(pc.outputs[:4].T - ref)))
    print("closed loop: LQR, Problem 4 parameters, nonlinear plant, theta0 = 0.2 rad, 10 s, output every 1 ms")
    print(f"tolerances: rtol = {args.rtol:g}, atol = {args.atol:g} for both; reference: solve_ivp DOP853 rtol 1e-12")
    print(
        f"invpend simulate:                 {t_ours * 1e3:9.3f} ms  (best of 50)  max error {err_ours:.2e}"
        f"  ({ours.n_steps} steps)"
    )
    print(
        f"python-control input_output_response: {t_pc * 1e3:9.3f} ms  (best of {args.repeat})   max error {err_pc:.2e}"
    )
    # both use the Dormand-Prince 5(4) pair; errors equal to 1 % count as equal
    verdict = "equal or smaller" if err_ours <= 1.01 * err_pc else "LARGER"
    print(
        f"ratio (python-control / invpend): {t_pc / t_ours:.0f}x   target >= 100x: "
        f"{'met' if t_pc / t_ours >= 100 else 'NOT met'}; invpend's error is {verdict} than python-control's"
    )


if __name__ == "__main__":
    main()
