"""The DC-motor / voltage-input plant through the scenario spec, simulate, sweep and export-gains.

Physics (derived in :class:`invpend.params.Motor`): the armature circuit V = R i + Ke w_m
(inductance neglected), motor torque Kt i, an ideal gearbox (pinion torque N Kt i, w_m = N w_p)
and a rigid belt or rack (x' = r w_p) give the cart force

    F = N Kt i / r = (N Kt/(R r)) V - (N^2 Kt Ke/(R r^2)) x'

so the voltage-driven plant is the force-driven one with b' = b + N^2 Kt Ke/(R r^2), driven by
(N Kt/(R r)) V.  The tests check that closed form against the power balance and against a
simulation that keeps the armature current as a state (scipy, small inductance), then that every
path (engine, sampled loop, batch, linear model, export) is that plant.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from scipy import integrate

from invpend.app import scenarios
from invpend.cli import main
from invpend.models.nonlinear import accelerations_core
from invpend.params import Motor, Params
from invpend.specs.base import ScenarioError

from .conftest import require

# Quanser IP02 drive (the shipped motor-lqr scenario's): R [ohm], Kt [N m/A], Ke [V s/rad], N [-], r [m]
IP02 = dict(R=2.6, Kt=7.68e-3, Ke=7.68e-3, N=3.71, r=6.35e-3)


def _gain(R, Kt, Ke, N, r):
    return N * Kt / (R * r)


def _damping(R, Kt, Ke, N, r):
    return N**2 * Kt * Ke / (R * r**2)


def test_motor_force_obeys_the_power_balance():
    """With Kt = Ke (SI), the mechanical power F x' equals the electrical power V i less the
    copper loss R i^2: this fixes the back-EMF's sign and the powers of N and r."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        R, K, N, r = rng.uniform(0.5, 5.0), rng.uniform(1e-3, 0.1), rng.uniform(1.0, 20.0), rng.uniform(3e-3, 0.03)
        V, xd = rng.uniform(-12, 12), rng.uniform(-2, 2)
        m = Motor(R=R, Kt=K, Ke=K, N=N, r=r)
        F = m.force_gain * V - m.damping * xd
        i = (V - K * N * xd / r) / R  # the armature current, w_m = N x'/r
        assert F * xd == pytest.approx(V * i - R * i * i, rel=1e-9, abs=1e-12)
        assert F == pytest.approx(N * K * i / r, rel=1e-9, abs=1e-12)


def _scenario(**plant_and_more) -> dict:
    base = {
        "plant": {"input": "voltage", "motor": dict(IP02)},
        "controller": {"type": "lqr", "q_diag": [10.0, 1.0, 10.0, 1.0], "r": 0.1},
        "actuator": {"max_voltage": 6.0},
        "initial": {"theta": 0.2},
        "simulation": {"duration": 3.0, "output_dt": 0.01},
        "analysis": {"compare_linear": False},
    }
    for k, v in plant_and_more.items():
        base[k] = base.get(k, {}) | v if isinstance(v, dict) and k != "controller" else v
    return base


def _force_equivalent(data: dict, gain: float, damping: float, K=None) -> dict:
    """The same loop as a force-input scenario: b' = b + damping, the controller's gains and the
    limit times the force gain (F = gain V)."""
    out = json.loads(json.dumps(data))
    plant = out["plant"]
    plant.pop("motor")
    plant["input"] = "force"
    plant["set"] = {"b": 0.1 + damping}  # problem4's b = 0.1 N s/m (seed 001), plus the back-EMF's
    v = out["actuator"].pop("max_voltage", None)
    if v is not None:
        out["actuator"]["max_force"] = gain * v
    c = out["controller"]
    if K is not None:  # a state-feedback gain: [N/unit] = gain [N/V] * [V/unit]
        out["controller"] = {"type": "gain", "K": [gain * k for k in K]}
        for key in ("tracking", "discrete", "observer"):
            if key in c:
                out["controller"][key] = c[key]
    elif c["type"] == "pid":
        out["controller"] = c | {k: gain * c[k] for k in ("kp", "ki", "kd")}
    return out


