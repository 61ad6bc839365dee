"""Constrained and optimal control: linear MPC (OSQP), the Python sampled loop,
NMPC and trajectory optimisation (CasADi).

Reference values come from independent computations: python-control's
``dlqr`` on python-control's ``c2d`` (the unconstrained MPC law), scipy's
``lsq_linear`` on the condensed problem (the input-constrained MPC), the
compiled engine (the sampled loop), scipy's ``solve_ivp`` (the collocation
trajectory's dynamics).
"""

import dataclasses
import math
import sys

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from invpend.design import controllers, digital
from invpend.design.mpc import LinearMPC, MissingExtraError, linear_mpc, mpc_design
from invpend.extras import install_command
from invpend.models.linear import linearize
from invpend.params import PRESETS
from invpend.sim.blocks import Disturbance, Loop
from invpend.sim.loop import simulate
from invpend.sim.sampled import simulate_sampled
from invpend.sim.settings import STATES

P4 = PRESETS["problem4"]
PLANT = linearize(P4)
Q = np.diag([10.0, 1.0, 10.0, 1.0])
R = 0.1
TS = 0.01


def _tight(**kw) -> LinearMPC:
    return linear_mpc(PLANT, TS, Q=Q, R=[[R]], eps=1e-10, polish=True, max_iter=100000, **kw)


def test_unconstrained_first_move_is_dlqr():
    """With the DARE terminal cost and no active constraint the first move is -K z (python-control dlqr)."""
    K = digital.dlqr(PLANT, TS, Q=Q, R=[[R]]).K  # python-control's dlqr on its c2d
    mpc = _tight(N=20, u_max=1e3, x_max=10.0, theta_max=1.0)  # soft constraints present but inactive
    rng = np.random.default_rng(1)
    for _ in range(5):
        z = rng.uniform(-1, 1, 4) * [0.05, 0.1, 0.05, 0.1]
        step = mpc.solve(z)
        assert step.status == "solved"
        assert step.max_slack < 1e-9
        assert abs(step.u - float(-(K @ z)[0])) < 1e-8


def test_reference_shifts_the_cart():
    K = digital.dlqr(PLANT, TS, Q=Q, R=[[R]]).K
    mpc = _tight(N=10, u_max=1e3, x_max=10.0)
    z = np.array([0.01, 0.0, 0.3, 0.0])
    assert abs(mpc.solve(z, r=0.5).u - float(-(K @ (z - [0, 0, 0.5, 0]))[0])) < 1e-8


def test_input_constrained_plan_equals_bounded_least_squares():
    """Only the force bound active: the QP is a bounded least-squares problem in the
    inputs (condensed form), solved independently by scipy's lsq_linear."""
    N, u_max = 15, 5.0
    mpc = _tight(N=N, u_max=u_max)
    d = mpc.design
    z0 = np.array([0.15, 0.0, 0.05, 0.0])
    # e_k = Phi^k e0 + sum_j Phi^(k-1-j) Gamma u_j, stacked for k = 0..N
    Sx = np.vstack([np.linalg.matrix_power(d.Phi, k) for k in range(N + 1)])
    Su = np.zeros((4 * (N + 1), N))
    for k in range(1, N + 1):
        for j in range(k):
            Su[4 * k : 4 * k + 4, j] = (np.linalg.matrix_power(d.Phi, k - 1 - j) @ d.Gamma)[:, 0]
    W = np.zeros((4 * (N + 1), 4 * (N + 1)))
    W[: 4 * N, : 4 * N] = np.kron(np.eye(N), d.Q)
    W[4 * N :, 4 * N :] = d.P
    L = np.linalg.cholesky(W).T  # W = L' L (Q and P are positive definite)
    A = np.vstack([L @ Su, math.sqrt(R) * np.eye(N)])
    b = np.concatenate([-L @ Sx @ z0, np.zeros(N)])
    ref = lsq_linear(A, b, bounds=(-u_max, u_max), tol=1e-14, method="bvls")
    assert abs(ref.x[0]) == pytest.approx(u_max)  # the bound is active: a real constrained case
    step = mpc.solve(z0)
    assert step.status == "solved"
    assert abs(step.u - ref.x[0]) < 1e-7


