"""The Dormand-Prince 5(4) tableau (Dormand and Prince 1980) with its dense-output matrix: its
coefficients, written once.  :mod:`invpend.sim.rkgen` writes the stage code of one run and of lanes
from them (``invpend/sim/_rk_stages.py``); :mod:`invpend.sim.dopri5` steps with it.
"""

from __future__ import annotations

import numpy as np

# The tableau and the dense-output matrix (Shampine 1986, the optimum c6), written as scipy's
# ``scipy.integrate._ivp.rk.RK45`` writes them (the same fractions, so the same floats;
# tests/test_startup.py checks them equal): compile-time constants of the kernels.  Literal
# rather than imported: importing scipy.integrate costs a command 0.3 s or more.
RK_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1], dtype=float)
RK_A = np.array(
    [
        [0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    ],
    dtype=float,
)
RK_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84], dtype=float)
RK_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40], dtype=float)
RK_P = np.array(
    [
        [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0, 0, 0, 0],
        [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ],
    dtype=float,
)
N_STAGES = RK_B.shape[0]  # 6; K has N_STAGES + 1 rows (the last is f at the new point: FSAL)
