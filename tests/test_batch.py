"""Issue 6: the batch engine, the sweeps, interruption and Dask."""

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from invpend.app import sweep_plan, sweeps
from invpend.cli import main
from invpend.design import controllers
from invpend.design.lqr import lqr
from invpend.models import linear
from invpend.models.nonlinear import state_derivative
from invpend.params import PRESETS
from invpend.sim import batch, engine
from invpend.sim.blocks import Loop
from invpend.sim.loop import largest_caught_angle, simulate, to_control
from invpend.sim.settings import ATOL, RTOL, STATES

from .conftest import require

P4 = PRESETS["problem4"]
K = lqr(linear.linearize(P4)).K
LQR = controllers.state_feedback(K, STATES)


def test_batch_runs_are_the_single_run_engine():
    rng = np.random.default_rng(3)
    z0 = np.column_stack([rng.uniform(-0.4, 0.4, 6), rng.uniform(-1, 1, 6), np.zeros(6), np.zeros(6)])
    plist = [P4.replace(m=0.12 * (1 + 0.2 * k)) for k in range(6)]
    clist = [LQR, LQR, LQR, controllers.state_feedback(1.2 * K, STATES), LQR, LQR]
    res = batch.simulate_many(clist, z0, params=plist, duration=5.0, n_out=51, u_max=8.0)
    for i in range(6):
        one = simulate(Loop(params=plist[i], controller=clist[i], u_max=8.0), z0[i], duration=5.0, output_dt=0.1)
        # saturated at 8 N: a kink may flip one step decision between the lanes' sine and libm's (see
        # test_batch_lanes_refill_...), after which the runs differ by the integrator's error, not 1e-12
        np.testing.assert_allclose(res.z[i], one.z, rtol=0, atol=1e-7)
    assert res.z.shape == (6, 51, 4) and res.u.shape == (6, 51)
    assert np.max(np.abs(res.u)) == pytest.approx(8.0)  # saturated runs


def test_batch_final_states_agree_with_python_control():
    z0 = np.array([[0.3, 0, 0, 0], [-0.45, 0.5, 0, 0]])
    res = batch.simulate_many(LQR, z0, params=P4, duration=10.0)
    sys = to_control(Loop(params=P4, controller=LQR))
    T = np.linspace(0, 10, 101)
    for i in range(2):
        r = control.input_output_response(
            sys, T, np.zeros((2, T.size)), X0=z0[i], solve_ivp_kwargs=dict(rtol=1e-11, atol=1e-13, method="DOP853")
        )
        assert np.max(np.abs(r.outputs[:4, -1] - res.z[i, -1])) < 1e-6


def test_a_sliver_left_of_the_run_is_stepped_not_an_underflow():
    """batch_core with a largest step h_max (simulate_many passes none) that binds from the first step:
    2143 steps of 1/2143 s end 3.3e-16 s short of 1 s, a sliver shorter than the smallest step.  As
    scipy, the step proposed is tested against the smallest step, not the step cut to the run's end:
    the sliver is one more step (the runs stopped there as a step size underflow)."""
    h_max, t = 1 / 2143, 0.0
    full = 0
    while 1.0 - t > h_max:  # the steps of h_max before the end, and what they leave
        t += h_max
        full += 1
    assert full == 2143 and 1.0 - t < engine.H_MIN_REL  # the case occurs
    z0 = np.array([[0.3, 0, 0, 0], [-0.2, 0.4, 0, 0]])
    pars = np.array([[P4.M, P4.m, P4.b, P4.l, P4.I, P4.g, P4.c]] * 2)
    t_out = np.linspace(0.0, 1.0, 11)
    opts = engine.Options(1.0, t_out, float(RTOL), float(ATOL), h_max, np.pi / 2, np.inf)
    Y, U, ev, ev_t, steps = engine.batch_core(pars, batch._stack([LQR, LQR]), z0, True, np.inf, 0.0, opts)
    assert ev.tolist() == [0, 0] and steps.tolist() == [full + 1] * 2
    f = lambda t, z: state_derivative(P4, z, float(-K[0] @ z))  # noqa: E731
    for i in range(2):
        ref = solve_ivp(f, (0, 1), z0[i], method="DOP853", rtol=1e-12, atol=1e-14, t_eval=t_out).y.T
        assert np.max(np.abs(Y[i] - ref)) < 1e-9


def test_falls_are_per_run():
    res = batch.simulate_many(LQR, [[0.2, 0, 0, 0], [1.4, 0, 0, 0]], params=P4, duration=12.0, u_max=5.0)
    assert list(res.event) == ["", "fell"]
    assert res.caught().tolist() == [True, False] and np.isfinite(res.event_time[1])


def small(kind, table, scenario=None):
    return {
        "kind": kind,
        "scenario": scenario or {"controller": {"type": "lqr"}, "simulation": {"duration": 8.0}},
        kind: table,
    }


