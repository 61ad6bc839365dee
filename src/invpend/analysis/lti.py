"""Step and impulse responses of a continuous state-space system on a uniform grid, fast enough for a live page."""

from __future__ import annotations

import numpy as np


def lti_response(sys, t, *, kind: str, input: int, title: str):
    """The unit step or impulse response of one input of a continuous state-space system, on a uniform grid.

    The same numbers as :func:`invpend.analysis.responses.step` / ``impulse``
    (python-control's ``step_response`` / ``impulse_response``: the exact
    zero-order-hold recursion x[k+1] = Phi x[k] + Gamma u[k], tested), at a
    fraction of the cost: the powers of the augmented transition matrix are
    applied by doubling (ten matrix products for 801 samples), and the final
    values come from -C A^-1 B when A is Hurwitz; otherwise (a PID's drifting
    cart, a hidden pole) from the library's minimal-realisation rule.

    Parameters
    ----------
    sys : control.StateSpace
        A continuous system.
    t : ndarray
        Uniform time grid [s], starting at 0.
    kind : str
        ``"step"`` or ``"impulse"``.
    input : int
        Which input.
    title : str
        The response's title.

    Returns
    -------
    invpend.analysis.responses.Response
        The response of every output.
    """
    from scipy.linalg import expm

    from .responses import Response, _final_values

    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    b, d = B[:, input], D[:, input]
    t = np.asarray(t, dtype=float)
    n, N = A.shape[0], t.size
    dt = t[1] - t[0]
    if not np.allclose(np.diff(t), dt, rtol=1e-9, atol=0.0):
        raise ValueError("lti_response needs a uniform time grid")
    E = np.zeros((n + 1, n + 1))
    E[:n, :n], E[:n, n] = A, b
    F = expm(E * dt)  # [[Phi, Gamma], [0, 1]]: one step of the held unit input
    if kind == "step":
        P, y0 = F, np.concatenate([np.zeros(n), [1.0]])
    else:  # impulse: x(0+) = B, then free motion
        P, y0 = F[:n, :n], b.copy()
    X = np.empty((N, P.shape[0]))
    X[0] = y0
    m = 1
    while m < N:  # X[m:2m] = X[0:m] P^m'
        k = min(m, N - m)
        X[m : m + k] = X[:k] @ P.T
        P = P @ P
        m += k
    Y = X[:, :n] @ C.T + (d if kind == "step" else 0.0)
    names = list(sys.output_labels)
    if np.all(np.linalg.eigvals(A).real < 0):
        if kind == "step":
            finals = list(d - C @ np.linalg.solve(A, b))
        else:
            finals = [0.0 if v == 0 else None for v in d]
    else:
        import control

        finals = _final_values(control.ss(A, b.reshape(-1, 1), C, d.reshape(-1, 1)), kind, 0)
    return Response(title, kind, t, {nm: Y[:, i] for i, nm in enumerate(names)}, dict(zip(names, finals)))
