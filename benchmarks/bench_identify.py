"""Speed of invpend identify against the same fit with scipy solve_ivp as the simulator.

The issue-16 target: a 4-parameter fit (M, b, l, I; m and c fixed at the true
values, g known, the initial state of each experiment fitted too: 12 unknowns)
of the two shipped 20-s experiments at 100 Hz (src/invpend/data/experiments)
in under 2 s.

The competitor runs the same least-squares problem (same residuals, weights,
start, bounds and solver: scipy least_squares 'trf' with its own 2-point
Jacobian) with the plant simulated by scipy's ``solve_ivp`` (RK45, rtol 1e-8,
atol 1e-10 as invpend's) with a plain right-hand side, in one of the two forms
a scipy user writes for a held (zero-order-hold) input:

* ``whole``: one solve_ivp call over the record, the input looked up with
  ``np.searchsorted`` inside the right-hand side, outputs at the data's stamps;
* ``segments``: one solve_ivp call per sample interval with the input constant.

Both forms' cost per residual evaluation (both experiments) is measured over
``--evals`` evaluations, with their right-hand-side counts; the faster one runs
the whole fit (``--budget`` seconds at most).  If it finishes, the headline is
the measured ratio of the two fits; if not, the script says so and prints the
ratio both ways: per residual evaluation (measured), and per fit (the measured
cost per evaluation times the evaluations the same iterations need with a
2-point Jacobian: nfev + njev x 12, from invpend's own fit).

``--threads`` times invpend's fit on one thread and on numba's threads,
interleaved with a single-threaded pure-Python control task of about the same
CPU time: on a loaded machine the control's wall/CPU ratio is the load's share,
what the fit shows beyond it is the fit's own (thread waits).

    .venv/bin/python benchmarks/bench_identify.py [--repeat 5] [--evals 3] [--budget 600] [--threads]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np
from scipy import integrate, optimize

import invpend
from invpend.identify import data, fit
from invpend.models.nonlinear import accelerations_core
from invpend.params import Params
from invpend.sim import series
from invpend.sim.series import simulate_series

HERE = Path(invpend.__file__).parent / "data" / "experiments"
TRUTH = Params(M=1.05, m=0.23, b=5.4, l=0.33, I=0.0079, g=9.8, c=0.0015)  # make.py's TRUTH
START = TRUTH.replace(M=1.42, b=3.0, l=0.25, I=0.005)
FIT = ("M", "b", "l", "I")
RTOL, ATOL = fit.RTOL, fit.ATOL
ORDER = ("M", "m", "b", "l", "I", "g", "c")


def ours(exps):
    return fit.identify(exps, fit=FIT, params=START, holdout=0.0)


def _timed(f, *args):
    t0, c0 = time.perf_counter(), time.process_time()
    out = f(*args)
    return out, time.perf_counter() - t0, time.process_time() - c0


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


# ---------------------------------------------------------------- the competitor's simulators
class Counter:
    rhs = 0


def simulate_whole(e, p, z0):
    """One solve_ivp over the record; the held input by np.searchsorted in the right-hand side."""
    t, u = e.t, e.u
    M, m, b, l, I, g, c = p  # noqa: E741

    def rhs(tt, z):
        k = min(max(np.searchsorted(t, tt, side="right") - 1, 0), len(t) - 2)
        thdd, xdd = accelerations_core(M, m, b, l, I, g, c, z[0], z[1], z[3], u[k], True)
        return [z[1], thdd, z[3], xdd]

    sol = integrate.solve_ivp(rhs, (t[0], t[-1]), z0, t_eval=t, rtol=RTOL, atol=ATOL)
    Counter.rhs += sol.nfev
    return sol.y.T if sol.success else np.full((e.n, 4), np.nan)


def simulate_segments(e, p, z0):
    """One solve_ivp per sample interval, the input constant on it."""
    t, u = e.t, e.u
    M, m, b, l, I, g, c = p  # noqa: E741
    out = np.empty((e.n, 4))
    out[0] = z0
    for k in range(e.n - 1):
        uk = u[k]

        def rhs(tt, z, uk=uk):
            thdd, xdd = accelerations_core(M, m, b, l, I, g, c, z[0], z[1], z[3], uk, True)
            return [z[1], thdd, z[3], xdd]

        sol = integrate.solve_ivp(rhs, (t[k], t[k + 1]), out[k], rtol=RTOL, atol=ATOL)
        Counter.rhs += sol.nfev
        if not sol.success:
            out[k + 1 :] = np.nan
            break
        out[k + 1] = sol.y[:, -1]
    return out


SIMULATORS = {"whole": simulate_whole, "segments": simulate_segments}


class OutOfTime(Exception):
    pass


class Competitor:
    """invpend's least-squares problem with a scipy simulator: scaled unknowns, pass-1 weights
    1/std, pass-2 weights 1/RMS, least_squares' own 2-point Jacobian."""

    def __init__(self, form, exps, deadline=math.inf):
        self.sim, self.exps, self.deadline = SIMULATORS[form], exps, deadline
        self.v0 = START.as_dict()
        self.scale = np.array([self.v0[k] for k in FIT])
        self.w = [np.array([1 / np.std(e.theta), 1 / np.std(e.x)]) for e in exps]
        self.evaluations = 0

    def x0(self):
        return np.concatenate([np.ones(len(FIT))] + [e.initial_state() / fit.STATE_SCALE for e in self.exps])

    def residuals(self, xi):
        if time.perf_counter() > self.deadline:
            raise OutOfTime
        self.evaluations += 1
        v = self.v0 | {k: xi[j] * self.scale[j] for j, k in enumerate(FIT)}
        p = [v[k] for k in ORDER]
        out = []
        for i, e in enumerate(self.exps):
            z0 = xi[len(FIT) + 4 * i : len(FIT) + 4 * i + 4] * fit.STATE_SCALE
            Z = self.sim(e, p, z0)
            out.append(((Z[:, (0, 2)] - e.outputs()) * self.w[i]).T.ravel())
        r = np.concatenate(out)
        return np.where(np.isfinite(r), r, 1e6)

    def fit(self):
        k = len(FIT) + 4 * len(self.exps)
        lo = np.r_[np.full(len(FIT), 1e-6), np.full(k - len(FIT), -np.inf)]
        hi = np.r_[np.full(len(FIT), fit.MAX_FACTOR), np.full(k - len(FIT), np.inf)]
        xi = self.x0()
        for tol in (1e-5, 1e-8):
            xi = optimize.least_squares(self.residuals, xi, bounds=(lo, hi), method="trf", xtol=tol, ftol=tol).x
            r = self.residuals(xi)
            for i, e in enumerate(self.exps):
                seg = r[2 * sum(x.n for x in self.exps[:i]) : 2 * sum(x.n for x in self.exps[: i + 1])].reshape(2, e.n)
                self.w[i] = self.w[i] / np.sqrt(np.mean(seg**2, axis=1))
        return {k: xi[j] * self.scale[j] for j, k in enumerate(FIT)}


