"""Speed of the linear MPC (OSQP) against python-control's optimal module, and of the NMPC.

The issue-15 targets: linear MPC with N = 20 at Ts = 10 ms, median solve
<= 1 ms, against python-control's MPC on the same problem (ZOH model of
Problem 4, Q = diag(10, 1, 10, 1), R = 0.1, DARE terminal cost, |u| <= 5 N,
|x| <= 0.3 m); the NMPC's median step time stated, against its sample time.

Both linear MPCs run the same closed loop (the ZOH model, from theta0 = 0.2
rad, where the force bound is active for the first samples and the cart
bound is not) in this process.  python-control is timed in its fastest
form a user would write, ``OptimalControlProblem.compute_trajectory`` once
per sample warm-started from the shifted previous inputs (SLSQP), and, as a
second row, as ``create_mpc_iosystem`` builds it (its output and update
functions each solve, so two solves per sample).  Accuracy: the largest
difference of each command from a tight OSQP solve (eps 1e-10, polished) of
the same QP at the same state.

    .venv/bin/python benchmarks/bench_mpc.py [--steps 60] [--nmpc-seconds 6]

Timings on a shared machine are noisy: medians of per-sample times, and the
ratio measured in the same run.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np


def linear_problem():
    from invpend.design.mpc import mpc_design
    from invpend.models.linear import linearize
    from invpend.params import PRESETS

    plant = linearize(PRESETS["problem4"])
    return mpc_design(plant, 0.01, N=20, Q=np.diag([10.0, 1, 10, 1]), R=[[0.1]], u_max=5.0, x_max=0.3)


def run_osqp(design, z0, steps, **solver):
    from invpend.design.mpc import LinearMPC

    mpc = LinearMPC(design, **solver)
    z, U, Z, T = np.array(z0, float), [], [], []
    for _ in range(steps):
        s = mpc.solve(z)
        T.append(s.solve_time)
        U.append(s.u)
        Z.append(z.copy())
        z = design.Phi @ z + design.Gamma[:, 0] * s.u
    return np.array(U), np.array(Z), np.array(T), mpc


def run_python_control(design, Z, *, iosystem: bool):
    """python-control's MPC at the states the OSQP loop visited (so that both solve the same QPs)."""
    import control
    import control.optimal as opt

    sysd = control.ss(design.Phi, design.Gamma, np.eye(4), np.zeros((4, 1)), dt=design.Ts)
    timepts = np.arange(design.N + 1) * design.Ts
    cost = opt.quadratic_cost(sysd, design.Q, design.R)
    terminal = opt.quadratic_cost(sysd, design.P, None)
    cons = [
        opt.input_range_constraint(sysd, [-design.u_max], [design.u_max]),
        opt.state_range_constraint(
            sysd, [-np.inf, -np.inf, -design.x_max, -np.inf], [np.inf, np.inf, design.x_max, np.inf]
        ),
    ]
    U, T = [], []
    if iosystem:
        ctrl = opt.create_mpc_iosystem(sysd, timepts, cost, cons, terminal_cost=terminal)
        xc = np.zeros(ctrl.nstates)
        for z in Z:
            t0 = time.perf_counter()
            u = ctrl.output(0.0, xc, z)  # what a closed-loop simulation calls at each sample:
            xc = ctrl.dynamics(0.0, xc, z)  # the output, then the state update (the shifted plan)
            T.append(time.perf_counter() - t0)
            U.append(float(np.ravel(u)[0]))
        return np.array(U), np.array(T)
    ocp = opt.OptimalControlProblem(sysd, timepts, cost, cons, terminal_cost=terminal)
    guess = None
    for z in Z:
        t0 = time.perf_counter()
        res = ocp.compute_trajectory(z, initial_guess=guess, print_summary=False)
        T.append(time.perf_counter() - t0)
        U.append(float(res.inputs[0, 0]))
        guess = np.hstack([res.inputs[:, 1:], res.inputs[:, -1:]])
    return np.array(U), np.array(T)


