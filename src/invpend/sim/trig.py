"""sin and cos that vectorise: the lanes' (:mod:`invpend.sim.lanes`) and the DOP853 rows'
(:mod:`invpend.sim.dop853`) replacement of libm's scalar calls, which keep a loop scalar
(numba here has no SVML)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .dopri5 import _INLINE

# sin and cos that vectorise: Cody-Waite reduction by pi/2 (fdlibm's three-part pi/2) and
# fdlibm's kernel polynomials (__kernel_sin, __kernel_cos)
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
#: beyond this ``|x|`` the lanes call numpy's sin and cos (the reduction above loses accuracy)
SINCOS_RANGE = 1e5


@njit(cache=True, inline=_INLINE, error_model="numpy")
def sincos(x):
    """(sin x, cos x) in branch-free arithmetic that LLVM vectorises across lanes
    (a call to libm's scalar sin keeps a loop scalar; numba here has no SVML).
    Within 1.2e-16 (absolute) of numpy's for ``|x|`` <= SINCOS_RANGE (tests/test_batch.py).

    Parameters
    ----------
    x : float
        An angle [rad].

    Returns
    -------
    tuple of float
        (sin x, cos x).
    """
    k = np.rint(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    v = z * r
    s = r + v * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * (z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))))
    q = np.int64(k)
    swap = (q & 1) != 0  # odd quadrant: sin from the cosine polynomial and back
    sn = c if swap else s
    cs = s if swap else c
    sn = -sn if (q & 2) != 0 else sn  # quadrants 2, 3
    cs = -cs if ((q + 1) & 2) != 0 else cs  # quadrants 1, 2
    return sn, cs
