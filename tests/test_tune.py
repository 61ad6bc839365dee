"""invpend tune: each shipped sheet's tuned design checked by `invpend simulate` and by an
independent solve_ivp implementation of the same controller on freshly drawn plants; margins
against python-control; an infeasible sheet, an uncomputable requirement, determinism, Dask.

The independent plant here is derived in this file (Lagrange, theta from upright towards +x):
    (M + m) x'' + m l (theta'' cos theta - theta'^2 sin theta) = F - b x'
    m l x'' cos theta + (I + m l^2) theta'' - m g l sin theta = -c theta'
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from invpend.cli import main
from invpend.params import preset

from .conftest import require

SHIPPED = ("tune-double-pid", "tune-lqr-track", "tune-mpc")


def _tune(tmp: Path, spec, *more) -> tuple[int, dict, Path]:
    out = tmp / "out"
    status = main(["tune", str(spec), "--out", str(out), "--json", "--quiet", *more])
    return status, json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}, out


@pytest.fixture(scope="module", params=SHIPPED)
def shipped(request, tmp_path_factory):
    """A shipped sheet tuned as a user runs it: (name, exit status, summary.json, result folder)."""
    if request.param == "tune-mpc":
        require("osqp", "the mpc extra")
    tmp = tmp_path_factory.mktemp(request.param)
    status, summary, out = _tune(tmp, request.param)
    return request.param, status, summary, out


# ---- the independent check -------------------------------------------------------------------


def _rhs(p: dict, force):
    M, m, b, l, I, g, c = (p[k] for k in ("M", "m", "b", "l", "I", "g", "c"))

    def f(th, thd, xd, F):
        # the mass matrix of the two equations above, solved for (x'', theta'')
        a11, a12, a21, a22 = M + m, m * l * math.cos(th), m * l * math.cos(th), I + m * l * l
        r1 = F - b * xd + m * l * thd * thd * math.sin(th)
        r2 = m * g * l * math.sin(th) - c * thd
        det = a11 * a22 - a12 * a21
        return (a11 * r2 - a21 * r1) / det, (a22 * r1 - a12 * r2) / det  # theta'', x''

    return f


def _linear(p: dict) -> tuple[np.ndarray, np.ndarray]:
    """A, B of the test's own plant about upright, by central differences (state theta, theta', x, x')."""
    f = _rhs(p, None)
    A, B = np.zeros((4, 4)), np.zeros((4, 1))
    A[0, 1] = A[2, 3] = 1.0
    h = 1e-6
    for j, (th, thd, xd, F) in enumerate(((h, 0, 0, 0), (0, h, 0, 0), (0, 0, h, 0), (0, 0, 0, h))):
        up, dn = f(th, thd, xd, F), f(-th, -thd, -xd, -F)
        col = (A, 0) if j == 0 else (A, 1) if j == 1 else (A, 3) if j == 2 else (B, 0)
        col[0][1, col[1]] = (up[0] - dn[0]) / (2 * h)
        col[0][3, col[1]] = (up[1] - dn[1]) / (2 * h)
    return A, B


def _run_independent(p: dict, scenario: dict, duration: float):
    """The tuned scenario's loop, written here: (t, theta, x, u, stopped) on a 1 ms grid."""
    ctrl, act, lim = scenario["controller"], scenario.get("actuator", {}), scenario.get("limits", {})
    u_max = act.get("max_force", math.inf)
    x_lim = lim.get("x", math.inf)
    r = scenario.get("reference", {}).get("x", 0.0)
    z0 = [scenario.get("initial", {}).get(k, 0.0) for k in ("theta", "theta_dot", "x", "x_dot")]
    f = _rhs(p, None)
    if ctrl["type"] == "double-pid":
        a, cart = ctrl["angle"], ctrl["cart"]

        def law(y):  # u = C(s) theta + cart PID on r - x, D on -x'
            th, thd, x, xd, i_th, i_x = y
            return a["kp"] * th + a.get("ki", 0) * i_th + a["kd"] * thd + cart["kp"] * (r - x) \
                + cart.get("ki", 0) * i_x - cart["kd"] * xd  # fmt: skip

        extra = [0.0, 0.0]
    else:
        from scipy.linalg import solve_continuous_are

        nominal = _params(scenario)
        A, B = _linear(nominal)
        if ctrl["type"] == "place":  # the gain that puts the nominal loop's poles where the file says
            from scipy.signal import place_poles

            poles = [complex(*q) if isinstance(q, list) else complex(q) for q in ctrl["poles"]]
            K = place_poles(A, B, poles).gain_matrix.ravel()
        else:
            Q, R = np.diag(ctrl["q_diag"]), np.array([[ctrl.get("r", 1.0)]])
            K = (np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))).ravel()

        def law(y):
            return -K @ (np.array(y[:4]) - [0.0, 0.0, r, 0.0])

        extra = []

    def sat(v):
        return max(-u_max, min(u_max, v))

    def rhs(t, y):
        F = sat(law(y))
        thdd, xdd = f(y[0], y[1], y[3], F)
        return [y[1], thdd, y[3], xdd] + ([y[0], r - y[2]] if extra else [])

    def leaves(t, y):
        return x_lim - abs(y[2]) if math.isfinite(x_lim) else 1.0

    leaves.terminal = True
    t_eval = np.linspace(0.0, duration, int(round(duration / 1e-3)) + 1)
    sol = solve_ivp(rhs, (0.0, duration), z0 + extra, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval,
                    events=leaves)  # fmt: skip
    u = np.array([sat(law(y)) for y in sol.y.T])
    last = sol.y_events[0][0] if sol.status == 1 else sol.y[:, -1]  # the state at the track's end, if it got there
    return sol.t, sol.y[0], sol.y[2], u, sol.status == 1, last