# ---------------------------------------------------------------- parts
def control_task():
    """Single-threaded pure-Python work (~0.25 s of CPU): its wall/CPU ratio is the machine's load."""
    s = 0.0
    for i in range(6_000_000):
        s += i * 1e-9
    return s


def threads_study(exps, repeat):
    print(f"\n-- numba threads under load ({_load()}), interleaved, {repeat} rounds --")
    policies = {"one thread": 0.0, "numba's threads": math.inf, "automatic (series.parallel_pays)": None}
    saved = series.PARALLEL_MAX_LOAD
    rows = {k: [] for k in policies}
    try:
        for _ in range(repeat):
            for name, limit in policies.items():
                series.PARALLEL_MAX_LOAD = saved if limit is None else limit
                _, w, c = _timed(ours, exps)
                _, w2, c2 = _timed(control_task)
                rows[name].append((w, c, w2 / c2))
    finally:
        series.PARALLEL_MAX_LOAD = saved
    for name, v in rows.items():
        v = np.array(v)
        print(
            f"{name:<34} wall best {v[:, 0].min():.2f} s, median {np.median(v[:, 0]):.2f} s; CPU median "
            f"{np.median(v[:, 1]):.2f} s; wall/CPU median {np.median(v[:, 0] / v[:, 1]):.2f} "
            f"(the control task's beside it: {np.median(v[:, 2]):.2f})"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="best of this many invpend fits")
    ap.add_argument("--evals", type=int, default=3, help="residual evaluations timed per scipy form")
    ap.add_argument("--budget", type=float, default=600.0, help="wall seconds the competitor's fit may take")
    ap.add_argument("--threads", action="store_true", help="also: one thread vs numba's threads, see above")
    a = ap.parse_args()
    print("shared machine: ~7 helpers run beside this; times are best-of-N, ratios measured in this process")
    exps = data.read_all([HERE / "chirp.csv", HERE / "decay.csv"])
    ours(exps)  # compile / load the numba cache outside the timing
    runs = [_timed(ours, exps) for _ in range(a.repeat)]
    r = runs[0][0]
    t_ours, cpu_ours = min(w for _, w, _ in runs), min(c for _, _, c in runs)
    print(f"{_load()}")
    print(
        f"invpend identify ({len(FIT)} parameters + 8 initial states, 2 x 2001 samples): best of {a.repeat} "
        f"{t_ours:.3f} s wall ({'meets' if t_ours < 2 else 'MISSES'} the 2 s target), CPU {cpu_ours:.3f} s; "
        f"{r.nfev} residual and {r.njev} Jacobian evaluations"
    )
    # one residual evaluation of invpend (the two experiments simulated once, on the calling thread)
    prob = fit._Problem(exps, FIT, fit.model.values(START, None), "inertia", False, "fit",
                        tuple(e.n for e in exps), RTOL, ATOL)  # fmt: skip
    xi = prob.x0()
    t_eval_ours = min(_timed(prob.residuals, xi)[1] for _ in range(10))
    # the simulators' accuracy at the fit's tolerances, against a tight reference
    p = [getattr(TRUTH, k) for k in ORDER]
    e = exps[0]
    z0 = np.array([math.pi, 0, 0, 0])
    ref = simulate_series(e.t, e.u, z0, TRUTH, rtol=1e-12, atol=1e-14)
    err = {"invpend": np.abs(simulate_series(e.t, e.u, z0, TRUTH, rtol=RTOL, atol=ATOL) - ref).max()}
    # the competitor's two forms: cost per residual evaluation
    per_eval, cpu_eval, rhs_per_eval = {}, {}, {}
    for form in SIMULATORS:
        err[form] = np.abs(SIMULATORS[form](e, p, z0) - ref).max()
        comp = Competitor(form, exps)
        Counter.rhs = 0
        times = [_timed(comp.residuals, comp.x0())[1:] for _ in range(a.evals)]
        per_eval[form] = min(w for w, _ in times)
        cpu_eval[form] = min(c for _, c in times)
        rhs_per_eval[form] = Counter.rhs // a.evals
        print(
            f"scipy solve_ivp, {form:<8}: one residual evaluation best of {a.evals} {per_eval[form]:.3f} s wall "
            f"(CPU {min(c for _, c in times):.3f} s), {rhs_per_eval[form]} right-hand-side calls; "
            f"error {err[form]:.1e} (invpend {err['invpend']:.1e})"
        )
    print(
        f"invpend: one residual evaluation best of 10 {t_eval_ours * 1e3:.1f} ms  ->  per evaluation scipy is "
        + ", ".join(f"{per_eval[f] / t_eval_ours:.0f}x slower ({f})" for f in SIMULATORS)
    )
    form = min(per_eval, key=per_eval.get)
    k = len(FIT) + 4 * len(exps)
    needed = r.nfev + r.njev * k  # the same iterations with a 2-point Jacobian of k columns
    projected, projected_cpu = per_eval[form] * needed, cpu_eval[form] * needed
    print(f"faster form: {form}. The fit it runs (budget {a.budget:g} s):")
    comp = Competitor(form, exps, deadline=time.perf_counter() + a.budget)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        est = comp.fit()
        t_comp, cpu_comp = time.perf_counter() - t0, time.process_time() - c0
        print(f"{'fit':<22} {'wall [s]':>9} {'CPU [s]':>8} {'ratio':>7}  estimates")
        rows = (("invpend", t_ours, cpu_ours, r.estimates), (f"scipy {form}", t_comp, cpu_comp, est))
        for name, t, c, values in rows:
            print(f"{name:<22} {t:9.2f} {c:8.2f} {t / t_ours:7.0f}  " + ", ".join(f"{q}={values[q]:.6g}" for q in FIT))
        print(
            f"HEADLINE (measured whole fits): scipy solve_ivp ({form}) {t_comp / t_ours:.0f}x invpend's wall time, "
            f"{cpu_comp / cpu_ours:.0f}x its CPU time; {comp.evaluations} residual evaluations; largest relative "
            f"difference of the estimates {max(abs(est[q] / r.estimates[q] - 1) for q in FIT):.1e}"
        )
    except OutOfTime:
        spent = time.perf_counter() - t0
        print(
            f"scipy solve_ivp ({form}) did NOT finish within {a.budget:g} s ({comp.evaluations} residual "
            f"evaluations done, {spent / comp.evaluations:.2f} s each)."
        )
        print(
            f"HEADLINE (per evaluation, measured): {per_eval[form] / t_eval_ours:.0f}x; per fit (measured cost per "
            f"evaluation x the {needed} evaluations the same {r.nfev} iterations need, {r.njev} Jacobians of {k} "
            f"columns): {projected:.0f} s wall, {projected / t_ours:.0f}x invpend's fit; in CPU time "
            f"{projected_cpu:.0f} s, {projected_cpu / cpu_ours:.0f}x invpend's {cpu_ours:.2f} s"
        )
    print("truth: " + ", ".join(f"{q}={getattr(TRUTH, q):g}" for q in FIT))
    if a.threads:
        threads_study(exps, 5)


if __name__ == "__main__":
    main()
