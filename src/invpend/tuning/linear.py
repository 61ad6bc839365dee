"""The linear requirements of many candidates at once: closed-loop poles, gain, phase and delay
margins of the loop broken at the plant input, on the nominal plant's model about upright.

The loop is L(s) = -C(s) P(s): P from the plant input to the state, C the controller's block
from the state to its output (its reference input left out), so that 1 + L = 0 gives the closed
loop's poles.  Margins follow python-control's ``stability_margins`` (tests/test_tune.py compares
them): the gain margin is the factor at the real-axis crossing nearest to 1 (below 1 for a loop
that needs a least gain, as an unstable plant does), in dB as the absolute value of 20 log10 of it; the phase margin the
smallest absolute phase margin over the gain crossovers; the delay margin the least delay that rotates a gain
crossover onto -1.  Crossings are bracketed on a frequency grid and bisected.

A linear MPC is analysed as the studio analyses it (:func:`invpend.studio.core.linear_controller`):
through its unconstrained law, the discrete LQR u = -K e that its DARE terminal cost makes the
first move whenever no constraint is active (:mod:`invpend.design.mpc`), on the zero-order-hold
model at its Ts.  The loop is then L(z) = K (zI - Phi)^-1 Gamma, evaluated at z = exp(j w Ts) up to
the Nyquist frequency pi / Ts; its z-plane poles are reported as the equivalent s-plane poles
ln(z) / Ts (stable: Re < 0, as the modulus of z < 1), whose damping ratio is the discrete loop's (MATLAB's ``damp``).
"""

from __future__ import annotations

import numpy as np

#: the frequency grid the crossings are bracketed on [rad/s]
OMEGA = np.logspace(-3, 3.5, 320)
BISECTIONS = 34


def zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero-order-hold model (Phi, Gamma) of (A, B) at Ts (the matrix exponential).

    Parameters
    ----------
    A, B : ndarray
        The continuous model, (n, n) and (n, 1) (or (n,)).
    Ts : float
        Sample time [s].

    Returns
    -------
    Phi, Gamma : ndarray
        (n, n) and (n, 1).
    """
    import scipy.linalg

    n = A.shape[0]
    E = scipy.linalg.expm(np.block([[A, np.reshape(B, (n, 1))], [np.zeros((1, n + 1))]]) * Ts)
    return E[:n, :n], E[:n, n:]


def loops(ctrls, A: np.ndarray, B: np.ndarray, Ts: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The open loops of ``ctrls`` (one number of controller states) around the plant (A, B).

    Parameters
    ----------
    ctrls : list of Controller or LinearMPC
        Continuous controllers on the problem4 state, or (with ``Ts``) linear MPCs.
    A, B : ndarray
        The plant about upright, (4, 4) and (4, 1) (problem4 order, the input's unit).
    Ts : float, optional
        The MPC's sample time [s]: the loops are those of its unconstrained law on the ZOH model of
        (A, B), in z (``Aol`` is then Phi).

    Returns
    -------
    Aol : ndarray (P, n, n)
        Plant and controller states, the loop open at the plant input.
    Bol : ndarray (P, n)
        The plant input.
    K : ndarray (P, n)
        The controller output u = K x (so that L(s) = -K (sI - Aol)^-1 Bol).
    """
    if Ts is not None:
        Phi, Gam = zoh(np.asarray(A, dtype=float), np.asarray(B, dtype=float), Ts)
        P = len(ctrls)
        K = -np.array([np.asarray(c.design.K, dtype=float).reshape(4) for c in ctrls])
        return np.broadcast_to(Phi, (P, 4, 4)).copy(), np.broadcast_to(Gam[:, 0], (P, 4)).copy(), K
    nc = ctrls[0].n_states
    n = 4 + nc
    P = len(ctrls)
    Aol = np.zeros((P, n, n))
    Aol[:, :4, :4] = A
    Bol = np.zeros((P, n))
    Bol[:, :4] = np.asarray(B, dtype=float).reshape(4)
    K = np.zeros((P, n))
    for i, c in enumerate(ctrls):
        K[i, :4] = c.Dc.reshape(-1)[:4]
        if nc:
            Aol[i, 4:, :4] = c.Bc.reshape(nc, 5)[:, :4]
            Aol[i, 4:, 4:] = c.Ac.reshape(nc, nc)
            K[i, 4:] = c.Cc.reshape(nc)
    return Aol, Bol, K


