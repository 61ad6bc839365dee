"""Loop gains of a closed loop broken at the plant input, their frequency responses and root loci.

A loop u = -C(z) y around a plant is broken at the plant input: L = -C P, the closed
loop is 1 + L = 0.  Continuous loops in s (:func:`loop_gain`), sampled ones in z with the
zero-order-hold plant and the computation delay (:func:`sampled_loop_gain`).  The batched
solves here give python-control's numbers (tested) at a tenth of its cost, which a live
page needs.
"""

from __future__ import annotations

import math

import numpy as np


def loop_gain(plant, ctrl):
    """L(s) = -C(s) P(s) with the loop broken at the plant input (u in, minus the controller's u out).

    ``plant`` is the design model (states the controller reads), ``ctrl`` a
    continuous :class:`~invpend.design.controllers.Controller` with r = 0.

    Parameters
    ----------
    plant : control.StateSpace
        The design model.
    ctrl : invpend.design.controllers.Controller
        A continuous controller.

    Returns
    -------
    control.StateSpace
        L(s), input u [N], output minus the controller's u [N].
    """
    import control

    A, B = np.asarray(plant.A), np.asarray(plant.B)
    n, nc = A.shape[0], ctrl.n_states
    AL = np.zeros((n + nc, n + nc))
    AL[:n, :n] = A
    AL[n:, :n] = ctrl.Bc[:, :n]
    AL[n:, n:] = ctrl.Ac
    BL = np.vstack([B, np.zeros((nc, 1))])
    CL = -np.concatenate([ctrl.Dc[:n], ctrl.Cc]).reshape(1, -1)
    return control.ss(AL, BL, CL, np.zeros((1, 1)), inputs=["u"], outputs=["-u_controller"], name="L")


def frequency_response(L, omega) -> np.ndarray:
    """L(j omega) = C (j omega I - A)^-1 B of a SISO state-space system, all frequencies in one batched solve
    (python-control's ``frequency_response`` gives the same numbers, tested, at ten times the cost here).

    Parameters
    ----------
    L : control.StateSpace
        A SISO system.
    omega : ndarray
        Frequencies [rad/s].

    Returns
    -------
    ndarray of complex
        L(j omega) at each frequency.
    """
    A, B, C = (np.asarray(M) for M in (L.A, L.B, L.C))
    n = A.shape[0]
    M = 1j * omega[:, None, None] * np.eye(n)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(omega), n, 1)))
    return (C @ X)[:, 0, 0] + np.asarray(L.D)[0, 0]


def unwrapped_phase(H: np.ndarray) -> np.ndarray:
    """The phase of a frequency response [rad] as python-control's ``bode_plot`` (and MATLAB's ``bode``) draw it.

    The lowest frequency's phase is taken within pi of -pi (so in [-2 pi, 0]: -pi for the unstable pendulum's
    loop, whose L(0) is negative), and the rest unwrapped from it: continuous, no jumps of 2 pi.

    Parameters
    ----------
    H : ndarray of complex
        The response, from the lowest frequency up.

    Returns
    -------
    ndarray
        The phase [rad].
    """
    phase = np.angle(H)
    if phase.size and abs(phase[0] + math.pi) > math.pi:
        phase = phase - 2 * math.pi * round((phase[0] + math.pi) / (2 * math.pi))
    return np.unwrap(phase)


def root_locus(L, gains) -> tuple[np.ndarray, np.ndarray]:
    """(gains, loci): the closed-loop poles of 1 + k L(s) = 0 for each k, as eigenvalues of A - k B C.

    The same map as python-control's ``root_locus_map`` (tested), which spends
    ~60 ms here in polynomial arithmetic, too slow for a live page; loci are
    matched from one gain to the next by nearest neighbour so the lines do not jump.

    Parameters
    ----------
    L : control.StateSpace
        The loop gain.
    gains : array_like
        The gains k.

    Returns
    -------
    gains : ndarray
        The gains.
    loci : ndarray of complex, shape (len(gains), n)
        The closed-loop poles [1/s] at each gain.
    """
    A, B, C = (np.asarray(M) for M in (L.A, L.B, L.C))
    loci = np.empty((len(gains), A.shape[0]), dtype=complex)
    prev = None
    for i, k in enumerate(gains):
        ev = np.linalg.eigvals(A - k * B @ C)
        if prev is not None:
            order, free = [], list(range(len(ev)))
            for p in prev:
                j = min(free, key=lambda j: abs(ev[j] - p))
                order.append(j)
                free.remove(j)
            ev = ev[order]
        loci[i] = prev = ev
    return np.asarray(gains, dtype=float), loci