def test_the_motor_plant_is_the_force_plant_with_extra_damping_in_the_linear_model():
    from invpend.models.linear import matrices
    from invpend.params import PROBLEM4

    m = Motor(**IP02)
    v = matrices(PROBLEM4, input="voltage", motor=m)
    f = matrices(PROBLEM4.replace(b=PROBLEM4.b + _damping(**IP02)), input="force")
    np.testing.assert_allclose(v.A, f.A, rtol=1e-13, atol=0)
    np.testing.assert_allclose(v.B, _gain(**IP02) * f.B, rtol=1e-13, atol=0)
    assert m.force_gain == pytest.approx(_gain(**IP02), rel=1e-15)
    assert m.damping == pytest.approx(_damping(**IP02), rel=1e-15)
    # the IP02 numbers of the shipped scenario's comment
    assert round(m.force_gain, 3) == 1.726 and round(m.damping, 2) == 7.74


def _runs(data: dict, gain: float, damping: float, K=None):
    from invpend.sim.loop import simulate

    sv = scenarios.parse(data)
    sf = scenarios.parse(_force_equivalent(data, gain, damping, K=K))
    kw = dict(duration=sv.duration, output_dt=sv.output_dt, rtol=sv.rtol, atol=sv.atol)
    return sv, simulate(sv.loop, sv.z0, **kw), simulate(sf.loop, sf.z0, **kw)


@pytest.mark.parametrize(
    "extra",
    [
        {},  # continuous LQR, saturating at 6 V
        {
            "sampling": {"time": 0.01},
            "controller": {"type": "lqr", "q_diag": [10.0, 1.0, 10.0, 1.0], "r": 0.1, "discrete": True},
        },  # fmt: skip
        {"plant": {"model": "linear"}},
        {"disturbance": [{"kind": "pulse", "start": 0.5, "magnitude": 2.0, "width": 0.1}]},
    ],
    ids=["lqr", "digital-lqr", "linear-plant", "disturbance"],
)
def test_simulate_with_voltage_equals_the_force_plant_fed_the_equivalent_force(extra):
    g, beta = _gain(**IP02), _damping(**IP02)
    data = _scenario(**extra)
    K = list(scenarios.parse(data).design.K)  # [V/unit]; the force loop runs g K [N/unit] (digital: at the samples)
    sv, tv, tf = _runs(data, g, beta, K=K)
    assert tv.t.shape == tf.t.shape and tv.event is None and tf.event is None
    np.testing.assert_allclose(tv.z, tf.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g * tv.u, tf.u, rtol=0, atol=1e-9)
    assert np.max(np.abs(tv.u)) <= 6.0 * (1 + 1e-12)
    # the force the cart feels: the motor's gain V - damping x', plus the disturbance
    np.testing.assert_allclose(tv.column("F"), g * tv.u - beta * tv.z[:, 3] + tv.d, rtol=0, atol=1e-12)


