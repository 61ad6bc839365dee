"""Trajectory optimisation and its tracking: a direct-collocation swing-up
(CasADi, IPOPT) followed on the plant by time-varying LQR, handed over to the
upright LQR at its end (Tedrake, Underactuated Robotics, ch. "Trajectory
optimization" and "Linear quadratic regulators"; Drake's DirectCollocation +
FiniteHorizonLinearQuadraticRegulator).

Collocation: Hermite-Simpson (Hargraves and Paris 1987, the scheme of
Drake's DirectCollocation): states z_k and forces u_k at N + 1 knots, the
force linear between knots, the state a cubic through z_k, z_{k+1} with
slopes f(z_k, u_k), f(z_{k+1}, u_{k+1}), and the dynamics enforced at each
interval's midpoint.  The dynamics are :func:`invpend.design.nmpc.casadi_dynamics`
(accelerations_core on CasADi symbols).  Objective "effort" minimises the
integral of u^2 over a fixed duration T, "time" minimises T (plus a small
effort term that makes the bang-bang solution unique).

TVLQR: along the trajectory, A(t) = df/dz, B(t) = df/du (CasADi Jacobians of
the same model), and S(t) from the Riccati equation integrated backward::

    -S' = A'S + SA - S B R^-1 B' S + Q,    S(T) = S_LQR (the upright LQR's),

so that the cost-to-go joins the upright LQR's at the hand-over;
u = u_ref(t) - R^-1 B(t)' S(t) (z - z_ref(t)).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..errors import DesignError
from ..models.linear import linearize
from ..params import Params
from .lqr import check_weight, lqr
from .mpc import SampledController, SampledStep, require


@dataclasses.dataclass(frozen=True)
class Collocation:
    """A collocated trajectory.

    Attributes
    ----------
    t : ndarray (N + 1,)
        Knot times [s].
    z : ndarray (N + 1, 4)
        Knot states [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]] (problem4 convention).
    u : ndarray (N + 1,)
        Knot forces [N] (linear in between).
    dz : ndarray (N + 1, 4)
        f(z_k, u_k): the slopes of the cubic state interpolant [rad/s, rad/s^2, m/s, m/s^2].
    status : str
        IPOPT's return status.
    max_defect : float
        Largest residual of the collocation equations.
    objective : str
        ``"effort"`` or ``"time"``.
    params : Params
        The model it was optimised on.
    """

    t: np.ndarray
    z: np.ndarray
    u: np.ndarray
    dz: np.ndarray
    status: str
    max_defect: float
    objective: str
    params: Params

    @property
    def duration(self) -> float:
        """The trajectory's length T [s]."""
        return float(self.t[-1])

    def _interval(self, t: float) -> tuple[int, float, float]:
        k = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2))
        h = self.t[k + 1] - self.t[k]
        return k, h, (t - self.t[k]) / h

    def state(self, t: float) -> np.ndarray:
        """The cubic Hermite interpolant at t (clamped to [0, T]).

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        ndarray, shape (4,)
            The reference state [rad, rad/s, m, m/s].
        """
        t = min(max(t, 0.0), self.duration)
        k, h, s = self._interval(t)
        h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * self.z[k] + h10 * h * self.dz[k] + h01 * self.z[k + 1] + h11 * h * self.dz[k + 1]

    def input(self, t: float) -> float:
        """The force at t [N]: linear between knots.

        Parameters
        ----------
        t : float
            Time [s] (clamped to [0, T]).

        Returns
        -------
        float
            The reference force [N].
        """
        t = min(max(t, 0.0), self.duration)
        return float(np.interp(t, self.t, self.u))