def _point(w, Ts):
    """The transform variable at the frequencies w [rad/s]: s = jw, or z = exp(jw Ts) for a sampled loop."""
    return 1j * w if Ts is None else np.exp(1j * w * Ts)


def _L(Aol, Bol, K, w, Ts=None) -> np.ndarray:
    """L(jw) (or L(exp(jw Ts))) for each loop (P,) at its frequencies w (P, W)."""
    n = Aol.shape[-1]
    M = _point(w, Ts)[:, :, None, None] * np.eye(n) - Aol[:, None]
    X = np.linalg.solve(M, np.broadcast_to(Bol[:, None, :, None], (*w.shape, n, 1)).astype(complex))
    return -(K[:, None, None, :] @ X)[..., 0, 0]


def _bisect(Aol, Bol, K, lo, hi, f, Ts=None) -> np.ndarray:
    """Roots of f(L(jw)) in the brackets [lo, hi] (one per row), by bisection on the sign."""
    flo = np.sign(f(_L(Aol, Bol, K, lo[:, None], Ts)[:, 0]))
    for _ in range(BISECTIONS):  # on log w: the grid's brackets are a constant ratio wide
        mid = np.sqrt(lo * hi)
        fm = np.sign(f(_L(Aol, Bol, K, mid[:, None], Ts)[:, 0]))
        left = fm == flo
        lo, hi = np.where(left, mid, lo), np.where(left, hi, mid)
    return np.sqrt(lo * hi)


def _crossings(Aol, Bol, K, Lw, f, omega, Ts=None):
    """(loop index, frequency [rad/s], L there) of every sign change of f(L) along ``omega``."""
    s = np.sign(f(Lw))
    i, j = np.nonzero(s[:, :-1] * s[:, 1:] < 0)
    if i.size == 0:
        return i, np.zeros(0), np.zeros(0, dtype=complex)
    w = _bisect(Aol[i], Bol[i], K[i], omega[j], omega[j + 1], f, Ts)
    return i, w, _L(Aol[i], Bol[i], K[i], w[:, None], Ts)[:, 0]


def _real_axis_ends(Aol, Bol, K, Ts):
    """(loop index, frequency, L) where L is real at the grid's ends: w = 0 for a loop without an
    integrator (L(0), or L(z = 1)), and for a sampled loop its Nyquist frequency (L(z = -1))."""
    n = Aol.shape[-1]
    out = []
    for s0, w0 in ((0.0, 0.0),) if Ts is None else ((1.0, 0.0), (-1.0, np.pi / Ts)):
        M = s0 * np.eye(n) - Aol
        ok = np.abs(np.linalg.det(M)) > 1e-12 * np.maximum(1.0, np.abs(M).max(axis=(1, 2)) ** n)
        k = np.flatnonzero(ok)
        if k.size:
            L0 = -(K[k, None, :] @ np.linalg.solve(M[k], Bol[k, :, None]))[:, 0, 0]
            out.append((k, np.full(k.size, w0), L0 + 0j))
    if not out:
        return np.zeros(0, int), np.zeros(0), np.zeros(0, dtype=complex)
    return tuple(np.concatenate(v) for v in zip(*out))