def test_pid_in_volts_equals_the_force_pid_with_scaled_gains():
    g, beta = _gain(**IP02), _damping(**IP02)
    data = _scenario(controller={"type": "pid", "kp": 60.0, "ki": 1.0, "kd": 10.0})
    data["actuator"] = {}
    data["initial"] = {"theta": 0.05}
    data["simulation"]["duration"] = 1.0
    _, tv, tf = _runs(data, g, beta)
    np.testing.assert_allclose(tv.z, tf.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(g * tv.u, tf.u, rtol=0, atol=1e-9)


def test_the_voltage_loop_equals_a_simulation_with_the_armature_current_as_a_state():
    """Independent of Motor's closed form: scipy integrates the cart-pole with the current as a
    fifth state, L di/dt = V - R i - Ke N x'/r, F = N Kt i / r; with L -> 0 it must approach the
    voltage loop (error of order L/R)."""
    from invpend.sim.loop import simulate

    sv = scenarios.parse(_scenario(actuator={"max_voltage": 100.0}, simulation={"duration": 1.0}))
    tr = simulate(sv.loop, sv.z0, duration=1.0, output_dt=0.01, rtol=1e-11, atol=1e-13)
    p, K, Vmax = sv.loop.params, sv.design.K, 100.0
    R, Kt, Ke, N, r = (IP02[k] for k in ("R", "Kt", "Ke", "N", "r"))
    errors = []
    for L in (1e-4, 1e-5):

        def rhs(t, y, L=L):
            z, i = y[:4], y[4]
            V = float(np.clip(-K @ z, -Vmax, Vmax))
            F = N * Kt * i / r
            thdd, xdd = accelerations_core(p.M, p.m, p.b, p.l, p.I, p.g, p.c, z[0], z[1], z[3], F, True)
            return [z[1], thdd, z[3], xdd, (V - R * i - Ke * N * z[3] / r) / L]

        i0 = float(-K @ sv.z0) / R  # the current settles within L/R: start it there
        sol = integrate.solve_ivp(rhs, (0, 1.0), [*sv.z0, i0], method="Radau", t_eval=tr.t, rtol=1e-10, atol=1e-12)
        assert sol.success
        errors.append(np.max(np.abs(sol.y[:4].T - tr.z)))
    assert errors[1] < 2e-4 and errors[1] < errors[0] / 5, errors  # converges as L/R -> 0


def test_the_shipped_voltage_scenario_is_listed_and_respects_its_voltage_limit(capsys):
    assert main(["simulate", "--list"]) == 0
    assert "motor-lqr" in capsys.readouterr().out
    from invpend.app import runner

    sc = scenarios.load("motor-lqr")
    assert sc.loop.input == "voltage" and sc.loop.u_max == 6.0 and sc.design.motor == Motor(**IP02)
    run = runner.run(sc, duration=4.0)
    tr = run.trajectory
    assert tr.event is None and abs(tr.z[-1, 0]) < 1e-2
    peak = np.max(np.abs(tr.u))
    assert peak <= 6.0 * (1 + 1e-12) and peak == pytest.approx(6.0, rel=1e-9)  # the limit is reached and held
    s = run.summary()
    assert s["input_unit"] == "V" and s["voltage_limit"] == 6.0
    assert s["motor"]["force_gain_N_per_V"] == pytest.approx(_gain(**IP02))
    text = runner.format_summary(run, s)
    assert "limit ±6 V" in text and "max |u| = 6 V" in text


def test_export_gains_states_the_voltage_unit(capsys, tmp_path):
    assert main(["export-gains", "motor-lqr", "--format", "json"]) == 0
    d = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(c))
    assert d["input_unit"] == "V" and d["input"].startswith("V [V]") and d["voltage_limit"] == 6.0
    assert d["force_limit"] is None and d["motor"]["N"] == 3.71
    K = scenarios.load("motor-lqr").design.K
    np.testing.assert_allclose(d["K"], K, rtol=1e-15)
    out = tmp_path / "g.h"
    assert main(["export-gains", "motor-lqr", "--format", "c", "--out", str(out)]) == 0
    h = out.read_text()
    assert '#define INVPEND_INPUT_UNIT "V"' in h and "#define INVPEND_VOLTAGE_LIMIT 6.0f" in h
    assert "FORCE_LIMIT" not in h and "V [V]" in h
    assert main(["export-gains", "lqr-saturated", "--format", "c"]) == 0
    assert '#define INVPEND_INPUT_UNIT "N"' in capsys.readouterr().out


def test_lqr_in_volts_is_the_force_lqr_with_r_scaled():
    """LQR closed form: J = int z'Qz + R_V V^2 with F = g V is the force problem with
    R_F = R_V / g^2 (on the b' plant), so K_V = g K_F."""
    from invpend.design.lqr import lqr
    from invpend.models.linear import matrices
    from invpend.params import PROBLEM4

    g, beta = _gain(**IP02), _damping(**IP02)
    KV = scenarios.parse(_scenario()).design.K
    f = matrices(PROBLEM4.replace(b=PROBLEM4.b + beta), input="force")
    KF = lqr(f, Q=np.diag([10.0, 1.0, 10.0, 1.0]), R=[[0.1 / g**2]]).K
    np.testing.assert_allclose(KV, np.asarray(KF).ravel() / g, rtol=1e-9)


