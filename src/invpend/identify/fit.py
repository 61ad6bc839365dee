"""Simulation-error identification: least squares over the simulated outputs.

For parameters p (the ones asked for) and each experiment's initial state z0
(fitted, or taken from the data), the plant is simulated through the measured
input (:mod:`invpend.sim.series`, input held between samples) and
``scipy.optimize.least_squares`` minimises

    sum over experiments e, signals s in (theta, x), fit samples k of
        (w_es (y_sim - y_meas))^2

with w_es = 1/(the signal's spread) in a first pass and 1/(the first pass's
residual RMS of that signal) in a second, so that each signal counts by its
noise (feasible weighted least squares).  Uncertainty from the Jacobian at the
optimum: cov = s^2 (J^T J)^-1, s^2 = cost/(N - k); 95 % intervals with
Student's t.  The last ``holdout`` fraction of every experiment is not used by
the fit; the NRMSE fit % is reported on it.

Identifiability is read from the Jacobian's singular values (relative
threshold :data:`RANK_TOL`): see :func:`identifiability`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import DataError, IdentifiabilityError
from ..params import Motor, Params
from . import model
from .data import MIN_SAMPLES, Experiment

#: integration tolerances of the fit's simulations: far below any sensor's noise, and the
#: finite-difference Jacobian's error (~ RTOL / FD_STEP) stays ~1e-4 relative
RTOL, ATOL = 1e-8, 1e-10
#: singular values of the column-scaled Jacobian (outputs in units of their noise, parameters
#: relative to their value) count as zero below RANK_TOL times the largest, or below ABS_TOL:
#: a 100 % change along that direction would move all outputs together by < 1e-3 noise units
RANK_TOL = 1e-6
ABS_TOL = 1e-3
#: the fit keeps each parameter below this multiple of its starting value (runaway values
#: make the plant stiff and the simulation slow without bound)
MAX_FACTOR = 1e3
#: relative finite-difference step on the physical arguments and the initial states
FD_STEP = 1e-6
#: the order in which parameters are proposed for fixing: the easiest to measure on a rig first
FIX_PREFERENCE = ("m", "l", "M", "r", "N", "R", "Kt", "Ke", "I", "b", "c")
STATE_SCALE = np.array([1.0, 1.0, 0.1, 0.1])  # [rad, rad/s, m, m/s]
SIGNALS = ("theta", "x")


@dataclasses.dataclass(frozen=True)
class Identification:
    """The result of :func:`identify` (SI units, problem4 convention).

    ``estimates``, ``std_errors``, ``intervals`` (95 %) map each fitted
    parameter name to its value; ``params``/``motor`` are the full fitted plant
    (fixed values included); ``correlation`` is in the order of ``fitted``.
    ``fit_percent[experiment][signal]`` is the NRMSE fit % on the held-out tail
    (``fit_percent_train`` on the samples used).  ``simulated[e]`` is the fitted
    model's (n, 4) state through the whole experiment.

    Parameters
    ----------
    fitted : tuple of str
        The fitted parameters' names.
    estimates : dict of str to float
        Their values (SI units: M, m [kg], b [N s/m], l [m], I [kg m^2], c [N m s/rad], motor
        constants in theirs).
    std_errors : dict of str to float
        Their standard errors, in the same units.
    intervals : dict of str to tuple of float
        95 % confidence intervals.
    correlation : ndarray
        Correlation matrix of the estimates, in the order of ``fitted``.
    fixed : dict of str to float
        The values held fixed.
    params : Params
        The full fitted plant.
    motor : Motor or None
        The full fitted motor of a voltage input.
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod``.
    initial : str
        ``fit`` or ``data``: where the initial states came from.
    initial_states : tuple of ndarray
        Each experiment's initial state [rad, rad/s, m, m/s].
    experiments : tuple of Experiment
        The data.
    n_fit : tuple of int
        Samples of each experiment used for the fit (the rest is held out).
    simulated : tuple of ndarray
        The fitted model's states through each experiment, shape (n, 4).
    residual_rms : tuple of dict
        RMS residual of theta [rad] and x [m] per experiment.
    fit_percent : tuple of dict
        NRMSE fit [%] of theta and x on the held-out tail.
    fit_percent_train : tuple of dict
        The same on the samples fitted.
    singular_values : ndarray
        Of the column-scaled Jacobian (the identifiability check).
    dof : int
        Degrees of freedom of the residual.
    cost : float
        Final least-squares cost.
    nfev : int
        Function evaluations.
    holdout : float
        The fraction held out.
    njev : int
        Jacobian evaluations.
    """

    fitted: tuple[str, ...]
    estimates: dict[str, float]
    std_errors: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    correlation: np.ndarray
    fixed: dict[str, float]
    params: Params
    motor: Motor | None
    pendulum: str
    initial: str
    initial_states: tuple[np.ndarray, ...]
    experiments: tuple[Experiment, ...]
    n_fit: tuple[int, ...]
    simulated: tuple[np.ndarray, ...]
    residual_rms: tuple[dict[str, float], ...]
    fit_percent: tuple[dict[str, float], ...]
    fit_percent_train: tuple[dict[str, float], ...]
    singular_values: np.ndarray
    dof: int
    cost: float
    nfev: int
    holdout: float
    #: Jacobian evaluations of the solver (each one call of the parallel simulator)
    njev: int = 0


def nrmse_fit(y: np.ndarray, y_hat: np.ndarray) -> float:
    """NRMSE fit % = 100 (1 - ``||y - y_hat||`` / ``||y - mean(y)||``) (MATLAB's ``compare``).

    Parameters
    ----------
    y : ndarray
        Measured signal.
    y_hat : ndarray
        Simulated signal, in the same unit.

    Returns
    -------
    float
        The fit [%]; 100 is perfect, it can be negative.
    """
    spread = np.linalg.norm(y - y.mean())
    if spread == 0:
        return math.nan
    return float(100.0 * (1.0 - np.linalg.norm(y - y_hat) / spread))


class _Problem:
    """The least-squares problem in scaled unknowns xi = [p / s_p, z0 / s_z ...]."""

    def __init__(self, experiments, fit, v0, pendulum, motor, initial, n_fit, rtol, atol):
        from ..sim.series import SeriesSet

        self.exps = experiments
        self.fit = tuple(fit)
        self.v0 = dict(v0)
        self.pendulum = pendulum
        self.motor = motor
        self.initial = initial
        self.n_fit = n_fit
        self.rtol, self.atol = rtol, atol
        self.series = SeriesSet([(e.t[:n], e.u[:n]) for e, n in zip(experiments, n_fit)])
        self.p_scale = np.array([max(abs(v0[k]), 1e-3) for k in self.fit])
        self.n_exp = len(experiments)
        self.z_fitted = initial == "fit"
        self.z_data = np.array([e.initial_state() for e in experiments])
        self.weights = np.array(
            [[1.0 / max(np.std(getattr(e, s)[:n]), 1e-9) for s in SIGNALS] for e, n in zip(experiments, n_fit)]
        )
        self.meas = [e.outputs()[:n] for e, n in zip(experiments, n_fit)]
        self._cache = None

    @property
    def k(self) -> int:
        return len(self.fit) + (4 * self.n_exp if self.z_fitted else 0)

    def x0(self) -> np.ndarray:
        xi = [np.array([self.v0[k] for k in self.fit]) / self.p_scale]
        if self.z_fitted:
            xi += [z / STATE_SCALE for z in self.z_data]
        return np.concatenate(xi)

    def bounds(self):
        lo = np.full(self.k, -np.inf)
        hi = np.full(self.k, np.inf)
        for j, name in enumerate(self.fit):
            lo[j] = 1e-6 if name in model.POSITIVE else 0.0
            hi[j] = MAX_FACTOR
        return lo, hi

    def unpack(self, xi):
        v = dict(self.v0)
        for j, name in enumerate(self.fit):
            v[name] = float(xi[j] * self.p_scale[j])
        if self.z_fitted:
            Z = xi[len(self.fit) :].reshape(self.n_exp, 4) * STATE_SCALE
        else:
            Z = self.z_data
        return v, Z

    def _residual(self, states):
        parts = []
        for e, Zs in enumerate(states):
            r = (Zs[:, (0, 2)] - self.meas[e]) * self.weights[e]
            parts.append(r.T.ravel())
        return np.concatenate(parts)

    def _simulate(self, P, G, Z0, jobs):
        from ..sim.series import simulate_jobs

        return simulate_jobs(self.series, P, G, Z0, jobs, rtol=self.rtol, atol=self.atol)

    def residuals(self, xi):
        v, Z = self.unpack(xi)
        row, gain = model.plant_row(model.physical(v, self.pendulum, self.motor), v["g"])
        jobs = np.arange(self.n_exp)
        states = self._simulate(np.tile(row, (self.n_exp, 1)), np.full(self.n_exp, gain), Z, jobs)
        r = self._residual(states)
        return np.where(np.isfinite(r), r, 1e6)

    def jacobian(self, xi, central: bool = False):
        """Finite differences in q (only the arguments the free parameters
        move) and in the initial states, all simulations in one parallel call;
        then the chain rule with the exact dq/dp.  Forward differences for the
        solver; ``central`` (error O(h^2), twice the simulations) for the rank."""
        v, Z = self.unpack(xi)
        q = model.physical(v, self.pendulum, self.motor)
        D = model.physical_jacobian(v, self.fit, self.pendulum, self.motor)
        active = np.flatnonzero(np.any(D != 0, axis=1))
        P, G, Z0, jobs = [], [], [], []

        def add(qq, z, e):
            row, gain = model.plant_row(qq, v["g"])
            P.append(row)
            G.append(gain)
            Z0.append(z)
            jobs.append(e)

        signs = (1.0, -1.0) if central else (1.0,)
        steps_q = FD_STEP * np.maximum(np.abs(q), 1e-3)
        for e in range(self.n_exp):
            add(q, Z[e], e)
        for i in active:
            for sign in signs:
                dq = q.copy()
                dq[i] += sign * steps_q[i]
                for e in range(self.n_exp):
                    add(dq, Z[e], e)
        if self.z_fitted:
            for e in range(self.n_exp):
                for i in range(4):
                    for sign in signs:
                        z = Z[e].copy()
                        z[i] += sign * FD_STEP * STATE_SCALE[i]
                        add(q, z, e)
        states = self._simulate(np.array(P), np.array(G), np.array(Z0), np.array(jobs))
        base = self._residual(states[: self.n_exp])
        ns = len(signs)
        offs = np.concatenate([[0], np.cumsum([2 * n for n in self.n_fit])])

        def difference(plus, minus, ref, h):
            return (plus - (minus if central else ref)) / (h * ns)

        Jq = np.empty((base.shape[0], active.shape[0]))
        for a, i in enumerate(active):
            first = self.n_exp * (1 + ns * a)
            plus = self._residual(states[first : first + self.n_exp])
            minus = self._residual(states[first + self.n_exp : first + 2 * self.n_exp]) if central else None
            Jq[:, a] = difference(plus, minus, base, steps_q[i])
        J = np.zeros((base.shape[0], self.k))
        J[:, : len(self.fit)] = (Jq @ D[active]) * self.p_scale
        if self.z_fitted:
            first = self.n_exp * (1 + ns * active.shape[0])

            def one(job, e):
                return ((states[job][:, (0, 2)] - self.meas[e]) * self.weights[e]).T.ravel()

            for e in range(self.n_exp):
                for i in range(4):
                    job = first + ns * (4 * e + i)
                    col = len(self.fit) + 4 * e + i
                    minus = one(job + 1, e) if central else None
                    J[offs[e] : offs[e + 1], col] = difference(one(job, e), minus, base[offs[e] : offs[e + 1]], FD_STEP)
        return np.where(np.isfinite(J), J, 0.0)

    def reweight(self, xi):
        r = self.residuals(xi)
        sizes = [2 * n for n in self.n_fit]
        offs = np.concatenate([[0], np.cumsum(sizes)])
        for e, n in enumerate(self.n_fit):
            re = r[offs[e] : offs[e + 1]].reshape(2, n)
            rms = np.sqrt(np.mean(re**2, axis=1)) / self.weights[e]
            self.weights[e] = 1.0 / np.maximum(rms, 1e-12)


def _names(p: _Problem) -> list[str]:
    out = list(p.fit)
    if p.z_fitted:
        for e in p.exps:
            out += [f"{s}(0) of {e.name}" for s in ("theta", "theta_dot", "x", "x_dot")]
    return out


def _rank(sv: np.ndarray) -> int:
    if not sv.size:
        return 0
    return int(np.sum((sv > RANK_TOL * sv[0]) & (sv > ABS_TOL)))


def identifiability(p: _Problem, xi: np.ndarray, J: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Singular values of the column-scaled Jacobian and its numerical rank;
    raises :class:`IdentifiabilityError` naming what the data determine and
    what to fix when the rank is short.

    Parameters
    ----------
    p : object
        The least-squares problem (internal).
    xi : ndarray
        The scaled unknowns at the solution.
    J : ndarray, optional
        The Jacobian there, if already computed.

    Returns
    -------
    singular_values : ndarray
        Of the column-scaled Jacobian, descending.
    rank : int
        Its numerical rank.
    """
    if J is None:
        J = p.jacobian(xi, central=True)
    sv = np.linalg.svd(J, compute_uv=False)
    rank = _rank(sv)
    if rank == p.k:
        return sv, rank
    _, _, Vt = np.linalg.svd(J)
    null = Vt[rank:].T  # (k, k - rank): directions the data cannot see
    v, _ = p.unpack(xi)
    nf = len(p.fit)
    D = model.physical_jacobian(v, p.fit, p.pendulum, p.motor)
    qnames = model.physical_names(p.motor)

    def determined(grad):  # a function of the parameters is determined iff its gradient is orthogonal to the null space
        g = np.zeros(p.k)
        g[:nf] = grad * p.p_scale
        n = np.linalg.norm(g)
        return n > 0 and np.linalg.norm(null.T @ g) <= 1e-6 * n

    told = [qnames[i] for i in range(D.shape[0]) if np.any(D[i] != 0) and determined(D[i])]
    alone = [name for j, name in enumerate(p.fit) if determined(np.eye(nf)[j])]
    told += [name for name in alone if name not in told]
    # what to fix: drop parameters, easiest to measure first, while the rank stays
    keep = list(range(p.k))
    to_fix = []
    for name in sorted(p.fit, key=lambda n: FIX_PREFERENCE.index(n) if n in FIX_PREFERENCE else 99):
        if len(keep) <= rank:
            break
        j = p.fit.index(name)
        trial = [c for c in keep if c != j]
        if _rank(np.linalg.svd(J[:, trial], compute_uv=False)) == rank:
            keep, to_fix = trial, to_fix + [name]
    names = _names(p)
    unseen = [names[c] for c in range(p.k) if c not in keep and names[c] not in to_fix]
    fix_hint = " ".join(f"--fix {n}=VALUE" for n in to_fix)
    head = (
        f"the data cannot determine all of {', '.join(p.fit)}: the Jacobian of the simulated outputs has rank "
        f"{rank} for {p.k} unknowns (singular values below {RANK_TOL:g} x the largest or below {ABS_TOL:g} "
        "count as zero); "
    )
    blind = _blind_direction(p, null, D, qnames, v) if null.shape[1] == 1 else None
    if blind is not None:
        words, moving = blind
        to_fix = [n for n in to_fix if n in moving] or to_fix
        fix_hint = " ".join(f"--fix {n}=VALUE" for n in to_fix)
        raise IdentifiabilityError(
            head + f"what they cannot determine is {words}; fix one of {', '.join(moving)} from a measurement, "
            f"e.g. {fix_hint}"
        )
    raise IdentifiabilityError(
        head
        + f"they determine {', '.join(told) if told else 'none of the parameters or their sums'}"
        + (f" (and not {', '.join(unseen)})" if unseen else "")
        + (f"; fix {len(to_fix)} of them from a measurement, e.g. {fix_hint}" if to_fix else "")
    )


def _blind_direction(p: _Problem, null: np.ndarray, D: np.ndarray, qnames, v) -> tuple[str, list[str]] | None:
    """The one direction of the fitted parameters the data cannot see, in words, and the
    parameters that move along it (any one of them, fixed, removes it); None when it moves
    no parameter (an initial state only).

    Along the direction xi = null (scaled unknowns: relative changes of the parameters) the
    physical arguments q change by dq = D dp.  When dq is proportional to q the direction is
    their common scale (the equations are homogeneous in q when the input is zero); otherwise
    it is named by the relative changes of the parameters and the q it leaves unchanged.
    """
    nf = len(p.fit)
    rel = null[:nf, 0]
    if not np.any(np.abs(rel) > 1e-6 * np.abs(null[:, 0]).max()):
        return None
    rel = rel / rel[np.argmax(np.abs(rel))]
    moving = [name for j, name in enumerate(p.fit) if abs(rel[j]) > 1e-3]
    dq = D @ (rel * p.p_scale)
    q = model.physical(v, p.pendulum, p.motor)
    # relative to q: the step is O(100 %) in some parameter, the null vector good to ~1e-4 (finite differences)
    changed = np.abs(dq) > 1e-3 * np.where(q == 0, 1.0, np.abs(q))
    ratio = dq[changed] / np.where(q[changed] == 0, np.nan, q[changed])
    if ratio.size and np.all(np.isfinite(ratio)) and np.allclose(ratio, ratio[0], rtol=1e-3):
        scaled = [qnames[i] for i in np.flatnonzero(changed)]
        still = all(not np.any(e.u) for e in p.exps)
        why = ": no experiment has an input, so the motion depends on their ratios only" if still else ""
        words = f"the common scale of {_and(scaled)}{why} (along it {_and(moving)} change together)"
        return words, moving
    kept = [qnames[i] for i in range(D.shape[0]) if np.any(D[i] != 0) and not changed[i]]
    ratios = " : ".join(f"{rel[p.fit.index(n)]:.3g}" for n in moving)
    relative = " : ".join(f"d{n}/{n}" for n in moving)
    words = f"the combination {relative} = {ratios}" + (f", which leaves {_and(kept)} unchanged" if kept else "")
    return words, moving


def _and(names: list[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def identify(
    experiments: list[Experiment],
    *,
    fit: tuple[str, ...],
    params: Params,
    motor: Motor | None = None,
    fixed: dict[str, float] | None = None,
    pendulum: str = "inertia",
    initial: str = "fit",
    holdout: float = 0.25,
    rtol: float = RTOL,
    atol: float = ATOL,
) -> Identification:
    """Fit ``fit`` (names from :data:`invpend.identify.model.FITTABLE`) to the experiments.

    ``params``/``motor`` give the starting values and everything not fitted;
    ``fixed`` overrides values (``--fix``).  ``initial``: "fit" (each
    experiment's initial state is fitted too) or "data" (taken from the first
    samples).  The last ``holdout`` fraction of each experiment is kept for
    validation.  Raises :class:`IdentifiabilityError` when the data cannot
    determine what is asked (Jacobian rank).

    Parameters
    ----------
    experiments : list of Experiment
        The measured experiments, one input kind.
    fit : tuple of str
        The parameters to fit (M m b l I c, and R Kt Ke N r for a voltage input).
    params : Params
        Starting values and everything not fitted (SI units).
    motor : Motor, optional
        The motor of a voltage input: starting values of its constants.
    fixed : dict of str to float, optional
        Values that override ``params``/``motor`` (SI units).
    pendulum : str
        ``inertia``, ``point-mass`` or ``uniform-rod``.
    initial : {"fit", "data"}
        Fit each experiment's initial state, or take it from the first samples.
    holdout : float
        Fraction at the end of each experiment kept for validation.
    rtol, atol : float
        Integration tolerances.

    Returns
    -------
    Identification
        Estimates, standard errors, intervals, fits and the identifiability check.
    """
    from scipy import optimize, stats

    fit = tuple(dict.fromkeys(fit))
    fixed = dict(fixed or {})
    if not fit:
        raise IdentifiabilityError("--fit needs at least one parameter")
    voltage = experiments[0].input == "voltage"
    if voltage and motor is None:
        raise DataError(
            "voltage data (column V) need a motor model: a [motor] table in --preset-file (R, Kt, Ke, N, r)"
        )
    use_motor = voltage
    allowed = model.FITTABLE if use_motor else model.FITTABLE[:6]
    for name in fit:
        if name not in allowed:
            extra = " (motor constants need voltage data)" if name in model.FITTABLE else ""
            raise IdentifiabilityError(f"cannot fit {name!r}{extra}; fittable: {', '.join(allowed)}")
        if name in fixed:
            raise IdentifiabilityError(f"{name} is both in --fit and --fix")
    if "I" in fit and pendulum != "inertia":
        raise IdentifiabilityError(f"--pendulum {pendulum} sets I from m and l; I cannot be fitted")
    if not 0 <= holdout < 1:
        raise DataError(f"--holdout must be in [0, 1) (a fraction of each experiment), got {holdout}")
    if initial not in ("fit", "data"):
        raise DataError(f"initial must be 'fit' or 'data', got {initial!r}")
    v0 = model.values(params, motor if use_motor else None)
    unknown = sorted(set(fixed) - set(v0))
    if unknown:
        raise IdentifiabilityError(f"unknown parameter {unknown[0]!r} in --fix; known: {', '.join(v0)}")
    v0 |= fixed
    model.split(v0, use_motor)  # validates the fixed values
    n_fit = tuple(max(MIN_SAMPLES, int(math.ceil((1 - holdout) * e.n))) for e in experiments)
    n_fit = tuple(min(n, e.n) for n, e in zip(n_fit, experiments))
    prob = _Problem(experiments, fit, v0, pendulum, use_motor, initial, n_fit, rtol, atol)
    prob.holdout = holdout
    N = 2 * sum(n_fit)
    if N <= prob.k:
        raise DataError(f"{N} fitted samples cannot determine {prob.k} unknowns")
    from threadpoolctl import threadpool_limits

    # one BLAS thread: the simulations use the cores, and OpenBLAS threads spinning
    # beside numba's make the small SVDs of the solver ten times slower
    with threadpool_limits(limits=1, user_api="blas"):
        return _solve(prob, N, optimize, stats)


def _solve(prob, N, optimize, stats) -> Identification:
    fit, pendulum, experiments, n_fit = prob.fit, prob.pendulum, prob.exps, prob.n_fit
    rtol, atol, use_motor = prob.rtol, prob.atol, prob.motor
    xi = prob.x0()
    identifiability(prob, xi)  # structural: asked for more than the model can tell, before any fitting
    lo, hi = prob.bounds()
    nfev = njev = 0
    for tol in (1e-5, 1e-8):  # pass 2 weights each signal by pass 1's residual RMS
        sol = optimize.least_squares(
            prob.residuals,
            np.clip(xi, lo, hi),
            jac=prob.jacobian,
            bounds=(lo, hi),
            method="trf",
            x_scale=1.0,
            xtol=tol,
            ftol=tol,
        )
        xi, nfev, njev = sol.x, nfev + sol.nfev, njev + (sol.njev or 0)
        prob.reweight(xi)
    J = prob.jacobian(xi, central=True)  # at the optimum: what these data tell, and the covariance
    sv, _ = identifiability(prob, xi, J)
    r = prob.residuals(xi)
    dof = N - prob.k
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.inv(J.T @ J)
    nf = len(fit)
    se_scaled = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se_scaled, se_scaled)
    tq = float(stats.t.ppf(0.975, dof))
    v, Z = prob.unpack(xi)
    if pendulum in model.RHO:  # I follows m and l
        v["I"] = model.RHO[pendulum] * v["m"] * v["l"] ** 2
    est = {name: v[name] for name in fit}
    se = {name: float(se_scaled[j] * prob.p_scale[j]) for j, name in enumerate(fit)}
    ci = {name: (est[name] - tq * se[name], est[name] + tq * se[name]) for name in fit}
    fitted_params, fitted_motor = model.split(v, use_motor)
    # the whole experiments, held-out tails included, from the fitted initial states
    from ..sim.series import simulate_series

    q = model.physical(v, pendulum, use_motor)
    row, gain = model.plant_row(q, v["g"])
    simulated, rms, fit_hold, fit_train = [], [], [], []
    for e, exp in enumerate(experiments):
        Zs = simulate_series(exp.t, exp.u, Z[e], row[None, :], gain=gain, rtol=rtol, atol=atol)
        simulated.append(Zs)
        n = n_fit[e]
        y, y_sim = exp.outputs(), Zs[:, (0, 2)]
        rms.append({s: float(np.sqrt(np.mean((y_sim[:n, i] - y[:n, i]) ** 2))) for i, s in enumerate(SIGNALS)})
        fit_train.append({s: nrmse_fit(y[:n, i], y_sim[:n, i]) for i, s in enumerate(SIGNALS)})
        held = exp.n - n >= 2
        fit_hold.append({s: nrmse_fit(y[n:, i], y_sim[n:, i]) if held else math.nan for i, s in enumerate(SIGNALS)})
    return Identification(
        fitted=fit,
        estimates=est,
        std_errors=se,
        intervals=ci,
        correlation=corr[:nf, :nf],
        fixed={k: v[k] for k in v if k not in fit},
        params=fitted_params,
        motor=fitted_motor,
        pendulum=pendulum,
        initial=prob.initial,
        initial_states=tuple(Z),
        experiments=tuple(experiments),
        n_fit=n_fit,
        simulated=tuple(simulated),
        residual_rms=tuple(rms),
        fit_percent=tuple(fit_hold),
        fit_percent_train=tuple(fit_train),
        singular_values=sv,
        dof=dof,
        cost=float(r @ r),
        nfev=nfev,
        njev=njev,
        holdout=prob.holdout,
    )