def test_roa_matches_the_bisection_of_the_single_run_engine():
    job = sweeps.plan(small("roa", {"theta": [-0.6, 0.6, 25], "theta_dot": [0, 0, 1], "max_force": 5.0}))
    res = sweeps.run(job)
    s = sweeps.summarize(res)["region_of_attraction"]
    grid_best = s["scenario, max force 5 N"]["largest_caught_abs_theta0_at_theta_dot_0"]
    exact = largest_caught_angle(Loop(params=P4, controller=LQR, u_max=5.0), duration=8.0)
    assert grid_best <= exact < grid_best + 0.05 + 1e-9  # the grid step is 0.05 rad
    assert s["scenario, max force none"]["at_the_grid_edge"]


def test_robustness_reports_fractions_distributions_and_sensitivity():
    job = sweeps.plan(small("robustness", {"samples": 60, "seed": 2, "spread": {"I": 0.9, "m": 0.1}}))
    res = sweeps.run(job)
    s = sweeps.summarize(res)
    assert s["stable_fraction"] == 1.0 and s["finished"] == 60
    assert set(s["sensitivity"]["spearman_rho_with_settling_time"]) == {"I", "m"}
    assert s["linear_view"]["slowest_closed_loop_pole_real_part"]["max"] < 0
    assert s["linear_view"]["phase_margin_deg_min"] > 30
    # same seed, same draws
    again = sweeps.plan(small("robustness", {"samples": 60, "seed": 2, "spread": {"I": 0.9, "m": 0.1}}))
    np.testing.assert_array_equal(again.rows(0, 60).pars, job.rows(0, 60).pars)
    # any chunk is made from the seed and its own position: rows 25..59 alone are rows 25..59 of all
    np.testing.assert_array_equal(job.rows(25, 60).pars, job.rows(0, 60).pars[25:])


def test_a_heavier_pendulum_than_designed_is_still_caught():
    # the seeds' two inertias: the LQR designed for I = 0.0014 on the I = 0.014 plant
    res = batch.simulate_many(LQR, [0.2, 0, 0, 0], params=PRESETS["problem4-pid"], duration=10.0)
    assert res.caught().all()


def test_gain_sweep_finds_a_stable_best():
    job = sweeps.plan(small("gains", {"design": "lqr", "q_theta": [1, 50, 3], "r": [0.1, 1, 3]}))
    s = sweeps.summarize(sweeps.run(job))
    assert s["stable_fraction"] == 1.0 and s["best"]["settling_time"] > 0
    pid = sweeps.plan(small("gains", {"design": "pid", "kp": [0, 100, 3], "kd": [0, 30, 3]}))
    sp = sweeps.summarize(sweeps.run(pid))
    # an angle-only PID never brings the cart to rest (T2's pole at 0): no grid point counts as caught
    assert sp["stable_fraction"] == 0.0


class _Interrupt:
    """A progress bar that presses Ctrl-C (a real SIGINT to this process) after the first chunk."""

    def __init__(self):
        self.n = 0

    def update(self, k):
        import os
        import signal

        self.n += k
        if self.n == k:
            os.kill(os.getpid(), signal.SIGINT)


def test_interrupted_sweeps_keep_what_finished(monkeypatch):
    monkeypatch.setattr(sweep_plan, "CHUNK", 10)
    job = sweeps.plan(small("robustness", {"samples": 35, "seed": 1}))
    res = sweeps.run(job, progress=_Interrupt())
    assert res.interrupted and res.finished == 10
    assert len(sweeps.table(res)) == 10 and sweeps.summarize(res)["interrupted"]


def test_dask_local_cluster_gives_the_same_results(monkeypatch, tmp_path):
    distributed = require("dask.distributed", "the dask extra")
    require("pyarrow", "the parquet extra: the workers write the chunks")
    monkeypatch.setattr(sweep_plan, "CHUNK", 20)
    job = sweeps.plan(small("robustness", {"samples": 60, "seed": 5}))
    local = sweeps.run(job)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with distributed.Client(cl) as client:
            remote = sweeps.run(job, client=client)
            assert sweeps.table(local) == sweeps.table(remote) and remote.finished == 60
            # issue 12: the workers write the chunks
            on_disk = sweeps.run(job, client=client, folder=tmp_path / "r", spec_data={"x": 1})
            assert len(list((tmp_path / "r").glob("part-*.parquet"))) == len(sweeps.chunks(job)) == 3
            assert sweeps.table(on_disk) == sweeps.table(local)


BAD = [
    ({"kind": "tornado"}, "kind must be one of"),
    ({"scenario": {}}, "missing key 'kind'"),
    (small("roa", {"theta": [1, 0, 5]}), "roa.theta must be"),
    (small("roa", {"controllers": ["mpc"]}), "unknown controller"),
    (small("robustness", {"spread": {"g": 0.1}}), "unknown key 'robustness.spread.g'"),
    (small("robustness", {"samples": 0}), "robustness.samples"),
    ({"kind": "roa", "scenario": {"sampling": {"time": 0.01}}}, "continuous LTI"),
]