def _params(scenario: dict) -> dict:
    plant = scenario.get("plant", {})
    p = preset(plant.get("preset", "problem4")).as_dict()
    return p | plant.get("set", {})


def _draws(nominal: dict, spread: dict, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [nominal | {k: nominal[k] * (1 + rng.uniform(-s, s)) for k, s in spread.items()} for _ in range(n)]


def _check(req: dict, scenario: dict, t, th, x, u, stopped, final):
    """Each requirement of the sheet on one run, from the samples alone: {name: (value, bound, met)}."""
    out = {}
    r = scenario.get("reference", {}).get("x", 0.0)
    x0 = scenario.get("initial", {}).get("x", 0.0)
    th0 = scenario.get("initial", {}).get("theta", 0.0)
    # (samples, target, step) of a signal: the cart's step to r, or the angle's return from theta0 to 0
    signal = {"x": (x, r, r - x0), "theta": (th, 0.0, -th0)}
    if "settling_time" in req:
        y, target, step = signal[req["settling_time"].get("signal", "x")]
        outside = np.flatnonzero(np.abs(y - target) > 0.02 * abs(step))
        ts = t[outside[-1] + 1] if outside.size and outside[-1] + 1 < t.size else (0.0 if not outside.size else np.inf)
        out["settling_time"] = (ts, req["settling_time"]["max"], ts <= req["settling_time"]["max"] and not stopped)
    if "overshoot" in req:
        y, target, step = signal[req["overshoot"].get("signal", "x")]
        os = max(0.0, 100 * np.max((y - target) * np.sign(step)) / abs(step))
        out["overshoot"] = (os, req["overshoot"]["max"], os <= req["overshoot"]["max"])
    if "steady_state_error" in req:
        y, target, _ = signal[req["steady_state_error"].get("signal", "x")]
        e = abs(y[-1] - target)
        out["steady_state_error"] = (e, req["steady_state_error"]["max"], e <= req["steady_state_error"]["max"])
    for sig, col in (("theta", th), ("x", x), ("u", u)):
        b = req.get("max_abs", {}).get(sig)
        if b is not None:
            v = float(np.max(np.abs(col)))
            out[f"max_abs.{sig}"] = (v, b, v <= b and not stopped)
    if "catch" in req:
        caught = not stopped and abs(final[0]) < 1e-2 and abs(final[1]) < 1e-2 and abs(final[3]) < 0.05
        out["catch"] = (caught, req["catch"], caught)
    return out


# ---- the linear MPC, written again: its QP condensed and solved by OSQP here, a plain ZOH loop ----


def _zoh(p: dict, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import expm

    A, B = _linear(p)
    E = expm(np.block([[A, B], [np.zeros((1, 5))]]) * Ts)
    return E[:4, :4], E[:4, 4:]


def _mpc_gain(scenario: dict) -> np.ndarray:
    """The MPC's unconstrained law u = -K e: the discrete LQR of this file's ZOH model (scipy's DARE)."""
    from scipy.linalg import solve_discrete_are

    c = scenario["controller"]
    Phi, Gam = _zoh(_params(scenario), scenario["sampling"]["time"])
    Q, R = np.diag(c["q_diag"]), np.array([[c["r"]]])
    P = solve_discrete_are(Phi, Gam, Q, R)
    return np.linalg.solve(R + Gam.T @ P @ Gam, Gam.T @ P @ Phi).ravel()


def _mpc_law(scenario: dict):
    """First move of min sum_{k<N} e'Qe + R u^2 + e_N'P e_N + sum_k (100 s_k + 100 s_k^2), |u| <= u_max,
    |x_k| <= x_max + s_k (k = 1..N), condensed on u and s (the library builds the sparse form)."""
    import osqp
    import scipy.sparse as sp
    from scipy.linalg import solve_discrete_are

    c = scenario["controller"]
    N, Ts = c["horizon"], scenario["sampling"]["time"]
    Phi, Gam = _zoh(_params(scenario), Ts)
    Q, R = np.diag(c["q_diag"]), c["r"]
    P = solve_discrete_are(Phi, Gam, Q, np.array([[R]]))
    u_max, x_max = scenario["actuator"]["max_force"], c.get("x_max", scenario["limits"]["x"])
    F = np.array([np.linalg.matrix_power(Phi, k + 1) for k in range(N)])  # e_{k+1} = F_k e0 + G_k u
    G = np.zeros((N, 4, N))
    for k in range(N):
        for j in range(k + 1):
            G[k, :, j] = (np.linalg.matrix_power(Phi, k - j) @ Gam)[:, 0]
    W = [Q] * (N - 1) + [P]
    H = sum(G[k].T @ W[k] @ G[k] for k in range(N)) + R * np.eye(N)
    Gx = G[:, 2, :]  # the predicted cart positions' rows
    Hfull = sp.csc_matrix(np.block([[2 * H, np.zeros((N, N))], [np.zeros((N, N)), 200.0 * np.eye(N)]]))
    I, Z = np.eye(N), np.zeros((N, N))
    Acon = sp.csc_matrix(np.block([[I, Z], [Gx, -I], [Gx, I], [Z, I]]))
    big = 1e20

    def vectors(e0):
        q = np.concatenate([2 * sum(G[k].T @ W[k] @ (F[k] @ e0) for k in range(N)), np.full(N, 100.0)])
        xf = F[:, 2, :] @ e0
        lo = np.concatenate([np.full(N, -u_max), np.full(N, -big), -x_max - xf, np.zeros(N)])
        hi = np.concatenate([np.full(N, u_max), x_max - xf, np.full(N, big), np.full(N, big)])
        return q, lo, hi

    solver = osqp.OSQP()
    solver.setup(sp.triu(Hfull, format="csc"), *vectors(np.zeros(4))[:1], Acon, *vectors(np.zeros(4))[1:],
                 eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=200000, verbose=False)  # fmt: skip

    def law(e0):
        q, lo, hi = vectors(e0)
        solver.update(q=q, l=lo, u=hi)
        res = solver.solve(raise_error=False)
        assert res.info.status in ("solved", "solved inaccurate"), res.info.status
        return float(res.x[0])

    return law


def _run_mpc_independent(p: dict, scenario: dict, duration: float):
    """The tuned MPC on plant ``p``: sample, solve, clip, hold; solve_ivp between samples (5 outputs each)."""
    Ts, u_max = scenario["sampling"]["time"], scenario["actuator"]["max_force"]
    x_lim, r = scenario["limits"]["x"], scenario.get("reference", {}).get("x", 0.0)
    z = np.array([scenario.get("initial", {}).get(k, 0.0) for k in ("theta", "theta_dot", "x", "x_dot")])
    law, f = _mpc_law(scenario), _rhs(p, None)

    def leaves(t, y):
        return x_lim - abs(y[2])

    leaves.terminal = True
    T, TH, X, U = [], [], [], []
    stopped = False
    for k in range(int(round(duration / Ts))):
        u = max(-u_max, min(u_max, law(z - [0.0, 0.0, r, 0.0])))

        def rhs(t, y, u=u):
            thdd, xdd = f(y[0], y[1], y[3], u)
            return [y[1], thdd, y[3], xdd]

        t0 = k * Ts
        sol = solve_ivp(rhs, (t0, t0 + Ts), z, method="DOP853", rtol=1e-10, atol=1e-12, events=leaves,
                        t_eval=np.linspace(t0, t0 + Ts, 6))  # fmt: skip
        n = min(5, sol.t.size)  # the sample's own outputs; its end is the next sample's start
        T += list(sol.t[:n])
        TH += list(sol.y[0, :n])
        X += list(sol.y[2, :n])
        U += [u] * n
        if sol.status == 1:
            stopped, z = True, sol.y_events[0][0]
            break
        z = sol.y[:, -1]
    if not stopped:
        T, TH, X, U = T + [duration], TH + [z[0]], X + [z[2]], U + [U[-1]]
    return np.array(T), np.array(TH), np.array(X), np.array(U), stopped, z


# ---- the shipped sheets ----------------------------------------------------------------------


def test_a_shipped_sheet_is_met_and_its_folder_holds_every_file(shipped):
    name, status, summary, out = shipped
    assert status == 0, summary.get("binding")
    assert summary["met"] and all(r["met"] for r in summary["requirements"])
    for f in ("tuned.toml", "summary.json", "summary.txt", "envelope.png", "poles.png", "convergence.png"):
        assert (out / f).stat().st_size > 0
        if f.endswith(".png"):
            assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert summary["search"]["evaluations"] <= summary["search"]["budget"] + 10
    assert summary["convergence"] and summary["search"]["wall_time_s"] > 0
    controller = tomllib.loads(Path(f"src/invpend/data/tune/{name}.toml").read_text())["controller"]
    for key, v in summary["start"].items():  # the file's own values (the search's start), as written there
        node = controller
        for part in re.findall(r"[^.\[\]]+", key):
            node = node.get(part, [1.0] * 4) if isinstance(node, dict) else node[int(part)]  # q_diag: Q = I
        assert v == node, (key, v, node)


def test_the_tuned_design_meets_every_requirement_in_invpend_simulate(shipped, tmp_path):
    """tuned.toml runs in `invpend simulate`; its trajectory.csv, measured here, meets the sheet
    (the nominal plant; catch: the run from the required angle is caught)."""
    name, _, summary, out = shipped
    assert main(["simulate", str(out / "tuned.toml"), "--out", str(tmp_path / "sim"), "--json"]) == 0
    data = np.genfromtxt(tmp_path / "sim" / "trajectory.csv", delimiter=",", names=True)
    sim = json.loads((tmp_path / "sim" / "summary.json").read_text())
    sheet = tomllib.loads(Path(f"src/invpend/data/tune/{name}.toml").read_text())
    scenario = tomllib.loads((out / "tuned.toml").read_text())
    final = [sim["final_state"][k] for k in ("theta", "theta_dot", "x", "x_dot")] if isinstance(
        sim["final_state"], dict) else sim["final_state"]  # fmt: skip
    verdict = _check(sheet["requirements"], scenario, data["t"], data["theta"], data["x"], data["u"],
                     not sim["completed"], final)  # fmt: skip
    assert verdict and all(met for _, _, met in verdict.values()), verdict


def test_the_tuned_design_meets_the_sheet_on_fresh_plants_in_an_independent_solve_ivp(shipped):
    """The controller written again here (PID sums, K from scipy's Riccati solve of this file's own
    linearisation, or the MPC's QP condensed here and solved by OSQP in a ZOH loop), run by
    solve_ivp on plants drawn with another seed within the same spread; for the MPC also on the
    sheet's own three plants, against the summary's worst cases."""
    name, _, summary, out = shipped
    sheet = tomllib.loads(Path(f"src/invpend/data/tune/{name}.toml").read_text())
    scenario = tomllib.loads((out / "tuned.toml").read_text())
    req = sheet["requirements"]
    spread = req.get("robust", {}).get("spread", {})
    T = scenario["simulation"]["duration"]
    mpc = scenario["controller"]["type"] == "mpc"  # a QP a sample, solved here: fewer plants
    for p in _draws(_params(scenario), spread, 3 if mpc else 6, seed=20261224):
        run = _run_mpc_independent if mpc else _run_independent
        t, th, x, u, stopped, final = run(p, scenario, T)
        verdict = _check(req, scenario, t, th, x, u, stopped, final)
        assert all(met for _, _, met in verdict.values()), (p, verdict)
    if mpc:  # its plants are the nominal and both ends of M +-10 %: the summary's worst cases are theirs here
        nominal = _params(scenario)
        runs = [_run_mpc_independent(nominal | {"M": f * nominal["M"]}, scenario, T) for f in (1.0, 0.9, 1.1)]
        got = {r["requirement"]: r["worst_case"] for r in summary["requirements"]}
        assert not any(r[4] for r in runs)
        # the largest |x| to the 20 ms grid's error at the peak, the final |x| at t = T exactly
        assert got["max_abs.x"] == pytest.approx(max(np.max(np.abs(r[2])) for r in runs), abs=1e-3)
        assert got["steady_state_error"] == pytest.approx(max(abs(r[2][-1]) for r in runs), abs=1e-4)


def test_the_margins_agree_with_python_control(shipped):
    import control

    from invpend.app import scenarios

    name, _, summary, out = shipped
    got = {r["requirement"]: r["worst_case"] for r in summary["requirements"]}
    sc = scenarios.load(out / "tuned.toml")
    c = sc.loop.controller
    if sc.design.type == "mpc":  # no margin in its sheet: the summary's poles are its unconstrained law's
        scenario = tomllib.loads((out / "tuned.toml").read_text())
        K = _mpc_gain(scenario)
        Phi, Gam = _zoh(_params(scenario), scenario["sampling"]["time"])
        z = np.linalg.eigvals(Phi - Gam @ K[None, :])
        want = np.sort_complex(np.log(z.astype(complex)) / scenario["sampling"]["time"])
        got = np.sort_complex(np.array([complex(*p) for p in summary["closed_loop_poles"]]))
        np.testing.assert_allclose(got, want, rtol=1e-6)
        return
    plant = control.ss(*_linear(sc.loop.params.as_dict())[:2], np.eye(4), np.zeros((4, 1)))
    nc = c.n_states
    if "phase_margin_deg" not in got:  # a sheet without margins (the LQR one): Kalman's closed-form guarantee
        assert nc == 0, f"{name}: a dynamic controller without a margin requirement"
        gm, pm, *_ = control.stability_margins(control.ss(plant.A, plant.B, -c.Dc[:4].reshape(1, 4), 0))
        assert abs(pm) >= 60.0 - 1e-6  # full-state LQR: phase margin >= 60 deg at the plant input
        return
    C = control.ss(c.Ac.reshape(nc, nc), c.Bc.reshape(nc, 5)[:, :4], c.Cc.reshape(1, nc), c.Dc[:4].reshape(1, 4))
    gm, pm, *_ = control.stability_margins(-C * plant)  # the loop broken at the plant input, L = -C P
    assert got["phase_margin_deg"] == pytest.approx(abs(pm), rel=1e-4)
    assert got["gain_margin_db"] == pytest.approx(abs(20 * math.log10(gm)), rel=1e-4)


def test_judge_gives_summary_json_s_verdicts_of_the_tuned_design(shipped):
    """invpend.tuning.judge on the sheet with summary.json's tuned values (and, for the continuous controllers,
    with tuned.toml's whole [controller] table) gives each requirement's worst case, bound, slack and verdict as
    `invpend tune` reported them."""
    from invpend.tuning import judge

    name, _, summary, out = shipped
    table = tomllib.loads((out / "tuned.toml").read_text())["controller"]
    ways = [summary["tuned"]] + ([table] if table["type"] != "mpc" else [])
    for fields in ways:
        j = judge(name, fields)
        assert j.met is summary["met"]
        assert [d["requirement"] for d in j.requirements] == [d["requirement"] for d in summary["requirements"]]
        for d, ref in zip(j.requirements, summary["requirements"]):
            assert d["worst_case"] == pytest.approx(ref["worst_case"], rel=1e-9), (d, ref)
            assert d["slack"] == pytest.approx(ref["slack"], rel=1e-9, abs=1e-12), (d, ref)
            assert (d["bound"], d["met"], d["kind"], d["over"]) == (ref["bound"], ref["met"], ref["kind"], ref["over"])


def test_q_equal_to_identity_misses_the_lqr_track_sheet(tmp_path):
    """What tune-lqr-track is for: with Q = I the loop leaves the track from 0.2 rad (the seed's Q)."""
    sheet = tomllib.loads(Path("src/invpend/data/tune/tune-lqr-track.toml").read_text())
    scenario = {k: v for k, v in sheet.items() if k not in ("tune", "requirements")}
    scenario["controller"] = {"type": "lqr", "q_diag": [1.0, 1.0, 1.0, 1.0], "r": 1.0}
    t, th, x, u, stopped, final = _run_independent(_params(scenario), scenario, scenario["simulation"]["duration"])
    assert stopped and abs(final[2]) == pytest.approx(0.3, abs=1e-9)  # solve_ivp's terminal event: |x| = 0.3


def _mpc_sheet(**tune) -> dict:
    require("osqp", "the mpc extra")
    sheet = tomllib.loads(Path("src/invpend/data/tune/tune-mpc.toml").read_text())
    sheet["tune"] |= tune
    return sheet


def test_the_shipped_mpc_weights_miss_the_mpc_sheet():
    """What tune-mpc is for: mpc-constrained's weights (its start) leave the track on the heavier cart
    (+10 % M), in this file's own MPC and plant."""
    sheet = _mpc_sheet()
    scenario = {k: v for k, v in sheet.items() if k not in ("tune", "requirements")}
    shipped = tomllib.loads(Path("src/invpend/data/scenarios/mpc-constrained.toml").read_text())["controller"]
    assert all(scenario["controller"][k] == shipped[k] for k in ("q_diag", "r", "horizon", "x_max"))
    heavy = _params(scenario) | {"M": 1.1 * _params(scenario)["M"]}
    *_, stopped, final = _run_mpc_independent(heavy, scenario, scenario["simulation"]["duration"])
    assert stopped and abs(final[2]) == pytest.approx(0.3, abs=1e-9)


def test_the_mpc_margins_and_damping_are_its_unconstrained_law_against_python_control():
    """Margins and damping of the MPC: its unconstrained law (the discrete LQR with the DARE terminal
    cost, K from scipy here) on this file's ZOH model, L(z) = K (zI - Phi)^-1 Gamma, by python-control."""
    import control

    from invpend.tuning import problem as pm
    from invpend.tuning.evaluate import Evaluator

    sheet = _mpc_sheet(objective="effort")
    sheet["requirements"] = {"gain_margin_db": 1.0, "phase_margin_deg": 10.0, "delay_margin": 1e-3,
                             "damping": 0.05, "robust": {"samples": 1}}  # fmt: skip
    spec, data = pm.parse(sheet)
    pr = pm.problem(spec, data)
    got = {k: float(v[0]) for k, v in Evaluator(pr)(pr.start()[None]).values.items()}
    scenario = {k: v for k, v in sheet.items() if k not in ("tune", "requirements")}
    Ts = scenario["sampling"]["time"]
    K = _mpc_gain(scenario)
    Phi, Gam = _zoh(_params(scenario), Ts)
    gm, pm_, _, _, wc, _ = control.stability_margins(control.ss(Phi, Gam, K[None, :], 0, Ts))
    assert got["phase_margin_deg"] == pytest.approx(abs(pm_), rel=1e-4)
    assert got["gain_margin_db"] == pytest.approx(abs(20 * math.log10(gm)), rel=1e-4)
    assert got["delay_margin"] == pytest.approx(math.radians(abs(pm_)) / wc, rel=1e-4)
    wn, zeta, _ = control.damp(control.ss(Phi - Gam @ K[None, :], Gam, np.eye(4), 0, Ts), doprint=False)
    assert got["damping"] == pytest.approx(float(np.min(zeta)), rel=1e-6)


def test_the_mpc_sheet_gives_the_same_tuned_toml_for_the_same_seed():
    """Two tunes of the MPC sheet (cut to 10 candidates on the nominal plant) with one seed: the same bytes."""
    import invpend

    sheet = _mpc_sheet(budget=10)
    sheet["requirements"]["robust"]["samples"] = 1
    a, b = (invpend.tune(sheet, seed=5).tuned_toml() for _ in range(2))
    assert a == b and "horizon = " in a


def test_the_mpc_sheet_without_osqp_is_one_line_and_exit_2_before_any_search(tmp_path, capsys, monkeypatch):
    import sys

    from invpend.tuning import search

    monkeypatch.setitem(sys.modules, "osqp", None)  # import osqp now raises ImportError
    monkeypatch.setattr(search, "search", lambda *a, **k: pytest.fail("searched without the QP solver"))
    assert main(["tune", "tune-mpc", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'osqp'" in err
    assert not (tmp_path / "out").exists()


def test_the_mpc_is_not_sent_to_dask_one_line_exit_2(tmp_path, capsys):
    require("osqp", "the mpc extra")
    assert main(["tune", "tune-mpc", "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "linear MPC" in err and "Dask" in err
    assert not (tmp_path / "out").exists()


# ---- what goes wrong ------------------------------------------------------------------------

SMALL = """name = "{name}"
[plant]
preset = "problem4"
[controller]
type = "lqr"
[actuator]
max_force = 5.0
[reference]
x = 0.2
[simulation]
duration = 3.0
rtol = 1e-7
atol = 1e-9
[tune]
budget = {budget}
popsize = 5
bounds.q_diag = [[0.1, 1000.0], 1.0, [0.1, 1000.0], 1.0]
[requirements]
{requirements}
"""


def _small(tmp_path, requirements: str, budget: int = 25, name: str = "small") -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(SMALL.format(name=name, budget=budget, requirements=requirements))
    return path


def test_an_infeasible_sheet_exits_1_naming_the_binding_requirement(tmp_path, capsys):
    """Settling 0.2 m within 0.2 s takes about 20 m/s^2 of cart acceleration, over 20 N: not with 5 N."""
    path = _small(tmp_path, "settling_time = { signal = 'x', max = 0.2 }\nmax_abs = { u = 5.0 }")
    status, summary, out = _tune(tmp_path, path)
    assert status == 1
    assert not summary["met"] and "settling_time" in summary["binding"]
    miss = next(r for r in summary["requirements"] if r["requirement"] == "settling_time")
    assert not miss["met"] and miss["slack"] < 0 and miss["worst_case"] > 0.2
    assert (out / "tuned.toml").exists() and "misses settling_time" in (out / "tuned.toml").read_text()


def test_a_requirement_the_controller_cannot_give_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "nmpc.toml"
    path.write_text(
        'name = "nmpc"\n[controller]\ntype = "nmpc"\n[actuator]\nmax_force = 5.0\n[limits]\nx = 0.3\n'
        "[sampling]\ntime = 0.02\n[tune]\nbounds.horizon = [10, 40]\n[requirements]\nphase_margin_deg = 45\n"
    )
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nmpc" in err and "cannot be tuned" in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "bad, words",
    [
        ("[tune]\nbounds.q_diag = [[1.0, 10.0], 1.0, 1.0]\n", "q_diag has 4 entries"),
        ("[tune]\nbounds.kp = [1.0, 10.0]\n", "has no key 'kp'"),
        ("[tune]\nbounds.r = [10.0, 1.0]\n", "low < high"),
    ],
)
def test_a_bad_tune_table_is_one_line_naming_the_key(tmp_path, capsys, bad, words):
    path = tmp_path / "bad.toml"
    path.write_text('[controller]\ntype = "lqr"\n' + bad + "[requirements]\ndamping = 0.3\n")
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and "tune.bounds" in err


def _interrupt_in_compiled_threads(*a, **k):
    """Ctrl-C as a real SIGINT during the batch engine surfaced: the KeyboardInterrupt five
    SystemErrors deep ("returned a result with an exception set"), each raised handling the last."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt:
        try:
            raise SystemError("<built-in method ...> returned a result with an exception set")
        except SystemError:
            try:
                raise SystemError("CPUDispatcher(<function batch_core>) returned a result with an exception set")
            except SystemError:
                try:
                    raise SystemError("returned a result with an exception set")
                except SystemError:
                    try:
                        raise SystemError("returned a result with an exception set")
                    except SystemError:
                        raise SystemError("returned a result with an exception set") from None


def _interrupt(*a, **k):
    raise KeyboardInterrupt


@pytest.mark.parametrize("interrupted", [_interrupt, _interrupt_in_compiled_threads], ids=["plain", "chained"])
def test_ctrl_c_writes_nothing_and_exits_130(tmp_path, monkeypatch, capsys, interrupted):
    from invpend.tuning import search

    monkeypatch.setattr(search, "search", interrupted)
    path = _small(tmp_path, "damping = 0.3")
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 130
    assert capsys.readouterr().err == "invpend: interrupted\n"
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out.*"))


#: the sheet the seed and Dask tests share: a damping prune, a settling time on 5 plants
ROBUST_SMALL = ("settling_time = { signal = 'x', max = 2.5 }\ndamping = 0.3\n"
                "robust = { spread = { M = 0.2 }, samples = 5 }")  # fmt: skip


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small sheet's file, and its tuning with seed 3 in the API (once: the CLI run and the Dask run
    are compared with it)."""
    import invpend

    path = _small(tmp_path_factory.mktemp("small"), ROBUST_SMALL, budget=30)
    return path, invpend.tune(path, seed=3)  # the top-level name: invpend.tune is invpend.tuning.tune


def test_the_same_seed_gives_the_same_tuned_toml_byte_for_byte(small, tmp_path):
    import invpend

    path, local = small
    status, _, out = _tune(tmp_path, path, "--seed", "3")
    assert status in (0, 1) and (out / "tuned.toml").read_bytes() == local.tuned_toml().encode()
    assert invpend.tune(path, seed=8).tuned_toml() != local.tuned_toml()  # the seed does reach the search


def test_the_schema_holds_the_new_tables_and_every_shipped_sheet_validates():
    jsonschema = require("jsonschema")
    from invpend.specs.tune_spec import json_schema

    schema = json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    assert {"tune", "requirements"} <= set(schema["properties"]) and set(schema["required"]) >= {"tune"}
    for name in SHIPPED:
        jsonschema.validate(tomllib.loads(Path(f"src/invpend/data/tune/{name}.toml").read_text()), schema)


def test_dask_on_a_loopback_cluster_gives_the_local_result(small):
    distributed = require("distributed")
    import invpend

    path, local = small
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None,
                                  scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                                  silence_logs=50) as cluster, distributed.Client(cluster) as client:  # fmt: skip
        remote = invpend.tuning.tune(path, seed=3, client=client)
    assert remote.tuned_toml() == local.tuned_toml()
    assert remote.verdicts() == local.verdicts()
    assert remote.outcome.simulations == local.outcome.simulations


def test_rise_time_steady_state_error_damping_and_delay_margin_against_independent_computations(tmp_path):
    """The measures of one design (the file's Q = I): rise time and final error from `invpend simulate`'s
    trajectory, damping from python-control's closed-loop poles, the delay margin by Pade delays just
    below and above it."""
    import control

    from invpend.tuning import problem as pm
    from invpend.tuning.evaluate import Evaluator

    text = SMALL.format(name="measures", budget=20, requirements=(
        "rise_time = { max = 5.0 }\nsteady_state_error = { signal = 'x', max = 0.1 }\ndamping = 0.1\n"
        "delay_margin = 0.001"))  # fmt: skip
    data = tomllib.loads(text.replace("duration = 3.0", "duration = 12.0"))  # Q = I is slow: 90 % after 3 s
    data["controller"]["q_diag"] = [1.0, 1.0, 1.0, 1.0]
    spec, data = pm.parse(data)
    pr = pm.problem(spec, data)
    e = Evaluator(pr)(pr.start()[None], final=True)
    got = {k: float(v[0]) for k, v in e.values.items()}

    scenario = {k: v for k, v in data.items() if k not in ("tune", "requirements")}
    from invpend.tuning.result import toml_text

    (tmp_path / "q1.toml").write_text(toml_text(scenario))
    assert main(["simulate", str(tmp_path / "q1.toml"), "--out", str(tmp_path / "sim")]) == 0
    d = np.genfromtxt(tmp_path / "sim" / "trajectory.csv", delimiter=",", names=True)
    frac = d["x"] / 0.2

    def first(level):
        assert (frac >= level).any()
        j = int(np.argmax(frac >= level))
        return d["t"][j - 1] + (level - frac[j - 1]) / (frac[j] - frac[j - 1]) * (d["t"][j] - d["t"][j - 1])

    assert got["rise_time"] == pytest.approx(first(0.9) - first(0.1), abs=2e-3)
    assert got["steady_state_error"] == pytest.approx(abs(d["x"][-1] - 0.2), abs=1e-6)

    A, B = _linear(pr.nominal.as_dict())
    K, _, poles = control.lqr(A, B, np.eye(4), 1.0)
    assert got["damping"] == pytest.approx(float(np.min(-poles.real / np.abs(poles))), rel=1e-6)
    tau = got["delay_margin"]
    for factor, stable in ((0.97, True), (1.03, False)):  # u(t - tau) reaches the plant: a 10th-order Pade delay
        d = control.tf2ss(*control.pade(factor * tau, 10))
        Ad, Bd, Cd, Dd = (np.asarray(m) for m in (d.A, d.B, d.C, d.D))
        Acl = np.block([[A - B @ Dd @ K, B @ Cd], [-Bd @ K, Ad]])
        assert (np.max(np.linalg.eigvals(Acl).real) < 0) == stable, factor


@pytest.mark.parametrize("robust, rows", [("", 1), ("robust = { samples = 50 }", 1),
                                          ("robust = { spread = { M = 0.2 }, samples = 50 }", 50)])  # fmt: skip
def test_without_a_spread_the_nominal_plant_is_run_once(tmp_path, robust, rows):
    """200 samples of no spread would be 200 copies of the nominal plant (200 times the runs)."""
    from invpend.tuning import problem as pm

    path = _small(tmp_path, "damping = 0.3\n" + robust)
    data = tomllib.loads(path.read_text())
    pr = pm.problem(*pm.parse(data, str(path)))
    assert pr.plants.shape[0] == rows
    nominal = [getattr(preset("problem4"), k) for k in pm.PARAMETER_NAMES]
    np.testing.assert_array_equal(pr.plants[0], nominal)
    if rows > 1:  # the draws move M, and only M, within +-20 %
        M = pm.PARAMETER_NAMES.index("M")
        assert np.all(np.abs(pr.plants[:, M] / nominal[M] - 1) <= 0.2 + 1e-12) and np.ptp(pr.plants[:, M]) > 0
        assert np.all(np.delete(pr.plants, M, axis=1) == np.delete(pr.plants[:1], M, axis=1))


def test_a_sheet_no_design_of_which_is_stable_is_one_line_and_exit_2(tmp_path, capsys):
    """An angle PID never holds the cart (nothing feeds x back: A's x column stays 0, a pole at
    s = 0 for any gains), so every design is pruned and nothing runs: no closest design to report."""
    from invpend.models.linear import linearize

    A = np.asarray(linearize(preset("problem4")).A)
    assert np.all(A[:, 2] == 0)  # x enters no equation (the states are theta, theta_dot, x, x_dot)
    path = tmp_path / "pid.toml"
    path.write_text(
        'name = "pid"\n[controller]\ntype = "pid"\n[initial]\ntheta = 0.1\n[tune]\nbudget = 40\n'
        "bounds.kp = [10, 500]\n[requirements]\nsettling_time = { signal = 'theta', max = 1.0 }\n"
    )
    assert main(["tune", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "stable closed loop" in err and "angle PID" in err
    assert not (tmp_path / "out").exists()


def test_a_run_that_never_settles_is_reported_as_not_settled(tmp_path):
    """The settling time of a run still outside the 2 % band at its end is the search's ranking value
    (longer than the run): the summary says "not settled" and carries a note, not a made-up time."""
    from invpend import tuning

    path = _small(tmp_path, "settling_time = { signal = 'x', max = 2.5 }")
    slow = tuning.judge(path, {"q_diag": [0.1, 1.0, 0.1, 1.0]})  # x weighted 0.1: far too slow for 3 s
    (row,) = slow.requirements
    assert row["worst_case"] > 3.0 and not row["met"] and "not settled within the 3 s run" in row["note"]
    assert row["over"] == "1 plant sample"
    fast = tuning.judge(path, {"q_diag": [100.0, 1.0, 100.0, 1.0]})
    (row,) = fast.requirements
    assert row["worst_case"] <= 3.0 and "note" not in row
    never = tuning.tune(_small(tmp_path, "settling_time = { signal = 'x', max = 0.2 }\nmax_abs = { u = 5.0 }"), seed=0)
    rows = never.verdicts()
    for r in rows:
        if r["requirement"] == "settling_time":
            assert ("note" in r) == (r["worst_case"] > 3.0)
        else:
            assert "note" not in r
    line = next(ln for ln in never.text().splitlines() if ln.strip().startswith("settling_time"))
    assert ("not settled" in line) == any("note" in r for r in rows)


GIVEN = """name = "{name}"
[controller]
type = "gain"
K = [-36.969, -5.8463, -1.0, -2.3376]
[reference]
x = 0.2
[simulation]
duration = 3.0
rtol = 1e-7
atol = 1e-9
[tune]
budget = 10
bounds.K = [[-100.0, -10.0], -5.8463, -1.0, -2.3376]
[requirements]
max_abs = {{ x = 5.0, theta = 1.0 }}
{robust}
"""


@pytest.mark.parametrize("quantile", [1.0, 0.5])
def test_a_quantile_is_the_value_that_share_of_the_plants_meets(quantile):
    """robust.quantile q: each time-domain requirement holds on the share q of the plants. The
    sheet's value is the smallest that at least q of the plants' own values stay within (each plant
    run alone, in a sheet of its own, with the same given gain: seed 001's LQR); q = 1 is the worst."""
    from invpend import tuning
    from invpend.tuning import problem as pm

    robust = f"robust = {{ spread = {{ M = 0.3, m = 0.3 }}, samples = 9, seed = 3, quantile = {quantile} }}"
    sheet = tomllib.loads(GIVEN.format(name="q", robust=robust))
    plants = pm.problem(*pm.parse(sheet, "q")).plants
    assert plants.shape[0] == 9
    per = {}
    for row in plants:
        alone = tomllib.loads(GIVEN.format(name="alone", robust=""))
        alone["plant"] = {"set": {k: float(v) for k, v in zip(pm.PARAMETER_NAMES, row, strict=True)}}
        for r in tuning.judge(alone).requirements:
            per.setdefault(r["requirement"], []).append(r["worst_case"])
    rows = tuning.judge(sheet).requirements
    assert {r["requirement"] for r in rows} == {"max_abs.x", "max_abs.theta"}
    for r in rows:
        values = np.sort(per[r["requirement"]])
        assert np.ptp(values) > 1e-3 * values.max()  # the plants differ: the quantile picks among them
        # the smallest of the plants' values that at least the share q of them stay within
        expected = values[np.flatnonzero(np.arange(1, 10) / 9 >= quantile - 1e-12)[0]]
        assert r["worst_case"] == pytest.approx(expected, rel=1e-12)


def test_placed_poles_are_tuned_and_the_tuned_loop_meets_the_sheet_in_an_independent_run(tmp_path):
    """type = "place" with its four poles free: the tuned poles, placed again here with scipy's
    place_poles on the test's own plant, give a loop (solve_ivp, the nonlinear plant written here)
    that meets the sheet, and whose linear poles are the file's."""
    path = tmp_path / "place.toml"
    path.write_text(
        'name = "place"\n[controller]\ntype = "place"\npoles = [-2.0, -3.0, [-4.0, 1.0], [-4.0, -1.0]]\n'
        "[reference]\nx = 0.2\n[simulation]\nduration = 4.0\n[tune]\nbudget = 20\npopsize = 5\n"
        "bounds.poles = [[-10.0, -1.0], [-10.0, -1.0], [-10.0, -1.0], [-10.0, -1.0]]\n"
        "[requirements]\nsettling_time = { signal = 'x', max = 3.5 }\nmax_abs = { u = 20.0 }\n"
    )
    status, summary, out = _tune(tmp_path, path)
    assert status == 0 and summary["met"], summary.get("binding")
    scenario = tomllib.loads((out / "tuned.toml").read_text())
    poles = scenario["controller"]["poles"]
    assert [summary["tuned"][f"poles[{i}]"] for i in range(4)] == pytest.approx([complex(q).real for q in poles])
    A, B = _linear(_params(scenario))
    from scipy.signal import place_poles

    K = place_poles(A, B, [complex(q) for q in poles]).gain_matrix
    assert np.sort_complex(np.linalg.eigvals(A - B @ K)) == pytest.approx(np.sort_complex(poles), abs=1e-6)
    t, th, x, u, stopped, final = _run_independent(_params(scenario), scenario, scenario["simulation"]["duration"])
    req = tomllib.loads(path.read_text())["requirements"]
    for name, (value, bound, met) in _check(req, scenario, t, th, x, u, stopped, final).items():
        assert met, (name, value, bound)


OBSERVED = """name = "observed"
[controller]
type = "lqr"
q_diag = [100.0, 1.0, 100.0, 1.0]
observer = { type = "kalman" }
[initial]
theta = 0.05
[simulation]
duration = 4.0
[tune]
budget = 20
popsize = 5
bounds.observer = { rn_diag = [[1e-6, 1e-1], [1e-6, 1e-1]] }
[requirements]
settling_time = { signal = "theta", max = 3.0 }
max_abs = { u = 20.0 }
"""


def test_kalman_noise_weights_are_tuned_and_the_tuned_loop_meets_the_sheet_in_an_independent_run(tmp_path):
    """The Kalman observer's measurement-noise weights free: the tuned file's gain is the Kalman gain
    computed here (scipy's Riccati solution on the test's own plant, y = [theta, x], unit process
    noise), and the observer loop written here (estimates from zero, u = -K (xhat - z_ref)) on the
    nonlinear plant meets the sheet."""
    from scipy.linalg import solve_continuous_are

    from invpend.design.build import build
    from invpend.specs.base import validate
    from invpend.specs.scenario_spec import ScenarioSpec

    path = tmp_path / "observed.toml"
    path.write_text(OBSERVED)
    status, summary, out = _tune(tmp_path, path)
    assert status == 0 and summary["met"], summary.get("binding")
    scenario = tomllib.loads((out / "tuned.toml").read_text())
    ob = scenario["controller"]["observer"]
    assert [summary["tuned"][f"observer.rn_diag[{i}]"] for i in range(2)] == pytest.approx(ob["rn_diag"])
    p = _params(scenario)
    A, B = _linear(p)
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    Rn = np.diag(ob["rn_diag"])
    L = solve_continuous_are(A.T, C.T, np.eye(4), Rn) @ C.T @ np.linalg.inv(Rn)
    _, record = build(validate(ScenarioSpec, scenario, top="the tuned scenario"))
    np.testing.assert_allclose(np.asarray(record.L), L, rtol=1e-6, atol=1e-9 * np.abs(L).max())
    Q = np.diag(scenario["controller"]["q_diag"])
    K = (B.T @ solve_continuous_are(A, B, Q, np.eye(1))).ravel()
    f = _rhs(p, None)

    def rhs(t, y):
        z, zh = np.asarray(y[:4]), np.asarray(y[4:])
        F = -K @ zh
        thdd, xdd = f(z[0], z[1], z[3], F)
        return [z[1], thdd, z[3], xdd, *(A @ zh + B[:, 0] * F + L @ (C @ z - C @ zh))]

    T = scenario["simulation"]["duration"]
    t = np.linspace(0.0, T, int(round(T / 1e-3)) + 1)
    sol = solve_ivp(rhs, (0.0, T), [0.05, 0.0, 0.0, 0.0] + [0.0] * 4, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t)
    assert sol.success
    u = np.array([-K @ y[4:] for y in sol.y.T])
    req = tomllib.loads(OBSERVED)["requirements"]
    for name, (value, bound, met) in _check(req, scenario, sol.t, sol.y[0], sol.y[2], u, False, sol.y[:, -1]).items():
        assert met, (name, value, bound)