def collocate_swing_up(
    params: Params,
    *,
    z0=(math.pi, 0.0, 0.0, 0.0),
    N: int = 60,
    objective: str = "effort",
    duration: float = 2.0,
    u_max: float = 10.0,
    x_max: float = 0.8,
    tol: float = 1e-10,
    max_iter: int = 3000,
) -> Collocation:
    """A swing-up from ``z0`` to upright at rest at x = 0 (theta = 0: from
    theta0 = pi the optimiser chooses which way to swing).

    ``objective`` "effort" (fixed ``duration`` [s]) or "time" (``duration`` is
    the initial guess).  Bounds ``|u|`` <= u_max [N], ``|x|`` <= x_max [m] at every
    knot and midpoint.

    Parameters
    ----------
    params : Params
        The model (SI units).
    z0 : sequence of 4 float
        Initial state [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]]; hanging at rest by default.
    N : int
        Number of intervals.
    objective : {"effort", "time"}
        Minimise the integral of u^2 over ``duration``, or the time.
    duration : float
        T [s], fixed ("effort") or the initial guess ("time").
    u_max : float
        Force bound [N].
    x_max : float
        Track bound [m].
    tol : float
        IPOPT's tolerance.
    max_iter : int
        IPOPT's iteration limit.

    Returns
    -------
    Collocation
        The trajectory, IPOPT's status and the largest defect.
    """
    ca = require("casadi")
    from .nmpc import casadi_dynamics

    if objective not in ("effort", "time"):
        raise DesignError(f"objective must be 'effort' or 'time', got {objective!r}")
    if not (isinstance(N, int) and 4 <= N <= 2000):
        raise DesignError(f"the number of collocation intervals must be an integer in [4, 2000], got {N!r}")
    if not (duration > 0 and u_max > 0 and x_max > 0 and math.isfinite(u_max)):
        raise DesignError("duration, u_max and x_max must be > 0 (u_max finite)")
    f = casadi_dynamics(params)
    opti = ca.Opti()
    Z = opti.variable(4, N + 1)
    U = opti.variable(1, N + 1)
    T = opti.variable() if objective == "time" else duration
    effort = _hermite_simpson(opti, f, Z, U, T / N, x_max)
    z0 = np.asarray(z0, dtype=float)
    opti.subject_to(Z[:, 0] == z0)
    opti.subject_to(Z[:, N] == np.zeros(4))
    opti.subject_to(U[0, N] == 0)  # ends at rest upright: an equilibrium, where the LQR takes over
    opti.subject_to(opti.bounded(-u_max, U, u_max))
    opti.subject_to(opti.bounded(-x_max, Z[2, :], x_max))
    if objective == "time":
        opti.subject_to(opti.bounded(0.2, T, 20.0))
        opti.minimize(T + 1e-3 * effort)
        opti.set_initial(T, duration)
    else:
        opti.minimize(effort)
    # a guess that breaks the symmetry of hanging at rest: a swing out and back, then up
    s = np.linspace(0, 1, N + 1)
    opti.set_initial(Z[0, :], z0[0] * (1 - s) + 0.8 * np.sin(np.pi * s))
    opti.set_initial(U, 0.5 * u_max * np.sin(2 * np.pi * s))
    sol, status = _solve(opti, tol, max_iter)
    Tn = float(sol.value(T)) if objective == "time" else float(duration)
    z = np.asarray(sol.value(Z)).T
    u = np.asarray(sol.value(U)).ravel()
    g = np.asarray(sol.value(opti.g)).ravel()
    lbg, ubg = np.asarray(sol.value(opti.lbg)).ravel(), np.asarray(sol.value(opti.ubg)).ravel()
    defect = float(np.max(np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0)))
    dz = np.array([np.asarray(f(z[k], u[k])).ravel() for k in range(N + 1)])
    return Collocation(np.linspace(0, Tn, N + 1), z, u, dz, status, defect, objective, params)


def _hermite_simpson(opti, f, Z, U, h, x_max: float):
    """The Hermite-Simpson defects of every interval as constraints (and the track bound at the
    midpoints); the effort, the integral of u^2 by Simpson's rule."""
    effort = 0
    for k in range(Z.shape[1] - 1):
        zk, zk1, uk, uk1 = Z[:, k], Z[:, k + 1], U[0, k], U[0, k + 1]
        fk, fk1 = f(zk, uk), f(zk1, uk1)
        uc = (uk + uk1) / 2
        zc = (zk + zk1) / 2 + h / 8 * (fk - fk1)
        fc = f(zc, uc)
        opti.subject_to(zk1 - zk - h / 6 * (fk + 4 * fc + fk1) == 0)
        opti.subject_to(opti.bounded(-x_max, zc[2], x_max))
        effort += h / 6 * (uk**2 + 4 * uc**2 + uk1**2)
    return effort


