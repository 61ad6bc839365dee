"""Nonlinear MPC of the cart-pole with CasADi: swing-up from hanging down and
balancing, within the force and track limits.

The prediction model is the one dynamics function,
:func:`invpend.models.nonlinear.accelerations_core`, called on CasADi
symbols (:func:`casadi_dynamics`; its plain arithmetic and ``np.sin`` /
``np.cos`` dispatch to CasADi's own), integrated by classic Runge-Kutta 4
with ``substeps`` steps per sample.  The optimal-control problem is
transcribed by multiple shooting (states and inputs at every sample are
decision variables, the RK4 map an equality constraint) and solved by IPOPT;
every solve starts from the previous solution shifted by one sample (states,
inputs and multipliers), the warm start of real-time NMPC (Diehl, Bock and
Schloeder 2005; acados's "pendulum on cart" example).

Cost, with the angle entering through 1 - cos(theta) so that any multiple of
2 pi is upright::

    sum_k  w_theta (1 - cos theta_k) + w_rate theta_k'^2 + w_x (x_k - r)^2 + w_v x_k'^2 + w_u u_k^2
    + terminal_factor * (the same stage terms without u at k = N)

Constraints: ``|u_k| <= u_max`` (hard), ``|x_k| <= x_max`` (hard, k >= 1).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numpy as np

from ..errors import DesignError
from ..models.nonlinear import accelerations_core
from ..params import Params
from ..specs.scenario_spec import NMPCWeightsSpec
from .mpc import SampledController, SampledStep, require

# the defaults are the scenario file's (typed once, in its spec)
_W = NMPCWeightsSpec()
_WEIGHT_FIELDS = ("theta", "rate", "x", "v", "u", "terminal_factor")


def casadi_dynamics(params: Params, *, input: str = "force"):
    """dz/dt = f(z, u) as a CasADi ``Function`` (SX) built from
    :func:`~invpend.models.nonlinear.accelerations_core` itself.

    Parameters
    ----------
    params : Params
        The prediction model's parameters (SI units).
    input : {"force", "acceleration"}
        What u is: the force [N] or the cart acceleration [m/s^2].

    Returns
    -------
    casadi.Function
        ``f(z, u) -> dz``, z = [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
    """
    ca = require("casadi")

    p = params
    z = ca.SX.sym("z", 4)
    u = ca.SX.sym("u")
    with warnings.catch_warnings():
        # np.sin / np.cos on an SX dispatch to casadi's sin / cos; casadi warns that numpy mode may change
        warnings.simplefilter("ignore", FutureWarning)
        thdd, xdd = accelerations_core(p.M, p.m, p.b, p.l, p.I, p.g, p.c, z[0], z[1], z[3], u, input == "force")
    if not isinstance(thdd, ca.SX):
        raise DesignError("accelerations_core did not give a CasADi expression for CasADi symbols")
    return ca.Function("f", [z, u], [ca.vertcat(z[1], thdd, z[3], xdd)], ["z", "u"], ["dz"])


def rk4_map(f, Ts: float, substeps: int):
    """z(k+1) = Phi(z(k), u(k)): ``substeps`` classic RK4 steps of ``f`` with u held over Ts.

    Parameters
    ----------
    f : casadi.Function
        ``f(z, u) -> dz`` (:func:`casadi_dynamics`).
    Ts : float
        Sample time [s].
    substeps : int
        RK4 steps per sample.

    Returns
    -------
    casadi.Function
        ``Phi(z, u) -> z_next``.
    """
    ca = require("casadi")
    z = ca.SX.sym("z", 4)
    u = ca.SX.sym("u")
    h = Ts / substeps
    y = z
    for _ in range(substeps):
        k1 = f(y, u)
        k2 = f(y + h / 2 * k1, u)
        k3 = f(y + h / 2 * k2, u)
        k4 = f(y + h * k3, u)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("Phi", [z, u], [y], ["z", "u"], ["z_next"])


def _ipopt(name: str, nlp: dict, max_iter: int, *, warm: bool):
    ca = require("casadi")
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": 1e-6,
        "ipopt.acceptable_tol": 1e-4,
        "ipopt.max_iter": max_iter,
        "error_on_fail": False,
    }
    if warm:  # start from the shifted primal-dual solution, close to the central path
        opts |= {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-3}
    return ca.nlpsol(name, "ipopt", nlp, opts)


@dataclasses.dataclass(frozen=True)
class NMPCWeights:
    """Stage weights of the NMPC cost (module docstring); the terminal state counts ``terminal_factor`` times.

    Parameters
    ----------
    theta : float
        On 1 - cos(theta), theta [rad] (dimensionless weight).
    rate : float
        On theta'^2 [s^2/rad^2].
    x : float
        On (x - r)^2 [1/m^2], x and r [m].
    v : float
        On x'^2 [s^2/m^2].
    u : float
        On u^2 [1/N^2], u the force [N].
    terminal_factor : float
        How many times the terminal state's stage cost counts.
    """

    theta: float = _W.theta
    rate: float = _W.rate
    x: float = _W.x
    v: float = _W.v
    u: float = _W.u
    terminal_factor: float = _W.terminal_factor


class NonlinearMPC(SampledController):
    """Nonlinear MPC as a sampled controller (see the module docstring).

    Parameters
    ----------
    params : Params
        The prediction model's parameters.
    Ts : float
        Sample time [s].
    N : int
        Horizon in samples.
    u_max, x_max : float
        Force [N] and cart-position [m] bounds.
    weights : NMPCWeights
        The cost's weights.
    substeps : int
        RK4 steps per sample in the prediction.
    max_iter : int
        IPOPT iterations per sample (the cold first solve gets 10 times as many).
    input : {"force", "acceleration"}
        What the command is: force [N] or cart acceleration [m/s^2].
    """

    kind = "nmpc"
    swings_up = True

    def __init__(
        self,
        params: Params,
        Ts: float,
        *,
        N: int = 30,
        u_max: float = 10.0,
        x_max: float = 0.8,
        weights: NMPCWeights = NMPCWeights(),
        substeps: int = 1,
        max_iter: int = 15,
        input: str = "force",
    ):
        ca = require("casadi")
        if not (math.isfinite(Ts) and Ts > 0):
            raise DesignError(f"the NMPC sample time must be > 0, got {Ts!r}")
        if not (isinstance(N, int) and 2 <= N <= 500):
            raise DesignError(f"the NMPC horizon must be an integer in [2, 500], got {N!r}")
        if not (u_max > 0 and x_max > 0 and math.isfinite(u_max)):
            raise DesignError("the NMPC needs a finite force bound u_max > 0 and a track bound x_max > 0")
        self.params, self.Ts, self.N = params, float(Ts), N
        self.substeps, self.max_iter = substeps, max_iter
        Phi = rk4_map(casadi_dynamics(params, input=input), Ts, substeps)
        Z = ca.SX.sym("Z", 4, N + 1)
        U = ca.SX.sym("U", 1, N)
        # parameters: the measured state, the cart reference and the weights (retune changes them, no rebuild)
        p = ca.SX.sym("p", 5 + len(_WEIGHT_FIELDS))
        w = dict(zip(_WEIGHT_FIELDS, ca.vertsplit(p[5:])))

        def stage(z, r):
            return (
                w["theta"] * (1 - ca.cos(z[0])) + w["rate"] * z[1] ** 2 + w["x"] * (z[2] - r) ** 2 + w["v"] * z[3] ** 2
            )

        J = 0
        g = [Z[:, 0] - p[:4]]
        for k in range(N):
            J += stage(Z[:, k], p[4]) + w["u"] * U[0, k] ** 2
            g.append(Phi(Z[:, k], U[0, k]) - Z[:, k + 1])
        J += w["terminal_factor"] * stage(Z[:, N], p[4])
        self._nz = 4 * (N + 1)
        nlp = {"x": ca.vertcat(ca.vec(Z), ca.vec(U)), "p": p, "f": J, "g": ca.vertcat(*g)}
        self._solver = _ipopt("nmpc", nlp, max_iter, warm=True)
        self._solver_cold = _ipopt("nmpc_cold", nlp, 10 * max_iter, warm=False)
        self._ng = 4 * (N + 1)
        self.retune(weights=weights, u_max=u_max, x_max=x_max)

    def retune(self, *, weights: NMPCWeights | None = None, u_max: float | None = None, x_max: float | None = None):
        """Change the cost weights and the force and track bounds without rebuilding the solver
        (they are NLP parameters and variable bounds), and forget the warm start.

        Parameters
        ----------
        weights : NMPCWeights, optional
        u_max : float, optional
            Force bound [N] (the plant's input unit).
        x_max : float, optional
            Cart bound in the prediction [m].

        Returns
        -------
        NonlinearMPC
            This controller.
        """
        w = self.w if weights is None else weights
        u_max = self.u_max if u_max is None else u_max
        x_max = self.x_max if x_max is None else x_max
        if not (u_max > 0 and x_max > 0 and math.isfinite(u_max)):
            raise DesignError("the NMPC needs a finite force bound u_max > 0 and a track bound x_max > 0")
        if not all(math.isfinite(getattr(w, f)) and getattr(w, f) >= 0 for f in _WEIGHT_FIELDS):
            raise DesignError(f"the NMPC weights must be finite and >= 0, got {w}")
        self.w, self.u_max, self.x_max = w, float(u_max), float(x_max)
        self._wvec = np.array([getattr(w, f) for f in _WEIGHT_FIELDS], dtype=float)
        N = self.N
        lbz = np.tile([-np.inf, -np.inf, -x_max, -np.inf], N + 1)
        ubz = -lbz
        lbz[2], ubz[2] = -np.inf, np.inf  # the measured state may already be past the bound
        self._lbx = np.concatenate([lbz, np.full(N, -u_max)])
        self._ubx = np.concatenate([ubz, np.full(N, u_max)])
        self.gains = {
            "label": "NMPC",
            "diagram": (
                f"nonlinear MPC (CasADi, IPOPT), N = {N}, Ts = {self.Ts * 1e3:g} ms\n"
                f"multiple shooting, RK4 on accelerations_core\n|u| <= {u_max:g} N, |x| <= {x_max:g} m"
            ),
            "Ts": self.Ts,
            "horizon": N,
            "u_max": self.u_max,
            "x_max": self.x_max,
            "weights": dataclasses.asdict(w),
            "substeps": self.substeps,
            "solver": "ipopt",
        }
        self.reset()
        return self

    def reset(self) -> None:
        """Forget the warm start (the next solve starts cold, from the symmetric-breaking guess)."""
        self._guess = None
        self.last_plan = None  # (Z, U) of the last solve

    def _cold_guess(self, z: np.ndarray) -> np.ndarray:
        """A guess that breaks the hanging-down symmetry: the angle interpolated to the nearest upright."""
        N = self.N
        target = 2 * math.pi * round(z[0] / (2 * math.pi) + (1e-9 if z[0] >= 0 else -1e-9))
        if abs(z[0] - target) > math.pi - 1e-6:  # exactly hanging: swing through +x first
            target = z[0] - math.pi
        th = np.linspace(z[0], target, N + 1)
        Z = np.column_stack([th, np.zeros(N + 1), np.zeros(N + 1), np.zeros(N + 1)])
        Z[0] = z
        return np.concatenate([Z.ravel(), np.zeros(N)])

    def prepare(self, z, r: float = 0.0) -> SampledStep:
        """Initialise the solver before the loop starts, as a rig does before switching on: the cold
        solve (up to 10 times ``max_iter`` iterations) at the known initial state ``z``, kept unshifted
        as the warm start of the first sample at that same state, so that every sample of the run is
        a warm, real-time solve.  :func:`invpend.sim.sampled.simulate_sampled` calls it after
        :meth:`reset` and reports its time apart from the samples'.

        Parameters
        ----------
        z : array_like
            The measured state at t = 0 [theta [rad], theta_dot [rad/s], x [m], x_dot [m/s]].
        r : float
            The cart reference at t = 0 [m].

        Returns
        -------
        SampledStep
            The cold solve's command, status, time [s] and iterations.
        """
        self.reset()
        return self._solve(z, r, shift=False)

    def __call__(self, t: float, z, r: float) -> SampledStep:
        """The command for the sample at ``t`` [s] from the measured state ``z`` with the cart reference ``r`` [m]."""
        return self._solve(z, r, shift=True)

    def _solve(self, z, r: float, *, shift: bool) -> SampledStep:
        z = np.asarray(z, dtype=float)
        N = self.N
        cold = self._guess is None
        if cold:
            x0, lam_x, lam_g = self._cold_guess(z), np.zeros(self._nz + N), np.zeros(self._ng)
        else:
            x0, lam_x, lam_g = self._guess
        p = np.concatenate([z, [r], self._wvec])
        t0 = time.perf_counter()
        solver = self._solver_cold if cold else self._solver
        sol = solver(x0=x0, lam_x0=lam_x, lam_g0=lam_g, p=p, lbx=self._lbx, ubx=self._ubx, lbg=0, ubg=0)
        stats = solver.stats()
        elapsed = time.perf_counter() - t0
        w = np.asarray(sol["x"]).ravel()
        status = str(stats.get("return_status", "unknown"))
        if not np.all(np.isfinite(w)):
            u0 = 0.0 if self._guess is None else float(self._guess[0][self._nz + 1])
            self._guess = None
            return SampledStep(float(np.clip(u0, -self.u_max, self.u_max)), f"fallback ({status})", elapsed, 0)
        # shift by one sample for the next call: drop the first state and input, repeat the last
        Z = w[: self._nz].reshape(N + 1, 4)
        U = w[self._nz :]
        lx = np.asarray(sol["lam_x"]).ravel()
        lg = np.asarray(sol["lam_g"]).ravel()
        lxz, lxu = lx[: self._nz].reshape(N + 1, 4), lx[self._nz :]
        lgz = lg.reshape(N + 1, 4)
        k = 1 if shift else 0  # prepare(): the next solve is at the same instant, unshifted

        def shifted(a):
            return np.concatenate([a[k:], a[len(a) - k :]]) if k else a

        self._guess = (
            np.concatenate([shifted(Z).ravel(), shifted(U)]),
            np.concatenate([shifted(lxz).ravel(), shifted(lxu)]),
            shifted(lgz).ravel(),
        )
        self.last_plan = (Z, U)
        u0 = float(np.clip(U[0], -self.u_max, self.u_max))
        return SampledStep(u0, status, elapsed, int(stats.get("iter_count", 0)))
