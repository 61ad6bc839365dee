"""A scenario run end to end: simulation, linear comparison, metrics, summary.

``invpend simulate`` prints and saves this; the report reuses it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .analysis import response_metrics
from .scenarios import Scenario
from .simulate import STATES, Trajectory, largest_caught_angle, linearized, simulate


@dataclasses.dataclass(frozen=True)
class Run:
    scenario: Scenario
    trajectory: Trajectory
    linear: Trajectory | None
    max_caught_angle: float | None

    def metrics(self) -> dict:
        tr = self.trajectory
        r_final = tr.loop.reference[-1][1] if tr.loop.reference else 0.0
        out = {}
        for name in STATES:
            target = r_final if name == "x" else 0.0
            settled = None if tr.event is not None else target
            m = response_metrics(
                tr.t, tr.column(name), kind="step" if target != 0.0 else "impulse", steady_state=settled
            )
            out[name] = m.as_dict()
        return out

    def summary(self) -> dict:
        tr = self.trajectory
        out = {
            "scenario": self.scenario.understood,
            "events": [] if tr.event is None else [{"event": tr.event, "time": tr.event_time}],
            "completed": tr.event is None,
            "final_time": float(tr.t[-1]) if tr.t.size else 0.0,
            "final_state": tr.final_state,
            "max_abs_u": tr.max_abs_u,
            "max_abs_theta": float(np.max(np.abs(tr.column("theta")))) if tr.t.size else 0.0,
            "max_abs_x": float(np.max(np.abs(tr.column("x")))) if tr.t.size else 0.0,
            "metrics": self.metrics(),
            "integration": {"steps": tr.n_steps, "rhs_evaluations": tr.n_rhs},
        }
        if self.linear is not None:
            n = min(len(tr.t), len(self.linear.t))
            out["linear_comparison"] = {
                "max_abs_theta_difference": float(np.max(np.abs(tr.z[:n, 0] - self.linear.z[:n, 0]))) if n else None,
                "max_abs_x_difference": float(np.max(np.abs(tr.z[:n, 2] - self.linear.z[:n, 2]))) if n else None,
                "linear_event": self.linear.event,
            }
        if self.max_caught_angle is not None:
            out["max_caught_angle"] = self.max_caught_angle
        return out

    def csv(self) -> str:
        tr = self.trajectory
        names = [*STATES, *tr.loop.controller.state_names] if tr.xc.shape[1] else list(STATES)
        header = ",".join(["t", *names, "u", "d"])
        cols = [tr.t, *tr.z.T, *tr.xc.T, tr.u, tr.d]
        data = np.column_stack(cols) if tr.t.size else np.zeros((0, len(cols)))
        lines = [header] + [",".join(f"{v:.10g}" for v in row) for row in data]
        return "\n".join(lines) + "\n"


def run(scenario: Scenario, *, duration: float | None = None) -> Run:
    """Simulate a scenario (optionally shortened to ``duration``)."""
    T = scenario.duration if duration is None else min(duration, scenario.duration)
    kw = dict(duration=T, output_dt=scenario.output_dt, rtol=scenario.rtol, atol=scenario.atol)
    tr = simulate(scenario.loop, scenario.z0, **kw)
    lin = None
    if scenario.analysis["compare_linear"] and scenario.loop.plant == "nonlinear":
        lin = simulate(linearized(scenario.loop), scenario.z0, **kw)
    angle = None
    if scenario.analysis["max_caught_angle"]:
        angle = largest_caught_angle(scenario.loop, duration=T, rtol=1e-8, atol=1e-10)
    return Run(scenario, tr, lin, angle)


def format_summary(result: Run) -> str:
    """The readable summary ``invpend simulate`` prints."""
    sc, tr = result.scenario, result.trajectory
    s = result.summary()
    lines = [f"== scenario {sc.name} ==", sc.description, f"plant: {sc.loop.params.describe()} ({sc.loop.plant})"]
    c = s["scenario"]["controller"]
    lines.append("controller: " + ", ".join(f"{k}={v}" for k, v in c.items() if k not in ("closed_loop_poles",)))
    if tr.event is None:
        lines.append(f"completed {tr.t[-1]:g} s")
    else:
        lines.append(
            f"EVENT: the pendulum {tr.event} at t = {tr.event_time:.4f} s"
            if tr.event == "fell"
            else f"EVENT: {tr.event} at t = {tr.event_time:.4f} s"
        )
    fs = s["final_state"]
    lines.append("final state: " + ", ".join(f"{k}={v:.4g}" for k, v in fs.items()))
    lines.append(
        f"max |u| = {s['max_abs_u']:.4g} N, max |theta| = {s['max_abs_theta']:.4g} rad, "
        f"max |x| = {s['max_abs_x']:.4g} m"
    )
    for name, m in s["metrics"].items():
        st = "-" if m["settling_time"] is None else f"{m['settling_time']:.4g} s"
        lines.append(f"  {name:<10} peak {m['peak']:.4g} at {m['peak_time']:.4g} s, settling (2 %) {st}")
    if "linear_comparison" in s:
        lc = s["linear_comparison"]
        lines.append(
            f"linear vs nonlinear: largest |theta| difference {lc['max_abs_theta_difference']:.3g} rad, "
            f"|x| difference {lc['max_abs_x_difference']:.3g} m"
        )
    if "max_caught_angle" in s:
        lines.append(
            f"largest initial angle still caught (from rest): {s['max_caught_angle']:.4f} rad "
            f"({s['max_caught_angle'] * 57.29578:.2f} deg)"
        )
    lines.append(f"integration: {tr.n_steps} steps, {tr.n_rhs} right-hand-side evaluations")
    return "\n".join(lines)
