"""What the studio page computes, without any web code: the views of its scenario.

The page state is :class:`~invpend.studio.fields.Settings` (one field per input, each a URL query
parameter, each mapped onto a spec field); :mod:`invpend.studio.scenario` turns it into a
scenario in the documented TOML format, which the library parses and designs exactly as
``invpend simulate`` does.  Every view here reads that scenario's controller and loop (nobody
re-derives a gain here) and calls :mod:`invpend.analysis` (loops, margins): :func:`linear_views`
and :func:`nonlinear_view` return plain results the page draws.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..analysis import modes, stability, structure
from ..analysis.loops import (
    discrete_frequency_response,
    discrete_omega,
    frequency_response,
    loop_gain,
    root_locus,
    sampled_loop_gain,
    unwrapped_phase,
)
from ..analysis.lti import lti_response
from ..analysis.margins import Margins, continuous_margins, sampled_margins
from ..app import runner
from ..conventions import PROBLEM4
from ..design import controllers
from ..design.controllers import discrete_state_feedback
from ..design.pid import DoublePIDGains, angle_pid, double_pid, impulse_final_value
from ..models.linear import linearize
from ..params import MOTOR_NAMES, PARAMETER_NAMES  # noqa: F401 - the page's names, as core.*
from ..sim.blocks import Disturbance
from ..sim.loop import linearized, simulate
from ..writers import export
from .fields import CONTROLLER_TYPES, DISTURBANCES, OBSERVERS, REFERENCES, START, Settings  # noqa: F401
from .scenario import (  # noqa: F401 - core is the page's one entry: the inputs' scenario, and its views
    ERROR_FIELDS,
    RAMP_DT,
    SHOWN,
    SWING_UP_KEYS,
    TRACKINGS,
    ZERO_IS_NONE,
    StudioInputError,
    build_scenario,
    design_key,
    field_of_setting,
    not_shown,
    reference_steps,
    scenario_data,
    settings_from_preset_file,
    settings_from_scenario,
    to_toml,
)

#: the loop-gain frequency grid [rad/s] and the linear response window [s]
OMEGA = np.logspace(-2, 3, 400)
T_LINEAR = np.linspace(0.0, 8.0, 801)
#: gain factors k of the root locus of 1 + k L(s)
LOCUS_GAINS = np.concatenate([[0.0], np.logspace(-2, 1, 150)])

# ----------------------------------------------------------------------------
# plant


@dataclasses.dataclass(frozen=True)
class PlantView:
    """The linearised plant's open loop, as the page shows it.

    Parameters
    ----------
    poles : ndarray of complex
        Open-loop poles [1/s].
    stability : str
        Their verdict.
    controllability_rank : int
        Rank of the controllability matrix.
    n_states : int
        Number of states.
    """

    poles: np.ndarray
    stability: str
    controllability_rank: int
    n_states: int


def plant_view(scenario) -> PlantView:
    """Open-loop poles and controllability of the linearised plant (the loop's own parameters).

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The page's scenario.

    Returns
    -------
    PlantView
        Poles, verdict and rank.
    """
    st = structure(linearize(scenario.loop.params, input=scenario.loop.input, motor=scenario.loop.motor))
    return PlantView(st.poles, st.stability, st.controllability_rank, st.n_states)


# ----------------------------------------------------------------------------
# linear views


@dataclasses.dataclass(frozen=True)
class LinearViews:
    """The linear analysis of the page's design.

    ``step`` and ``impulse`` are :class:`invpend.analysis.responses.Response`
    (step in the cart reference r [m], impulse in the force disturbance d
    [N s]); ``loop_gain`` is the loop gain with the loop broken at the plant
    input (closed loop 1 + L = 0): L(s), or for a sampled loop L(z) (a
    discrete system with dt = Ts); ``bode`` is (omega [rad/s], ``abs(L)``,
    phase [rad]) on the frequencies drawn.

    Parameters
    ----------
    design : dict
        The design record as data.
    closed_loop_poles : ndarray of complex
        Closed-loop poles [1/s] (z-plane for a sampled controller).
    verdicts : dict of str to str
        Stability verdicts, by what they judge.
    unstable : bool
        Whether the closed loop is unstable.
    step, impulse : invpend.analysis.responses.Response
        The linear responses.
    loop_gain : control.StateSpace
        L(s), or L(z) of a sampled loop (dt = Ts).
    bode : tuple of ndarray
        Frequencies omega [rad/s], magnitude and phase [rad] of L.
    margins : invpend.analysis.margins.Margins
        Gain margin, phase margin [deg] and their crossover frequencies [rad/s].
    locus : tuple of ndarray or None
        Gains and the closed-loop poles at each (:func:`root_locus`).
    loop_zeros : ndarray of complex
        Zeros of L [1/s].
    discrete_note : str
        What the views of a sampled controller mean.
    """

    design: dict
    closed_loop_poles: np.ndarray
    verdicts: dict[str, str]
    unstable: bool
    step: object
    impulse: object
    loop_gain: object
    bode: tuple[np.ndarray, np.ndarray, np.ndarray]
    margins: Margins
    locus: tuple[np.ndarray, np.ndarray] | None
    loop_zeros: np.ndarray
    discrete_note: str = ""


def _design_plant(scenario):
    return linearize(scenario.design_params, input=scenario.loop.input, motor=scenario.design.motor)


def _verdicts(scenario, plant, poles) -> dict[str, str]:
    d = scenario.design  # the design record: what the design computed
    out: dict[str, str] = {}
    if scenario.loop.sample_time is not None:
        rho = float(np.max(np.abs(poles)))
        out["sampled loop"] = (
            f"stable: spectral radius {rho:.4f} < 1 at Ts = {scenario.loop.sample_time:g} s"
            if rho < 1
            else f"unstable: spectral radius {rho:.4f} >= 1 at Ts = {scenario.loop.sample_time:g} s"
        )
        return out
    if d.type == "pid":
        res = angle_pid(plant, d.angle_pid)
        out |= res.verdicts()
        offset = impulse_final_value(res.T2_min)
        if offset is not None and offset != 0.0:
            unit = "1 N s of force" if scenario.loop.input == "force" else "1 m/s of cart velocity"
            out["T2"] += f"; after a unit impulse ({unit}) the cart finally comes to rest at x = {offset:.4g} m"
        return out
    if d.type == "double-pid":
        dp = double_pid(plant, DoublePIDGains(d.angle_pid, d.cart_pid))
        fc = ", ".join(_fmt_c(p) for p in dp.reachable_poles)
        out["closed loop"] = f"poles reached by r and d ({fc}): {dp.stability}"
        if dp.hidden_modes:
            hidden = ", ".join(_fmt_c(m.pole) for m in dp.hidden_modes)
            moves = dp.hidden_mode_in_plant()
            out["hidden pole"] = f"{hidden}: r and d cannot excite it; " + (
                "it moves the plant states" if moves else "integrator offset only, it never moves theta or x"
            )
        return out
    verdict = stability(poles)
    out["closed loop"] = f"{verdict}: closed-loop poles {', '.join(_fmt_c(p) for p in poles)}"
    if d.observer_poles is not None and not d.discrete:
        out["observer"] = "poles " + ", ".join(_fmt_c(p) for p in d.observer_poles)
    return out


def _fmt_c(p) -> str:
    p = complex(p)
    if abs(p.imag) < 1e-12 * max(1.0, abs(p)):
        return f"{p.real:.4g}"
    return f"{p.real:.4g}{p.imag:+.4g}j"


def _sampled_loop_gain(scenario, ctrl):
    loop = scenario.loop
    return sampled_loop_gain(_design_plant(scenario), ctrl, float(loop.sample_time), delay=loop.delay)


def linear_controller(scenario):
    """The LTI controller the linear views analyse: the loop's own, or for a linear MPC its unconstrained law.

    With the DARE terminal cost and no constraint active the MPC's move is the
    discrete LQR law -K z (``design.mpc``; tested there to 1e-8), so the
    linear views of an MPC are those of that digital LQR at the same Ts.

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The page's scenario.

    Returns
    -------
    invpend.design.controllers.Controller
        The controller (an LTI block on [z, r]).
    """
    ctrl = scenario.loop.controller
    if scenario.design.type == "mpc":
        return discrete_state_feedback(np.asarray(scenario.design.K), PROBLEM4.states, float(scenario.loop.sample_time))
    return ctrl


def linear_views(scenario) -> LinearViews:
    """Step, impulse, poles, loop gain, Bode, margins, root locus and verdicts of the scenario's design.

    A continuous loop is analysed in s (L(s) at the plant input); a sampled
    one in z (L(e^{j omega Ts}) with the ZOH plant and the delay), its step and
    impulse from the engine on the linearised plant (the true response between
    samples).  An MPC is analysed through its unconstrained law
    (:func:`linear_controller`), a swing-up through its catching LQR.

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The page's scenario.

    Returns
    -------
    LinearViews
        The linear views.
    """
    loop = scenario.loop
    ctrl = linear_controller(scenario)
    plant = _design_plant(scenario)
    record = scenario.design.as_dict()
    design = {k: record[k] for k in ("type", "K", "Q", "R", "L", "nbar", "ki") if k in record}
    rows = {"theta": np.array([1.0, 0, 0, 0]), "x": np.array([0, 0, 1.0, 0])}
    note = ""
    if loop.sample_time is None:
        cl = controllers.close_loop(plant, ctrl, outputs=rows)[:2, :]  # theta, x
        poles = np.sort_complex(np.linalg.eigvals(np.asarray(cl.A)))
        step = lti_response(cl, T_LINEAR, kind="step", input=0, title="step in the cart reference r")
        imp = lti_response(cl, T_LINEAR, kind="impulse", input=1, title="impulse in the disturbance force d")
        L = loop_gain(plant, ctrl)
        H = frequency_response(L, OMEGA)
        omega = OMEGA
        zeros = np.asarray(L.zeros()) if ctrl.kind != "none" else np.zeros(0)
        locus = root_locus(L, LOCUS_GAINS) if ctrl.kind != "none" else None
        design["closed_loop_poles"] = [[float(p.real), float(p.imag)] for p in poles]
        # the closed loop is judged on the poles r and d reach (PBH): the double PID's hidden pole at 0 is no fault
        reach = [m.pole for m in modes(cl) if m.controllable]
        unstable = stability(reach) == "unstable"
        if loop.swing_up is not None:
            note = "swing-up: the linear views are those of the catching LQR about upright"
    else:
        Ts = float(loop.sample_time)
        L = _sampled_loop_gain(scenario, ctrl)
        poles = np.linalg.eigvals(np.asarray(L.A) - np.asarray(L.B) @ np.asarray(L.C))
        kw = dict(duration=float(T_LINEAR[-1]), output_dt=float(T_LINEAR[1] - T_LINEAR[0]))
        lin = linearized(loop).replace(
            controller=ctrl, u_max=math.inf, theta_limit=math.inf, x_limit=math.inf, disturbances=(),
            noise_std=(0.0, 0.0, 0.0, 0.0),
        )  # fmt: skip
        step = _engine_response(simulate(lin.replace(reference=((0.0, 1.0),)), np.zeros(4), **kw), "step")
        kick = (Disturbance(kind="impulse", start=0.0, area=1.0, width=1e-3),)
        imp = _engine_response(simulate(lin.replace(disturbances=kick), np.zeros(4), **kw), "impulse")
        omega = discrete_omega(OMEGA, Ts)
        H = discrete_frequency_response(L, omega)
        zeros, locus = np.zeros(0), root_locus(L, LOCUS_GAINS)
        design["closed_loop_poles_z"] = [[float(p.real), float(p.imag)] for p in poles]
        unstable = float(np.max(np.abs(poles))) >= 1
        note = (
            f"sampled loop at Ts = {Ts:g} s: responses from the engine on the linearised plant, poles in the z-plane, "
            f"L(z) at z = exp(j omega Ts) up to the Nyquist frequency {math.pi / Ts:.4g} rad/s"
        )
        if scenario.design.type == "mpc":
            note += "; MPC: the views of its unconstrained law, the discrete LQR with the DARE terminal cost"
    margins = continuous_margins(L) if loop.sample_time is None else sampled_margins(L, omega, H)
    bode = (omega, np.abs(H), unwrapped_phase(H))
    verdicts = _verdicts(scenario, plant, poles)
    return LinearViews(design, poles, verdicts, unstable, step, imp, L, bode, margins, locus, zeros, note)


def _engine_response(tr, kind: str):
    """A :class:`~invpend.analysis.responses.Response` from an engine run (sampled loops)."""
    from ..analysis.responses import Response

    sig = {"theta": tr.column("theta"), "x": tr.column("x")}
    return Response(f"{kind} (sampled loop)", kind, tr.t, sig, {k: None for k in sig})


# ----------------------------------------------------------------------------
# the nonlinear run


@dataclasses.dataclass(frozen=True)
class NonlinearView:
    """The scenario's nonlinear run and its summary, as the page shows them.

    Parameters
    ----------
    run : invpend.app.runner.Run
        The run.
    summary : dict
        Its summary.
    """

    run: object  # invpend.app.runner.Run
    summary: dict


def nonlinear_view(scenario) -> NonlinearView:
    """The scenario's run on the nonlinear plant with the linear loop beside it (``invpend simulate``'s runner).

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The page's scenario.

    Returns
    -------
    NonlinearView
        The run and its summary.
    """
    run = runner.run(scenario)
    return NonlinearView(run, run.summary())


def gains_text(scenario, fmt: str) -> str:
    """The design as ``invpend export-gains`` writes it (``fmt`` "c" or "json").

    Parameters
    ----------
    scenario : invpend.app.scenarios.Scenario
        The page's scenario.
    fmt : {"c", "json"}
        A C header or JSON.

    Returns
    -------
    str
        The text.
    """
    import json

    data = export.gains(scenario)
    return export.c_header(data) if fmt == "c" else json.dumps(data, indent=2) + "\n"


def warm(settings: Settings) -> None:
    """Load python-control and the compiled engine once, so the first page opens quickly.

    Parameters
    ----------
    settings : Settings
        The inputs of the first page.
    """
    try:
        sc, _ = build_scenario(settings)
    except StudioInputError:
        return  # the page will say what is wrong
    plant_view(sc)
    linear_views(sc)
    nonlinear_view(sc)
