"""Speed of invpend identify against the same fit with scipy's integrators as the simulator.

The issue-16 target: a 4-parameter fit (M, b, l, I; m and c fixed at the true
values, g known, the initial state of each experiment fitted too) of the two
shipped 20-s experiments at 100 Hz (src/invpend/data/experiments) in under 2 s.
The competitors run the same least-squares problem (same residuals, weights,
start, bounds and solver, scipy least_squares 'trf') with the plant simulated
by the fastest thing a scipy user writes: one solve_ivp (RK45) or one odeint
(LSODA) call per experiment over the whole record, a plain right-hand side with
the input held by index lookup, outputs at the data's own stamps, and
least_squares' own 2-point Jacobian.  All in this process, same tolerances
(rtol 1e-8, atol 1e-10).  Printed: time, the ratio, the estimates and each
simulator's error against a reference (invpend's, rtol 1e-12, which
tests/test_identify.py checks against interval-by-interval DOP853).

    .venv/bin/python benchmarks/bench_identify.py [--repeat 3] [--skip-odeint] [--estimate]

``--estimate`` does not run the competitors' whole fits (minutes each on a
loaded machine): it times one residual evaluation of each (one simulation per
experiment) and prints the fit time that the same number of evaluations as
invpend's fit would take, 2-point Jacobian included, marked as an estimate.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
from scipy import integrate, optimize

import invpend
from invpend.identify import data, fit
from invpend.models.nonlinear import accelerations_core
from invpend.params import Params
from invpend.sim.series import simulate_series

HERE = Path(invpend.__file__).parent / "data" / "experiments"
TRUTH = Params(M=1.05, m=0.23, b=5.4, l=0.33, I=0.0079, g=9.8, c=0.0015)  # make.py's TRUTH
START = TRUTH.replace(M=1.42, b=3.0, l=0.25, I=0.005)
FIT = ("M", "b", "l", "I")
RTOL, ATOL = fit.RTOL, fit.ATOL


def ours(exps):
    return fit.identify(exps, fit=FIT, params=START, holdout=0.0)


def _rhs_factory(t, u, p):
    M, m, b, l, I, g, c = p  # noqa: E741

    def rhs(tt, z):
        k = min(max(np.searchsorted(t, tt, side="right") - 1, 0), len(t) - 2)
        thdd, xdd = accelerations_core(M, m, b, l, I, g, c, z[0], z[1], z[3], u[k], True)
        return [z[1], thdd, z[3], xdd]

    return rhs


def simulate_scipy(kind, e, p, z0):
    rhs = _rhs_factory(e.t, e.u, p)
    if kind == "solve_ivp":
        sol = integrate.solve_ivp(rhs, (e.t[0], e.t[-1]), z0, t_eval=e.t, rtol=RTOL, atol=ATOL)
        return sol.y.T if sol.success else np.full((e.n, 4), np.nan)
    return integrate.odeint(rhs, z0, e.t, rtol=RTOL, atol=ATOL, tfirst=True)


def competitor(kind, exps, *, time_one_evaluation=False):
    """The same problem as invpend's: scaled unknowns, pass-1 weights 1/std, pass-2 1/RMS.
    With ``time_one_evaluation`` returns the time [s] of one residual evaluation instead."""
    names = FIT
    v0 = START.as_dict()
    scale = np.array([v0[k] for k in names])
    z_data = [e.initial_state() for e in exps]
    x0 = np.concatenate([np.ones(len(names))] + [z / fit.STATE_SCALE for z in z_data])
    lo = np.r_[np.full(len(names), 1e-6), np.full(4 * len(exps), -np.inf)]
    hi = np.r_[np.full(len(names), fit.MAX_FACTOR), np.full(4 * len(exps), np.inf)]
    w = [np.array([1 / np.std(e.theta), 1 / np.std(e.x)]) for e in exps]

    def residuals(xi):
        v = dict(v0) | {k: xi[j] * scale[j] for j, k in enumerate(names)}
        p = [v[k] for k in ("M", "m", "b", "l", "I", "g", "c")]
        out = []
        for i, e in enumerate(exps):
            z0 = xi[len(names) + 4 * i : len(names) + 4 * i + 4] * fit.STATE_SCALE
            Z = simulate_scipy(kind, e, p, z0)
            out.append(((Z[:, (0, 2)] - e.outputs()) * w[i]).T.ravel())
        r = np.concatenate(out)
        return np.where(np.isfinite(r), r, 1e6)

    if time_one_evaluation:
        t0 = time.perf_counter()
        residuals(x0)
        return time.perf_counter() - t0
    xi = x0
    for tol in (1e-5, 1e-8):
        xi = optimize.least_squares(residuals, xi, bounds=(lo, hi), method="trf", xtol=tol, ftol=tol).x
        r = residuals(xi)
        for i, e in enumerate(exps):
            seg = r[2 * sum(x.n for x in exps[:i]) : 2 * sum(x.n for x in exps[: i + 1])].reshape(2, e.n)
            w[i] = w[i] / np.sqrt(np.mean(seg**2, axis=1))
    return {k: xi[j] * scale[j] for j, k in enumerate(names)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-odeint", action="store_true")
    ap.add_argument("--estimate", action="store_true", help="estimate the competitors' fit time, see above")
    a = ap.parse_args()
    exps = data.read_all([HERE / "chirp.csv", HERE / "decay.csv"])
    ours(exps)  # compile / load the numba cache outside the timing
    times, cpu = [], []
    for _ in range(a.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        r = ours(exps)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    t_ours = min(times)
    print(f"machine load (1 min): {__import__('os').getloadavg()[0]:.1f} on {__import__('os').cpu_count()} cores")
    print(
        f"invpend identify (4 parameters + 8 initial states, 2 x 2001 samples): best of {a.repeat} {t_ours:.3f} s"
        f"  ({'meets' if t_ours < 2 else 'MISSES'} the 2 s target); CPU time of all threads {min(cpu):.3f} s"
    )
    # simulation accuracy at the fit's tolerances, against a tight reference
    p = [getattr(TRUTH, k) for k in ("M", "m", "b", "l", "I", "g", "c")]
    e = exps[0]
    z0 = np.array([math.pi, 0, 0, 0])
    ref = simulate_series(e.t, e.u, z0, TRUTH, rtol=1e-12, atol=1e-14)
    err = {"invpend": np.abs(simulate_series(e.t, e.u, z0, TRUTH, rtol=RTOL, atol=ATOL) - ref).max()}
    kinds = ["solve_ivp"] + ([] if a.skip_odeint else ["odeint"])
    for kind in kinds:
        err[kind] = np.abs(simulate_scipy(kind, e, p, z0) - ref).max()
    rows = [("invpend", t_ours, r.estimates)]
    n_unknowns = len(FIT) + 4 * len(exps)
    for kind in kinds:
        if a.estimate:
            t_eval = min(competitor(kind, exps, time_one_evaluation=True) for _ in range(2))
            # invpend's evaluations: residuals r.nfev, Jacobians ~ r.nfev, each a 2-point Jacobian of n_unknowns
            t_fit = t_eval * r.nfev * (1 + n_unknowns)
            print(
                f"scipy {kind}: one residual evaluation {t_eval:.3f} s; ESTIMATED fit time for {r.nfev} evaluations"
                f" and as many {n_unknowns}-column 2-point Jacobians: {t_fit:.1f} s"
            )
            rows.append((f"scipy {kind} (est.)", t_fit, {k: math.nan for k in FIT}))
            continue
        t0 = time.perf_counter()
        est = competitor(kind, exps)
        rows.append((f"scipy {kind}", time.perf_counter() - t0, est))
    print(f"{'simulator':<16} {'fit time [s]':>12} {'ratio':>8} {'sim. error':>11}  estimates")
    for name, t, est in rows:
        key = name.split()[1] if name.startswith("scipy") else name
        print(
            f"{name:<16} {t:12.3f} {t / t_ours:8.1f} {err[key]:11.2e}  " + ", ".join(f"{k}={est[k]:.6g}" for k in FIT)
        )
    print("truth: " + ", ".join(f"{k}={getattr(TRUTH, k):g}" for k in FIT))


if __name__ == "__main__":
    main()