def _solve(opti, tol: float, max_iter: int):
    """IPOPT on ``opti``: the solution and its status; a one-line DesignError when it did not converge."""
    opti.solver(
        "ipopt",
        {"print_time": False, "error_on_fail": False},
        {"print_level": 0, "sb": "yes", "tol": tol, "constr_viol_tol": tol, "max_iter": max_iter},
    )
    try:
        sol = opti.solve()
        status = str(sol.stats().get("return_status", "unknown"))
    except RuntimeError:  # Opti raises when IPOPT fails; its stats still say how
        sol, status = None, str(opti.stats().get("return_status", "unknown"))
    if sol is None or status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        raise DesignError(
            f"the collocation swing-up did not converge (IPOPT: {status}); "
            "try a longer trajectory_duration, more knots or wider limits"
        )
    return sol, status


@dataclasses.dataclass(frozen=True)
class TVLQR:
    """Time-varying LQR gains along a trajectory: K(t) at ``t`` (interpolated linearly), and S(t).

    Parameters
    ----------
    t : ndarray (n,)
        Times [s].
    K : ndarray (n, 4)
        Gains [N/rad, N s/rad, N/m, N s/m] at ``t``.
    S : ndarray (n, 4, 4)
        Riccati solutions at ``t``.
    """

    t: np.ndarray
    K: np.ndarray  # (n, 4)
    S: np.ndarray  # (n, 4, 4)

    def gain(self, t: float) -> np.ndarray:
        """K(t), interpolated linearly between the stored times.

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        ndarray, shape (4,)
            The gain.
        """
        return np.array([np.interp(t, self.t, self.K[:, i]) for i in range(4)])


def tvlqr(traj: Collocation, *, Q=None, R: float = 0.1, S_final=None, n_out: int = 400) -> TVLQR:
    """Integrate the Riccati equation backward along ``traj`` (scipy ``solve_ivp``,
    LSODA, rtol 1e-8) from S(T) = ``S_final`` (default: the upright LQR's S for Q, R).

    Parameters
    ----------
    traj : Collocation
        The trajectory.
    Q : array_like, shape (4, 4), optional
        State weight; diag(10, 1, 10, 1) by default.
    R : float
        Input weight [1/N^2].
    S_final : array_like, shape (4, 4), optional
        S(T).
    n_out : int
        Number of times K and S are stored at.

    Returns
    -------
    TVLQR
        K(t) and S(t).
    """
    ca = require("casadi")
    from scipy.integrate import solve_ivp

    from .nmpc import casadi_dynamics

    Q = np.diag([10.0, 1.0, 10.0, 1.0]) if Q is None else check_weight("Q", Q, 4, definite=False)
    if not R > 0:
        raise DesignError(f"R must be > 0, got {R!r}")
    if S_final is None:
        S_final = lqr(linearize(traj.params), Q=Q, R=[[R]]).S
    f = casadi_dynamics(traj.params)
    z, u = ca.SX.sym("z", 4), ca.SX.sym("u")
    jac = ca.Function("AB", [z, u], [ca.jacobian(f(z, u), z), ca.jacobian(f(z, u), u)])

    def AB(t):
        A, B = jac(traj.state(t), traj.input(t))
        return np.asarray(A), np.asarray(B)

    def rhs(t, s):
        S = s.reshape(4, 4)
        A, B = AB(t)
        dS = -(A.T @ S + S @ A - S @ B @ B.T @ S / R + Q)
        return dS.ravel()

    T = traj.duration
    sol = solve_ivp(rhs, (T, 0.0), np.asarray(S_final).ravel(), method="LSODA", rtol=1e-8, atol=1e-8, dense_output=True)
    if not sol.success:
        raise DesignError(f"the Riccati equation along the trajectory did not integrate ({sol.message})")
    ts = np.linspace(0.0, T, n_out)
    S = np.array([sol.sol(t).reshape(4, 4) for t in ts])
    S = 0.5 * (S + S.transpose(0, 2, 1))
    K = np.array([(AB(t)[1].T @ S_i / R).ravel() for t, S_i in zip(ts, S)])
    return TVLQR(ts, K, S)