def sampled_loop_gain(plant, ctrl, Ts: float, *, delay: bool = False):
    """L(z) of the sampled-data loop broken at the plant input, as a discrete python-control system (dt = Ts).

    The plant is the zero-order-hold model of ``plant`` at Ts; the controller
    runs as the engine runs it (its own discrete matrices, or the ZOH of a
    continuous one); with ``delay`` the command computed at sample k reaches
    the plant at k + 1 (one more state).  Closing u = -L u gives the loop's
    z-plane poles.

    Parameters
    ----------
    plant : control.StateSpace
        The continuous design model (the states the controller reads).
    ctrl : invpend.design.controllers.Controller
        The controller, on [z, r] (r = 0 here).
    Ts : float
        Sample time [s].
    delay : bool
        One sample of computation delay.

    Returns
    -------
    control.StateSpace
        L(z), a SISO discrete system with dt = Ts [s].
    """
    import control

    d = control.c2d(plant, Ts, method="zoh")
    Phi, Gam = np.asarray(d.A), np.asarray(d.B)
    Ad, Bd, Cd, Dd = ctrl.discretize(Ts)
    n, nc = Phi.shape[0], Ad.shape[0]
    Bz, Dz = Bd[:, :n], Dd[:n]  # the controller's state inputs (r = 0)
    m = n + nc + (1 if delay else 0)
    AL = np.zeros((m, m))
    AL[:n, :n] = Phi
    AL[n : n + nc, :n] = Bz
    AL[n : n + nc, n : n + nc] = Ad
    BL = np.zeros((m, 1))
    BL[:n, 0] = Gam[:, 0]
    CL = np.zeros((1, m))
    if delay:  # w[k+1] = controller output v[k]; the plant gets w
        AL[-1, :n], AL[-1, n : n + nc] = Dz, Cd
        CL[0, -1] = -1.0
    else:
        CL[0, :n], CL[0, n : n + nc] = -Dz, -Cd
    return control.ss(AL, BL, CL, np.zeros((1, 1)), dt=Ts, inputs=["u"], outputs=["-u_controller"], name="L")


def discrete_frequency_response(L, omega) -> np.ndarray:
    """L(e^{j omega Ts}) of a SISO discrete state-space system, all frequencies in one batched solve.

    python-control's ``frequency_response`` of the same system gives the same numbers (tested).

    Parameters
    ----------
    L : control.StateSpace
        A SISO discrete system (its ``dt`` is Ts [s]).
    omega : ndarray
        Frequencies [rad/s].

    Returns
    -------
    ndarray of complex
        The response at each frequency.
    """
    A, B, C = (np.asarray(M) for M in (L.A, L.B, L.C))
    n = A.shape[0]
    z = np.exp(1j * omega * L.dt)
    M = z[:, None, None] * np.eye(n)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(omega), n, 1)))
    return (C @ X)[:, 0, 0] + np.asarray(L.D)[0, 0]


def discrete_omega(omega: np.ndarray, Ts: float) -> np.ndarray:
    """A frequency grid for a sampled loop: ``omega`` up to just below the Nyquist frequency pi/Ts.

    Parameters
    ----------
    omega : ndarray
        Frequencies [rad/s], increasing.
    Ts : float
        Sample time [s].

    Returns
    -------
    ndarray
        Frequencies [rad/s].
    """
    w_n = math.pi / Ts
    return np.concatenate([omega[omega < 0.999 * w_n], [0.999 * w_n]])
