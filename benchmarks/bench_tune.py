"""`invpend tune tune-double-pid` against the same evaluations with a python-control `nlsys` (issue 28).

Two figures:

1. the whole command, ``invpend tune tune-double-pid`` as a user runs it (a fresh process, its
   imports, the search, the final checks, the six files): goal <= 10 s on this 2-core machine;
2. one evaluation, the tuned double PID on the sheet's 200 plant samples (5 s each, the search's
   output grid): invpend's batch engine against a python-control ``nlsys`` of the same loop written
   directly (the double PID's two integrators as states beside the plant's, a plain-Python
   right-hand side) looped over the plants, at equal accuracy: both are compared with a DOP853
   reference at rtol 1e-12 and the nlsys's tolerance is tightened until its error is no larger than
   invpend's.  python-control over all 200 plants would take minutes, so ``--sample`` of them are
   timed and scaled.  Multiplied by the evaluations the tuner made (goal >= 500x).

The machine may be shared: the one-evaluation timings take the best of ``--rounds``; CPU times
are printed beside the wall times.

    .venv/bin/python benchmarks/bench_tune.py [--sample 6] [--rounds 3]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI sets it

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def plain_rhs(p, gains, r):
    """The double-PID loop as a scipy user writes it: floats and math (u = C(s) theta + cart PID)."""
    M, m, b, l, I, g, c = p
    a, k = gains["angle"], gains["cart"]
    J = I + m * l * l
    ml = m * l

    def f(t, z):
        th, thd, x, xd, i_th, i_x = z
        F = a["kp"] * th + a["ki"] * i_th + a["kd"] * thd + k["kp"] * (r - x) + k["ki"] * i_x - k["kd"] * xd
        s, co = math.sin(th), math.cos(th)
        torque = ml * g * s - c * thd
        fc = F - b * xd + ml * s * thd * thd
        det = (M + m) * J - ml * co * ml * co
        return [thd, ((M + m) * torque - ml * co * fc) / det, xd, (J * fc - ml * co * torque) / det, th, r - x]

    return f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", type=int, default=6, help="plants python-control actually runs (of 200)")
    ap.add_argument("--rounds", type=int, default=3, help="best of this many timings of one evaluation")
    args = ap.parse_args()
    import control
    from scipy.integrate import solve_ivp

    import invpend.tune as tuning
    from invpend.tune.evaluate import Evaluator, _run_chunk
    from invpend.tune.problem import problem

    load = os.getloadavg()[0]
    if load > 1.5:
        print(f"note: load average {load:.1f}: the machine is shared, wall times are inflated (CPU times less so)")
    # 1. the command as a user runs it
    with tempfile.TemporaryDirectory() as tmp:
        exe = str(Path(sys.executable).with_name("invpend"))
        c0 = os.times()
        t0 = time.perf_counter()
        p = subprocess.run([exe, "tune", "tune-double-pid", "--out", tmp, "--json"], capture_output=True, text=True)
        wall = time.perf_counter() - t0
        c1 = os.times()
        cpu = (c1.children_user + c1.children_system) - (c0.children_user + c0.children_system)
        if p.returncode not in (0, 1):
            raise SystemExit(p.stderr)
        summary = json.loads(p.stdout)
        tuned = (Path(tmp) / "tuned.toml").read_text()
    evaluations = summary["search"]["evaluations"]
    print(f"load average {load:.1f} before; invpend tune tune-double-pid: {wall:.2f} s wall, {cpu:.2f} s CPU "
          f"(all processes), met = {summary['met']}, {evaluations} evaluations, "
          f"{summary['search']['simulations']} nonlinear runs")  # fmt: skip
    print(f"goal <= 10 s: {'met' if wall <= 10 else 'NOT met'} ({wall:.2f} s)")

    # 2. one evaluation: the tuned design on the 200 plant samples
    spec, data = tuning.load("tune-double-pid")
    pr = problem(spec, data)
    ev = Evaluator(pr)
    import tomllib

    ctrl_table = tomllib.loads(tuned)["controller"]
    from invpend.specs.base import validate
    from invpend.specs.scenario_spec import ScenarioSpec
    from invpend.app.scenarios import from_spec

    sc = from_spec(validate(ScenarioSpec, {**pr.data, "controller": ctrl_table}, top="tuned"))
    ctrl = sc.loop.controller
    runs, plants = ev.runs, pr.plants
    _run_chunk(runs, [ctrl], plants)  # load the compiled engine
    best, best_cpu = math.inf, math.inf
    for _ in range(args.rounds):
        c0, t0 = time.process_time(), time.perf_counter()
        res = runs.simulate([ctrl], plants, pr.z0)
        best, best_cpu = min(best, time.perf_counter() - t0), min(best_cpu, time.process_time() - c0)
    T = np.linspace(0.0, runs.duration, runs.n_out)
    gains = {k: {kk: float(v.get(kk, 0.0)) for kk in ("kp", "ki", "kd")} for k, v in ctrl_table.items() if k != "type"}
    rng = np.random.default_rng(0)
    idx = rng.choice(plants.shape[0], size=min(args.sample, plants.shape[0]), replace=False)
    z0 = [*pr.z0, 0.0, 0.0]
    refs = {i: solve_ivp(plain_rhs(plants[i], gains, pr.reference), (0, T[-1]), z0, method="DOP853", rtol=1e-12,
                         atol=1e-14, t_eval=T).y[:4].T for i in idx}  # fmt: skip
    ours = max(float(np.max(np.abs(res.z[i] - refs[i]))) for i in idx)
    rtol = runs.rtol
    while True:  # the nlsys at a tolerance as accurate as ours
        kw = dict(rtol=rtol, atol=rtol * 1e-2)
        times, cpus, errs = [], [], []
        for i in idx:
            f = plain_rhs(plants[i], gains, pr.reference)
            sys_ = control.nlsys(lambda t, x, u, params, f=f: f(t, x), None, inputs=0, states=6, outputs=6,
                                 name="double_pid_loop")  # fmt: skip
            t_best = c_best = math.inf
            for _ in range(max(1, args.rounds - 1)):
                c0, t0 = time.process_time(), time.perf_counter()
                r = control.input_output_response(sys_, T, 0, X0=z0, solve_ivp_kwargs=kw)
                t_best, c_best = min(t_best, time.perf_counter() - t0), min(c_best, time.process_time() - c0)
            times.append(t_best)
            cpus.append(c_best)
            errs.append(float(np.max(np.abs(r.states[:4].T - refs[i]))))
        if max(errs) <= ours or rtol < 1e-12:
            break
        rtol /= 10
    nl_one = float(np.mean(times)) * plants.shape[0]
    ratio = nl_one / best
    print(f"one evaluation = the tuned design on {plants.shape[0]} plants, {runs.duration:g} s, {runs.n_out} outputs:")
    print(f"  invpend batch engine: {best * 1e3:8.1f} ms wall ({best_cpu * 1e3:.1f} ms CPU), largest error {ours:.1e} "
          f"(rtol {runs.rtol:g})")  # fmt: skip
    print(f"  python-control nlsys direct: {np.mean(times) * 1e3:8.1f} ms a plant (timed on {idx.size}), "
          f"{nl_one:8.2f} s an evaluation, largest error {max(errs):.1e} (rtol {rtol:g})")  # fmt: skip
    cpu_ratio = float(np.mean(cpus)) * plants.shape[0] / best_cpu
    verdict = "met" if ratio >= 500 else "NOT met"
    print(f"  per evaluation: invpend is {ratio:,.0f}x in wall time; goal >= 500x: {verdict}")
    print(f"  in CPU time (what a shared machine disturbs least; invpend's on its {os.cpu_count()} threads summed): "
          f"{cpu_ratio:,.0f}x")  # fmt: skip
    took = summary["search"]["wall_time_s"]
    print(f"  times the {evaluations} evaluations the tuner used: {best * evaluations:.1f} s against "
          f"{nl_one * evaluations / 3600:.1f} h of nlsys; the tuner itself took {took:.1f} s "
          f"(it prunes: {summary['search']['simulations']} runs, not {evaluations * plants.shape[0]})")  # fmt: skip


if __name__ == "__main__":
    main()
