"""Linear model-predictive control of the cart-pole about upright, solved with OSQP.

At each sample the controller solves, on the zero-order-hold model
e[k+1] = Phi e[k] + Gamma u[k] of the linearisation (e = z - z_ref,
z_ref = [0, 0, r, 0])::

    min  sum_{k<N} e_k' Q e_k + u_k' R u_k  +  e_N' P e_N  +  sum_k (w1 s_k + w2 s_k^2)
    s.t. e_0 = z - z_ref,  e_{k+1} = Phi e_k + Gamma u_k,
         |u_k| <= u_max                                  (hard: the motor)
         |x_k| <= x_max + s_k, |theta_k| <= theta_max + s_k,  s_k >= 0   (soft, k = 1..N)

with P the stabilising solution of the discrete algebraic Riccati equation
(DARE) for (Phi, Gamma, Q, R).  With no constraint active the finite-horizon
problem with that terminal cost *is* the infinite-horizon LQR problem, so the
first move equals the discrete LQR law -K e (Rawlings, Mayne and Diehl, Model
Predictive Control, 2nd ed., sec. 2.5); the tests check that to 1e-8.  The
slack's linear weight w1 makes the penalty exact (constraints are met whenever
they can be, Kerrigan and Maciejowski 2000), its quadratic weight keeps the QP
strictly convex; because only the motor limit is hard and it is a box on u,
the QP is feasible from every state, so the controller always returns a command.

The QP is the sparse (states and inputs as variables) form of OSQP's own MPC
example.  Its matrices are built once; per step only the bound vectors l, u
change (initial state, and the position bounds when the reference moves), and
OSQP is warm-started from the previous solution shifted by one sample.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..conventions import PROBLEM4
from ..errors import DesignError, InvpendError
from ..extras import install_command
from .digital import discretize
from .lqr import check_weight

STATES = PROBLEM4.states
I_THETA, I_X = STATES.index("theta"), STATES.index("x")

#: the unit of each input label a linear model of the plant can carry (force, motor voltage, cart acceleration)
INPUT_UNITS = {"F": "N", "V": "V", "a": "m/s^2"}


class MissingExtraError(InvpendError):
    """An optional dependency (the ``mpc`` extra) is not installed."""


def require(module: str):
    """Import an optional solver module, or a one-line error naming the extra.

    Parameters
    ----------
    module : str
        The module (``"osqp"``, ``"casadi"``).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    MissingExtraError
        Naming the extra to install.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(
            f"the MPC controllers need the optional package {module!r}: {install_command('mpc')}"
        ) from None


@dataclasses.dataclass(frozen=True)
class SampledStep:
    """One sample of a sampled controller (MPC, NMPC, tracker): the command, the solver's word on
    it and what it cost; what the sampled loop (:mod:`invpend.sim.sampled`) records per sample.

    Parameters
    ----------
    u : float
        The command for the next sample: force [N] (voltage [V] on the motor plant).
    status : str
        The solver's status: OSQP's ("solved", "solved inaccurate", ...), IPOPT's return status, the
        tracker's law ("tvlqr" or "lqr"), or ``"fallback (...)"`` when the solve gave no usable
        solution and the shifted previous plan (or the discrete LQR law, clipped) was used.
    solve_time : float
        The solve's time [s] (OSQP's own, setup excluded; the NMPC's and the tracker's wall time).
    iterations : int
        Solver iterations (ADMM, IPOPT); -1 where there is no iterative solve (the tracker).
    max_slack : float
        The largest soft-constraint violation the MPC's plan accepts [m or rad] (0 when every
        state constraint can be met); NaN where constraints are hard or absent, and on a fallback.
    wall_time : float
        The whole call [s] (the MPC's; NaN where not measured apart from ``solve_time``).
    u_raw : float
        The MPC's first move before ``u`` clips it to the hard bound, in ``u``'s unit (ADMM meets
        the box only to its tolerance); NaN on a fallback and for the others.
    """

    u: float
    status: str
    solve_time: float = 0.0
    iterations: int = -1
    max_slack: float = math.nan
    wall_time: float = math.nan
    u_raw: float = math.nan


