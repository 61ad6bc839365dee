"""Seed 001's Problem 4, end to end: models, LQR, PID, double PID, responses.

:func:`reproduce` computes everything and returns a :class:`Study`;
``invpend reproduce`` prints and saves it, the plotting module draws it.
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np

from .. import analysis
from ..analysis.responses import Response, impulse, step
from ..design.lqr import LQRDesign, lqr
from ..design.pid import PID, AnglePID, DoublePID, DoublePIDGains, angle_pid, double_pid, impulse_final_value
from ..models import linear, transfer
from ..params import PRESETS, Params
from ..writers import serialize

#: Problem 4's LQR gain as printed in seed 001 (Q = I, R = 1, printed matrices)
SEED_K = (-36.9690, -5.8463, -1.0000, -2.3376)

# time grids of the seed's MATLAB code
T_LQR = np.arange(0, 1001) * 0.01  # t = 0:0.01:10
T_OPEN = np.arange(0, 101) * 0.05  # t = 0:0.05:5
T_T1 = np.arange(0, 401) * 0.01  # t = 0:0.01:4
T_T2 = np.arange(0, 501) * 0.01  # t = 0:0.01:5
T_DOUBLE = np.arange(0, 1501) * 0.01


@dataclasses.dataclass(frozen=True)
class Study:
    """Everything ``invpend reproduce`` reports.

    Parameters
    ----------
    params : Params
        The LQR part's parameters (SI units).
    pid_params : Params
        The PID part's parameters (``problem4-pid``: I = 0.014 kg m^2, as the seed's PID code).
    printed : control.StateSpace
        Problem 4's A, B, C, D as printed in seed 001.
    parametric_b0, parametric : control.StateSpace
        The same linearised from ``params``, without and with cart friction b.
    lqr_printed, lqr_b0, lqr_friction : invpend.design.lqr.LQRDesign
        LQR on each of the three models.
    pid : invpend.design.pid.AnglePID
        Seed 001's angle PID, T1 and T2.
    double : invpend.design.pid.DoublePID
        The double PID.
    responses : dict of str to invpend.analysis.responses.Response
        Every response the figures show, by name.
    """

    params: Params
    pid_params: Params
    printed: control.StateSpace
    parametric_b0: control.StateSpace
    parametric: control.StateSpace
    lqr_printed: LQRDesign
    lqr_b0: LQRDesign
    lqr_friction: LQRDesign
    pid: AnglePID
    double: DoublePID
    responses: dict[str, Response]

    @property
    def printed_vs_b0(self) -> float:
        """Largest ``|printed - parametric(b=0)|`` entry over A and B (in the entries' own units)."""
        return float(
            max(
                np.max(np.abs(self.printed.A - self.parametric_b0.A)),
                np.max(np.abs(self.printed.B - self.parametric_b0.B)),
            )
        )

    def to_dict(self) -> dict:
        """The study as ``summary.json``: parameters, conventions, models, gains, poles, verdicts, metrics."""
        m = serialize.matrix
        c = serialize.complex_list
        pid = self.pid
        t2_offset = impulse_final_value(pid.T2_min)
        return {
            "parameters": self.params.as_dict(),
            "pid_parameters": self.pid_params.as_dict(),
            "conventions": {
                "state": list(self.printed.state_labels),
                "angle": "theta from upright, positive towards +x (problem4 convention)",
                "pid_angle": pid.note,
            },
            "models": {
                "printed": _ss_dict(self.printed),
                "parametric_b0": _ss_dict(self.parametric_b0),
                "parametric": _ss_dict(self.parametric),
                "printed_vs_parametric_b0_max_abs_diff": self.printed_vs_b0,
            },
            "transfer_functions": {
                ch.key: {
                    "unreduced": transfer.coefficients(ch.unreduced),
                    "minimal": transfer.coefficients(ch.minimal),
                    "poles": c(ch.poles),
                    "zeros": c(ch.zeros),
                }
                for ch in transfer.channels(self.parametric)
            },
            "lqr": {
                name: {
                    "Q": m(d.Q),
                    "R": m(d.R),
                    "K": m(d.K)[0],
                    "S": m(d.S),
                    "closed_loop_poles": c(d.closed_loop_poles),
                }
                for name, d in (
                    ("printed", self.lqr_printed),
                    ("parametric_b0", self.lqr_b0),
                    ("parametric", self.lqr_friction),
                )
            }
            | {"seed_K": list(SEED_K)},
            "pid": {
                "gains": dataclasses.asdict(pid.pid),
                "note": pid.note,
                "P_pend": transfer.coefficients(pid.P_pend),
                "P_cart": transfer.coefficients(pid.P_cart),
                "T1": transfer.coefficients(pid.T1),
                "T2": transfer.coefficients(pid.T2),
                "T1_minimal": transfer.coefficients(pid.T1_min),
                "T2_minimal": transfer.coefficients(pid.T2_min),
                "T1_poles": c(pid.T1_poles),
                "T2_poles": c(pid.T2_poles),
                "T1_stable": pid.T1_stability == "stable",
                "T2_stable": pid.T2_stability == "stable",
                "T1_stability": pid.T1_stability,
                "T2_stability": pid.T2_stability,
                "verdicts": pid.verdicts(),
                "T2_impulse_final_offset_m": t2_offset,
            },
            "double_pid": {
                "angle_gains": dataclasses.asdict(self.double.gains.angle),
                "cart_gains": dataclasses.asdict(self.double.gains.cart),
                "poles": c(self.double.reachable_poles),
                "stability": self.double.stability,
                "hidden_poles": c([mode.pole for mode in self.double.hidden_modes]),
                "hidden_modes_move_plant": self.double.hidden_mode_in_plant(),
            },
            "metrics": {
                name: {sig: met.as_dict() for sig, met in r.metrics().items()} for name, r in self.responses.items()
            },
        }


def _ss_dict(sys: control.StateSpace) -> dict:
    st = analysis.structure(sys)
    return {
        "A": serialize.matrix(sys.A),
        "B": serialize.matrix(sys.B),
        "C": serialize.matrix(sys.C),
        "D": serialize.matrix(sys.D),
        "states": list(sys.state_labels),
        "poles": serialize.complex_list(st.poles),
        "controllable": st.controllable,
        "observable": st.observable,
    }


def reproduce(
    params: Params | None = None,
    pid_params: Params | None = None,
    *,
    pid: PID | None = None,
    double_gains: DoublePIDGains | None = None,
    Q=None,
    R=None,
) -> Study:
    """Problem 4 end to end.

    Parameters
    ----------
    params : Params
        LQR-part parameters (default preset ``problem4``).
    pid_params : Params
        PID-part parameters (default ``problem4-pid``: I = 0.014 as the
        seed's PID code).
    pid : PID, optional
        The angle PID; seed 001's Kp = 100, Ki = 1, Kd = 30 by default.
    double_gains : DoublePIDGains, optional
        The double PID's gains; the scenario spec's defaults by default.
    Q, R : array_like, optional
        LQR weights; I and 1 (seed 001) by default.

    Returns
    -------
    Study
        Every model, design and response.
    """
    params = params or PRESETS["problem4"]
    pid_params = pid_params or PRESETS["problem4-pid"]
    printed = linear.problem4_model()
    parametric_b0 = linear.linearize(params.replace(b=0.0))
    parametric = linear.linearize(params)
    lqr_printed = lqr(printed, Q=Q, R=R)
    pid_plant = linear.linearize(pid_params, convention="seed000")
    pid_result = angle_pid(pid_plant, pid)
    double = double_pid(pid_plant, double_gains)

    cl_states = lqr_printed.closed_loop(all_states=True)
    open_loop = control.append(control.ss(pid_result.P_cart), control.ss(pid_result.P_pend))
    open_loop = control.ss(
        np.asarray(open_loop.A),
        np.asarray(open_loop.B)[:, :1] + np.asarray(open_loop.B)[:, 1:],
        np.asarray(open_loop.C),
        np.asarray(open_loop.D)[:, :1] + np.asarray(open_loop.D)[:, 1:],
    )
    responses = {
        "lqr_step": step(cl_states, T_LQR, title="LQR closed-loop step response (unit step force)"),
        "open_loop_step": step(open_loop, T_OPEN, title="Open-loop step response", names=["x", "phi"]),
        "T1_impulse": impulse(control.ss(pid_result.T1_min), T_T1, title="T1 impulse response", names=["phi"]),
        "T2_impulse": impulse(control.ss(pid_result.T2_min), T_T2, title="T2 impulse response", names=["x"]),
        "double_pid_impulse": impulse(double.closed_loop, T_DOUBLE, title="Double PID: unit impulse force", input=1),
        "double_pid_step": step(double.closed_loop, T_DOUBLE, title="Double PID: unit step in cart reference", input=0),
    }
    return Study(
        params=params,
        pid_params=pid_params,
        printed=printed,
        parametric_b0=parametric_b0,
        parametric=parametric,
        lqr_printed=lqr_printed,
        lqr_b0=lqr(parametric_b0, Q=Q, R=R),
        lqr_friction=lqr(parametric, Q=Q, R=R),
        pid=pid_result,
        double=double,
        responses=responses,
    )


def _metrics_table(response: Response) -> list[str]:
    def f(v, unit=""):
        return "-" if v is None else f"{v:.4g}{unit}"

    rows = [
        f"  {response.title}:",
        "    signal      rise[s]  settle[s]  overshoot[%]  |peak|    t_peak[s]  final",
    ]
    for name, met in response.metrics().items():
        rows.append(
            f"    {name:<10}  {f(met.rise_time):>7}  {f(met.settling_time):>9}  {f(met.overshoot):>12}"
            f"  {f(met.peak):<8}  {f(met.peak_time):>9}  {f(met.steady_state)}"
        )
    return rows


def format_study(study: Study) -> str:
    """The readable summary ``invpend reproduce`` prints.

    Parameters
    ----------
    study : Study
        What :func:`reproduce` returned.

    Returns
    -------
    str
        The text, many lines.
    """
    fm, fc, ftf = serialize.format_matrix, serialize.format_complex, transfer.format_tf
    fv = serialize.format_vector
    p, pp = study.params, study.pid_params
    d = study.lqr_printed
    pid = study.pid
    verdicts = pid.verdicts()
    offset = impulse_final_value(pid.T2_min)
    out = [
        "== Problem 4 (seed 001) ==",
        f"parameters: {p.describe()}",
        "state [theta, theta_dot, x, x_dot]; theta from upright, positive towards +x; output y = [theta, x]",
        "",
        "-- model as printed in the problem --",
        "A =",
        fm(study.printed.A),
        "B =",
        fm(study.printed.B),
        "C =",
        fm(study.printed.C),
        "D =",
        fm(study.printed.D),
        "",
        "-- model from the parameters, friction b dropped (the problem's printed A, B) --",
        "A =",
        fm(study.parametric_b0.A),
        "B =",
        fm(study.parametric_b0.B),
        f"largest difference from the printed A, B: {study.printed_vs_b0:.2g} (the printed 4 significant digits)",
        "",
        f"-- model from the parameters with friction b = {p.b:g} (seed 000 eq. 10) --",
        "A =",
        fm(study.parametric.A),
        "B =",
        fm(study.parametric.B),
        f"open-loop poles: {fc(analysis.structure(study.parametric).poles)}",
        "transfer functions (force input, minimal form):",
    ]
    for ch in transfer.channels(study.parametric):
        out.append(f"  {ch.key} = {ftf(ch.minimal)}   poles {fc(ch.poles)}  zeros {fc(ch.zeros)}")
    st = analysis.structure(study.printed)
    out += [
        f"controllable: {st.controllable} (rank {st.controllability_rank}); "
        f"observable from [theta, x]: {st.observable}",
        "",
        "-- LQR, Q = I, R = 1, on the printed matrices (u = -K x) --",
        "K = " + fv(d.K) + f"   (seed prints {list(SEED_K)})",
        f"closed-loop poles: {fc(d.closed_loop_poles)}",
        "K on the parametric model, b = 0:   " + fv(study.lqr_b0.K),
        f"K on the parametric model, b = {p.b:g}: " + fv(study.lqr_friction.K),
        "",
        f"-- angle PID (seed 001's PID code: I = {pp.I:g}), {pid.pid.describe()} --",
        f"angle: {pid.note}",
        f"P_pend = {ftf(pid.P_pend)}",
        f"P_cart = {ftf(pid.P_cart)}",
        f"T1 = feedback(P_pend, C) = {ftf(pid.T1)}",
        f"   minimal {ftf(pid.T1_min)}; poles {fc(pid.T1_poles)}",
        f"   {verdicts['T1']}",
        f"T2 = feedback(1, P_pend*C)*P_cart = {ftf(pid.T2)}",
        f"   minimal {ftf(pid.T2_min)}; poles {fc(pid.T2_poles)}",
        f"   {verdicts['T2']}",
    ]
    if offset is not None:
        out.append(f"   after a 1 N s impulse the cart creeps to x = {offset:.4g} m (final-value theorem)")
    g = study.double.gains
    out += [
        "",
        "-- double PID: u = -C_phi(s) phi + C_x(s) (r - x) + d --",
        f"angle loop {g.angle.describe()}; cart loop {g.cart.describe()}",
        f"closed-loop poles (reached by r and d): {fc(study.double.reachable_poles)}: {study.double.stability}",
        f"hidden pole(s) {fc([m.pole for m in study.double.hidden_modes])}: integrator offset only, "
        f"moves the plant: {study.double.hidden_mode_in_plant()}",
        "",
        "-- metrics (2 % settling band) --",
    ]
    for r in study.responses.values():
        out += _metrics_table(r)
    return "\n".join(out)