def test_mpc_designs_on_the_voltage_model_and_keeps_the_voltage_limit():
    require("osqp", "the mpc extra")
    from invpend.sim.loop import simulate

    data = _scenario(controller={"type": "mpc", "q_diag": [10.0, 1.0, 10.0, 1.0], "r": 0.1, "horizon": 15},
                     sampling={"time": 0.02}, simulation={"duration": 3.0})  # fmt: skip
    sc = scenarios.parse(data)
    assert sc.design.motor == Motor(**IP02)
    from scipy.linalg import expm

    from invpend.models.linear import matrices

    lin = matrices(sc.loop.params, input="voltage", motor=Motor(**IP02))  # the ZOH of the voltage model at Ts
    E = expm(np.block([[lin.A, lin.B], [np.zeros((1, 5))]]) * 0.02)
    np.testing.assert_allclose(sc.design.Phi, E[:4, :4], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.ravel(sc.design.Gamma), E[:4, 4], rtol=1e-10, atol=1e-14)
    tr = simulate(sc.loop, sc.z0, duration=3.0, output_dt=0.01)
    assert tr.event is None and abs(tr.z[-1, 0]) < 2e-2
    assert np.max(np.abs(tr.u)) <= 6.0 + 1e-9 and np.max(np.abs(tr.u)) > 5.0  # the hard bound is the 6 V


def test_a_robustness_sweep_runs_on_the_voltage_plant_as_simulate_does(tmp_path):
    from invpend.app import sweeps
    from invpend.sim import batch
    from invpend.sim.loop import simulate

    data = {
        "kind": "robustness",
        "scenario": {k: v for k, v in _scenario().items() if k in ("plant", "controller", "actuator", "simulation")},
        "robustness": {"samples": 6, "seed": 2, "spread": {"b": 0.5, "M": 0.2}, "theta0": 0.2},
    }
    job = sweeps.plan(data, "motor-sweep")
    assert job.input == "voltage" and job.motor == Motor(**IP02)
    rows = job.rows(0, 6)
    res = batch.simulate_many(rows.ctrls, rows.z0, params=rows.pars, duration=job.duration, n_out=31,
                              u_max=rows.u_max, input="voltage", motor=job.motor)  # fmt: skip
    base = scenarios.parse(_scenario())
    for i in range(6):  # each sampled plant: its mechanical b drawn, the back-EMF added on top
        p = Params(**dict(zip(("M", "m", "b", "l", "I", "g", "c"), rows.pars[i])))
        tr = simulate(base.loop.replace(params=p), rows.z0[i], duration=job.duration, output_dt=job.duration / 30)
        np.testing.assert_allclose(res.z[i], tr.z, rtol=0, atol=1e-8)
        np.testing.assert_allclose(res.u[i], tr.u, rtol=0, atol=1e-8)
    result = sweeps.run(job)
    s = sweeps.summarize(result)
    assert s["input_unit"] == "V" and s["finished"] == 6
    assert "peak input" in sweeps.format_summary(s) and " V" in sweeps.format_summary(s)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"plant": {"input": "voltage", "motor": None}}, "plant.input = 'voltage' needs a motor"),
        ({"plant": {"input": "force"}}, "plant.motor drives the voltage input"),
        ({"actuator": {"max_force": 5.0, "max_voltage": None}}, "limited in volts: actuator.max_voltage"),
        ({"plant": {"motor": {"R": 2.6}}}, "the motor needs Kt, Ke, N, r too"),
        ({"plant": {"motor": dict(IP02, R=-1.0)}}, "plant.motor.R must be > 0"),
    ],
)
def test_bad_motor_scenarios_are_one_line_errors(change, message):
    data = _scenario()
    for k, v in change.items():
        data[k] = {kk: vv for kk, vv in (data[k] | v).items() if vv is not None}
    with pytest.raises(ScenarioError) as e:
        scenarios.parse(data)
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