def test_infeasible_start_soft_result_not_a_crash():
    """Beyond the track and falling fast with 5 N: no plan meets the constraints;
    the MPC still returns a command within the motor limit and says so."""
    mpc = linear_mpc(PLANT, TS, Q=Q, R=[[R]], N=20, u_max=5.0, x_max=0.3, theta_max=0.5)
    step = mpc.solve([0.6, 3.0, 0.5, 1.0])
    assert math.isfinite(step.u) and abs(step.u) <= 5.0 + 1e-9
    assert step.status in ("solved", "solved inaccurate") or step.status.startswith("fallback")
    assert step.max_slack > 0.1  # the plan violates the soft bounds, by a reported amount
    # and on the plant: runs to the end of the requested time or to an event, never raises
    loop = Loop(params=P4, controller=mpc, u_max=5.0, sample_time=TS, theta_limit=math.pi / 2, x_limit=0.5)
    tr = simulate(loop, [0.6, 3.0, 0.29, 1.0], duration=0.3, output_dt=0.01)
    assert len(tr.status) >= 1 and tr.event in (None, "fell", "left the track")
    assert np.all(np.abs(tr.u) <= 5.0 + 1e-12)


def test_missing_extra_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "osqp", None)  # import osqp now raises ImportError
    with pytest.raises(MissingExtraError) as exc:
        LinearMPC(mpc_design(PLANT, TS, N=5))
    msg = str(exc.value)
    assert "\n" not in msg and msg.endswith(install_command("mpc"))


def test_design_errors():
    from invpend.errors import DesignError

    with pytest.raises(DesignError, match="horizon"):
        mpc_design(PLANT, TS, N=0)
    with pytest.raises(DesignError, match="u_max"):
        mpc_design(PLANT, TS, u_max=-1.0)


class _DiscreteK:
    """u = -K (z - z_ref) as a Python sampled controller: the engine runs the same law compiled."""

    def __init__(self, K, Ts):
        self.K, self.Ts = np.asarray(K).reshape(4), Ts

    def reset(self):
        pass

    def __call__(self, t, z, r):
        from invpend.design.mpc import SampledStep

        u = float(-self.K @ (np.asarray(z) - [0, 0, r, 0]))
        return SampledStep(u, "ok", 0.0, iterations=0, wall_time=0.0)


@pytest.mark.parametrize("plant", ["nonlinear", "linear"])
@pytest.mark.parametrize("delay", [False, True])
def test_sampled_loop_equals_engine(plant, delay):
    """The Python sampled loop against the compiled engine on the same digital LQR, with a
    disturbance pulse between samples, a reference step, saturation and noise."""
    Kd = digital.dlqr(PLANT, TS, Q=Q, R=[[R]]).K
    common = dict(
        params=P4,
        plant=plant,
        u_max=8.0,
        sample_time=TS,
        delay=delay,
        disturbances=(Disturbance("pulse", start=0.1234, magnitude=20.0, width=0.0031),),
        reference=((0.0, 0.0), (0.5, 0.2)),
        noise_std=(1e-3, 0.0, 1e-3, 0.0),
        noise_seed=3,
    )
    eng = simulate(
        Loop(controller=controllers.discrete_state_feedback(Kd, STATES, TS), **common),
        [0.2, 0, 0, 0],
        duration=1.0,
        output_dt=0.005,
    )
    py = simulate_sampled(Loop(controller=_DiscreteK(Kd, TS), **common), [0.2, 0, 0, 0], duration=1.0, output_dt=0.005)
    assert eng.event is None and py.event is None
    np.testing.assert_allclose(py.t, eng.t, atol=1e-12)
    np.testing.assert_allclose(py.z, eng.z, atol=1e-7)
    np.testing.assert_allclose(py.u, eng.u, atol=1e-6)
    np.testing.assert_allclose(py.d, eng.d, atol=1e-12)
    assert len(py.status) == 100


def _held_segment_event(z, F, t0, theta_limit, x_limit):
    """The first stop event after t0 with the force F held: scipy's DOP853 with event functions
    (an independent integrator and root finder), on the one dynamics."""
    from scipy.integrate import solve_ivp

    from invpend.models.nonlinear import state_derivative

    def fell(t, y):
        return abs(y[0]) - theta_limit

    def track(t, y):
        return abs(y[2]) - x_limit

    fell.terminal = track.terminal = True
    sol = solve_ivp(
        lambda t, y: state_derivative(P4, y, F), (t0, t0 + 5.0), z, method="DOP853", rtol=1e-13, atol=1e-13,
        events=[fell, track],
    )  # fmt: skip
    hits = [(te[0], name) for te, name in zip(sol.t_events, ("fell", "left the track")) if te.size]
    return min(hits)