@pytest.mark.parametrize("data,match", BAD)
def test_bad_specs(data, match):
    from invpend.app.scenarios import ScenarioError

    with pytest.raises(ScenarioError, match=match):
        sweeps.plan(data)


def test_sweep_cli(capsys, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'kind = "gains"\n[scenario]\ncontroller = { type = "lqr" }\nsimulation = { duration = 5.0 }\n'
        "[gains]\nq_theta = [1, 10, 2]\nr = [0.5, 1, 2]\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--json"]) == 0
    import json

    assert json.loads(capsys.readouterr().out)["finished"] == 4
    assert sorted(p.name for p in out.iterdir()) == ["gains.png", "results.csv", "summary.json"]
    assert (out / "results.csv").read_text().splitlines()[0].startswith("q_theta,r,caught")
    assert main(["sweep", "--list"]) == 0 and "robustness" in capsys.readouterr().out
    assert main(["sweep", "gains", "--workers", "0", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_the_lanes_sine_and_cosine_agree_with_numpy():
    """The batch engine's vectorisable sin/cos (engine.sincos) against numpy's, to 1.2e-16 absolute."""
    from numba import njit

    from invpend.sim import engine

    @njit(error_model="numpy")
    def both(x, s, c):
        for i in range(x.shape[0]):
            s[i], c[i] = engine.sincos(x[i])

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-4, 4, 20000), rng.uniform(-1e5, 1e5, 20000), np.arange(-400, 401) * np.pi / 4,
                        [0.0, -0.0, 1e-300, engine.SINCOS_RANGE]])  # fmt: skip
    s, c = np.empty_like(x), np.empty_like(x)
    both(x, s, c)
    assert np.max(np.abs(s - np.sin(x))) <= 1.2e-16
    assert np.max(np.abs(c - np.cos(x))) <= 1.2e-16


def test_batch_lanes_refill_and_events_match_the_single_run_engine():
    """More runs than a thread's lanes, some falling part-way (events located per lane), a PID
    controller with a state: every run's outputs and event time are the single-run engine's.

    The lanes' sine differs from libm's by up to an ulp.  Smooth loops agree to 1e-12 (measured
    3e-14); with saturation a kink can flip one step's accept/reject decision (measured: one run
    took 284 steps in the batch, 285 alone), after which the two differ by the integrator's local
    error (measured 6.2e-9 at rtol 1e-10), hence 1e-7 there."""
    from invpend.design.pid import PID
    from invpend.sim import engine

    p = PRESETS["problem4-pid"]
    pid = controllers.angle_pid(PID(100, 1, 30), STATES)
    R = engine.LANES + 5
    z0 = np.zeros((R, 4))
    z0[:, 0] = np.linspace(-1.2, 1.2, R)
    for u_max, tol in ((np.inf, 1e-12), (15.0, 1e-7)):
        res = batch.simulate_many(pid, z0, params=p, duration=3.0, n_out=31, u_max=u_max)
        if np.isfinite(u_max):  # the 15 N motor cannot catch the widest angles
            assert (res.event == "fell").any() and (res.event == "").any()
        for i in range(R):
            one = simulate(Loop(params=p, controller=pid, u_max=u_max), z0[i], duration=3.0, output_dt=0.1)
            k = len(one.t)
            np.testing.assert_allclose(res.z[i, :k], one.z, rtol=0, atol=tol)
            assert np.all(np.isnan(res.z[i, k:]))
            assert res.event[i] == (one.event or "")
            if one.event:
                assert abs(res.event_time[i] - one.event_time) < max(tol, 1e-12)


def test_a_slow_dask_shutdown_does_not_fail_a_finished_sweep():
    # under load distributed's close raises TimeoutError after the results are in (seen at load 20+)
    from invpend.cli.sweep import _close_dask

    closed = []

    class Slow:
        def close(self, timeout=None):
            closed.append(timeout)
            raise TimeoutError("timed out")

    _close_dask(Slow(), Slow())
    assert len(closed) == 2

    class Interrupted:
        def close(self, timeout=None):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # Ctrl-C still is one
        _close_dask(Interrupted(), None)


@pytest.mark.parametrize("n", [1, 2, 7])
def test_the_controller_matrices_are_one_array_type_for_one_controller_or_many(n):
    """batch_core is compiled for C-ordered writable float arrays: a shared controller's matrices
    (a broadcast, copied) must be that type like a list's (np.stack), or the voltage plant's in-place
    scaling fails and numba compiles another variant (F- and A-ordered copies of a broadcast did)."""
    shared = batch._stack([LQR] * n)
    listed = batch._stack(
        [LQR] + [controllers.state_feedback(1.1 * K, STATES) for _ in range(n - 1)] if n > 1 else [LQR]
    )
    for S in (shared, listed):
        assert S.flags.c_contiguous and S.flags.writeable and S.dtype == np.float64 and S.shape[0] == n
    np.testing.assert_array_equal(shared[0], listed[0])