def test_voltage_limit_needs_the_voltage_input_and_optimisers_that_predict_force_refuse_it():
    data = _scenario()
    data["plant"] = {}
    with pytest.raises(ScenarioError, match="max_voltage limits the voltage input"):
        scenarios.parse(data)
    data = _scenario(controller={"type": "nmpc"}, sampling={"time": 0.05})
    with pytest.raises(ScenarioError, match="predicts with a force or acceleration input"):
        scenarios.parse(data)


def test_the_schema_knows_the_motor():
    from invpend.specs.scenario_spec import json_schema

    schema = json.dumps(json_schema())
    assert "max_voltage" in schema and "back-EMF constant [V s/rad]" in schema and math.isfinite(6.0)


def test_energy_swing_up_runs_on_the_voltage_plant_within_its_limit():
    """The swing-up law asks the force plant (back-EMF in b) for a force, the loop turns it into
    volts and clips at 12 V; it swings up from hanging and hands over to the LQR in volts."""
    from invpend.app import runner

    data = tomllib.loads(scenarios.shipped()["swing-up"].read_text())
    data["plant"] = {"preset": "problem4", "input": "voltage", "motor": dict(IP02)}
    data["actuator"] = {"max_voltage": 12.0}
    run = runner.run(scenarios.parse(data, name="swing-up-volts"))
    tr, s = run.trajectory, run.summary()
    assert tr.event is None and s["swing_up"]["swing_up_time"] is not None and tr.switch_time is not None
    assert np.max(np.abs(tr.u)) <= 12.0 * (1 + 1e-12)
    assert "peak voltage" in runner.format_summary(run, s)
    # the swing-up entry names its input as the plant's: volts, not a force
    su = s["swing_up"]
    assert "peak_force" not in su and "force_limit" not in su
    # the largest voltage: the catching LQR's first, at the hand-over (between two output rows), or a sampled one
    z, K = tr.switch_state, np.ravel(s["design"]["K"])
    first = abs(float(K @ np.r_[np.arctan2(np.sin(z[0]), np.cos(z[0])), z[1:]]))
    assert su["voltage_limit"] == 12.0 and su["peak_voltage"] == pytest.approx(max(first, np.max(np.abs(tr.u))))


def test_a_voltage_region_of_attraction_names_its_limit_in_volts_and_refuses_a_force_limit():
    from invpend.app import sweeps

    scenario = {k: v for k, v in _scenario().items() if k in ("plant", "controller", "actuator", "simulation")}
    data = {"kind": "roa", "scenario": scenario, "roa": {"theta": [-0.3, 0.3, 3], "theta_dot": [0, 0, 1],
                                                        "controllers": ["scenario"]}}  # fmt: skip
    s = sweeps.summarize(sweeps.run(sweeps.plan(data, "v-roa")))
    assert set(s["region_of_attraction"]) == {"scenario, input limit 6 V", "scenario, input limit none"}
    data["roa"]["max_force"] = 10.0
    with pytest.raises(ScenarioError, match="roa.max_force is a force"):
        sweeps.plan(data, "v-roa")


def test_a_single_run_on_the_voltage_plant_runs_in_the_batch_as_simulate_does():
    """One run with one controller: the batch's controller matrix is scaled to volts in place, which
    once failed on a read-only broadcast of it ("output array is read-only"; two runs worked)."""
    from invpend.sim import batch
    from invpend.sim.loop import simulate

    base = scenarios.parse(_scenario())
    z0 = [0.2, 0.0, 0.0, 0.0]
    assert base.loop.u_max == 6.0  # [V]: the saturated start is part of the comparison
    res = batch.simulate_many(base.loop.controller, [z0], params=base.loop.params, duration=2.0, n_out=21,
                              u_max=base.loop.u_max, input="voltage", motor=Motor(**IP02))  # fmt: skip
    tr = simulate(base.loop, z0, duration=2.0, output_dt=0.1)
    np.testing.assert_allclose(res.z[0], tr.z, rtol=0, atol=1e-8)
