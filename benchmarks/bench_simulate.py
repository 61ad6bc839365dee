"""Speed and accuracy of invpend's single-run engine against the fastest forms of
the other tools (issue 12, goal 1).

The closed loop: a 10 s LQR catch from theta0 = 0.2 rad (Problem 4
parameters, nonlinear plant), output every 1 ms (10,001 rows).  Competitors,
all in this process, each with a plain-Python right-hand side (math.sin/cos on
floats, the LQR inside it; checked against invpend's one dynamics function):

* scipy ``odeint`` (LSODA), ``solve_ivp`` RK45 and DOP853, at rtol 1e-10, atol 1e-12;
* a python-control ``nlsys`` of the closed loop written directly (one system,
  the LQR inside its update function), ``input_output_response`` at the same
  tolerances (``solve_ivp_kwargs``);
* the same loop through ``invpend.sim.loop.to_control`` (an interconnection of
  plant, controller and actuator blocks): a slower second row.

It also prints where invpend's time goes: the compiled run with all 10,001 output
rows, the same with two rows (the integration alone) and the Python around it.

Errors are the largest state deviation from a reference solved by DOP853 at
rtol 1e-13, atol 1e-15.  Times are best-of-N wall times; the machine may be
shared, so the ratios (measured in one process, interleaved) are the figures
to quote.

    .venv/bin/python benchmarks/bench_simulate.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import math
import time

import control
import numpy as np
from scipy.integrate import odeint, solve_ivp

from invpend.design import controllers
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.models.nonlinear import state_derivative
from invpend.params import PRESETS
from invpend.sim import engine
from invpend.sim.blocks import Loop
from invpend.sim.loop import _engine_args, simulate, to_control
from invpend.sim.settings import STATES
from invpend.sim.trajectory import _initial

RTOL, ATOL = 1e-10, 1e-12


def plain_rhs(p, K):
    """The closed loop as a user of scipy writes it: floats and math, no numpy in the loop."""
    M, m, b, l, I, g, c = p.M, p.m, p.b, p.l, p.I, p.g, p.c
    k0, k1, k2, k3 = (float(v) for v in K[0])
    J = I + m * l * l
    ml = m * l

    def f(t, z):
        th, thd, x, xd = z
        F = -(k0 * th + k1 * thd + k2 * x + k3 * xd)
        s, co = math.sin(th), math.cos(th)
        torque = ml * g * s - c * thd
        fc = F - b * xd + ml * s * thd * thd
        det = (M + m) * J - ml * co * ml * co
        return [thd, ((M + m) * torque - ml * co * fc) / det, xd, (J * fc - ml * co * torque) / det]

    return f


def best_of(fn, n):
    best, out = math.inf, None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the best of all is kept")
    args = ap.parse_args()

    p = PRESETS["problem4"]
    K = lqr(linear.linearize(p)).K
    loop = Loop(params=p, controller=controllers.state_feedback(K, STATES))
    z0 = np.array([0.2, 0.0, 0.0, 0.0])
    T = np.arange(10001) * 1e-3
    f = plain_rhs(p, K)
    zt = np.array([0.3, -0.2, 0.1, 0.4])
    assert np.allclose(f(0, zt), state_derivative(p, zt, float(-K[0] @ zt)), rtol=1e-13, atol=1e-13)
    ref = solve_ivp(f, (0, 10), z0, method="DOP853", rtol=1e-13, atol=1e-15, t_eval=T).y.T

    direct = control.nlsys(
        lambda t, x, u, params: f(t, x), None, inputs=0, states=list(STATES), outputs=list(STATES), name="lqr_loop"
    )
    inter = to_control(loop)
    kw = dict(rtol=RTOL, atol=ATOL)
    runs = {
        "invpend simulate": (lambda: simulate(loop, z0, duration=10.0, output_dt=1e-3).z, 20),
        "scipy odeint (LSODA), plain rhs": (lambda: odeint(f, z0, T, tfirst=True, **kw), 5),
        "scipy solve_ivp RK45, plain rhs": (lambda: solve_ivp(f, (0, 10), z0, t_eval=T, **kw).y.T, 2),
        "scipy solve_ivp DOP853, plain rhs": (lambda: solve_ivp(f, (0, 10), z0, "DOP853", t_eval=T, **kw).y.T, 2),
        "python-control nlsys, direct": (
            lambda: control.input_output_response(direct, T, 0, X0=z0, solve_ivp_kwargs=kw).states.T,
            1,
        ),
        "python-control to_control interconnect": (
            lambda: (
                control.input_output_response(inter, T, np.zeros((2, T.size)), X0=z0, solve_ivp_kwargs=kw).outputs[:4].T
            ),
            1,
        ),
    }
    simulate(loop, z0, duration=10.0, output_dt=1e-3)  # compile / load numba's cache
    best = {k: math.inf for k in runs}
    err = {}
    for _ in range(args.rounds):
        for name, (fn, n) in runs.items():
            t, out = best_of(fn, n)
            best[name] = min(best[name], t)
            err[name] = float(np.max(np.abs(np.asarray(out) - ref)))
    ours = best["invpend simulate"]
    print("closed loop: LQR, Problem 4, nonlinear, theta0 = 0.2 rad, 10 s, output every 1 ms (10,001 rows)")
    print(f"tolerances rtol {RTOL:g}, atol {ATOL:g} for all; error: max |z - z_ref|, reference DOP853 rtol 1e-13")
    print(f"best of {args.rounds} interleaved rounds\n")
    print(f"{'':42s} {'wall [ms]':>10s} {'max error':>10s} {'invpend is':>11s}")
    for name in runs:
        ratio = best[name] / ours
        print(f"{name:42s} {best[name] * 1e3:10.3f} {err[name]:10.1e} {ratio:10.1f}x")

    # where invpend's time goes: the compiled run with every output row, with two rows (integration only),
    # and the Python around it (checks, the engine's bundles, the Trajectory)
    def core(dt):
        bundles = _engine_args(loop, _initial(z0), 10.0, dt, RTOL, ATOL, math.inf)
        return lambda: engine.simulate_core(*bundles)

    full, two = core(1e-3), core(10.0)
    two()
    t_full = t_two = math.inf
    for _ in range(args.rounds):
        t_full = min(t_full, best_of(full, 20)[0])
        t_two = min(t_two, best_of(two, 20)[0])
    n_steps = int(full()[7])
    print(
        f"\nwhere invpend's {ours * 1e3:.3f} ms go: integration {t_two * 1e3:.3f} ms ({n_steps} steps, "
        f"{t_two / n_steps * 1e9:.0f} ns a step), 10,001 output rows {(t_full - t_two) * 1e3:.3f} ms "
        f"({(t_full - t_two) / 10001 * 1e9:.1f} ns a row), Python set-up and result {(ours - t_full) * 1e3:.3f} ms\n"
    )
    for name, target in (("python-control nlsys, direct", 500), ("scipy odeint (LSODA), plain rhs", 5)):
        ratio = best[name] / ours
        same = err["invpend simulate"] <= 1.01 * err[name]
        print(
            f"goal: >= {target}x {name}: {ratio:.0f}x {'met' if ratio >= target else 'NOT met'}; "
            f"invpend's error {'equal or smaller' if same else 'LARGER'}"
        )


if __name__ == "__main__":
    main()