class _Zero(_DiscreteK):
    def __init__(self):
        super().__init__(np.zeros(4), TS)


@pytest.mark.parametrize("output_dt", [1e-3, 0.05])
def test_sampled_loop_locates_a_fall_inside_the_step(output_dt):
    """A pendulum left alone falls: the event time is where |theta| reaches the limit (DOP853 with
    an event function, and the compiled engine's located event), not the next output point."""
    tr = simulate_sampled(
        Loop(params=P4, controller=_Zero(), sample_time=TS, theta_limit=0.5),
        [0.1, 0, 0, 0],
        duration=3.0,
        output_dt=output_dt,
    )
    want, name = _held_segment_event(np.array([0.1, 0, 0, 0]), 0.0, 0.0, 0.5, math.inf)
    assert tr.event == name == "fell"
    assert abs(tr.event_time - want) < 1e-8  # at the output points it was up to output_dt late
    assert tr.t[-1] <= tr.event_time < tr.t[-1] + output_dt  # rows end at the last output point before it
    assert abs(tr.z[-1, 0]) <= 0.5
    eng = simulate(
        Loop(params=P4, controller=controllers.none(STATES), theta_limit=0.5),
        [0.1, 0, 0, 0],
        duration=3.0,
        output_dt=output_dt,
    )
    assert eng.event == "fell" and abs(eng.event_time - tr.event_time) < 1e-8
    np.testing.assert_allclose(tr.t, eng.t, atol=1e-12)
    # the linearised plant (advanced exactly by the matrix exponential) against the engine's
    lin = dict(params=P4, plant="linear", theta_limit=0.5)
    tl = simulate_sampled(Loop(controller=_Zero(), sample_time=TS, **lin), [0.1, 0, 0, 0], duration=3.0)
    el = simulate(Loop(controller=controllers.none(STATES), **lin), [0.1, 0, 0, 0], duration=3.0)
    assert tl.event == el.event == "fell" and abs(tl.event_time - el.event_time) < 1e-8


@pytest.mark.parametrize(
    ("z0", "x_limit"), [([0.6, 3.0, 0.29, 1.0], 0.5), ([0.25, 0.5, 0.2, 0.8], 0.32), ([0.1, 0.0, 0.2, 1.5], 0.4)]
)
def test_sampled_mpc_leaving_the_track_is_located_on_its_held_segment(z0, x_limit):
    """The MPC cannot keep the cart on the track: the event lies inside a held-force segment, at
    the time DOP853 with event functions finds from that segment's sample state and command."""
    mpc = linear_mpc(PLANT, TS, Q=Q, R=[[R]], N=20, u_max=5.0, x_max=0.3, theta_max=0.5)
    loop = Loop(params=P4, controller=mpc, u_max=5.0, sample_time=TS, theta_limit=math.pi / 2, x_limit=x_limit)
    tr = simulate(loop, z0, duration=2.0, output_dt=1e-3)
    assert tr.event == "left the track"
    k = int(np.searchsorted(tr.sample_t, tr.event_time, side="right")) - 1  # the segment's sample
    row = int(np.argmin(np.abs(tr.t - tr.sample_t[k])))
    assert abs(tr.t[row] - tr.sample_t[k]) < 1e-12 and tr.sample_t[k] < tr.event_time < tr.sample_t[k] + TS
    want, name = _held_segment_event(tr.z[row], tr.sample_u[k], tr.sample_t[k], math.pi / 2, x_limit)
    assert name == tr.event and abs(tr.event_time - want) < 1e-9
    assert np.all(np.abs(tr.z[:, 2]) <= x_limit) and tr.t[-1] <= tr.event_time


def test_sampled_loop_hand_over_at_the_first_sample_after_the_trajectory():
    """A tracker's law changes at a sample: with a trajectory end between samples the hand-over is
    the first sample instant at or after it."""
    from invpend.design.lqr import lqr
    from invpend.design.trajopt import Collocation, TVLQRTracker, tvlqr

    up = lqr(PLANT, Q=Q, R=[[R]])
    T = 0.1234
    rest = Collocation(np.linspace(0, T, 5), np.zeros((5, 4)), np.zeros(5), np.zeros((5, 4)), "", 0.0, "effort", P4)
    ctrl = TVLQRTracker(rest, tvlqr(rest, Q=Q, R=R, S_final=up.S, n_out=5), up.K, TS, u_max=10.0)
    tr = simulate(Loop(params=P4, controller=ctrl, sample_time=TS), [0.01, 0, 0, 0], duration=0.3)
    assert tr.switch_time == pytest.approx(math.ceil(T / TS) * TS, abs=1e-12)
    assert tr.status[int(round(tr.switch_time / TS)) - 1] == "tvlqr" and tr.status[-1] == "lqr"