@dataclasses.dataclass(frozen=True)
class MPCDesign:
    """The design record of a linear MPC: what it was built from.

    Attributes
    ----------
    Ts : float
        Sample time [s].
    N : int
        Horizon (number of moves).
    Phi, Gamma : ndarray
        Zero-order-hold model (4, 4), (4, 1).
    Q, R : ndarray
        Stage weights (4, 4), (1, 1).
    P : ndarray
        Terminal weight: the DARE solution for (Phi, Gamma, Q, R).
    K : ndarray
        The discrete LQR gain (1, 4) that P belongs to: u = -K e.
    u_max, x_max, theta_max : float
        Hard input bound, in the plant's own input unit (:attr:`input_unit`: [N] for the force,
        [V] for a motor voltage, [m/s^2] for the cart acceleration), and soft state bounds
        [m], [rad] (inf: none).
    slack_l1, slack_l2 : float
        Linear and quadratic weights of the slack.
    input : str
        The plant's input label ("F", "V" or "a"), from the linear model it was built from.
    """

    Ts: float
    N: int
    Phi: np.ndarray
    Gamma: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    K: np.ndarray
    u_max: float
    x_max: float
    theta_max: float
    slack_l1: float
    slack_l2: float
    input: str = "F"

    @property
    def input_unit(self) -> str:
        """The unit of the input and of ``u_max``: "N", "V" or "m/s^2"."""
        return INPUT_UNITS.get(self.input, "input unit")

    def as_dict(self) -> dict:
        """The record as JSON-ready data (None for an absent bound).

        Returns
        -------
        dict
        """
        inf = math.isinf
        return {
            "input": self.input,
            "input_unit": self.input_unit,
            "Ts": self.Ts,
            "horizon": self.N,
            "Q": self.Q.tolist(),
            "R": float(self.R[0, 0]),
            "P": self.P.tolist(),
            "K_dlqr": self.K[0].tolist(),
            "u_max": None if inf(self.u_max) else self.u_max,
            "x_max": None if inf(self.x_max) else self.x_max,
            "theta_max": None if inf(self.theta_max) else self.theta_max,
            "slack_l1": self.slack_l1,
            "slack_l2": self.slack_l2,
        }


def mpc_design(
    plant,
    Ts: float,
    *,
    N: int = 20,
    Q=None,
    R=None,
    u_max: float = math.inf,
    x_max: float = math.inf,
    theta_max: float = math.inf,
    slack_l1: float = 1e2,
    slack_l2: float = 1e2,
) -> MPCDesign:
    """Discretise ``plant`` (a continuous python-control ``StateSpace`` in the
    problem4 state order) at ``Ts`` [s] and compute the DARE terminal cost.

    Generic in the plant's input: the input matrix B and the input label come
    from ``plant`` (a force [N], a DC motor's voltage [V] with its back-EMF in
    A, a cart acceleration [m/s^2]), and ``u_max`` is in that same unit; nothing
    else depends on what drives the cart.

    Parameters
    ----------
    plant : control.StateSpace
        Continuous linear model, states [theta, theta_dot, x, x_dot], one input.
    Ts : float
        Sample time [s].
    N : int
        Horizon (number of moves).
    Q, R : array_like, optional
        Stage weights; default the LQR's (Q = I, R = 1, :func:`invpend.design.lqr.lqr`).
    u_max : float
        Hard input bound, in the plant's input unit ([N], [V] or [m/s^2]).
    x_max, theta_max : float
        Soft bounds on the cart position [m] and the angle [rad] (inf: none).
    slack_l1, slack_l2 : float
        Linear and quadratic slack weights.

    Returns
    -------
    MPCDesign
    """
    import scipy.linalg

    if not (isinstance(N, int) and not isinstance(N, bool) and 1 <= N <= 1000):
        raise DesignError(f"the MPC horizon must be an integer in [1, 1000], got {N!r}")
    for name, v in (("u_max", u_max), ("x_max", x_max), ("theta_max", theta_max)):
        if not v > 0:
            raise DesignError(f"{name} must be > 0 (inf for no limit), got {v!r}")
    for name, v in (("slack_l1", slack_l1), ("slack_l2", slack_l2)):
        if not (math.isfinite(v) and v > 0):
            raise DesignError(f"{name} must be a finite number > 0, got {v!r}")
    d = discretize(plant, Ts)
    Phi, Gamma = np.asarray(d.A, dtype=float), np.asarray(d.B, dtype=float)
    if Phi.shape != (4, 4) or Gamma.shape != (4, 1):
        raise DesignError("the MPC needs a single-input model with the four states [theta, theta_dot, x, x_dot]")
    labels = tuple(getattr(plant, "state_labels", STATES))
    if labels != STATES and not all(lab.startswith("x[") for lab in labels):  # python-control's default names
        raise DesignError(f"the MPC needs the states in the order {list(STATES)}, got {list(labels)}")
    input_label = (list(getattr(plant, "input_labels", ["F"])) or ["F"])[0]
    Q = np.eye(4) if Q is None else check_weight("Q", Q, 4, definite=False)
    R = np.eye(1) if R is None else check_weight("R", R, 1, definite=True)
    try:
        P = scipy.linalg.solve_discrete_are(Phi, Gamma, Q, R)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"the DARE for the MPC terminal cost has no stabilising solution ({exc})") from None
    K = np.linalg.solve(R + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi)
    return MPCDesign(
        float(Ts), N, Phi, Gamma, Q, R, P, K, float(u_max), float(x_max), float(theta_max), slack_l1, slack_l2,
        input_label,
    )  # fmt: skip