def margins(Aol: np.ndarray, Bol: np.ndarray, K: np.ndarray, Ts: float | None = None) -> dict[str, np.ndarray]:
    """Gain margin [dB], phase margin [deg], delay margin [s] and their crossover frequencies.

    Parameters
    ----------
    Aol, Bol, K : ndarray
        The open loops (:func:`loops`).
    Ts : float, optional
        The sample time of a sampled loop [s] (L in z, up to the Nyquist frequency).

    Returns
    -------
    dict of str to ndarray (P,)
        ``gain_margin_db`` (inf: no real-axis crossing), ``gain_margin`` (the factor),
        ``phase_margin_deg`` and ``delay_margin`` (inf: no gain crossover), ``w_pc``, ``w_gc`` [rad/s].
    """
    P = Aol.shape[0]
    omega = OMEGA if Ts is None else OMEGA[OMEGA < np.pi / Ts * (1.0 - 1e-9)]
    Lw = _L(Aol, Bol, K, np.broadcast_to(omega, (P, omega.size)), Ts)
    gm_db, gm, w_pc = np.full(P, np.inf), np.full(P, np.inf), np.full(P, np.nan)
    i, w, L = _crossings(Aol, Bol, K, Lw, np.imag, omega, Ts)
    # the grid's ends, where L is real without a sign change (w = 0; a sampled loop's Nyquist frequency)
    k, w0, L0 = _real_axis_ends(Aol, Bol, K, Ts)
    i, w, L = np.concatenate([i, k]), np.concatenate([w, w0]), np.concatenate([L, L0])
    neg = L.real < 0
    for a, ww, ll in zip(i[neg], w[neg], L[neg]):
        g = 1.0 / abs(ll)
        d = abs(20.0 * np.log10(g))
        if d < gm_db[a]:
            gm_db[a], gm[a], w_pc[a] = d, g, ww
    pm, dm, w_gc = np.full(P, np.inf), np.full(P, np.inf), np.full(P, np.nan)
    i, w, L = _crossings(Aol, Bol, K, Lw, lambda v: np.abs(v) - 1.0, omega, Ts)
    for a, ww, ll in zip(i, w, L):
        p = np.remainder(np.angle(ll, deg=True), 360.0) - 180.0  # python-control's phase margin
        if abs(p) < abs(pm[a]):
            pm[a], w_gc[a] = p, ww
        # a delay tau rotates L(jw) by -w tau: onto -1 after the phase left to -180 deg
        dm[a] = min(dm[a], np.deg2rad(np.remainder(p, 360.0)) / ww)
    return {"gain_margin_db": gm_db, "gain_margin": gm, "phase_margin_deg": np.abs(pm), "delay_margin": dm,
            "w_pc": w_pc, "w_gc": w_gc}  # fmt: skip


def poles(Aol: np.ndarray, Bol: np.ndarray, K: np.ndarray, Ts: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The closed loops' poles [1/s] (P, n), and which of them the plant's motion shows.

    A pole whose mode has no component in the plant's states moves nothing: the double PID's two
    integrators leave a line of equilibria (any split of the held force between them), a pole at 0
    seen in no signal.  Such poles are left out of stability and damping (as the sweeps'
    ``slowest_motion_rate`` leaves out what the motion does not show).

    Parameters
    ----------
    Aol, Bol, K : ndarray
        The open loops (:func:`loops`).
    Ts : float, optional
        The sample time of a sampled loop [s]: its z-plane poles z come back as ln(z) / Ts.

    Returns
    -------
    poles : ndarray (P, n)
        The closed loops' eigenvalues [1/s] (a sampled loop's equivalent s-plane poles).
    seen : ndarray of bool (P, n)
        Which of them the plant's states show.
    """
    w, V = np.linalg.eig(Aol + Bol[:, :, None] * K[:, None, :])
    seen = np.linalg.norm(V[:, :4, :], axis=1) > 1e-8 * np.linalg.norm(V, axis=1)
    if Ts is not None:  # z = 0 (a deadbeat mode) is infinitely fast: -inf
        with np.errstate(divide="ignore"):
            w = np.log(w.astype(complex)) / Ts
    return w, seen


def damping(p: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """The smallest damping ratio of each row of the poles seen: -Re(p) over the modulus of p (0 for a
    pole at the origin).

    Parameters
    ----------
    p : ndarray (P, n)
        Poles [1/s].
    seen : ndarray of bool (P, n)
        Which count (:func:`poles`).

    Returns
    -------
    ndarray (P,)
        The smallest damping ratio [-].
    """
    mag = np.abs(p)
    zeta = np.where(mag > 0, -p.real / np.where(mag > 0, mag, 1.0), 0.0)
    return np.where(seen, zeta, np.inf).min(axis=-1)