def _shipped_of_type(*kinds):
    from invpend.app import scenarios

    shipped = scenarios.shipped()
    out = []
    for name in shipped:
        data, _ = scenarios.read_toml(name, shipped, "scenario", "shipped scenarios")
        if data.get("controller", {}).get("type") in kinds:
            out.append(name)
    return out


@pytest.mark.parametrize("name", _shipped_of_type("mpc"))
def test_shipped_mpc_scenarios_hold_the_limits(name):
    """On the nonlinear plant: the force never exceeds the motor limit, the cart stays on the
    track, the pendulum is caught; every sample has a solver status and a solve time."""
    from invpend.app import runner, scenarios

    sc = scenarios.load(name)
    raw = []

    class Recorder:  # the QP's own first moves, before any clipping (the loop and the MPC both clip)
        def __init__(self, inner):
            self.inner, self.Ts = inner, inner.Ts

        def reset(self):
            self.inner.reset()

        def __call__(self, t, z, r):
            step = self.inner(t, z, r)
            raw.append(step.u_raw)
            return step

    mpc = sc.loop.controller
    sc = dataclasses.replace(sc, loop=sc.loop.replace(controller=Recorder(mpc)))
    r = runner.run(sc)
    tr, loop = r.trajectory, r.scenario.loop
    assert loop.plant == "nonlinear" and math.isfinite(loop.u_max) and math.isfinite(loop.x_limit)
    assert tr.event is None and tr.t[-1] == pytest.approx(r.scenario.duration)
    assert np.max(np.abs(tr.u)) <= loop.u_max + 1e-12 and np.max(np.abs(tr.sample_u)) <= loop.u_max + 1e-12
    # the bound is hard in the QP: the plan itself meets it (to OSQP's tolerance), and it is active
    assert len(raw) >= len(tr.sample_t) and np.max(np.abs(raw)) <= mpc.design.u_max + 1e-4  # (and the linear run)
    assert np.max(np.abs(raw)) >= mpc.design.u_max - 1e-4 and mpc.design.u_max == loop.u_max
    assert np.max(np.abs(tr.z[:, 2])) <= loop.x_limit
    assert abs(tr.z[-1, 0]) < 1e-2
    import json

    s = json.loads(json.dumps(r.summary(), allow_nan=False))["solver"]
    assert s["samples"] == len(tr.sample_t) == round(r.scenario.duration / loop.sample_time)
    assert sum(s["status"].values()) == s["samples"] and s["solve_time_s"]["median"] > 0