def reference_commands(design, Z):
    from invpend.design.mpc import LinearMPC

    tight = LinearMPC(design, eps=1e-10, polish=True, max_iter=200000)
    return np.array([tight.solve(z).u for z in Z])


def nmpc_steps(seconds: float):
    from invpend.app import scenarios
    from invpend.sim.loop import simulate

    sc = scenarios.load("nmpc-swing-up")
    tr = simulate(sc.loop, sc.z0, duration=seconds, output_dt=0.01)
    return tr, sc.loop.sample_time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60, help="closed-loop samples of the linear MPC")
    ap.add_argument("--nmpc-seconds", type=float, default=6.0)
    args = ap.parse_args()
    warnings.simplefilter("ignore")

    design = linear_problem()
    z0 = [0.2, 0.0, 0.0, 0.0]
    u_osqp, Z, t_osqp, _ = run_osqp(design, z0, args.steps)
    u_ref = reference_commands(design, Z)
    active = int(np.sum(np.abs(u_ref) >= design.u_max - 1e-6))
    u_pc, t_pc = run_python_control(design, Z, iosystem=False)
    u_io, t_io = run_python_control(design, Z[: max(5, args.steps // 4)], iosystem=True)
    med = {k: float(np.median(v)) for k, v in (("osqp", t_osqp), ("pc", t_pc), ("io", t_io))}
    print(f"linear MPC, N = {design.N}, Ts = {design.Ts * 1e3:g} ms, {args.steps} samples from theta0 = 0.2 rad")
    print(f"  force bound active in {active} of them; cart bound inactive (|x| < {design.x_max} m)")
    print(f"  {'solver':<52} {'median':>10} {'p95':>10} {'max |u - u_ref|':>16}")
    rows = [
        ("invpend LinearMPC (OSQP, warm-started, eps 1e-5)", t_osqp, u_osqp - u_ref),
        ("python-control compute_trajectory (SLSQP, warm)", t_pc, u_pc - u_ref),
        (f"python-control create_mpc_iosystem (first {len(u_io)} only)", t_io, u_io - u_ref[: len(u_io)]),
    ]
    for name, t, err in rows:
        print(
            f"  {name:<52} {np.median(t) * 1e3:8.3f} ms {np.quantile(t, 0.95) * 1e3:7.3f} ms "
            f"{np.max(np.abs(err)):16.2e}"
        )
    print(
        f"  target: median OSQP solve <= 1 ms: {'met' if med['osqp'] <= 1e-3 else 'NOT met'} "
        f"({med['osqp'] * 1e3:.3f} ms)"
    )
    print(
        f"  ratio python-control / invpend (median): {med['pc'] / med['osqp']:.0f}x "
        f"(iosystem {med['io'] / med['osqp']:.0f}x)"
    )

    tr, Ts = nmpc_steps(args.nmpc_seconds)
    st = tr.step_time
    print(f"NMPC (nmpc-swing-up: CasADi/IPOPT, N = {tr.loop.controller.N}, Ts = {Ts * 1e3:g} ms), {st.size} samples")
    pre = tr.prepared
    print(
        f"  step time median {np.median(st) * 1e3:.2f} ms, p95 {np.quantile(st, 0.95) * 1e3:.2f} ms, "
        f"max {np.max(st) * 1e3:.2f} ms; the cold solve that initialises the solver before t = 0: "
        f"{pre['time_s'] * 1e3:.2f} ms ({pre['iterations']} iterations, {pre['status']})"
    )
    over = int(np.sum(st > Ts))
    print(
        f"  real time at Ts = {Ts * 1e3:g} ms: median {'within' if np.median(st) < Ts else 'OVER'}; "
        f"{over} of {st.size} samples over Ts; swing-up {'completed' if tr.event is None else tr.event}, "
        f"final |theta| = {abs(math.remainder(tr.z[-1, 0], 2 * math.pi)):.1e} rad"
    )


if __name__ == "__main__":
    main()