class TVLQRTracker(SampledController):
    """Track a collocated swing-up with TVLQR, then hold upright with the LQR
    (hand-over at the trajectory's end), as a sampled controller.

    Angles enter wrapped: the tracking error uses the difference of the
    plant's and the reference's angles wrapped to (-pi, pi]; after the
    hand-over the LQR acts on the wrapped angle.

    Parameters
    ----------
    traj : Collocation
        The swing-up to track.
    gains : TVLQR
        The time-varying gains along it.
    K_upright : array_like, shape (4,)
        The upright LQR's gain.
    Ts : float
        Sample time [s].
    u_max : float
        Force saturation [N].
    """

    kind = "tvlqr"
    swings_up = True

    def __init__(self, traj: Collocation, gains: TVLQR, K_upright, Ts: float, *, u_max: float = math.inf):
        if not (math.isfinite(Ts) and Ts > 0):
            raise DesignError(f"the sample time must be > 0, got {Ts!r}")
        self.traj, self.tv, self.Ts, self.u_max = traj, gains, float(Ts), u_max
        self.K_up = np.asarray(K_upright, dtype=float).reshape(4)
        self.gains = {
            "label": "trajopt + TVLQR",
            "diagram": (
                f"direct collocation ({traj.objective}), T = {traj.duration:.3g} s\n"
                f"TVLQR u = u*(t) - K(t)(z - z*(t)), Ts = {Ts * 1e3:g} ms\nthen upright LQR at t = T"
            ),
            "objective": traj.objective,
            "trajectory_duration": traj.duration,
            "knots": len(traj.t),
            "collocation_status": traj.status,
            "max_defect": traj.max_defect,
            "K_upright": self.K_up.tolist(),
            "Ts": self.Ts,
        }
        self.reset()

    def reset(self) -> None:
        """Forget the hand-over (a new run)."""
        self.handover_time = None
        self.handover_state = None

    def __call__(self, t: float, z, r: float) -> SampledStep:
        t0 = time.perf_counter()
        z = np.asarray(z, dtype=float)
        if t < self.traj.duration - 1e-12:
            e = z - self.traj.state(t)
            e[0] = math.atan2(math.sin(e[0]), math.cos(e[0]))
            u, law = self.traj.input(t) - float(self.tv.gain(t) @ e), "tvlqr"
        else:
            if self.handover_time is None:
                self.handover_time, self.handover_state = float(t), z.copy()
            e = z - np.array([0.0, 0.0, r, 0.0])
            e[0] = math.atan2(math.sin(e[0]), math.cos(e[0]))
            u, law = -float(self.K_up @ e), "lqr"
        return SampledStep(float(np.clip(u, -self.u_max, self.u_max)), law, time.perf_counter() - t0)


def trajopt_tvlqr(
    params: Params,
    Ts: float,
    *,
    objective: str = "effort",
    duration: float = 2.0,
    N: int = 60,
    u_max: float = 10.0,
    x_max: float = 0.8,
    Q=None,
    R: float = 0.1,
    trajectory: Collocation | None = None,
) -> TVLQRTracker:
    """Collocate a swing-up on ``params`` and build its TVLQR tracker with the upright LQR hand-over.

    Reuse: the tracker serves any number of runs (``simulate`` resets it); the collocation is
    most of the build (seconds, against a fraction of a second for the Riccati equation), so a
    caller that changes only the tracking weights ``Q``, ``R`` or ``Ts`` passes the earlier
    tracker's ``traj`` as ``trajectory`` and skips it (``objective``, ``duration``, ``N``,
    ``u_max``, ``x_max`` are then the trajectory's, not re-solved).

    Parameters
    ----------
    params : Params
        The model the trajectory and the gains are designed on.
    Ts : float
        The tracker's sample time [s].
    objective, duration, N, u_max, x_max
        As :func:`collocate_swing_up` (``duration`` [s], ``u_max`` [N], ``x_max`` [m]).
    Q : array_like, optional
        TVLQR and upright-LQR state weight (default diag(10, 1, 10, 1)).
    R : float
        Input weight.
    trajectory : Collocation, optional
        A collocated swing-up to track instead of solving one.

    Returns
    -------
    TVLQRTracker
    """
    traj = trajectory
    if traj is None:
        traj = collocate_swing_up(params, N=N, objective=objective, duration=duration, u_max=u_max, x_max=x_max)
    Qm = np.diag([10.0, 1.0, 10.0, 1.0]) if Q is None else Q
    up = lqr(linearize(params), Q=Qm, R=[[R]])
    return TVLQRTracker(traj, tvlqr(traj, Q=Qm, R=R, S_final=up.S), up.K, Ts, u_max=u_max)