def test_simulate_cli_reports_the_solver(tmp_path, capsys):
    import json

    from invpend.cli import main

    out = tmp_path / "run"
    assert main(["simulate", "mpc-constrained", "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert s["solver"]["status"] == {"solved": 500}
    assert s["scenario"]["controller"]["type"] == "mpc" and s["scenario"]["controller"]["horizon"] == 20
    assert (out / "diagram.png").stat().st_size > 5000 and (out / "response.png").stat().st_size > 5000
    rows = (out / "solver.csv").read_text().splitlines()
    assert rows[0] == "t,u,status,solve_time_s,step_time_s,max_slack,iterations" and len(rows) == 501
    assert all(int(r.split(",")[6]) >= 1 for r in rows[1:])  # OSQP iterates at least once per solve
    assert rows[1].split(",")[2] == "solved" and abs(float(rows[1].split(",")[1])) <= 5.0
    assert main(["simulate", "--list"]) == 0
    listed = capsys.readouterr().out
    assert all(n in listed for n in ("mpc-constrained", "nmpc-swing-up", "trajopt-swing-up"))


# --- nonlinear MPC (CasADi) ----------------------------------------------------------------------


def test_casadi_model_is_accelerations_core():
    """The CasADi prediction model is accelerations_core called on symbols: equal at random states to 1e-12."""
    from invpend.design.nmpc import casadi_dynamics
    from invpend.models.nonlinear import state_derivative

    rng = np.random.default_rng(7)
    for params in (P4, P4.replace(c=0.01, I=0.0)):
        for inp in ("force", "acceleration"):
            f = casadi_dynamics(params, input=inp)
            for _ in range(50):
                z = rng.uniform(-1, 1, 4) * [4.0, 10.0, 1.0, 3.0]
                u = rng.uniform(-20, 20)
                got = np.asarray(f(z, u)).ravel()
                want = state_derivative(params, z, u, input=inp)
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_rk4_prediction_converges_to_the_plant():
    """The RK4 map of the NMPC against the plant stepper (held force): fourth order in the step."""
    from invpend.design.nmpc import casadi_dynamics, rk4_map
    from invpend.sim.stepper import step

    f = casadi_dynamics(P4)
    z, u, Ts = np.array([2.5, -1.0, 0.1, 0.5]), 3.0, 0.05
    exact = step(z, u, Ts, P4, rtol=1e-12, atol=1e-13)
    errs = [np.max(np.abs(np.asarray(rk4_map(f, Ts, n)(z, u)).ravel() - exact)) for n in (1, 2, 4)]
    assert errs[0] < 1e-3 and 12 < errs[0] / errs[1] < 20 and 12 < errs[1] / errs[2] < 20


@pytest.mark.parametrize("name", _shipped_of_type("nmpc", "tvlqr"))
def test_shipped_nmpc_scenarios_swing_up_within_the_limits(name):
    from invpend.app import runner, scenarios

    r = runner.run(scenarios.load(name))
    tr, loop = r.trajectory, r.scenario.loop
    assert loop.plant == "nonlinear" and math.isfinite(loop.u_max) and math.isfinite(loop.x_limit)
    assert tr.event is None
    assert np.max(np.abs(tr.u)) <= loop.u_max + 1e-12
    assert np.max(np.abs(tr.z[:, 2])) <= loop.x_limit
    s = r.summary()
    import json

    json.dumps(s, allow_nan=False)  # strict JSON: no inf for the unlimited angle, no NaN slack
    assert abs(r.scenario.z0[0]) > 3.0  # from hanging down
    assert s["swing_up"]["swing_up_time"] is not None and s["swing_up"]["swing_up_time"] < r.scenario.duration - 1
    assert abs(s["final_state"]["theta"]) < 1e-2
    assert s["solver"]["samples"] == round(r.scenario.duration / loop.sample_time)
    if loop.controller.kind == "nmpc":  # initialised before t = 0: every sample is a warm solve
        pre = s["solver"]["prepared_before_start"]
        assert pre["status"] == "Solve_Succeeded" and pre["iterations"] >= 1 and pre["time_s"] > 0
        assert 1 <= np.max(tr.iterations) <= loop.controller.max_iter


# --- trajectory optimisation + TVLQR ----------------------------------------------------------------


@pytest.fixture(scope="module")
def swing_up_traj():
    from invpend.design.trajopt import collocate_swing_up

    return {n: collocate_swing_up(P4, N=n, duration=2.0, u_max=10.0, x_max=0.8) for n in (30, 60)}


def test_collocation_satisfies_the_dynamics(swing_up_traj):
    """The collocation equations hold to IPOPT's tolerance, and the knots agree with an independent
    integration (scipy DOP853 of the one dynamics, the force linear between knots) interval by interval,
    the error falling at the scheme's order (Hermite-Simpson: local error O(h^5))."""
    from scipy.integrate import solve_ivp

    from invpend.models.nonlinear import state_derivative

    worst = {}
    for n, tr in swing_up_traj.items():
        assert tr.status == "Solve_Succeeded" and tr.max_defect < 1e-8
        assert np.max(np.abs(tr.u)) <= 10.0 + 1e-8 and np.max(np.abs(tr.z[:, 2])) <= 0.8 + 1e-8
        np.testing.assert_allclose(tr.z[0], [math.pi, 0, 0, 0], atol=1e-9)
        np.testing.assert_allclose(tr.z[-1], 0.0, atol=1e-9)
        errs = []
        for k in range(n):
            a, b = tr.t[k], tr.t[k + 1]
            sol = solve_ivp(
                lambda t, y, tr=tr: state_derivative(P4, y, tr.input(t)), (a, b), tr.z[k], method="DOP853",
                rtol=1e-12, atol=1e-12,
            )  # fmt: skip
            errs.append(np.max(np.abs(sol.y[:, -1] - tr.z[k + 1])))
        worst[n] = max(errs)
    assert worst[60] < 1e-3
    assert worst[30] / worst[60] > 12  # about 2^5 = 32 asymptotically


def test_tvlqr_riccati_at_an_equilibrium_is_the_lqr():
    """Along the trajectory 'upright at rest' the backward Riccati solution stays at the algebraic one."""
    from invpend.design.lqr import lqr
    from invpend.design.trajopt import Collocation, tvlqr

    up = lqr(PLANT, Q=Q, R=[[R]])
    rest = Collocation(np.linspace(0, 1, 5), np.zeros((5, 4)), np.zeros(5), np.zeros((5, 4)), "", 0.0, "effort", P4)
    g = tvlqr(rest, Q=Q, R=R, S_final=up.S, n_out=5)
    np.testing.assert_allclose(g.S, np.broadcast_to(up.S, g.S.shape), rtol=1e-6)
    np.testing.assert_allclose(g.K, np.broadcast_to(up.K, g.K.shape), rtol=1e-6)


@pytest.mark.parametrize("scale", [1.1, 0.9])
def test_tvlqr_tracks_under_a_10_percent_mass_error(swing_up_traj, scale):
    """Designed on the nominal model, run on a plant with cart and pendulum 10 % heavier / lighter."""
    from invpend.design.lqr import lqr
    from invpend.design.trajopt import TVLQRTracker, tvlqr

    traj = swing_up_traj[60]
    up = lqr(PLANT, Q=Q, R=[[R]])
    ctrl = TVLQRTracker(traj, tvlqr(traj, Q=Q, R=R, S_final=up.S), up.K, 0.005, u_max=10.0)
    plant = P4.replace(M=P4.M * scale, m=P4.m * scale, I=P4.I * scale)
    loop = Loop(params=plant, controller=ctrl, u_max=10.0, sample_time=0.005, theta_limit=math.inf, x_limit=0.8)
    tr = simulate(loop, [math.pi, 0, 0, 0], duration=3.0, output_dt=0.005)
    assert tr.event is None
    during = tr.t < traj.duration
    ref = np.array([traj.state(t) for t in tr.t[during]])
    assert np.max(np.abs(tr.z[during, 0] - ref[:, 0])) < 0.1  # rad, along the whole swing
    assert np.max(np.abs(tr.z[during, 2] - ref[:, 2])) < 0.05  # m
    assert tr.switch_time == pytest.approx(traj.duration, abs=0.005)
    assert abs(math.remainder(tr.z[-1, 0], 2 * math.pi)) < 1e-2 and abs(tr.z[-1, 1]) < 5e-2
    assert np.max(np.abs(tr.u)) <= 10.0 + 1e-12 and np.max(np.abs(tr.z[:, 2])) <= 0.8


@pytest.mark.parametrize(
    ("module", "name"), [("osqp", "mpc-constrained"), ("casadi", "nmpc-swing-up"), ("casadi", "trajopt-swing-up")]
)
def test_simulate_without_the_extra_is_one_line(monkeypatch, capsys, module, name):
    from invpend.cli import main

    monkeypatch.setitem(sys.modules, module, None)  # import now raises ImportError
    assert main(["simulate", name, "--out", "/nonexistent/never-written"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.endswith(install_command("mpc")) and "Traceback" not in err


def test_export_gains_refuses_an_optimiser(capsys):
    from invpend.cli import main

    assert main(["export-gains", "mpc-constrained"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no gains to export" in err


def test_mpc_study_pieces(tmp_path):
    """The study's region-of-attraction, constraint and solve-time pieces on a tiny grid (the full
    study is `invpend mpc-study`); their figures are real images."""
    from invpend.documents import mpc_study as st
    from invpend.plotting import mpc as pm
    from invpend.writers import outputs

    roa = st.roa_comparison(theta0=[0.0, 0.3], x0=[0.0], duration=1.0)
    assert len(roa.caught) == 3
    for grid in roa.caught.values():  # upright at rest is caught; 0.3 rad with 5 N is beyond anyone's reach
        assert grid.shape == (1, 2) and grid[0, 0] and not grid[0, 1]
    assert st.roa_summary(roa)["caught_fraction"] == {k: 0.5 for k in roa.caught}
    runs = st.constrained_runs()
    for tr in runs.values():
        assert np.max(np.abs(tr.u)) <= 5.0 + 1e-12 and tr.event is None
    times = st.solve_time_summary({"mpc": runs["linear MPC"]})
    assert times["mpc"]["samples"] == 500 and times["mpc"]["median_s"] > 0
    written = outputs.write_all(
        tmp_path,
        {
            "roa.png": outputs.figure_writer(lambda: pm.roa_figure(roa)),
            "constraints.png": outputs.figure_writer(lambda: pm.constraint_trace_figure(runs)),
            "times.png": outputs.figure_writer(lambda: pm.solve_time_figure({"mpc": runs["linear MPC"]})),
        },
    )
    for p in written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10000


def test_minimum_time_collocation_is_faster_and_within_the_limits(swing_up_traj):
    from invpend.design.trajopt import collocate_swing_up
    from invpend.errors import DesignError

    fast = collocate_swing_up(P4, N=30, objective="time", duration=1.5, u_max=10.0, x_max=0.8)
    assert fast.status == "Solve_Succeeded" and fast.max_defect < 1e-8
    assert fast.duration < swing_up_traj[30].duration  # than the 2 s minimum-effort one, same limits
    assert np.max(np.abs(fast.u)) == pytest.approx(10.0, abs=1e-6)  # minimum time uses the whole motor
    assert np.max(np.abs(fast.z[:, 2])) <= 0.8 + 1e-8
    with pytest.raises(DesignError, match="did not converge"):  # one line, not a CasADi traceback
        collocate_swing_up(P4, N=30, objective="time", duration=1.5, u_max=5.0, x_max=0.3)


def test_report_solver_section():
    """`invpend report` on an MPC scenario: status counts, solve-time and iteration statistics, the
    real-time margin and the constraints against their limits, with the solver and constraint
    figures; the numbers are the run's own record, recomputed here from the per-sample arrays."""
    from invpend.app import runner, scenarios
    from invpend.documents import report
    from invpend.writers import run_outputs

    run = runner.run(scenarios.load("mpc-constrained"), duration=1.0)
    tr, s = run.trajectory, run.summary()
    sv = s["solver"]
    assert sv["samples"] == 100 and sv["status"] == {"solved": 100}
    assert sv["iterations"]["max"] == int(np.max(tr.iterations)) and np.all(tr.iterations >= 1)
    assert sv["real_time_margin"]["worst_s"] == pytest.approx(TS - np.max(tr.step_time))
    assert sv["real_time_margin"]["samples_over_Ts"] == int(np.sum(tr.step_time >= TS))
    rep = report.Report()
    report._solver_section(rep, tr, sv)
    md, _ = rep.markdown()
    assert "#### Solver" in md and "| solved | 100 | 100.0 |" in md
    assert f"| iterations | {np.median(tr.iterations):.5g} | - | {np.max(tr.iterations)} |" in md
    assert f"| max \\|u\\| [N] | {tr.max_abs_u:.5g} | 5 | yes |" in md
    assert "| max \\|x\\| [m] (track) |" in md and "| samples over Ts |" in md
    figs = {o.name: o for o in run_outputs.outputs(run, s) if o.in_report}
    assert {"solver.png", "constraints.png"} <= set(figs)
    import io

    for name in ("solver.png", "constraints.png"):
        buf = io.BytesIO()
        figs[name].make().savefig(buf, format="png", dpi=50)
        assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n" and len(buf.getvalue()) > 10000
    assert "mpc-constrained" in report.default_scenarios()  # the extra is installed here


def test_retune_keeps_the_workspace_and_equals_a_fresh_build():
    """LinearMPC.retune: new weights and limits with the same QP sparsity update the OSQP workspace
    in place (no new setup); a new soft bound changes the structure and sets up afresh. Either way
    the moves equal those of a controller built from scratch on the new design."""
    z = np.array([0.15, -0.2, 0.1, 0.3])
    mpc = _tight(N=15, u_max=5.0, x_max=0.3)
    first = mpc.solve(z).u
    for kw, setups in (
        (dict(Q=np.diag([20.0, 2.0, 5.0, 1.0]), R=[[0.3]], u_max=3.0, x_max=0.25), 1),
        (dict(Q=Q, R=[[R]], u_max=4.0, x_max=0.3, theta_max=0.2), 2),
    ):
        d = mpc_design(PLANT, TS, N=15, **kw)
        assert mpc.retune(d) is mpc and mpc.setups == setups
        fresh = LinearMPC(d, eps=1e-10, polish=True, max_iter=100000)
        for zz in (z, z * 0.5, -z):
            a, b = mpc.solve(zz), fresh.solve(zz)
            assert a.status == b.status == "solved" and abs(a.u - b.u) < 1e-7
    assert abs(mpc.solve(z).u - first) > 1e-3  # the retuned controller is really another one


def test_nmpc_retune_without_rebuilding_equals_a_fresh_build():
    from invpend.design.nmpc import NMPCWeights, NonlinearMPC

    z = np.array([2.8, 0.5, 0.1, 0.0])
    kw = dict(N=12, substeps=1, max_iter=200)
    a = NonlinearMPC(P4, 0.05, u_max=10.0, x_max=0.7, **kw)
    solver = a._solver
    w = NMPCWeights(theta=20.0, rate=0.2, x=2.0, v=0.05, u=0.02, terminal_factor=10.0)
    a.retune(weights=w, u_max=6.0, x_max=0.5)
    assert a._solver is solver and a.gains["u_max"] == 6.0
    b = NonlinearMPC(P4, 0.05, u_max=6.0, x_max=0.5, weights=w, **kw)
    sa, sb = a(0.0, z, 0.0), b(0.0, z, 0.0)
    assert sa.status == sb.status == "Solve_Succeeded"
    assert abs(sa.u - sb.u) < 1e-8 and abs(sa.u) <= 6.0 + 1e-9


def test_mpc_is_generic_in_the_plant_input():
    """A plant driven through an input gain k (a DC motor's volts: F = k V, B_V = k B_F) gets the
    same MPC in its own unit: with R_V = k^2 R_F and u_max_V = u_max_F / k the plans are the same
    forces, u_V = u_F / k, also with the bound active; the record names the input and its unit."""
    import control

    k = 1.7
    A, B = np.asarray(PLANT.A), np.asarray(PLANT.B)
    volt = control.ss(A, k * B, np.eye(4), np.zeros((4, 1)), states=list(STATES), inputs=["V"])
    dF = mpc_design(PLANT, TS, N=20, Q=Q, R=[[R]], u_max=5.0, x_max=0.3)
    dV = mpc_design(volt, TS, N=20, Q=Q, R=[[R * k * k]], u_max=5.0 / k, x_max=0.3)
    assert dV.input == "V" and dV.input_unit == "V" and dF.input_unit == "N"
    np.testing.assert_allclose(dV.K * k, dF.K, rtol=1e-9)
    F = LinearMPC(dF, eps=1e-10, polish=True, max_iter=100000)
    V = LinearMPC(dV, eps=1e-10, polish=True, max_iter=100000)
    assert "|u| <= 2.94118 V" in V.gains["diagram"] and V.gains["input_unit"] == "V"
    for z in ([0.02, 0, 0, 0], [0.2, 0, 0.05, 0]):  # the bound inactive, then active
        sf, sv = F.solve(z), V.solve(z)
        assert abs(sv.u * k - sf.u) < 1e-7
    assert abs(sf.u) == pytest.approx(5.0)


def test_mpc_on_the_shipped_motor_plant_is_in_volts():
    """The DC-motor scenario with an MPC: built from the plant's voltage model, no special case; the
    bound and the record are in volts."""
    import tomllib
    from importlib import resources

    from invpend.app import scenarios

    text = resources.files("invpend").joinpath("data", "scenarios", "motor-lqr.toml").read_text(encoding="utf-8")
    data = tomllib.loads(text)
    data["controller"] = {"type": "mpc", "q_diag": [10.0, 1.0, 10.0, 1.0], "r": 0.1, "horizon": 10}
    data["sampling"] = {"time": 0.02}
    sc = scenarios.parse(data, name="motor-mpc")
    d = sc.loop.controller.design
    assert d.input == "V" and d.input_unit == "V" and d.u_max == data["actuator"]["max_voltage"]
    assert sc.loop.controller.gains["diagram"].splitlines()[-1].startswith("|u| <= 6 V")


def test_a_run_does_not_depend_on_the_runs_before_it_with_the_same_controller():
    """OSQP adapts its step size rho as it solves; reset() puts it back, so a run of one controller
    object equals the same run of a freshly built one bit for bit, whatever ran before (the tuner
    runs one MPC on many plants; the report bisects the caught angle with it)."""
    from invpend.app import scenarios

    used = scenarios.load("mpc-constrained")
    kw = dict(duration=used.duration, output_dt=used.output_dt, rtol=used.rtol, atol=used.atol)
    for z0 in (used.z0, [0.0, 0.0, 0.15, 0.0]):  # runs that leave OSQP's rho elsewhere
        simulate(used.loop, z0, **kw)
    again = simulate(used.loop, used.z0, **kw)
    fresh = scenarios.load("mpc-constrained")
    first = simulate(fresh.loop, fresh.z0, **kw)
    np.testing.assert_array_equal(again.z, first.z)
    np.testing.assert_array_equal(again.u, first.u)