class SampledController:
    """What the loop, the diagram and the summary read of a controller that the Python
    sampled loop (:mod:`invpend.sim.sampled`) runs: it reads the problem4 state, has no
    LTI realisation (no controller states, no discrete matrices), and ``swings_up`` tells
    whether angles are judged wrapped (2 pi is upright too)."""

    kind = ""
    swings_up = False
    states = STATES
    state_names: tuple[str, ...] = ()
    n_states = 0
    discrete = None


class LinearMPC(SampledController):
    """The MPC as a sampled controller: :meth:`solve` maps the measured state
    (and the cart reference) to the command for the next sample.

    Stateful (the OSQP workspace and its warm start); :meth:`reset` forgets
    the previous solution so that a run is reproducible.

    Reuse: one object serves any number of runs (``simulate`` calls
    :meth:`reset` first, so each run is reproducible and none rebuilds the
    QP); :meth:`retune` swaps in another design (weights, limits, model,
    sample time) keeping the OSQP workspace when the QP's sparsity is
    unchanged, so a studio or a sweep that re-tunes pays no setup.

    Parameters
    ----------
    design : MPCDesign
        What the controller is built from.
    eps : float
        OSQP's absolute and relative tolerance.
    polish : bool
        OSQP's solution polishing (an exact solve on the guessed active set).
    max_iter : int
        OSQP's iteration limit.
    """

    kind = "mpc"

    def __init__(self, design: MPCDesign, *, eps: float = 1e-5, polish: bool = False, max_iter: int = 4000):
        self._osqp = require("osqp")
        self._settings = dict(
            eps_abs=eps,
            eps_rel=eps,
            polishing=polish,
            max_iter=max_iter,
            warm_starting=True,
            adaptive_rho_interval=25,  # by iterations, not by measured time: runs are reproducible
            verbose=False,
        )
        self.setups = 0  # OSQP workspaces built (one, unless retune had to change the QP's structure)
        self._prob = None
        self.retune(design)

    def _matrices(self, design: MPCDesign):
        """The QP's cost (upper triangle of H), q and constraint matrix A for ``design`` (sparse, CSC)."""
        import scipy.sparse as sp

        N, n = design.N, 4
        nx, nu = (N + 1) * n, N
        soft = [i for i, lim in ((I_X, design.x_max), (I_THETA, design.theta_max)) if math.isfinite(lim)]
        ns = N * len(soft)  # one slack per soft-constrained state per predicted sample 1..N
        # cost 1/2 v' H v + q' v over v = [e_0..e_N, u_0..u_{N-1}, s]
        H = sp.block_diag(
            [sp.kron(sp.eye(N), 2 * design.Q), 2 * design.P, sp.kron(sp.eye(N), 2 * design.R)]
            + ([2 * design.slack_l2 * sp.eye(ns)] if ns else []),
            format="csc",
        )
        q = np.concatenate([np.zeros(nx + nu), np.full(ns, design.slack_l1)])
        # dynamics: -e_{k+1} + Phi e_k + Gamma u_k = 0 and e_0 = given
        Ax = sp.kron(sp.eye(N + 1), -sp.eye(n)) + sp.kron(sp.eye(N + 1, k=-1), design.Phi)
        Bu = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), design.Gamma)
        rows = [sp.hstack([Ax, Bu, sp.csc_matrix((nx, ns))])]
        # input box
        rows.append(sp.hstack([sp.csc_matrix((nu, nx)), sp.eye(nu), sp.csc_matrix((nu, ns))]))
        # soft state bounds: e_i,k + s >= lo  and  e_i,k - s <= hi, for k = 1..N; s >= 0
        for j, i in enumerate(soft):
            sel = sp.kron(sp.hstack([sp.csc_matrix((N, 1)), sp.eye(N)]), sp.csc_matrix(([1.0], ([0], [i])), (1, n)))
            S = sp.csc_matrix((np.ones(N), (np.arange(N), j * N + np.arange(N))), (N, ns))
            rows.append(sp.hstack([sel, sp.csc_matrix((N, nu)), S]))
            rows.append(sp.hstack([sel, sp.csc_matrix((N, nu)), -S]))
        if ns:
            rows.append(sp.hstack([sp.csc_matrix((ns, nx + nu)), sp.eye(ns)]))
        A = sp.vstack(rows, format="csc")
        Hu = sp.triu(H, format="csc")
        for M in (Hu, A):
            M.sort_indices()
        return Hu, q, A, soft, (nx, nu, ns)

    def retune(self, design: MPCDesign) -> LinearMPC:
        """Use ``design`` from the next solve on, and forget the warm start.

        When the new QP has the sparsity of the current one (same horizon, same soft
        bounds present, weights and model with the same nonzero pattern) the OSQP
        workspace is kept and only its matrix values and vectors are updated
        (``OSQP.update``); otherwise it is set up afresh (:attr:`setups` counts that).

        Parameters
        ----------
        design : MPCDesign

        Returns
        -------
        LinearMPC
            This controller.
        """
        Hu, q, A, soft, sizes = self._matrices(design)
        pattern = (
            Hu.shape,
            Hu.indptr.tobytes(),
            Hu.indices.tobytes(),
            A.shape,
            A.indptr.tobytes(),
            A.indices.tobytes(),
        )
        self.design, self.Ts = design, design.Ts
        self.gains = {"label": "MPC", "diagram": self._describe(), **design.as_dict()}
        self._soft, (self._nx, self._nu, self._ns) = soft, sizes
        l, u = self._bounds(np.zeros(4), 0.0)
        if self._prob is not None and pattern == self._pattern:
            self._prob.update(Px=Hu.data, Ax=A.data, q=q, l=l, u=u)
        else:
            self._prob = self._osqp.OSQP()
            self._prob.setup(Hu, q, A, l, u, **self._settings)
            self._rho0 = self._prob.settings.rho  # OSQP's initial step size (adaptive rho moves it)
            self._pattern = pattern
            self.setups += 1
        self._m = A.shape[0]
        self._prev = None
        self._prob.warm_start(x=np.zeros(A.shape[1]), y=np.zeros(self._m))
        return self

    def _describe(self) -> str:
        d = self.design
        bounds = [f"|u| <= {d.u_max:g} {d.input_unit}" if math.isfinite(d.u_max) else "u free"]
        bounds += [f"soft |x| <= {d.x_max:g} m"] if math.isfinite(d.x_max) else []
        bounds += [f"soft |θ| <= {d.theta_max:g} rad"] if math.isfinite(d.theta_max) else []
        return (
            f"linear MPC (OSQP), N = {d.N}, Ts = {d.Ts * 1e3:g} ms\n"
            f"min sum e'Qe + u'Ru + e_N'P e_N (P: DARE)\n" + ", ".join(bounds)
        )

    def _bounds(self, e0: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray]:
        d, N, n = self.design, self.design.N, 4
        nx, nu, ns = self._nx, self._nu, self._ns
        leq = np.zeros(nx)
        leq[:n] = -e0
        lo = [leq, np.full(nu, -d.u_max)]
        hi = [leq.copy(), np.full(nu, d.u_max)]
        for i in self._soft:
            lim = d.x_max if i == I_X else d.theta_max
            shift = r if i == I_X else 0.0  # the bound on x is on e_x + r
            lo += [np.full(N, -lim - shift), np.full(N, -np.inf)]
            hi += [np.full(N, np.inf), np.full(N, lim - shift)]
        if ns:
            lo.append(np.zeros(ns))
            hi.append(np.full(ns, np.inf))
        return np.concatenate(lo), np.concatenate(hi)

    def reset(self) -> None:
        """Forget the warm start and the step size OSQP adapted (the next solve starts as after setup,
        so a run does not depend on the runs made before it with the same controller)."""
        self._prev = None
        self._prob.update_settings(rho=self._rho0)
        self._prob.warm_start(x=np.zeros(self._nx + self._nu + self._ns), y=np.zeros(self._m))

    def solve(self, z, r: float = 0.0) -> SampledStep:
        """The first move of the optimal plan from the measured state ``z``
        [theta, theta_dot, x, x_dot] with the cart reference ``r`` [m].

        Parameters
        ----------
        z : array_like, shape (4,)
            Measured state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
        r : float
            Cart-position reference [m].

        Returns
        -------
        SampledStep
            The command and the solver's report.
        """
        t0 = time.perf_counter()
        d, N, n = self.design, self.design.N, 4
        e0 = np.asarray(z, dtype=float) - np.array([0.0, 0.0, r, 0.0])
        l, u = self._bounds(e0, r)
        self._prob.update(l=l, u=u)
        if self._prev is not None:  # shift the previous plan by one sample
            x, y = self._prev
            e, uu, s = x[: self._nx].reshape(N + 1, n), x[self._nx : self._nx + self._nu], x[self._nx + self._nu :]
            e = np.vstack([e0, e[2:], d.Phi @ e[-1] - (d.Gamma @ (d.K @ e[-1]))])
            uu = np.concatenate([uu[1:], -(d.K @ e[-2])])
            self._prob.warm_start(x=np.concatenate([e.ravel(), uu, s]), y=y)
        res = self._prob.solve(raise_error=False)
        status = res.info.status
        ok = status in ("solved", "solved inaccurate") and res.x is not None and np.all(np.isfinite(res.x))
        if ok:
            self._prev = (res.x.copy(), res.y.copy())
            u_raw = float(res.x[self._nx])
            u0 = float(np.clip(u_raw, -d.u_max, d.u_max))  # ADMM meets the box only to eps
            slack = float(np.max(res.x[self._nx + self._nu :], initial=0.0))
        else:  # never fail to return a command
            if self._prev is not None and N > 1:
                u0 = float(self._prev[0][self._nx + 1])
            else:
                u0 = float(-(d.K @ e0)[0])
            u0 = float(np.clip(u0, -d.u_max, d.u_max))
            status, slack, self._prev, u_raw = f"fallback ({status})", math.nan, None, math.nan
        return SampledStep(
            u=u0,
            status=status,
            solve_time=float(res.info.solve_time),
            wall_time=time.perf_counter() - t0,
            iterations=int(res.info.iter),
            max_slack=max(slack, 0.0) if math.isfinite(slack) else slack,
            u_raw=u_raw,
        )

    def __call__(self, t: float, z, r: float) -> SampledStep:
        return self.solve(z, r)


def linear_mpc(plant, Ts: float, **options) -> LinearMPC:
    """:func:`mpc_design` and the OSQP controller on it in one call; keywords
    ``eps``, ``polish``, ``max_iter`` go to :class:`LinearMPC`, the rest to
    :func:`mpc_design`.

    Parameters
    ----------
    plant : control.StateSpace
        The continuous plant.
    Ts : float
        Sample time [s].
    **options : object
        Keywords of :func:`mpc_design` and :class:`LinearMPC`.

    Returns
    -------
    LinearMPC
        The controller.
    """
    solver = {k: options.pop(k) for k in ("eps", "polish", "max_iter") if k in options}
    return LinearMPC(mpc_design(plant, Ts, **options), **solver)
