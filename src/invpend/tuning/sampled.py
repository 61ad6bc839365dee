"""The runs of a sampled controller (the linear MPC) for the tuner: each candidate on each plant
through the Python sampled loop (:func:`invpend.sim.sampled.simulate_sampled`), as the MPC
scenarios run in ``invpend simulate``, collected in the batch engine's result shape so that the
measures and the requirements read them as they read the engine's.

The batch engine runs only LTI blocks; an MPC solves a QP at every sample, so each run costs
what ``invpend simulate`` pays for it (about 1 ms a sample here): an MPC tune sheet keeps its
budget, plant samples and duration small.
"""

from __future__ import annotations

import numpy as np

from ..params import PARAMETER_NAMES, Params
from ..sim.batch import BatchResult
from ..sim.blocks import Loop
from ..sim.sampled import simulate_sampled


def simulate(runs, ctrls, plants: np.ndarray, z0, n_out: int) -> BatchResult:
    """The runs of ``ctrls`` (sampled controllers), each on every plant row, on ``n_out`` outputs.

    Parameters
    ----------
    runs : invpend.tuning.evaluate.Runs
        How each run is made (duration, limits, tolerances, reference, sample time).
    ctrls : list of LinearMPC
        The candidates' controllers (each reset before each run: runs are reproducible).
    plants : ndarray (S, 7)
        Plant rows [M, m, b, l, I, g, c] (SI units).
    z0 : array_like
        Initial states [rad, rad/s, m, m/s]: (4,) for all, or one row per run.
    n_out : int
        Output samples of each run, over [0, duration].

    Returns
    -------
    invpend.sim.batch.BatchResult
        Runs ordered controller by controller, plants inside; NaN after a run stopped.
    """

    S, R = plants.shape[0], len(ctrls) * plants.shape[0]
    z0 = np.broadcast_to(np.asarray(z0, dtype=float), (R, 4))
    dt = runs.duration / (n_out - 1)
    z, u = np.full((R, n_out, 4), np.nan), np.full((R, n_out), np.nan)
    event, event_time, steps = np.full(R, "", dtype=object), np.full(R, np.nan), np.zeros(R, dtype=np.int64)
    params = [Params(**dict(zip(PARAMETER_NAMES, map(float, row)))) for row in plants]
    for a, ctrl in enumerate(ctrls):
        d = ctrl.design
        for b, p in enumerate(params):
            i = a * S + b
            # a run is fixed by the design and the plant (the rest is the problem's; to OSQP's adapted
            # step size, which a controller keeps from run to run: 1e-6 m here): the finalists' check
            # on the search's own grid finds its runs here
            key = (d.Q.tobytes(), d.R.tobytes(), d.N, plants[b].tobytes(), z0[i].tobytes(), n_out)
            if key in runs.cache:
                z[i], u[i], event[i], event_time[i], steps[i] = runs.cache[key]
                continue
            loop = Loop(params=p, controller=ctrl, input=runs.input, u_max=runs.u_max, sample_time=runs.sample_time,
                        reference=((0.0, runs.reference),), theta_limit=runs.theta_limit, x_limit=runs.x_limit,
                        motor=runs.motor)  # fmt: skip
            tr = simulate_sampled(loop, z0[i], duration=runs.duration, output_dt=dt, rtol=runs.rtol, atol=runs.atol)
            k = min(n_out, tr.t.size)
            z[i, :k], u[i, :k] = tr.z[:k], tr.u[:k]
            event[i] = tr.event or ""
            event_time[i] = np.nan if tr.event is None else tr.event_time
            steps[i] = tr.n_steps
            runs.cache[key] = (z[i].copy(), u[i].copy(), event[i], event_time[i], steps[i])
    t = np.linspace(0.0, runs.duration, n_out)
    return BatchResult(t, z, u, event.astype(str), event_time, steps)
